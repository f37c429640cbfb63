"""collector.guided_switch_prob (training.guided): the scripted reactive policy makes the first moves after a
Beginner reading in that share of the episodes, and the action actor's PPO leaves those moves out."""

import pytest
import torch
from _guided_batch import ZeroCriticLearner, guided_phase_batch

from laqbl_rl import keys
from laqbl_rl.envs import make_grid_env
from laqbl_rl.methods import MOVE_PHASE
from laqbl_rl.policies import ScriptedPolicy
from laqbl_rl.training import from_dict
from laqbl_rl.training.config import ConfigError
from laqbl_rl.training.guided import GUIDED, GuidedSwitch


def _rollout(p_expert: float, prob: float, max_moves: int, steps: int = 400):
    env = make_grid_env(8, "ours", 3, p_expert=p_expert, query_failure_prob=0.0, depth="2")
    inner = ScriptedPolicy(env, "reactive")
    policy = GuidedSwitch(env, inner, prob, max_moves, seed=1)
    td = env.rollout(steps, policy, break_when_any_done=False, auto_reset=True)
    env.close()
    return td


def test_guided_moves_follow_a_beginner_reading_and_are_counted_per_episode():
    td = _rollout(p_expert=0.0, prob=1.0, max_moves=2)
    guided, phase = td.get(GUIDED), td.get(keys.PHASE)
    assert guided.any()
    assert (phase[guided] == MOVE_PHASE).all()  # never a query step
    uncertain = td.get(keys.BELIEF_WEIGHTS).max(-1).values < 0.9
    assert uncertain[guided].all()  # only after the Beginner's 0.5 / 0.5 reading
    # per episode (env row, cut at each step_count == 0), 1 or 2 guided moves: once per reading, then the agent
    steps = td.get(keys.STEP_COUNT).squeeze(-1)
    for row in range(td.shape[0]):
        starts = (steps[row] == 0).nonzero().squeeze(-1).tolist() + [td.shape[1]]
        for a, b in zip(starts[:-1], starts[1:]):
            n = int(guided[row, a:b].sum())
            read = bool(uncertain[row, a:b].any())
            assert n <= 2 and (n >= 1 or not read or b == td.shape[1])


def test_no_guidance_after_an_expert_reading_or_at_prob_zero():
    assert not _rollout(p_expert=1.0, prob=1.0, max_moves=6).get(GUIDED).any()
    assert not _rollout(p_expert=0.0, prob=0.0, max_moves=6).get(GUIDED).any()


def test_the_action_actor_leaves_the_guided_moves_out(monkeypatch):
    """``trainer._advantages`` hands decision_point_gae the action actor's own steps minus the guided ones;
    the query actor's are unchanged."""
    from laqbl_rl.training import trainer as tm

    seen = {}

    def capture(reward, done, own, *args):
        seen.setdefault("own", []).append(own.clone())
        z = torch.zeros_like(reward)
        return z, z, torch.ones_like(own)

    monkeypatch.setattr(tm, "decision_point_gae", capture)
    batch, phase, guided = guided_phase_batch()
    cfg = from_dict({})
    for phase_of in (MOVE_PHASE, 1):
        tm._advantages(batch, ZeroCriticLearner("action" if phase_of == MOVE_PHASE else "query", phase_of), cfg)
    assert torch.equal(seen["own"][0], (phase == MOVE_PHASE) & ~guided)
    assert torch.equal(seen["own"][1], phase == 1)


def test_scripted_policy_declares_its_keys_and_bad_move_counts_are_refused():
    env = make_grid_env(2, "ours", 0)
    script = ScriptedPolicy(env, "reactive")
    assert script.in_keys == [keys.PHASE] and script.out_keys == [keys.ACTION, keys.QUERY]
    for prob, lo, hi in ((1.5, 1, 2), (0.5, 3, 2), (0.5, -1, 2)):
        with pytest.raises(ValueError, match="GuidedSwitch needs prob in"):
            GuidedSwitch(env, script, prob, hi, min_moves=lo)


def test_guided_switches_are_checked_at_the_door():
    base = {"collector": {"async_collection": False}}
    for bad in (-0.1, 1.5):
        with pytest.raises(ConfigError, match="guided_switch_prob=.*a probability"):
            from_dict({"collector": {"async_collection": False, "guided_switch_prob": bad}})
    with pytest.raises(ConfigError, match="guided_switch_max_moves must be >= 1"):
        from_dict({"collector": {"async_collection": False, "guided_switch_prob": 0.5, "guided_switch_max_moves": 0}})
    with pytest.raises(ConfigError, match="need collector.async_collection=false"):
        from_dict({"collector": {"guided_switch_prob": 0.5}})
    with pytest.raises(ConfigError, match="has no belief"):
        from_dict({"method": "ltl2action", "collector": {"async_collection": False, "guided_switch_prob": 0.5}})
    assert from_dict({**base, "collector": {"async_collection": False, "guided_switch_prob": 0.5}}) \
        .collector.guided_switch_prob == 0.5


def test_a_run_with_guided_switches_trains_and_logs_their_share(tmp_path):
    """The trainer collects with the guided policy (its moves are logged as a share of the moves) and the run's
    checkpoint evaluates as any other (evaluation never guides)."""
    import csv

    from laqbl_rl.training import train

    cfg = from_dict({"seed": 1, "env": {"num_envs": 8, "depth": "2", "p_expert": 0.0, "query_failure_prob": 0.0},
                     "collector": {"frames_per_batch": 1024, "total_frames": 2048, "async_collection": False,
                                   "guided_switch_prob": 1.0},
                     "logger": {"progress_bar": False, "log_dir": str(tmp_path)}})
    out = train(cfg)
    assert out["frames"] == 2048 and 0.0 <= out["train/guided_move_share"] < 1.0
    with open(tmp_path / cfg.run_name / "logs" / "scalars" / "train" / "guided_move_share.csv", newline="") as f:
        assert [int(step) for step, _ in csv.reader(f)] == [1024, 2048]


def test_leave_schedule_grows_linearly_to_its_final_value():
    from laqbl_rl.training.guided import leave_schedule

    assert [leave_schedule(f, 16, 300) for f in (0, 1, 150, 299, 300, 10**6)] == [0, 0, 8, 15, 16, 16]
    assert leave_schedule(0, 5, 0) == 5  # no ramp: at once


def _backward_rollout(leave_max: int, monkeypatch, steps: int = 400):
    """Beginner only, every reading guided backward; returns the rollout and, per env, the scripted path lengths
    seen at its readings (in order)."""
    env = make_grid_env(8, "ours", 3, p_expert=0.0, query_failure_prob=0.0, depth="2")
    inner = ScriptedPolicy(env, "reactive")
    policy = GuidedSwitch(env, inner, 1.0, 6, seed=1, leave_max=leave_max)
    paths = {i: [] for i in range(8)}
    distance = policy.script.distance

    def spy(i, pos):
        d = distance(i, pos)
        paths[i].append(d)
        return d

    monkeypatch.setattr(policy.script, "distance", spy)
    td = env.rollout(steps, policy, break_when_any_done=False, auto_reset=True)
    env.close()
    return td, paths, policy


def _guided_per_finished_episode(td):
    guided, steps = td.get(GUIDED), td.get(keys.STEP_COUNT).squeeze(-1)
    uncertain = td.get(keys.BELIEF_WEIGHTS).max(-1).values < 0.9
    out = {}
    for row in range(td.shape[0]):
        starts = (steps[row] == 0).nonzero().squeeze(-1).tolist()
        out[row] = [int(guided[row, a:b].sum()) for a, b in zip(starts[:-1], starts[1:])
                    if bool(uncertain[row, a:b].any())]  # episodes that ended in the rollout, with a reading
    return out


def test_backward_guidance_leaves_the_last_moves_of_the_path_to_the_agent(monkeypatch):
    """leave_max 0: the script walks the whole path to the other disjunct's first event (guided moves = the
    path's length at the reading); leave_max 2: all but 0-2 of them; a bound far above every path (l uniform
    in 0..40, the paths 1-6 moves): the agent walks nearly every path itself."""
    td, paths, policy = _backward_rollout(0, monkeypatch)
    whole = int(td.get(GUIDED).sum())
    counts = _guided_per_finished_episode(td)
    assert sum(map(len, counts.values())) >= 8 and policy.readings >= 8
    for row, n in counts.items():
        assert n == paths[row][:len(n)] and all(p >= 1 for p in n)
    td, paths, _ = _backward_rollout(2, monkeypatch)
    counts = _guided_per_finished_episode(td)
    seen = []
    for row, n in counts.items():
        for got, path in zip(n, paths[row]):
            assert max(0, path - 2) <= got <= path
            seen.append(path - got)
    assert set(seen) == {0, 1, 2}  # the draw of l spans 0..leave_max
    td, _, policy = _backward_rollout(40, monkeypatch)
    assert policy.readings >= 8 and int(td.get(GUIDED).sum()) < whole / 5
    with pytest.raises(ValueError, match="leave_max >= 0"):
        GuidedSwitch(make_grid_env(2, "ours", 0), policy.script, 1.0, 6, leave_max=-1)


def test_backward_mode_and_map_seed_are_checked_at_the_door():
    base = {"async_collection": False, "guided_switch_prob": 0.5}
    with pytest.raises(ConfigError, match="guided_switch_mode='forward' is unknown"):
        from_dict({"collector": {**base, "guided_switch_mode": "forward"}})
    for name in ("guided_switch_leave_moves", "guided_switch_leave_frames"):
        with pytest.raises(ConfigError, match=f"collector.{name} must be >= 0"):
            from_dict({"collector": {**base, "guided_switch_mode": "backward", name: -1}})
    with pytest.raises(ConfigError, match="env.map_seed must be a.* int, got 'two'"):
        from_dict({"env": {"map_seed": "two"}})
    with pytest.raises(ConfigError, match="cannot be combined with env.new_map_each_episode"):
        from_dict({"env": {"map_seed": 2, "new_map_each_episode": True}})
    with pytest.raises(ConfigError, match="the pipe env's layout is fixed"):
        from_dict({"env": {"name": "pipe", "map_seed": 2}})
    assert from_dict({"seed": 5}).training_map_seed == 5
    assert from_dict({"seed": 5, "env": {"map_seed": 2}}).training_map_seed == 2


def test_a_backward_guided_run_on_another_seeds_map_grows_l_and_evaluates_on_its_map(tmp_path, monkeypatch):
    """The trainer hands the collector's GuidedSwitch the schedule's L before each batch (0, then 2 of 4 at
    half of guided_switch_leave_frames) and logs it; a run with env.map_seed trains and evaluates on that
    seed's map, not its own seed's."""
    import csv

    from laqbl_rl.training import train
    from laqbl_rl.training import trainer as tm
    from laqbl_rl.training.checkpoint import load_policy_for_eval

    seen = set()

    class Recording(GuidedSwitch):
        def forward(self, td):
            seen.add(self.leave_max)
            return super().forward(td)

    monkeypatch.setattr(tm, "GuidedSwitch", Recording)
    cfg = from_dict({"seed": 5, "env": {"num_envs": 8, "depth": "2", "p_expert": 0.0, "query_failure_prob": 0.0,
                                        "map_seed": 3},
                     "collector": {"frames_per_batch": 1024, "total_frames": 2048, "async_collection": False,
                                   "guided_switch_prob": 1.0, "guided_switch_mode": "backward",
                                   "guided_switch_leave_moves": 4, "guided_switch_leave_frames": 2048},
                     "logger": {"progress_bar": False, "log_dir": str(tmp_path)}})
    train(cfg)
    assert seen == {0, 2}
    with open(tmp_path / cfg.run_name / "logs" / "scalars" / "train" / "guided_leave_max.csv", newline="") as f:
        assert [(int(s), float(v)) for s, v in csv.reader(f)] == [(1024, 0.0), (2048, 2.0)]
    env, _, info = load_policy_for_eval(tmp_path / cfg.run_name / "checkpoint.pt", None, 1, 10000)
    assert info["settings"]["map_seed"] == 3
    want = make_grid_env(1, "ours", 99, map_seed=3, depth="2").base_env.event_map[0]
    other = make_grid_env(1, "ours", 99, map_seed=5, depth="2").base_env.event_map[0]
    assert torch.equal(env.base_env.event_map[0], want) and not torch.equal(want, other)


def test_guides_stop_at_guided_stop_frames_and_the_stop_is_checked_at_the_door(tmp_path):
    """collector.guided_stop_frames: the guides make moves before it and start none after it (a walk under way
    ends within the next batch, so the third batch is all the agent's); a resumed run past the stop stays
    unguided; negative values, or a stop with no guide on, are refused."""
    import csv

    from laqbl_rl.training import train

    run = {"seed": 1, "env": {"num_envs": 8, "depth": "2", "p_expert": 0.0, "query_failure_prob": 0.0},
           "collector": {"frames_per_batch": 1024, "total_frames": 3072, "async_collection": False,
                         "guided_switch_prob": 1.0, "guided_switch_mode": "backward", "guided_approach_prob": 1.0,
                         "guided_stop_frames": 1024},
           "logger": {"progress_bar": False, "log_dir": str(tmp_path)}}
    cfg = from_dict(run)
    train(cfg)
    share = tmp_path / cfg.run_name / "logs" / "scalars" / "train" / "guided_move_share.csv"
    with open(share, newline="") as f:
        rows = {int(step): float(value) for step, value in csv.reader(f)}
    assert sorted(rows) == [1024, 2048, 3072]
    assert rows[1024] > 0.05 and rows[3072] == 0.0  # L_a is 0 at first: the script walks every approach
    cfg = from_dict({**run, "collector": {**run["collector"], "total_frames": 4096}, "resume": True})
    train(cfg)
    with open(share, newline="") as f:
        assert [float(value) for step, value in csv.reader(f) if int(step) == 4096] == [0.0]
    with pytest.raises(ConfigError, match="guided_stop_frames must be >= 0"):
        from_dict({"collector": {**run["collector"], "guided_stop_frames": -1}})
    with pytest.raises(ConfigError, match="none is on"):
        from_dict({"collector": {"async_collection": False, "guided_stop_frames": 1000}})
