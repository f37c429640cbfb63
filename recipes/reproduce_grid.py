"""The paper's grid study in one command: ``python recipes/reproduce_grid.py [key=value ...]``
(``make reproduce-grid ARGS="..."``).

Trains every (setting, method, seed) of ``recipes/sweep_grid.yaml`` (or ``--config PATH``) with Ray Tune,
evaluates each run as Table I does, writes the result files and then the report (README, "Reproducing the
paper"). Resumable: run it again after a kill and only the unfinished runs train, each from its checkpoint.
``key=value`` overrides the sweep config: ``seeds=[0,1] total_frames=100000 max_concurrent=1``.
"""

import argparse
import sys
from pathlib import Path

from laqbl_rl.sweep import SweepConfigError, SweepError, load_sweep_config, run_sweep

RECIPES = Path(__file__).resolve().parent


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--config", type=Path, default=RECIPES / "sweep_grid.yaml", help="the sweep config (YAML)")
    p.add_argument("overrides", nargs="*", help="key=value overrides of the sweep config")
    args = p.parse_args(argv)
    try:
        cfg = load_sweep_config(args.config, args.overrides, recipes_dir=RECIPES)
        summary = run_sweep(cfg, RECIPES)
    except (SweepConfigError, SweepError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0 if summary.ok else 1


if __name__ == "__main__":
    sys.exit(main())
