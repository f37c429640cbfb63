"""Atomic checkpoints and resumption (README, "Training").

A checkpoint holds the models, the optimizers, the transforms' state, the RNG states, the frame and
update counters and the config. It is written to a temporary file in the same folder and moved over
the old one with ``os.replace``, so a run killed while saving keeps its previous checkpoint intact.
"""

from __future__ import annotations

import os
import random
import tempfile
from pathlib import Path

import torch

__all__ = [
    "CheckpointError",
    "load_checkpoint",
    "load_policy_for_eval",
    "rng_state",
    "save_checkpoint",
    "set_rng_state",
]

FORMAT = "laqbl_rl-checkpoint-v1"


class CheckpointError(RuntimeError):
    """A checkpoint is missing, unreadable or not one of ours."""


def rng_state() -> dict:
    return {"torch": torch.get_rng_state(), "python": random.getstate()}


def set_rng_state(state: dict) -> None:
    torch.set_rng_state(state["torch"])
    random.setstate(state["python"])


def save_checkpoint(path: str | os.PathLike, state: dict) -> None:
    """Write ``state`` to ``path`` atomically (temp file + rename in the same folder)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes it owner-only; a checkpoint gets the usual file mode
    try:
        with os.fdopen(fd, "wb") as f:
            torch.save({"format": FORMAT, **state}, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def load_checkpoint(path: str | os.PathLike) -> dict:
    """Read a checkpoint; raises :class:`CheckpointError` saying what is wrong and what to do."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"no checkpoint at {path}: train first, or pass the path of an existing one")
    try:
        state = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as e:  # torch raises many kinds for a truncated or foreign file
        raise CheckpointError(
            f"checkpoint {path} is unreadable ({type(e).__name__}: {e}); it is corrupt or not a torch file: "
            "delete it to start over, or point to another checkpoint"
        ) from None
    if not isinstance(state, dict) or state.get("format") != FORMAT:
        raise CheckpointError(f"{path} is not a laqbl_rl checkpoint (expected format {FORMAT!r})")
    return state


def load_policy_for_eval(path, env_name: str, num_envs: int, seed: int, method: str | None = None, **options):
    """Rebuild a checkpoint's env stack and policy for ``laqbl_rl.evaluate`` (sampling from the policy).

    The map is the training run's (``map_seed`` = its seed) unless ``map_seed`` is given; the episodes
    follow ``seed``, which should differ from the training seeds.
    """
    from tensordict.nn import InteractionType, set_interaction_type

    from .config import from_dict
    from .trainer import build_models, make_env_for

    state = load_checkpoint(path)
    cfg = from_dict(state["config"])
    if method is not None and method != cfg.method:
        raise ValueError(f"checkpoint {path} was trained with method={cfg.method!r}, not {method!r}")
    if env_name != cfg.env.name:
        raise ValueError(f"checkpoint {path} was trained on env {cfg.env.name!r}, not {env_name!r}")
    if options.get("map_seed") is None:
        options["map_seed"] = cfg.seed
    env = make_env_for(cfg, num_envs, seed, **options)
    models = build_models(cfg, env)
    models.load_state_dict(state["models"])
    models.eval()
    policy_module = models.policy

    def policy(td):
        with set_interaction_type(InteractionType.RANDOM):
            return policy_module(td)

    return env, policy, {"frames": state["frames"], "config": state["config"]}
