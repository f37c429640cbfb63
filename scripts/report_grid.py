"""Table I (with Welch t-tests and the paper's numbers) and Fig. 3 of the grid study, from its result files
alone: no training, no checkpoint (issue #11; files as in laqbl_rl.report.results).

    .venv/bin/python scripts/report_grid.py --from-results docs/results/grid_study \
        [--figures-dir docs/figures/grid_study] [--out-dir DIR] [--smooth 10]

Writes DIR/table1.md, DIR/table1.csv (DIR: --out-dir, default the results folder) and
FIGURES_DIR/fig3.png with its caption FIGURES_DIR/fig3.md. Exit status 2 with the file and the problem when
the results folder has no run file or a file is malformed.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from laqbl_rl.report import ResultsError, write_report


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--from-results", type=Path, required=True, metavar="DIR",
                   help="the study folder: DIR/runs/*.json and DIR/curves/*.csv")
    p.add_argument("--figures-dir", type=Path, default=Path("docs/figures/grid_study"))
    p.add_argument("--out-dir", type=Path, default=None, help="where table1.md/.csv go (default: DIR)")
    p.add_argument("--smooth", type=int, default=10,
                   help="Fig. 3: trailing moving average over this many logged updates per seed (1: none)")
    args = p.parse_args(argv)
    if args.smooth < 1:
        p.error("--smooth must be >= 1")
    try:
        written = write_report(args.from_results, args.figures_dir, args.out_dir, smooth=args.smooth)
    except ResultsError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    for path in written.values():
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
