"""Does a checkpoint's choice on each task follow the reading, or the task's reading-blind preference?

Sets the per-task choices of ``scripts/per_task_reactivity.py`` (one JSON per checkpoint) against the per-task
objective of ``scripts/objective_per_task.py`` on the same tasks and map. Per checkpoint, over the tasks whose
ab cell was read with both detectors (``gap`` finite):

* ``tasks_read``; ``ignores_reading``: how many have ``gap <= 0.1`` (the choice does not follow the reading;
  the count ``per_task_reactivity.py`` prints); ``mean_gap``;
* ``always_through`` / ``always_round``: the tasks where both detectors' switched shares are <= 0.05 / >= 0.95;
* ``corr``: Pearson's correlation over those tasks of ``beginner_switched``, ``expert_switched`` and ``gap``
  with ``through - switch`` at ``--gamma`` (the value of going through the uncertain disjunct over going round
  it when the reading is ignored). Strongly negative: the agent goes round where going round costs little,
  whatever the detector said; a reading-driven agent has a gap near 1 on every task and no such correlation.

    .venv/bin/python scripts/habit_vs_objective.py --objective \
        docs/results/curriculum_r64_scratch/objective_per_task_r16_map3_gammas.json --gamma 0.99 \
        docs/results/curriculum_r64_scratch/per_task_r16stop1m_seed3_3000k.json

The two files must describe the same tasks (the subset and each task's formula are compared) and the same map
(compared when the per-task file records its ``map_seed``, as the files of ``per_task_reactivity.py`` do from
the thirty-second session on; an older file without it is taken on trust, with a note on stderr). ``--json``
prints one JSON object per checkpoint instead of the table.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys

HABIT_GAP = 0.1
ALWAYS = 0.05


def objective_preference(objective: dict, gamma: float) -> dict[int, float]:
    """``{task: through - switch}`` at ``gamma`` from an ``objective_per_task.py`` file (or its one-discount
    predecessor, whose rows have bare policy keys and a top-level ``discount``)."""
    if "gammas" in objective:
        if gamma not in objective["gammas"]:
            raise ValueError(f"the objective file has gammas {objective['gammas']}, not {gamma}: pass one of "
                             "them as --gamma, or rerun scripts/objective_per_task.py with it")
        return {r["task"]: r[f"through@{gamma}"] - r[f"switch@{gamma}"] for r in objective["rows"]}
    if objective.get("discount", [None])[0] != gamma:
        raise ValueError(f"the objective file is at discount {objective.get('discount')}, not {gamma}")
    return {r["task"]: r["through"] - r["switch"] for r in objective["rows"]}


def _correlation(x: list[float], y: list[float]) -> float:
    try:
        return statistics.correlation(x, y)
    except statistics.StatisticsError:  # fewer than two tasks, or a constant column
        return math.nan


def compare(objective: dict, per_task: dict, gamma: float, name: str = "per-task file") -> dict:
    """The summary above for one ``per_task_reactivity.py`` result; ``ValueError`` if the files do not match."""
    n = objective["n"]
    if per_task.get("task_sampler") != f"grid_subset_{n}":
        raise ValueError(f"{name} is on {per_task.get('task_sampler')!r}, the objective on grid_subset_{n}")
    formulas = {r["task"]: r["formula"] for r in objective["rows"]}
    for row in per_task["tasks"]:
        if formulas.get(row["task"]) != row["formula"]:
            raise ValueError(f"{name}: task {row['task']} is {row['formula']!r}, the objective's is "
                             f"{formulas.get(row['task'])!r}")
    if "map_seed" in per_task and per_task["map_seed"] != objective["map_seed"]:
        raise ValueError(f"{name} is on the map of seed {per_task['map_seed']}, the objective on that of seed "
                         f"{objective['map_seed']}: pass the objective of the checkpoint's map")
    preference = objective_preference(objective, gamma)
    rows = [r for r in per_task["tasks"] if math.isfinite(r["gap"])]
    x = [preference[r["task"]] for r in rows]
    return {
        "per_task": name, "checkpoint_frames": per_task.get("checkpoint_frames"), "gamma": gamma,
        "map_seed": per_task.get("map_seed", objective["map_seed"]), "tasks_read": len(rows),
        "ignores_reading": sum(r["gap"] <= HABIT_GAP for r in rows),
        "mean_gap": statistics.fmean(r["gap"] for r in rows) if rows else math.nan,
        "always_through": [r["task"] for r in rows
                           if r["beginner_switched"] <= ALWAYS and r["expert_switched"] <= ALWAYS],
        "always_round": [r["task"] for r in rows
                         if r["beginner_switched"] >= 1 - ALWAYS and r["expert_switched"] >= 1 - ALWAYS],
        "corr": {k: _correlation(x, [r[k] for r in rows]) for k in ("beginner_switched", "expert_switched", "gap")},
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("per_task", nargs="+", help="JSON files of scripts/per_task_reactivity.py --json")
    p.add_argument("--objective", required=True, help="JSON file of scripts/objective_per_task.py --json")
    p.add_argument("--gamma", type=float, default=0.99)
    p.add_argument("--json", action="store_true", help="one JSON object per checkpoint")
    args = p.parse_args(argv)
    try:
        with open(args.objective) as f:
            objective = json.load(f)
        results = []
        for path in args.per_task:
            with open(path) as f:
                per_task = json.load(f)
            if "map_seed" not in per_task:
                print(f"note: {path} does not record its map; taken to be the objective's (seed "
                      f"{objective['map_seed']})", file=sys.stderr)
            results.append(compare(objective, per_task, args.gamma, path))
    except (OSError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyError as e:
        print(f"error: {e} missing: pass a file of scripts/objective_per_task.py as --objective and files of "
              "scripts/per_task_reactivity.py --json as the others", file=sys.stderr)
        return 2
    if args.json:
        for r in results:
            print(json.dumps(r))
        return 0
    print(f"gamma {args.gamma}: correlation over the tasks read of each share with through - switch")
    print("| per-task file | frames | tasks read | gap <= 0.1 | mean gap | always through | always round "
          "| corr Beginner switched | corr Expert switched | corr gap |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for r in results:
        c = r["corr"]
        print(f"| {r['per_task'].split('/')[-1]} | {r['checkpoint_frames']} | {r['tasks_read']} | "
              f"{r['ignores_reading']} | {r['mean_gap']:+.2f} | {r['always_through']} | {r['always_round']} | "
              f"{c['beginner_switched']:+.2f} | {c['expert_switched']:+.2f} | {c['gap']:+.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
