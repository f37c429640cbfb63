"""loss.guide_imitation_coeff (training.guide_imitation): the guides' moves are imitated where their decision-point
advantage is positive; the PPO term's entries stay those of the agent's own moves."""

import copy

import pytest
import torch
from _guided_batch import ZeroCriticLearner, guided_phase_batch

from laqbl_rl.methods import MOVE_PHASE
from laqbl_rl.training import from_dict
from laqbl_rl.training import trainer as tm
from laqbl_rl.training.build import build_models, make_env_for
from laqbl_rl.training.config import ConfigError
from laqbl_rl.training.guide_imitation import guide_imitation_loss
from laqbl_rl.training.guided import GUIDED, GuidedSwitch


def test_the_loss_weights_each_log_prob_by_its_positive_advantage_over_the_scale():
    log_prob = torch.tensor([-1.0, -2.0, -0.5], requires_grad=True)
    advantage = torch.tensor([2.0, -1.0, 0.5], requires_grad=True)
    loss = guide_imitation_loss(log_prob, advantage, scale=2.0)
    # weights max(A, 0) / 2 = 1, 0, 0.25: -(-1 * 1 + -2 * 0 + -0.5 * 0.25) / 3
    assert loss.item() == pytest.approx(1.125 / 3)
    loss.backward()
    assert torch.allclose(log_prob.grad, torch.tensor([-1.0, 0.0, -0.25]) / 3)
    assert advantage.grad is None  # the weights carry no gradient
    assert guide_imitation_loss(torch.zeros(0), torch.zeros(0, 1), 1.0).item() == 0.0
    with pytest.raises(ValueError, match="scale > 0"):
        guide_imitation_loss(log_prob, advantage, 0.0)
    with pytest.raises(ValueError, match="3 log-probs for 2 advantages"):
        guide_imitation_loss(log_prob, advantage[:2], 1.0)


def test_the_guided_moves_count_as_decisions_for_their_advantage_only(monkeypatch):
    """``_guide_advantages`` hands decision_point_gae the move steps with the guided ones, writes only
    ``<key>_guide_advantage`` and returns the guided moves with a complete advantage."""
    calls = []

    def capture(reward, done, own, value, *args):
        calls.append(own.clone())
        return torch.full_like(reward, 7.0), torch.full_like(reward, 3.0), torch.ones_like(own)

    monkeypatch.setattr(tm, "decision_point_gae", capture)
    batch, phase, guided = guided_phase_batch()
    mask = tm._guide_advantages(batch, ZeroCriticLearner("action", MOVE_PHASE), from_dict({}))
    assert torch.equal(calls[0], phase == MOVE_PHASE)  # guided moves included
    assert torch.equal(mask, guided)
    assert (batch.get("action_guide_advantage") == 7.0).all()
    assert "action_advantage" not in batch.keys() and "action_value_target" not in batch.keys()


def test_guide_imitation_is_checked_at_the_door():
    with pytest.raises(ConfigError, match="guide_imitation_coeff must be >= 0"):
        from_dict({"loss": {"guide_imitation_coeff": -1.0}})
    with pytest.raises(ConfigError, match="this run has none: set collector.guided_switch_prob > 0"):
        from_dict({"loss": {"guide_imitation_coeff": 0.5}})
    cfg = from_dict({"loss": {"guide_imitation_coeff": 0.5},
                     "collector": {"async_collection": False, "guided_switch_prob": 1.0}})
    assert cfg.loss.guide_imitation_coeff == 0.5


def _guided_batch():
    cfg = from_dict({"seed": 1, "env": {"num_envs": 8, "depth": "2", "p_expert": 0.0, "query_failure_prob": 0.0},
                     "loss": {"guide_imitation_coeff": 1.0, "entropy_coeff": 0.0, "epochs": 4}, "optim": {"lr": 0.001},
                     "collector": {"async_collection": False, "guided_switch_prob": 1.0}})
    torch.manual_seed(0)
    env = make_env_for(cfg, cfg.env.num_envs, 0, map_seed=cfg.training_map_seed)
    models = build_models(cfg, env)
    with torch.no_grad():
        batch = env.rollout(128, GuidedSwitch(env, models.policy, 1.0, 4, seed=1), break_when_any_done=False,
                            auto_reset=True)
    env.close()
    return cfg, models, batch


def test_a_step_with_the_term_raises_the_guided_moves_log_prob_where_they_did_better():
    """From the same weights and minibatches, one update with the term (every guided move given advantage 1)
    raises the mean log-prob of the guided moves by more than the PPO step alone."""
    cfg, models, batch = _guided_batch()
    assert batch.get(GUIDED).any()
    gains = {}
    for coeff in (0.0, 5.0):
        run_models = copy.deepcopy(models)
        ln = next(ln for ln in tm._make_learners(cfg, run_models) if ln.phase == MOVE_PHASE)
        td = batch.clone()
        own = tm._advantages(td, ln, cfg)
        data = td.select(*tm._minibatch_keys(ln))[own]
        gmask = tm._guide_advantages(td, ln, cfg)
        guide = td.select(*ln.trunk.in_keys, ln.key, "action_guide_advantage")[gmask]
        guide.set("action_guide_advantage", torch.ones(guide.shape[0], 1))

        before = _mean_log_prob(ln, guide)
        torch.manual_seed(3)  # the same minibatches in both runs
        out = tm.update_actor(ln, data, _with_coeff(cfg, coeff), guide, 1.0)
        gains[coeff] = _mean_log_prob(ln, guide) - before
        assert out["loss_guide_imitation"] > 0.0
    assert gains[5.0] > gains[0.0] + 0.1


@torch.no_grad()
def _mean_log_prob(ln, guide) -> float:
    g = ln.trunk(guide.clone())
    return float(ln.head.get_dist(g).log_prob(g.get(ln.key)).mean())


def _with_coeff(cfg, coeff):
    from laqbl_rl.training.config import to_dict

    d = to_dict(cfg)
    d["loss"]["guide_imitation_coeff"] = coeff
    return from_dict(d)


def test_a_run_with_the_term_trains_and_logs_it(tmp_path):
    """A short run with the guides and the term logs the term, the guided moves it saw and their positive share."""
    from laqbl_rl.training import train

    cfg = from_dict({"seed": 1, "env": {"num_envs": 8, "depth": "2", "p_expert": 0.0, "query_failure_prob": 0.0},
                     "collector": {"frames_per_batch": 1024, "total_frames": 2048, "async_collection": False,
                                   "guided_switch_prob": 1.0},
                     "loss": {"guide_imitation_coeff": 0.5},
                     "logger": {"progress_bar": False, "log_dir": str(tmp_path)}})
    out = train(cfg)
    assert out["frames"] == 2048
    assert out["action/guide_moves"] > 0 and 0.0 <= out["action/guide_positive_share"] <= 1.0
    assert out["action/loss_guide_imitation"] >= 0.0
    assert "query/loss_guide_imitation" not in out  # the query policy is never guided
    assert (tmp_path / cfg.run_name / "logs" / "scalars" / "action" / "loss_guide_imitation.csv").exists()
