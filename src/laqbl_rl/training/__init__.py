"""Two-loss PPO training of LAQBL's action and query policies (:func:`train`)."""

from .advantage import decision_point_gae
from .checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from .config import ConfigError, TrainConfig, compose_recipe, from_dict, to_dict
from .trainer import train

__all__ = [
           "CheckpointError",
           "ConfigError",
           "TrainConfig",
           "compose_recipe",
           "decision_point_gae",
           "from_dict",
           "load_checkpoint",
           "save_checkpoint",
           "to_dict",
           "train",
]
