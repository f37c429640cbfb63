"""The command line shared by the checkpoint diagnostics of ``scripts/`` (not a script itself).

``light_branch_goal.py``, ``query_veto_oracle.py`` and ``wrong_branch_ends.py`` each run a checkpoint's
policies for a number of episodes on the test seed; this gives them the same options, defaults and checks.
A script in ``scripts/`` imports it as ``from _diagnostic_cli import ...`` (Python puts the script's folder
first on ``sys.path``; ``tests/_scripts.py`` does the same for the tests).
"""

from __future__ import annotations

import argparse


def diagnostic_parser(description: str, *, many_checkpoints: bool = True) -> argparse.ArgumentParser:
    """A parser with the checkpoint(s) and ``--episodes --seed --p-expert --num-envs``.

    ``many_checkpoints``: positional ``checkpoints...`` (each is run in turn); else ``--checkpoint C``.
    The defaults are the diagnostics' protocol: 500 episodes of the test seed 10000, Expert only.
    """
    p = argparse.ArgumentParser(description=description)
    if many_checkpoints:
        p.add_argument("checkpoints", nargs="+")
    else:
        p.add_argument("--checkpoint", required=True)
    p.add_argument("--episodes", type=int, default=500)
    p.add_argument("--seed", type=int, default=10000)
    p.add_argument("--p-expert", type=float, default=1.0, help="share of Expert episodes (default: all)")
    p.add_argument("--num-envs", type=int, default=16)
    return p


def parse_diagnostic_args(p: argparse.ArgumentParser, argv=None) -> argparse.Namespace:
    """Parse and check at the door: counts >= 1 and a probability for ``--p-expert`` (exit 2 otherwise)."""
    args = p.parse_args(argv)
    if args.episodes < 1 or args.num_envs < 1:
        p.error("--episodes and --num-envs must be >= 1")
    if not 0.0 <= args.p_expert <= 1.0:
        p.error(f"--p-expert is a probability in [0, 1], got {args.p_expert}")
    return args
