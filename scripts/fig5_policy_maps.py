"""Paper Fig. 5: policy maps for phi = F(a & F e) | F(b & F d) | F(l & F c) on one map. In each cell, a red
arrow is pi^a's most likely move with the agent on that cell, and the green shading pi^q's probability of
querying there (laqbl_rl.policy_maps). Panels: LTL2Action and ours at the episode start (belief {phi: 1}),
then ours after a query at an ab cell that reported O(a)/O(b) = 0.5/0.5, 0.8/0.2 and 0.95/0.05 (the belief
Eq. 2 makes of it, which is the same wherever the agent then stands).

    .venv/bin/python scripts/fig5_policy_maps.py --ours docs/checkpoints/ladder1_norm_ours_seed0.pt \\
        --ltl2action docs/checkpoints/ladder1_norm_ltl2action_seed0.pt
    .venv/bin/python scripts/fig5_policy_maps.py --from-results     # redraw from docs/results/fig5_policy_maps.json

The map is the training map of the two checkpoints (``map_seed`` = their seed; both must have the same).
The default checkpoints were trained on this task alone (``recipes/train_grid.py +experiment=ladder_one_task
loss.normalize_advantage=true seed=0``, 301,056 frames; ``method=ltl2action`` for the other); those of the whole
task space (``docs/checkpoints/fig3b_*_seed0.pt``) work too.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import torch

OUT_JSON, OUT_PNG = "docs/results/fig5_policy_maps.json", "docs/figures/fig5_policy_maps.png"
READINGS = ((0.5, 0.5), (0.8, 0.2), (0.95, 0.05))  #: O(a), O(b) of the query at the ab cell
ARROWS = {0: (0, -1), 1: (1, 0), 2: (0, 1), 3: (-1, 0)}  #: move -> (d col, d row): up, right, down, left


def _tolist(t: torch.Tensor, digits: int | None = None):
    return t.tolist() if digits is None else [[round(float(x), digits) for x in row] for row in t]


def build(args) -> dict:
    from laqbl_rl.envs.cells import AB_CELL
    from laqbl_rl.ltl.samplers import FIG5_TASK, make_sampler
    from laqbl_rl.policy_maps import belief_after_query, load_agent, map_tensordict, policy_map

    task = make_sampler("fig5").tasks[0]
    agents = {name: load_agent(path, 1, 0, task_sampler="fig5") for name, path in
              (("ltl2action", args.ltl2action), ("ours", args.ours))}
    seeds = {name: a[0].training_map_seed for name, a in agents.items()}
    if len(set(seeds.values())) != 1:
        raise SystemExit(f"the two checkpoints were trained on different maps (map seeds {seeds}): pass checkpoints "
                         "trained with the same seed, so that both maps are the one drawn")
    for name, (cfg, *_rest) in agents.items():
        if cfg.method != name:
            raise SystemExit(f"--{name} must be a checkpoint of method={name}, got method={cfg.method}")
    base = agents["ours"][1].base_env
    event_map = base.event_map[0]
    ab = [tuple(c) for c in (event_map == AB_CELL).nonzero().tolist()]
    props = base.propositions
    labels = [["ab" if c == AB_CELL else "" if c < 0 else props[c] for c in row] for row in event_map.tolist()]
    panels = []

    def panel(name, title, belief, query_cell=None):
        cfg, env, models, frames = agents[name]
        td = map_tensordict(env.reset(), props, belief, agent_centric=env.base_env.agent_centric)
        pm = policy_map(models, td)
        weights = {str(f): round(w, 4) for f, w in (belief or {str(task.formula): 1.0}).items()}
        panels.append({"method": name, "title": title, "frames": frames, "belief": weights,
                       "query_cell": query_cell, "move": _tolist(pm.move),
                       "move_prob": _tolist(pm.move_probs.max(-1).values, 3),
                       "query_prob": _tolist(pm.query_prob, 3)})

    panel("ltl2action", "LTL2Action, episode start", None)
    panel("ours", "ours, episode start", None)
    for pa, pb in READINGS:
        belief = belief_after_query(task, {"a": pa, "b": pb}, agents["ours"][0].env.max_support)
        (r, c) = ab[args.ab]
        panel("ours", f"ours, after a query at ab (row {r}, col {c}): O(a)/O(b) = {pa}/{pb}", belief, [r, c])
    return {"task": FIG5_TASK[0], "map_seed": seeds["ours"], "checkpoints": {"ours": args.ours,
            "ltl2action": args.ltl2action}, "labels": labels, "ab_cells": ab, "start": [base.grid_rows // 2] * 2,
            "panels": panels}


def plot(result: dict, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    panels = result["panels"]
    fig, grid = plt.subplots(2, 3, figsize=(13, 9.6))
    axes = [grid[0, 0], grid[0, 1], *grid[1]]  # top: the episode start; bottom: ours after the query
    for ax, p in zip(axes, panels):
        q = torch.tensor(p["query_prob"])
        image = ax.imshow(q.nan_to_num(0.0), cmap="Greens", vmin=0.0, vmax=1.0)
        rows, cols = q.shape
        for r in range(rows):
            for c in range(cols):
                dx, dy = ARROWS[p["move"][r][c]]
                ax.annotate("", xy=(c + 0.32 * dx, r + 0.32 * dy), xytext=(c - 0.32 * dx, r - 0.32 * dy),
                            arrowprops={"arrowstyle": "->", "color": "red", "lw": 1.6})
                label = result["labels"][r][c] or ("start" if [r, c] == result["start"] else "")
                ax.text(c - 0.45, r - 0.45, label, fontsize=8, va="top", ha="left", weight="bold")
        if p["query_cell"]:
            r, c = p["query_cell"]
            ax.add_patch(Rectangle((c - 0.5, r - 0.5), 1, 1, fill=False, ec="blue", lw=2.5))
        ax.set_xticks(range(cols)), ax.set_yticks(range(rows))
        ax.set_xticks([x - 0.5 for x in range(1, cols)], minor=True)
        ax.set_yticks([y - 0.5 for y in range(1, rows)], minor=True)
        ax.grid(which="minor", color="grey", lw=0.5)
        ax.tick_params(which="minor", length=0)
        ax.set_xlabel("col"), ax.set_ylabel("row")
        ax.set_title(p["title"].replace(": ", ":\n", 1) + f"\n({p['frames']:,} training frames)", fontsize=10)
    grid[0, 2].axis("off")
    fig.colorbar(image, ax=grid[0, 2], location="left", fraction=0.08, label="P(query) of pi^q (green)")
    grid[0, 2].text(0.05, 0.5, f"phi = {result['task']}\nmap seed {result['map_seed']}\n\nred arrow: most likely "
                    "move of pi^a\nwith the agent on that cell\nblue box: the queried ab cell\n\nbelief after "
                    f"the {READINGS[-1][0]}/{READINGS[-1][1]} query:\n"
                    + "\n".join(f"  {w:g}: {f}" for f, w in panels[-1]["belief"].items()),
                    fontsize=9, va="center", transform=grid[0, 2].transAxes)
    fig.suptitle("Policy maps (paper Fig. 5)", fontsize=12)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    print(f"wrote {path}")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--ours", default="docs/checkpoints/ladder1_norm_ours_seed0.pt")
    p.add_argument("--ltl2action", default="docs/checkpoints/ladder1_norm_ltl2action_seed0.pt")
    p.add_argument("--ab", type=int, default=0, choices=(0, 1), help="which ab cell (row-major order) was queried")
    p.add_argument("--from-results", action="store_true", help="redraw the figure from --json")
    p.add_argument("--json", default=OUT_JSON)
    p.add_argument("--png", default=OUT_PNG)
    args = p.parse_args(argv)
    if args.from_results:
        result = json.loads(Path(args.json).read_text())
    else:
        torch.set_num_threads(1)
        result = build(args)
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(result) + "\n")
        print(f"wrote {args.json}")
    plot(result, args.png)
    return 0


if __name__ == "__main__":
    sys.exit(main())
