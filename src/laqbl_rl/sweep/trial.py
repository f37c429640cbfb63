"""One run of the sweep: the training config composed by Hydra (:func:`compose_train_configs`, in the
driver, so a bad override fails before anything starts) and the work of a trial (:func:`train_and_evaluate`:
train or resume, evaluate, write the result files), which :func:`run_trial` runs as a Ray Tune trial.

A trial spec (``dict``, what travels to the Ray worker; paths absolute, since Tune starts a trial in its
own folder):

=================== ===================================================================================
key                 value
=================== ===================================================================================
``name``            ``<setting>_<method>_seed<s>``
``setting``         ``method``, ``seed``: the run
``train``           the run's training config (a dict for ``laqbl_rl.training.from_dict``)
``run_dir``         ``<log_dir>/<name>`` (absolute)
``run_dir_shown``   the same as the sweep config wrote it (what the result files record)
``study_dir``       the result folder (absolute)
``log_file``        where the trial's stdout and stderr go (``<log_dir>/sweep_logs/<name>.log``)
``depths``          ``episodes``, ``test_seed``: the evaluation
``max_concurrent``  recorded in the result JSON
=================== ===================================================================================
"""

from __future__ import annotations

import contextlib
import json
import time
from pathlib import Path

from . import results as res
from .config import SweepConfig, SweepConfigError

__all__ = ["ENFORCED_KEYS", "compose_train_configs", "run_trial", "train_and_evaluate", "trial_specs"]

#: training config keys the sweep sets itself; the sweep config's ``overrides`` may not name them
ENFORCED_KEYS = ("experiment", "method", "seed", "collector.total_frames", "collector.async_collection",
                 "threads", "resume", "logger.log_dir", "logger.exp_name", "logger.progress_bar",
                 "logger.overwrite")


def _override_key(override: str) -> str:
    return override.split("=", 1)[0].lstrip("+~")


def compose_train_configs(cfg: SweepConfig, recipes_dir: str | Path, log_dir: str | Path) -> dict[str, dict]:
    """The training config of every trial, by name: Hydra composes ``<recipes_dir>/<train_config>.yaml``
    with ``+experiment=<setting> method=.. seed=.. collector.total_frames=..`` (as ``make train-grid ARGS=..``
    would) and the sweep's ``overrides``, then the sweep's fixed settings: one process and one torch thread
    (``collector.async_collection=false threads=1``), no per-run progress bar, ``resume=true`` (a run with a
    checkpoint continues from it; one without starts), the run folder ``<log_dir>/<name>``."""
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    from ..training import ConfigError, compose_recipe, from_dict

    clash = sorted({_override_key(o) for o in cfg.overrides} & set(ENFORCED_KEYS))
    if clash:
        raise SweepConfigError(f"sweep config: overrides may not set {clash}: the sweep sets them (use the sweep "
                         "config's own keys: settings, methods, seeds, total_frames, log_dir)")
    out = {}
    for setting, method, seed in cfg.trials:
        name = res.trial_name(setting, method, seed)
        overrides = [f"+experiment={setting}", f"method={method}", f"seed={seed}",
                     f"collector.total_frames={cfg.total_frames[setting]}", *cfg.overrides]
        try:
            d = compose_recipe(recipes_dir, cfg.train_config, overrides, job_name="sweep")
        except (HydraException, OmegaConfBaseException) as e:
            raise SweepConfigError(f"sweep: composing the training config of {name} with {overrides} failed: "
                             f"{e}") from None
        d["threads"], d["resume"] = 1, True
        d["collector"]["async_collection"] = False
        d["logger"].update(log_dir=str(log_dir), exp_name=name, progress_bar=False, overwrite=False)
        try:
            from_dict(d)
        except ConfigError as e:
            raise SweepConfigError(f"sweep: the training config of {name} is not valid: {e}") from None
        out[name] = d
    return out


def trial_specs(cfg: SweepConfig, train_configs: dict[str, dict], log_dir: Path, study_dir: Path) -> list[dict]:
    """The spec (module docstring) of every trial, in :attr:`SweepConfig.trials` order."""
    specs = []
    for setting, method, seed in cfg.trials:
        name = res.trial_name(setting, method, seed)
        specs.append({"name": name, "setting": setting, "method": method, "seed": seed, "train": train_configs[name],
                      "run_dir": str(log_dir / name), "run_dir_shown": str(Path(cfg.log_dir) / name),
                      "study_dir": str(study_dir), "log_file": str(log_dir / "sweep_logs" / f"{name}.log"),
                      "depths": list(cfg.depths), "episodes": cfg.episodes, "test_seed": cfg.test_seed,
                      "max_concurrent": cfg.max_concurrent})
    return specs


def checkpoint_frames(run_dir: str | Path) -> int:
    """The frames of the run folder's checkpoint, 0 when it has none."""
    from ..training import load_checkpoint

    path = Path(run_dir) / "checkpoint.pt"
    return int(load_checkpoint(path)["frames"]) if path.is_file() else 0


def train_and_evaluate(spec: dict) -> dict:
    """Train (or resume) the run of ``spec``, evaluate it, write its curve CSV and then its result JSON
    (:mod:`.results`); its prints go to ``spec["log_file"]``. Returns the result JSON's dict."""
    import torch

    from ..paper_eval import eval_run
    from ..training import from_dict, train

    torch.set_num_threads(1)
    run_dir, study_dir = Path(spec["run_dir"]), Path(spec["study_dir"])
    log = Path(spec["log_file"])
    log.parent.mkdir(parents=True, exist_ok=True)
    with open(log, "a") as f, contextlib.redirect_stdout(f), contextlib.redirect_stderr(f):
        print(f"[sweep] {time.strftime('%Y-%m-%d %H:%M:%S')} trial {spec['name']}", flush=True)
        start = checkpoint_frames(run_dir)
        train(from_dict(spec["train"]))
        frames = checkpoint_frames(run_dir)
        t0 = time.perf_counter()
        rows = []
        for depth in spec["depths"]:
            row = eval_run(run_dir, depth, spec["episodes"], spec["test_seed"], num_envs=min(50, spec["episodes"]))
            row["run"] = spec["run_dir_shown"]
            rows.append(row)
            print(f"[sweep] eval {json.dumps(row)}", flush=True)
        eval_wall = time.perf_counter() - t0
    res.write_curve(res.curve_path(study_dir, spec["name"]), run_dir)
    config = json.loads((run_dir / "config.json").read_text())
    config["logger"]["log_dir"] = str(Path(spec["run_dir_shown"]).parent)
    result = {"setting": spec["setting"], "method": spec["method"], "seed": spec["seed"], "frames": frames,
              "wall_s": round(res.training_wall_s(res.read_curve(run_dir)[1]), 1), "eval_wall_s": round(eval_wall, 1),
              "trained_from_frames": start, "machine": res.machine(), "threads": 1,
              "max_concurrent": spec["max_concurrent"], "episodes_per_detector": spec["episodes"],
              "test_seed": spec["test_seed"], "config": config, "eval": rows}
    res.write_atomic(res.run_json_path(study_dir, spec["name"]), json.dumps(result, indent=1) + "\n")
    return result


def run_trial(config: dict) -> None:
    """The Ray Tune function trainable: one trial = :func:`train_and_evaluate` of ``config["trial"]``;
    reports the frames and the evaluation's returns once, at the end."""
    from ray import tune

    result = train_and_evaluate(config["trial"])
    tune.report({"frames": result["frames"], "trained_from_frames": result["trained_from_frames"],
                 **{f"return_mean/{r['depth']}": r["return_mean"] for r in result["eval"]}})
