"""Run folders that can't be damaged (laqbl_rl.training.run_dir) and evaluation settings that default to
the checkpoint's training config (``python -m laqbl_rl.evaluate --checkpoint``).

One tiny training (4 envs x 64 steps, one update) makes the run every test copies; the tests that train
again train one update more."""

import json
import shutil
from pathlib import Path

import pytest

from laqbl_rl import evaluate as evaluate_mod
from laqbl_rl.training import from_dict, load_checkpoint, to_dict, train
from laqbl_rl.training.run_dir import RunDirError, config_differences, remove_stale_temp_files, safe_to_change

# a distinctive env config: evaluation must pick it up from the checkpoint
ENV = {"num_envs": 4, "query_failure_prob": 0.3, "p_expert": 0.8, "bonus": 0.2, "max_steps": 100, "depth": "2-3"}
NAME = "tiny"


def _config(log_dir: Path, **top) -> dict:
    data = {"env": dict(ENV), "collector": {"frames_per_batch": 256, "total_frames": 256},
            "loss": {"minibatch_size": 64, "epochs": 1},
            "logger": {"progress_bar": False, "log_dir": str(log_dir), "exp_name": NAME, "checkpoint_interval": 1}}
    for key, value in top.items():  # "logger__overwrite" -> data["logger"]["overwrite"]
        group, _, name = key.partition("__")
        if name:
            data[group][name] = value
        else:
            data[group] = value
    return data


def _snapshot(folder: Path) -> dict[str, bytes | None]:
    """Every path under ``folder`` with its bytes (None for folders)."""
    return {str(p.relative_to(folder)): (p.read_bytes() if p.is_file() else None) for p in sorted(folder.rglob("*"))}


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> Path:
    """The run folder of one update of ``ours`` (256 frames)."""
    log_dir = tmp_path_factory.mktemp("trained")
    train(from_dict(_config(log_dir)))
    assert (log_dir / NAME / "checkpoint.pt").is_file()
    return log_dir / NAME


@pytest.fixture
def run(trained, tmp_path) -> Path:
    """A private copy of the trained run folder: ``<tmp_path>/tiny``."""
    dest = tmp_path / NAME
    shutil.copytree(trained, dest)
    return dest


# -- a folder that holds a run is not trained into without resume=true ---------------------------------

def test_existing_run_is_refused_without_resume_and_left_untouched(run):
    (run / "checkpoint.pt.abc123.tmp").write_bytes(b"half a checkpoint")  # even a stale temp file stays
    before = _snapshot(run)
    with pytest.raises(RunDirError) as e:
        train(from_dict(_config(run.parent)))
    msg = str(e.value)
    assert str(run) in msg and "already holds a run" in msg
    assert "resume=true" in msg and "logger.exp_name" in msg and "logger.overwrite=true" in msg  # the 3 ways out
    assert _snapshot(run) == before  # same files, same bytes
    assert sorted(p.name for p in run.parent.iterdir()) == [NAME]  # nothing moved aside


@pytest.mark.parametrize("marker", ["checkpoint.pt", "config.json", "logs", "tensorboard"])
def test_any_run_file_makes_a_folder_a_run(tmp_path, marker):
    folder = tmp_path / NAME
    folder.mkdir()
    if marker in ("logs", "tensorboard"):
        (folder / marker / "scalars").mkdir(parents=True)
        (folder / marker / "scalars" / "fps.csv").write_text("256,1.0\n")
    else:
        (folder / marker).write_bytes(b"x")
    before = _snapshot(folder)
    with pytest.raises(RunDirError, match=marker):
        train(from_dict(_config(tmp_path)))
    assert _snapshot(folder) == before


def test_empty_or_foreign_folder_is_not_a_run(tmp_path):
    """A folder without run files is trained into (the refusal needs a checkpoint, config or logs)."""
    import laqbl_rl.training.run_dir as run_dir_mod

    (tmp_path / NAME).mkdir()
    (tmp_path / NAME / "notes.txt").write_text("mine")
    out = run_dir_mod.open_run(from_dict(_config(tmp_path, logger__backend="none")))
    assert out.state is None and out.frames == 0 and out.logger is None
    assert (tmp_path / NAME / "notes.txt").read_text() == "mine" and (tmp_path / NAME / "config.json").is_file()


def test_overwrite_moves_the_old_run_aside_and_starts_over(run):
    (run / "notes.txt").write_text("from the old run")
    old = _snapshot(run)
    train(from_dict(_config(run.parent, logger__overwrite=True)))
    aside = [p for p in run.parent.iterdir() if p.name.startswith(f"{NAME}.old-")]
    assert len(aside) == 1 and _snapshot(aside[0]) == old  # the old run, whole, elsewhere
    assert not (run / "notes.txt").exists()  # the new folder holds the new run only
    assert load_checkpoint(run / "checkpoint.pt")["frames"] == 256
    rows = (run / "logs" / "scalars" / "fps.csv").read_text().splitlines()
    assert [r.split(",")[0] for r in rows] == ["256"]  # one run's rows, not two
    assert json.loads((run / "config.json").read_text())["logger"]["overwrite"] is True


def test_resume_and_overwrite_together_are_refused(run):
    before = _snapshot(run)
    with pytest.raises(RunDirError, match="contradict"):
        train(from_dict(_config(run.parent, resume=True, logger__overwrite=True)))
    assert _snapshot(run) == before


# -- resume=true ----------------------------------------------------------------------------------------

def test_resume_with_logs_but_no_checkpoint_starts_over(run, capsys):
    """Killed before its first checkpoint: nothing to continue; the run starts over, its old logs aside."""
    (run / "checkpoint.pt").unlink()
    old = _snapshot(run)
    out = train(from_dict(_config(run.parent, resume=True)))
    assert out["frames"] == 256
    printed = capsys.readouterr().out
    assert "no checkpoint" in printed and "started over" in printed and "moved the old" in printed
    assert "resumed at" not in printed
    aside = [p for p in run.parent.iterdir() if p.name.startswith(f"{NAME}.old-")]
    assert len(aside) == 1 and _snapshot(aside[0]) == old
    assert [r.split(",")[0] for r in (run / "logs" / "scalars" / "fps.csv").read_text().splitlines()] == ["256"]
    state = load_checkpoint(run / "checkpoint.pt")
    assert state["frames"] == 256 and state["updates"] == 1


@pytest.mark.parametrize("change, keys", [
    ({"method": "ltl2action"}, {"method": ("'ours'", "'ltl2action'")}),
    ({"seed": 7}, {"seed": ("0", "7")}),
    ({"method": "regular_query", "seed": 2}, {"method": ("'ours'", "'regular_query'"), "seed": ("0", "2")}),
    ({"env__p_expert": 0.5}, {"env.p_expert": ("0.8", "0.5")}),
    ({"env__max_nodes": 32}, {"env.max_nodes": ("64", "32")}),  # model shape
    ({"loss__lmbda": 0.9}, {"loss.lmbda": ("0.95", "0.9")}),
    ({"collector__frames_per_batch": 512}, {"collector.frames_per_batch": ("256", "512")}),
])
def test_resume_with_a_different_config_is_refused(run, change, keys):
    before = _snapshot(run)
    with pytest.raises(RunDirError) as e:
        train(from_dict(_config(run.parent, resume=True, **change)))
    msg = str(e.value)
    assert "cannot resume" in msg and str(run / "checkpoint.pt") in msg
    for key, (old, new) in keys.items():
        assert f"{key}: checkpoint {old}, now {new}" in msg, msg
    assert msg.count("\n  - ") == len(keys), msg  # only the differing keys
    assert _snapshot(run) == before  # nothing written: not config.json, not the logs


def test_resume_may_change_total_frames_threads_and_logging(run, capsys):
    frames_before = load_checkpoint(run / "checkpoint.pt")["frames"]
    cfg = from_dict(_config(run.parent, resume=True, threads=2, collector__total_frames=512,
                            logger__log_interval=1, logger__checkpoint_interval=5))
    assert not config_differences(load_checkpoint(run / "checkpoint.pt")["config"], cfg)
    out = train(cfg)
    assert f"resumed at {frames_before} frames" in capsys.readouterr().out
    assert out["frames"] == 512
    state = load_checkpoint(run / "checkpoint.pt")
    assert state["frames"] == 512 and state["updates"] == 2
    written = json.loads((run / "config.json").read_text())
    assert written["collector"]["total_frames"] == 512 and written["resume"] is True and written["threads"] == 2
    assert [r.split(",")[0] for r in (run / "logs" / "scalars" / "fps.csv").read_text().splitlines()] == ["256", "512"]


def test_safe_to_change():
    for key in ("collector.total_frames", "threads", "resume", "env.num_workers", "logger.backend",
                "logger.progress_bar", "logger.checkpoint_interval", "logger.overwrite", "logger.log_dir"):
        assert safe_to_change(key), key
    for key in ("method", "seed", "env.query_failure_prob", "env.depth", "env.num_envs", "env.max_support",
                "loss.gamma", "optim.lr", "collector.frames_per_batch", "logger.exp_name"):
        assert not safe_to_change(key), key


def test_exp_name_is_compared_as_the_run_name():
    saved = from_dict({"logger": {"exp_name": ""}})
    assert not config_differences(to_dict(saved), from_dict({"logger": {"exp_name": saved.run_name}}))
    assert [k for k, *_ in config_differences(to_dict(saved), from_dict({"logger": {"exp_name": "x"}}))] \
        == ["logger.exp_name"]


# -- temp files of killed writes --------------------------------------------------------------------------

def test_temp_files_of_killed_saves_are_removed_on_the_next_start(run, capsys):
    ckpt = (run / "checkpoint.pt").read_bytes()
    stale = [run / "checkpoint.pt.k1ll3d.tmp", run / "checkpoint.pt.x_y.tmp", run / "logs" / "scalars" / "fps.csv.tmp"]
    for p in stale:
        p.write_bytes(b"partial")
    keep = run / "other.tmp"  # not ours: stays
    keep.write_text("x")
    out = train(from_dict(_config(run.parent, resume=True)))  # finished run: trains nothing
    assert out == {"frames": 256}
    assert not any(p.exists() for p in stale) and keep.exists()
    assert "removed 3 temp file(s)" in capsys.readouterr().out
    assert (run / "checkpoint.pt").read_bytes() == ckpt
    assert remove_stale_temp_files(run) == []


# -- evaluation settings default to the checkpoint's ------------------------------------------------------

def _transform_settings(env) -> dict:
    out = {}
    for t in env.transform:
        for name in ("query_failure_prob", "p_expert", "bonus"):
            if hasattr(t, name):
                out[name] = getattr(t, name)
    return out


def test_load_policy_for_eval_uses_the_checkpoints_env_settings(trained):
    from laqbl_rl.training.checkpoint import load_policy_for_eval

    env, _, info = load_policy_for_eval(trained / "checkpoint.pt", None, 2, 123)
    assert info["overrides"] == [] and info["env"] == "grid" and info["method"] == "ours"
    s = info["settings"]
    assert (s["query_failure_prob"], s["p_expert"], s["bonus"], s["max_steps"], s["depth"]) \
        == (0.3, 0.8, 0.2, 100, "2-3")
    assert s["map_seed"] == 0  # the training map
    assert _transform_settings(env) == {"query_failure_prob": 0.3, "p_expert": 0.8, "bonus": 0.2}
    assert env.base_env.max_steps == 100
    env, _, info = load_policy_for_eval(trained / "checkpoint.pt", "grid", 2, 123, query_failure_prob=0.0,
                                        bonus=None, depth="5")
    assert info["overrides"] == ["depth", "query_failure_prob"]
    assert info["settings"]["query_failure_prob"] == 0.0 and info["settings"]["depth"] == "5"
    assert _transform_settings(env) == {"query_failure_prob": 0.0, "p_expert": 0.8, "bonus": 0.2}


def test_evaluate_checkpoint_defaults_to_its_training_settings(trained, capsys):
    args = ["--checkpoint", str(trained / "checkpoint.pt"), "--episodes", "4", "--num-envs", "2", "--json"]
    assert evaluate_mod.main(args) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["settings_from"] == "checkpoint" and s["overrides"] == []
    assert (s["env"], s["method"], s["seed"], s["map_seed"]) == ("grid", "ours", 10_000, 0)
    assert (s["query_failure_prob"], s["p_expert"], s["bonus"], s["max_steps"], s["depth"]) \
        == (0.3, 0.8, 0.2, 100, "2-3")
    assert s["detector"] == "expert_beginner" and s["episode_length_mean"] <= 100
    # each flag overrides its setting, the others stay the checkpoint's
    assert evaluate_mod.main([*args, "--query-failure-prob", "0", "--p-expert", "1", "--depth", "5"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["overrides"] == ["depth", "p_expert", "query_failure_prob"]
    assert (s["query_failure_prob"], s["p_expert"], s["bonus"], s["depth"]) == (0.0, 1.0, 0.2, "5")
    assert s["query_failure_rate"] == 0.0


def test_evaluate_scripted_policy_reports_the_env_defaults(capsys):
    assert evaluate_mod.main(["--policy", "scripted:avoid", "--episodes", "2", "--num-envs", "2", "--bonus", "0.3",
                              "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["settings_from"] == "env defaults" and s["overrides"] == ["bonus"]
    assert (s["env"], s["method"], s["query_failure_prob"], s["p_expert"], s["bonus"], s["depth"]) == \
        ("grid", "ours", 0.1, 0.5, 0.3, "2-4")


def test_evaluate_render_flag_on_a_grid_checkpoint_exits_2(trained, capsys):
    assert evaluate_mod.main(["--checkpoint", str(trained / "checkpoint.pt"), "--render", "cache",
                              "--episodes", "2", "--json"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "pipe only" in err
