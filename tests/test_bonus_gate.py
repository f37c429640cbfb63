"""The bonus gate (training.bonus_gate, env.bonus_gate): the schedule's clock runs only while the pooled
P(wrong | through) with an Expert is at or below the threshold."""

import math

import pytest
import torch

from laqbl_rl.belief import annealed_bonus
from laqbl_rl.training import ConfigError, from_dict, load_checkpoint, train
from laqbl_rl.training import trainer as trainer_mod
from laqbl_rl.training.bonus_gate import BonusGate
from laqbl_rl.transforms import BeliefProgression

SCHEDULE = {"bonus_start": 1.2, "bonus_anneal_frames": 8192}
SYNC = {"async_collection": False, "frames_per_batch": 1024, "total_frames": 3072}


def test_gate_pools_the_window_and_advances_only_when_open():
    """Hand-computed: threshold 0.25, a window of 2 updates, at least 3 through episodes."""
    g = BonusGate(0.25, window=2, min_through=3)
    assert math.isnan(g.rate) and not g.is_open
    assert g.update(2, 1, 100) is False and g.clock == 0  # 2 through episodes: too few to judge
    assert g.update(2, 0, 100) is True  # (2,1),(2,0): 1/4 = 0.25 <= 0.25: open, the clock runs
    assert g.rate == 0.25 and g.is_open and g.clock == 100
    assert g.update(4, 0, 50) is True and g.rate == 0.0 and g.clock == 150  # (2,0),(4,0): the first left the window
    assert g.update(1, 1, 10) is True and g.rate == 1 / 5 and g.clock == 160  # (4,0),(1,1)
    assert g.update(2, 2, 10) is False and g.rate == 1.0 and g.clock == 160  # (1,1),(2,2): paused again
    copy = BonusGate(0.25, window=2, min_through=3)
    copy.load_state_dict(g.state_dict())
    assert copy.clock == 160 and copy.rate == g.rate and copy.state_dict() == g.state_dict()


@pytest.mark.parametrize("args, message", [
    ((1.5,), r"threshold is a probability .* got 1\.5"),
    ((0.2, 0), r"window and min_through must be >= 1"),
])
def test_gate_bad_arguments(args, message):
    with pytest.raises(ValueError, match=message):
        BonusGate(*args)


def test_gate_bad_counts():
    with pytest.raises(ValueError, match=r"0 <= wrong <= through"):
        BonusGate(0.2).update(1, 2, 100)


@pytest.mark.parametrize("data, message", [
    ({"env": {**SCHEDULE, "bonus_gate": 1.1}, "collector": SYNC}, r"env\.bonus_gate is a probability .* 1\.1"),
    ({"env": {"bonus_gate": 0.1}, "collector": SYNC}, r"env\.bonus_gate gates the bonus schedule"),
    ({"env": {**SCHEDULE, "bonus_gate": 0.1}}, r"env\.bonus_gate needs collector\.async_collection=false"),
    ({"env": {**SCHEDULE, "bonus_gate": 0.1, "bonus_gate_window": 0}, "collector": SYNC},
     r"env\.bonus_gate_window .* must be >= 1, got 0"),
])
def test_config_bonus_gate_is_checked(data, message):
    with pytest.raises(ConfigError, match=message):
        from_dict(data)


def test_set_bonus_clock_drives_the_env_the_sync_collector_steps():
    """The clock set between two batches is the one the next batch's resets anneal at (the sync collector steps
    the trainer's own env; the transform counts on from the set clock)."""
    cfg = from_dict({"env": {"num_envs": 4, **SCHEDULE, "bonus_gate": 0.2},
                     "collector": {**SYNC, "frames_per_batch": 64, "total_frames": 192}})
    env = trainer_mod.make_env_for(cfg, 4, 0, map_seed=0)
    models = trainer_mod.build_models(cfg, env)
    collector = trainer_mod.make_collector(cfg, env, models.policy, 192, seed=1)
    belief_t = next(t for t in env.transform if isinstance(t, BeliefProgression))
    clocks = []
    try:
        for _ in collector:
            clocks.append(belief_t.frames)
            trainer_mod.set_bonus_clock(env, 0)
    finally:
        collector.shutdown()
    assert clocks == [64, 64, 64]  # 0 (set) + the 64 frames of each batch; ungated it would be 64, 128, 192
    assert belief_t.current_bonus == 1.2  # r~ at clock 0, set after the last batch
    with pytest.raises(RuntimeError, match="no BeliefProgression"):
        trainer_mod.set_bonus_clock(torch.nn.Identity(), 0)


def _train(tmp_path, name, gate, counts, monkeypatch):
    """3 updates of 1024 frames with the Expert through counts of every batch forced to ``counts``."""
    monkeypatch.setattr(trainer_mod.EpisodeMetrics, "through_counts", lambda self, kind=None: counts)
    clocks = []
    real = trainer_mod.set_bonus_clock
    monkeypatch.setattr(trainer_mod, "set_bonus_clock", lambda env, f: (clocks.append(f), real(env, f)))
    env = {"num_envs": 8, **SCHEDULE, **({} if gate is None else {"bonus_gate": gate, "bonus_gate_window": 2})}
    cfg = from_dict({"env": env, "collector": SYNC, "logger": {"log_dir": str(tmp_path), "exp_name": name,
                                                               "progress_bar": False}})
    out = train(cfg)
    return out, load_checkpoint(tmp_path / name / "checkpoint.pt"), clocks


def test_a_shut_gate_holds_r_tilde_and_an_open_one_anneals_it(tmp_path, monkeypatch):
    # every batch: 30 through episodes, all wrong (rate 1.0 > 0.1): the clock never runs
    out, state, clocks = _train(tmp_path, "shut", 0.1, (30, 30), monkeypatch)
    assert clocks == [0, 0, 0] and state["bonus_gate"]["clock"] == 0
    assert out["train/bonus"] == 1.2 and out["train/bonus_gate_open"] == 0.0 and out["train/bonus_gate_rate"] == 1.0
    assert state["bonus_gate"]["counts"] == [[30, 30], [30, 30]]  # the window of 2 updates
    # none wrong (rate 0): the clock runs with the frames, as the ungated schedule's
    out, state, clocks = _train(tmp_path, "open", 0.1, (30, 0), monkeypatch)
    assert clocks == [1024, 2048, 3072] and state["bonus_gate"]["clock"] == 3072
    assert out["train/bonus"] == pytest.approx(annealed_bonus(2048, 0.4, 1.2, 8192))  # the last batch's resets
    assert out["train/bonus_clock"] == 3072.0
    out, state, clocks = _train(tmp_path, "ungated", None, (30, 30), monkeypatch)
    assert clocks == [] and "bonus_gate" not in state
    assert out["train/bonus"] == pytest.approx(annealed_bonus(2048, 0.4, 1.2, 8192)) and "train/bonus_clock" not in out


def test_a_resumed_run_keeps_its_gates_clock_and_window(tmp_path, monkeypatch):
    _train(tmp_path, "resumed", 0.1, (30, 0), monkeypatch)  # clock 3072 after 3 updates
    monkeypatch.setattr(trainer_mod.EpisodeMetrics, "through_counts", lambda self, kind=None: (30, 30))
    state = load_checkpoint(tmp_path / "resumed" / "checkpoint.pt")
    data = {**state["config"], "resume": True, "collector": {**state["config"]["collector"], "total_frames": 4096}}
    out = train(from_dict(data))
    after = load_checkpoint(tmp_path / "resumed" / "checkpoint.pt")
    # window (30,0),(30,30): rate 0.5 > 0.1, so the clock stays where the first run left it
    assert after["frames"] == 4096 and after["bonus_gate"] == {"clock": 3072, "counts": [[30, 0], [30, 30]]}
    assert out["train/bonus"] == pytest.approx(annealed_bonus(3072, 0.4, 1.2, 8192))
