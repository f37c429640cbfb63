"""Learning curves of ladder levers over seeds: one column per lever (``runs/ladder_<tag>``), one row per
quantity (default: return, ab visits, switching after a Beginner reading, following an Expert reading, r~;
``--rows`` picks others), each seed a thin line and their mean a thick one (moving average over ``--smooth``
updates).

    .venv/bin/python scripts/plot_ladder.py default anneal6 anneal6rs --rung 1 --out docs/figures/ladder1_levers.png
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from laqbl_rl.sweep.results import read_curve

#: the quantities a row can show (``--rows``: their keys), and the default rows
QUANTITIES = {
    "return": ("return_mean", "return"),
    "ab": ("train/expert/queried_ab", "ab visited (Expert episodes)"),
    "switched": ("train/beginner/switched_after_ab", "switched after a Beginner reading"),
    "followed": ("train/expert/through_after_ab", "followed an Expert reading"),
    "bonus": ("train/bonus", "r~ of the episodes"),
    "wrong": ("train/expert/wrong_branch", "wrong-branch ends (Expert)"),
    "wrong_after_through": ("train/expert/wrong_after_through", "P(wrong | through), Expert"),
    "gate_rate": ("train/bonus_gate_rate", "bonus gate's pooled P(wrong | through)"),
    "queries": ("train/queries_mean", "queries per episode"),
    "query_entropy": ("query/entropy", "query policy entropy"),
    "action_entropy": ("action/entropy", "action policy entropy"),
}
ROWS = ("return", "ab", "switched", "followed", "bonus")


def series(rows: list[dict[str, float]], name: str) -> tuple[np.ndarray, np.ndarray]:
    """``(frames, values)`` of one scalar from a run's :func:`~laqbl_rl.sweep.results.read_curve` rows."""
    pts = [(r["frames"], r[name]) for r in rows if name in r]
    return np.array([x for x, _ in pts], dtype=float), np.array([y for _, y in pts], dtype=float)


def smooth(y: np.ndarray, k: int) -> np.ndarray:
    if k <= 1 or len(y) < k:
        return y
    return np.convolve(y, np.ones(k) / k, mode="valid")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("tags", nargs="+", help="levers: runs/ladder_<tag> (default: runs/ladder)")
    p.add_argument("--rung", type=int, default=1)
    p.add_argument("--runs", type=Path, default=Path("runs"))
    p.add_argument("--smooth", type=int, default=10)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--rows", nargs="+", default=list(ROWS), choices=sorted(QUANTITIES),
                   help=f"the quantities, one row each (default: {' '.join(ROWS)})")
    p.add_argument("--share-axes", action="store_true",
                   help="one x axis (frames) for all columns and one y axis per row, to compare tags by eye "
                        "(default: each column its own x axis)")
    args = p.parse_args(argv)
    rows_shown = [QUANTITIES[r] for r in args.rows]
    fig, axes = plt.subplots(len(rows_shown), len(args.tags), figsize=(3.6 * len(args.tags), 2.0 * len(rows_shown)),
                             squeeze=False, sharex=True if args.share_axes else "col",
                             sharey="row" if args.share_axes else False)
    found = 0
    for j, tag in enumerate(args.tags):
        folder = args.runs / ("ladder" if tag == "default" else f"ladder_{tag}")  # the lever-less runs: runs/ladder
        runs = sorted(folder.glob(f"ladder{args.rung}_*_seed*"))
        runs = [r for r in runs if r.is_dir()]
        logs = [(run, read_curve(run)[1]) for run in runs]  # each run's CSV logs, read once
        found += len(runs)
        axes[0, j].set_title(f"{tag} ({len(runs)} seeds)", fontsize=9)
        for i, (name, label) in enumerate(rows_shown):
            ax = axes[i, j]
            curves = []
            for run, rows in logs:
                x, y = series(rows, name)
                if len(y) == 0:
                    continue
                k = min(args.smooth, len(y))
                xs, ys = x[k - 1:], smooth(y, k)
                seed = run.name.rsplit("_seed", 1)[-1]
                ax.plot(xs, ys, lw=0.8, alpha=0.7, color=f"C{int(seed) % 10}", label=f"seed {seed}")
                curves.append((xs, ys))
            if curves:
                grid = np.linspace(max(c[0][0] for c in curves), min(c[0][-1] for c in curves), 100)
                ax.plot(grid, np.mean([np.interp(grid, *c) for c in curves], axis=0), color="k", lw=2)
            if j == 0:
                ax.set_ylabel(label, fontsize=8)
            ax.tick_params(labelsize=7)
        if runs:
            axes[0, j].legend(fontsize=6, loc="lower right")
        axes[-1, j].set_xlabel("frames", fontsize=8)
    if not found:
        print(f"no ladder{args.rung} runs under {args.runs}/ladder_<tag> for {args.tags}", file=sys.stderr)
        return 2
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
