"""The scripted route ``clear`` (policies.scripted) and guided approaches (training.guided): the script walks the
agent towards the ab cell at an episode's start, all but its last l moves, round every other event's cell."""

import pytest
import torch

from laqbl_rl import keys
from laqbl_rl.envs import make_grid_env
from laqbl_rl.envs.cells import EMPTY, MOVES
from laqbl_rl.methods import MOVE_PHASE
from laqbl_rl.policies import ScriptedPolicy
from laqbl_rl.training import from_dict
from laqbl_rl.training.config import ConfigError
from laqbl_rl.training.guided import GUIDED, GuidedSwitch


def _walk(script: ScriptedPolicy, pos: torch.Tensor, toroidal: bool = True, limit: int = 30):
    """The cells (row, col) the script's moves pass through from ``pos`` to its target, the target last."""
    h, w = script.base.event_map.shape[-2:]
    cells = script._cells(0, script._target(0))
    path = []
    while not bool((cells == pos).all(-1).any()):
        dr, dc = MOVES[script.move(0, pos)]
        r, c = int(pos[0]) + dr, int(pos[1]) + dc
        if toroidal:
            r, c = r % h, c % w
        else:
            assert 0 <= r < h and 0 <= c < w, "a walled route stepped off the map"
        pos = torch.tensor([r, c])
        path.append((r, c))
        assert len(path) <= limit, "the route does not reach its target"
    return path


def test_clear_route_walks_round_other_events_and_is_the_direct_route_where_that_is_clear():
    """On the Fig. 5 task's maps 0-13, from the start and from every ab cell, towards l (the ``avoid`` target)
    and towards the ab cells (``reactive`` before a reading): the clear route's cells carry no event but the
    last, its length is what ``distance`` says, it is no shorter than the direct route, and it is the direct
    route wherever that crosses no event. Map 13 has a direct route over another event (the ab cell (4,4) to
    l (0,6) steps onto d (0,4)), which the clear route avoids."""
    crossed_somewhere = False
    for m in range(14):
        env = make_grid_env(1, "ours", 0, map_seed=m, task_sampler="fig5")
        env.reset()
        em = env.base_env.event_map[0]
        starts = [env.base_env.agent_pos[0].clone(), *(env.base_env.event_map[0] <= -2).nonzero()]
        for behaviour in ("avoid", "reactive"):
            clear = ScriptedPolicy(env, behaviour, route="clear")
            direct = ScriptedPolicy(env, behaviour)
            for pos in starts:
                if behaviour == "reactive" and int(em[pos[0], pos[1]]) <= -2:
                    continue  # already on an ab cell
                c_path, d_path = _walk(clear, pos.clone()), _walk(direct, pos.clone())
                assert all(int(em[r, c]) == EMPTY for r, c in c_path[:-1])
                assert clear.distance(0, pos) == len(c_path) >= len(d_path) == direct.distance(0, pos)
                if all(int(em[r, c]) == EMPTY for r, c in d_path[:-1]):
                    assert c_path == d_path
                else:
                    crossed_somewhere = True
        if m == 13:
            avoid = ScriptedPolicy(env, "avoid")
            assert (0, 4) in _walk(avoid, torch.tensor([4, 4])) and env.base_env.propositions[int(em[0, 4])] == "d"
            assert (0, 4) not in _walk(ScriptedPolicy(env, "avoid", route="clear"), torch.tensor([4, 4]))
        env.close()
    assert crossed_somewhere


def test_clear_route_stays_inside_walled_borders_and_unknown_routes_are_refused():
    env = make_grid_env(1, "ours", 0, map_seed=13, task_sampler="fig5")
    env.reset()
    script = ScriptedPolicy(env, "avoid", route="clear")
    script.base.toroidal = False  # this instance's borders become walls (the pipe's)
    em = script.base.event_map[0]
    for pos in ([4, 4], [3, 3], [6, 0]):
        path = _walk(script, torch.tensor(pos), toroidal=False)
        assert all(int(em[r, c]) == EMPTY for r, c in path[:-1])
    with pytest.raises(ValueError, match="unknown route 'around'; choose one of"):
        ScriptedPolicy(env, "avoid", route="around")


def _approach_rollout(leave_max: int, monkeypatch, prob: float = 1.0, steps: int = 300):
    """Fig. 5 task on map 13, an agent that never heads for the ab cell itself (``avoid``), every episode's
    approach guided; returns the rollout, the scripted path lengths at the guided episodes' starts, the guide."""
    env = make_grid_env(8, "ours", 3, map_seed=13, task_sampler="fig5", p_expert=0.0, query_failure_prob=0.0)
    policy = GuidedSwitch(env, ScriptedPolicy(env, "avoid"), 0.0, 6, seed=2, approach_prob=prob,
                          approach_leave_max=leave_max, route="clear")
    paths = {i: [] for i in range(8)}
    distance = policy.script.distance

    def spy(i, pos):
        paths[i].append(distance(i, pos))
        return paths[i][-1]

    monkeypatch.setattr(policy.script, "distance", spy)
    td = env.rollout(steps, policy, break_when_any_done=False, auto_reset=True)
    env.close()
    return td, paths, policy


def _episodes(td):
    steps = td.get(keys.STEP_COUNT).squeeze(-1)
    for row in range(td.shape[0]):
        starts = (steps[row] == 0).nonzero().squeeze(-1).tolist()
        for k, (a, b) in enumerate(zip(starts[:-1], starts[1:])):  # the episodes that ended in the rollout
            yield row, k, a, b


def test_a_guided_approach_walks_all_but_the_last_l_moves_to_the_ab_cell(monkeypatch):
    """leave_max 0: each episode's guided moves are its first moves and as many as the path to the ab cell (the
    agent, which heads for l itself, is walked there); leave_max 3: all but 0-3 of them; prob 0: none."""
    td, paths, policy = _approach_rollout(0, monkeypatch)
    guided, phase = td.get(GUIDED), td.get(keys.PHASE)
    n_episodes = 0
    for row, k, a, b in _episodes(td):
        moves = (phase[row, a:b] == MOVE_PHASE).nonzero().squeeze(-1)
        n = int(guided[row, a:b].sum())
        assert n == paths[row][k] >= 1
        assert guided[row, a:b][moves[:n]].all()  # the episode's first n move steps
        n_episodes += 1
    assert n_episodes >= 8 and policy.approaches >= n_episodes
    td, paths, _ = _approach_rollout(3, monkeypatch)
    left = []
    for row, k, a, b in _episodes(td):
        n = int(td.get(GUIDED)[row, a:b].sum())
        assert max(0, paths[row][k] - 3) <= n <= paths[row][k]
        left.append(paths[row][k] - n)
    assert set(left) == {0, 1, 2}  # map 13's ab cell is 2 moves from the start: l >= 2 leaves it all to the agent
    td, _, policy = _approach_rollout(0, monkeypatch, prob=0.0)
    assert not td.get(GUIDED).any() and policy.approaches == 0
    with pytest.raises(ValueError, match="approach_prob in \\[0, 1\\] and approach_leave_max >= 0"):
        GuidedSwitch(make_grid_env(2, "ours", 0), policy.script, 0.0, 6, approach_prob=1.5)


def test_guided_approaches_and_routes_are_checked_at_the_door():
    base = {"async_collection": False}
    for bad in (-0.1, 1.5):
        with pytest.raises(ConfigError, match="guided_approach_prob=.*a probability"):
            from_dict({"collector": {**base, "guided_approach_prob": bad}})
    with pytest.raises(ConfigError, match="guided_switch_route='around' is unknown"):
        from_dict({"collector": {**base, "guided_approach_prob": 0.5, "guided_switch_route": "around"}})
    for name in ("guided_approach_leave_moves", "guided_approach_leave_frames"):
        with pytest.raises(ConfigError, match=f"collector.{name} must be >= 0"):
            from_dict({"collector": {**base, "guided_approach_prob": 0.5, name: -1}})
    with pytest.raises(ConfigError, match="need collector.async_collection=false"):
        from_dict({"collector": {"guided_approach_prob": 0.5}})
    with pytest.raises(ConfigError, match="has no belief"):
        from_dict({"method": "ltl2action", "collector": {**base, "guided_approach_prob": 0.5}})


def test_a_run_with_guided_approaches_only_grows_l_a_and_logs_it(tmp_path):
    import csv

    from laqbl_rl.training import train

    cfg = from_dict({"seed": 1, "env": {"num_envs": 8, "task_sampler": "fig5", "p_expert": 0.5,
                                        "query_failure_prob": 0.0},
                     "collector": {"frames_per_batch": 1024, "total_frames": 2048, "async_collection": False,
                                   "guided_approach_prob": 1.0, "guided_approach_leave_moves": 4,
                                   "guided_approach_leave_frames": 2048, "guided_switch_route": "clear"},
                     "logger": {"progress_bar": False, "log_dir": str(tmp_path)}})
    out = train(cfg)
    assert out["train/guided_move_share"] > 0.0
    scalars = tmp_path / cfg.run_name / "logs" / "scalars" / "train"
    with open(scalars / "guided_approach_leave_max.csv", newline="") as f:
        assert [(int(s), float(v)) for s, v in csv.reader(f)] == [(1024, 0.0), (2048, 2.0)]
    assert not (scalars / "guided_leave_max.csv").exists()  # the switches are off (prefix mode, prob 0)


def test_after_any_guides_the_expert_readings_continuation_too(monkeypatch):
    """after="any", Expert only, backward with leave_max 0: every reading's guided moves walk the whole path to the
    favoured branch's next event (e or d: the reactive continuation through; the query there stays the agent's),
    although the agent itself (a reactive script that trusts no reading below 0.99) would switch to l; the default
    after="beginner" guides none of them, and the agent completes l. A bad value is refused."""
    from laqbl_rl.policies.scripted import ROUTES
    from laqbl_rl.training import config as config_module
    from laqbl_rl.training.guided import GUIDED_AFTER, GUIDED_LEAVE_FROM

    assert config_module.GUIDED_AFTER == GUIDED_AFTER and config_module.GUIDED_ROUTES == ROUTES
    assert config_module.GUIDED_LEAVE_FROM == GUIDED_LEAVE_FROM
    for after, expect_guided in (("any", True), ("beginner", False)):
        env = make_grid_env(8, "ours", 3, map_seed=13, task_sampler="fig5", p_expert=1.0, query_failure_prob=0.0)
        agent = ScriptedPolicy(env, "reactive", confidence=0.99)  # queries the ab cell, then heads for l
        policy = GuidedSwitch(env, agent, 1.0, 6, seed=2, leave_max=0, approach_prob=1.0,
                              approach_leave_max=0, route="clear", after=after)
        paths = {i: [] for i in range(8)}
        distance = policy.script.distance

        def spy(i, pos, paths=paths, distance=distance):
            paths[i].append(distance(i, pos))
            return paths[i][-1]

        monkeypatch.setattr(policy.script, "distance", spy)
        td = env.rollout(300, policy, break_when_any_done=False, auto_reset=True)
        reward = td.get(("next", keys.REWARD)).squeeze(-1)
        env.close()
        for row, k, a, b in _episodes(td):
            n = int(td.get(GUIDED)[row, a:b].sum())
            if expect_guided:  # the approach's path, then the continuation's
                assert len(paths[row]) >= 2 * (k + 1) and n == paths[row][2 * k] + paths[row][2 * k + 1]
                assert paths[row][2 * k + 1] >= 1  # the continuation was walked (to e or d, not queried there)
            else:
                assert n == paths[row][k]  # the approach only: no Expert reading is guided
                assert float(reward[row, a:b].sum()) == pytest.approx(1.0)  # l, then c
        assert policy.readings >= 8 if expect_guided else policy.readings == 0  # the readings of that kind
    with pytest.raises(ValueError, match="after='expert' is unknown"):
        GuidedSwitch(make_grid_env(2, "ours", 0), policy.script, 0.0, 6, after="expert")
    with pytest.raises(ConfigError, match="guided_switch_after='expert' is unknown"):
        from_dict({"collector": {"async_collection": False, "guided_switch_prob": 0.5,
                                 "guided_switch_after": "expert"}})
