"""The pipe study's Fig. 6 (c)-(d) and its reactivity table from the result files alone (issue #12; no
training, no checkpoint; files as in laqbl_rl.report.results, written by the sweep with
train_config=config_pipe):

    .venv/bin/python scripts/report_pipe.py --from-results docs/results/pipe_study \
        [--figures-dir docs/figures/pipe_study] [--setting table1] [--smooth 5]

Writes FIGURES_DIR/fig6.png and FIGURES_DIR/fig6.md (the figure, its caption, the table). Exit status 2
with the problem when the results folder has no run file of the setting or a file is malformed.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from laqbl_rl.report import ResultsError, fig6, load_results


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--from-results", type=Path, required=True, metavar="DIR",
                   help="the study folder: DIR/runs/*.json and DIR/curves/*.csv")
    p.add_argument("--figures-dir", type=Path, default=Path("docs/figures/pipe_study"))
    p.add_argument("--setting", default="table1", help="the setting the runs trained in (default table1)")
    p.add_argument("--smooth", type=int, default=5,
                   help="(c): trailing moving average over this many logged updates per seed (1: none)")
    args = p.parse_args(argv)
    if args.smooth < 1:
        p.error("--smooth must be >= 1")
    try:
        path, _ = fig6(load_results(args.from_results), args.figures_dir, setting=args.setting, smooth=args.smooth)
    except (ResultsError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"wrote {path} and {path.with_suffix('.md')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
