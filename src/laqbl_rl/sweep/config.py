"""The sweep config (``recipes/sweep_grid.yaml``), checked at the door: :func:`load_sweep_config`.

=========================== ========================= ==========================================================
key                         type                      meaning
=========================== ========================= ==========================================================
``settings``                list[str]                 experiment configs (``recipes/experiment/<name>.yaml``)
``methods``                 list[str] or {setting:    of :data:`laqbl_rl.methods.METHODS` (one list, or one per
                            list[str]}                setting)
``seeds``                   list[int]                 training seeds (paper: 15); the map is the seed's
``total_frames``            int or {setting: int}     training frames per run (one value or one per setting)
``episodes``                int                       evaluation episodes per fixed detector and depth
``depths``                  list[str]                 evaluation task depths ("2-4", "5")
``test_seed``               int                       evaluation episode seed (not a training seed)
``max_concurrent``          int                       trials at once (1 CPU and 1 torch thread each)
``max_failures``            int                       retries of a failed trial (each resumes its checkpoint)
``log_dir``                 str                       run folders (``<log_dir>/<setting>_<method>_seed<s>``),
                                                      Ray's storage (``<log_dir>/ray``)
``study_dir``               str                       result files: ``runs/*.json``, ``curves/*.csv``
``figures_dir``             str                       where the report step draws the figures
``train_config``            str                       the Hydra config of a run: ``recipes/<name>.yaml``
``overrides``               list[str]                 Hydra overrides added to every run (``env.num_envs=8``)
``progress_interval_s``     number                    seconds between progress lines (no terminal)
``report``                  bool                      run ``scripts/report_grid.py --from-results`` at the end
=========================== ========================= ==========================================================
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..methods import METHODS

__all__ = ["SweepConfig", "SweepConfigError", "load_sweep_config", "sweep_config_from_dict"]

DEPTHS = ("2-4", "5")


class SweepConfigError(ValueError):
    """The sweep config is not valid; the message names the key and the fix."""


@dataclass(frozen=True)
class SweepConfig:
    settings: tuple[str, ...] = ("fig3a", "fig3b", "table1")
    methods: dict[str, tuple[str, ...]] = field(default_factory=dict)  #: per setting (every setting has one)
    seeds: tuple[int, ...] = (0, 1, 2)
    total_frames: dict[str, int] = field(default_factory=dict)  #: per setting (every setting has one)
    episodes: int = 500
    depths: tuple[str, ...] = DEPTHS
    test_seed: int = 10_000
    max_concurrent: int = 2
    max_failures: int = 1
    log_dir: str = "runs/grid_study"
    study_dir: str = "docs/results/grid_study"
    figures_dir: str = "docs/figures/grid_study"
    train_config: str = "config_grid"
    overrides: tuple[str, ...] = ()
    progress_interval_s: float = 30.0
    report: bool = True

    @property
    def trials(self) -> list[tuple[str, str, int]]:
        """``(setting, method, seed)`` of every run, settings outermost."""
        return [(s, m, seed) for s in self.settings for m in self.methods[s] for seed in self.seeds]


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _str_list(v: Any, key: str, allowed: tuple[str, ...] | None, what: str) -> tuple[str, ...]:
    if isinstance(v, str) or not isinstance(v, (list, tuple)) or not v or not all(isinstance(x, str) for x in v):
        raise SweepConfigError(f"sweep config: {key} must be a non-empty list of {what} names, got {v!r}"
                               + (f"; choose from {list(allowed)}" if allowed else ""))
    if len(set(v)) != len(v):
        raise SweepConfigError(f"sweep config: {key} lists a name twice: {v!r}")
    unknown = [x for x in v if allowed is not None and x not in allowed]
    if unknown:
        raise SweepConfigError(f"sweep config: unknown {what} {unknown} in {key}; choose from {list(allowed)}")
    return tuple(v)


def _int(data: dict, key: str, minimum: int) -> int:
    v = data[key]
    if not _is_int(v) or v < minimum:
        raise SweepConfigError(f"sweep config: {key} must be an integer >= {minimum}, got {v!r}")
    return v


def sweep_config_from_dict(data: dict, experiments: tuple[str, ...] | None = None) -> SweepConfig:
    """Check ``data`` (a dict as read from the YAML) and return the :class:`SweepConfig`. ``experiments``: the
    setting names that exist (``recipes/experiment/*.yaml``); ``None`` accepts any name."""
    if not isinstance(data, dict):
        raise SweepConfigError(f"sweep config: expected a mapping of keys, got {type(data).__name__}")
    known = {f.name for f in dataclasses.fields(SweepConfig)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise SweepConfigError(f"sweep config: unknown key(s) {unknown}; the keys are {sorted(known)}")
    data = {**{f.name: getattr(SweepConfig(), f.name) for f in dataclasses.fields(SweepConfig)},
            "methods": list(METHODS), **data}
    settings = _str_list(data["settings"], "settings", experiments, "setting")
    methods = data["methods"]
    per_setting = isinstance(methods, dict)
    if not per_setting:
        methods = dict.fromkeys(settings, methods)
    missing = [s for s in settings if s not in methods]
    if missing:
        raise SweepConfigError(f"sweep config: methods has no list for setting(s) {missing}")
    methods = {s: _str_list(methods[s], f"methods.{s}" if per_setting else "methods", METHODS, "method")
               for s in settings}
    seeds = data["seeds"]
    if not isinstance(seeds, (list, tuple)) or not seeds or not all(_is_int(s) and s >= 0 for s in seeds):
        raise SweepConfigError(f"sweep config: seeds must be a non-empty list of integers >= 0 (e.g. [0, 1, 2]), "
                               f"got {seeds!r}")
    if len(set(seeds)) != len(seeds):
        raise SweepConfigError(f"sweep config: seeds lists a seed twice: {list(seeds)}")
    frames = data["total_frames"]
    if _is_int(frames):
        frames = dict.fromkeys(settings, frames)
    if not isinstance(frames, dict) or not frames:
        raise SweepConfigError("sweep config: total_frames must be an integer (every setting) or a mapping "
                               f"setting -> integer, got {frames!r}")
    missing = [s for s in settings if s not in frames]
    if missing:
        raise SweepConfigError(f"sweep config: total_frames has no value for setting(s) {missing}")
    bad = {s: v for s, v in frames.items() if s in settings and (not _is_int(v) or v < 1)}
    if bad:
        raise SweepConfigError(f"sweep config: total_frames must be integers >= 1, got {bad}")
    depths = _str_list(data["depths"], "depths", DEPTHS, "depth")
    interval = data["progress_interval_s"]
    if isinstance(interval, bool) or not isinstance(interval, (int, float)) or interval <= 0:
        raise SweepConfigError(f"sweep config: progress_interval_s must be a number > 0, got {interval!r}")
    for key in ("log_dir", "study_dir", "figures_dir", "train_config"):
        if not isinstance(data[key], str) or not data[key]:
            raise SweepConfigError(f"sweep config: {key} must be a non-empty string, got {data[key]!r}")
    overrides = data["overrides"]
    if isinstance(overrides, str) or not isinstance(overrides, (list, tuple)) or not all(
            isinstance(o, str) and "=" in o for o in overrides):
        raise SweepConfigError(f"sweep config: overrides must be a list of Hydra overrides 'key=value', "
                               f"got {overrides!r}")
    if not isinstance(data["report"], bool):
        raise SweepConfigError(f"sweep config: report must be true or false, got {data['report']!r}")
    return SweepConfig(settings=settings, methods=methods, seeds=tuple(seeds),
                       total_frames={s: frames[s] for s in settings}, episodes=_int(data, "episodes", 1),
                       depths=depths, test_seed=_int(data, "test_seed", 0),
                       max_concurrent=_int(data, "max_concurrent", 1), max_failures=_int(data, "max_failures", 0),
                       log_dir=data["log_dir"], study_dir=data["study_dir"], figures_dir=data["figures_dir"],
                       train_config=data["train_config"],
                       overrides=tuple(overrides), progress_interval_s=float(interval), report=data["report"])


def load_sweep_config(path: str | Path, dotlist: list[str] = (), recipes_dir: str | Path | None = None) -> SweepConfig:
    """Read the YAML at ``path``, apply ``key=value`` overrides (``seeds=[0,1]``, ``max_concurrent=1``) and
    check it; the settings must exist as ``<recipes_dir>/experiment/<name>.yaml`` (default: ``path``'s
    folder)."""
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    path = Path(path)
    if not path.is_file():
        raise SweepConfigError(f"sweep config {path} does not exist (the default is recipes/sweep_grid.yaml)")
    try:
        data = OmegaConf.to_container(OmegaConf.load(path), resolve=True)
        if not isinstance(data, dict):
            raise SweepConfigError(f"sweep config {path}: expected a mapping of keys, got {type(data).__name__}")
        for item in dotlist:  # one at a time: a value replaces the key's whole value (total_frames=2048)
            if "=" not in item:
                raise SweepConfigError(f"sweep config override {item!r}: expected key=value (e.g. seeds=[0,1])")
            _merge(data, OmegaConf.to_container(OmegaConf.from_dotlist([item]), resolve=True))
    except OmegaConfBaseException as e:
        raise SweepConfigError(f"sweep config {path} with overrides {list(dotlist)}: {e}") from None
    recipes_dir = Path(recipes_dir) if recipes_dir is not None else path.parent
    experiments = tuple(sorted(p.stem for p in (recipes_dir / "experiment").glob("*.yaml")))
    cfg = sweep_config_from_dict(data, experiments)
    if not (recipes_dir / f"{cfg.train_config}.yaml").is_file():
        raise SweepConfigError(f"sweep config: train_config {cfg.train_config!r}: no {recipes_dir}/"
                               f"{cfg.train_config}.yaml (the grid's is config_grid)")
    return cfg


def _merge(base: Any, update: dict) -> None:
    for k, v in update.items():
        if isinstance(v, dict) and isinstance(base.get(k), dict):
            _merge(base[k], v)
        else:
            base[k] = v
