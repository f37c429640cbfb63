"""TorchRL loggers for training: CSV by default (no extra dependency), TensorBoard when asked."""

from __future__ import annotations

from pathlib import Path

__all__ = ["make_logger", "truncate_csv_logs"]


def truncate_csv_logs(run_dir: Path, last_step: int) -> None:
    """Drop CSV rows logged after ``last_step`` (the resumed checkpoint's frame count): the updates
    between the last checkpoint and a kill are trained and logged again after resuming."""
    for path in (Path(run_dir) / "logs" / "scalars").rglob("*.csv"):
        lines = path.read_text().splitlines(keepends=True)
        kept = [line for line in lines if line.strip() and float(line.split(",", 1)[0]) <= last_step]
        if len(kept) != len(lines):
            tmp = path.with_suffix(".csv.tmp")
            tmp.write_text("".join(kept))
            tmp.replace(path)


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
