"""The run folder of a training (``<logger.log_dir>/<run name>/``): one run per folder, never two mixed.

:func:`open_run` is the start of :func:`laqbl_rl.training.train`. It first decides, changing nothing:

- a folder that already holds a run (``checkpoint.pt``, ``config.json``, CSV ``logs/`` or
  ``tensorboard/``) is trained into only with ``resume=true`` (continue it) or ``logger.overwrite=true``
  (start over: the old folder is first moved aside to ``<run name>.old-<time>``, never deleted); anything
  else is refused with a message naming the three ways out (those two and a new ``logger.exp_name``);
- ``resume=true`` on a checkpoint compares the checkpoint's config with the current one and refuses any
  difference but those of :func:`safe_to_change` (listing each differing key with both values);
- ``resume=true`` on a folder with logs but no checkpoint (a run killed before its first checkpoint)
  starts the run over, saying so: there is no model state to continue, and the old logs are moved aside
  like ``logger.overwrite=true`` does, so they are kept but not mixed with the new run's. (Refusing would
  break the usual "always pass resume=true" restart of preempted jobs, which already starts a run that
  has no folder yet.)
- a run that starts (does not resume) with ``init_from`` loads that checkpoint and refuses it unless its
  method, env name, ``env.agent_centric`` and ``model.*`` settings are this run's (:func:`warm_start_state`);
  with ``branch_from`` likewise, with no setting switched on and a frame budget beyond the checkpoint's
  (:func:`branch_state`): the new run then continues that checkpoint in full, as if resumed, in its own folder.

Only then does it change the folder: moves it aside if so decided, removes the temp files that a killed
checkpoint save left (``checkpoint.pt.*.tmp``, and ``*.csv.tmp`` of an interrupted log truncation), drops
the CSV rows logged after a resumed checkpoint, opens the logger and writes ``config.json``.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any, NamedTuple

from .checkpoint import load_checkpoint
from .config import ConfigError, TrainConfig, from_dict, to_dict
from .logging import make_logger, truncate_csv_logs

__all__ = ["RunDirError", "RunFolder", "branch_state", "config_differences", "open_run", "remove_stale_temp_files",
           "safe_to_change", "warm_start_state"]

CHECKPOINT = "checkpoint.pt"
#: what makes a folder a run's: its checkpoint, its config, its CSV or TensorBoard logs
RUN_MARKERS = (CHECKPOINT, "config.json", "logs", "tensorboard")
#: keys a resumed run may change: they do not change what is trained, only how long, how fast, how logged.
#: ``logger.log_dir`` is among them: the checkpoint was found in <log_dir>/<run name>, so a different
#: log_dir means the run folder was moved or copied (or the same folder is named by another path, e.g.
#: relative vs absolute); refusing it would make a moved run impossible to resume.
SAFE_KEYS = frozenset({"collector.total_frames", "threads", "device", "resume", "env.num_workers"})
#: the run's name identifies it: a renamed run folder is refused (rename it back, or train a new run)
UNSAFE_LOGGER_KEYS = frozenset({"logger.exp_name"})


class RunDirError(RuntimeError):
    """Training into this run folder would damage a run (mix two runs, or resume with another config)."""


class RunFolder(NamedTuple):
    """What :func:`open_run` hands to the training loop."""

    frames: int
    updates: int
    state: dict | None  #: the checkpoint resumed from (or, for a new run, branched from: ``branch_from``), or None
    run_dir: Path
    ckpt_path: Path
    logger: Any  #: a TorchRL logger, or None for logger.backend=none
    warm: dict | None = None  #: the ``init_from`` checkpoint a new run starts from (None: fresh weights, or resuming)
    state_from: Path | None = None  #: the file ``state`` was read from: ``ckpt_path``, or ``branch_from``'s


def safe_to_change(key: str) -> bool:
    """Whether a resumed run may change config ``key`` (dotted): the frame budget, the torch threads, the
    update's device, the pipe env's render processes, ``resume`` itself and the logger settings except the run name."""
    return key in SAFE_KEYS or (key.startswith("logger.") and key not in UNSAFE_LOGGER_KEYS)


def _flat(data: dict, prefix: str = "") -> dict[str, Any]:
    out = {}
    for k, v in data.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def config_differences(saved: dict, cfg: TrainConfig) -> list[tuple[str, Any, Any]]:
    """``(key, saved value, current value)`` for each key that differs and may not change on resume.

    ``saved`` goes through :func:`~laqbl_rl.training.config.from_dict` first (keys added since it was
    written get their defaults, except ``loss.discount``, which was ``per_step`` before the key existed);
    ``logger.exp_name`` is compared as the run name it gives.
    """
    saved = dict(saved)
    if isinstance(saved.get("loss"), dict) and "discount" not in saved["loss"]:
        # written before loss.discount existed: those runs discounted per env step
        saved["loss"] = {**saved["loss"], "discount": "per_step"}
    old_cfg = from_dict(saved)
    old, new = _flat(to_dict(old_cfg)), _flat(to_dict(cfg))
    old["logger.exp_name"], new["logger.exp_name"] = old_cfg.run_name, cfg.run_name
    return [(k, old.get(k), new.get(k)) for k in sorted(set(old) | set(new))
            if old.get(k) != new.get(k) and not safe_to_change(k)]


def _model_differences(saved: TrainConfig, cfg: TrainConfig, *, widen: bool) -> list[str]:
    """``"key: checkpoint X, this run Y"`` for each setting that fixes what the models are (the method, env name,
    observation view ``env.agent_centric`` and ``model.*``) and differs between a checkpoint's config ``saved`` and
    ``cfg``. ``widen``: leave out the three a warm start may switch on (see :func:`warm_start_state`)."""
    old, new = _flat(to_dict(saved)), _flat(to_dict(cfg))
    widened = {"model.uncertain_head": lambda o: o is None,  # a plain head loads into both copies
               # a plain critic loads into a privileged one, heads without the confidence feature into heads
               # with it (checkpoint.widen_head_inputs)
               "model.privileged_critic": lambda o: not o, "model.belief_confidence": lambda o: not o}
    return [f"{k}: checkpoint {old.get(k)!r}, this run {v!r}" for k, v in new.items()
            if (k in ("method", "env.name", "env.agent_centric") or k.startswith("model.")) and old.get(k) != v
            and not (widen and k in widened and widened[k](old.get(k)))]


#: what to give instead of a missing start file, per key
_START_FILE_FIX = {"init_from": "init_from='' to start from fresh weights",
                   "branch_from": "a stage that scripts/ladder_seeds.sh kept, or branch_from=''"}


def _load_start_file(cfg: TrainConfig, key: str) -> dict:
    """The checkpoint a new run starts from (``init_from`` or ``branch_from``). Checked here, when a run starts,
    not when a config is read: a run's saved config names the file it started from, and the run must stay
    resumable and evaluable after that file is gone."""
    path = getattr(cfg, key)
    if not Path(path).is_file():
        raise ConfigError(f"{key}={path!r}: no such checkpoint file; give the path of a run's checkpoint.pt "
                          f"({_START_FILE_FIX[key]})")
    return load_checkpoint(path)


def warm_start_state(cfg: TrainConfig) -> dict | None:
    """The checkpoint of ``cfg.init_from`` (``None`` without one). Its method, env name, observation view
    (``env.agent_centric``: the policy's input) and ``model.*`` settings must be this run's: otherwise a
    :class:`~laqbl_rl.training.config.ConfigError` listing each difference. Three exceptions: a checkpoint without
    ``model.uncertain_head`` warm-starts a run with it (both head copies start as the checkpoint's head), and
    one without ``model.privileged_critic`` a run with it (each critic starts as the checkpoint's, its weights
    on the truth's features at 0), and one without ``model.belief_confidence`` a run with it (the heads' weights
    on that feature at 0); the last two by :func:`~laqbl_rl.training.checkpoint.widen_head_inputs`."""
    if not cfg.init_from:
        return None
    state = _load_start_file(cfg, "init_from")
    diffs = _model_differences(from_dict(state["config"]), cfg, widen=True)
    if diffs:
        raise ConfigError(f"init_from={cfg.init_from!r} was trained with other models than this run would build "
                          f"({'; '.join(diffs)}): set these keys as the checkpoint has them, or init_from=''")
    return state


def branch_state(cfg: TrainConfig) -> dict | None:
    """The checkpoint of ``cfg.branch_from`` (``None`` without one), which a new run continues in full. Its
    method, env name, observation view and ``model.*`` settings must be this run's, all of them (the optimizer
    state belongs to exactly those parameters), so must ``optim.name`` and whether ``optim.uncertain_head_lr`` is
    set (the optimizer's kind and its parameter groups), and ``collector.total_frames`` must lie beyond its
    frames; otherwise a :class:`~laqbl_rl.training.config.ConfigError` saying which. The optimizer's moments are
    the checkpoint's, its hyperparameters (``optim.lr``, ...) this run's."""
    if not cfg.branch_from:
        return None
    state = _load_start_file(cfg, "branch_from")
    saved = from_dict(state["config"])
    diffs = _model_differences(saved, cfg, widen=False)
    old = saved.optim
    if old.name != cfg.optim.name:  # another optimizer has other state
        diffs.append(f"optim.name: checkpoint {old.name!r}, this run {cfg.optim.name!r}")
    if (old.uncertain_head_lr is None) != (cfg.optim.uncertain_head_lr is None):  # another set of param groups
        diffs.append(f"optim.uncertain_head_lr: checkpoint {old.uncertain_head_lr!r}, this run "
                     f"{cfg.optim.uncertain_head_lr!r} (set or null in both)")
    if diffs:
        raise ConfigError(f"branch_from={cfg.branch_from!r} was trained with other models than this run would build "
                          f"({'; '.join(diffs)}): a branch continues the checkpoint's models and optimizer state, so "
                          "set these keys as the checkpoint has them (init_from= starts from its weights alone)")
    if cfg.collector.total_frames <= state["frames"]:
        raise ConfigError(f"branch_from={cfg.branch_from!r} is at {state['frames']} frames, and "
                          f"collector.total_frames={cfg.collector.total_frames} is not beyond it: the branch would "
                          "train nothing; set collector.total_frames to the frame count the branch should reach")
    return state


def _run_contents(run_dir: Path) -> list[str]:
    return [name for name in RUN_MARKERS if (run_dir / name).exists()]


def _aside_path(run_dir: Path) -> Path:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    dest = run_dir.with_name(f"{run_dir.name}.old-{stamp}")
    n = 1
    while dest.exists():
        dest = run_dir.with_name(f"{run_dir.name}.old-{stamp}-{n}")
        n += 1
    return dest


def remove_stale_temp_files(run_dir: Path) -> list[Path]:
    """Remove the temp files that killed writes left in ``run_dir``: ``checkpoint.pt.*.tmp`` (an
    interrupted :func:`~laqbl_rl.training.checkpoint.save_checkpoint`; the checkpoint itself is whole)
    and ``logs/**/*.csv.tmp`` (an interrupted log truncation). Returns the removed paths."""
    run_dir = Path(run_dir)
    stale = [p for p in run_dir.glob(f"{CHECKPOINT}.*.tmp") if p.is_file()]
    stale += [p for p in (run_dir / "logs").rglob("*.csv.tmp") if p.is_file()]
    for p in stale:
        p.unlink(missing_ok=True)
    return stale


def _refusal(run_dir: Path, found: list[str]) -> str:
    resume = ("resume=true to continue it from its checkpoint" if CHECKPOINT in found else
              "resume=true (it has no checkpoint: the run is started over, its old contents moved aside)")
    return (f"{run_dir} already holds a run ({', '.join(found)}); refusing to train into it, which would mix "
            f"two runs. Either:\n  - {resume},\n"
            "  - logger.exp_name=<new name> (or another logger.log_dir) to train a separate run, or\n"
            f"  - logger.overwrite=true to start this run over (the old folder is first moved aside to "
            f"{run_dir.name}.old-<time>).")


def _mismatch(ckpt_path: Path, diffs: list[tuple[str, Any, Any]]) -> str:
    lines = "\n".join(f"  - {k}: checkpoint {old!r}, now {new!r}" for k, old, new in diffs)
    return (f"cannot resume {ckpt_path}: it was trained with a different config:\n{lines}\n"
            "A resumed run may change only collector.total_frames, threads, device, env.num_workers, resume and the "
            "logger settings other than exp_name. Use the checkpoint's values to continue it, or "
            "train a new run (logger.exp_name=<new name>, or logger.overwrite=true to replace this one).")


def open_run(cfg: TrainConfig) -> RunFolder:
    """Check the run folder against ``cfg`` (raising :class:`RunDirError` before changing anything),
    then prepare it: see the module docstring. Loads the checkpoint when resuming."""
    run_dir = Path(cfg.logger.log_dir) / cfg.run_name
    ckpt_path = run_dir / CHECKPOINT
    if cfg.resume and cfg.logger.overwrite:
        raise RunDirError("resume=true and logger.overwrite=true contradict each other: choose one (continue "
                          f"the run in {run_dir}, or start it over)")
    # -- decide; nothing is changed until every check passed ----------------------------------------
    found = _run_contents(run_dir)
    state, aside = None, None
    if found:
        if cfg.logger.overwrite:
            aside = "logger.overwrite=true"
        elif not cfg.resume:
            raise RunDirError(_refusal(run_dir, found))
        elif ckpt_path.is_file():
            state = load_checkpoint(ckpt_path)
            try:
                diffs = config_differences(state["config"], cfg)
            except (ConfigError, KeyError, TypeError) as e:
                raise RunDirError(f"cannot resume {ckpt_path}: its config is not valid for this version of "
                                  f"laqbl_rl ({e}); train a new run (logger.exp_name=<new name>, or "
                                  "logger.overwrite=true)") from None
            if diffs:
                raise RunDirError(_mismatch(ckpt_path, diffs))
        else:
            aside = (f"resume=true, but the run has no checkpoint ({', '.join(found)} only: killed before its "
                     "first one), so it is started over")
    # a resumed run has its own weights, optimizer and clock; a new one may take them from a branch's source
    branched = branch_state(cfg) if state is None else None
    warm = warm_start_state(cfg) if state is None else None
    # -- prepare the folder ----------------------------------------------------------------------------
    if aside is not None:
        dest = _aside_path(run_dir)
        os.rename(run_dir, dest)
        print(f"[laqbl_rl] {aside}: moved the old {run_dir} aside to {dest}", flush=True)
    elif run_dir.exists():
        stale = remove_stale_temp_files(run_dir)
        if stale:
            print(f"[laqbl_rl] removed {len(stale)} temp file(s) left by an interrupted save in {run_dir}: "
                  + ", ".join(str(p.relative_to(run_dir)) for p in stale), flush=True)
    frames, updates = (state["frames"], state["updates"]) if state is not None else (0, 0)
    if state is not None and cfg.logger.backend == "csv":
        truncate_csv_logs(run_dir, frames)
    if branched is not None:  # the new folder's logs start at the branch's frame count
        state, frames, updates = branched, branched["frames"], branched["updates"]
    run_dir.mkdir(parents=True, exist_ok=True)
    logger = make_logger(cfg, run_dir)
    write_config(cfg, run_dir)
    state_from = None if state is None else Path(cfg.branch_from) if branched is not None else ckpt_path
    return RunFolder(frames, updates, state, run_dir, ckpt_path, logger, warm, state_from)


def write_config(cfg: TrainConfig, run_dir: Path) -> None:
    """Every hyperparameter of the run, next to its logs (``config.json``)."""
    Path(run_dir).mkdir(parents=True, exist_ok=True)
    (Path(run_dir) / "config.json").write_text(json.dumps(to_dict(cfg), indent=2))
