"""Paper Figs. 4 and 5: the fig4 task sampler, the policy-map builder (laqbl_rl.policy_maps), the feature
rollouts and CCA of the belief-embedding experiment (laqbl_rl.embedding_analysis), and the two scripts."""

import importlib.util
import json
import random
from pathlib import Path

import numpy as np
import pytest
import torch

from laqbl_rl import keys
from laqbl_rl.belief import Belief
from laqbl_rl.embedding_analysis import cca_correlation, collect_features
from laqbl_rl.envs import make_grid_env
from laqbl_rl.envs.cells import UP
from laqbl_rl.envs.grid import GridLTLEnv
from laqbl_rl.graphs import FormulaVocabulary, decode
from laqbl_rl.ltl import FALSE, parse
from laqbl_rl.ltl.samplers import FIG4_TASKS, FIG5_TASK, SECTION_VA_TASKS, make_sampler
from laqbl_rl.policy_maps import belief_after_query, fresh_agent, map_tensordict, policy_map
from laqbl_rl.training.build import build_models
from laqbl_rl.training.checkpoint import rng_state, save_checkpoint
from laqbl_rl.training.config import from_dict, to_dict

ROOT = Path(__file__).resolve().parents[1]
PROPS = GridLTLEnv.propositions


def _script(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _cfg(**env):
    return from_dict({"method": env.pop("method", "ours"), "env": env})


# -- the fig4 sampler -------------------------------------------------------------------------------------

def test_fig4_sampler_draws_the_six_until_tasks():
    sampler = make_sampler("fig4")
    assert [(str(t.formula), str(t.uncertain)) for t in sampler.tasks] == \
        [(str(parse(f)), str(parse(u))) for f, u in SECTION_VA_TASKS]
    assert FIG4_TASKS is SECTION_VA_TASKS and sampler.count() == 6
    rng = random.Random(0)
    drawn = {sampler(rng).formula for _ in range(300)}
    assert drawn == {t.formula for t in sampler.tasks}
    assert all(any(s.op == "until" for s in f.subformulas()) for f in drawn)
    assert sum(t.uncertain is not FALSE for t in sampler.tasks) == 4  # two tasks treat a / b as hazards
    assert sampler.max_formula_size() <= 64  # fits the default N
    with pytest.raises(ValueError, match="'fig4'"):
        make_sampler("fig_4")
    env = make_grid_env(2, "regular_query", 0, task_sampler="fig4", detector="accuracy", query_failure_prob=0.0)
    env.reset()
    assert env.transform[-1].episodes[0].task in sampler.tasks


def test_fig4_recipe_is_the_section_va_setting():
    from omegaconf import OmegaConf

    cfg = OmegaConf.load(ROOT / "recipes" / "experiment" / "fig4.yaml")
    assert (cfg.method, cfg.env.task_sampler, cfg.env.detector, cfg.env.query_failure_prob) == \
        ("regular_query", "fig4", "accuracy", 0.0)


# -- policy maps ------------------------------------------------------------------------------------------

def test_map_tensordict_agent_centric_rows_are_the_envs_view_from_each_cell():
    """agent_centric=True: row i is what an agent-centric env shows with the agent on cell i (checked against
    the env itself after a move, and against the fixed view rolled); a fixed-view template off the centre is
    refused."""
    env = make_grid_env(1, "ours", 3, task_sampler="fig5", agent_centric=True)
    reset = env.reset()
    td = map_tensordict(reset, PROPS, agent_centric=True)
    obs = td.get(keys.OBSERVATION)
    fixed = map_tensordict(make_grid_env(1, "ours", 3, task_sampler="fig5").reset(), PROPS)
    for i in range(49):
        r, c = divmod(i, 7)
        assert torch.equal(obs[i, :-1], torch.roll(fixed.get(keys.OBSERVATION)[i, :-1], (3 - r, 3 - c), (1, 2)))
        assert obs[i, -1, 3, 3] == 1 and obs[i, -1].sum() == 1
    moved = env.step(reset.clone().set(keys.ACTION, torch.tensor([UP])))["next"]
    assert torch.equal(obs[2 * 7 + 3], moved.get(keys.OBSERVATION)[0])
    fixed_env = make_grid_env(1, "ours", 3, task_sampler="fig5")
    off_centre = fixed_env.step(fixed_env.reset().set(keys.ACTION, torch.tensor([UP])))["next"]
    with pytest.raises(ValueError, match="agent at the centre"):
        map_tensordict(off_centre, PROPS, agent_centric=True)


def test_map_tensordict_places_the_agent_and_sets_the_belief():
    env = make_grid_env(1, "ours", 3, task_sampler="fig5")
    reset = env.reset()
    task = make_sampler("fig5").tasks[0]
    belief = belief_after_query(task, {"a": 0.8, "b": 0.2})
    td = map_tensordict(reset, PROPS, belief)
    assert td.batch_size == torch.Size([49])
    obs = td.get(keys.OBSERVATION)
    for i in range(49):
        agent = torch.zeros(7, 7)
        agent[i // 7, i % 7] = 1.0
        assert torch.equal(obs[i, -1], agent)
        assert torch.equal(obs[i, :-1], reset.get(keys.OBSERVATION)[0, :-1])  # the same map
    # the env's own observation of the agent at the start (3, 3) and one move up (2, 3)
    assert torch.equal(obs[3 * 7 + 3], reset.get(keys.OBSERVATION)[0])
    moved = env.step(reset.clone().set(keys.ACTION, torch.tensor([UP])))["next"]
    assert torch.equal(obs[2 * 7 + 3], moved.get(keys.OBSERVATION)[0])
    # the belief: F e | ... with 0.8 first, F d | ... with 0.2, in every row; the rest empty
    w, mask = td.get(keys.BELIEF_WEIGHTS), td.get(keys.BELIEF_MASK)
    assert torch.allclose(w[:, :2], torch.tensor([0.8, 0.2]).expand(49, 2)) and not w[:, 2:].any()
    assert mask[:, :2].all() and not mask[:, 2:].any()
    vocab = FormulaVocabulary(PROPS)
    slots = [decode(td.get(keys.BELIEF_TOKENS)[17, s], td.get(keys.BELIEF_PARENTS)[17, s],
                    td.get(keys.BELIEF_EDGE_TYPES)[17, s], vocab) for s in range(2)]
    assert slots == [parse("F e | F (b & F d) | F (l & F c)"), parse("F (a & F e) | F d | F (l & F c)")]
    # no belief given: the reset's (the task, weight 1)
    start = map_tensordict(reset, PROPS)
    assert torch.equal(start.get(keys.BELIEF_WEIGHTS), reset.get(keys.BELIEF_WEIGHTS).expand(49, -1))


def test_belief_after_query_is_eq2_and_checks_its_input():
    task = make_sampler("fig5").tasks[0]
    ref = Belief(task.formula, task.uncertain)
    ref.update([(frozenset("a"), 0.95), (frozenset("b"), 0.05)])
    assert belief_after_query(task, {"a": 0.95, "b": 0.05}) == ref.formulas()
    assert list(belief_after_query(task, {"a": 0.5, "b": 0.5}).values()) == [0.5, 0.5]
    with pytest.raises(ValueError, match="summing to 1"):
        belief_after_query(task, {"a": 0.8, "b": 0.8})


def test_map_tensordict_refuses_more_formulas_than_slots():
    env = make_grid_env(1, "ltl2action", 0, task_sampler="fig5")  # the most-likely belief: K = 1 slot
    belief = belief_after_query(make_sampler("fig5").tasks[0], {"a": 0.5, "b": 0.5})
    with pytest.raises(ValueError, match=r"2 formulas but the env stack holds 1 slots \(K\)"):
        map_tensordict(env.reset(), PROPS, belief)


@pytest.mark.parametrize("method", ["ours", "regular_query", "query_action"])
def test_policy_map_has_one_entry_per_cell_and_is_the_policy(method):
    cfg = _cfg(method=method, task_sampler="fig5")
    env = make_grid_env(1, method, 0, task_sampler="fig5")
    models = fresh_agent(cfg, env)
    reset = env.reset()
    pm = policy_map(models, map_tensordict(reset, PROPS))
    assert pm.move.shape == (7, 7) and pm.move_probs.shape == (7, 7, 4) and pm.query_prob.shape == (7, 7)
    assert torch.equal(pm.move, pm.move_probs.argmax(-1))
    assert torch.allclose(pm.move_probs.sum(-1), torch.ones(7, 7))
    # the centre cell is the start: the same as the policies on the env's own reset output
    with torch.no_grad():
        logits = models.policies[keys.ACTION].get_policy_operator()(reset.clone()).get("action_logits")[0]
    probs = logits.softmax(-1)
    assert torch.allclose(pm.move_probs[3, 3], probs[:4] / probs[:4].sum(), atol=1e-6)
    if method == "ours":
        with torch.no_grad():
            q = models.policies[keys.QUERY].get_policy_operator()(reset.clone()).get("query_logits")[0]
        assert torch.allclose(pm.query_prob[3, 3], q.softmax(-1)[1], atol=1e-6)
        assert pm.query_prob.std() > 0  # it depends on the agent's cell
    elif method == "query_action":
        assert torch.allclose(pm.query_prob[3, 3], probs[4], atol=1e-6)
    else:  # regular_query queries on every query step: no probability to show
        assert pm.query_prob.isnan().all()


# -- Fig. 4: features and CCA -----------------------------------------------------------------------------

def test_cca_recovers_a_known_correlation():
    rng = np.random.default_rng(0)
    n = 5000
    y, e1, e2 = rng.normal(size=(3, n))
    assert cca_correlation(np.c_[y + e1, e2], y) == pytest.approx(1 / np.sqrt(2), abs=0.03)  # corr(y + e, y)
    assert cca_correlation(np.c_[y + e1, e1], y) == pytest.approx(1.0, abs=1e-6)  # x1 - x2 = y: canonical
    assert cca_correlation(np.c_[e1, e2], y) < 0.06  # independent
    with pytest.raises(ValueError, match="constant"):
        cca_correlation(np.c_[e1, e2], np.ones(n))


def test_collect_features_flags_the_rows_after_an_ab_query():
    cfg = _cfg(method="regular_query", task_sampler="fig4", detector="accuracy", query_failure_prob=0.0)
    env = make_grid_env(8, "regular_query", 5, task_sampler="fig4", detector="accuracy", query_failure_prob=0.0)
    torch.manual_seed(0)
    d = collect_features(env, fresh_agent(cfg, env), 160)
    n = len(d["task"])
    assert n == 8 * 80  # move steps: every other env step
    assert d["features"].shape == (n, d["state_dim"] + 32) and set(d["task"]) <= set(range(6))
    assert ((d["confidence"] >= 0.6) & (d["confidence"] <= 1.0)).all()
    obs = d["observed"]
    assert 20 < obs.sum() < n
    assert (d["entropy"][~obs] == 0).all()  # before the ab query the belief holds the task alone
    assert (d["entropy"][obs & (d["confidence"] < 1)] > 0).mean() > 0.9
    assert np.isnan(d["reported_a"][~obs]).all()  # O(a) of the first ab query: p on one of a, b
    assert np.allclose(np.maximum(d["reported_a"][obs], 1 - d["reported_a"][obs]), d["confidence"][obs])


# -- the scripts ------------------------------------------------------------------------------------------

def test_fig4_script_writes_cca_before_and_after(tmp_path):
    cfg = _cfg(method="regular_query", task_sampler="fig4", detector="accuracy", query_failure_prob=0.0)
    env = make_grid_env(1, "regular_query", 0, task_sampler="fig4", detector="accuracy")
    ckpt = tmp_path / "checkpoint.pt"
    torch.manual_seed(cfg.seed)  # the trainer's initialisation: the script's "before" models are these
    save_checkpoint(ckpt, {"models": build_models(cfg, env).state_dict(), "frames": 0, "updates": 0,
                           "optimizers": {}, "rng": rng_state(), "config": to_dict(cfg)})
    out = {k: str(tmp_path / f"fig4.{k}") for k in ("json", "points", "png")}
    args = ["--checkpoint", str(ckpt), "--num-envs", "8", "--steps", "120", "--max-points", "50"]
    mod = _script("fig4_belief_embedding")
    assert mod.main(args + [f"--{k}={v}" for k, v in out.items()]) == 0
    res = json.loads(Path(out["json"]).read_text())
    for phase in ("before", "after"):
        assert 0.0 <= res[phase]["cca"] <= 1.0 and res[phase]["rows"] == 8 * 60
        assert res[phase]["rows_in_cca"] == sum(res[phase]["rows_in_cca_per_task"]) > 0
    assert res["before"] == res["after"]  # a checkpoint of the initial models: "before" is that initialisation
    assert len(Path(out["points"]).read_text().splitlines()) == 1 + 2 * 50
    Path(out["png"]).unlink()
    assert mod.main(["--from-results"] + [f"--{k}={v}" for k, v in out.items()]) == 0
    assert Path(out["png"]).stat().st_size > 10_000


def test_fig5_script_draws_the_five_maps(tmp_path):
    out = {"json": str(tmp_path / "fig5.json"), "png": str(tmp_path / "fig5.png")}
    mod = _script("fig5_policy_maps")
    assert mod.main([f"--{k}={v}" for k, v in out.items()]) == 0  # the committed fig3b checkpoints
    res = json.loads(Path(out["json"]).read_text())
    assert res["task"] == FIG5_TASK[0] and [p["method"] for p in res["panels"]] == ["ltl2action"] + ["ours"] * 4
    assert all(np.shape(p[k]) == (7, 7) for p in res["panels"] for k in ("move", "query_prob"))
    r, c = res["panels"][-1]["query_cell"]
    assert res["labels"][r][c] == "ab"
    assert sorted(res["panels"][-1]["belief"].values()) == [0.05, 0.95]
    assert list(res["panels"][0]["belief"].values()) == [1.0]
    Path(out["png"]).unlink()
    assert mod.main(["--from-results"] + [f"--{k}={v}" for k, v in out.items()]) == 0
    assert Path(out["png"]).stat().st_size > 10_000
