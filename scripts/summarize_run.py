"""Print a run's learning curve at a few points (moving average of the last ``--window`` updates).

    .venv/bin/python scripts/summarize_run.py runs/ladder/l1_pd094 [--window 20] [--points 8 | --every 10]

``--every K``: a row after every K-th update instead of ``--points`` evenly spaced rows.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

COLUMNS = ("return_mean", "train/beginner/return_mean", "train/queries_mean", "train/reactivity",
           "train/reactivity_accuracy", "train/expert/through_after_ab",
           "train/beginner/switched_after_ab", "train/beginner/queried_ab", "train/end/wrong_branch",
           "train/end/query_failure", "train/end/timeout", "action/entropy", "query/entropy", "action/kl_approx", "fps")


def read(run: Path, name: str) -> list[tuple[int, float]]:
    path = run / "logs" / "scalars" / f"{name}.csv"
    if not path.exists():
        return []
    with open(path, newline="") as f:
        return [(int(float(a)), float(b)) for a, b in csv.reader(f)]


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("runs", nargs="+", type=Path)
    p.add_argument("--window", type=int, default=20)
    p.add_argument("--points", type=int, default=8)
    p.add_argument("--every", type=int, default=0, help="a row after every this many updates (0: --points rows)")
    args = p.parse_args()
    if args.window < 1 or args.points < 1 or args.every < 0:
        p.error("--window and --points must be >= 1, --every >= 0")
    for run in args.runs:
        curves = {c: read(run, c) for c in COLUMNS}
        n = len(curves["return_mean"])
        print(f"{run}  ({n} updates)")
        print("  frames   " + "  ".join(c.split("/", 1)[-1][:14].rjust(14) for c in COLUMNS))
        ends = (range(args.every, n + 1, args.every) if args.every else
                sorted({max(args.window, n * (k + 1) // args.points) for k in range(args.points)}))
        for i in ends:
            if i > n:
                continue
            row = []
            for c in COLUMNS:
                pts = [v for s, v in curves[c][:i]][-args.window:]
                row.append(f"{sum(pts) / len(pts):14.3f}" if pts else " " * 14)
            print(f"  {curves['return_mean'][i - 1][0]:8d} " + "  ".join(row))


if __name__ == "__main__":
    main()
