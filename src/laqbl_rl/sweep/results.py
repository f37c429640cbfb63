"""The study's result files (the grid-study contract, README "Reproducing the paper"), one pair per run
``<setting>_<method>_seed<s>`` under the study folder:

- ``runs/<name>.json``: ``setting``, ``method``, ``seed``, ``frames`` (the checkpoint's), ``wall_s``
  (training wall time, summed from the run's per-update ``fps`` log, so resumed segments add up and the
  updates redone after a kill count once), ``eval_wall_s``, ``trained_from_frames`` (the checkpoint's frames
  when the sweep that finished it started training: 0 for a run trained in one go), ``machine``,
  ``config`` (the run's ``config.json``), ``eval`` (one :func:`laqbl_rl.paper_eval.eval_run` row per depth).
  It is written last, atomically: a run whose JSON exists is finished.
- ``curves/<name>.csv``: the training curve: ``frames``, then every scalar the trainer logged (the run
  folder's CSV logs ``logs/scalars/**.csv``; a name with a slash keeps it: ``action/loss_critic``), one row per
  logged update; a scalar not logged at an update (``return_mean`` when no episode ended) is empty.
"""

from __future__ import annotations

import csv
import io
import json
import os
import platform
import tempfile
from pathlib import Path

__all__ = ["curve_path", "finished_frames", "machine", "read_curve", "run_json_path", "training_wall_s",
           "trial_name", "write_atomic", "write_curve"]


def trial_name(setting: str, method: str, seed: int) -> str:
    """The run's name: its run folder's and its result files'."""
    return f"{setting}_{method}_seed{seed}"


def run_json_path(study_dir: str | Path, name: str) -> Path:
    return Path(study_dir) / "runs" / f"{name}.json"


def curve_path(study_dir: str | Path, name: str) -> Path:
    return Path(study_dir) / "curves" / f"{name}.csv"


def finished_frames(study_dir: str | Path, name: str) -> int | None:
    """The ``frames`` of run ``name``'s result JSON, or ``None`` when there is none (or it is unreadable)."""
    try:
        frames = json.loads(run_json_path(study_dir, name).read_text())["frames"]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return frames if isinstance(frames, int) else None


def write_atomic(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temp file in the same folder and a rename: never half a file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def read_curve(run_dir: str | Path) -> tuple[list[str], list[dict[str, float]]]:
    """The run's CSV logs as ``(columns, rows)``: ``columns`` = ``frames`` then the scalar names (sorted),
    ``rows`` one dict per logged step (sorted by frames), a scalar absent at a step left out of its dict."""
    scalars = Path(run_dir) / "logs" / "scalars"
    by_step: dict[int, dict[str, float]] = {}
    names = []
    for path in sorted(scalars.rglob("*.csv")):
        name = path.relative_to(scalars).with_suffix("").as_posix()
        names.append(name)
        with open(path, newline="") as f:
            for line in csv.reader(f):
                if len(line) == 2:
                    step = int(float(line[0]))
                    by_step.setdefault(step, {"frames": step})[name] = float(line[1])
    return ["frames", *names], [by_step[s] for s in sorted(by_step)]


def write_curve(path: str | Path, run_dir: str | Path) -> int:
    """Write the run's curve CSV (module docstring) to ``path``; returns the number of rows."""
    columns, rows = read_curve(run_dir)
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=columns, restval="", lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    write_atomic(path, buf.getvalue())
    return len(rows)


def training_wall_s(rows: list[dict[str, float]]) -> float:
    """Training wall seconds from a curve's rows: the sum over updates of frames since the previous row
    divided by that update's ``fps`` (exact with ``logger.log_interval=1``, the default)."""
    total, prev = 0.0, 0
    for row in rows:
        fps = row.get("fps")
        if fps and fps > 0:
            total += (row["frames"] - prev) / fps
        prev = row["frames"]
    return total


def machine() -> str:
    """This machine in words: OS, architecture, CPU model and core count (no host name)."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{platform.system()} {platform.machine()}, {cpu}, {os.cpu_count()} cores"
