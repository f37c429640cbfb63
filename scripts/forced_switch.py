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

from laqbl_rl import keys
from laqbl_rl.evaluate import evaluate
from laqbl_rl.methods import MOVE_PHASE
from laqbl_rl.policies.scripted import ScriptedPolicy, sequences
from laqbl_rl.training import from_dict
from laqbl_rl.training.build import build_models, make_env_for
from laqbl_rl.training.checkpoint import load_checkpoint, load_models, sampling_policy

REPORT = ("return_mean", "discounted_return_mean", "beginner/switched_after_ab", "beginner/queried_ab",
          "end/wrong_branch", "end/timeout", "queries_mean")


class ForcedSwitch:
    """``td -> td``: ``learned`` everywhere, except that the first ``k`` moves after an uncertain reading are
    the scripted reactive policy's (per env; the count restarts with each episode)."""

    def __init__(self, env, learned, k: int, confidence: float):
        self.env, self.learned, self.k, self.confidence = env, learned, k, confidence
        self.script = ScriptedPolicy(env, "reactive", confidence)
        b = env.batch_size[0]
        self.left = [0] * b  # forced moves still to make
        self.seen = [False] * b  # this episode's uncertain reading has been seen
        self.readings = self.forced_moves = 0  # uncertain readings seen, moves made by the script (all envs)

    def _uncertain(self, i: int) -> bool:
        psi, u, w = self.script.belief.episodes[i].belief.branches()[0]
        started = not u.is_constant and any(s[0] not in self.script.uncertain for s in sequences(u))
        return started and w < self.confidence

    def __call__(self, td):
        td = self.learned(td)
        phase = td.get(keys.PHASE).reshape(-1).tolist()
        steps = td.get(keys.STEP_COUNT).reshape(-1).tolist()
        action = td.get(keys.ACTION).clone()
        pos = self.script.base.agent_pos
        for i, ph in enumerate(phase):
            if steps[i] == 0:  # a new episode
                self.left[i], self.seen[i] = 0, False
            if ph != MOVE_PHASE:
                continue
            if not self.seen[i] and self._uncertain(i):
                self.seen[i], self.left[i] = True, self.k
                self.readings += 1
            if self.left[i] > 0:
                cells = self.script._cells(i, self.script._target(i))
                action[i] = self.script._move(pos[i], cells)
                self.left[i] -= 1
                self.forced_moves += 1
        td.set(keys.ACTION, action)
        return td


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--checkpoint", required=True)
    p.add_argument("--forced", type=int, nargs="+", default=[0, 1, 2, 4, 1000],
                   help="moves after the reading made by the script (0: the agent alone)")
    p.add_argument("--episodes", type=int, default=500)
    p.add_argument("--num-envs", type=int, default=64)
    p.add_argument("--confidence", type=float, default=0.9)
    p.add_argument("--test-seed", type=int, default=10000)
    a = p.parse_args(argv)
    if any(k < 0 for k in a.forced) or a.episodes < 1 or a.num_envs < 1:
        p.error("--forced values must be >= 0, --episodes and --num-envs >= 1")
    state = load_checkpoint(a.checkpoint)
    d = copy.deepcopy(state["config"])
    d["env"].update(num_envs=a.num_envs, p_expert=0.0, near_uncertain_start=0.0, random_start=False)
    d["collector"]["frames_per_batch"] = a.num_envs  # unused here; the config check wants a multiple
    cfg = from_dict(d)
    for k in a.forced:
        env = make_env_for(cfg, a.num_envs, a.test_seed, map_seed=cfg.seed)
        models = build_models(cfg, env)
        load_models(models, state, a.checkpoint)
        policy = ForcedSwitch(env, sampling_policy(models.policy), k, a.confidence)
        s = evaluate(env, policy, a.episodes, gamma=cfg.loss.gamma, discount=cfg.loss.discount, seed=a.test_seed)
        env.close()
        print(json.dumps({"checkpoint": a.checkpoint, "forced": k, "episodes": a.episodes,
                          **{key: s.get(key) for key in REPORT}}), flush=True)


if __name__ == "__main__":
    main()
