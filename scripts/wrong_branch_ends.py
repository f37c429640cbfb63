"""Why does a checkpoint's episode end on a believed branch that the truth did not take?

Runs ``--episodes`` evaluation episodes (test seed ``--seed``, the checkpoint's env settings, ``--p-expert``,
default 1.0: an Expert only; each of the ``--num-envs`` envs runs an equal quota, as ``laqbl_rl.evaluate``
does, so short episodes are not over-counted) and, for each *wrong-branch* end (a branch of the belief
completed, the truth did not, reward 0: the termination rule of README "Semantics"), looks at the belief
just before that step and at the propositions of the cell where the agent queried:

* ``dominant_helped``: the query there progressed the heaviest branch (its formula changed), i.e. a query
  policy that queries only where the most likely branch moves on would also have queried there;
* ``dominant_not_helped``: it did not: the query only served branches of lower weight, one of which then
  completed. A query policy that skipped such cells would not have ended these episodes.

Prints a JSON summary (counts, shares of all episodes, the mean weight of the completed branches) and, with
``--examples N``, N example ends (cell propositions, the belief before the step, the completed branches).

    .venv/bin/python scripts/wrong_branch_ends.py --checkpoint docs/checkpoints/fig3b_ours_seed0.pt --episodes 500
"""

from __future__ import annotations

import json
from collections import Counter

import torch
from _diagnostic_cli import diagnostic_parser, parse_diagnostic_args

from laqbl_rl import keys
from laqbl_rl.ltl import TRUE, progress
from laqbl_rl.training.checkpoint import load_policy_for_eval
from laqbl_rl.transforms import belief_transform_of


def main() -> None:
    p = diagnostic_parser(__doc__.split("\n\n")[0], many_checkpoints=False)
    p.add_argument("--examples", type=int, default=0)
    args = parse_diagnostic_args(p)
    torch.set_num_threads(1)
    torch.manual_seed(args.seed)  # the policy's action draws: the same command gives the same counts
    env, policy, _info = load_policy_for_eval(args.checkpoint, None, args.num_envs, args.seed, p_expert=args.p_expert)
    progression = belief_transform_of(env)
    if progression is None or progression.most_likely:
        p.error(f"{args.checkpoint}: its method keeps no belief over branches (most likely progression or none)")
    props = progression.propositions
    counts, weights, examples = Counter(), [], []
    quota = -(-args.episodes // args.num_envs)
    done_per_env = [0] * args.num_envs
    td = env.reset()
    with torch.no_grad():
        while min(done_per_env) < quota:
            before = [ep.belief.branches() for ep in progression.episodes]  # (psi, u, b), heaviest first
            td, next_root = env.step_and_maybe_reset(policy(td))
            nxt = td.get("next")
            for i in nxt.get(keys.DONE).reshape(-1).nonzero().reshape(-1).tolist():
                if done_per_env[i] >= quota:
                    continue
                done_per_env[i] += 1
                if bool(nxt.get(keys.SUCCESS)[i]):
                    counts["truth_completed"] += 1
                    continue
                if bool(nxt.get(keys.QUERY_FAILED)[i]) or bool(nxt.get(keys.TRUNCATED).reshape(-1)[i]):
                    counts["query_failure_or_timeout"] += 1
                    continue
                cell = frozenset(q for q, on in zip(props, nxt.get(keys.LABELS)[i].tolist()) if on)
                dominant = before[i][0][0]
                helped = progress(dominant, cell) is not dominant
                counts["dominant_helped" if helped else "dominant_not_helped"] += 1
                completed = [(str(f), round(w, 3)) for f, _u, w in before[i] if progress(f, cell) is TRUE]
                weights.append(sum(w for _f, w in completed))
                if len(examples) < args.examples:
                    examples.append({"cell": sorted(cell), "belief": [(str(f), round(w, 3)) for f, _u, w in before[i]],
                                     "completed": completed})
            td = next_root
    episodes = sum(done_per_env)
    wrong = counts["dominant_helped"] + counts["dominant_not_helped"]
    out = {"checkpoint": args.checkpoint, "episodes": episodes, "p_expert": args.p_expert, "seed": args.seed,
           **{k: counts[k] for k in ("truth_completed", "query_failure_or_timeout", "dominant_helped",
                                     "dominant_not_helped")},
           "wrong_branch_share": wrong / episodes,
           "dominant_not_helped_share_of_wrong": counts["dominant_not_helped"] / wrong if wrong else 0.0,
           "completed_weight_mean": sum(weights) / len(weights) if weights else 0.0}
    print(json.dumps(out, indent=1))
    for e in examples:
        print(json.dumps(e))


if __name__ == "__main__":
    main()
