"""scripts/summarize_run.py: a run's curves as moving averages, at evenly spaced points or after every K updates."""

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _fake_run(tmp_path: Path, n: int) -> Path:
    run = tmp_path / "run"
    scalars = run / "logs" / "scalars"
    (scalars / "train" / "beginner").mkdir(parents=True)
    for name, value in (("return_mean", lambda i: float(i)), ("train/beginner/return_mean", lambda i: 2.0 * i)):
        with open(scalars / f"{name}.csv", "w") as f:
            f.writelines(f"{1000 * (i + 1)},{value(i)}\n" for i in range(n))
    return run


def _rows(out: str) -> list[list[float]]:
    return [[float(x) for x in line.split()] for line in out.splitlines()[2:]]


def test_every_k_updates_gives_the_window_means_ending_there(tmp_path):
    run = _fake_run(tmp_path, 25)
    res = subprocess.run([sys.executable, REPO / "scripts" / "summarize_run.py", run, "--window", "5", "--every", "10"],
                         capture_output=True, text=True, check=True)
    assert "(25 updates)" in res.stdout
    rows = _rows(res.stdout)
    # after updates 10 and 20: frames, then the means of the last 5 values (5..9 and 15..19; beginner doubled)
    assert rows == [[10000, 7.0, 14.0], [20000, 17.0, 34.0]]
    bad = subprocess.run([sys.executable, REPO / "scripts" / "summarize_run.py", run, "--every", "-1"],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "--every" in bad.stderr
