"""Learning-rate schedules (training.lr_schedule, optim.lr_schedule): the factor computed by hand, the config's
checks, and the trainer running each update at the factor of its frames, for every parameter group, across a
resume."""

import math

import pytest
import torch

import laqbl_rl.training.trainer as trainer
from laqbl_rl.training import ConfigError, from_dict, load_checkpoint, train
from laqbl_rl.training.build import build_models, make_env_for
from laqbl_rl.training.lr_schedule import lr_factor, set_lr_factor
from laqbl_rl.training.trainer import _make_learners, apply_lr_schedule


# -- the factor --------------------------------------------------------------------------------------
def test_constant_is_one_whatever_the_settings():
    assert [lr_factor(f, "constant", 100, 50, 0.0) for f in (0, 120, 10**9)] == [1.0, 1.0, 1.0]


def test_linear_by_hand():
    # start 1000, over 2000, final 0.1: 1 up to 1000, then 1 - 0.9 u
    assert lr_factor(0, "linear", 1000, 2000, 0.1) == 1.0
    assert lr_factor(1000, "linear", 1000, 2000, 0.1) == 1.0
    assert lr_factor(1500, "linear", 1000, 2000, 0.1) == pytest.approx(1 - 0.9 * 0.25)  # 0.775
    assert lr_factor(2000, "linear", 1000, 2000, 0.1) == pytest.approx(0.55)
    assert lr_factor(3000, "linear", 1000, 2000, 0.1) == pytest.approx(0.1)
    assert lr_factor(10**8, "linear", 1000, 2000, 0.1) == pytest.approx(0.1)  # kept after the end
    assert lr_factor(500, "linear", 0, 1000, 0.0) == pytest.approx(0.5)  # PPO's Atari schedule: to 0


def test_a_fall_over_one_frame_is_a_step_cut():
    # README's step cut: lr_anneal_frames=1 keeps lr until the start frame, then lr_final_factor from one frame on.
    assert lr_factor(4_001_792, "linear", 4_001_792, 1, 0.1) == 1.0
    assert lr_factor(4_001_793, "linear", 4_001_792, 1, 0.1) == pytest.approx(0.1)
    assert lr_factor(4_003_840, "linear", 4_001_792, 1, 0.1) == pytest.approx(0.1)


def test_cosine_by_hand():
    assert lr_factor(0, "cosine", 0, 1000, 0.2) == pytest.approx(1.0)
    assert lr_factor(500, "cosine", 0, 1000, 0.2) == pytest.approx(0.2 + 0.8 * 0.5)  # cos(pi/2) = 0
    assert lr_factor(250, "cosine", 0, 1000, 0.2) == pytest.approx(0.2 + 0.8 * (1 + math.cos(math.pi / 4)) / 2)
    assert lr_factor(1000, "cosine", 0, 1000, 0.2) == pytest.approx(0.2)
    assert lr_factor(5000, "cosine", 0, 1000, 0.2) == pytest.approx(0.2)


@pytest.mark.parametrize(("args", "message"), [
    (("step", 0, 1, 0.1), r"lr schedule 'step' is unknown"),
    (("linear", 0, 0, 0.1), r"needs over > 0 frames and final in \[0, 1\]"),
    (("cosine", 0, 10, 1.5), r"needs over > 0 frames and final in \[0, 1\]"),
])
def test_lr_factor_refuses_bad_settings(args, message):
    with pytest.raises(ValueError, match=message):
        lr_factor(10, *args)


def test_set_lr_factor_scales_each_group_from_its_own_base():
    p, q = torch.nn.Parameter(torch.zeros(1)), torch.nn.Parameter(torch.zeros(1))
    optim = torch.optim.Adam([{"params": [p]}, {"params": [q], "lr": 1e-5}], lr=3e-4)
    set_lr_factor(optim, (3e-4, 1e-5), 0.5)
    assert [g["lr"] for g in optim.param_groups] == pytest.approx([1.5e-4, 5e-6])
    set_lr_factor(optim, (3e-4, 1e-5), 1.0)  # from the base, not from the last value
    assert [g["lr"] for g in optim.param_groups] == pytest.approx([3e-4, 1e-5])
    with pytest.raises(ValueError, match="1 base lrs for 2 parameter groups"):
        set_lr_factor(optim, (3e-4,), 1.0)


# -- the config --------------------------------------------------------------------------------------
@pytest.mark.parametrize(("optim", "message"), [
    ({"lr_schedule": "exponential"}, r"optim\.lr_schedule='exponential': choose one of"),
    ({"lr_schedule": "linear"}, r"needs optim\.lr_anneal_frames > 0 .*got None; e\.g\. optim\.lr_anneal_frames="),
    ({"lr_schedule": "cosine", "lr_anneal_frames": 0}, r"needs optim\.lr_anneal_frames > 0"),
    ({"lr_schedule": "linear", "lr_anneal_frames": 10, "lr_anneal_start": -5}, r"lr_anneal_start must be >= 0"),
    ({"lr_schedule": "linear", "lr_anneal_frames": 10, "lr_final_factor": -0.1}, r"lr_final_factor must be in"),
])
def test_config_lr_schedule_is_checked(optim, message):
    with pytest.raises(ConfigError, match=message):
        from_dict({"optim": optim})


def test_the_default_config_keeps_the_papers_constant_lr():
    cfg = from_dict({})
    assert cfg.optim.lr_schedule == "constant" and cfg.optim.lr == 3e-4


# -- the trainer -------------------------------------------------------------------------------------
def test_apply_lr_schedule_scales_both_actors_and_their_own_lrs():
    cfg = from_dict({"env": {"num_envs": 2}, "optim": {"lr": 3e-4, "query_lr": 1e-4, "lr_schedule": "linear",
                                                       "lr_anneal_start": 1000, "lr_anneal_frames": 1000,
                                                       "lr_final_factor": 0.0}})
    env = make_env_for(cfg, 2, 0, map_seed=0)
    learners = _make_learners(cfg, build_models(cfg, env))
    lrs = {ln.key: ln.optim.param_groups[0]["lr"] for ln in learners}
    apply_lr_schedule(learners, cfg, 1500)  # u = 0.5: half of each actor's own lr
    assert {ln.key: ln.optim.param_groups[0]["lr"] for ln in learners} == pytest.approx(
        {k: v / 2 for k, v in lrs.items()})
    assert sorted(lrs.values()) == pytest.approx([1e-4, 3e-4])
    apply_lr_schedule(learners, cfg, 0)
    assert {ln.key: ln.optim.param_groups[0]["lr"] for ln in learners} == pytest.approx(lrs)


def test_the_trainer_runs_each_update_at_its_frames_factor_and_resumes_the_schedule(tmp_path, monkeypatch):
    seen = []
    real = trainer.ppo_step
    monkeypatch.setattr(trainer, "ppo_step", lambda batch, learners, cfg: (
        seen.append([g["lr"] for ln in learners for g in ln.optim.param_groups]), real(batch, learners, cfg))[1])
    optim = {"lr_schedule": "linear", "lr_anneal_start": 1024, "lr_anneal_frames": 2048, "lr_final_factor": 0.25}
    cfg = from_dict({"env": {"num_envs": 8}, "optim": optim,
                     "collector": {"async_collection": False, "frames_per_batch": 1024, "total_frames": 3072},
                     "logger": {"log_dir": str(tmp_path), "exp_name": "lr", "progress_bar": False}})
    out = train(cfg)
    # updates after 0, 1024 and 2048 frames: factors 1, 1, 1 - 0.75 * 0.5
    factors = [1.0, 1.0, 0.625]
    assert len(seen) == 3
    for lrs, g in zip(seen, factors, strict=True):
        assert lrs == pytest.approx([3e-4 * g] * len(lrs))
    assert out["train/lr_factor"] == pytest.approx(0.625)
    state = load_checkpoint(tmp_path / "lr" / "checkpoint.pt")
    data = {**state["config"], "resume": True, "collector": {**state["config"]["collector"], "total_frames": 5120}}
    train(from_dict(data))
    # resumed at 3072 frames: u = 1 from then on, the final factor (not the config's 3e-4 again)
    assert seen[3:] == [pytest.approx([3e-4 * 0.25] * len(seen[3]))] * 2
