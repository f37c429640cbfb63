"""``model.uncertain_head`` (beyond the paper): a second actor head for the decisions under an uncertain belief
(``laqbl_rl.models.uncertain_head``)."""

import pytest
import torch
from torch import nn

from laqbl_rl.models import ConfidenceGatedHead
from laqbl_rl.training import ConfigError, from_dict
from laqbl_rl.training.build import build_models, make_env_for
from laqbl_rl.training.checkpoint import load_models
from laqbl_rl.training.run_dir import warm_start_state


def _head():
    return nn.Sequential(nn.Linear(5, 8), nn.ReLU(), nn.Linear(8, 3))


def test_each_row_gets_the_head_of_its_belief_confidence():
    torch.manual_seed(0)
    gated = ConfidenceGatedHead(_head(), threshold=0.75)
    with torch.no_grad():
        gated.uncertain[2].bias.add_(10.0)  # the copies now differ
    x = torch.randn(4, 5)
    x[:, -1] = torch.tensor([1.0, 0.5, 0.95, 0.74])  # no reading, Beginner, Expert, just below the threshold
    out = gated(x)
    torch.testing.assert_close(out[[0, 2]], gated.certain(x[[0, 2]]))
    torch.testing.assert_close(out[[1, 3]], gated.uncertain(x[[1, 3]]))


def test_a_copy_learns_only_from_its_own_decisions():
    torch.manual_seed(0)
    gated = ConfidenceGatedHead(_head(), threshold=0.75)
    x = torch.randn(6, 5)
    x[:, -1] = torch.tensor([1.0, 1.0, 0.95, 0.95, 1.0, 0.9])  # all sure
    gated(x).sum().backward()
    assert all(p.grad is None or not p.grad.any() for p in gated.uncertain.parameters())
    assert all(p.grad.abs().sum() > 0 for p in gated.certain.parameters())
    gated.zero_grad()
    x[:, -1] = 0.5  # all unsure
    gated(x).sum().backward()
    assert all(not p.grad.any() for p in gated.certain.parameters())
    assert all(p.grad.abs().sum() > 0 for p in gated.uncertain.parameters())


def test_a_plain_heads_weights_load_into_both_copies_and_its_own_round_trip():
    torch.manual_seed(0)
    plain = _head()
    gated = ConfidenceGatedHead(_head(), threshold=0.75)
    gated.load_state_dict(plain.state_dict())
    for copy_ in (gated.certain, gated.uncertain):
        for a, b in zip(copy_.parameters(), plain.parameters()):
            assert torch.equal(a, b)
    assert gated.certain[0].weight.data_ptr() != gated.uncertain[0].weight.data_ptr()
    with torch.no_grad():
        gated.uncertain[2].bias.add_(1.0)
    again = ConfidenceGatedHead(_head(), threshold=0.75)
    again.load_state_dict(gated.state_dict())  # its own dict: each copy keeps its weights
    assert torch.equal(again.uncertain[2].bias, gated.uncertain[2].bias)
    assert not torch.equal(again.uncertain[2].bias, again.certain[2].bias)
    with pytest.raises(ValueError, match=r"in \(0, 1\]"):
        ConfidenceGatedHead(_head(), threshold=0.0)


@pytest.mark.parametrize("model, message", [
    ({"uncertain_head": 0.75}, "set model.belief_confidence=true too"),
    ({"uncertain_head": 1.5, "belief_confidence": True}, r"must be in \(0, 1\]"),
])
def test_config_checks_the_uncertain_head(model, message):
    with pytest.raises(ConfigError, match=message):
        from_dict({"model": model})


def test_a_run_without_the_option_warm_starts_one_with_it_as_the_same_policy(tmp_path):
    """init_from a checkpoint trained with one head: the gated run starts as exactly that policy (both copies
    are its head), and the warm-start check lets model.uncertain_head differ in that direction only."""
    from laqbl_rl.training import save_checkpoint, to_dict

    plain_cfg = from_dict({"model": {"belief_confidence": True}, "env": {"num_envs": 4}})
    env = make_env_for(plain_cfg, 4, seed=0, map_seed=0)
    torch.manual_seed(1)
    plain = build_models(plain_cfg, env)
    ckpt = tmp_path / "plain.pt"
    save_checkpoint(ckpt, {"models": plain.state_dict(), "config": to_dict(plain_cfg), "frames": 0, "updates": 0})
    gated_cfg = from_dict({"model": {"belief_confidence": True, "uncertain_head": 0.75}, "env": {"num_envs": 4},
                           "init_from": str(ckpt)})
    state = warm_start_state(gated_cfg)  # accepted
    gated = build_models(gated_cfg, env)
    load_models(gated, state, ckpt)
    td = env.rollout(12, break_when_any_done=False)  # some steps after readings, most before
    for key, op in plain.policies.items():
        a = op.get_policy_operator()(td.clone()).get(f"{key}_logits")
        b = gated.policies[key].get_policy_operator()(td.clone()).get(f"{key}_logits")
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    # the other way round (a gated checkpoint into a one-head run) is refused, naming the key
    save_checkpoint(ckpt, {"models": gated.state_dict(), "config": to_dict(gated_cfg), "frames": 0, "updates": 0})
    back = from_dict({"model": {"belief_confidence": True}, "env": {"num_envs": 4}, "init_from": str(ckpt)})
    with pytest.raises(ConfigError, match="model.uncertain_head: checkpoint 0.75, this run None"):
        warm_start_state(back)


def test_the_second_heads_get_their_own_learning_rate():
    from laqbl_rl.training.trainer import _make_learners

    cfg = from_dict({"model": {"belief_confidence": True, "uncertain_head": 0.75},
                     "optim": {"uncertain_head_lr": 3e-5}, "env": {"num_envs": 4}})
    env = make_env_for(cfg, 4, seed=0, map_seed=0)
    models = build_models(cfg, env)
    for ln in _make_learners(cfg, models):
        heads = [m for m in models.policies[ln.key].modules() if isinstance(m, ConfidenceGatedHead)]
        assert len(heads) == 1
        main, apart = ln.optim.param_groups
        assert main["lr"] == 3e-4 and apart["lr"] == 3e-5
        assert {id(p) for p in apart["params"]} == {id(p) for p in heads[0].uncertain.parameters()}
        assert {id(p) for p in heads[0].certain.parameters()} <= {id(p) for p in main["params"]}
    with pytest.raises(ConfigError, match="set model.uncertain_head too"):
        from_dict({"optim": {"uncertain_head_lr": 3e-5}})
