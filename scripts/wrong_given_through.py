"""How often an Expert episode that goes through the uncertain disjunct ends on the wrong branch, over training.

    .venv/bin/python scripts/wrong_given_through.py RUN_DIR [RUN_DIR ...] [--window 100000] [--every 200000]

From a run folder's training logs alone (``logs/scalars/train/expert/*.csv``), per window of ``--window``
frames ending every ``--every`` frames, the means of

* ``wrong``   = ``train/expert/wrong_branch``: Expert episodes that ended by completing a belief branch the truth
  did not take;
* ``ab``      = ``train/expert/queried_ab``: Expert episodes that queried an ab cell;
* ``through`` = ``train/expert/through_after_ab``: of those, the share that went on through the uncertain disjunct;

and ``wrong / (ab * through)``, an estimate of P(wrong-branch end | through) with an Expert. An agent that
follows the branch the Expert reading favoured ends wrong in about 5% of these episodes (the Expert's error
rate); one that picks between the two branches at random, in about half. The estimate counts every
wrong-branch end against the through episodes (a wrong end on the way to the other disjunct would be counted
too), so it is an upper bound when through is rare. Runs trained since ``expert/wrong_after_through`` exists
(``laqbl_rl.metrics``) log the measured share as ``train/expert/wrong_after_through``: its window mean is
the last column (``-`` for the logs from before it). Prints one table per run.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from laqbl_rl.sweep.results import read_curve

KEYS = {"wrong": "train/expert/wrong_branch", "ab": "train/expert/queried_ab",
        "through": "train/expert/through_after_ab"}
MEASURED = "train/expert/wrong_after_through"


def table(run: Path, window: int, every: int) -> list[tuple[int, dict[str, float]]]:
    """``[(frames, {"wrong", "ab", "through", "wrong_given_through"})]`` of the windows that have all three."""
    _cols, rows = read_curve(run)
    if not rows:
        raise ValueError(f"{run}: no training logs under logs/scalars (is it a run folder?)")
    last = rows[-1]["frames"]
    out = []
    for end in range(every, last + every, every):
        means = {}
        for name, key in KEYS.items():
            vals = [r[key] for r in rows if end - window < r["frames"] <= end and key in r]
            if vals:
                means[name] = sum(vals) / len(vals)
        if len(means) == len(KEYS):
            denom = means["ab"] * means["through"]
            means["wrong_given_through"] = means["wrong"] / denom if denom > 0 else float("nan")
            measured = [v for r in rows if end - window < r["frames"] <= end
                        for v in [r.get(MEASURED)] if v is not None and v == v]  # NaN: no through episode
            means["measured"] = sum(measured) / len(measured) if measured else None
            out.append((end, means))
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="+", type=Path)
    p.add_argument("--window", type=int, default=100_000, help="frames averaged per row (default 100000)")
    p.add_argument("--every", type=int, default=200_000, help="frames between rows (default 200000)")
    args = p.parse_args(argv)
    if args.window < 1 or args.every < 1:
        print("error: --window and --every must be >= 1", file=sys.stderr)
        return 2
    for run in args.runs:
        try:
            rows = table(run, args.window, args.every)
        except ValueError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        print(f"{run}\n| frames | wrong | ab | through | P(wrong given through) | measured |\n"
              "| --- | --- | --- | --- | --- | --- |")
        for end, m in rows:
            measured = "-" if m["measured"] is None else f"{m['measured']:.2f}"
            print(f"| {end / 1e6:.1f}M | {m['wrong']:.3f} | {m['ab']:.3f} | {m['through']:.3f} | "
                  f"{m['wrong_given_through']:.2f} | {measured} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
