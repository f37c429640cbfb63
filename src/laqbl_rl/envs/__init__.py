"""Environments: the batched grid world (``GridLTLEnv``), the piping-inspection env (``PipeLTLEnv``) and
factories returning a method's full stack. The pipe env and ``make_pipe_env`` load lazily: ``import
laqbl_rl.envs`` does not import ManiSkill (it loads only when a pipe env renders)."""

from laqbl_rl.envs.factory import METHODS, make_grid_env, stack_transforms
from laqbl_rl.envs.grid import GridLTLEnv

__all__ = [
    "METHODS",
    "GridGymEnv",
    "GridLTLEnv",
    "PipeLTLEnv",
    "make_grid_env",
    "make_pipe_env",
    "stack_transforms",
]

_LAZY = {"GridGymEnv": "laqbl_rl.envs.gym_adapter", "make_pipe_env": "laqbl_rl.envs.pipe_factory",
         "PipeLTLEnv": "laqbl_rl.envs.pipe"}


def __getattr__(name):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'laqbl_rl.envs' has no attribute {name!r}")


def _register_gymnasium() -> None:
    import gymnasium

    if "laqbl/Grid-v0" not in gymnasium.registry:
        gymnasium.register(id="laqbl/Grid-v0", entry_point="laqbl_rl.envs.gym_adapter:GridGymEnv")


_register_gymnasium()
