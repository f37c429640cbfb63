"""The objective task by task: each scripted policy's discounted value on each task of a subset, on one map.

For ``grid_subset_<n>`` (the middle rungs of the ladder) and one map, task ``k`` alone
(``task_sampler=grid_subset_<n>@<k>``) is run with each scripted policy (``through``, ``avoid``, ``reactive``,
``switch``) by :func:`laqbl_rl.objective.objective_table`, the function behind ``python -m laqbl_rl.objective``,
at each of ``--gammas`` on one clock. It shows what each task's objective rewards when the agent ignores the
reading: ``through - switch`` is the value of going through the uncertain disjunct over going round it, the
preference a reading-blind habit follows (``scripts/habit_vs_objective.py`` sets it against a checkpoint's
per-task choices), and ``reactive`` over the best other policy is the margin the reading is worth.

    .venv/bin/python scripts/objective_per_task.py --subset 16 --map-seed 3 --episodes 400 \
        --gammas 0.99 0.995 1.0 --json docs/results/curriculum_r64_scratch/objective_per_task_r16_map3_gammas.json

Written with ``--json PATH`` (atomically): ``{"n", "map_seed", "episodes", "seed", "gammas", "clock",
"p_expert", "query_failure_prob", "rows": [{"task", "formula", "<policy>@<gamma>": value, ...,
"<policy>_return": undiscounted}, ...]}``. Each row is printed as it is done (a JSON line on stdout).
"""

from __future__ import annotations

import argparse
import json
import sys

import torch

from laqbl_rl.ltl.samplers import make_sampler
from laqbl_rl.objective import objective_table
from laqbl_rl.policies.scripted import SCRIPTED_POLICIES
from laqbl_rl.sweep.results import write_atomic
from laqbl_rl.training.advantage import DISCOUNT_MODES


def objective_rows(n: int, map_seed: int, episodes: int, seed: int, gammas: list[float], clock: str,
                   p_expert: float = 0.5, query_failure_prob: float = 0.0, only: list[int] | None = None):
    """Yield one row per task ``k`` of ``grid_subset_<n>`` (those in ``only``, if given): ``{"task", "formula",
    "<policy>@<gamma>", ..., "<policy>_return"}``."""
    tasks = make_sampler(f"grid_subset_{n}").tasks
    discounts = tuple((g, clock) for g in gammas)
    for k in range(n) if only is None else only:
        table = objective_table(discounts, episodes, seed=seed, policies=SCRIPTED_POLICIES, p_expert=p_expert,
                                query_failure_prob=query_failure_prob, task_sampler=f"grid_subset_{n}@{k}",
                                map_seed=map_seed)
        row = {"task": k, "formula": str(tasks[k].formula)}
        row.update({f"{p}@{g}": values[(g, clock)] for p, values in table.items() for g in gammas})
        row.update({f"{p}_return": values["return"] for p, values in table.items()})
        yield row


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--subset", type=int, required=True, metavar="N", help="the tasks of grid_subset_N")
    p.add_argument("--map-seed", type=int, required=True,
                   help="the map (a training run's seed, or its env.map_seed)")
    p.add_argument("--episodes", type=int, default=400, help="episodes per task and policy")
    p.add_argument("--seed", type=int, default=10000, help="episode seed (default: the test seed)")
    p.add_argument("--gammas", type=float, nargs="+", default=[0.99])
    p.add_argument("--clock", default="per_decision", choices=DISCOUNT_MODES)
    p.add_argument("--p-expert", type=float, default=0.5)
    p.add_argument("--query-failure-prob", type=float, default=0.0)
    p.add_argument("--tasks", type=int, nargs="+", default=None, metavar="K",
                   help="only these tasks of the subset (default: all n)")
    p.add_argument("--json", default=None, metavar="PATH", help="write the rows as JSON")
    args = p.parse_args(argv)
    if args.subset < 1 or args.episodes < 1:
        p.error("--subset and --episodes must be >= 1")
    if args.tasks is not None and not all(0 <= k < args.subset for k in args.tasks):
        p.error(f"--tasks are indices 0..{args.subset - 1} of grid_subset_{args.subset}, got {args.tasks}")
    if not all(0.0 < g <= 1.0 for g in args.gammas):
        p.error(f"--gammas are discounts in (0, 1], got {args.gammas}")
    torch.set_num_threads(1)
    rows = []
    try:
        for row in objective_rows(args.subset, args.map_seed, args.episodes, args.seed, args.gammas, args.clock,
                                  args.p_expert, args.query_failure_prob, args.tasks):
            rows.append(row)
            print(json.dumps(row), flush=True)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if args.json:
        out = {"n": args.subset, "map_seed": args.map_seed, "episodes": args.episodes, "seed": args.seed,
               "gammas": args.gammas, "clock": args.clock, "p_expert": args.p_expert,
               "query_failure_prob": args.query_failure_prob, "rows": rows}
        write_atomic(args.json, json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
