"""``LabelingFunction``: give any TorchRL env the ``labels`` entry the other transforms read
(paper Section III.B: the labeling function L: S -> {0,1}^P).

Either a lookup ``table`` (bool [n_states, P], for envs with a discrete state such as gymnasium's
toy-text envs) or a vectorised callable ``fn(observation [B, ...]) -> bool [B, P]``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import torch
from torchrl.data import Binary, Composite
from torchrl.envs.transforms import Transform

from .. import keys

__all__ = ["LabelingFunction"]


class LabelingFunction(Transform):
    """Writes ``labels`` (bool [B,P]) from ``in_key`` at reset and at every step.

    Args:
        propositions: the proposition names (columns of ``labels``).
        table: bool/int [n_states, P]; ``labels = table[state]`` where the state is the observation's index,
            or its argmax when the observation is one-hot (last dim == n_states, as GymEnv writes Discrete).
        fn: alternatively a vectorised function from the observation to bool [B, P].
        in_key: the observation entry to read (default ``observation``).
    """

    def __init__(self, propositions: Sequence[str], table: torch.Tensor | None = None,
                 fn: Callable[[torch.Tensor], torch.Tensor] | None = None, in_key: str = keys.OBSERVATION):
        super().__init__(in_keys=[in_key], out_keys=[keys.LABELS])
        if (table is None) == (fn is None):
            raise ValueError("LabelingFunction needs exactly one of table= or fn=")
        self.propositions = tuple(propositions)
        if table is not None:
            table = torch.as_tensor(table).bool()
            if table.ndim != 2 or table.shape[1] != len(self.propositions):
                raise ValueError(f"table must be [n_states, {len(self.propositions)}], got {tuple(table.shape)}")
        self.table = table
        self.fn = fn
        self.in_key = in_key

    def label(self, obs: torch.Tensor) -> torch.Tensor:
        if self.fn is not None:
            out = torch.as_tensor(self.fn(obs)).bool()
        else:
            n_states = self.table.shape[0]
            if obs.ndim >= 1 and obs.shape[-1] == n_states and n_states > 1:
                idx = obs.argmax(-1)  # one-hot encoded (bool, int or float)
            else:
                idx = obs.squeeze(-1) if obs.ndim >= 2 and obs.shape[-1] == 1 else obs
            out = self.table[idx.long().reshape(-1)].reshape(*idx.shape, len(self.propositions))
        return out

    def _call(self, next_tensordict):
        next_tensordict.set(keys.LABELS, self.label(next_tensordict.get(self.in_key)))
        return next_tensordict

    def _reset(self, tensordict, tensordict_reset):
        return self._call(tensordict_reset)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        shape = observation_spec.shape
        observation_spec[keys.LABELS] = Binary(n=len(self.propositions), shape=(*shape, len(self.propositions)),
                                               dtype=torch.bool)
        return observation_spec
