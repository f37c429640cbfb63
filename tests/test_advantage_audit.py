"""scripts/advantage_audit.py: the action actor's advantages after an ab reading, grouped by detector kind and
by how the episode ended (docs/reactivity_log.md, "Where PPO's steps go, from the clone")."""

import pytest
import torch
from _scripts import load_script
from tensordict import TensorDict

from laqbl_rl.transforms import BEGINNER, EXPERT


def _script():
    return load_script("advantage_audit")


def _rollout():
    """One env, 12 steps: an episode cut by the rollout's start (steps 0-1), a Beginner episode that reads the
    ab cell at step 3 and ends through at step 7, an Expert one that reads at step 9 and switches at 11."""
    t = 12
    z = lambda dtype=torch.float32: torch.zeros(1, t, dtype=dtype)  # noqa: E731
    phase = torch.tensor([[0, 1] * 6])
    done, abq, kind, reward = z(torch.bool), z(torch.long), z(torch.long), z()
    through, failed, term = z(torch.bool), z(torch.bool), z(torch.bool)
    done[0, [1, 7, 11]] = True
    term[0, [1, 7, 11]] = True
    abq[0, 3:8] = 1  # the reading at step 3 (the counter after the step)
    abq[0, 9:12] = 1  # the next episode's counter starts at 0 again: its reading at step 9
    kind[0, :8], kind[0, 8:] = BEGINNER, EXPERT
    reward[0, 7], reward[0, 11] = 1.4, 1.0
    through[0, 7] = True
    adv = torch.tensor([[9.0, 0, 0.5, 0, 0.3, 0, 0.2, 0, 0.7, 0, -0.4, 0]])
    value = torch.arange(t, dtype=torch.float32).unsqueeze(0) / 10
    qadv = torch.tensor([[0, 9.0, 0, 0.6, 0, -0.1, 0, 0.25, 0, 0.0, 0, 0.8]])
    query = torch.tensor([[0, 1, 0, 1, 0, 1, 0, 0, 0, 1, 0, 1]])
    nxt = TensorDict({"uncertain_query_count": abq, "done": done.unsqueeze(-1), "detector_kind": kind,
                      "reward": reward.unsqueeze(-1), "completed_uncertain": through, "query_failed": failed,
                      "terminated": term.unsqueeze(-1)}, batch_size=[1, t])
    return TensorDict({"phase": phase, "next": nxt, "action_advantage": adv.unsqueeze(-1),
                       "action_value": value.unsqueeze(-1), "action_valid": torch.ones(1, t, dtype=torch.bool),
                       "query_advantage": qadv.unsqueeze(-1), "query_valid": torch.ones(1, t, dtype=torch.bool),
                       "query": query}, batch_size=[1, t])


def test_audit_groups_the_moves_after_the_reading_by_kind_and_ending():
    out = _script().audit(_rollout())
    assert set(out) == {"beginner/through", "expert/switched"}  # the cut episode is left out
    b = out["beginner/through"]
    assert b["n"] == 1 and b["ret"] == pytest.approx(1.4)
    assert b["first_adv"] == pytest.approx(0.3) and b["value"] == pytest.approx(0.4)  # step 4: first move after 3
    assert b["sum_adv"] == pytest.approx(0.5) and b["moves"] == 2  # moves 4 and 6
    assert b["query_adv_q1"] == pytest.approx(-0.1) and b["query_adv_q0"] == pytest.approx(0.25)  # queries 5, 7
    e = out["expert/switched"]
    assert e["n"] == 1 and e["ret"] == pytest.approx(1.0)
    assert e["first_adv"] == pytest.approx(-0.4) and e["sum_adv"] == pytest.approx(-0.4)
    assert e["query_adv_q1"] == pytest.approx(0.8) and e["query_adv_q0"] is None


def test_gradient_check_steps_uphill_on_its_own_surrogate(tmp_path):
    """scripts/gradient_check.py's gradient is the policy gradient, not the loss's: a small step along it raises
    mean(A log pi) on the batch it came from, and a step against it lowers it (the sign it once had wrong)."""
    from laqbl_rl.training import from_dict
    from laqbl_rl.training.build import build_models, make_env_for

    gc = load_script("gradient_check")
    cfg = from_dict({"env": {"num_envs": 4}, "collector": {"frames_per_batch": 4 * 64},
                     "loss": {"lmbda": 1.0}, "logger": {"log_dir": str(tmp_path)}})
    torch.manual_seed(0)
    env = make_env_for(cfg, 4, 0, map_seed=0)
    models = build_models(cfg, env)
    td = _script().rollout_advantages(cfg, models, env, 64)
    env.close()
    grads = gc.policy_gradient(models, td)
    params = gc.actor_parameters(models)
    assert len(grads) == len(params) and any(float(g.abs().sum()) > 0 for g in grads)

    def surrogate() -> float:
        total = 0.0
        with torch.no_grad():
            for key, phase in models.phases.items():
                rows = td[td.get(f"{key}_valid") & (td.get("phase") == phase)]
                op = models.policies[key]
                feats = op.module[0](rows.select(*op.module[0].in_keys).clone())
                logp = op.get_policy_head().get_dist(feats).log_prob(rows.get(key))
                total += float((rows.get(f"{key}_advantage").reshape(-1) * logp).mean())
        return total

    start = [p.detach().clone() for p in params]
    norm = float(torch.sqrt(sum((g**2).sum() for g in grads)))
    values = {}
    for eps in (-1e-3, 0.0, 1e-3):
        with torch.no_grad():
            for p, x, g in zip(params, start, grads):
                p.copy_(x + eps * g / norm)
        values[eps] = surrogate()
    assert values[1e-3] > values[0.0] > values[-1e-3]


def test_the_interference_probes_are_the_first_moves_after_each_reading():
    """--interference probes the first move after each episode's first ab reading, per detector kind."""
    probes = _script().first_moves_after_reading(_rollout())
    assert dict(probes) == {"beginner": [(0, 4)], "expert": [(0, 10)]}


def _untrained_rollout(tmp_path, lr: float, privileged: bool = False, models_out: list | None = None):
    """An untrained `ours` on the Fig. 5 task (one map), its checkpoint state and a rollout with advantages."""
    from laqbl_rl.training import from_dict
    from laqbl_rl.training.build import build_models, make_env_for
    from laqbl_rl.training.config import to_dict

    cfg = from_dict({"env": {"num_envs": 8, "task_sampler": "fig5", "query_failure_prob": 0.0},
                     "collector": {"frames_per_batch": 8 * 64}, "optim": {"lr": lr},
                     "model": {"privileged_critic": privileged}, "logger": {"log_dir": str(tmp_path)}})
    torch.manual_seed(0)
    env = make_env_for(cfg, 8, 0, map_seed=0)
    models = build_models(cfg, env)
    if models_out is not None:
        models_out.append(models)
    td = _script().rollout_advantages(cfg, models, env, 256)
    env.close()
    return cfg, {"models": models.state_dict(), "config": to_dict(cfg)}, td


@pytest.mark.parametrize("lr", [0.0, 1e-2])
def test_interference_measures_one_update_from_fresh_copies(tmp_path, lr):
    """--interference: one update per group (Expert / Beginner / both episodes' decisions) from a fresh copy
    of the checkpoint; at lr 0 no update moves log pi of the probed moves, at lr 1e-2 updates do; the
    checkpoint state it starts from is left as it was."""
    cfg, state, td = _untrained_rollout(tmp_path, lr)
    before = {k: v.clone() for k, v in state["models"].items()}
    out = _script().interference(cfg, state, str(tmp_path / "none.pt"), td, repeats=1, sample=64, seed=3)
    assert set(out) == {"expert", "beginner", "both", "probes", "probe_p_mode"}
    assert out["probes"] and all(n > 0 for n in out["probes"].values())  # first moves after readings exist
    assert all(0 < out[g]["decisions"] <= 64 for g in ("expert", "beginner", "both"))
    deltas = [out[g][f"dlogp_{k}"] for g in ("expert", "beginner", "both") for k in out["probes"]]
    if lr == 0.0:
        assert all(abs(d) < 1e-6 for d in deltas)
    else:
        assert any(abs(d) > 1e-4 for d in deltas)
    assert all(torch.equal(before[k], v) for k, v in state["models"].items())


@pytest.mark.parametrize("lr", [0.0, 1e-2])
def test_gradient_check_one_ppo_update_reports_the_update_it_took(tmp_path, lr):
    """--ppo-update: one trainer update from the checkpoint; its reported length is the distance the actors'
    parameters moved (0 at lr 0), its cosine is with the given gradient, the two evaluated points are the
    updated parameters and a gradient step of that same length, and the checkpoint state is left as it was."""
    from types import SimpleNamespace

    from laqbl_rl.training.build import build_models, make_env_for

    gc = load_script("gradient_check")
    cfg, state, td = _untrained_rollout(tmp_path, lr)
    before = {k: v.clone() for k, v in state["models"].items()}
    env = make_env_for(cfg, 8, 0, map_seed=0)
    models = build_models(cfg, env)
    env.close()
    models.load_state_dict(state["models"])
    grads = gc.policy_gradient(models, td)
    norm = float(torch.sqrt(sum((g**2).sum() for g in grads)))
    start = [p.detach().clone() for p in gc.actor_parameters(models)]
    scored = []

    def score(params):
        scored.append([p.clone() for p in params])
        return {"call": len(scored)}

    a = SimpleNamespace(seed=5, update_envs=4, checkpoint=str(tmp_path / "none.pt"))
    out = gc.one_ppo_update(a, state, start, grads, norm, score)
    assert out["after_ppo_update"] == {"call": 1} and out["after_gradient_step_of_that_length"] == {"call": 2}
    moved = float(torch.sqrt(sum(((y - x) ** 2).sum() for x, y in zip(start, scored[0]))))
    along = float(torch.sqrt(sum(((y - x) ** 2).sum() for x, y in zip(start, scored[1]))))
    u = out["ppo_update"]
    assert u["frames"] == cfg.collector.frames_per_batch
    assert u["length"] == pytest.approx(moved, rel=1e-5, abs=1e-9)
    assert along == pytest.approx(moved, rel=1e-4, abs=1e-9)  # the gradient step is as long as the update
    assert -1.0 <= u["cosine_with_gradient"] <= 1.0
    if lr == 0.0:
        assert u["length"] == 0.0 and u["cosine_with_gradient"] == 0.0
    else:
        assert u["length"] > 1e-3
        dot = sum(((y - x) * g).sum() for x, y, g in zip(start, scored[0], grads))
        assert u["cosine_with_gradient"] == pytest.approx(float(dot) / (moved * norm), rel=1e-4)
    assert all(torch.equal(before[k], v) for k, v in state["models"].items())


def test_truth_probe_measures_how_much_the_privileged_critic_reads_the_truth(tmp_path):
    """--truth-probe: per detector kind (all moves after the reading, and the first alone) the action critic's
    values with the truth's slot as it was and moved between the two heaviest slots; an untrained privileged
    critic depends on it (abs_diff > 0); with its weights on f(x_truth) zeroed it cannot (every difference 0)."""
    made = []
    _cfg, _state, td = _untrained_rollout(tmp_path, 0.0, privileged=True, models_out=made)
    models = made[0]
    out = _script().truth_probe(models, td)
    kinds = [k for k in out if "/" not in k]
    assert kinds and all(f"{k}/first_only" in out for k in kinds)
    for g in out.values():
        assert g["n"] > 0 and 0.0 <= g["truth_on_heaviest"] <= 1.0
        assert g["abs_diff"] >= abs(g["v_heavy_minus_light"])
    assert any(g["abs_diff"] > 1e-4 for g in out.values())
    first = models.policies["action"].get_value_head().module[0]
    trunk = models.policies["action"].module[0].module
    with torch.no_grad():
        first.weight[:, trunk.out_features:] = 0.0  # the critic no longer sees f(x_truth)
    blind = _script().truth_probe(models, td)
    assert set(blind) == set(out)
    for g in blind.values():
        assert g["abs_diff"] < 1e-6 and abs(g["v_truth"] - g["v_swapped"]) < 1e-6
