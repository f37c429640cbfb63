"""Plot training curves from the CSV logs of runs: return and reactivity accuracy vs frames.

    .venv/bin/python scripts/plot_learning_curves.py runs/grid_ours_seed0 runs/grid_ltl2action_seed0 \
        --out docs/learning_curve.png
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt


def read(run: Path, name: str) -> tuple[list[float], list[float]]:
    path = run / "logs" / "scalars" / f"{name}.csv"
    if not path.exists():
        return [], []
    xs, ys = [], []
    with open(path) as f:
        for row in csv.reader(f):
            xs.append(float(row[0]))
            ys.append(float(row[1]))
    return xs, ys


def smooth(ys: list[float], k: int) -> list[float]:
    out, acc = [], []
    for y in ys:
        acc.append(y)
        if len(acc) > k:
            acc.pop(0)
        out.append(sum(acc) / len(acc))
    return out


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("runs", nargs="+", type=Path)
    p.add_argument("--out", type=Path, default=Path("docs/learning_curve.png"))
    p.add_argument("--smooth", type=int, default=20, help="moving average over this many updates")
    args = p.parse_args()
    panels = [("return_mean", "episode return (RT)"), ("train/reactivity_accuracy", "reactivity accuracy (RCT)"),
              ("train/query_rate", "query rate on query steps")]
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.4))
    for ax, (name, title) in zip(axes, panels):
        for run in args.runs:
            xs, ys = read(run, name)
            if xs:
                ax.plot([x / 1e6 for x in xs], smooth(ys, args.smooth), label=run.name)
        ax.set_title(title)
        ax.set_xlabel("frames (millions)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
