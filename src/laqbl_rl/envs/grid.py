"""The 7x7 event grid of the LAQBL paper (Section V.A-V.B), as a batched TorchRL environment.

Only the base MDP lives here: map, moves, labeling function and episode length. The LTL instruction,
the uncertain event detector, query steps and the reward are added by transforms.
"""

from __future__ import annotations

import functools

import torch
from torchrl.data import Bounded, TensorSpec

from laqbl_rl.envs.cells import (  # noqa: F401 - the cell codes and moves, importable from here too
    AB_CELL,
    DOWN,
    EMPTY,
    LEFT,
    MOVES,
    NUM_MOVES,
    RIGHT,
    STAY,
    UP,
    CellGridEnv,
)

GRID_SIZE = 7  #: side of the square map
CENTRE = GRID_SIZE // 2  #: the agent's start row and column: (3, 3); never an event cell
CELLS_PER_UNCERTAIN_GROUP = 2  #: how many cells each uncertain group (the "ab" cell) occupies


class GridLTLEnv(CellGridEnv):
    """LetterWorld-style 7x7 grid with 10 unique events and one uncertain "ab" event placed twice.

    The map of the paper's grid experiments (Sections V.A-V.B): the events ``c``..``l`` each occupy one
    cell, and the special ``ab`` cell occupies two cells; at an ``ab`` cell the agent satisfies ``a`` or
    ``b``, drawn once per episode (probability 1/2 each, the same for both ``ab`` cells). The agent starts
    at the centre ``(3, 3)``, which never holds an event (``random_start=True``: on a uniformly drawn empty
    cell of its map, drawn at each reset: exploring starts, beyond the paper; ``near_uncertain_start=q``:
    with probability q per episode, on a uniformly drawn empty cell beside an ``ab`` cell instead, so
    that the reading and the choice after it come within a move, beyond the paper).

    =============================  =======================================================================
    Observation (``observation``)  float32 ``[B, 13, 7, 7]`` in {0, 1}: channels 0..11 = the events in the
                                   order of :attr:`propositions` (an ``ab`` cell sets both channel 0 (a)
                                   and channel 1 (b): the image never reveals the episode's true event),
                                   channel 12 = the agent (one-hot). LTL2Action's 7x7x13 image, channels
                                   first for ``Conv2d``. With ``agent_centric=True`` the map is rolled
                                   (on the torus) so that the agent's cell is the centre pixel (3, 3):
                                   the event at cell (r, c) appears at ((r - ar + 3) % 7, (c - ac + 3)
                                   % 7) for the agent at (ar, ac), and channel 12 is always the centre
                                   (LTL2Action's ``use_agent_centric_view``, the view of its LetterWorld
                                   experiments, ``Letter-7x7-v3``; :func:`agent_centric_view`).
    Labels (``labels``)            bool ``[B, 12]``: the labeling function L(s), the propositions true at
                                   the agent's cell (after reset: the start cell, which is empty; after a
                                   step: the cell reached). At most one is true; an ``ab`` cell gives the
                                   episode's true event (a or b). Hidden state for rewards and the
                                   detector, not an input of the paper's policies.
    Step count (``step_count``)    int64 ``[B, 1]``: env steps taken this episode (every step counts).
    Action (``action``)            int64 ``[B]``, ``Categorical(5)``: 0 up, 1 right, 2 down, 3 left,
                                   4 stay. ``stay`` exists so that query steps (added later by a
                                   transform) can leave the agent in place; the paper's action policies
                                   only choose among the 4 moves (0..3, see ``NUM_MOVES``).
    Transition                     Deterministic. Borders are toroidal: a move off an edge wraps to the
                                   opposite edge, as in LTL2Action's LetterEnv, whose grid the paper
                                   reuses (and the map-rejection rule below is defined for that
                                   topology: with walls, other maps would be rejected).
    Reward (``reward``)            float32 ``[B, 1]``, always 0: the reward is a transform's business.
    Termination                    ``terminated`` is always False in the base env (transforms end episodes
                                   on formula success/failure or a failed query).
    Truncation                     ``truncated`` = ``done`` = True when ``step_count`` reaches
                                   ``max_steps`` (default 200, the paper's episode length). Stepping on
                                   without a reset keeps counting (outside the spec's bound).
    Options                        ``num_envs`` (B), ``seed``, ``max_steps``, ``new_map_each_episode``,
                                   ``device``, ``map_seed`` (draw the fixed map from this seed alone, so
                                   that collector workers seeded differently, and evaluation with fresh
                                   episode seeds, share the training map), ``random_start`` (each episode
                                   starts on a random empty cell; default the centre), ``agent_centric``
                                   (the observation centred on the agent, above; default False, the
                                   fixed map view), ``near_uncertain_start`` (probability of starting
                                   beside an ``ab`` cell, :func:`beside_uncertain_cells`; default 0).
    =============================  =======================================================================

    **Maps.** Event locations are random per seed and fixed for the env's lifetime (the paper: "randomized
    for each seed"): the map is drawn from the env's own ``torch.Generator`` right after seeding, so it is a
    function of the seed, and all B envs share it. ``set_seed(s)`` (also called by the constructor)
    therefore redraws the map; give every worker of a collector the same seed to keep one map. With
    ``new_map_each_episode=True`` every reset of an env draws a fresh map for that env (so the B envs'
    maps differ). A drawn map is rejected and redrawn unless every cell is reachable from the start
    through empty cells, i.e. by a path whose intermediate cells hold no event (LTL2Action's rule: its
    flood fill expands only empty cells and requires all 49 cells to be reached; in particular every event
    can be reached without passing over another event).

    :attr:`event_map` (int64 ``[B, 7, 7]``) holds each cell's event: the proposition index (2..11 for
    c..l), ``EMPTY = -1`` or ``AB_CELL = -2`` (uncertain group ``g`` is ``-2 - g``). :attr:`group_truth`
    (int64 ``[B, G]``) is the proposition index each uncertain group stands for in the current episode and
    :attr:`agent_pos` (int64 ``[B, 2]``) the agent's (row, col). They are meant for scripted policies,
    transforms and tests; new tensors replace them when they change (no in-place writes), so a reference
    kept by a caller is a stable snapshot.

    **Batching.** ``batch_size = [num_envs]``; ``_step`` and ``_reset`` are vectorised. ``_reset`` honours
    a ``"_reset"`` mask ``[B, 1]`` (only masked envs restart; the rest keep their state) and ``_step`` a
    ``"_step"`` mask ``[B, 1]`` (written by ``rollout(break_when_any_done=False, break_when_all_done=True)``:
    unmasked envs neither move nor count).
    The env counts steps and truncates by itself: do not add TorchRL's ``StepCounter`` on top (it would
    write the same ``step_count`` key).
    """

    propositions = ("a", "b", "c", "d", "e", "f", "g", "h", "i", "j", "k", "l")
    uncertain_groups = (("a", "b"),)
    toroidal = True  #: moves wrap round the borders
    grid_rows = grid_cols = GRID_SIZE

    def __init__(
        self,
        num_envs: int = 1,
        seed: int | None = 0,
        max_steps: int = 200,
        new_map_each_episode: bool = False,
        device: torch.device | str = "cpu",
        map_seed: int | None = None,
        random_start: bool = False,
        agent_centric: bool = False,
        near_uncertain_start: float = 0.0,
    ) -> None:
        if not isinstance(random_start, bool):
            raise TypeError(f"random_start must be a bool, got {random_start!r}")
        if isinstance(near_uncertain_start, bool) or not isinstance(near_uncertain_start, (int, float)) \
                or not 0.0 <= near_uncertain_start <= 1.0:
            raise ValueError(f"near_uncertain_start must be a probability in [0, 1], got {near_uncertain_start!r} "
                             "(0: every episode starts at the centre, or on random_start's cell)")
        self.near_uncertain_start = float(near_uncertain_start)
        if not isinstance(agent_centric, bool):
            raise TypeError(f"agent_centric must be a bool, got {agent_centric!r}")
        self.random_start = random_start
        self.agent_centric = agent_centric
        super().__init__(num_envs, seed, max_steps, device, map_seed)
        if map_seed is not None and new_map_each_episode:
            raise ValueError("map_seed fixes one map; it cannot be combined with new_map_each_episode=True")
        if not isinstance(new_map_each_episode, bool):
            raise TypeError(f"new_map_each_episode must be a bool, got {new_map_each_episode!r}")
        self.new_map_each_episode = new_map_each_episode
        self._build_tables()
        self._build_cells()
        self.set_seed(seed)

    # -- construction ---------------------------------------------------------------------------------
    def _build_tables(self) -> None:
        props, groups = self.propositions, self.uncertain_groups
        in_group = {p for group in groups for p in group}
        if len(in_group) != sum(len(group) for group in groups) or not in_group <= set(props):
            raise ValueError(f"uncertain_groups {groups} must be disjoint subsets of {props}")
        unique = [props.index(p) for p in props if p not in in_group]
        codes = unique + [-2 - g for g in range(len(groups)) for _ in range(CELLS_PER_UNCERTAIN_GROUP)]
        n_cells = GRID_SIZE * GRID_SIZE
        if len(codes) > n_cells - 1:
            raise ValueError(f"{len(codes)} event cells do not fit on a {GRID_SIZE}x{GRID_SIZE} map")
        self._codes = torch.tensor(codes, dtype=torch.int64)  # the event of each placed cell
        centre = CENTRE * GRID_SIZE + CENTRE
        self._free_cells = torch.tensor([c for c in range(n_cells) if c != centre], dtype=torch.int64)
        # channel membership of each code, indexed by code + offset (offset maps the lowest code to 0)
        self._code_offset = 1 + len(groups)
        membership = torch.zeros(self._code_offset + len(props), len(props), dtype=torch.bool)
        for p in unique:
            membership[p + self._code_offset, p] = True
        for g, group in enumerate(groups):
            for p in group:
                membership[-2 - g + self._code_offset, props.index(p)] = True
        self._membership = membership.to(self.device)
        self._agent_planes = torch.eye(n_cells, dtype=torch.float32, device=self.device)  # row = cell
        self._start_cell = centre

    def _observation_spec(self) -> TensorSpec:
        B, P, S = self.num_envs, len(self.propositions), GRID_SIZE
        return Bounded(0.0, 1.0, shape=(B, P + 1, S, S), dtype=torch.float32, device=self.device)

    # -- maps -----------------------------------------------------------------------------------------
    @staticmethod
    def _valid_maps(maps: torch.Tensor) -> torch.Tensor:
        """bool [N]: every cell reachable from the centre by a path whose intermediate cells are empty.

        Vectorised flood fill on the torus: only reached *empty* cells spread to their 4 neighbours.
        """
        empty = maps == EMPTY
        reached = torch.zeros_like(empty)
        reached[:, CENTRE, CENTRE] = True
        while True:
            src = reached & empty
            grown = (
                reached
                | src.roll(1, 1)
                | src.roll(-1, 1)
                | src.roll(1, 2)
                | src.roll(-1, 2)
            )
            if torch.equal(grown, reached):
                return reached.flatten(1).all(1)
            reached = grown

    def _draw_maps(self, n: int) -> torch.Tensor:
        """int64 [n, 7, 7]: n valid maps from the env's generator (batched rejection sampling)."""
        S, k_codes = GRID_SIZE, self._codes.numel()
        out = torch.empty(n, S, S, dtype=torch.int64)
        todo = torch.arange(n)
        while todo.numel() > 0:
            k = todo.numel()
            order = torch.rand(k, self._free_cells.numel(), generator=self._rng).argsort(dim=1)
            cells = self._free_cells[order[:, :k_codes]]
            maps = torch.full((k, S * S), EMPTY, dtype=torch.int64)
            maps.scatter_(1, cells, self._codes.expand(k, -1))
            maps = maps.view(k, S, S)
            ok = self._valid_maps(maps)
            out[todo[ok]] = maps[ok]
            todo = todo[~ok]
        return out.to(self.device)

    def _channels(self, maps: torch.Tensor) -> torch.Tensor:
        """float32 [n, 12, 7, 7]: the event channels of the observation for the given maps."""
        return self._membership[maps + self._code_offset].permute(0, 3, 1, 2).to(torch.float32)

    # -- the hooks of CellGridEnv ---------------------------------------------------------------------
    def _new_maps(self) -> None:
        B = self.num_envs
        if self.new_map_each_episode:
            self.event_map = self._draw_maps(B)
        elif self.map_seed is None:
            self.event_map = self._draw_maps(1).expand(B, -1, -1).clone()
        else:  # the map is a function of map_seed alone; the seed drives only the episodes
            episode_rng = self._rng
            self._rng = torch.Generator(device="cpu").manual_seed(self.map_seed)
            self.event_map = self._draw_maps(1).expand(B, -1, -1).clone()
            self._rng = episode_rng
        self._event_obs = self._channels(self.event_map)

    def _redraw_maps(self, rows: torch.Tensor, n: int) -> None:
        if self.new_map_each_episode:
            event_map = self.event_map.clone()
            event_map[rows] = self._draw_maps(n)
            self.event_map = event_map
            event_obs = self._event_obs.clone()
            event_obs[rows] = self._channels(event_map[rows])
            self._event_obs = event_obs

    def _start_cells(self) -> torch.Tensor:
        if not self.random_start:
            cells = super()._start_cells()
        else:
            empty = (self.event_map.reshape(self.num_envs, -1) == EMPTY).to(torch.float32)  # the centre is empty
            cells = torch.multinomial(empty, 1, generator=self._rng).squeeze(1).to(self.device)
        if self.near_uncertain_start > 0.0:
            beside = beside_uncertain_cells(self.event_map).reshape(self.num_envs, -1).to(torch.float32).cpu()
            near = torch.multinomial(beside, 1, generator=self._rng).squeeze(1).to(self.device)
            drawn = (torch.rand(self.num_envs, generator=self._rng) < self.near_uncertain_start).to(self.device)
            cells = torch.where(drawn, near, cells)
        return cells

    def _observation(self) -> torch.Tensor:
        if self.agent_centric:
            return agent_centric_view(self._event_obs, self._cell)
        B, S = self.num_envs, GRID_SIZE
        agent = self._agent_planes[self._cell].view(B, 1, S, S)
        return torch.cat([self._event_obs, agent], dim=1)


def beside_uncertain_cells(maps: torch.Tensor) -> torch.Tensor:
    """bool ``[n, S, S]``: the empty cells of each map ``[n, S, S]`` (toroidal) that are a 4-neighbour of an
    uncertain cell (an ``ab`` cell, code <= ``AB_CELL``). A valid map (:meth:`GridLTLEnv._valid_maps`) has at
    least one in every row: each ``ab`` cell is reached from the centre through empty cells, so one of its
    neighbours is empty."""
    uncertain = maps <= AB_CELL
    neighbour = (uncertain.roll(1, 1) | uncertain.roll(-1, 1) | uncertain.roll(1, 2) | uncertain.roll(-1, 2))
    return neighbour & (maps == EMPTY)


@functools.lru_cache(maxsize=8)
def _centric_index(size: int, device: str) -> torch.Tensor:
    """int64 [size*size, size*size]: row = the agent's cell; entry j = the map cell shown at pixel j."""
    r = torch.arange(size, device=device)
    # pixel (i, j) with the agent at (ar, ac) shows map cell ((i + ar - centre) % size, (j + ac - centre) % size);
    # shifted[a, i] = (i + a - centre) % size serves rows (a = ar) and columns (a = ac) alike
    shifted = (r.view(size, 1) + r.view(1, size) - size // 2) % size
    cell = shifted.view(size, 1, size, 1) * size + shifted.view(1, size, 1, size)  # [ar, ac, i, j]
    return cell.reshape(size * size, size * size)


def agent_centric_view(event_obs: torch.Tensor, cell: torch.Tensor) -> torch.Tensor:
    """The agent-centric observation float ``[B, P + 1, S, S]`` of a toroidal square map.

    ``event_obs`` float ``[B, P, S, S]`` (the event channels of the fixed view), ``cell`` int64 ``[B]`` the
    agent's cell (row-major, ``row * S + col``). The map is rolled so that the agent's cell is the centre
    pixel ``(S // 2, S // 2)``: pixel ``(i, j)`` shows map cell ``((i + ar - S//2) % S, (j + ac - S//2) % S)``;
    the last channel is the agent, one-hot at the centre. ``S`` must be odd (a centre pixel)."""
    B, P, S, S2 = event_obs.shape
    if S != S2 or S % 2 == 0:
        raise ValueError(f"the agent-centric view needs an odd square map, got {S}x{S2}")
    index = _centric_index(S, str(event_obs.device))[cell]  # [B, S*S]
    events = event_obs.reshape(B, P, S * S).gather(2, index.unsqueeze(1).expand(B, P, S * S))
    agent = torch.zeros(B, 1, S * S, dtype=event_obs.dtype, device=event_obs.device)
    agent[:, 0, (S // 2) * S + S // 2] = 1.0
    return torch.cat([events, agent], dim=1).view(B, P + 1, S, S)
