"""Small helpers shared by the transforms."""

from __future__ import annotations

import torch


def reset_mask(tensordict, batch: int) -> torch.Tensor:
    """Which envs a ``_reset`` call resets: the ``_reset`` entry (any shape [B, ...]) or all of them."""
    r = None if tensordict is None else tensordict.get("_reset", None)
    if r is None:
        return torch.ones(batch, dtype=torch.bool)
    return r.reshape(batch, -1).any(-1)
