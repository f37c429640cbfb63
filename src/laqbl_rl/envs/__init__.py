"""Base environments (batched TorchRL ``EnvBase`` subclasses)."""

from laqbl_rl.envs.grid import GridLTLEnv

__all__ = ["GridLTLEnv"]
