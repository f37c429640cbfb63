"""Per task of a task subset: does a checkpoint's choice after an ab reading follow the detector on that task?

A run trained on ``grid_subset_<n>`` (the middle rungs of the ladder) is evaluated on each of its ``n`` tasks
alone (``env.task_sampler=grid_subset_<n>@<k>``), ``--episodes`` episodes per task on the test seed, half
of them with each detector by default (``--p-expert 0.5``), with the checkpoint's other settings. Per task:

* ``beginner_switched``: of the Beginner episodes that read an ab cell, the share that then went round to the
  other disjunct (``beginner/switched_after_ab``); the reactive policy: about 1;
* ``expert_switched``: the same share with an Expert (``expert/switched_after_ab``); the reactive policy: 0;
* ``gap`` = ``beginner_switched - expert_switched``: about 1 when the choice follows the reading, 0 when
  it ignores it (the whole-run evaluation's gap, README "Results");
* ``rct`` (reactivity accuracy), ``success``, ``return``, and ``expert_queried_ab`` / ``beginner_queried_ab``
  (the share of each detector's episodes that read an ab cell), all from :func:`laqbl_rl.evaluate.evaluate`.

The spread of ``gap`` over the tasks says how the run's mean gap is made: a rule that every task follows
(each gap near the mean), or some tasks learned and others not (gaps near 1 and near 0). Prints a table and,
with ``--json PATH``, writes ``{"checkpoint", "checkpoint_frames", "task_sampler", "map_seed", "episodes_per_task",
"seed", "p_expert", "tasks": [...]}`` (``map_seed``: the checkpoint's map, which ``scripts/habit_vs_objective.py``
checks against the objective's). Every task is evaluated with the same weights: a copy of the checkpoint taken at
the start (a run that is still training may rewrite the original meanwhile).

    .venv/bin/python scripts/per_task_reactivity.py \
        --checkpoint runs/ladder_r16scratch/ladder2_ours_seed3/checkpoint.pt --episodes 100 \
        --json docs/results/curriculum_r64_scratch/per_task_r16_seed3.json
"""

from __future__ import annotations

import json
import math
import os
import shutil
import sys
import tempfile

import torch
from _diagnostic_cli import diagnostic_parser, parse_diagnostic_args

from laqbl_rl.evaluate import evaluate
from laqbl_rl.ltl.samplers import make_sampler, parse_subset_spec
from laqbl_rl.sweep.results import write_atomic
from laqbl_rl.training.checkpoint import load_checkpoint, load_policy_for_eval
from laqbl_rl.training.config import from_dict

FIELDS = {"return": "return_mean", "rct": "reactivity_accuracy", "success": "success_rate",
          "expert_queried_ab": "expert/queried_ab", "beginner_queried_ab": "beginner/queried_ab",
          "beginner_switched": "beginner/switched_after_ab",
          "expert_switched": "expert/switched_after_ab"}


def subset_size(spec: str, checkpoint: str) -> int:
    """``n`` of ``spec`` = ``grid_subset_<n>``; any other task sampler is refused (``checkpoint`` names the run)."""
    subset = parse_subset_spec(str(spec))
    if subset is None or subset[1] is not None:
        raise ValueError(f"{checkpoint} trained on env.task_sampler={spec!r}, not a task subset: pass "
                         f"--task-sampler grid_subset_<n> to look at the first n tasks of the space one by one")
    return subset[0]


def per_task(checkpoint: str, spec: str, n: int, episodes: int, seed: int, num_envs: int,
             p_expert: float) -> list[dict]:
    """One row per task ``k`` of ``spec``: its formula, uncertain disjunct and :data:`FIELDS`, plus ``gap``."""
    tasks = make_sampler(spec).tasks
    rows = []
    for k in range(n):
        env, policy, _ = load_policy_for_eval(checkpoint, None, min(num_envs, episodes), seed,
                                              task_sampler=f"{spec}@{k}", p_expert=p_expert)
        summary = evaluate(env, policy, episodes, seed=seed)
        env.close()
        row = {"task": k, "formula": str(tasks[k].formula), "uncertain": str(tasks[k].uncertain)}
        row.update({name: summary.get(key, math.nan) for name, key in FIELDS.items()})
        row["gap"] = row["beginner_switched"] - row["expert_switched"]
        rows.append(row)
        print(f"{k:3d} gap {row['gap']:+.2f}  Bsw {row['beginner_switched']:.2f}  Esw {row['expert_switched']:.2f}"
              f"  RCT {row['rct']:.2f}  succ {row['success']:.2f}  RT {row['return']:.2f}  {row['formula']}",
              file=sys.stderr, flush=True)
    return rows


def snapshot(checkpoint: str, folder: str) -> tuple[str, dict]:
    """``(path, state)``: a copy of ``checkpoint`` in ``folder`` and its contents, so that every task is evaluated
    with the same weights while a training run goes on writing the original."""
    if not os.path.isfile(checkpoint):
        raise FileNotFoundError(f"no checkpoint at {checkpoint}")
    copy = os.path.join(folder, "checkpoint.pt")
    shutil.copyfile(checkpoint, copy)
    return copy, load_checkpoint(copy)


def main(argv=None) -> int:
    p = diagnostic_parser(__doc__.split("\n\n")[0], many_checkpoints=False)
    p.set_defaults(episodes=100, p_expert=0.5)
    p.add_argument("--task-sampler", default=None,
                   help="grid_subset_<n> to look at (default: the checkpoint's training task_sampler)")
    p.add_argument("--json", default=None, metavar="PATH", help="also write the rows as JSON")
    args = parse_diagnostic_args(p, argv)
    torch.set_num_threads(1)
    try:
        with tempfile.TemporaryDirectory() as folder:
            checkpoint, state = snapshot(args.checkpoint, folder)
            frames = int(state["frames"])
            cfg = from_dict(state["config"])
            spec = args.task_sampler or cfg.env.task_sampler
            n = subset_size(spec, args.checkpoint)
            rows = per_task(checkpoint, spec, n, args.episodes, args.seed, args.num_envs, args.p_expert)
    except (ValueError, FileNotFoundError, RuntimeError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    gaps = [r["gap"] for r in rows if math.isfinite(r["gap"])]
    print(f"{spec}, {args.episodes} episodes per task: gap mean {sum(gaps) / max(len(gaps), 1):+.2f}, "
          f"tasks with gap >= 0.5: {sum(g >= 0.5 for g in gaps)} of {len(gaps)}, gap <= 0.1: "
          f"{sum(g <= 0.1 for g in gaps)}")
    if args.json:
        out = {"checkpoint": args.checkpoint, "checkpoint_frames": frames, "task_sampler": spec,
               "map_seed": cfg.training_map_seed, "episodes_per_task": args.episodes,
               "seed": args.seed, "p_expert": args.p_expert, "tasks": rows}
        write_atomic(args.json, json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
