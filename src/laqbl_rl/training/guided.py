"""Guided switches and approaches (beyond the paper, a training aid for issue #8): the scripted reactive policy
makes the first moves of some switches after a Beginner reading (and, optionally, of the walk to the ab cell and
of the continuation after an Expert's reading), and PPO learns from the agent's own moves after them.

Why: ``scripts/forced_switch.py`` finds that an agent which follows the Expert's reading does not carry a switch
through once started: with the first 1 / 2 / 3 / 5 moves after a Beginner reading made for it, it completes
the other disjunct in 14% / 24% / 34% / 55% of the episodes, and only with the whole path made for it in 80%
(docs/reactivity_log.md). So a single move towards the other disjunct is worth nothing to it, and the
switch is a chain of moves to learn at states it rarely visits: after a Beginner reading, some way along the
path to the other disjunct. A guided prefix puts it there (a restart distribution along the path, as
learning from a demonstration's states does), and the moves it then makes itself are ordinary on-policy
samples.

Two ways to size a guided episode's guidance:

* ``prefix`` (``leave_max=None``): the script makes the first 1..``max_moves`` moves after the reading.
* ``backward`` (``leave_max=L``): the script walks the switch until the agent is ``l`` moves from the other
  disjunct's first event (``l`` uniform in 0..``L``; no guided move where the path is ``l`` moves or shorter), so
  the agent makes the path's last ``l`` moves itself. The trainer grows ``L`` from 0 over training
  (``collector.guided_switch_mode=backward``): the chain is learned from its end backwards, as learning from
  a demonstration's last states first does (Salimans and Chen 2018, "Learning Montezuma's Revenge from a
  single demonstration"), and once ``L`` passes the path's length most readings are the agent's own.
  ``leave_from`` says which path: ``event`` (default) the path to the next event only (after a Beginner
  reading on the Fig. 5 task, to ``l``; the walk from there to ``c`` is always the agent's), ``goal`` the whole
  rest of the disjunct (to ``l``, then to ``c``: :meth:`~laqbl_rl.policies.ScriptedPolicy.goal_distance`), so
  that ``l = 0`` is the whole switch walked by the script and the chain's last moves are the task's last.

Guided approaches (``approach_prob`` > 0, ``collector.guided_approach_prob``): the same backward guidance for
the walk to the ab cell, for an agent that has settled on the other disjunct before it learned what a query
there is worth (on rung 1, six of fourteen maps' seeds: docs/reactivity_log.md). At an episode's start, with
probability ``approach_prob``, the script walks towards the nearest ab cell until the agent is ``l`` moves from
it (``l`` uniform in 0..``approach_leave_max``, which the trainer grows from 0 as ``L``); the agent then moves,
and its query policy decides, itself. A Beginner reading after it may start a guided switch as above.

``after="any"`` (default ``beginner``) guides after an Expert's reading as well (largest weight below 1: the
script then walks the branch the reading favours, the reactive policy's continuation), so that with the
approaches every stage of the scripted reactive episode is guided backward; prefix and backward sizes apply
alike, ``prob`` to every reading.

``route`` is the script's (:class:`~laqbl_rl.policies.ScriptedPolicy`): ``clear`` walks round every cell with an
event but the target's, since the agent's query policy runs on each cell the script walks and a query on
another disjunct's cell may end the episode.

:class:`GuidedSwitch` wraps the collector's policy. On every move step it lets the policy act, then, in an
env whose belief has just become uncertain (largest weight below ``confidence``: an ab reading by the
Beginner; an Expert's 0.95 / 0.05 is not), it draws once per episode whether to guide (probability ``prob``)
and how many moves (above); those moves are replaced by the scripted reactive
policy's (:class:`~laqbl_rl.policies.ScriptedPolicy`, which knows the map) and marked ``guided`` (bool
``[B]``). The query policy is never guided. The trainer leaves the guided moves out of the action actor's
decisions (:func:`~laqbl_rl.training.trainer._advantages`): to the actor they are env transitions, as the
query steps are, so its preceding decision (the move onto the ab cell) is credited with what happens until
its next own decision. Evaluation never guides.
"""

from __future__ import annotations

import random

import torch
from tensordict.nn import TensorDictModuleBase

from .. import keys
from ..methods import MOVE_PHASE

__all__ = ["GUIDED", "GUIDED_AFTER", "GUIDED_LEAVE_FROM", "GuidedSwitch", "leave_schedule"]

GUIDED_AFTER = ("beginner", "any")  #: which ab readings start a guided switch
GUIDED_LEAVE_FROM = ("event", "goal")  #: backward mode: l counts moves to the next event, or to the disjunct's end
_READ = 1.0 - 1e-4  #: below this largest belief weight, an ab reading has split the belief (Expert 0.95 / 0.05)
GUIDED = "guided"  #: bool [B]: this step's move was made by the scripted reactive policy (a guided switch)


def leave_schedule(frames: int, final: int, over: int) -> int:
    """Backward mode's bound L on the moves left to the agent after ``frames`` frames: ``final * frames /
    over`` rounded down, linear from 0 to ``final`` (reached at ``over`` frames, then kept; ``over`` 0: at once)."""
    return final if over <= 0 or frames >= over else final * frames // over


class GuidedSwitch(TensorDictModuleBase):
    """``policy`` (a TensorDict module writing ``action`` and ``query``) with guided switches in ``env`` (the
    in-process env it acts in: the script reads its map, agent and belief). ``prob`` in [0, 1]; a guided
    episode's moves are uniform in ``min_moves``..``max_moves`` (``0 <= min_moves <= max_moves``; equal: a
    fixed count, as ``scripts/forced_switch.py`` uses), or, with ``leave_max`` (an int >= 0, which the caller
    may change between rollouts), all but the last ``l`` moves of the scripted path, ``l`` uniform in
    0..``leave_max`` (then ``max_moves``/``min_moves`` are unused); ``confidence`` the Beginner/Expert threshold
    on the largest belief weight, ``seed`` the draws; ``approach_prob`` in [0, 1] and ``approach_leave_max`` >= 0
    (which the caller may change between rollouts) the guided approaches, ``route`` the script's route (module
    docstring), ``after`` which readings start a switch (``beginner`` | ``any``, module docstring). The
    counters ``readings``, ``approaches`` and ``guided_moves`` count the readings seen (of that kind), the
    episodes with a guided approach and the moves guided, over all envs."""

    def __init__(self, env, policy, prob: float, max_moves: int, confidence: float = 0.9, seed: int = 0,
                 min_moves: int = 1, leave_max: int | None = None, approach_prob: float = 0.0,
                 approach_leave_max: int = 0, route: str = "direct", after: str = "beginner",
                 leave_from: str = "event"):
        super().__init__()
        from ..policies import ScriptedPolicy  # the policies import the methods and transforms only

        if not 0.0 <= prob <= 1.0 or not 0 <= min_moves <= max_moves:
            raise ValueError(f"GuidedSwitch needs prob in [0, 1] and 0 <= min_moves <= max_moves, got {prob}, "
                             f"{min_moves}, {max_moves}")
        if leave_max is not None and leave_max < 0:
            raise ValueError(f"GuidedSwitch needs leave_max >= 0 (moves left to the agent) or None, got {leave_max}")
        if not 0.0 <= approach_prob <= 1.0 or approach_leave_max < 0:
            raise ValueError(f"GuidedSwitch needs approach_prob in [0, 1] and approach_leave_max >= 0, got "
                             f"{approach_prob}, {approach_leave_max}")
        if after not in GUIDED_AFTER:
            raise ValueError(f"GuidedSwitch after={after!r} is unknown; choose one of {GUIDED_AFTER}")
        if leave_from not in GUIDED_LEAVE_FROM:
            raise ValueError(f"GuidedSwitch leave_from={leave_from!r} is unknown; choose one of {GUIDED_LEAVE_FROM}")
        self.leave_from = leave_from
        self.threshold = confidence if after == "beginner" else _READ
        self.leave_max = leave_max
        self.approach_prob, self.approach_leave_max = approach_prob, approach_leave_max
        self.policy, self.prob, self.confidence = policy, prob, confidence
        self.min_moves, self.max_moves = min_moves, max_moves
        self.script = ScriptedPolicy(env, "reactive", confidence, route=route)
        self.in_keys = list(dict.fromkeys([*policy.in_keys, keys.PHASE, keys.STEP_COUNT, keys.BELIEF_WEIGHTS]))
        self.out_keys = [*policy.out_keys, GUIDED]
        b = env.batch_size[0]
        self._left = [0] * b  # guided moves still to make, per env
        self._seen = [False] * b  # this episode's uncertain reading has been seen
        self._approach: list[int | None] = [None] * b  # a guided approach's l, until its first move step
        self._rng = random.Random(seed)
        self.readings = self.approaches = self.guided_moves = 0

    def forward(self, td):
        td = self.policy(td)
        b = td.batch_size[0]
        guided = torch.zeros(b, dtype=torch.bool)
        move = (td.get(keys.PHASE).reshape(b) == MOVE_PHASE).tolist()
        fresh = (td.get(keys.STEP_COUNT).reshape(b) == 0).tolist()
        uncertain = (td.get(keys.BELIEF_WEIGHTS).max(-1).values < self.threshold).reshape(b).tolist()
        action = None
        for i in range(b):
            if fresh[i]:
                self._left[i], self._seen[i], self._approach[i] = 0, False, None
                if self.approach_prob > 0 and self._rng.random() < self.approach_prob:
                    self._approach[i] = self._rng.randint(0, self.approach_leave_max)
                    self.approaches += 1
            if not move[i]:
                continue
            if self._approach[i] is not None:  # the episode's first move step: the walk to the ab cell
                path = self.script.distance(i, self.script.base.agent_pos[i])
                self._left[i], self._approach[i] = max(0, path - self._approach[i]), None
            if uncertain[i] and not self._seen[i]:
                self._seen[i] = True
                self.readings += 1
                if self._rng.random() < self.prob:
                    if self.leave_max is None:
                        self._left[i] = self._rng.randint(self.min_moves, self.max_moves)
                    else:  # backward: the agent makes the path's last l moves
                        pos_i = self.script.base.agent_pos[i]
                        path = (self.script.goal_distance(i, pos_i) if self.leave_from == "goal"
                                else self.script.distance(i, pos_i))
                        self._left[i] = max(0, path - self._rng.randint(0, self.leave_max))
            if self._left[i] > 0:
                if action is None:
                    action, pos = td.get(keys.ACTION).clone(), self.script.base.agent_pos
                action[i] = self.script.move(i, pos[i])
                self._left[i] -= 1
                self.guided_moves += 1
                guided[i] = True
        if action is not None:
            td.set(keys.ACTION, action)
        td.set(GUIDED, guided.to(td.device))
        return td
