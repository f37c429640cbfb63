"""Plots of the log entries "Imitating the guides" and "From sixteen tasks to sixty-four, imitating"
(docs/reactivity_log.md): evaluation RCT against frames, from the committed eval files.

- r16lrimit_rct.png: 16 tasks, the r16lrscratch controls and the r16lrimit runs branched from them at 3M, seeds 3-5.
- r64from16imit_rct.png: 64 tasks, the r64from16imit runs (branched from r16lrimit at 6M, seeds 3 and 5) against
  the frames trained on the 64 tasks, beside the earlier 64-task runs without the imitation term: warm-started
  from rung-2 agents (docs/results/curriculum_r2_r64/, seeds 3 and 5) and from scratch (r64scratch, seed 3).
- r3from64imit_rct.png: beyond 64 tasks, the r3from64imit runs (the whole space) and the r256from64imit runs
  (256 tasks), both branched from r64from16imit at 12M (seeds 3 and 5), against the frames since the branch
  point, RCT and the gap (Beginner switched minus Expert switched).

Run from the repository root: .venv/bin/python scripts/plot_imitation_rct.py"""

import json

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

D = "docs/results/curriculum_r64_scratch"
COLORS = {3: "tab:blue", 4: "tab:orange", 5: "tab:green"}


def load(path: str) -> dict:
    with open(path) as f:
        return json.load(f)


def curve(paths, frames_m, ax, style, seed, label, gap_ax=None):
    """RCT % of each eval file on ``ax``; with ``gap_ax``, also the gap (Beginner switched - Expert switched)."""
    evals = [load(p) for p in paths]
    ax.plot(frames_m, [100 * d["reactivity_accuracy"] for d in evals], style, marker="o", color=COLORS[seed],
            label=label)
    if gap_ax is not None:
        gap_ax.plot(frames_m, [d["beginner/switched_after_ab"] - d["expert/switched_after_ab"] for d in evals],
                    style, marker="o", color=COLORS[seed], label=label)


def finish(ax, fig, title, out):
    ax.axhline(90, color="grey", lw=0.8)
    ax.set_ylabel("RCT % (1000 eval episodes, test seed 10000)")
    ax.set_title(title)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out, dpi=120)


def sixteen_tasks():
    fig, ax = plt.subplots(figsize=(6, 4))
    for s in (3, 4, 5):
        ks = (1000, 2000, 3000, 4000, 5000)
        curve([f"{D}/r16lrscratch_ladder2_ours_seed{s}_{k}k.eval.json" for k in ks], [k / 1000 for k in ks],
              ax, "--", s, f"seed {s}, control")
        ks = (4000, 5000, 6000)
        curve([f"{D}/r16lrscratch_ladder2_ours_seed{s}_3000k.eval.json"]
              + [f"{D}/r16lrimit_ladder2_ours_seed{s}_{k}k.eval.json" for k in ks],
              [3.0] + [k / 1000 for k in ks], ax, "-", s, f"seed {s}, imitation c = 1 (from 3M)")
    ax.set_xlabel("training frames (M)")
    finish(ax, fig, "16 tasks: guide imitation branched at 3M vs the run itself", f"{D}/r16lrimit_rct.png")


def sixty_four_tasks(stages_k):
    fig, ax = plt.subplots(figsize=(6, 4))
    for s in (3, 5):
        ks = (6004, *stages_k)
        curve([f"{D}/r64from16imit_ladder2_ours_seed{s}_{k}k.eval.json" for k in ks], [k / 1000 - 6 for k in ks],
              ax, "-", s, f"seed {s}, from its 16-task imitation agent (6M), c = 1")
        ks = (4, 1000, 2000, 3000, 4000)
        curve([f"docs/results/curriculum_r2_r64/ladder2_ours_seed{s}_{k}k.eval.json" for k in ks],
              [k / 1000 for k in ks], ax, ":", s, f"seed {s}, from an 8-task agent, no imitation (r64warm)")
    ks = (1000, 2000, 3000, 4000)
    curve([f"{D}/r64scratch_ladder2_ours_seed3_{k}k.eval.json" for k in ks], [k / 1000 for k in ks],
          ax, "--", 3, "seed 3, from scratch, no imitation (r64scratch)")
    ax.set_xlabel("frames trained on the 64 tasks (M)")
    finish(ax, fig, "64 tasks: a 16-task imitation agent continued with imitation", f"{D}/r64from16imit_rct.png")


def beyond_sixty_four(space_k, subset_k):
    """RCT and gap against the frames since the 12M branch point: the whole-space runs on the whole space, the
    256-task runs on their 256 tasks, on their first 64 (the tasks they came from) and on the whole space."""
    fig, (ax, gap_ax) = plt.subplots(1, 2, figsize=(11, 4.2))
    for s in (3, 5):
        lines = [([f"{D}/r3from64imit_ladder3_ours_seed{s}_{k}k.eval.json" for k in (12004, *space_k)],
                  (12004, *space_k), "-", f"seed {s}, whole-space run, on the whole space"),
                 ([f"{D}/r256from64imit_ladder2_ours_seed{s}_{k}k.eval.json" for k in (12004, *subset_k)],
                  (12004, *subset_k), "--", f"seed {s}, 256-task run, on its 256 tasks"),
                 ([f"{D}/r64from16imit_ladder2_ours_seed{s}_12000k.eval.json"]
                  + [f"{D}/r256from64imit_ladder2_ours_seed{s}_{k}k_on64.eval.json" for k in subset_k],
                  (12000, *subset_k), ":", f"seed {s}, 256-task run, on the first 64 of them"),
                 ([f"{D}/r64from16imit_ladder2_ours_seed{s}_12000k_onspace.eval.json"]
                  + [f"{D}/r256from64imit_ladder2_ours_seed{s}_{k}k_onspace.eval.json" for k in subset_k],
                  (12000, *subset_k), "-.", f"seed {s}, 256-task run, on the whole space")]
        for paths, ks, style, label in lines:
            curve(paths, [k / 1000 - 12 for k in ks], ax, style, s, label, gap_ax)
    for a in (ax, gap_ax):
        a.set_xlabel("frames since the 12M branch point (M)")
    gap_ax.set_ylabel("gap: Beginner switched - Expert switched")
    gap_ax.set_ylim(-0.05, 1.0)
    gap_ax.set_title("the gap")
    finish(ax, fig, "beyond 64 tasks: the whole space and 256 tasks", f"{D}/r3from64imit_rct.png")


if __name__ == "__main__":
    sixteen_tasks()
    sixty_four_tasks((7000, 8000, 9000, 10000, 11000, 12000))
    beyond_sixty_four((13000, 14000, 15000), (13000, 14000, 15000))
