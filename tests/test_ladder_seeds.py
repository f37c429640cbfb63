"""``scripts/ladder_seeds.sh``: FRAMES trains once; STAGES trains in resumed stages and keeps each stage's evaluation.

The script runs in a copy of the repository's layout whose ``.venv/bin/python`` is a stand-in: it records each
call, remembers the last ``collector.total_frames`` it was asked to train to, and, called as the evaluator,
prints that figure as the checkpoint's frames; as the trainer, it writes that figure as the run's checkpoint.
"""

import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "ladder_seeds.sh"

FAKE_PYTHON = """#!/usr/bin/env bash
echo "$*" >> "$LADDER_TEST_LOG"
if [[ $1 == -m ]]; then
  echo "{\\"checkpoint_frames\\": $(tail -n 1 "$LADDER_TEST_STATE")}"
else
  for a; do
    case $a in
      collector.total_frames=*) frames=${a#*=}; echo "$frames" >> "$LADDER_TEST_STATE" ;;
      logger.log_dir=*) log_dir=${a#*=} ;;
      seed=*) seed=${a#*=} ;;
    esac
  done
  echo "$frames" > "$log_dir/ladder2_ours_seed$seed/checkpoint.pt"
fi
exit 0
"""


@pytest.fixture
def repo(tmp_path):
    (tmp_path / "scripts").mkdir()
    shutil.copy(SCRIPT, tmp_path / "scripts" / "ladder_seeds.sh")
    python = tmp_path / ".venv" / "bin" / "python"
    python.parent.mkdir(parents=True)
    python.write_text(FAKE_PYTHON)
    python.chmod(0o755)
    (tmp_path / "runs" / "ladder_t" / "ladder2_ours_seed3").mkdir(parents=True)
    return tmp_path


def _run(repo, env_extra, *args):
    env = {k: v for k, v in os.environ.items() if k not in ("FRAMES", "STAGES", "RUNG", "METHOD")}
    env.update(LADDER_TEST_LOG=str(repo / "calls.txt"), LADDER_TEST_STATE=str(repo / "state.txt"), **env_extra)
    return subprocess.run(["bash", str(repo / "scripts" / "ladder_seeds.sh"), *args], env=env,
                          capture_output=True, text=True, timeout=60)


def _calls(repo):
    path = repo / "calls.txt"
    return path.read_text().splitlines() if path.exists() else []


def test_stages_train_in_resumed_stages_and_keep_each_stages_evaluation(repo):
    result = _run(repo, {"RUNG": "2", "STAGES": "1000 2000"}, "t", "a.b=1", "3")
    assert result.returncode == 0, result.stderr
    calls = _calls(repo)
    trains = [c for c in calls if c.startswith("recipes/train_grid.py")]
    assert len(calls) == 4 and len(trains) == 2
    assert "collector.total_frames=1000" in trains[0].split() and "collector.total_frames=2000" in trains[1].split()
    assert all({"resume=true", "a.b=1", "seed=3", "+experiment=ladder_few_tasks"} <= set(t.split()) for t in trains)
    run = repo / "runs" / "ladder_t" / "ladder2_ours_seed3"
    assert json.loads(Path(f"{run}_1k.eval.json").read_text()) == {"checkpoint_frames": 1000}
    assert json.loads(Path(f"{run}_2k.eval.json").read_text()) == {"checkpoint_frames": 2000}
    assert json.loads(Path(f"{run}.eval.json").read_text()) == {"checkpoint_frames": 2000}
    # each stage's checkpoint is kept to branch from
    assert Path(f"{run}_1k.pt").read_text().split() == ["1000"] and Path(f"{run}_2k.pt").read_text().split() == ["2000"]


def test_seed_in_the_overrides_is_each_seeds_own(repo):
    (repo / "runs" / "ladder_t" / "ladder2_ours_seed4").mkdir()
    result = _run(repo, {"RUNG": "2", "FRAMES": "1000"}, "t", "branch_from=runs/b/ladder2_ours_seed{seed}_1k.pt",
                  "3", "4")
    assert result.returncode == 0, result.stderr
    trains = [c.split() for c in _calls(repo) if c.startswith("recipes/train_grid.py")]
    assert len(trains) == 2
    assert "branch_from=runs/b/ladder2_ours_seed3_1k.pt" in trains[0] and "seed=3" in trains[0]
    assert "branch_from=runs/b/ladder2_ours_seed4_1k.pt" in trains[1] and "seed=4" in trains[1]


def test_frames_trains_once_and_keeps_no_stage_files(repo):
    result = _run(repo, {"RUNG": "2", "FRAMES": "5000"}, "t", "", "3")
    assert result.returncode == 0, result.stderr
    trains = [c for c in _calls(repo) if c.startswith("recipes/train_grid.py")]
    assert len(trains) == 1 and "collector.total_frames=5000" in trains[0].split()
    assert not list((repo / "runs" / "ladder_t").glob("*k.eval.json"))
    assert not list((repo / "runs" / "ladder_t").glob("*k.pt"))


@pytest.mark.parametrize(("env_extra", "message"), [
    ({"FRAMES": "1000", "STAGES": "2000"}, "not both"),
    ({"STAGES": "2000 1000"}, "increasing"),
    ({"STAGES": "1e6"}, "increasing positive frame counts"),
    ({"RUNG": "4"}, "RUNG must be 1, 2 or 3"),
])
def test_bad_settings_are_refused_before_anything_runs(repo, env_extra, message):
    result = _run(repo, env_extra, "t", "", "3")
    assert result.returncode == 2 and message in result.stderr
    assert _calls(repo) == []


def test_a_missing_seed_is_refused_with_the_usage(repo):
    result = _run(repo, {}, "t", "")
    assert result.returncode == 2 and "at least one seed" in result.stderr and _calls(repo) == []
