"""Gymnasium adapter: ``gymnasium.make("laqbl/Grid-v0")`` for users outside TorchRL.

A thin wrapper over the same implementation: it steps the TorchRL stack of
:func:`~laqbl_rl.envs.make_grid_env` with one env and converts tensors to numpy.

====================  ==================================================================================
Observation           ``Dict``: ``observation`` (13x7x7 float), ``belief_tokens`` / ``belief_parents``
                      (K x N int16), ``belief_edge_types`` (K x N int8), ``belief_weights`` (K float),
                      ``belief_mask`` (K bool) and, for methods with query turns, ``phase`` (0 move, 1 query)
Action                ``ours``/``ltl2action``: ``Dict(action=Discrete(4), query=Discrete(2))``;
                      ``regular_query``: ``Discrete(4)``; ``query_action``: ``Discrete(5)`` (4 = query)
Reward                R_b + r~ at the step where the belief decides the task (see README, Semantics)
Termination           belief decided, or a query failure; truncation at ``max_steps`` (200)
Info                  ``success``, ``completed_uncertain``, ``query_failed``, ``detector_kind``
Options               ``method``, ``render_mode`` and every keyword of :func:`~laqbl_rl.envs.make_grid_env`
Render                ``render_mode="rgb_array"``: uint8 ``[336, 336, 3]`` (48 px a cell): the map with each
                      cell's proposition (letter and colour; the ab cells' true event small in their
                      corner), the agent (a ring) and its trail this episode; ``"ansi"``: the same as text
                      (``@`` the agent, ``*`` visited; :func:`laqbl_rl.render.ansi_grid`)
====================  ==================================================================================

``reset(seed=s)`` rebuilds the stack with seed ``s`` (map, episodes and detector draws follow it).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch
from torchrl.envs.utils import step_mdp

from .. import keys
from ..render import ansi_grid, draw_grid

__all__ = ["GridGymEnv"]

_OBS_KEYS = (keys.OBSERVATION, keys.BELIEF_TOKENS, keys.BELIEF_PARENTS, keys.BELIEF_EDGE_TYPES,
             keys.BELIEF_WEIGHTS, keys.BELIEF_MASK)
_INFO_KEYS = (keys.SUCCESS, keys.COMPLETED_UNCERTAIN, keys.QUERY_FAILED, keys.DETECTOR_KIND)


class GridGymEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array", "ansi"], "render_fps": 4}

    def __init__(self, method: str = "ours", seed: int = 0, render_mode: str | None = None, **options):
        from . import make_grid_env

        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"unknown render_mode {render_mode!r}; choose one of {self.metadata['render_modes']} "
                             "or None")
        self.render_mode = render_mode
        self._make = lambda s: make_grid_env(1, method, s, **options)
        self._env = self._make(seed)
        self.method = method
        spec = self._env.observation_spec
        self._obs_keys = [k for k in (*_OBS_KEYS, keys.PHASE) if k in spec.keys()]
        self.observation_space = gym.spaces.Dict({k: self._space(spec[k]) for k in self._obs_keys})
        actions = self._env.full_action_spec
        if keys.QUERY in actions.keys():
            self.action_space = gym.spaces.Dict({keys.ACTION: gym.spaces.Discrete(actions[keys.ACTION].n),
                                                 keys.QUERY: gym.spaces.Discrete(2)})
        else:
            self.action_space = gym.spaces.Discrete(actions[keys.ACTION].n)
        self._td = None
        self._trail = [self._agent()]

    def _agent(self) -> tuple[int, int]:
        return tuple(self._env.base_env.agent_pos[0].tolist())

    def render(self):
        """The map now (see the module docstring's Render row); ``None`` without a ``render_mode``."""
        base = self._env.base_env
        args = (base.event_map[0].numpy(), base.propositions, base.uncertain_groups, self._agent(), self._trail,
                base.group_truth[0].tolist())
        if self.render_mode == "rgb_array":
            return draw_grid(*args)
        if self.render_mode == "ansi":
            return ansi_grid(*args)
        return None

    @staticmethod
    def _space(s) -> gym.spaces.Space:
        shape = tuple(s.shape[1:])  # drop the batch dim
        if s.dtype == torch.bool:
            return gym.spaces.MultiBinary(shape)
        if len(shape) == 0 and not s.dtype.is_floating_point:  # phase
            return gym.spaces.Discrete(int(s.space.n))
        low = s.space.low.reshape(-1)[0].item() if hasattr(s.space, "low") else -np.inf
        high = s.space.high.reshape(-1)[0].item() if hasattr(s.space, "high") else np.inf
        dtype = torch.empty((), dtype=s.dtype).numpy().dtype
        return gym.spaces.Box(low, high, shape, dtype)

    def _obs(self, td) -> dict:
        out = {}
        for k in self._obs_keys:
            v = td.get(k)[0].numpy()
            out[k] = int(v) if v.ndim == 0 else v
        return out

    def reset(self, *, seed: int | None = None, options=None):
        super().reset(seed=seed)
        if seed is not None:
            self._env = self._make(seed)
        self._td = self._env.reset()
        self._trail = [self._agent()]
        return self._obs(self._td), {}

    def step(self, action):
        if self._td is None:
            raise RuntimeError("call reset() before step()")
        td = self._td
        if isinstance(action, dict):
            td.set(keys.ACTION, torch.tensor([int(action[keys.ACTION])]))
            td.set(keys.QUERY, torch.tensor([int(action[keys.QUERY])]))
        else:
            td.set(keys.ACTION, torch.tensor([int(action)]))
        td = self._env.step(td)
        nxt = td.get("next")
        reward = float(nxt.get(keys.REWARD).reshape(-1)[0])
        terminated = bool(nxt.get(keys.TERMINATED).reshape(-1)[0])
        truncated = bool(nxt.get(keys.TRUNCATED).reshape(-1)[0])
        info = {k: nxt.get(k).reshape(-1)[0].item() for k in _INFO_KEYS}
        self._td = step_mdp(td)
        self._trail.append(self._agent())
        return self._obs(nxt), reward, terminated, truncated, info
