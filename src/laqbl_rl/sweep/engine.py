"""The sweep's driver, :func:`run_sweep`: plan, schedule the runs with Ray Tune, report.

1. Compose every run's training config (Hydra, :func:`.trial.compose_train_configs`): a bad override or
   setting fails here, before anything trains.
2. Skip the finished runs: a run whose result JSON exists with ``frames`` >= its configured
   ``total_frames`` is never redone (raise ``total_frames`` and it continues from its checkpoint).
3. Schedule the others with Ray Tune: a ``Tuner`` with one trial per run (``tune.grid_search`` over the
   trial specs), ``tune.with_resources(.., {"cpu": 1})``, ``max_concurrent_trials`` = ``max_concurrent``,
   ``max_failures`` retries (each resumes the checkpoint). Ray: local (``ray.init(num_cpus=max_concurrent)``)
   unless ``RAY_ADDRESS`` is set, then ``ray.init(address="auto")`` joins that cluster (which needs the
   package installed on every node and ``log_dir`` / ``study_dir`` on a filesystem they share). Tune's own
   files go under ``<log_dir>/ray/``; its console output is off (``verbose=0``), the trials' output goes to
   ``<log_dir>/sweep_logs/<name>.log``, and the one display is :mod:`.progress`.
4. Run the report step, ``scripts/report_grid.py --from-results <study_dir> --figures-dir <figures_dir>``, if
   that script exists (said so if not: the sweep does not fail for it).
"""

from __future__ import annotations

import logging
import os
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

from .config import SweepConfig, SweepConfigError
from .progress import SweepProgress, tune_callback
from .results import finished_frames
from .trial import compose_train_configs, run_trial, trial_specs

__all__ = ["SweepError", "SweepSummary", "run_sweep"]


class SweepError(RuntimeError):
    """The sweep cannot schedule its runs (Ray missing, the cluster unreachable); the message names the fix."""


@dataclass
class SweepSummary:
    """What a sweep did: trial names by outcome, and the report step's outcome."""

    skipped: list[str] = field(default_factory=list)  #: finished before this sweep: not redone
    scheduled: list[str] = field(default_factory=list)  #: handed to Ray Tune
    resumed: list[str] = field(default_factory=list)  #: of those, the ones that had a checkpoint
    finished: list[str] = field(default_factory=list)  #: of those, the ones that wrote their result
    failed: dict[str, str] = field(default_factory=dict)  #: name -> error
    report: str = "not run"  #: "done", "failed (exit N)", "missing", "off" or "not run"

    @property
    def ok(self) -> bool:
        return not self.failed and self.report in ("done", "missing", "off")


def _ray_init(num_cpus: int) -> bool:
    """Start or join Ray; returns whether this call started it (and so shuts it down)."""
    import ray

    if ray.is_initialized():
        return False
    quiet = {"include_dashboard": False, "log_to_driver": False, "logging_level": logging.ERROR}
    if os.environ.get("RAY_ADDRESS"):
        try:
            ray.init(address="auto", **quiet)  # RAY_ADDRESS names the cluster
        except ConnectionError as e:
            raise SweepError(
                f"could not join the Ray cluster RAY_ADDRESS={os.environ['RAY_ADDRESS']} ({e}). Is it running "
                "(`ray status`)? A cluster with token authentication (Ray 2.60's default for `ray start`) also "
                "needs RAY_AUTH_MODE=token and its token (~/.ray/auth_token or RAY_AUTH_TOKEN) here.") from None
    else:
        ray.init(address="local", num_cpus=num_cpus, **quiet)  # a new local instance, never a `ray start` one
    return True


def _check_resumable(spec: dict) -> None:
    """Refuse, before anything trains, a run folder whose checkpoint was trained with another config (the
    trainer would refuse it too, but only once its trial runs)."""
    from ..training import from_dict, load_checkpoint
    from ..training.run_dir import config_differences

    path = Path(spec["run_dir"]) / "checkpoint.pt"
    diffs = config_differences(load_checkpoint(path)["config"], from_dict(spec["train"]))
    if diffs:
        lines = "\n".join(f"  - {k}: checkpoint {old!r}, now {new!r}" for k, old, new in diffs)
        raise SweepConfigError(f"run {spec['name']}: its checkpoint {path} was trained with a different config:\n"
                               f"{lines}\nset those values back (the sweep config's overrides, or the experiment "
                               "config), or move that run folder away (or choose another log_dir) to train it anew")


def _report(cfg: SweepConfig, repo_root: Path, study_dir: Path, out: TextIO) -> str:
    if not cfg.report:
        return "off"
    script = repo_root / "scripts" / "report_grid.py"
    if not script.is_file():
        print(f"[sweep] {script} does not exist: no tables or figures made (the result files are in "
              f"{study_dir}; run `python scripts/report_grid.py --from-results {study_dir}` once it exists)",
              file=out, flush=True)
        return "missing"
    cmd = [sys.executable, str(script), "--from-results", str(study_dir), "--figures-dir",
           str(Path(cfg.figures_dir).resolve())]
    print(f"[sweep] report: {' '.join(cmd)}", file=out, flush=True)
    proc = subprocess.run(cmd, cwd=repo_root, capture_output=True, text=True)
    out.write(proc.stdout + proc.stderr)
    out.flush()
    return "done" if proc.returncode == 0 else f"failed (exit {proc.returncode})"


def run_sweep(cfg: SweepConfig, recipes_dir: str | Path, out: TextIO | None = None,
              bar: bool | None = None) -> SweepSummary:
    """Run the sweep of ``cfg`` (module docstring). ``recipes_dir`` holds the training configs
    (``<train_config>.yaml``, ``experiment/``); its parent is the repository root (``scripts/report_grid.py``).
    Relative ``log_dir`` / ``study_dir`` are relative to the current directory. ``out``: where the plan,
    progress and outcome go (stderr); ``bar``: a tqdm bar (default: when ``out`` is a terminal)."""
    out = out if out is not None else sys.stderr
    recipes_dir = Path(recipes_dir).resolve()
    log_dir, study_dir = Path(cfg.log_dir).resolve(), Path(cfg.study_dir).resolve()
    specs = trial_specs(cfg, compose_train_configs(cfg, recipes_dir, log_dir), log_dir, study_dir)
    summary = SweepSummary()
    todo = []
    for spec in specs:
        frames = finished_frames(study_dir, spec["name"])
        if frames is not None and frames >= spec["train"]["collector"]["total_frames"]:
            summary.skipped.append(spec["name"])
        else:
            todo.append(spec)
            if (Path(spec["run_dir"]) / "checkpoint.pt").is_file():
                _check_resumable(spec)
                summary.resumed.append(spec["name"])
    summary.scheduled = [s["name"] for s in todo]
    grid = ", ".join(f"{s} x {len(cfg.methods[s])} methods" for s in cfg.settings)
    print(f"[sweep] {len(specs)} runs (({grid}) x {len(cfg.seeds)} seeds): {len(summary.skipped)} finished before "
          f"(not redone), {len(todo)} to run"
          + (f" ({len(summary.resumed)} resume their checkpoint)" if summary.resumed else "")
          + f"; run folders in {cfg.log_dir}, results in {cfg.study_dir}", file=out, flush=True)
    if todo:
        _schedule(cfg, todo, specs, summary, log_dir, out, bar)
    for name, err in summary.failed.items():
        print(f"[sweep] FAILED {name}: {err}\n        its output: {log_dir / 'sweep_logs' / (name + '.log')}",
              file=out, flush=True)
    summary.report = _report(cfg, recipes_dir.parent, study_dir, out)
    print(f"[sweep] {'done' if summary.ok else 'NOT complete'}: {len(summary.finished)} run(s) trained now, "
          f"{len(summary.skipped)} finished before, {len(summary.failed)} failed; report: {summary.report}"
          + ("" if not summary.failed else "; run the same command again to retry (finished runs are kept)"),
          file=out, flush=True)
    return summary


def _schedule(cfg: SweepConfig, todo: list[dict], specs: list[dict], summary: SweepSummary, log_dir: Path,
              out: TextIO, bar: bool | None) -> None:
    try:
        from ray import tune
    except ImportError as e:
        raise SweepError(f"the sweep needs Ray Tune ({e}): pip install -e '.[sweep]' (make setup does)") from None
    # Tune's console output off: its legacy output path (the new one prints a banner even at verbose=0),
    # verbose=0 and a reporter that never reports
    old_output = os.environ.get("RAY_AIR_NEW_OUTPUT")
    os.environ["RAY_AIR_NEW_OUTPUT"] = "0"

    class QuietReporter(tune.ProgressReporter):
        def should_report(self, trials, done=False):
            return False

        def report(self, trials, done, *sys_info):
            pass

    done = {s["name"] for s in specs} - {s["name"] for s in todo}
    progress = SweepProgress({s["name"]: (Path(s["run_dir"]), s["train"]["collector"]["total_frames"]) for s in specs},
                             done=done, interval_s=cfg.progress_interval_s, stream=out, bar=bar)
    started = False
    try:
        started = _ray_init(cfg.max_concurrent)
        name_of = lambda trial: trial.config["trial"]["name"]
        tuner = tune.Tuner(
            tune.with_resources(run_trial, {"cpu": 1}),
            param_space={"trial": tune.grid_search(todo)},
            tune_config=tune.TuneConfig(max_concurrent_trials=cfg.max_concurrent, trial_name_creator=name_of,
                                        trial_dirname_creator=name_of, reuse_actors=False),
            run_config=tune.RunConfig(name=time.strftime("sweep_%Y%m%d-%H%M%S"), storage_path=str(log_dir / "ray"),
                                      verbose=0, progress_reporter=QuietReporter(),
                                      callbacks=[tune_callback(progress)],
                                      failure_config=tune.FailureConfig(max_failures=cfg.max_failures)))
        results = tuner.fit()
        for result in results:
            name = result.config["trial"]["name"]
            if result.error is not None:
                cause = getattr(result.error, "cause", None) or result.error  # a RayTaskError's own exception
                summary.failed[name] = f"{type(cause).__name__}: {cause}"
            elif finished_frames(result.config["trial"]["study_dir"], name) is not None:
                summary.finished.append(name)
            else:
                summary.failed[name] = "the trial ended without writing its result file"
    finally:
        progress.close()
        if old_output is None:
            os.environ.pop("RAY_AIR_NEW_OUTPUT", None)
        else:
            os.environ["RAY_AIR_NEW_OUTPUT"] = old_output
        if started:
            import ray

            ray.shutdown()
