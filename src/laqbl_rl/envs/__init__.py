"""Environments: the batched grid world (``GridLTLEnv``), the piping-inspection env (``PipeLTLEnv``, loaded
lazily: ``import laqbl_rl.envs`` does not import ManiSkill) and factories returning a method's full stack."""

from laqbl_rl.envs.factory import METHODS, make_grid_env, stack_transforms
from laqbl_rl.envs.grid import GridLTLEnv

__all__ = ["GridLTLEnv", "METHODS", "make_grid_env", "stack_transforms", "make_pipe_env", "PipeLTLEnv"]

_LAZY = {"make_pipe_env": "laqbl_rl.envs.pipe_factory", "PipeLTLEnv": "laqbl_rl.envs.pipe"}


def __getattr__(name):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
