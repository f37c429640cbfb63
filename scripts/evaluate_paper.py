"""Evaluate checkpoints as the paper's Table I does: per seed 1000 episodes, 500 with each fixed detector
(Expert only, Beginner only), on the training map with test episode seeds (distinct from training), at
depth 2-4 (the training distribution) and 5 (out of distribution); the env settings (query failure, bonus)
are each checkpoint's own.

    .venv/bin/python scripts/evaluate_paper.py runs/evidence/fig3b_ours_seed0 [...] --out docs/results/x.jsonl

Prints one JSON line per (run, depth) and, with several runs per (setting, method), a summary table: mean
+- std over seeds of RT, RCT, the diagnostics.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from collections import defaultdict
from pathlib import Path

import torch

from laqbl_rl.paper_eval import eval_run  # the row per (run, depth): its docstring lists the keys


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("runs", nargs="+", type=Path)
    p.add_argument("--episodes", type=int, default=500, help="per fixed detector")
    p.add_argument("--seed", type=int, default=10_000)
    p.add_argument("--depths", nargs="+", default=["2-4", "5"])
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args()
    torch.set_num_threads(1)
    rows = []
    for run in args.runs:
        for depth in args.depths:
            row = eval_run(run, depth, args.episodes, args.seed)
            rows.append(row)
            print(json.dumps(row), flush=True)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        with open(args.out, "a") as f:
            for row in rows:
                f.write(json.dumps(row) + "\n")
    groups = defaultdict(list)
    for row in rows:
        setting = Path(row["run"]).name.split("_")[0]
        groups[(setting, row["method"], row["depth"])].append(row)
    print("| setting | method | depth | seeds | frames | RT | RCT | reactivity |", file=sys.stderr)
    for (setting, method, depth), rs in sorted(groups.items()):
        def ms(k, rs=rs):
            v = [r[k] for r in rs]
            return f"{statistics.mean(v):.2f} +- {statistics.pstdev(v):.2f}" if len(v) > 1 else f"{v[0]:.3f}"
        print(f"| {setting} | {method} | {depth} | {len(rs)} | {rs[0]['frames']:,} | {ms('return_mean')} | "
              f"{ms('reactivity_accuracy')} | {ms('reactivity')} |", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
