"""TorchRL loggers for training: CSV by default (no extra dependency), TensorBoard when asked."""

from __future__ import annotations

from pathlib import Path

__all__ = ["make_logger"]


def make_logger(cfg, run_dir: Path):
    backend = cfg.logger.backend
    if backend == "none":
        return None
    if backend == "csv":
        from torchrl.record.loggers.csv import CSVLogger

        return CSVLogger(exp_name="logs", log_dir=str(run_dir))
    try:
        from torchrl.record.loggers.tensorboard import TensorboardLogger

        return TensorboardLogger(exp_name="tensorboard", log_dir=str(run_dir))
    except (ImportError, ModuleNotFoundError) as e:
        raise RuntimeError(f"logger.backend=tensorboard needs the tensorboard package ({e}): "
                           "pip install tensorboard, or use logger.backend=csv") from None
