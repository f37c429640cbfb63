"""The grid study's sweep (laqbl_rl.sweep, ``make reproduce-grid``).

- the sweep config is checked at the door; the shipped recipes/sweep_grid.yaml is what README states;
- a 2-trial sweep (table1 x {ours, regular_query} x seed 0, 2 updates of 1024 frames, 5 episodes per
  detector) in local Ray mode, one of whose runs was stopped after its first update beforehand: both result
  files are written to the contract, the stopped run continues from its checkpoint (1024 frames, its
  logged first update kept), the report step is called; then a second invocation trains nothing (the
  files' mtimes unchanged, Ray not started) and says that the report script is missing.
"""

from __future__ import annotations

import csv
import io
import json
import shutil
from pathlib import Path

import pytest

from laqbl_rl.sweep import SweepConfigError, load_sweep_config, run_sweep, sweep_config_from_dict
from laqbl_rl.sweep.progress import SweepProgress, last_logged_frames
from laqbl_rl.sweep.trial import compose_train_configs
from laqbl_rl.training import from_dict, load_checkpoint, train

RECIPES = Path(__file__).resolve().parents[1] / "recipes"
NAMES = ("table1_ours_seed0", "table1_regular_query_seed0")
FRAMES, BATCH, EPISODES = 2048, 1024, 5
REPORT_STUB = """import json, sys
from pathlib import Path
Path(sys.argv[sys.argv.index("--from-results") + 1], "report_args.json").write_text(json.dumps(sys.argv[1:]))
"""


def _tiny(tmp: Path, **extra) -> dict:
    return {"settings": ["table1"], "methods": ["ours", "regular_query"], "seeds": [0], "total_frames": FRAMES,
            "episodes": EPISODES, "overrides": ["env.num_envs=8", f"collector.frames_per_batch={BATCH}"],
            "log_dir": str(tmp / "runs"), "study_dir": str(tmp / "study"), "figures_dir": str(tmp / "figures"),
            "max_concurrent": 2, "progress_interval_s": 3600, **extra}


@pytest.mark.parametrize("change, message", [
    ({"settings": ["table9"]}, "unknown setting ['table9']"),
    ({"methods": ["ours", "belief"]}, "unknown method ['belief']"),
    ({"methods": {"fig3a": ["ours"]}}, "methods has no list for setting(s) ['table1']"),
    ({"seeds": [0, "1"]}, "seeds must be a non-empty list of integers"),
    ({"seeds": 3}, "seeds must be a non-empty list of integers"),
    ({"seeds": [1, 1]}, "seeds lists a seed twice"),
    ({"total_frames": {"fig3a": 10}}, "total_frames has no value for setting(s) ['table1']"),
    ({"total_frames": 0}, "total_frames must be integers >= 1"),
    ({"episodes": 2.5}, "episodes must be an integer >= 1"),
    ({"depths": ["6"]}, "unknown depth ['6']"),
    ({"max_concurent": 2}, "unknown key(s) ['max_concurent']"),
    ({"overrides": "env.num_envs=8"}, "overrides must be a list of Hydra overrides"),
])
def test_bad_sweep_config_is_refused_with_the_key(change, message, tmp_path):
    with pytest.raises(SweepConfigError) as e:
        sweep_config_from_dict({**_tiny(tmp_path), **change}, experiments=("fig3a", "fig3b", "table1"))
    assert message in str(e.value)


def test_overrides_may_not_set_what_the_sweep_sets(tmp_path):
    cfg = sweep_config_from_dict(_tiny(tmp_path, overrides=["seed=3"]), experiments=("table1",))
    with pytest.raises(SweepConfigError, match=r"overrides may not set \['seed'\]"):
        compose_train_configs(cfg, RECIPES, tmp_path / "runs")
    cfg = sweep_config_from_dict(_tiny(tmp_path, overrides=["env.no_such_key=1"]), experiments=("table1",))
    with pytest.raises(SweepConfigError, match="table1_ours_seed0"):
        compose_train_configs(cfg, RECIPES, tmp_path / "runs")


def test_shipped_sweep_config_and_command_line_overrides():
    cfg = load_sweep_config(RECIPES / "sweep_grid.yaml")
    assert (cfg.settings, cfg.seeds, cfg.episodes, cfg.test_seed, cfg.max_concurrent) == (
        ("fig3a", "fig3b", "table1"), (0, 1, 2), 500, 10_000, 2)
    assert cfg.methods["table1"] == ("ours", "ltl2action", "regular_query", "query_action")
    assert len(cfg.trials) == 30 and set(cfg.total_frames.values()) == {655_360}
    assert (cfg.log_dir, cfg.study_dir) == ("runs/grid_study", "docs/results/grid_study")
    cfg = load_sweep_config(RECIPES / "sweep_grid.yaml", ["seeds=[0,1]", "total_frames.table1=4096",
                                                          "settings=[table1]"])
    assert cfg.seeds == (0, 1) and cfg.total_frames == {"table1": 4096} and len(cfg.trials) == 8
    with pytest.raises(SweepConfigError, match="unknown setting"):
        load_sweep_config(RECIPES / "sweep_grid.yaml", ["settings=[nope]"])


def test_progress_counts_runs_and_reads_frames_from_the_run_logs(tmp_path):
    for name, rows in (("a", "1024,200.0\n2048,210.5\n"), ("b", "1024,190.0\n")):
        (tmp_path / name / "logs" / "scalars").mkdir(parents=True)
        (tmp_path / name / "logs" / "scalars" / "fps.csv").write_text(rows)
    assert last_logged_frames(tmp_path / "a") == 2048 and last_logged_frames(tmp_path / "none") == 0
    out = io.StringIO()
    p = SweepProgress({n: (tmp_path / n, 4096) for n in "abc"}, done={"c"}, stream=out, bar=False)
    p.set_state("a", "running")
    assert out.getvalue().splitlines()[-1].startswith(
        "[sweep] runs: 1 done, 1 running, 1 left (of 3) | frames 7,168 / 12,288 (58.3%)")
    out = io.StringIO()  # on a terminal: a tqdm bar with the same counts
    p = SweepProgress({n: (tmp_path / n, 4096) for n in "abc"}, done={"c"}, stream=out, bar=True)
    p.set_state("b", "failed")
    p.close()
    assert "7.17k/12.3k" in out.getvalue() and "runs 1 done, 0 running, 1 left, 1 failed" in out.getvalue()


def _rows(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_sweep_trains_evaluates_resumes_and_skips_finished_runs(tmp_path):
    repo = tmp_path / "repo"
    shutil.copytree(RECIPES, repo / "recipes", ignore=shutil.ignore_patterns("*.py", "__pycache__"))
    (repo / "scripts").mkdir()
    (repo / "scripts" / "report_grid.py").write_text(REPORT_STUB)
    cfg = sweep_config_from_dict(_tiny(tmp_path), experiments=("table1",))
    runs, study = tmp_path / "runs", tmp_path / "study"

    # -- a run stopped after its first update: its checkpoint at 1024 frames, its first CSV row --------
    partial = compose_train_configs(cfg, repo / "recipes", runs)[NAMES[0]]
    partial["collector"]["total_frames"] = BATCH
    train(from_dict(partial))
    assert load_checkpoint(runs / NAMES[0] / "checkpoint.pt")["frames"] == BATCH
    first_fps = (runs / NAMES[0] / "logs" / "scalars" / "fps.csv").read_text().splitlines()

    # -- the sweep: both runs to 2048 frames, evaluated, written; the stopped one resumed ----------------
    out = io.StringIO()
    summary = run_sweep(cfg, repo / "recipes", out=out, bar=False)
    log = out.getvalue()
    assert summary.ok, log
    assert summary.scheduled == list(NAMES) and summary.resumed == [NAMES[0]], log
    assert sorted(summary.finished) == sorted(NAMES) and not summary.skipped
    assert "[sweep] runs: 2 done, 0 running, 0 left (of 2) | frames 4,096 / 4,096 (100.0%)" in log
    for name, method, start in ((NAMES[0], "ours", BATCH), (NAMES[1], "regular_query", 0)):
        result = json.loads((study / "runs" / f"{name}.json").read_text())
        assert (result["setting"], result["method"], result["seed"], result["frames"]) == ("table1", method, 0, FRAMES)
        assert result["trained_from_frames"] == start
        assert result["wall_s"] > 0 and isinstance(result["machine"], str)
        assert result["config"]["method"] == method and result["config"]["env"]["query_failure_prob"] == 0.1
        assert [r["depth"] for r in result["eval"]] == ["2-4", "5"]
        for row in result["eval"]:
            assert row["episodes"] == 2 * EPISODES and row["frames"] == FRAMES
            assert isinstance(row["return_mean"], float) and "qfr" in row and "empty_cell_visits_mean" in row
        ckpt = load_checkpoint(runs / name / "checkpoint.pt")
        assert (ckpt["frames"], ckpt["updates"]) == (FRAMES, 2)
        curve = _rows(study / "curves" / f"{name}.csv")
        assert [int(r["frames"]) for r in curve] == [BATCH, FRAMES]
        assert {"fps", "action/loss_objective", "train/episodes"} <= set(curve[0])
    # the stopped run continued from its checkpoint: its first update is the one logged before the sweep
    assert (runs / NAMES[0] / "logs" / "scalars" / "fps.csv").read_text().splitlines()[0] == first_fps[0]
    assert "resumed at 1024 frames" in (runs / "sweep_logs" / f"{NAMES[0]}.log").read_text()
    assert not list(runs.glob("*.old-*")), "a run was started over instead of resumed"
    assert list((runs / "ray").iterdir()), "Ray Tune's files belong under <log_dir>/ray"
    report_args = json.loads((study / "report_args.json").read_text())
    assert report_args == ["--from-results", str(study), "--figures-dir", str(tmp_path / "figures")]

    # -- again: everything finished, nothing trains, Ray is not started; the report script is gone -------
    import ray

    files = [p for name in NAMES for p in (runs / name / "checkpoint.pt", study / "runs" / f"{name}.json",
                                           study / "curves" / f"{name}.csv")]
    mtimes = [p.stat().st_mtime_ns for p in files]
    (repo / "scripts" / "report_grid.py").unlink()
    out = io.StringIO()
    again = run_sweep(cfg, repo / "recipes", out=out, bar=False)
    assert again.skipped == list(NAMES) and again.scheduled == [] and again.finished == []
    assert [p.stat().st_mtime_ns for p in files] == mtimes
    assert not ray.is_initialized()
    assert again.report == "missing" and again.ok and "report_grid.py does not exist" in out.getvalue()

    # -- more frames with another env config: refused before anything trains, naming the difference -------
    changed = sweep_config_from_dict(_tiny(tmp_path, total_frames=3 * BATCH, overrides=[
        "env.num_envs=4", f"collector.frames_per_batch={BATCH}"]), experiments=("table1",))
    with pytest.raises(SweepConfigError, match="env.num_envs: checkpoint 8, now 4"):
        run_sweep(changed, repo / "recipes", out=io.StringIO(), bar=False)
    assert [p.stat().st_mtime_ns for p in files] == mtimes
