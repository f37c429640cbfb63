"""After a Beginner reading, does the agent carry a switch through once it has started one?

A diagnostic for issue #8 (beyond the paper). The advantage audit groups the episodes by how they *ended*
(``switched``: the other disjunct completed), so an episode that began to switch and then went back to a
branch goal counts as ``through``, and the first move's advantage in each group includes the luck of the
later moves. This script asks the question without that selection: for each ``--forced K``, the checkpoint's
policies act (sampled, as in training) except for the first K moves after an uncertain ab reading (largest
belief below ``--confidence``: the Beginner's 0.5/0.5), which the scripted ``reactive`` policy makes (heading
for the disjunct that uses neither a nor b); the query policy is the checkpoint's throughout. K = 0 is the
agent itself; a K that covers the whole switch (``--forced 1000``) is the switch executed by the script with
the agent's queries. Episodes are Beginner-only (``p_expert`` 0), on the training map, test seed; one JSON
line per K with the return, the discounted return (the training discount) and the share that switched.

``--backward event|goal`` sizes the guidance from the path's end instead (training's backward mode,
``collector.guided_switch_leave_from``): each ``--forced`` value is then L, the agent makes the last l moves
(l uniform in 0..L; 0: none), and the path ends at the next event (``event``: ``l``) or at the disjunct's
end (``goal``: ``l``, then ``c``). ``--backward goal --forced 0`` is ``--forced 1000``; ``--backward event
--forced 0`` walks the agent to ``l`` and leaves the rest to it.

If the switched share jumps at K = 1 or 2, the agent finishes a switch it has started and the choice is one
decision; if it rises only with K near the whole path, the agent does not know how to go on under a 0.5/0.5
belief and the switch is a chain of moves still to learn.

    .venv/bin/python scripts/forced_switch.py --checkpoint runs/ckpt_copies/depth2_seed1_1.8M.pt \
        --forced 0 1 2 4 1000 --episodes 500
"""

from __future__ import annotations

import argparse
import copy
import json

from laqbl_rl.evaluate import evaluate
from laqbl_rl.policies.scripted import ROUTES
from laqbl_rl.training import from_dict
from laqbl_rl.training.build import build_models, make_env_for
from laqbl_rl.training.checkpoint import load_checkpoint, load_models, sampling_policy
from laqbl_rl.training.guided import GUIDED_LEAVE_FROM, GuidedSwitch

REPORT = ("return_mean", "discounted_return_mean", "beginner/switched_after_ab", "beginner/queried_ab",
          "end/wrong_branch", "end/timeout", "queries_mean")


def forced(env, policy, k: int, confidence: float = 0.9, route: str = "direct",
           backward: str | None = None) -> GuidedSwitch:
    """``policy`` (a TensorDict module) in ``env``, except that the first ``k`` moves after every uncertain
    reading are the scripted reactive policy's: a guided switch (:class:`~laqbl_rl.training.guided.GuidedSwitch`)
    in every episode, of exactly ``k`` moves, on the script's ``route`` (``policies.scripted.ROUTES``); with
    ``backward`` (``event`` | ``goal``: ``GuidedSwitch``'s ``leave_from``) all but the path's last l moves, l
    uniform in 0..``k``. Its ``readings`` / ``guided_moves`` count what happened."""
    if backward is not None:
        return GuidedSwitch(env, policy, 1.0, max(k, 1), confidence, leave_max=k, route=route, leave_from=backward)
    return GuidedSwitch(env, policy, 1.0, k, confidence, min_moves=k, route=route)


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--checkpoint", required=True)
    p.add_argument("--forced", type=int, nargs="+", default=[0, 1, 2, 4, 1000],
                   help="moves after the reading made by the script (0: the agent alone)")
    p.add_argument("--episodes", type=int, default=500)
    p.add_argument("--num-envs", type=int, default=64)
    p.add_argument("--confidence", type=float, default=0.9)
    p.add_argument("--test-seed", type=int, default=10000)
    p.add_argument("--route", choices=ROUTES, default="direct",
                   help="the script's route (clear: round every event cell but its target's, as "
                        "collector.guided_switch_route=clear)")
    p.add_argument("--backward", choices=GUIDED_LEAVE_FROM, default=None,
                   help="each --forced value is L: the agent makes the last l (uniform 0..L) moves of the path to "
                        "the next event (event) or to the disjunct's end (goal)")
    a = p.parse_args(argv)
    if any(k < 0 for k in a.forced) or a.episodes < 1 or a.num_envs < 1:
        p.error("--forced values must be >= 0, --episodes and --num-envs >= 1")
    state = load_checkpoint(a.checkpoint)
    d = copy.deepcopy(state["config"])
    d["env"].update(num_envs=a.num_envs, p_expert=0.0, near_uncertain_start=0.0, random_start=False)
    d["collector"]["frames_per_batch"] = a.num_envs  # unused here; the config check wants a multiple
    cfg = from_dict(d)
    for k in a.forced:
        env = make_env_for(cfg, a.num_envs, a.test_seed, map_seed=cfg.training_map_seed)
        models = build_models(cfg, env)
        load_models(models, state, a.checkpoint)
        guided = forced(env, models.policy, k, a.confidence, a.route, a.backward)
        policy = sampling_policy(guided)  # the agent's draws sampled
        s = evaluate(env, policy, a.episodes, gamma=cfg.loss.gamma, discount=cfg.loss.discount, seed=a.test_seed)
        env.close()
        print(json.dumps({"checkpoint": a.checkpoint, "forced": k, "route": a.route, "backward": a.backward,
                          "episodes": a.episodes,
                          **{key: s.get(key) for key in REPORT}}), flush=True)


if __name__ == "__main__":
    main()
