"""Training configuration: the groups of TorchRL's recipes (env / collector / loss / optim / logger).

Defaults are the paper's grid setting (Section V.B: p_expert 0.5, r~ 0.4, query failure 0.1, depth
2..4, 200-step episodes) and LTL2Action's PPO hyperparameters (shared/notes/ltl2action.md: 16 envs x
128 steps, minibatch 256, 4 epochs, Adam 3e-4 eps 1e-8, discount 0.94, GAE lambda 0.95, clip 0.2 with
the value loss clipped too, entropy 0.01, value coefficient 0.5, grad-norm clip 0.5, no advantage
normalisation). :func:`from_dict` rejects any key it does not know.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields, is_dataclass
from typing import Any

__all__ = [
    "CollectorConfig",
    "ConfigError",
    "EnvConfig",
    "LoggerConfig",
    "LossConfig",
    "OptimConfig",
    "TrainConfig",
    "from_dict",
    "to_dict",
]


class ConfigError(ValueError):
    """A configuration key or value is not valid."""


@dataclass
class EnvConfig:
    name: str = "grid"  #: grid | pipe
    num_envs: int = 16  #: envs stepped together in the collector's batched env
    max_steps: int = 200  #: episode length in env steps (paper: 200; move and query steps count)
    depth: str = "2-4"  #: task depth range of the grid task space
    detector: str = "expert_beginner"
    p_expert: float = 0.5
    p_high: float = 0.95
    p_low: float = 0.5
    query_failure_prob: float = 0.1
    bonus: float = 0.4  #: r~
    max_support: int = 8  #: K
    max_nodes: int = 64  #: N
    new_map_each_episode: bool = False
    render: str = "live"  #: pipe only: live (render every step) | cache (48 images rendered once; exact)
    num_workers: int = 0  #: pipe only: render processes for render=live (0: in the collector's process)


@dataclass
class CollectorConfig:
    frames_per_batch: int = 2048  #: 16 envs x 128 steps
    total_frames: int = 20_000_000  #: LTL2Action's letter-grid budget


@dataclass
class LossConfig:
    gamma: float = 0.94  #: per env step
    lmbda: float = 0.95
    clip_epsilon: float = 0.2
    clip_value: bool = True
    entropy_coeff: float = 0.01
    critic_coeff: float = 0.5
    normalize_advantage: bool = False
    epochs: int = 4
    minibatch_size: int = 256


@dataclass
class OptimConfig:
    lr: float = 3e-4
    eps: float = 1e-8
    max_grad_norm: float = 0.5


@dataclass
class LoggerConfig:
    backend: str = "csv"  #: csv | tensorboard | none
    log_dir: str = "runs"
    exp_name: str = ""  #: default: "<env>_<method>_seed<seed>"
    log_interval: int = 1  #: updates between log lines
    checkpoint_interval: int = 10  #: updates between checkpoints (one is always written at the end)
    progress_bar: bool = True


@dataclass
class TrainConfig:
    seed: int = 0
    method: str = "ours"  #: ours | ltl2action | regular_query | query_action
    threads: int = 1  #: torch intra-op threads (the collector and the update share the machine's cores)
    resume: bool = False  #: continue from <log_dir>/<exp_name>/checkpoint.pt
    env: EnvConfig = field(default_factory=EnvConfig)
    collector: CollectorConfig = field(default_factory=CollectorConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    logger: LoggerConfig = field(default_factory=LoggerConfig)

    @property
    def run_name(self) -> str:
        return self.logger.exp_name or f"{self.env.name}_{self.method}_seed{self.seed}"

    def validate(self) -> TrainConfig:
        from ..envs.factory import METHODS

        if self.method not in METHODS:
            raise ConfigError(f"method={self.method!r} is unknown; choose one of {METHODS}")
        if self.env.name not in ("grid", "pipe"):
            raise ConfigError(f"env.name={self.env.name!r} is unknown; choose grid or pipe")
        for name, value in (("env.num_envs", self.env.num_envs),
                            ("collector.frames_per_batch", self.collector.frames_per_batch),
                            ("loss.epochs", self.loss.epochs), ("loss.minibatch_size", self.loss.minibatch_size),
                            ("collector.total_frames", self.collector.total_frames),
                            ("logger.log_interval", self.logger.log_interval),
                            ("logger.checkpoint_interval", self.logger.checkpoint_interval)):
            if value < 1:
                raise ConfigError(f"{name} must be >= 1, got {value}")
        if self.collector.frames_per_batch % self.env.num_envs:
            raise ConfigError(f"collector.frames_per_batch ({self.collector.frames_per_batch}) must be a multiple "
                              f"of env.num_envs ({self.env.num_envs})")
        if self.env.render not in ("live", "cache"):
            raise ConfigError(f"env.render={self.env.render!r}: choose live or cache")
        if self.env.name == "pipe" and self.env.new_map_each_episode:
            raise ConfigError("env.new_map_each_episode=true: the pipe env's layout is fixed")
        if self.env.num_workers < 0:
            raise ConfigError(f"env.num_workers must be >= 0, got {self.env.num_workers}")
        if self.logger.backend not in ("csv", "tensorboard", "none"):
            raise ConfigError(f"logger.backend={self.logger.backend!r}: choose csv, tensorboard or none")
        return self


def _build(cls, data: dict[str, Any], path: str):
    if not isinstance(data, dict):
        raise ConfigError(f"{path or 'config'} must be a mapping, got {data!r}")
    known = {f.name: f for f in fields(cls)}
    unknown = sorted(set(data) - set(known))
    if unknown:
        where = f" in group '{path}'" if path else ""
        raise ConfigError(f"unknown config key(s) {unknown}{where}; known keys: {sorted(known)}")
    kwargs = {}
    for name, value in data.items():
        default = getattr(cls(), name)
        if is_dataclass(default):
            kwargs[name] = _build(type(default), value, f"{path}.{name}" if path else name)
        else:
            kwargs[name] = _coerce(value, type(default), f"{path}.{name}" if path else name)
    return cls(**kwargs)


def _coerce(value, typ, path):
    if typ is bool:
        if isinstance(value, bool):
            return value
        raise ConfigError(f"{path} must be true/false, got {value!r}")
    if typ is str:
        return str(value)
    if isinstance(value, bool):
        raise ConfigError(f"{path} must be a {typ.__name__}, got the boolean {value!r}")
    try:
        out = typ(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{path} must be a {typ.__name__}, got {value!r}") from None
    if typ is int and isinstance(value, float) and value != int(value):
        raise ConfigError(f"{path} must be an integer, got {value!r}")
    return out


def from_dict(data: dict[str, Any]) -> TrainConfig:
    """Build and validate a :class:`TrainConfig`; unknown keys and ill-typed values raise :class:`ConfigError`."""
    return _build(TrainConfig, dict(data), "").validate()


def to_dict(cfg: TrainConfig) -> dict[str, Any]:
    return asdict(cfg)
