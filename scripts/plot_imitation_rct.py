"""Plot of the log entry "Imitating the guides" (docs/reactivity_log.md): evaluation RCT against frames of the
r16lrscratch controls and the r16lrimit runs branched from them at 3M, seeds 3-5, from the committed eval files.
Run from the repository root: .venv/bin/python scripts/plot_imitation_rct.py"""

import json

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

D = "docs/results/curriculum_r64_scratch"
fig, ax = plt.subplots(figsize=(6, 4))
colors = {3: "tab:blue", 4: "tab:orange", 5: "tab:green"}
for s in (3, 4, 5):
    for tag, ls, ks in (("r16lrscratch", "--", (1000, 2000, 3000, 4000, 5000)), ("r16lrimit", "-", (4000, 5000, 6000))):
        xs, ys = [], []
        if tag == "r16lrimit":
            d = json.load(open(f"{D}/r16lrscratch_ladder2_ours_seed{s}_3000k.eval.json"))
            xs.append(3.0)
            ys.append(100 * d["reactivity_accuracy"])
        for k in ks:
            d = json.load(open(f"{D}/{tag}_ladder2_ours_seed{s}_{k}k.eval.json"))
            xs.append(k / 1000)
            ys.append(100 * d["reactivity_accuracy"])
        ax.plot(xs, ys, ls, marker="o", color=colors[s],
                label=f"seed {s}, " + ("imitation c = 1 (from 3M)" if tag == "r16lrimit" else "control"))
ax.axhline(90, color="grey", lw=0.8)
ax.set_xlabel("training frames (M)")
ax.set_ylabel("RCT % (1000 eval episodes, test seed 10000)")
ax.set_title("16 tasks: guide imitation branched at 3M vs the run itself")
ax.legend(fontsize=7)
fig.tight_layout()
fig.savefig(f"{D}/r16lrimit_rct.png", dpi=120)
