"""Atomic checkpoints and resumption (README, "Training").

A checkpoint is data, not code: a dict of tensors, numbers, strings, lists, tuples and dicts, read with
``torch.load(weights_only=True)``, so a crafted file cannot run code when loaded. It holds
``format`` (:data:`FORMAT`), ``models`` (the state dict of the run's ``AgentModels``: actors and
critics), ``optimizers`` (each actor's Adam state dict, by action key), ``rng`` (the global torch and
Python ``random`` states), ``frames``, ``updates`` and ``config`` (the run's config as a dict).

It does *not* hold the env: not the transforms' state (beliefs, LTL progression, detector draws), not
the episodes in progress, not the collector. A resumed run re-creates the env stack from the config:
on the same map (``map_seed`` = the run's ``training_map_seed``: env.map_seed, else its seed) with fresh
episodes from a seed derived from the update count (``seed + 1_000_003 * updates``), so a resumed run
continues the training but is not step-for-step the run that was not interrupted.

It is written to a temporary file (``checkpoint.pt.<random>.tmp``) in the same folder and moved over
the old one with ``os.replace``, so a run killed while saving keeps its previous checkpoint intact; a
temp file left by a kill is removed when the next training starts in that folder
(:mod:`laqbl_rl.training.run_dir`).
"""

from __future__ import annotations

import os
import pickle
import random
import tempfile
from dataclasses import fields, replace
from pathlib import Path

import torch

from .config import EnvConfig

__all__ = [
    "EVAL_ACTIONS",
    "EVAL_SETTINGS",
    "CheckpointError",
    "load_checkpoint",
    "load_policy_for_eval",
    "mode_policy",
    "rng_state",
    "save_checkpoint",
    "set_rng_state",
    "widen_head_inputs",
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
        # weights_only: tensors and plain containers only; a pickled object (code) is refused, not run
        state = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as e:
        if "Unsupported global" not in str(e):
            raise CheckpointError(_unreadable(path, e)) from None
        what = _reason(e).split(" was not an allowed global")[0].replace("Unsupported global: GLOBAL ", "")
        raise CheckpointError(
            f"{path} is not a laqbl_rl checkpoint: it refers to the Python object {what!r}, which a laqbl_rl "
            "checkpoint (plain data) never does; loading stopped there, so no code in it ran. Point to a "
            "checkpoint written by laqbl_rl's training"
        ) from None
    except Exception as e:  # torch raises many kinds for a truncated or foreign file
        raise CheckpointError(_unreadable(path, e)) from None
    if not isinstance(state, dict) or state.get("format") != FORMAT:
        raise CheckpointError(f"{path} is not a laqbl_rl checkpoint (expected format {FORMAT!r})")
    return state


def _reason(e: Exception) -> str:
    """The gist of a torch.load error (its weights-only message is long, and advises weights_only=False)."""
    text = str(e)
    if "WeightsUnpickler error:" in text:
        text = text.split("WeightsUnpickler error:", 1)[1].split("Check the documentation", 1)[0]
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    return lines[0] if lines else ""


def _unreadable(path: Path, e: Exception) -> str:
    msg = _reason(e)
    return (f"checkpoint {path} is unreadable ({type(e).__name__}: {msg}); it is corrupt or not a torch file: "
            "delete it to start over, or point to another checkpoint")


#: the env settings an evaluation takes from the checkpoint (the env group but its name, batch size, pipe
#: rendering and map seed: the map is the run's ``training_map_seed``, set apart); not the training-time
#: aids: random_start and near_uncertain_start (evaluation starts at the centre, as the paper's) and the bonus
#: schedule and its gate (evaluation pays the final r~, env.bonus)
TRAINING_ONLY = {"random_start": False, "near_uncertain_start": 0.0, "bonus_start": None, "bonus_anneal_frames": 0,
                 "bonus_gate": None, "bonus_gate_window": EnvConfig.bonus_gate_window}
EVAL_SETTINGS = tuple(f.name for f in fields(EnvConfig)
                      if f.name not in ("name", "num_envs", "render", "num_workers", "map_seed", *TRAINING_ONLY))


def widen_head_inputs(models, saved: dict) -> dict:
    """``saved`` (a checkpoint's ``models`` state dict) with zero columns inserted in each head's first-layer
    weight where ``models``' heads read features the checkpoint's did not, so that a checkpoint warm-starts a run
    with a setting it lacked (``init_from``) and the widened heads compute exactly the checkpoint's policy and
    values at the start, learning the new weights from 0:

    ============================  ===============================================  ==========================
    setting switched on           the new feature                                  its column(s)
    ============================  ===============================================  ==========================
    ``model.belief_confidence``   the belief's largest weight, the trunk's last    ``trunk.out_features - 1``
                                  output (``StateBeliefEncoder.forward``)          in the actor's and critic's
    ``model.privileged_critic``   ``f(x_truth)``, appended after the actor's       the critic's right end
                                  features
    ============================  ===============================================  ==========================

    The confidence column goes in first (after ``e_b``, before a privileged critic's ``f(x_truth)``), then the
    critic is padded on the right to its width. Every name the state dict gives a layer is widened: the models
    reach one head by several paths. A plain actor head's entry keeps its name (a ``model.uncertain_head`` loads
    it into both copies). Other entries as saved; a layout that is no widening is left for
    :func:`load_models` to report."""
    out = dict(saved)
    names: dict[int, list[str]] = {}
    for n, m in models.named_modules(remove_duplicate=False):
        names.setdefault(id(m), []).append(n)

    def insert(w: torch.Tensor, at: int, n: int) -> torch.Tensor:
        return torch.cat([w[:, :at], w.new_zeros(w.shape[0], n), w[:, at:]], dim=1)

    for op in models.policies.values():
        trunk = op.module[0].module
        # a plain head's MLP, or model.uncertain_head's wrapper (which loads the plain entry's name)
        actor_head = op.get_policy_head().module[0].module
        critic_first = op.get_value_head().module[0]
        actor_keys = [f"{n}.0.weight" for n in names[id(actor_head)] if f"{n}.0.weight" in out]
        critic_keys = [f"{n}.weight" for n in names[id(critic_first)] if f"{n}.weight" in out]
        col = trunk.out_features - 1  # the confidence feature's index, where the trunk has it
        if (getattr(trunk, "belief_confidence", False) and actor_keys
                and out[actor_keys[0]].dim() == 2 and out[actor_keys[0]].shape[1] == col):
            for key in actor_keys + critic_keys:
                out[key] = insert(out[key], col, 1)
        for key in critic_keys:
            w, rows, width = out[key], *critic_first.weight.shape
            if w.dim() == 2 and w.shape[0] == rows and trunk.out_features <= w.shape[1] < width:
                out[key] = insert(w, w.shape[1], width - w.shape[1])  # model.privileged_critic's f(x_truth)
    return out


def load_models(models, state: dict, path) -> None:
    """``models.load_state_dict(state["models"])`` with a clear error when the layouts differ (a
    checkpoint of an older model layout, e.g. from before the explicit actor-critic trunk)."""
    try:
        models.load_state_dict(state["models"])
    except RuntimeError as e:
        detail = "; ".join(x.strip() for x in str(e).splitlines()[1:3])
        detail = detail if len(detail) <= 240 else detail[:240] + " ..."
        raise CheckpointError(f"{path}: its models do not fit this version's model layout ({detail}): it "
                              "was written by another laqbl_rl "
                              "version; evaluate it with that version, or train anew") from None


#: how an evaluation policy picks its actions: ``sample`` draws them from the learned distributions (the paper's
#: stochastic policies, the default), ``mode`` takes each distribution's most likely value (a diagnostic)
EVAL_ACTIONS = ("sample", "mode")


def load_policy_for_eval(path, env_name: str | None, num_envs: int, seed: int, method: str | None = None,
                         actions: str = "sample", **options):
    """Rebuild a checkpoint's env stack and policy for ``laqbl_rl.evaluate`` (``actions``, one of
    :data:`EVAL_ACTIONS`: sampling from the policy, the default, or its modes: :func:`mode_policy`).

    Every env setting (:data:`EVAL_SETTINGS`; ``render`` for the pipe) that ``options`` leaves out or
    sets to ``None`` is the checkpoint's training config's; ``env_name`` and ``method`` (``None``: the
    checkpoint's) must match the checkpoint. The map is the training run's (``map_seed`` = its ``training_map_seed``)
    unless ``map_seed`` is given; the episodes follow ``seed``, which should differ from the training
    seeds. Returns ``(env, policy, info)``; ``info["settings"]`` holds the settings used (with
    ``map_seed``) and ``info["overrides"]`` the keys that ``options`` set.
    """

    from .build import build_models, make_env_for
    from .config import from_dict

    if actions not in EVAL_ACTIONS:
        raise ValueError(f"actions must be one of {', '.join(EVAL_ACTIONS)}, got {actions!r}")
    state = load_checkpoint(path)
    cfg = from_dict(state["config"])
    if method is not None and method != cfg.method:
        raise ValueError(f"checkpoint {path} was trained with method={cfg.method!r}, not {method!r}")
    if env_name is not None and env_name != cfg.env.name:
        raise ValueError(f"checkpoint {path} was trained on env {cfg.env.name!r}, not {env_name!r}")
    given = {k: v for k, v in options.items() if v is not None}
    if cfg.env.name != "pipe" and {"render", "num_workers"} & set(given):
        raise ValueError(f"--render and --num-workers apply to --env pipe only; checkpoint {path} was trained on "
                         f"env {cfg.env.name!r}")
    # the training-time aids are off in evaluation (centre start, the final r~), whatever the run trained with
    cfg = replace(cfg, env=replace(cfg.env, **TRAINING_ONLY))
    settings = {k: getattr(cfg.env, k) for k in EVAL_SETTINGS}
    if cfg.env.name == "pipe":
        settings["render"] = cfg.env.render
    settings["map_seed"] = cfg.training_map_seed
    overrides = sorted(k for k in given if k in settings)
    settings.update({k: given[k] for k in overrides})
    env = make_env_for(cfg, num_envs, seed, **{**given, **settings})
    models = build_models(cfg, env)
    load_models(models, state, path)
    models.eval()
    info = {"frames": state["frames"], "config": state["config"], "method": cfg.method, "env": cfg.env.name,
            "settings": settings, "overrides": overrides, "actions": actions}
    return env, (sampling_policy if actions == "sample" else mode_policy)(models.policy), info


def sampling_policy(module):
    """``module`` as an evaluation policy: actions sampled from the learned distributions (the paper's
    stochastic policies), not their modes."""
    from tensordict.nn import InteractionType

    return _with_interaction(module, InteractionType.RANDOM)


def mode_policy(module):
    """``module`` as an evaluation policy that takes each learned distribution's mode (the most likely move; a
    query where pi^q(1) > 1/2), for both policies. Beyond the paper, which samples: it tells how much of a
    metric is the sampling's own noise and how much the policy's preferred choice."""
    from tensordict.nn import InteractionType

    return _with_interaction(module, InteractionType.MODE)


def _with_interaction(module, interaction):
    from tensordict.nn import set_interaction_type

    def policy(td):
        with set_interaction_type(interaction):
            return module(td)

    return policy
