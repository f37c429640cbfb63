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
              ("train/reactivity", "reactivity (through the uncertain disjunct)"),
              ("train/expert/through_after_ab", "Expert: through after the ab query"),
              ("train/beginner/switched_after_ab", "Beginner: switched after the ab query"),
              ("train/end/wrong_branch", "ended on a branch the truth did not take"),
              ("action/entropy", "action policy entropy (nats)"), ("query/entropy", "query policy entropy (nats)")]
    cols = 4
    rows = (len(panels) + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.2 * rows))
    axes = axes.reshape(-1)
    for ax, (name, title) in zip(axes, panels):
        for run in args.runs:
            xs, ys = read(run, name)
            if xs:
                ax.plot([x / 1e6 for x in xs], smooth(ys, args.smooth), label=f"{run.parent.name}/{run.name}")
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("frames (millions)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
