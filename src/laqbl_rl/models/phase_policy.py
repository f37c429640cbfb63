"""``PhaseGatedPolicy``: what the collector runs for two actors that take turns (paper Section V.A:
pi^a acts on move steps, pi^q on query steps).

A TorchRL collector needs every action key at every step, but only one actor's output matters at a
step. This module runs each actor only on the rows of the batch in its phase (``phase`` key) and
writes zeros (action 0, log-prob 0, logits 0) in the other rows, which the losses never read (each
actor is trained on its own phase only). It halves the collection cost of ``TensorDictSequential(pi^a,
pi^q)`` and writes the same keys.
"""

from __future__ import annotations

import torch
from tensordict.nn import TensorDictModuleBase

from .. import keys

__all__ = ["PhaseGatedPolicy"]


class PhaseGatedPolicy(TensorDictModuleBase):
    """Args: ``actors``: ``{phase: ProbabilisticActor}`` (``{MOVE_PHASE: pi^a, QUERY_PHASE: pi^q}``,
    :mod:`laqbl_rl.methods`); ``n_actions``: ``{phase: number of actions}`` (the logits' size written in
    the rows of the other phases)."""

    def __init__(self, actors: dict[int, torch.nn.Module], n_actions: dict[int, int]):
        super().__init__()
        self.phases = sorted(actors)
        self.actors = torch.nn.ModuleList(actors[p] for p in self.phases)
        self.n_actions = [n_actions[p] for p in self.phases]
        self.in_keys = sorted({k for a in self.actors for k in a.in_keys} | {keys.PHASE}, key=str)
        self.out_keys = [k for a in self.actors for k in a.out_keys]

    def forward(self, tensordict):
        phase = tensordict.get(keys.PHASE)
        for p, actor, n in zip(self.phases, self.actors, self.n_actions):
            rows = phase == p
            if bool(rows.all()):
                actor(tensordict)
                continue
            sub = tensordict[rows]
            if sub.numel():
                actor(sub)
            for key in actor.out_keys:
                if sub.numel():
                    value = sub.get(key)
                    full = torch.zeros((*phase.shape, *value.shape[1:]), dtype=value.dtype, device=value.device)
                    full[rows] = value
                else:
                    full = self._default(key, phase.shape, n).to(phase.device)
                tensordict.set(key, full)
        return tensordict

    @staticmethod
    def _default(key, shape, n):
        name = key if isinstance(key, str) else key[-1]
        if name.endswith("_logits"):
            return torch.zeros(*shape, n)
        if name.endswith("_log_prob"):
            return torch.zeros(shape)
        return torch.zeros(shape, dtype=torch.long)
