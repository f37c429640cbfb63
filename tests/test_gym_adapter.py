"""The gymnasium adapter (laqbl/Grid-v0): same implementation as the TorchRL stack, gymnasium API."""

import gymnasium as gym
import numpy as np
import torch
from gymnasium.utils.env_checker import check_env

import laqbl_rl.envs  # noqa: F401  (registers laqbl/Grid-v0)
from laqbl_rl.envs import make_grid_env

torch.set_num_threads(1)


def test_registered_and_passes_gymnasium_checker():
    env = gym.make("laqbl/Grid-v0", query_failure_prob=0.0)
    check_env(env.unwrapped, skip_render_check=True)
    assert isinstance(env.action_space, gym.spaces.Dict)
    assert set(env.observation_space.spaces) >= {"observation", "belief_weights", "phase"}


def test_baseline_action_spaces():
    assert gym.make("laqbl/Grid-v0", method="query_action").action_space == gym.spaces.Discrete(5)
    assert gym.make("laqbl/Grid-v0", method="regular_query").action_space == gym.spaces.Discrete(4)


def test_same_trajectory_as_the_torchrl_stack():
    """Stepping the adapter equals stepping make_grid_env(1, ...) with the same seed and actions."""
    gym_env = gym.make("laqbl/Grid-v0", query_failure_prob=0.0).unwrapped
    obs, _ = gym_env.reset(seed=7)
    ref = make_grid_env(1, "ours", 7, query_failure_prob=0.0)
    td = ref.reset()
    rng = np.random.default_rng(0)
    for _ in range(60):
        np.testing.assert_array_equal(obs["observation"], td["observation"][0].numpy())
        np.testing.assert_array_equal(obs["belief_weights"], td["belief_weights"][0].numpy())
        a = {"action": int(rng.integers(4)), "query": int(rng.integers(2))}
        obs, reward, term, trunc, info = gym_env.step(a)
        td["action"], td["query"] = torch.tensor([a["action"]]), torch.tensor([a["query"]])
        out, td = ref.step_and_maybe_reset(td)
        assert reward == out["next", "reward"].item()
        assert term == out["next", "terminated"].item()
        if term or trunc:
            break
