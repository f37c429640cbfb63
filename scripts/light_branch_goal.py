"""After an Expert reading at an ab cell, which branch's goal does the agent walk onto first?

At the first query on an ab cell that reaches the belief, the reading favours one proposition of the
uncertain group (the higher O(p)) and leaves a little weight on the other. From the formula held just before
that query (the heaviest branch; for LTL2Action, its single most-likely formula) this script forms the two
branches the reading splits it into, ``heavy`` = prog(favoured) and ``light`` = prog(other), and walks both
along every cell the agent then *moves onto*, queried or not (the labeling function's propositions; ab
cells are skipped, since their true proposition would advance the light branch's other half). Each
such episode is counted by what came true first:

* ``heavy_first``: the favoured branch's goal (the agent followed the reading);
* ``light_first``: the light branch's goal (it went the way the reading argues against). For ``ours`` this
  ends the episode with reward 0 if the agent queries there (README "Semantics": a branch with positive
  belief completed); for LTL2Action nothing happens, its formula does not hold the light branch;
* ``both``: the same step completed both: the other disjunct, which both branches keep (the switch);
* ``neither``: the episode ended first (timeout, a query failure).

The same counts for both methods say whether the agent *chooses* between the reading's branches, whatever
the method does when it steps onto the light branch's goal. One JSON line per checkpoint.

    .venv/bin/python scripts/light_branch_goal.py docs/checkpoints/fig3b_ours_seed0.pt \
        docs/checkpoints/fig3b_ltl2action_seed0.pt --episodes 500
"""

from __future__ import annotations

import json
from collections import Counter

import torch
from _diagnostic_cli import diagnostic_parser, parse_diagnostic_args

from laqbl_rl import keys
from laqbl_rl.ltl import TRUE, progress
from laqbl_rl.methods import MOVE_PHASE
from laqbl_rl.training.checkpoint import load_policy_for_eval
from laqbl_rl.transforms import belief_transform_of

OUTCOMES = ("heavy_first", "light_first", "both", "neither")


def split(formula, favoured: str, other: str) -> tuple:
    """``(heavy, light)``: ``formula`` progressed by the reading's favoured proposition and by the other one."""
    return progress(formula, frozenset({favoured})), progress(formula, frozenset({other}))


def advance(pair: tuple, cell: frozenset) -> tuple[str | None, tuple | None]:
    """Walk ``(heavy, light)`` onto a cell with propositions ``cell``: ``(outcome, None)`` once either is
    ``true`` (``heavy_first``, ``light_first`` or ``both``), else ``(None, (heavy', light'))``."""
    heavy, light = (progress(f, cell) for f in pair)
    if heavy is TRUE and light is TRUE:
        return "both", None
    if heavy is TRUE or light is TRUE:
        return ("heavy_first" if heavy is TRUE else "light_first"), None
    return None, (heavy, light)


def count(checkpoint: str, episodes: int, seed: int, num_envs: int, p_expert: float) -> dict:
    """The counts of :data:`OUTCOMES` over the episodes with an ab query (module docstring)."""
    torch.manual_seed(seed)
    env, policy, _info = load_policy_for_eval(checkpoint, None, num_envs, seed, p_expert=p_expert)
    progression = belief_transform_of(env)
    if progression is None:
        raise SystemExit(f"{checkpoint}: its env keeps no LTL progression (no BeliefProgression in the stack)")
    props = progression.propositions
    counts: Counter = Counter()
    walking: list[tuple | None] = [None] * num_envs  # (heavy, light) progressed along the cells stepped on
    read: list[bool] = [False] * num_envs  # this episode's first ab reading has been seen
    quota = -(-episodes // num_envs)
    done_per_env = [0] * num_envs
    td = env.reset()
    with torch.no_grad():
        while min(done_per_env) < quota:
            # the formula before this step, where a first reading may come (branches() renders and sorts)
            before = [ep.belief.branches()[0][0] if walking[i] is None and not read[i] else None
                      for i, ep in enumerate(progression.episodes)]
            phase = td.get(keys.PHASE, None)
            moved = [True] * num_envs if phase is None else (phase.reshape(-1) == MOVE_PHASE).tolist()
            td, next_root = env.step_and_maybe_reset(policy(td))
            nxt = td.get("next")
            labels = nxt.get(keys.LABELS).tolist()
            queried = nxt.get(keys.QUERIED).reshape(-1).tolist()
            uncertain = nxt.get(keys.UNCERTAIN_CELL).reshape(-1).tolist()
            evidence = nxt.get(keys.EVIDENCE).tolist()
            done = nxt.get(keys.DONE).reshape(-1).tolist()
            for i in range(num_envs):
                cell = frozenset(q for q, on in zip(props, labels[i]) if on)
                if walking[i] is not None and moved[i] and not uncertain[i]:
                    outcome, walking[i] = advance(walking[i], cell)
                    if outcome is not None and done_per_env[i] < quota:
                        counts[outcome] += 1
                elif walking[i] is None and queried[i] and uncertain[i] and not read[i]:
                    read[i] = True
                    ranked = sorted((o, q) for q, o in zip(props, evidence[i][: len(props)]) if o > 0.0)
                    if len(ranked) >= 2:
                        favoured, other = ranked[-1][1], ranked[-2][1]
                        walking[i] = split(before[i], favoured, other)
                if done[i]:
                    if walking[i] is not None and done_per_env[i] < quota:
                        counts["neither"] += 1
                    walking[i], read[i] = None, False
                    done_per_env[i] += 1
            td = next_root
    n = sum(counts[k] for k in OUTCOMES)
    out = {"checkpoint": checkpoint, "episodes": sum(min(d, quota) for d in done_per_env), "p_expert": p_expert,
           "seed": seed, "with_ab_reading": n, **{k: counts[k] for k in OUTCOMES}}
    went = counts["heavy_first"] + counts["light_first"]
    out["light_share_of_through"] = counts["light_first"] / went if went else float("nan")
    return out


def main() -> None:
    args = parse_diagnostic_args(diagnostic_parser(__doc__.split("\n\n")[0]))
    torch.set_num_threads(1)
    for c in args.checkpoints:
        print(json.dumps(count(c, args.episodes, args.seed, args.num_envs, args.p_expert)), flush=True)


if __name__ == "__main__":
    main()
