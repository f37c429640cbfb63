"""``ConfidenceGatedHead`` (beyond the paper): an actor head with a second copy of itself for the decisions
taken under an uncertain belief.

Why (docs/reactivity_log.md, "Where PPO's steps go, from the clone"): the reactive choice after a Beginner
reading is ~3% of the action decisions, and every PPO update, whatever episodes it learned from, blurs it
while it sharpens the other 97%. With one head, the updates of those 97% move the very weights that make the
rare choice. Here a decision whose belief's largest weight ``max_psi b(psi)`` is below ``threshold`` (0.5
after a Beginner reading of a two-way split) is made by ``uncertain``; every other decision by ``certain``.
Each copy gets gradient only from its own decisions (the trunk is still shared).

Input: the trunk's features ``[*, F]`` whose last column is the belief's largest weight (the trunk's
``belief_confidence`` feature, :class:`~laqbl_rl.models.actor_critic.StateBeliefEncoder`). Output: the
logits of the head chosen per row.

Warm start: a state dict of a plain head (a checkpoint trained without this option, e.g. a clone of a
scripted policy) loads into both copies, so the gated policy starts as exactly that policy.
"""

from __future__ import annotations

import copy

import torch
from torch import nn

__all__ = ["ConfidenceGatedHead"]

_COPIES = ("certain.", "uncertain.")


class ConfidenceGatedHead(nn.Module):
    """Args: ``head``: the plain head (becomes ``certain``; ``uncertain`` starts as a copy of it);
    ``threshold``: rows with confidence (the last feature) below it use ``uncertain``."""

    def __init__(self, head: nn.Module, threshold: float):
        super().__init__()
        if not 0.0 < threshold <= 1.0:
            raise ValueError(f"threshold must be in (0, 1] (a belief weight), got {threshold}")
        self.certain = head
        self.uncertain = copy.deepcopy(head)
        self.threshold = float(threshold)
        self._register_load_state_dict_pre_hook(_load_plain_head)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        unsure = (features[..., -1:] < self.threshold).to(features.dtype)
        # both copies on every row, then the row's own: the other copy's output gets zero gradient
        return self.certain(features) * (1.0 - unsure) + self.uncertain(features) * unsure


def _load_plain_head(state_dict, prefix, *_args) -> None:
    """A plain head's entries (``<prefix>0.weight``, ...) go to both copies, when the dict has no copy's own."""
    own = [k for k in state_dict if k.startswith(prefix)]
    if not own or any(k[len(prefix):].startswith(_COPIES) for k in own):
        return
    for k in own:
        value = state_dict.pop(k)
        rest = k[len(prefix):]
        state_dict[prefix + "certain." + rest] = value
        state_dict[prefix + "uncertain." + rest] = value.clone()
