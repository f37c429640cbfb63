"""The base class of the cell-grid environments (``GridLTLEnv``, ``PipeLTLEnv``): what they share.

Both are batched TorchRL envs over a grid of cells with the same interface: per env, the agent's flat
cell index ``_cell`` [B] (row * grid_cols + col), the event code of every cell ``event_map`` [B, rows,
cols] (:data:`EMPTY`, a proposition index, or ``-2 - g`` for uncertain group ``g``), the labels of every
cell ``_cell_labels`` [B, cells, P], the episode's truth of each uncertain group ``group_truth`` [B, G]
and the step counter ``_step_count`` [B, 1]; the moves of :data:`MOVES` (toroidal or walled borders);
the specs (observation, ``labels``, ``step_count``, ``Categorical(5)`` action, reward, done flags);
constructor checks and seeding; partial-reset masks, moves with TorchRL's ``_step`` mask, and the
output tensordict (truncation at ``max_steps``). A subclass supplies its map (:meth:`_new_maps`), its
observation (:meth:`_observation_spec`, :meth:`_observation`) and optionally :meth:`_refresh` (the
pipe re-renders the envs that moved or reset).
"""

from __future__ import annotations

import numbers

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Binary, Bounded, Categorical, Composite, TensorSpec, Unbounded
from torchrl.envs import EnvBase

from laqbl_rl.keys import ACTION, DONE, LABELS, OBSERVATION, REWARD, STEP_COUNT, TERMINATED, TRUNCATED

__all__ = ["AB_CELL", "DOWN", "EMPTY", "LEFT", "MOVES", "NUM_MOVES", "RIGHT", "STAY", "UP", "CellGridEnv"]

EMPTY = -1  #: ``event_map`` value of a cell without event
AB_CELL = -2  #: ``event_map`` value of uncertain group 0 (the grid's "ab" cell, the pipe's gauge); group g: ``-2 - g``

#: (d_row, d_col) of each action; row 0 is the top row of the image, column 0 its left column.
MOVES = ((-1, 0), (0, 1), (1, 0), (0, -1), (0, 0))
UP, RIGHT, DOWN, LEFT, STAY = range(len(MOVES))
NUM_MOVES = 4  #: the paper's policies choose among actions 0..3 only; 4 (stay) is for query steps


def _is_int(x) -> bool:
    return isinstance(x, numbers.Integral) and not isinstance(x, bool)


class CellGridEnv(EnvBase):
    """Base of a batched cell-grid env (module docstring). Class attributes of a subclass:
    ``propositions``, ``uncertain_groups``, ``toroidal``, ``grid_rows``, ``grid_cols``; it calls
    ``super().__init__`` (checks, batch, generator), builds ``_start_cell`` and its own tables, then
    :meth:`_build_cells` and finally ``self.set_seed(seed)``."""

    propositions: tuple[str, ...]
    uncertain_groups: tuple[tuple[str, ...], ...]
    toroidal: bool  #: moves wrap round the borders (else the borders are walls)
    grid_rows: int
    grid_cols: int

    def __init__(self, num_envs: int, seed: int | None, max_steps: int, device: torch.device | str,
                 map_seed: int | None) -> None:
        if not _is_int(num_envs) or num_envs < 1:
            raise ValueError(f"num_envs must be an int >= 1, got {num_envs!r}")
        if not _is_int(max_steps) or max_steps < 1:
            raise ValueError(f"max_steps must be an int >= 1, got {max_steps!r}")
        if seed is not None and not _is_int(seed):
            raise TypeError(f"seed must be an int or None, got {seed!r}")
        if map_seed is not None and not _is_int(map_seed):
            raise TypeError(f"map_seed must be an int or None, got {map_seed!r}")
        super().__init__(device=torch.device(device), batch_size=torch.Size([int(num_envs)]))
        self.num_envs, self.max_steps = int(num_envs), int(max_steps)
        self.map_seed = None if map_seed is None else int(map_seed)
        self._arange = torch.arange(self.num_envs, device=self.device)
        self._rng = torch.Generator(device="cpu")  # draws happen on the CPU, results move to self.device

    # -- construction ---------------------------------------------------------------------------------
    def _build_cells(self) -> None:
        """The move table, the uncertain groups' members and the specs."""
        rows, cols = self.grid_rows, self.grid_cols
        n_cells = rows * cols
        r, c = torch.arange(n_cells) // cols, torch.arange(n_cells) % cols
        moves = torch.tensor(MOVES, dtype=torch.int64)
        nxt_r, nxt_c = r[:, None] + moves[None, :, 0], c[:, None] + moves[None, :, 1]
        if self.toroidal:  # wrap round the torus
            nxt_r, nxt_c = nxt_r % rows, nxt_c % cols
        else:  # walls: stay in the grid
            nxt_r, nxt_c = nxt_r.clamp(0, rows - 1), nxt_c.clamp(0, cols - 1)
        self._next_cell = (nxt_r * cols + nxt_c).to(self.device)  # int64 [cells, 5]: the cell reached
        props = self.propositions
        self._group_members = [torch.tensor([props.index(p) for p in group]) for group in self.uncertain_groups]
        self._make_specs()

    def _observation_spec(self) -> TensorSpec:
        """The spec of ``observation`` (batch dim first)."""
        raise NotImplementedError

    def _make_specs(self) -> None:
        B, P, dev = self.num_envs, len(self.propositions), self.device
        self.full_observation_spec = Composite(
            {
                OBSERVATION: self._observation_spec(),
                LABELS: Binary(n=P, shape=(B, P), dtype=torch.bool, device=dev),
                STEP_COUNT: Bounded(0, self.max_steps, shape=(B, 1), dtype=torch.int64, device=dev),
            },
            shape=(B,), device=dev,
        )
        self.full_action_spec = Composite(
            {ACTION: Categorical(len(MOVES), shape=(B,), dtype=torch.int64, device=dev)}, shape=(B,), device=dev
        )
        self.full_reward_spec = Composite(
            {REWARD: Unbounded(shape=(B, 1), dtype=torch.float32, device=dev)}, shape=(B,), device=dev
        )
        self.full_done_spec = Composite(
            {key: Categorical(2, shape=(B, 1), dtype=torch.bool, device=dev) for key in (DONE, TERMINATED, TRUNCATED)},
            shape=(B,), device=dev,
        )

    # -- labels and truth -----------------------------------------------------------------------------
    def _cell_labels_of(self, maps: torch.Tensor, truth: torch.Tensor) -> torch.Tensor:
        """bool [n, cells, P]: the labels at every cell, given the maps [n, rows, cols] and the episodes'
        group truth [n, G]."""
        code = maps.flatten(1)  # [n, cells]
        group = (-2 - code).clamp(min=0)
        event = torch.where(code <= AB_CELL, truth.gather(1, group), code)  # -1 = no event
        onehot = torch.nn.functional.one_hot(event.clamp(min=0), len(self.propositions)).bool()
        return onehot & (event >= 0).unsqueeze(-1)

    def _draw_truth(self, n: int) -> torch.Tensor:
        """int64 [n, G]: for each uncertain group, the proposition it stands for this episode."""
        cols = [
            members[torch.randint(len(members), (n,), generator=self._rng)]
            for members in self._group_members
        ]
        return torch.stack(cols, dim=1).to(self.device)

    @property
    def group_truth(self) -> torch.Tensor:
        """int64 [B, G]: the proposition index each uncertain group stands for this episode."""
        return self._group_truth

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

    # -- hooks of a subclass --------------------------------------------------------------------------
    def _new_maps(self) -> None:
        """At seeding: set ``event_map`` [B, rows, cols] (and what the observation derives from it)."""
        raise NotImplementedError

    def _redraw_maps(self, rows: torch.Tensor, n: int) -> None:
        """At a reset of the ``n`` envs ``rows`` (bool [B]): new maps, if the env draws them per episode."""

    def _observation(self) -> torch.Tensor:
        """The observation of every env, [B, ...]."""
        raise NotImplementedError

    def _start_cells(self) -> torch.Tensor:
        """int64 [B]: where each env would start an episode now (reset uses the restarted rows' entries);
        default ``_start_cell`` for all."""
        return torch.full((self.num_envs,), self._start_cell, dtype=torch.int64, device=self.device)

    def _refresh(self, rows: torch.Tensor) -> None:
        """After the envs ``rows`` (bool [B]) moved or reset, before the observation is read."""

    # -- EnvBase --------------------------------------------------------------------------------------
    def _set_seed(self, seed: int | None) -> None:
        if seed is None:
            seed = int(torch.randint(0, 2**62, (), dtype=torch.int64).item())
        self._rng.manual_seed(int(seed))
        B = self.num_envs
        self._new_maps()
        self._group_truth = self._draw_truth(B)
        self._cell_labels = self._cell_labels_of(self.event_map, self._group_truth)
        self._cell = torch.full((B,), self._start_cell, dtype=torch.int64, device=self.device)
        self._step_count = torch.zeros(B, 1, dtype=torch.int64, device=self.device)

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        rows = self._reset_rows(tensordict)
        n = int(rows.sum().item())
        if n > 0:
            self._redraw_maps(rows, n)
            truth = self._group_truth.clone()
            truth[rows] = self._draw_truth(n)
            self._group_truth = truth
            cell_labels = self._cell_labels.clone()
            cell_labels[rows] = self._cell_labels_of(self.event_map[rows], truth[rows])
            self._cell_labels = cell_labels
            self._cell = torch.where(rows, self._start_cells(), self._cell)
            self._step_count = torch.where(rows.unsqueeze(1), 0, self._step_count)
            self._refresh(rows)
        return self._cell_tensordict(self._observation())

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        self._refresh(self._move(tensordict))
        out = self._cell_tensordict(self._observation())
        out.set(REWARD, torch.zeros(self.num_envs, 1, dtype=torch.float32, device=self.device))
        return out
