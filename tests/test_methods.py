"""One place per concept (issue 10): each method's spec (laqbl_rl.methods) against the stack and the agent
built from it, and the env defaults (laqbl_rl.env_options) against the factories, the training config and
the recipes' YAML files."""

from dataclasses import fields
from pathlib import Path

import pytest
import yaml

from laqbl_rl import keys
from laqbl_rl.env_options import EnvOptions, PipeOptions
from laqbl_rl.envs import make_grid_env
from laqbl_rl.envs.cells import NUM_MOVES
from laqbl_rl.methods import METHOD_SPECS, METHODS, MOVE_PHASE, QUERY_AS_ACTION, QUERY_PHASE, method_spec
from laqbl_rl.training import from_dict
from laqbl_rl.training.config import EnvConfig
from laqbl_rl.training.trainer import build_models
from laqbl_rl.transforms import BeliefProgression, EventDetector, QueryAsAction, QueryTurns

RECIPES = Path(__file__).resolve().parent.parent / "recipes"


def _transform(env, cls):
    found = [t for t in env.transform if isinstance(t, cls)]
    assert len(found) == 1, f"{cls.__name__} in {list(env.transform)}"
    return found[0]


@pytest.mark.parametrize("method", METHODS)
def test_the_stack_has_the_specs_query_transform_belief_and_action_keys(method):
    spec = method_spec(method)
    env = make_grid_env(2, method, seed=0)
    actors = spec.actors(NUM_MOVES)
    assert set(env.action_keys) == set(actors)
    for key, (phase, n) in actors.items():
        assert env.full_action_spec[key].space.n == n
        assert (phase is None) == (keys.PHASE not in env.observation_spec.keys())
    if spec.query == QUERY_AS_ACTION:
        _transform(env, QueryAsAction)
        assert not [t for t in env.transform if isinstance(t, QueryTurns)]
    else:
        assert _transform(env, QueryTurns).query_policy == spec.query_policy
    assert _transform(env, BeliefProgression).most_likely == spec.most_likely
    td = env.reset()
    if keys.PHASE in td.keys():
        assert (td.get(keys.PHASE) == MOVE_PHASE).all()
        td = env.rand_action(td)
        assert (env.step(td).get(("next", keys.PHASE)) == QUERY_PHASE).all()


@pytest.mark.parametrize("method", METHODS)
def test_the_agent_has_exactly_the_specs_actors(method):
    cfg = from_dict({"method": method, "env": {"num_envs": 2}, "collector": {"frames_per_batch": 2}})
    env = make_grid_env(2, method, seed=0)
    models = build_models(cfg, env)
    actors = method_spec(method).actors(NUM_MOVES)
    assert list(models.policies) == list(actors)
    assert models.phases == {key: phase for key, (phase, _n) in actors.items()}
    for key, (_phase, n) in actors.items():
        assert models.policies[key].get_policy_head().module[0].module[-1].out_features == n
    # the collection policy writes every action key of the env, and nothing is built that is not trained
    assert set(env.action_keys) <= set(models.policy.out_keys)
    assert {id(p) for p in models.parameters()} == {id(p) for p in models.policies.parameters()}


def test_method_names_and_unknown_method():
    assert METHODS == ("ours", "ltl2action", "regular_query", "query_action") == tuple(METHOD_SPECS)
    with pytest.raises(ValueError, match="unknown method 'nope'"):
        make_grid_env(1, "nope")


def test_factory_defaults_are_the_env_options():
    d = EnvOptions()
    env = make_grid_env(1, "ours", seed=0)
    detector, belief = _transform(env, EventDetector), _transform(env, BeliefProgression)
    assert (detector.kind, detector.p_expert, detector.p_high, detector.p_low) == (d.detector, d.p_expert, d.p_high,
                                                                                    d.p_low)
    assert _transform(env, QueryTurns).query_failure_prob == d.query_failure_prob
    assert (belief.bonus, belief.max_support, belief.max_nodes) == (d.bonus, d.max_support, d.max_nodes)
    assert env.base_env.max_steps == d.max_steps and env.base_env.new_map_each_episode == d.new_map_each_episode
    # the paper's setting (Section V.B)
    assert (d.p_expert, d.p_high, d.p_low, d.query_failure_prob, d.bonus, d.max_steps, d.depth) == \
        (0.5, 0.95, 0.5, 0.1, 0.4, 200, "2-4")
    with pytest.raises(TypeError, match="unknown option"):
        make_grid_env(1, "ours", render="cache")  # a pipe option


TRAINER_ENV_KEYS = {"name", "num_envs", "bonus_gate", "bonus_gate_window", "map_seed"}


def test_config_defaults_are_the_env_options():
    cfg = EnvConfig()
    for f in fields(PipeOptions):
        assert getattr(cfg, f.name) == getattr(PipeOptions(), f.name), f.name
    # the trainer's own env-group keys: the env's name and batch, the bonus gate (the trainer drives it), the map seed
    assert {f.name for f in fields(EnvConfig)} == {f.name for f in fields(PipeOptions)} | TRAINER_ENV_KEYS


@pytest.mark.parametrize("recipe, options", [("config_grid.yaml", EnvOptions), ("config_pipe.yaml", PipeOptions)])
def test_recipe_yaml_repeats_the_env_defaults(recipe, options):
    env = yaml.safe_load((RECIPES / recipe).read_text())["env"]
    deliberate = {"num_workers": 2} if options is PipeOptions else {}  # the pipe recipe renders in 2 processes
    defaults = options()
    for f in fields(options):
        want = deliberate.get(f.name, getattr(defaults, f.name))
        assert f.name in env, f"{recipe}: env.{f.name} missing"
        assert env[f.name] == want, f"{recipe}: env.{f.name} = {env[f.name]!r}, the default is {want!r}"
    assert set(env) == {f.name for f in fields(options)} | TRAINER_ENV_KEYS
    assert (env["bonus_gate"], env["bonus_gate_window"], env["map_seed"]) == (
        EnvConfig().bonus_gate, EnvConfig().bonus_gate_window, EnvConfig().map_seed)
