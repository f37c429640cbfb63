"""The piping-inspection task of the LAQBL paper (Section VI.C) as a batched TorchRL environment.

The discrete MDP (positions on the 6x4 grid of viewpoints, labels, step counts) is the cell-grid code
shared with the grid world (:mod:`laqbl_rl.envs.cells`); only the observation, the hand camera's image,
needs SAPIEN: the ManiSkill3 scene of :mod:`laqbl_rl.envs.pipe_scene` (a Panda with a camera on its hand
in front of a pipe panel), rendered by :mod:`laqbl_rl.envs.pipe_render` after the Vulkan check of
:mod:`laqbl_rl.envs.vulkan`; the layout is :mod:`laqbl_rl.envs.pipe_layout`. This module imports
``mani_skill`` only when an env renders (``pip install -e '.[pipe]'`` and a Vulkan driver: ``make
setup-pipe``). The layout constants, the moves and the Vulkan check's public names are importable from
here too.
"""

from __future__ import annotations

import torch
from torchrl.data import Bounded, TensorSpec

from ..env_options import RENDER_MODES
from .cells import AB_CELL, DOWN, EMPTY, LEFT, RIGHT, STAY, UP, CellGridEnv, _is_int
from .pipe_layout import (
    EVENT_LAYOUT,
    EVENTS,
    GAUGE_CELL,
    GRID_COLS,
    GRID_ROWS,
    IMAGE_HEIGHT,
    IMAGE_WIDTH,
    N_CELLS,
    START_CELL,
)
from .pipe_render import make_renderer, render_cell_table
from .vulkan import VulkanDriverError, check_vulkan, default_render_backend, vulkan_fix_message

__all__ = [
    "DOWN",
    "EVENTS",
    "EVENT_LAYOUT",
    "GAUGE_CELL",
    "GRID_COLS",
    "GRID_ROWS",
    "IMAGE_HEIGHT",
    "IMAGE_WIDTH",
    "LEFT",
    "N_CELLS",
    "RENDER_MODES",
    "RIGHT",
    "START_CELL",
    "STAY",
    "UP",
    "PipeLTLEnv",
    "VulkanDriverError",
    "check_vulkan",
    "default_render_backend",
    "render_cell_table",
    "vulkan_fix_message",
]


# -- the TorchRL env -------------------------------------------------------------------------------------------
class PipeLTLEnv(CellGridEnv):
    """Piping inspection by a robot arm's hand camera on a 6x4 grid of viewpoints (paper Section VI.C).

    A Panda moves a camera mounted on its hand (``panda_hand_tcp``) over the centres of the 24 cells of
    a 6x4 grid in front of a panel with pipes; 10 cells hold an event (the pipe joints and fittings of
    :data:`EVENTS`), one cell holds the gauge, whose reading (``normal`` / ``abnormal``) is drawn per
    episode (probability 1/2 each), and 13 are empty (:data:`EVENT_LAYOUT`; fixed, unlike the grid's
    random maps, as in the paper: "10 propositions are fixed on the grid"). The interface is the grid
    env's (:class:`~laqbl_rl.envs.grid.GridLTLEnv`), so the same transforms, task samplers and scripted
    policies run on it; the gauge plays the grid's ``ab`` cell.

    =============================  =======================================================================
    Observation (``observation``)  uint8 ``[B, 3, 60, 80]``: the hand camera's RGB image (channels first)
                                   at the agent's cell. The gauge cell's image shows the needle in the
                                   green (normal) or red (abnormal) zone: the true event is visible to
                                   the policy's CNN, unlike the grid's image (the paper's task does the
                                   same: the observation is the camera image).
    Labels (``labels``)            bool ``[B, 12]``: L(s), the propositions true at the agent's cell
                                   (after reset: the start cell, empty). At most one; the gauge cell
                                   gives the episode's reading, ``normal`` or ``abnormal``.
    Step count (``step_count``)    int64 ``[B, 1]``: env steps taken this episode (every step counts).
    Action (``action``)            int64 ``[B]``, ``Categorical(5)``: 0 up, 1 right, 2 down, 3 left, 4 stay
                                   (for query steps; the policies choose among the 4 moves).
    Transition                     Deterministic. Borders are walls: a move off the grid stays in place
                                   (``toroidal = False``: an arm cannot wrap round).
    Reward (``reward``)            float32 ``[B, 1]``, always 0 (transforms add the task's reward).
    Termination                    ``terminated`` is always False in the base env (transforms end episodes).
    Truncation                     ``truncated`` = ``done`` = True when ``step_count`` reaches ``max_steps``
                                   (default 200).
    Options                        ``num_envs`` (B), ``seed``, ``max_steps``, ``device``, ``render``
                                   (``"live"`` | ``"cache"``, below), ``num_workers`` (render processes
                                   for ``"live"``; 0 renders in this process), ``map_seed`` (accepted for
                                   the grid's interface; the layout is fixed, so it changes nothing).
    =============================  =======================================================================

    **Rendering.** ``render="live"`` (default) runs the real pipeline at every step: for each env that
    stepped, the arm is moved to its cell (joint positions from IK solved once per cell), the gauge
    needle set to its episode's reading, and the hand camera rendered (robot links hidden: the camera
    never sees them). With ``num_workers=0`` one ManiSkill scene in this process renders the B envs one
    after another (it is shared by every env of the process); with ``num_workers=N > 0`` the renders are
    spread over N spawned worker processes, each holding one ManiSkill scene (ManiSkill's CPU backend
    runs one env per process; scripts that create such an env need an ``if __name__ == "__main__":``
    guard). ``render="cache"`` renders the 24 cells x 2 gauge readings once at start-up (per process,
    memoised: :func:`render_cell_table`) and then looks the images up. This is exact, not an
    approximation: the scene is static and a viewpoint is fully set by ``set_qpos``, so an image is a
    function of (cell, reading) alone (tests/test_pipe_env.py checks cached == live images).

    **State** for scripted policies, transforms and tests, as in the grid env: :attr:`event_map` (int64
    ``[B, 4, 6]``: the proposition index 2..11 of each event cell, ``EMPTY = -1``, ``AB_CELL = -2`` at the
    gauge), :attr:`agent_pos` (int64 ``[B, 2]``, (row, col)), :attr:`group_truth` (int64 ``[B, 1]``: 0 =
    normal or 1 = abnormal this episode). New tensors replace them when they change.

    **Batching.** ``batch_size = [num_envs]``; ``_reset`` honours a ``"_reset"`` mask and ``_step`` a
    ``"_step"`` mask (unmasked envs neither move, count nor re-render). It counts steps itself: do not add
    TorchRL's ``StepCounter``. Call :meth:`close` to end worker processes (they are daemons, and end with
    this process anyway).
    """

    propositions = ("normal", "abnormal") + EVENTS
    uncertain_groups = (("normal", "abnormal"),)
    toroidal = False  #: borders are walls
    grid_rows, grid_cols = GRID_ROWS, GRID_COLS

    def __init__(
        self,
        num_envs: int = 1,
        seed: int | None = 0,
        max_steps: int = 200,
        device: torch.device | str = "cpu",
        render: str = "live",
        num_workers: int = 0,
        map_seed: int | None = None,
        scene_kwargs: dict | None = None,
    ) -> None:
        super().__init__(num_envs, seed, max_steps, device, map_seed)
        if render not in RENDER_MODES:
            raise ValueError(f"render must be one of {RENDER_MODES}, got {render!r}")
        if not _is_int(num_workers) or num_workers < 0:
            raise ValueError(f"num_workers must be an int >= 0, got {num_workers!r}")
        self.render_mode, self.num_workers = render, int(num_workers)
        self.scene_kwargs = dict(scene_kwargs or {})
        self._build_tables()
        self._build_cells()
        self._renderer = None
        self._table = None
        if render == "cache":
            self._table = render_cell_table(self.num_workers, self.scene_kwargs).to(self.device)
        else:
            self._renderer = make_renderer(self.num_workers, self.scene_kwargs)
        self._obs = torch.zeros(self.num_envs, 3, IMAGE_HEIGHT, IMAGE_WIDTH, dtype=torch.uint8, device=self.device)
        self.set_seed(seed)

    # -- construction -------------------------------------------------------------------------------------
    def _build_tables(self) -> None:
        props = self.propositions
        layout = torch.full((GRID_ROWS, GRID_COLS), EMPTY, dtype=torch.int64)
        for name, (r, c) in EVENT_LAYOUT.items():
            layout[r, c] = props.index(name)
        layout[GAUGE_CELL] = AB_CELL
        if layout[START_CELL] != EMPTY:
            raise ValueError(f"the start cell {START_CELL} must be empty")
        self._layout = layout
        self._start_cell = START_CELL[0] * GRID_COLS + START_CELL[1]

    def _observation_spec(self) -> TensorSpec:
        shape = (self.num_envs, 3, IMAGE_HEIGHT, IMAGE_WIDTH)
        return Bounded(0, 255, shape=shape, dtype=torch.uint8, device=self.device)

    # -- public state --------------------------------------------------------------------------------------
    @property
    def gauge_abnormal(self) -> torch.Tensor:
        """bool [B]: the gauge reads abnormal this episode."""
        return self._group_truth[:, 0] == self.propositions.index("abnormal")

    # -- images --------------------------------------------------------------------------------------------
    def _images(self, rows: torch.Tensor) -> torch.Tensor:
        """uint8 [n, 3, 60, 80]: the camera images of the envs ``rows`` (bool [B]) at their cells."""
        cells, abnormal = self._cell[rows], self.gauge_abnormal[rows]
        if self._table is not None:
            return self._table[abnormal.long(), cells]
        images = self._renderer.render(cells.tolist(), abnormal.tolist())
        return torch.from_numpy(images).permute(0, 3, 1, 2).to(self.device)

    def _update_images(self, rows: torch.Tensor) -> None:
        if bool(rows.all()):
            self._obs = self._images(rows)
        elif bool(rows.any()):
            obs = self._obs.clone()
            obs[rows] = self._images(rows)
            self._obs = obs

    # -- the hooks of CellGridEnv -------------------------------------------------------------------------
    def _new_maps(self) -> None:
        self.event_map = self._layout.to(self.device).expand(self.num_envs, -1, -1).clone()

    def _observation(self) -> torch.Tensor:
        return self._obs

    def _refresh(self, rows: torch.Tensor) -> None:
        self._update_images(rows)

    def close(self, *, raise_if_closed: bool = True):
        renderer = self.__dict__.get("_renderer")
        if renderer is not None:
            renderer.close()
            self._renderer = None
        return super().close(raise_if_closed=raise_if_closed)
