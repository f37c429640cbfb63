"""How much of a checkpoint's loss is in its fatal queries? Evaluate it with an oracle that vetoes them.

For ``ours`` an episode ends with reward 0 when a query completes a belief branch that the truth did not
take (README "Semantics"). At the plateau most of these endings come after an Expert reading, on the light
branch's goal (``scripts/light_branch_goal.py``). This script asks which policy carries the loss: it runs
the checkpoint's own policies on its env with ``light_query_veto`` set to ``--threshold``
(:class:`~laqbl_rl.transforms.BeliefProgression`): a certain reading that would complete a branch of belief
below the threshold while the heaviest branch does not come true is void, as if the detector had not been
queried (the belief's own view, no hidden truth; ab readings are uncertain, so never void). Every decision
is the checkpoint's; the same episodes are run with the veto off and on.

* If the vetoed agent then completes its tasks (return near the scripted ``through``'s), its *action*
  policy goes where the reading says and the fatal part is the query policy's decision on the light
  branch's cell.
* If it still fails (timeouts instead of wrong-branch ends), the action policy is heading for the light
  branch itself.

Prints one JSON line per checkpoint and mode (``veto`` false/true) with ``laqbl_rl.evaluate``'s summary
(same episodes, same seed) and the vetoes per episode. Beyond the paper: a diagnostic, not a method.

    .venv/bin/python scripts/query_veto_oracle.py docs/checkpoints/fig3b_ours_seed0.pt --episodes 500 --p-expert 1.0
"""

from __future__ import annotations

import json

import torch
from _diagnostic_cli import diagnostic_parser, parse_diagnostic_args

from laqbl_rl.evaluate import _DEFAULT_LOSS, evaluate
from laqbl_rl.training.checkpoint import load_policy_for_eval
from laqbl_rl.transforms import belief_transform_of

KEYS = ("return_mean", "discounted_return_mean", "success_rate", "end/wrong_branch", "end/timeout",
        "reactivity_accuracy", "reactivity", "queries_mean", "expert/return_mean", "expert/through_after_ab",
        "expert/wrong_after_through", "beginner/return_mean", "beginner/switched_after_ab", "episode_length_mean")


def run(checkpoint: str, episodes: int, seed: int, num_envs: int, p_expert: float, veto: bool,
        threshold: float) -> dict:
    env, policy, _info = load_policy_for_eval(checkpoint, None, num_envs, seed, p_expert=p_expert,
                                              light_query_veto=threshold if veto else 0.0)
    summary = evaluate(env, policy, episodes, gamma=_DEFAULT_LOSS.gamma, discount=_DEFAULT_LOSS.discount, seed=seed)
    out = {"checkpoint": checkpoint, "veto": veto, "threshold": threshold, "p_expert": p_expert, "seed": seed,
           "episodes": summary.get("episodes", episodes)}
    out.update({k: summary[k] for k in KEYS if k in summary})
    out["vetoes_per_episode"] = belief_transform_of(env, "query_veto_oracle").vetoes / out["episodes"]
    return out


def main() -> None:
    p = diagnostic_parser(__doc__.split("\n\n")[0])
    p.add_argument("--threshold", type=float, default=0.5, help="veto queries that complete a branch below this weight")
    args = parse_diagnostic_args(p)
    if not 0.0 < args.threshold <= 1.0:
        p.error("--threshold must be in (0, 1]")
    torch.set_num_threads(1)
    for c in args.checkpoints:
        for veto in (False, True):
            print(json.dumps(run(c, args.episodes, args.seed, args.num_envs, args.p_expert, veto, args.threshold)),
                  flush=True)


if __name__ == "__main__":
    main()
