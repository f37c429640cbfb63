"""A hand-made batch [2, 6] of alternating move / query steps with two guided moves, and a stand-in learner whose
critic says 0, for the tests of how the trainer hands the guided moves to decision_point_gae."""

import torch
from tensordict import TensorDict

from laqbl_rl import keys
from laqbl_rl.training.guided import GUIDED


def guided_phase_batch() -> tuple[TensorDict, torch.Tensor, torch.Tensor]:
    """``(batch, phase, guided)``: phase 0 (move) / 1 (query) in turn, moves (0, 2) and (1, 4) guided."""
    b, t = 2, 6
    phase = torch.tensor([[0, 1] * 3] * b)
    guided = torch.zeros(b, t, dtype=torch.bool)
    guided[0, 2] = guided[1, 4] = True
    batch = TensorDict({keys.PHASE: phase, GUIDED: guided, "next": TensorDict(
        {keys.REWARD: torch.zeros(b, t, 1), keys.DONE: torch.zeros(b, t, 1, dtype=torch.bool),
         keys.PHASE: 1 - phase}, [b, t])}, [b, t])
    return batch, phase, guided


class ZeroCriticLearner:
    """What ``trainer._advantages`` reads of a learner: ``key``, ``phase``, ``trunk.in_keys`` and ``value``."""

    trunk = type("T", (), {"in_keys": [keys.PHASE]})()

    def __init__(self, key: str, phase: int):
        self.key, self.phase = key, phase

    def value(self, td):
        return td.set(f"{self.key}_value", torch.zeros(td.shape[0], 1))
