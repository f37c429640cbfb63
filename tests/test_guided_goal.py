"""Backward guidance measured to the disjunct's end (``collector.guided_switch_leave_from=goal``): the script's
plan (``ScriptedPolicy.plan``), its length (``goal_distance``: leg by leg, each by the route), and a guided
switch with l = 0 that walks the whole switch, to ``l`` and then to ``c``, where ``event`` stops at ``l``."""

import pytest
import torch

from laqbl_rl import keys
from laqbl_rl.envs import make_grid_env
from laqbl_rl.envs.cells import EMPTY
from laqbl_rl.policies import ScriptedPolicy
from laqbl_rl.training import from_dict
from laqbl_rl.training.config import ConfigError
from laqbl_rl.training.guided import GUIDED, GuidedSwitch


def _bfs(em: list[list[int]], start: tuple[int, int], goal: tuple[int, int]) -> int:
    """Moves from ``start`` to ``goal`` on the 7x7 torus stepping only on empty cells (the goal excepted): a
    second breadth-first search, written here, to check the script's."""
    h, w = len(em), len(em[0])
    seen, frontier, n = {start}, [start], 0
    while frontier:
        if goal in frontier:
            return n
        nxt = []
        for r, c in frontier:
            for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1)):
                cell = ((r + dr) % h, (c + dc) % w)
                if cell not in seen and (cell == goal or em[cell[0]][cell[1]] == EMPTY):
                    seen.add(cell)
                    nxt.append(cell)
        frontier, n = nxt, n + 1
    raise AssertionError("no clear path")


def _torus(a: tuple[int, int], b: tuple[int, int], n: int = 7) -> int:
    """Moves between two cells of the n x n torus, ignoring what lies between (the direct route's length)."""
    return sum(min(abs(x - y), n - abs(x - y)) for x, y in zip(a, b))


def _nearest(em, props, start, p):
    cells = [(r, c) for r in range(len(em)) for c in range(len(em[0])) if em[r][c] == props.index(p)]
    return min((_bfs(em, start, cell), cell) for cell in cells)


def test_the_plan_is_the_whole_disjunct_and_goal_distance_adds_its_legs():
    """Fig. 5 task, maps 0-13, from the start: ``avoid`` plans ('l', 'c'), ``reactive`` an ab event then its
    goal; the clear route's goal distance is the walk to the nearest l plus the walk from that l to the nearest
    c (both by an independent search), the direct route's the two torus distances; ``distance`` is the first
    leg only."""
    for m in range(14):
        env = make_grid_env(1, "ours", 0, map_seed=m, task_sampler="fig5")
        env.reset()
        base = env.base_env
        em, props = base.event_map[0].tolist(), list(base.propositions)
        start = tuple(base.agent_pos[0].tolist())
        clear = ScriptedPolicy(env, "avoid", route="clear")
        assert clear.plan(0) == ("l", "c")
        plan = ScriptedPolicy(env, "reactive").plan(0)
        assert len(plan) == 2 and plan[0] in ("a", "b") and plan[1] in ("e", "d")
        to_l, l_cell = _nearest(em, props, start, "l")
        to_c, _ = _nearest(em, props, l_cell, "c")
        assert clear.distance(0, base.agent_pos[0]) == to_l
        assert clear.goal_distance(0, base.agent_pos[0]) == to_l + to_c
        direct = ScriptedPolicy(env, "avoid")
        cells = {p: [(r, c) for r in range(7) for c in range(7) if em[r][c] == props.index(p)] for p in "lc"}
        d_l, l_near = min((_torus(start, x), x) for x in cells["l"])
        assert direct.goal_distance(0, base.agent_pos[0]) == d_l + min(_torus(l_near, x) for x in cells["c"])
        env.close()


class _ThroughQueryingEverywhere:
    """The scripted ``through`` agent, except that it queries on every query step (so the belief progresses on
    every cell a guided walk passes): it never switches by itself."""

    def __init__(self, env):
        self.script = ScriptedPolicy(env, "through")
        self.in_keys, self.out_keys = self.script.in_keys, self.script.out_keys

    def __call__(self, td):
        td = self.script(td)
        td.set(keys.QUERY, torch.ones_like(td.get(keys.QUERY)))
        return td


def _switch_rollout(leave_from: str, monkeypatch, steps: int = 400):
    env = make_grid_env(8, "ours", 5, map_seed=10, task_sampler="fig5", p_expert=0.0, query_failure_prob=0.0)
    policy = GuidedSwitch(env, _ThroughQueryingEverywhere(env), 1.0, 6, seed=4, leave_max=0, route="clear",
                          leave_from=leave_from)
    paths = {i: [] for i in range(8)}
    measure = policy.script.goal_distance if leave_from == "goal" else policy.script.distance

    def spy(i, pos):
        paths[i].append(measure(i, pos))
        return paths[i][-1]

    monkeypatch.setattr(policy.script, "goal_distance" if leave_from == "goal" else "distance", spy)
    td = env.rollout(steps, policy, break_when_any_done=False, auto_reset=True)
    env.close()
    return td, paths


def _ended_episodes(td):
    steps, done = td.get(keys.STEP_COUNT).squeeze(-1), td.get(("next", keys.DONE)).squeeze(-1)
    for row in range(td.shape[0]):
        starts = (steps[row] == 0).nonzero().squeeze(-1).tolist()
        for k, a in enumerate(starts):
            ends = done[row, a:].nonzero().squeeze(-1)
            if len(ends):
                yield row, k, a, a + int(ends[0]) + 1


@pytest.mark.parametrize("leave_from", ["goal", "event"])
def test_backward_l0_walks_to_the_goal_or_only_to_the_next_event(leave_from, monkeypatch):
    """Map 10, Beginner only, an agent that would go through: with ``goal`` and l = 0 each episode's guided moves
    are the whole switch as ``goal_distance`` measured it at the reading, and every episode ends with the other
    disjunct completed (success, not the uncertain disjunct); with ``event`` the script stops at ``l`` and the
    agent goes through from there (the uncertain disjunct completed in the belief, as on map 10's failures)."""
    td, paths = _switch_rollout(leave_from, monkeypatch)
    guided = td.get(GUIDED)
    success = td.get(("next", keys.SUCCESS)).reshape(td.shape)
    uncertain = td.get(("next", keys.COMPLETED_UNCERTAIN)).reshape(td.shape)
    n = 0
    for row, k, a, b in _ended_episodes(td):
        assert int(guided[row, a:b].sum()) == paths[row][k] >= 1
        if leave_from == "goal":
            assert bool(success[row, b - 1]) and not bool(uncertain[row, b - 1])
        else:
            assert bool(uncertain[row, b - 1])
        n += 1
    assert n >= 8


def test_unknown_leave_from_is_refused_at_the_door():
    env = make_grid_env(1, "ours", 0, map_seed=10, task_sampler="fig5")
    with pytest.raises(ValueError, match="leave_from='end' is unknown; choose one of"):
        GuidedSwitch(env, ScriptedPolicy(env, "through"), 1.0, 6, leave_max=0, leave_from="end")
    env.close()
    base = {"async_collection": False, "guided_switch_prob": 1.0}
    with pytest.raises(ConfigError, match="guided_switch_leave_from='end' is unknown"):
        from_dict({"collector": {**base, "guided_switch_leave_from": "end"}})
    cfg = from_dict({"collector": {**base, "guided_switch_leave_from": "goal"}})
    assert cfg.collector.guided_switch_leave_from == "goal"


def test_the_routes_remembered_searches_follow_a_changed_map():
    """The clear route remembers its breadth-first searches per map: when a cell of an env's map changes (a new
    map each episode) while the target's cells stay, the same script's distances are a fresh script's on the
    changed map, not the old map's."""
    env = make_grid_env(1, "ours", 0, map_seed=13, task_sampler="fig5")
    env.reset()
    script = ScriptedPolicy(env, "avoid", route="clear")
    cells = [torch.tensor([r, c]) for r in range(7) for c in range(7)]
    before = [script.distance(0, p) for p in cells]
    em = script.base.event_map[0]
    l_code = list(script.base.propositions).index("l")
    # block an empty neighbour of l with another event: the walks that came in through it go round
    around = [((r + dr) % 7, (c + dc) % 7) for r, c in (em == l_code).nonzero().tolist()
              for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1))]
    r, c = next(cell for cell in around if int(em[cell]) == EMPTY)
    em[r, c] = list(script.base.propositions).index("f")
    after = [script.distance(0, p) for p in cells]
    assert after == [ScriptedPolicy(env, "avoid", route="clear").distance(0, p) for p in cells] != before
    env.close()
