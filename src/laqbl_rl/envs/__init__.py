"""Environments: the batched grid world (``GridLTLEnv``) and factories returning a method's full stack."""

from laqbl_rl.envs.factory import METHODS, make_grid_env, stack_transforms
from laqbl_rl.envs.grid import GridLTLEnv

__all__ = ["GridLTLEnv", "METHODS", "make_grid_env", "stack_transforms", "GridGymEnv"]


def __getattr__(name):
    if name == "GridGymEnv":
        from laqbl_rl.envs.gym_adapter import GridGymEnv

        return GridGymEnv
    raise AttributeError(f"module 'laqbl_rl.envs' has no attribute {name!r}")


def _register_gymnasium() -> None:
    import gymnasium

    if "laqbl/Grid-v0" not in gymnasium.registry:
        gymnasium.register(id="laqbl/Grid-v0", entry_point="laqbl_rl.envs.gym_adapter:GridGymEnv")


_register_gymnasium()
