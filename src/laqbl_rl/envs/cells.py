"""Discrete dynamics shared by the cell-grid environments (``GridLTLEnv``, ``PipeLTLEnv``).

Both envs keep, per env, the agent's flat cell index ``_cell`` [B], the labels of every cell
``_cell_labels`` [B, cells, P], the step counter ``_step_count`` [B, 1] and a move table
``_next_cell`` [cells, actions]; they differ in their maps and observations. This mixin holds the
part that is the same: partial-reset masks, moves with TorchRL's ``_step`` mask, and the output
tensordict (labels, step count, truncation at ``max_steps``).
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase

from laqbl_rl.keys import ACTION, DONE, LABELS, OBSERVATION, STEP_COUNT, TERMINATED, TRUNCATED

__all__ = ["CellMoves"]


class CellMoves:
    """Mixin for a batched ``EnvBase`` with the attributes listed in the module docstring; ``grid_cols``
    is the number of columns of its cell grid (flat cell = row * grid_cols + col)."""

    grid_cols: int

    @property
    def agent_pos(self) -> torch.Tensor:
        """int64 [B, 2]: the agent's (row, col) in every env (a new tensor at each call)."""
        return torch.stack([self._cell // self.grid_cols, self._cell % self.grid_cols], dim=1)

    def _reset_rows(self, tensordict: TensorDictBase | None) -> torch.Tensor:
        """bool [B]: the envs a ``_reset`` call restarts (its ``_reset`` mask, or all of them)."""
        mask = None if tensordict is None else tensordict.get("_reset", None)
        if mask is None:
            return torch.ones(self.num_envs, dtype=torch.bool, device=self.device)
        return mask.reshape(self.num_envs).to(self.device)

    def _move(self, tensordict: TensorDictBase) -> torch.Tensor:
        """Apply the actions (only where TorchRL's ``_step`` mask allows); returns that mask [B]."""
        cell = self._next_cell[self._cell, tensordict.get(ACTION).reshape(self.num_envs)]
        partial = tensordict.get("_step", None)
        if partial is None:
            self._cell = cell
            self._step_count = self._step_count + 1
            return torch.ones(self.num_envs, dtype=torch.bool, device=self.device)
        active = partial.reshape(self.num_envs).to(self.device)
        self._cell = torch.where(active, cell, self._cell)
        self._step_count = self._step_count + active.unsqueeze(1).to(torch.int64)
        return active

    def _cell_tensordict(self, observation: torch.Tensor) -> TensorDict:
        """The env's output: observation, labels at the agent's cell, step count, done flags."""
        truncated = self._step_count >= self.max_steps
        out = {
            OBSERVATION: observation,
            LABELS: self._cell_labels[self._arange, self._cell],
            STEP_COUNT: self._step_count.clone(),
            DONE: truncated,
            TERMINATED: torch.zeros_like(truncated),
            TRUNCATED: truncated.clone(),
        }
        return TensorDict(out, batch_size=self.batch_size, device=self.device)
