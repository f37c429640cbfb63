"""Scripted reference policies for the paper's task space (Section V.B.1, Fig. 4).

They know the map (the base env's ``event_map`` and ``agent_pos``) and read the agent's belief (the
:class:`~laqbl_rl.transforms.BeliefProgression` state: what a learning agent sees as tensors), never
the truth. They query only on the cell whose event they are heading for.

===============  =======================================================================================
``through``      go to the nearest ab cell, query, then follow the most likely branch of the uncertain
                 disjunction (behaviour i). Expected return with p_expert=0.5, r~=0.4:
                 0.5 * 0.95 * 1.4 + 0.5 * 0.5 * 1.4 = 1.015
``avoid``        complete the disjunct that uses neither a nor b (behaviour ii): return 1.0
``reactive``     through, then after the ab query: continue if the detector was confident (max belief
                 >= ``confidence``, default 0.9: the Expert), else avoid: 0.5 * 1.33 + 0.5 * 1.0 = 1.165
``switch``       go to the nearest ab cell, query, then avoid whatever the reading: return 1.0, in more
                 steps than ``avoid`` (the reading is never used; the drift of the rung-2 agents:
                 docs/reactivity_log.md, "Read, then switch")
===============  =======================================================================================

Routes (``route``): ``direct`` (the default) walks the rows first, then the columns, to the target's nearest
cell, over whatever lies between (the script queries only its target, so crossing another event's cell changes
nothing for it); ``clear`` walks a shortest path whose cells carry no event but the target's (breadth-first
search; ``direct`` where no such path exists; the same moves as ``direct`` wherever its path is clear). For an
agent whose moves a script makes (:mod:`~laqbl_rl.training.guided`), the agent's own query policy still runs
on every cell walked, so ``clear`` keeps it off cells whose query could end the episode.

The env stack must be LAQBL's (``QueryTurns`` with a query policy, or ``QueryTurns(query_policy=False)``
for which the query decision is ignored); the base env must expose ``event_map`` [B,H,W] (proposition
index per cell, -1 empty, <= -2 uncertain group), ``agent_pos`` [B,2], ``propositions``,
``uncertain_groups``, the moves 0 up / 1 right / 2 down / 3 left and a ``toroidal`` attribute.
"""

from __future__ import annotations

import torch

from .. import keys
from ..envs.cells import DOWN, EMPTY, LEFT, MOVES, NUM_MOVES, RIGHT, UP
from ..ltl import Formula
from ..methods import MOVE_PHASE, QUERY_PHASE
from ..transforms import belief_transform_of

__all__ = ["ROUTES", "SCRIPTED_POLICIES", "ScriptedPolicy", "sequences"]

SCRIPTED_POLICIES = ("through", "avoid", "reactive", "switch")
ROUTES = ("direct", "clear")  #: how the script walks to its target (module docstring)
_STEPS = tuple((move, *MOVES[move]) for move in range(NUM_MOVES))  #: (move, d_row, d_col) of the four moves


def _disjuncts(f: Formula) -> list[Formula]:
    return _disjuncts(f.args[0]) + _disjuncts(f.args[1]) if f.op == "or" else [f]


def sequences(f: Formula) -> list[tuple[str, ...]]:
    """The eventually-sequences of a disjunction of them: ``F(a & F b) | F c`` -> [('a','b'), ('c',)]."""
    out = []
    for d in _disjuncts(f):
        seq = []
        while True:
            if d.op != "eventually":
                raise ValueError(f"scripted policies handle disjunctions of eventually-sequences, not {f}")
            inner = d.args[0]
            if inner.op == "prop":
                seq.append(inner.name)
                break
            if inner.op == "and" and inner.args[0].op == "prop":
                seq.append(inner.args[0].name)
                d = inner.args[1]
                continue
            raise ValueError(f"scripted policies handle disjunctions of eventually-sequences, not {f}")
        out.append(tuple(seq))
    return out


class ScriptedPolicy:
    """Callable policy ``td -> td`` writing ``action`` (and ``query``) for every env of ``env``.

    Args:
        env: the TransformedEnv built by ``make_grid_env`` / ``make_pipe_env``.
        behaviour: ``through`` | ``avoid`` | ``reactive`` | ``switch``.
        confidence: the reactive policy's threshold on the largest belief after the ab query.
        route: ``direct`` | ``clear`` (module docstring).
    """

    def __init__(self, env, behaviour: str, confidence: float = 0.9, route: str = "direct"):
        if behaviour not in SCRIPTED_POLICIES:
            raise ValueError(f"unknown scripted policy {behaviour!r}; choose one of {SCRIPTED_POLICIES}")
        if route not in ROUTES:
            raise ValueError(f"unknown route {route!r}; choose one of {ROUTES}")
        self.route = route
        self._bfs_cache: dict = {}  # _clear_distances' results
        self.env = env
        self.behaviour = behaviour
        self.confidence = confidence
        self.base = env.base_env
        self.belief = belief_transform_of(env, needed_by="ScriptedPolicy")
        props = self.base.propositions
        self.uncertain = {p for g in self.base.uncertain_groups for p in g}
        self.group_of = {p: gi for gi, g in enumerate(self.base.uncertain_groups) for p in g}
        self.index = {p: i for i, p in enumerate(props)}
        # what it reads and writes, as a TensorDict module declares (training.guided.GuidedSwitch wraps either)
        self.in_keys = [keys.PHASE]
        self.out_keys = [keys.ACTION, *([keys.QUERY] if keys.QUERY in env.action_keys else [])]

    # -- planning ----------------------------------------------------------------------------------
    def _target(self, i: int) -> str:
        """The proposition env i heads for next."""
        return self.plan(i)[0]

    def plan(self, i: int) -> tuple[str, ...]:
        """The events env i heads for, in order, from its belief now: its target first, then the rest of the
        disjunct it means to complete (before an ab reading: through the uncertain disjunct's shortest sequence,
        whose first event is an ab cell's)."""
        ep = self.belief.episodes[i]
        branches = ep.belief.branches()  # sorted by decreasing belief
        psi, u, w = branches[0]
        u_seqs = [] if u.is_constant else sequences(u)
        others = [s for s in sequences(psi) if s not in u_seqs]
        started = [s for s in u_seqs if s[0] not in self.uncertain]  # the ab event was observed
        confident = not started or w >= self.confidence
        if self.behaviour == "switch":
            go_through = not started  # to the ab cell and its reading, then round
        else:
            go_through = self.behaviour == "through" or (self.behaviour == "reactive" and confident)
        if self.behaviour == "avoid" or not go_through:
            return min(others, key=len)
        if started:
            return min(started, key=len)
        return min(u_seqs, key=len)  # an ab event first: go to an ab cell and query

    def _cells(self, i: int, p: str) -> torch.Tensor:
        code = -2 - self.group_of[p] if p in self.uncertain else self.index[p]
        return (self.base.event_map[i] == code).nonzero()

    def _offsets(self, pos: torch.Tensor, cells: torch.Tensor) -> torch.Tensor:
        """[N,2] (row, column) steps from ``pos`` to each cell, the shorter way round on a torus."""
        h, w = self.base.event_map.shape[-2:]
        d = cells - pos
        if getattr(self.base, "toroidal", True):
            d[:, 0] = (d[:, 0] + h // 2) % h - h // 2
            d[:, 1] = (d[:, 1] + w // 2) % w - w // 2
        return d

    def _direct_move(self, pos: torch.Tensor, cells: torch.Tensor) -> int:
        d = self._offsets(pos, cells)
        dist = d.abs().sum(-1)
        dr, dc = d[int(dist.argmin())].tolist()
        if dr:
            return DOWN if dr > 0 else UP
        if dc:
            return RIGHT if dc > 0 else LEFT
        return UP  # already there (a move step): step off and come back is never needed by the tasks

    def _neighbour(self, r: int, c: int, dr: int, dc: int) -> tuple[int, int] | None:
        h, w = self.base.event_map.shape[-2:]
        r, c = r + dr, c + dc
        if getattr(self.base, "toroidal", True):
            return r % h, c % w
        return (r, c) if 0 <= r < h and 0 <= c < w else None

    def _clear_distances(self, i: int, cells: torch.Tensor) -> list[list[int | None]]:
        """Breadth-first moves from each cell to the nearest of ``cells`` over cells without an event (the
        targets excepted); None where no such path exists. Remembered per (map, targets, borders): a map is
        fixed for many moves, and guided walks ask at each of them."""
        grid = self.base.event_map[i]
        key = (grid.cpu().numpy().tobytes(), tuple(grid.shape), tuple(map(tuple, cells.tolist())),
               bool(getattr(self.base, "toroidal", True)))
        if key not in self._bfs_cache:
            if len(self._bfs_cache) >= 4096:
                self._bfs_cache.clear()
            self._bfs_cache[key] = self._search(grid.tolist(), cells)
        return self._bfs_cache[key]

    def _search(self, em: list[list[int]], cells: torch.Tensor) -> list[list[int | None]]:
        """The breadth-first search itself, on the map ``em`` (rows of event codes)."""
        h, w = len(em), len(em[0])
        dist: list[list[int | None]] = [[None] * w for _ in range(h)]
        frontier = [tuple(rc) for rc in cells.tolist()]
        for r, c in frontier:
            dist[r][c] = 0
        while frontier:
            nxt = []
            for r, c in frontier:
                for _, dr, dc in _STEPS:
                    n = self._neighbour(r, c, dr, dc)
                    if n is not None and dist[n[0]][n[1]] is None and em[n[0]][n[1]] == EMPTY:
                        dist[n[0]][n[1]] = dist[r][c] + 1
                        nxt.append(n)
            frontier = nxt
        return dist

    def _clear_step(self, i: int, pos: torch.Tensor, cells: torch.Tensor) -> tuple[int, int] | None:
        """(move, moves to go) of the ``clear`` route from ``pos``, or None where it has no path (or is there)."""
        if bool((cells == pos).all(-1).any()):
            return None
        dist = self._clear_distances(i, cells)
        direct = self._direct_move(pos, cells)
        best = None
        r, c = pos.tolist()
        for move, dr, dc in sorted(_STEPS, key=lambda s: s[0] != direct):  # ties: the direct move
            n = self._neighbour(r, c, dr, dc)
            if n is not None and dist[n[0]][n[1]] is not None and (best is None or dist[n[0]][n[1]] < best[1]):
                best = (move, dist[n[0]][n[1]])
        return None if best is None else (best[0], best[1] + 1)

    def _move(self, i: int, pos: torch.Tensor, cells: torch.Tensor) -> int:
        step = self._clear_step(i, pos, cells) if self.route == "clear" else None
        return self._direct_move(pos, cells) if step is None else step[0]

    def move(self, i: int, pos: torch.Tensor) -> int:
        """The move env i makes now, from ``pos`` (its ``agent_pos`` row), towards its target's nearest cell by
        the policy's route (what :meth:`__call__` writes there on a move step; for other policies' steps, e.g.
        guided switches)."""
        return self._move(i, pos, self._cells(i, self._target(i)))

    def distance(self, i: int, pos: torch.Tensor) -> int:
        """The moves :meth:`move` needs from ``pos`` to env i's target's nearest cell (0: on it)."""
        cells = self._cells(i, self._target(i))
        step = self._clear_step(i, pos, cells) if self.route == "clear" else None
        if step is not None:
            return step[1]
        return int(self._offsets(pos, cells).abs().sum(-1).min())

    def _leg(self, i: int, pos: torch.Tensor, cells: torch.Tensor) -> tuple[int, torch.Tensor]:
        """(moves, cell): the route's moves from ``pos`` to the nearest of ``cells``, and that cell."""
        best = None
        for cell in cells:
            step = self._clear_step(i, pos, cell[None]) if self.route == "clear" else None
            n = step[1] if step is not None else int(self._offsets(pos, cell[None]).abs().sum())
            if best is None or n < best[0]:
                best = (n, cell)
        return best

    def goal_distance(self, i: int, pos: torch.Tensor) -> int:
        """The moves from ``pos`` to the end of env i's :meth:`plan`: to its target's nearest cell, from there to
        the next event's nearest cell, and so on (each leg by the route), so the moves until the disjunct is
        completed if each event is queried on arrival and the plan does not change on the way (an ab reading
        changes it; from a reading on, it does not). 0: the plan's last event is here."""
        total = 0
        for p in self.plan(i):
            n, pos = self._leg(i, pos, self._cells(i, p))
            total += n
        return total

    def __call__(self, td):
        b = td.batch_size[0]
        phase = td.get(keys.PHASE, torch.full((b,), MOVE_PHASE, dtype=torch.long)).tolist()
        pos = self.base.agent_pos
        action = [0] * b
        query = [0] * b
        for i in range(b):
            target = self._target(i)
            cells = self._cells(i, target)
            here = bool((cells == pos[i]).all(-1).any())
            if phase[i] == QUERY_PHASE:
                query[i] = int(here)
            else:
                action[i] = self._move(i, pos[i], cells) if not here else 0
        td.set(keys.ACTION, torch.tensor(action))
        if keys.QUERY in self.env.action_keys:
            td.set(keys.QUERY, torch.tensor(query))
        return td
