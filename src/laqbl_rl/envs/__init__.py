"""Environments: the batched grid world (``GridLTLEnv``) and factories returning a method's full stack."""

from laqbl_rl.envs.factory import METHODS, make_grid_env, stack_transforms
from laqbl_rl.envs.grid import GridLTLEnv

__all__ = ["GridLTLEnv", "METHODS", "make_grid_env", "stack_transforms"]
