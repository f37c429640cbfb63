"""Training infrastructure: config validation, the Hydra recipe, atomic checkpoints, kill and resume,
and ``python -m laqbl_rl.evaluate`` (checkpoints, the scripted reference policies, bad options)."""

import csv
import itertools
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from laqbl_rl import evaluate as evaluate_mod
from laqbl_rl.training import CheckpointError, ConfigError, from_dict, load_checkpoint, save_checkpoint, train

REPO = Path(__file__).resolve().parents[1]
RECIPE = REPO / "recipes" / "train_grid.py"
SUMMARY_KEYS = ("episodes", "return_mean", "return_std", "success_rate", "reactivity", "reactivity_accuracy",
                "empty_cell_visits_mean", "queries_mean", "empty_query_rate", "query_failure_rate",
                "episode_length_mean")
TINY = {"env": {"num_envs": 8}, "collector": {"frames_per_batch": 1024, "total_frames": 2048},
        "logger": {"progress_bar": False, "checkpoint_interval": 1}}


def _run(args, timeout=300, **kw):
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    env.pop("HYDRA_FULL_ERROR", None)
    return subprocess.run([sys.executable, *map(str, args)], cwd=REPO, env=env, capture_output=True, text=True,
                          timeout=timeout, check=False, **kw)


def _rows(path: Path) -> list[tuple[int, float]]:
    with open(path, newline="") as f:
        return [(int(step), float(value)) for step, value in csv.reader(f)]


def _adam_steps(state: dict, actor: str) -> set[int]:
    return {int(s["step"]) for s in state["optimizers"][actor]["state"].values()}


@pytest.fixture(scope="module")
def tiny_checkpoint(tmp_path_factory) -> Path:
    """A checkpoint of 2048 frames of LAQBL (``ours``)."""
    log_dir = tmp_path_factory.mktemp("tiny")
    cfg = from_dict({**TINY, "logger": {**TINY["logger"], "log_dir": str(log_dir)}})
    train(cfg)
    path = log_dir / cfg.run_name / "checkpoint.pt"
    assert path.is_file()
    return path


# -- config -----------------------------------------------------------------------------------------

def test_config_defaults_are_valid_and_round_trip():
    from laqbl_rl.training import to_dict

    cfg = from_dict({})
    assert cfg.method == "ours" and cfg.env.num_envs == 16 and cfg.collector.frames_per_batch == 2048
    assert from_dict(to_dict(cfg)) == cfg
    cfg = from_dict({"seed": 3, "env": {"p_expert": 1}, "collector": {"total_frames": 1e6}})
    assert cfg.env.p_expert == 1.0 and isinstance(cfg.env.p_expert, float)
    assert cfg.collector.total_frames == 1_000_000 and isinstance(cfg.collector.total_frames, int)


def test_config_unknown_top_level_key_raises_naming_it():
    with pytest.raises(ConfigError, match="nosuchkey"):
        from_dict({"nosuchkey": 1})


@pytest.mark.parametrize("group", ["env", "collector", "loss", "optim", "logger"])
def test_config_unknown_key_in_group_raises_naming_it(group):
    with pytest.raises(ConfigError) as e:
        from_dict({group: {"bogus_key": 1}})
    assert "bogus_key" in str(e.value) and f"'{group}'" in str(e.value)


@pytest.mark.parametrize("data, key", [
    ({"env": {"num_envs": "eight"}}, "env.num_envs"),
    ({"env": {"num_envs": 8.5}}, "env.num_envs"),
    ({"seed": None}, "seed"),
    ({"resume": "yes"}, "resume"),
    ({"logger": {"progress_bar": 1}}, "logger.progress_bar"),
    ({"optim": {"lr": "fast"}}, "optim.lr"),
    ({"env": 8}, "env"),
    ({"collector": [1024]}, "collector"),
])
def test_config_wrong_types_raise(data, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        from_dict(data)


def test_config_frames_per_batch_must_be_a_multiple_of_num_envs():
    with pytest.raises(ConfigError, match="multiple"):
        from_dict({"env": {"num_envs": 10}, "collector": {"frames_per_batch": 1024}})
    assert from_dict({"env": {"num_envs": 8}, "collector": {"frames_per_batch": 1024}}).env.num_envs == 8


@pytest.mark.parametrize("data", [{"env": {"num_envs": 0}}, {"collector": {"frames_per_batch": 0}},
                                  {"loss": {"epochs": 0}}, {"collector": {"total_frames": -5}},
                                  {"logger": {"log_interval": 0}}])
def test_config_non_positive_counts_raise(data):
    (group, inner), = data.items()
    (key, _), = inner.items()
    with pytest.raises(ConfigError, match=rf"{group}\.{key} must be >= 1"):
        from_dict(data)


def test_config_unknown_method_and_values_raise():
    with pytest.raises(ConfigError, match="nosuch"):
        from_dict({"method": "nosuch"})
    with pytest.raises(ConfigError, match="env.name"):
        from_dict({"env": {"name": "atari"}})
    with pytest.raises(ConfigError, match="logger.backend"):
        from_dict({"logger": {"backend": "wandb"}})


# -- the Hydra recipe -------------------------------------------------------------------------------

def test_recipe_rejects_unknown_override(tmp_path):
    for key in ("nosuchkey", "env.nosuchkey"):
        r = _run([RECIPE, f"{key}=1", f"logger.log_dir={tmp_path}"], timeout=120)
        assert r.returncode != 0
        err = r.stdout + r.stderr
        assert f"Could not override '{key}'" in err and "not in struct" in err, err
    # appending with + passes Hydra but not laqbl_rl's config
    r = _run([RECIPE, "+nosuchkey=1", f"logger.log_dir={tmp_path}"], timeout=120)
    assert r.returncode != 0
    assert "ConfigError" in r.stderr and "unknown config key(s) ['nosuchkey']" in r.stderr, r.stderr
    assert not list(tmp_path.glob("grid_*")), "nothing may be trained"


def test_recipe_unknown_method_fails_with_config_error(tmp_path):
    r = _run([RECIPE, "method=nosuch", "collector.total_frames=1024", "env.num_envs=8",
              "collector.frames_per_batch=1024", f"logger.log_dir={tmp_path}"], timeout=120)
    assert r.returncode != 0
    assert "ConfigError: method='nosuch' is unknown" in r.stderr, r.stderr
    assert not list(tmp_path.glob("grid_*")), "nothing may be trained"


# -- checkpoints ------------------------------------------------------------------------------------

class _SaveFailed(Exception):
    pass


class _Unpicklable:
    def __reduce__(self):
        raise _SaveFailed("cannot pickle this")


def test_save_checkpoint_is_atomic(tmp_path):
    folder = tmp_path / "run"
    path = folder / "checkpoint.pt"
    save_checkpoint(path, {"frames": 1, "w": torch.arange(3)})
    assert [p.name for p in folder.iterdir()] == ["checkpoint.pt"]
    save_checkpoint(path, {"frames": 2, "w": torch.arange(4)})  # overwrite
    assert [p.name for p in folder.iterdir()] == ["checkpoint.pt"]
    state = load_checkpoint(path)
    assert state["frames"] == 2 and state["w"].tolist() == [0, 1, 2, 3]
    # a save that fails midway (bytes already written) leaves the previous checkpoint intact, no temp file
    with pytest.raises(_SaveFailed):
        save_checkpoint(path, {"frames": 3, "w": torch.zeros(10_000), "bad": _Unpicklable()})
    assert [p.name for p in folder.iterdir()] == ["checkpoint.pt"]
    assert load_checkpoint(path)["frames"] == 2


def test_save_checkpoint_interrupted_at_rename_keeps_old_file(tmp_path, monkeypatch):
    path = tmp_path / "checkpoint.pt"
    save_checkpoint(path, {"frames": 1})

    def crash(*a, **k):
        raise KeyboardInterrupt  # a BaseException, as on Ctrl-C

    monkeypatch.setattr(os, "replace", crash)
    with pytest.raises(KeyboardInterrupt):
        save_checkpoint(path, {"frames": 2})
    monkeypatch.undo()
    assert [p.name for p in tmp_path.iterdir()] == ["checkpoint.pt"]
    assert load_checkpoint(path)["frames"] == 1


def _assert_corrupt_error(path):
    with pytest.raises(CheckpointError) as e:
        load_checkpoint(path)
    msg = str(e.value)
    assert str(path) in msg and "corrupt" in msg
    assert "delete it" in msg and "another checkpoint" in msg  # what to do


def test_load_checkpoint_garbage_bytes(tmp_path):
    path = tmp_path / "checkpoint.pt"
    path.write_bytes(b"\x00\xffthis is not a checkpoint" * 10)
    _assert_corrupt_error(path)
    path.write_bytes(b"")
    _assert_corrupt_error(path)


def test_load_checkpoint_truncated(tmp_path, tiny_checkpoint):
    data = tiny_checkpoint.read_bytes()
    path = tmp_path / "checkpoint.pt"
    for size in (len(data) // 2, len(data) - 100, 64):
        path.write_bytes(data[:size])
        _assert_corrupt_error(path)


def test_load_checkpoint_missing_or_foreign(tmp_path):
    with pytest.raises(CheckpointError, match="no checkpoint at"):
        load_checkpoint(tmp_path / "nope.pt")
    with pytest.raises(CheckpointError, match="no checkpoint at"):
        load_checkpoint(tmp_path)  # a folder
    torch.save({"frames": 1}, tmp_path / "foreign.pt")
    with pytest.raises(CheckpointError, match="not a laqbl_rl checkpoint"):
        load_checkpoint(tmp_path / "foreign.pt")
    torch.save([1, 2], tmp_path / "list.pt")
    with pytest.raises(CheckpointError, match="not a laqbl_rl checkpoint"):
        load_checkpoint(tmp_path / "list.pt")


# -- kill and resume --------------------------------------------------------------------------------

def test_kill_and_resume(tmp_path):
    fpb = 1024
    common = ["env.num_envs=8", f"collector.frames_per_batch={fpb}", "logger.checkpoint_interval=1",
              "logger.progress_bar=false", f"logger.log_dir={tmp_path}"]
    run_dir = tmp_path / "grid_ours_seed0"
    ckpt = run_dir / "checkpoint.pt"
    scalars = run_dir / "logs" / "scalars"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}

    # -- run 1: killed (SIGKILL) as soon as its checkpoint holds >= 2 batches --------------------------
    with open(tmp_path / "run1.out", "w") as out:
        proc = subprocess.Popen([sys.executable, str(RECIPE), "collector.total_frames=100000", *common], cwd=REPO,
                                env=env, stdout=out, stderr=subprocess.STDOUT)
        try:
            deadline = time.monotonic() + 300
            killed = None
            while time.monotonic() < deadline and proc.poll() is None:
                if ckpt.exists():
                    state = load_checkpoint(ckpt)  # never half-written: saves are atomic
                    if state["frames"] >= 2 * fpb:
                        proc.send_signal(signal.SIGKILL)
                        killed = state
                        break
                time.sleep(0.1)
        finally:
            if proc.poll() is None and killed is None:
                proc.kill()
            proc.wait(timeout=60)
    log1 = (tmp_path / "run1.out").read_text()
    assert killed is not None, f"no checkpoint with >= {2 * fpb} frames in time (rc {proc.returncode}):\n{log1}"
    assert proc.returncode == -signal.SIGKILL
    at_kill = load_checkpoint(ckpt)  # what the resumed run starts from
    assert at_kill["frames"] == killed["frames"] and at_kill["updates"] == killed["updates"]
    frames_at_kill = at_kill["frames"]
    assert frames_at_kill % fpb == 0 and at_kill["updates"] == frames_at_kill // fpb
    steps_at_kill = [s for s, _ in _rows(scalars / "action" / "loss_objective.csv")]
    assert steps_at_kill == list(range(fpb, frames_at_kill + 1, fpb)), (steps_at_kill, frames_at_kill)
    adam_at_kill = {actor: _adam_steps(at_kill, actor) for actor in ("action", "query")}
    assert all(len(s) == 1 for s in adam_at_kill.values()), adam_at_kill

    # -- run 2: resumed, to 2 more batches -------------------------------------------------------------
    total = frames_at_kill + 2 * fpb
    r = _run([RECIPE, "resume=true", f"collector.total_frames={total}", *common], timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    assert f"resumed at {frames_at_kill} frames" in r.stdout
    final = load_checkpoint(ckpt)
    assert final["frames"] == total > frames_at_kill
    assert final["updates"] == at_kill["updates"] + 2
    assert final["config"]["resume"] is True and final["config"]["collector"]["total_frames"] == total

    # the logs continue: rows from both runs, steps strictly increasing across the boundary
    for name in ("action/loss_objective", "query/loss_objective", "train/episodes", "fps"):
        steps = [s for s, _ in _rows(scalars / f"{name}.csv")]
        assert steps == list(range(fpb, total + 1, fpb)), (name, steps)
        assert all(a < b for a, b in itertools.pairwise(steps))

    # the optimizers were restored: Adam's step counts went on from the killed run's (each resumed
    # update takes >= 1 minibatch step per epoch; fresh optimizers would have started again from 0)
    epochs = final["config"]["loss"]["epochs"]
    for actor in ("action", "query"):
        (before,), after = adam_at_kill[actor], sorted(_adam_steps(final, actor))
        assert len(after) == 1 and after[0] >= before + 2 * epochs, (actor, before, after)


def test_resume_of_finished_run_trains_nothing(tmp_path, tiny_checkpoint):
    state = load_checkpoint(tiny_checkpoint)
    data = {**state["config"], "resume": True}
    data["logger"] = {**data["logger"], "log_dir": str(tiny_checkpoint.parent.parent)}
    before = tiny_checkpoint.stat().st_mtime_ns
    out = train(from_dict(data))
    assert out == {"frames": state["frames"]}
    assert tiny_checkpoint.stat().st_mtime_ns == before


# -- evaluate ---------------------------------------------------------------------------------------

def test_trainer_logs_the_bonus_of_the_schedule():
    """train/bonus: the r~ of the episodes reset during the logged batch (its first frame's), only with a schedule."""
    from tensordict import TensorDict

    from laqbl_rl.training.trainer import _log

    cfg = from_dict({"env": {"bonus_start": 0.8, "bonus_anneal_frames": 4096}})
    batch = TensorDict({}, [2048])
    assert _log(None, 2048, {}, {}, 1.0, batch, cfg)["train/bonus"] == pytest.approx(0.8)
    assert _log(None, 4096, {}, {}, 1.0, batch, cfg)["train/bonus"] == pytest.approx(0.6)
    assert _log(None, 10_240, {}, {}, 1.0, batch, cfg)["train/bonus"] == pytest.approx(0.4)
    assert "train/bonus" not in _log(None, 2048, {}, {}, 1.0, batch, from_dict({}))


def test_evaluation_turns_the_training_time_aids_off(tmp_path, tiny_checkpoint):
    """A run trained with exploring starts and a bonus schedule is evaluated as the paper's: the agent at the
    centre, r~ = env.bonus for every episode (the checkpoint's env settings otherwise)."""
    from laqbl_rl.training.checkpoint import load_policy_for_eval

    state = load_checkpoint(tiny_checkpoint)
    state["config"]["env"].update(random_start=True, near_uncertain_start=1.0, bonus_start=0.8,
                                  bonus_anneal_frames=10_000)
    path = tmp_path / "aids.pt"
    save_checkpoint(path, state)
    env, _policy, info = load_policy_for_eval(path, None, 4, seed=10_000)
    assert env.base_env.random_start is False and env.base_env.near_uncertain_start == 0.0
    belief_t = env.transform[-1]
    assert belief_t.bonus_start is None and belief_t.current_bonus == 0.4
    env.reset()
    assert [ep.bonus for ep in belief_t.episodes] == [0.4] * 4
    assert "random_start" not in info["settings"] and "bonus_start" not in info["settings"]
    assert "near_uncertain_start" not in info["settings"]


def test_evaluate_checkpoint_json(tiny_checkpoint):
    r = _run(["-m", "laqbl_rl.evaluate", "--checkpoint", tiny_checkpoint, "--episodes", 20, "--num-envs", 10,
              "--query-failure-prob", 0, "--json"], timeout=300)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.strip().splitlines()
    assert len(lines) == 1, r.stdout
    summary = json.loads(lines[0])
    assert isinstance(summary, dict)
    for key in SUMMARY_KEYS:
        assert key in summary, key
    assert summary["episodes"] == 20
    assert summary["policy"] == f"checkpoint:{tiny_checkpoint}"
    assert 0.0 <= summary["success_rate"] <= 1.0 and 0.0 <= summary["reactivity"] <= 1.0
    assert summary["query_failure_rate"] == 0.0  # --query-failure-prob 0 (default: the checkpoint's, 0.1)
    assert summary["query_failure_prob"] == 0.0 and summary["overrides"] == ["query_failure_prob"]
    assert summary["p_expert"] == 0.5 and summary["settings_from"] == "checkpoint"
    assert summary["checkpoint_frames"] == 2048  # TINY's total_frames
    assert summary["actions"] == "sample"  # the default: the paper's stochastic policies
    assert 1 <= summary["episode_length_mean"] <= 200
    assert all(math.isfinite(summary[k]) for k in SUMMARY_KEYS if k != "reactivity_accuracy")


def test_evaluate_corrupt_checkpoint_exits_2(tmp_path, tiny_checkpoint):
    bad = tmp_path / "checkpoint.pt"
    bad.write_bytes(tiny_checkpoint.read_bytes()[:1000])
    r = _run(["-m", "laqbl_rl.evaluate", "--checkpoint", bad, "--episodes", 5, "--json"], timeout=300)
    assert r.returncode == 2
    assert r.stdout.strip() == ""
    assert "error:" in r.stderr and "corrupt" in r.stderr and str(bad) in r.stderr, r.stderr
    assert "Traceback" not in r.stderr


def test_evaluate_checkpoint_wrong_method_or_missing(tmp_path, tiny_checkpoint, capsys):
    assert evaluate_mod.main(["--checkpoint", str(tiny_checkpoint), "--method", "ltl2action",
                              "--episodes", "2", "--json"]) == 2
    err = capsys.readouterr().err
    assert "method='ours'" in err and "ltl2action" in err
    assert evaluate_mod.main(["--checkpoint", str(tmp_path / "none.pt"), "--episodes", "2"]) == 2
    assert "no checkpoint at" in capsys.readouterr().err


def test_evaluation_actions_mode_takes_the_distributions_modes(tiny_checkpoint):
    """actions="mode": the move and the query are the logits' argmax whatever torch's generator holds (two
    different seeds give the same choices); "sample" draws them (over 64 envs some draws differ from the
    modes for a 2048-frame policy); anything else is refused before the checkpoint is read."""
    from laqbl_rl import keys
    from laqbl_rl.training.checkpoint import load_policy_for_eval

    env, policy, info = load_policy_for_eval(tiny_checkpoint, None, 64, seed=10_000, actions="mode")
    assert info["actions"] == "mode"
    td = env.reset()
    for phase in (0, 1):  # a move step, then a query step
        td.set(keys.PHASE, torch.full_like(td.get(keys.PHASE), phase))
        torch.manual_seed(1)
        first = policy(td.clone())
        torch.manual_seed(2)
        second = policy(td.clone())
        for key in (keys.ACTION, keys.QUERY):
            assert torch.equal(first.get(key), first.get(f"{key}_logits").argmax(-1)), key
            assert torch.equal(first.get(key), second.get(key)), key
    env, policy, info = load_policy_for_eval(tiny_checkpoint, None, 64, seed=10_000)
    assert info["actions"] == "sample"
    torch.manual_seed(1)
    out = policy(env.reset())
    assert not torch.equal(out.get(keys.ACTION), out.get(f"{keys.ACTION}_logits").argmax(-1))
    with pytest.raises(ValueError, match="actions must be one of sample, mode, got 'greedy'"):
        load_policy_for_eval("no/such/checkpoint.pt", None, 2, seed=10_000, actions="greedy")


def test_evaluate_actions_flag_is_reported_and_checkpoint_only(tiny_checkpoint, capsys):
    assert evaluate_mod.main(["--checkpoint", str(tiny_checkpoint), "--actions", "mode", "--episodes", "4",
                              "--num-envs", "2", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["actions"] == "mode" and summary["episodes"] == 4
    assert evaluate_mod.main(["--policy", "scripted:avoid", "--actions", "mode", "--episodes", "4", "--json"]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and "error: --actions applies to --checkpoint only" in captured.err


def test_evaluate_task_sampler_flag_overrides_the_checkpoints_tasks(tiny_checkpoint, capsys):
    """--task-sampler replaces the training config's tasks (a per-task look at a subset's agent): the env the
    checkpoint's policy runs in draws only that task, and the output says so."""
    from laqbl_rl.ltl.samplers import make_sampler
    from laqbl_rl.training.checkpoint import load_policy_for_eval
    from laqbl_rl.transforms import BeliefProgression

    env, _, info = load_policy_for_eval(tiny_checkpoint, None, 2, seed=10_000, task_sampler="grid_subset_4@2")
    progression = [t for t in env.transform if isinstance(t, BeliefProgression)]
    assert len(progression) == 1 and info["overrides"] == ["task_sampler"]
    assert progression[0].task_sampler.tasks == (make_sampler("grid_subset_4").tasks[2],)
    assert evaluate_mod.main(["--checkpoint", str(tiny_checkpoint), "--task-sampler", "grid_subset_4@2",
                              "--episodes", "4", "--num-envs", "2", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["task_sampler"] == "grid_subset_4@2" and summary["overrides"] == ["task_sampler"]


# expected returns with p_expert 0.5, r~ 0.4, no query failure (laqbl_rl.policies.scripted)
SCRIPTED_EXPECTED = {"through": 1.015, "avoid": 1.0, "reactive": 1.165, "switch": 1.0}


@pytest.mark.parametrize("behaviour", list(SCRIPTED_EXPECTED))
def test_scripted_policies_expected_returns(behaviour, capsys):
    episodes = 2000
    rc = evaluate_mod.main(["--policy", f"scripted:{behaviour}", "--episodes", str(episodes), "--num-envs", "100",
                            "--p-expert", "0.5", "--bonus", "0.4", "--query-failure-prob", "0", "--seed", "1",
                            "--json"])
    out = capsys.readouterr().out
    assert rc == 0
    s = json.loads(out)
    assert s["episodes"] == episodes
    assert s["query_failure_rate"] == 0.0
    se = s["return_std"] / math.sqrt(episodes)
    expected = SCRIPTED_EXPECTED[behaviour]
    assert abs(s["return_mean"] - expected) <= 4 * se + 1e-9, (s["return_mean"], expected, se)
    if behaviour in ("avoid", "switch"):
        assert s["return_mean"] == 1.0 and s["return_std"] == 0.0
        assert s["reactivity"] == 0.0 and s["success_rate"] == 1.0
        # avoid never reads an ab cell; switch reads one in every episode, then goes round whatever it says
        for kind in ("expert", "beginner"):
            assert s[f"{kind}/queried_ab"] == (1.0 if behaviour == "switch" else 0.0), s
        if behaviour == "switch":
            assert s["expert/switched_after_ab"] == 1.0 and s["beginner/switched_after_ab"] == 1.0, s
    else:
        assert s["return_std"] > 0.0  # the outcome depends on the detector: a degenerate sample would pass
    if behaviour == "reactive":
        assert s["reactivity_accuracy"] == 1.0
    if behaviour == "through":
        assert s["reactivity"] == 1.0


@pytest.mark.parametrize("args, message", [
    (["--policy", "nosuch"], "unknown policy 'nosuch'"),
    (["--policy", "scripted:nosuch"], "unknown scripted policy 'nosuch'"),
    (["--policy", "scripted:avoid", "--depth", "6"], "depth 6"),
    (["--policy", "scripted:avoid", "--p-expert", "1.5"], "p_expert"),
    (["--policy", "scripted:avoid", "--episodes", "0"], "--episodes"),
    (["--policy", "scripted:avoid", "--light-query-veto", "1.5"], "--light-query-veto is a belief weight in [0, 1]"),
    (["--policy", "scripted:avoid", "--task-sampler", "grid_subset_4@9"], "choose 0 .. 3"),
    (["--policy", "scripted:avoid", "--task-sampler", "nosuch"], "unknown task sampler 'nosuch'"),
    (["--episodes", "5"], "exactly one of --policy or --checkpoint"),
])
def test_evaluate_bad_options_exit_2(args, message, capsys):
    rc = evaluate_mod.main([*args, "--episodes", "4", "--num-envs", "2", "--json"] if "--episodes" not in args
                           else [*args, "--num-envs", "2", "--json"])
    captured = capsys.readouterr()
    assert rc == 2
    assert captured.out == ""
    assert captured.err.startswith("error: ") and message in captured.err, captured.err


def test_evaluate_bad_option_exit_code_from_command_line():
    r = _run(["-m", "laqbl_rl.evaluate", "--policy", "scripted:avoid", "--p-expert", "1.5", "--episodes", 4],
             timeout=120)
    assert r.returncode == 2
    assert "error: " in r.stderr and "p_expert must be a probability in [0, 1], got 1.5" in r.stderr


def test_resume_drops_log_rows_logged_after_the_checkpoint(tmp_path):
    """Updates logged after the last checkpoint are redone on resume: their rows must not stay twice."""
    from laqbl_rl.training.logging import truncate_csv_logs

    scalars = tmp_path / "logs" / "scalars" / "action"
    scalars.mkdir(parents=True)
    (scalars / "loss.csv").write_text("1024,0.5\n2048,0.4\n3072,0.3\n")
    (tmp_path / "logs" / "scalars" / "return_mean.csv").write_text("1024,0.1\n2048,0.2\n3072,0.3\n")
    truncate_csv_logs(tmp_path, 2048)
    assert (scalars / "loss.csv").read_text() == "1024,0.5\n2048,0.4\n"
    assert (tmp_path / "logs" / "scalars" / "return_mean.csv").read_text() == "1024,0.1\n2048,0.2\n"


def test_checkpoint_file_mode_follows_umask(tmp_path):
    import os

    from laqbl_rl.training.checkpoint import save_checkpoint

    old = os.umask(0o022)
    try:
        save_checkpoint(tmp_path / "c.pt", {"x": 1})
    finally:
        os.umask(old)
    assert (tmp_path / "c.pt").stat().st_mode & 0o777 == 0o644


def test_boolean_is_not_an_integer():
    from laqbl_rl.training.config import ConfigError, from_dict

    with pytest.raises(ConfigError, match="env.num_envs"):
        from_dict({"env": {"num_envs": True}})


# -- checkpoints are data, not code ----------------------------------------------------------------------

class _Payload:
    """Unpickling this runs code: it writes ``marker``."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (exec, (f"open({self.marker!r}, 'w').write('the payload ran')",))


def test_crafted_checkpoint_payload_does_not_run(tmp_path, capsys):
    from laqbl_rl.training.checkpoint import FORMAT

    marker = tmp_path / "pwned"
    crafted = tmp_path / "checkpoint.pt"
    torch.save({"format": FORMAT, "frames": 0, "config": {}, "models": _Payload(marker)}, crafted)
    # the payload is live: a trusting load runs it
    torch.load(crafted, weights_only=False)
    assert marker.read_text() == "the payload ran"
    marker.unlink()
    with pytest.raises(CheckpointError) as e:
        load_checkpoint(crafted)
    msg = str(e.value)
    assert str(crafted) in msg and "not a laqbl_rl checkpoint" in msg and "no code in it ran" in msg, msg
    assert "'exec'" in msg  # what it refers to
    assert "weights_only=False" not in msg  # torch's advice to load it anyway is not passed on
    assert not marker.exists()
    # nor through python -m laqbl_rl.evaluate --checkpoint
    assert evaluate_mod.main(["--checkpoint", str(crafted), "--episodes", "2", "--json"]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and "not a laqbl_rl checkpoint" in captured.err and "no code in it ran" in captured.err
    assert not marker.exists()


def test_training_checkpoint_is_plain_data(tiny_checkpoint):
    """What today's training writes loads with weights_only=True, RNG state included."""
    from laqbl_rl.training.checkpoint import set_rng_state

    raw = torch.load(tiny_checkpoint, map_location="cpu", weights_only=True)
    assert raw["format"] == "laqbl_rl-checkpoint-v1"
    state = load_checkpoint(tiny_checkpoint)
    assert set(state) == {"format", "models", "optimizers", "rng", "frames", "updates", "config"}
    torch_state, python_state = torch.get_rng_state(), __import__("random").getstate()
    try:
        set_rng_state(state["rng"])
        assert torch.equal(torch.get_rng_state(), state["rng"]["torch"])
    finally:
        torch.set_rng_state(torch_state)
        __import__("random").setstate(python_state)


# -- bad settings are refused by the config, naming the key and the fix (issue 10) ------------------------

@pytest.mark.parametrize("data, message", [
    ({"seed": -1}, r"seed must be >= 0.*got -1"),
    ({"env": {"bonus": -0.1}}, r"env\.bonus .*must be >= 0, got -0\.1"),
    ({"env": {"p_expert": 1.5}}, r"env\.p_expert is a probability: it must be in \[0, 1\], got 1\.5"),
    ({"env": {"p_high": -0.1}}, r"env\.p_high is a probability"),
    ({"env": {"p_low": 2}}, r"env\.p_low is a probability"),
    ({"env": {"query_failure_prob": 1.1}}, r"env\.query_failure_prob is a probability"),
    ({"env": {"max_support": 0}}, r"env\.max_support must be >= 1, got 0"),
    ({"env": {"max_steps": 0}}, r"env\.max_steps must be >= 1, got 0"),
    ({"env": {"bonus_start": 0.8}}, r"env\.bonus_start=0\.8 .*env\.bonus_anneal_frames >= 1"),
    ({"env": {"bonus_start": -0.1, "bonus_anneal_frames": 10}},
     r"env\.bonus_start=-0\.1 .*needs env\.bonus_start >= 0"),
    ({"env": {"bonus_anneal_frames": 100}}, r"env\.bonus_anneal_frames=100 without env\.bonus_start"),
    ({"env": {"light_query_veto": 1.5}}, r"env\.light_query_veto=1\.5: a belief weight in \[0, 1\]"),
    ({"env": {"light_query_veto": -0.1}}, r"env\.light_query_veto=-0\.1: a belief weight in \[0, 1\]"),
])
def test_config_out_of_range_values_raise_naming_the_key(data, message):
    with pytest.raises(ConfigError, match=message):
        from_dict(data)


def test_config_max_nodes_must_fit_the_task_samplers_largest_formula():
    """env.max_nodes=34 used to pass and crash hundreds of steps later, when a depth-4 task (35 nodes) came."""
    with pytest.raises(ConfigError) as e:
        from_dict({"env": {"max_nodes": 34}})
    msg = str(e.value)
    assert "env.max_nodes=34 is too small" in msg and "35 nodes" in msg and "set env.max_nodes=35 or more" in msg
    assert from_dict({"env": {"max_nodes": 35}}).env.max_nodes == 35
    assert from_dict({"env": {"max_nodes": 26, "depth": "2-3"}}).env.max_nodes == 26  # 3 sequences of depth 3
    # until chains grow under progression: LTL2Action's Until_1_3_1_2 needs 79 nodes, more than the default 64
    with pytest.raises(ConfigError, match=r"env\.max_nodes=64 .*'Until_1_3_1_2'.*79 nodes.*env\.max_nodes=79"):
        from_dict({"env": {"task_sampler": "Until_1_3_1_2"}})
    assert from_dict({"env": {"task_sampler": "Until_1_3_1_2", "max_nodes": 79}}).env.max_nodes == 79
    with pytest.raises(ConfigError, match=r"env\.max_nodes=34 .*35 nodes"):
        from_dict({"env": {"name": "pipe", "max_nodes": 34}})


def test_config_bad_task_sampler_or_depth_names_the_keys():
    with pytest.raises(ConfigError, match=r"env\.task_sampler='grid' with env\.depth='9'.*depth must be <= 5"):
        from_dict({"env": {"depth": "9"}})
    with pytest.raises(ConfigError, match=r"env\.task_sampler='nosuch'.*unknown task sampler"):
        from_dict({"env": {"task_sampler": "nosuch"}})


# -- the async collector (issue 9): both cores, at most one update of policy lag --------------------------


def _behaviour_update(models_probe, snapshots, rows) -> list[int]:
    """Indices of the weight snapshots whose log-probs of the logged actions equal the logged ones."""
    out = []
    for j, sd in enumerate(snapshots):
        models_probe.load_state_dict(sd)
        with torch.no_grad():
            pol = models_probe.policies["action"]
            td = pol.module[0](rows.clone())
            lp = pol.get_policy_head().get_dist(td).log_prob(rows.get("action"))
        if torch.allclose(lp, rows.get("action_log_prob"), atol=1e-5):
            out.append(j)
    return out


def test_async_collector_lags_at_most_one_update(tmp_path):
    """The logged actions of batch k were drawn by the weights after the updates on batches k-2 and k-1 (the
    worker switches to new weights within the batch it is collecting), every step by one complete snapshot:
    the atomic weight sync never lets the worker see the optimizer's in-place steps (a version between two
    snapshots) or a half-copied update. What README and trainer.make_collector state."""
    import copy

    from laqbl_rl.training import trainer as tm

    cfg = from_dict({"env": {"num_envs": 4}, "optim": {"lr": 0.01},
                     "collector": {"frames_per_batch": 256, "total_frames": 256 * 4, "async_collection": True},
                     "loss": {"epochs": 1, "minibatch_size": 64},
                     "logger": {"log_dir": str(tmp_path), "progress_bar": False}})
    env = tm.make_env_for(cfg, 4, 0, map_seed=0)
    models = tm.build_models(cfg, env)
    learners = tm._make_learners(cfg, models)
    collector = tm.make_collector(cfg, env, models.policy, 256 * 4, seed=0)
    snapshots, probe = [copy.deepcopy(models.state_dict())], copy.deepcopy(models)
    try:
        for k, batch in enumerate(collector):
            moves = batch[batch.get("phase") == 0]
            used = set()
            for t in range(batch.shape[1]):  # each step's actions come from one complete snapshot
                step = batch[:, t]
                rows = step[step.get("phase") == 0]
                if rows.numel():
                    match = _behaviour_update(probe, snapshots, rows)
                    assert match, f"batch {k} step {t}: drawn by no snapshot of the weights (a torn read)"
                    used.update(match[-1:])
            assert moves.numel() and used and min(used) >= k - 2 and max(used) <= k, used
            tm.ppo_step(batch, learners, cfg)
            collector.update_policy_weights_()
            snapshots.append(copy.deepcopy(models.state_dict()))
    finally:
        collector.shutdown()
    # the weights did change between updates (otherwise the check above proves nothing)
    w0, w1 = (s["policies.action.module.1.module.0.module.0.weight"] for s in (snapshots[0], snapshots[-1]))
    assert not torch.allclose(w0, w1)


def test_async_worker_sees_only_the_weights_it_was_sent(tmp_path):
    """Weights changed in place on the learner side (what an optimizer step does) do not reach the
    worker until ``update_policy_weights_()`` sends them: the atomic weight sync. With the in-place shared
    weights of ``SharedMemWeightSyncScheme(atomic=False)`` the worker would draw with the changed weights
    at once."""
    import copy

    from laqbl_rl.training import trainer as tm

    cfg = from_dict({"env": {"num_envs": 4},
                     "collector": {"frames_per_batch": 128, "total_frames": 128 * 8, "async_collection": True},
                     "logger": {"log_dir": str(tmp_path), "progress_bar": False}})
    env = tm.make_env_for(cfg, 4, 0, map_seed=0)
    models = tm.build_models(cfg, env)
    collector = tm.make_collector(cfg, env, models.policy, 128 * 8, seed=0)
    probe = copy.deepcopy(models)
    sent = copy.deepcopy(models.state_dict())
    try:
        it = iter(collector)
        next(it)
        with torch.no_grad():  # an in-place change, not sent
            for p in models.policies["action"].parameters():
                p.mul_(-3.0).add_(0.5)
        changed = copy.deepcopy(models.state_dict())
        next(it)  # possibly started before the change: skip it
        batch = next(it)
        rows = batch[batch.get("phase") == 0]
        assert _behaviour_update(probe, [sent, changed], rows) == [0]
        collector.update_policy_weights_()
        next(it)  # the batch during which the new weights arrive
        rows = (b := next(it))[b.get("phase") == 0]
        assert _behaviour_update(probe, [sent, changed], rows) == [1]
    finally:
        collector.shutdown()


def test_checkpoint_of_another_model_layout_gets_a_clear_error(tmp_path):
    from laqbl_rl.training import trainer as tm
    from laqbl_rl.training.checkpoint import CheckpointError, load_models

    cfg = from_dict({"env": {"num_envs": 2}, "logger": {"log_dir": str(tmp_path)}})
    models = tm.build_models(cfg, tm.make_env_for(cfg, 2, 0))
    old = {"models": {f"action_actor.module.0.module.trunk.{k}": v for k, v in models.state_dict().items()}}
    with pytest.raises(CheckpointError, match="model layout"):
        load_models(models, old, "old.pt")


def test_ppo_loss_without_advantages_is_an_error(tmp_path):
    """ClipPPOLoss would run its own per-step GAE on a minibatch without <key>_advantage: ours refuses."""
    from laqbl_rl.training import trainer as tm

    cfg = from_dict({"env": {"num_envs": 2}, "logger": {"log_dir": str(tmp_path)}})
    env = tm.make_env_for(cfg, 2, 0)
    models = tm.build_models(cfg, env)
    ln = tm._make_learners(cfg, models)[0]
    td = env.rollout(4, models.policy)
    with pytest.raises(RuntimeError, match="action_advantage"):
        ln.loss(ln.trunk(td.reshape(-1)))


@pytest.mark.parametrize("privileged", [False, True])
def test_advantages_from_the_critic_on_own_steps_equal_those_from_every_step(tmp_path, privileged):
    """trainer._advantages runs each critic only on its actor's own steps (the others' values are never
    read by decision_point_gae): the advantages and targets on the actor's decisions are those of the
    critic run on the whole batch, and the minibatch entries are enough for the PPO loss. With
    model.privileged_critic the minibatch carries truth_slot, which the critic reads."""
    from laqbl_rl import keys
    from laqbl_rl.training import trainer as tm
    from laqbl_rl.training.advantage import decision_point_gae

    cfg = from_dict({"env": {"num_envs": 4}, "logger": {"log_dir": str(tmp_path)},
                     "model": {"privileged_critic": privileged}})
    env = tm.make_env_for(cfg, 4, 0, map_seed=0)
    models = tm.build_models(cfg, env)
    with torch.no_grad():  # as a collector does
        batch = env.rollout(48, models.policy, break_when_any_done=False)
    for ln in tm._make_learners(cfg, models):
        with torch.no_grad():  # the reference: V on every step, then the same GAE
            value = ln.value(batch.reshape(-1).clone()).get(f"{ln.key}_value").reshape(4, 48)
            last = batch[:, -1].get("next").clone()
            next_value = ln.value(last).get(f"{ln.key}_value").reshape(4)
        own = batch.get("phase") == ln.phase
        next_own = batch.get(("next", "phase"))[:, -1] == ln.phase
        adv, target, valid = decision_point_gae(
            batch.get(("next", "reward")).reshape(4, 48), batch.get(("next", "done")).reshape(4, 48), own, value,
            next_value, next_own, cfg.loss.gamma, cfg.loss.lmbda, cfg.loss.discount)
        mask = tm._advantages(batch, ln, cfg)
        assert torch.equal(mask, own & valid) and mask.sum() > 10
        torch.testing.assert_close(batch.get(f"{ln.key}_advantage").squeeze(-1)[mask], adv[mask])
        torch.testing.assert_close(batch.get(f"{ln.key}_value_target").squeeze(-1)[mask], target[mask])
        data = batch.select(*tm._minibatch_keys(ln))[mask]
        assert "next" not in data.keys() or set(data.get("next").keys()) <= {"reward", "done", "terminated"}
        assert (keys.TRUTH_SLOT in data.keys()) is privileged
        terms = ln.loss(ln.trunk(data[:16]))
        assert torch.isfinite(terms["loss_objective"]) and torch.isfinite(terms["loss_critic"])


def test_query_actor_gets_its_own_entropy_and_normalisation_when_set(tmp_path):
    """loss.query_entropy_coeff / loss.query_normalize_advantage reach the query actor's ClipPPOLoss only;
    null (the default) gives both actors the shared loss settings."""
    from laqbl_rl.training import trainer as tm

    def learners(**loss):
        cfg = from_dict({"env": {"num_envs": 2}, "loss": {"normalize_advantage": True, **loss},
                         "logger": {"log_dir": str(tmp_path)}})
        env = tm.make_env_for(cfg, 2, 0)
        return {ln.key: ln.loss for ln in tm._make_learners(cfg, tm.build_models(cfg, env))}

    same = learners()
    assert [float(same[k].entropy_coeff) for k in ("action", "query")] == pytest.approx([0.01, 0.01])
    assert same["action"].normalize_advantage and same["query"].normalize_advantage
    own = learners(query_entropy_coeff=0.05, query_normalize_advantage=False)
    assert float(own["action"].entropy_coeff) == pytest.approx(0.01) and own["action"].normalize_advantage
    assert float(own["query"].entropy_coeff) == pytest.approx(0.05) and not own["query"].normalize_advantage


def _first_batch(cfg, env, models):
    """The first 256-frame batch of the run's collector (then shut down)."""
    from laqbl_rl.training import trainer as tm

    collector = tm.make_collector(cfg, env, models.policy, 256, seed=0)
    try:
        return next(iter(collector))
    finally:
        collector.shutdown()


def test_kl_penalty_policy_loss(tmp_path):
    """loss.policy_loss=kl: both actors get TorchRL's KLPENPPOLoss with kl_target / kl_beta, read the old
    policy's logits that the collector logged, and an update moves the actors and adapts beta (halved: one
    small step keeps the KL far below the target); clip (default) is ClipPPOLoss."""
    import copy

    from torchrl.objectives import ClipPPOLoss, KLPENPPOLoss

    from laqbl_rl.training import trainer as tm

    def setup(**loss):
        cfg = from_dict({"env": {"num_envs": 4}, "loss": {"epochs": 1, **loss},
                         "collector": {"frames_per_batch": 256, "total_frames": 256, "async_collection": False},
                         "logger": {"log_dir": str(tmp_path), "progress_bar": False}})
        env = tm.make_env_for(cfg, 4, 0, map_seed=0)
        models = tm.build_models(cfg, env)
        return cfg, env, models, tm._make_learners(cfg, models)

    assert all(isinstance(ln.loss, ClipPPOLoss) for ln in setup()[3])
    cfg, env, models, learners = setup(policy_loss="kl", kl_target=0.02, kl_beta=2.0)
    assert all(isinstance(ln.loss, KLPENPPOLoss) for ln in learners)
    assert all(float(ln.loss.dtarg) == 0.02 and float(ln.loss.beta) == 2.0 for ln in learners)
    assert all(f"{ln.key}_logits" in ln.loss.in_keys for ln in learners)
    batch = _first_batch(cfg, env, models)
    assert {"action_logits", "query_logits"} <= set(batch.keys())
    before = copy.deepcopy(models.state_dict())
    out = tm.ppo_step(batch, learners, cfg)
    assert set(out) == {"action", "query"}
    after = models.state_dict()
    assert any(not torch.equal(before[k], after[k]) for k in after if k.startswith("policies.action.module.1."))
    assert all(float(ln.loss.beta) < 2.0 for ln in learners)


def test_uncertainty_weight_weights_each_decision_by_its_belief_entropy(tmp_path):
    """loss.uncertainty_weight=c: decision weights 1 + c H(b) normalised to mean 1 (a single formula weighs 1,
    a 0.5/0.5 belief 1 + c ln 2), the losses give per-decision terms and an update runs; c = 0: unweighted."""
    import math

    from tensordict import TensorDict

    from laqbl_rl.training import trainer as tm

    b = torch.tensor([[1.0, 0.0, 0.0], [0.5, 0.5, 0.0], [0.95, 0.05, 0.0]])
    mb = TensorDict({"belief_weights": b}, batch_size=[3])
    assert tm.decision_weights(mb, 0.0) is None
    h = [0.0, math.log(2), -(0.95 * math.log(0.95) + 0.05 * math.log(0.05))]
    raw = torch.tensor([1 + 2.0 * x for x in h])
    assert torch.allclose(tm.decision_weights(mb, 2.0), raw / raw.mean())
    cfg = from_dict({"env": {"num_envs": 4}, "loss": {"uncertainty_weight": 5.0, "epochs": 1},
                     "collector": {"frames_per_batch": 256, "total_frames": 256, "async_collection": False},
                     "logger": {"log_dir": str(tmp_path), "progress_bar": False}})
    env = tm.make_env_for(cfg, 4, 0, map_seed=0)
    models = tm.build_models(cfg, env)
    learners = tm._make_learners(cfg, models)
    assert all(ln.loss.reduction == "none" for ln in learners)
    out = tm.ppo_step(_first_batch(cfg, env, models), learners, cfg)
    assert all(math.isfinite(out[k]["loss_objective"]) and math.isfinite(out[k]["loss_critic"]) for k in out)


def test_optimizer_settings_reach_the_learners(tmp_path):
    """optim.name picks Adam (default) or SGD (with optim.momentum); optim.query_lr is the query actor's step
    size only: with 0 an update leaves pi^q (trunk, actor and critic heads) exactly as it was while pi^a
    moves; null gives both actors optim.lr."""
    import copy

    from laqbl_rl.training import trainer as tm

    def setup(**optim):
        cfg = from_dict({"env": {"num_envs": 4}, "optim": optim, "loss": {"epochs": 1},
                         "collector": {"frames_per_batch": 256, "total_frames": 256, "async_collection": False},
                         "logger": {"log_dir": str(tmp_path), "progress_bar": False}})
        env = tm.make_env_for(cfg, 4, 0, map_seed=0)
        models = tm.build_models(cfg, env)
        return cfg, env, models, tm._make_learners(cfg, models)

    _, _, _, same = setup(lr=0.002)
    assert [ln.optim.param_groups[0]["lr"] for ln in same] == [0.002, 0.002]
    assert all(isinstance(ln.optim, torch.optim.Adam) for ln in same)
    _, _, _, sgd = setup(name="sgd", lr=0.05, momentum=0.5)  # optim.name=sgd: plain steps, with momentum
    assert all(isinstance(ln.optim, torch.optim.SGD) and ln.optim.param_groups[0]["momentum"] == 0.5 for ln in sgd)
    cfg, env, models, learners = setup(lr=0.01, query_lr=0.0)
    assert {ln.key: ln.optim.param_groups[0]["lr"] for ln in learners} == {"action": 0.01, "query": 0.0}
    batch = _first_batch(cfg, env, models)
    before = copy.deepcopy(models.state_dict())
    tm.ppo_step(batch, learners, cfg)
    after = models.state_dict()
    query = [k for k in after if k.startswith("policies.query.")]
    action = [k for k in after if k.startswith("policies.action.")]
    assert query and action
    assert all(torch.equal(before[k], after[k]) for k in query)
    assert any(not torch.equal(before[k], after[k]) for k in action)


@pytest.mark.parametrize("data, message", [
    ({"loss": {"query_entropy_coeff": -0.1}}, "loss.query_entropy_coeff must be >= 0"),
    ({"loss": {"entropy_coeff": -0.1}}, "loss.entropy_coeff must be >= 0"),
    ({"loss": {"query_normalize_advantage": "yes"}}, "loss.query_normalize_advantage must be true/false"),
    ({"method": "regular_query", "loss": {"query_entropy_coeff": 0.05}}, "has no query policy"),
    ({"optim": {"query_lr": -1e-4}}, "optim.query_lr must be >= 0"),
    ({"optim": {"name": "rmsprop"}}, "optim.name='rmsprop': choose one of"),
    ({"loss": {"policy_loss": "trpo"}}, "loss.policy_loss='trpo': choose one of"),
    ({"loss": {"kl_target": 0.0}}, "loss.kl_target must be > 0"),
    ({"loss": {"uncertainty_weight": -1.0}}, "loss.uncertainty_weight must be >= 0"),
    ({"optim": {"momentum": 0.9}}, "for optim.name=sgd only"),
    ({"optim": {"name": "sgd", "momentum": 1.0}}, "must be in \\[0, 1\\)"),
    ({"optim": {"lr": -1e-4}}, "optim.lr must be >= 0"),
    ({"method": "regular_query", "optim": {"query_lr": 1e-4}}, "has no query policy"),
])
def test_config_query_actor_settings_are_checked(data, message):
    with pytest.raises(ConfigError, match=message):
        from_dict(data)


def test_wrong_branch_ends_script_accounts_for_every_episode(tiny_checkpoint):
    """scripts/wrong_branch_ends.py: every episode of each env's quota is counted once, in exactly one of
    the end kinds, and the shares follow from the counts."""
    res = _run([REPO / "scripts" / "wrong_branch_ends.py", "--checkpoint", tiny_checkpoint, "--episodes", 12,
                "--num-envs", 4, "--seed", 123])
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout[: res.stdout.index("\n}") + 2])
    kinds = ("truth_completed", "query_failure_or_timeout", "dominant_helped", "dominant_not_helped")
    assert out["episodes"] == 12 == sum(out[k] for k in kinds)
    wrong = out["dominant_helped"] + out["dominant_not_helped"]
    assert out["wrong_branch_share"] == pytest.approx(wrong / 12)
    share = out["dominant_not_helped"] / wrong if wrong else 0.0
    assert out["dominant_not_helped_share_of_wrong"] == pytest.approx(share)
    again = _run([REPO / "scripts" / "wrong_branch_ends.py", "--checkpoint", tiny_checkpoint, "--episodes", 12,
                  "--num-envs", 4, "--seed", 123])
    assert again.stdout == res.stdout  # --seed also fixes the policy's action draws
    bad = _run([REPO / "scripts" / "wrong_branch_ends.py", "--checkpoint", tiny_checkpoint, "--episodes", 0])
    assert bad.returncode == 2 and "--episodes" in bad.stderr


def test_init_from_warm_starts_a_new_run_and_refuses_other_models(tmp_path, tiny_checkpoint):
    """init_from: a new run starts from the checkpoint's weights (with lr 0 they stay exactly those) and its
    own frame count; a checkpoint of other model settings or a missing file is refused before the run
    folder exists; a resumed run keeps its own weights."""
    src = torch.load(tiny_checkpoint, map_location="cpu", weights_only=False)
    init = tmp_path / "init.pt"
    save_checkpoint(init, src)
    base = {**TINY, "optim": {"lr": 0.0}, "init_from": str(init),
            "logger": {**TINY["logger"], "log_dir": str(tmp_path), "exp_name": "warm"}}
    train(from_dict(base))
    warm = torch.load(tmp_path / "warm" / "checkpoint.pt", map_location="cpu", weights_only=False)
    assert warm["frames"] == 2048 and warm["updates"] == 2  # its own count, not the source's
    assert warm["models"].keys() == src["models"].keys()
    assert all(torch.equal(warm["models"][k], src["models"][k]) for k in src["models"])
    other = {**base, "model": {"top_branch_feature": True}, "logger": {**base["logger"], "exp_name": "other"}}
    with pytest.raises(ConfigError, match="model.top_branch_feature: checkpoint False, this run True"):
        train(from_dict(other))
    assert not (tmp_path / "other").exists()
    view = {**base, "env": {**TINY["env"], "agent_centric": True}, "logger": {**base["logger"], "exp_name": "view"}}
    with pytest.raises(ConfigError, match="env.agent_centric: checkpoint False, this run True"):
        train(from_dict(view))  # the policy's input changes meaning: refused like a model setting
    assert not (tmp_path / "view").exists()
    missing = {**base, "init_from": str(tmp_path / "missing.pt"), "logger": {**base["logger"], "exp_name": "missing"}}
    with pytest.raises(ConfigError, match="init_from=.*no such checkpoint file"):
        train(from_dict(missing))
    assert not (tmp_path / "missing").exists()
    # resuming: the run's own checkpoint, not init_from (changed meanwhile), gives the weights
    save_checkpoint(init, {**src, "models": {k: v + 1.0 if v.is_floating_point() else v
                                             for k, v in src["models"].items()}})
    train(from_dict({**base, "resume": True, "collector": {**TINY["collector"], "total_frames": 3072}}))
    resumed = torch.load(tmp_path / "warm" / "checkpoint.pt", map_location="cpu", weights_only=False)
    assert resumed["frames"] == 3072
    assert all(torch.equal(resumed["models"][k], src["models"][k]) for k in src["models"])


def test_init_from_without_the_confidence_feature_starts_a_run_with_it_at_the_checkpoints_outputs(
        tmp_path, tiny_checkpoint):
    """model.belief_confidence from a checkpoint without it (init_from): each head's first layer (actor and
    critic, both policies) gains one zero column where the trunk puts the feature, after e_b and before a
    privileged critic's f(x_truth), so the heads start as the checkpoint's; every other weight is the
    checkpoint's; the other way round is refused before the run folder exists."""
    # a privileged checkpoint whose truth columns have learned (lr > 0): the zero column must go between
    priv = {**TINY, "init_from": str(tiny_checkpoint), "model": {"privileged_critic": True},
            "logger": {**TINY["logger"], "log_dir": str(tmp_path), "exp_name": "priv"}}
    train(from_dict(priv))
    src = torch.load(tmp_path / "priv" / "checkpoint.pt", map_location="cpu", weights_only=False)["models"]
    conf = {**TINY, "optim": {"lr": 0.0}, "init_from": str(tmp_path / "priv" / "checkpoint.pt"),
            "model": {"privileged_critic": True, "belief_confidence": True},
            "logger": {**TINY["logger"], "log_dir": str(tmp_path), "exp_name": "conf"}}
    train(from_dict(conf))
    got = torch.load(tmp_path / "conf" / "checkpoint.pt", map_location="cpu", weights_only=False)["models"]
    assert got.keys() == src.keys()
    widened = sorted(k for k in got if got[k].shape != src[k].shape)
    actor_first = [f"policies.{a}.module.1.module.0.module.0.weight" for a in ("action", "query")]
    collecting = [f"policy.actors.{i}.module.1.module.0.module.0.weight" for i in (0, 1)]  # the same layers
    critic_first = [f"policies.{a}.module.2.module.0.weight" for a in ("action", "query")]
    assert widened == sorted(actor_first + collecting + critic_first)
    for a_key, same, c_key in zip(actor_first, collecting, critic_first):
        col = src[a_key].shape[1]  # the old actor width: state + e_b; the feature comes right after
        assert src[c_key][:, col:].abs().sum() > 0  # the truth columns learned, so a wrong place would show
        assert torch.equal(got[same], got[a_key])
        for key in (a_key, c_key):
            old, new = src[key], got[key]
            assert new.shape == (old.shape[0], old.shape[1] + 1)
            assert torch.equal(new[:, :col], old[:, :col]) and not new[:, col].any()
            assert torch.equal(new[:, col + 1:], old[:, col:])
    assert all(torch.equal(got[k], src[k]) for k in got if k not in widened)
    back = {**TINY, "init_from": str(tmp_path / "conf" / "checkpoint.pt"), "model": {"privileged_critic": True},
            "logger": {**TINY["logger"], "log_dir": str(tmp_path), "exp_name": "back"}}
    with pytest.raises(ConfigError, match="model.belief_confidence: checkpoint True, this run False"):
        train(from_dict(back))
    assert not (tmp_path / "back").exists()


@pytest.mark.parametrize("uncertain_head", [None, 0.75])
def test_widen_head_inputs_starts_heads_with_both_new_features_at_the_plain_models_outputs(uncertain_head):
    """widen_head_inputs from plain models to ones with model.belief_confidence and model.privileged_critic
    together (and model.uncertain_head's wrapped actor): the widened state dict loads strictly, and every
    actor's and critic's outputs on a reset are the plain models' (the new weights start at 0)."""
    from laqbl_rl.training.build import build_models, make_env_for
    from laqbl_rl.training.checkpoint import widen_head_inputs

    plain_cfg = from_dict({"env": {"num_envs": 4}})
    wide_cfg = from_dict({"env": {"num_envs": 4}, "model": {"belief_confidence": True, "privileged_critic": True,
                                                            "uncertain_head": uncertain_head}})
    env = make_env_for(wide_cfg, 4, 0, map_seed=0)
    torch.manual_seed(0)
    plain, wide = build_models(plain_cfg, env), build_models(wide_cfg, env)
    saved = plain.state_dict()
    widened = widen_head_inputs(wide, saved)
    wide.load_state_dict(widened)  # strict: every key and shape fits
    assert sum(widened[k].shape != v.shape for k, v in saved.items()) >= 4  # actor and critic, both policies
    td = env.reset()
    for key, op in wide.policies.items():
        ref, got = plain.policies[key](td.clone()), op(td.clone())
        for out in (f"{key}_logits", f"{key}_value"):  # the actor's distribution, the critic's value
            assert torch.allclose(got.get(out), ref.get(out), atol=1e-6), out
    own = wide.state_dict()  # already wide: nothing to widen
    again = widen_head_inputs(wide, own)
    assert again.keys() == own.keys()
    assert all(torch.equal(v, own[k]) for k, v in again.items())
    env.close()


def test_init_from_a_plain_critic_starts_a_privileged_one_at_the_checkpoints_values(tmp_path, tiny_checkpoint):
    """model.privileged_critic from a checkpoint without it (init_from): every weight is the checkpoint's,
    each critic's first layer gains zero columns for f(x_truth) (so its values start as the checkpoint's);
    the other way round is refused before the run folder exists; evaluation runs the privileged checkpoint."""
    src = torch.load(tiny_checkpoint, map_location="cpu", weights_only=False)
    base = {**TINY, "optim": {"lr": 0.0}, "init_from": str(tiny_checkpoint), "model": {"privileged_critic": True},
            "logger": {**TINY["logger"], "log_dir": str(tmp_path), "exp_name": "priv"}}
    train(from_dict(base))
    got = torch.load(tmp_path / "priv" / "checkpoint.pt", map_location="cpu", weights_only=False)["models"]
    assert got.keys() == src["models"].keys()
    widened = [k for k in got if got[k].shape != src["models"][k].shape]
    assert sorted(widened) == [f"policies.{a}.module.2.module.0.weight" for a in ("action", "query")]
    for k in got:
        old = src["models"][k]
        if k in widened:
            assert got[k].shape == (old.shape[0], old.shape[1] + 32)
            assert torch.equal(got[k][:, : old.shape[1]], old) and not got[k][:, old.shape[1]:].any()
        else:
            assert torch.equal(got[k], old)
    back = {**TINY, "init_from": str(tmp_path / "priv" / "checkpoint.pt"),
            "logger": {**TINY["logger"], "log_dir": str(tmp_path), "exp_name": "back"}}
    with pytest.raises(ConfigError, match="model.privileged_critic: checkpoint True, this run False"):
        train(from_dict(back))
    assert not (tmp_path / "back").exists()
    res = _run(["-m", "laqbl_rl.evaluate", "--checkpoint", tmp_path / "priv" / "checkpoint.pt",
                "--episodes", 4, "--num-envs", 4, "--seed", 10000, "--json"])
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout.strip().splitlines()[-1])["episodes"] == 4


def test_evaluate_seeds_the_policy_draws_and_restores_the_callers_generator():
    """``evaluate(..., seed=S)``: a sampling policy's draws start from ``torch.manual_seed(S)``, so two calls on
    envs built alike give the same summary; the caller's generator is untouched; another seed gives others."""
    from laqbl_rl.envs import make_grid_env

    def run(seed):
        env = make_grid_env(8, "ours", 4242, query_failure_prob=0.1)
        summary = evaluate_mod.evaluate(env, lambda td: env.rand_action(td), 40, seed=seed)
        env.close()
        return summary

    torch.manual_seed(123)
    state = torch.get_rng_state()
    first = run(7)
    assert torch.equal(torch.get_rng_state(), state)  # fork_rng: the caller's draws are not shifted
    torch.manual_seed(999)  # another global state before the call changes nothing
    assert run(7) == first
    other = run(8)
    keys = ("return_mean", "episode_length_mean", "queries_mean", "empty_cell_visits_mean")
    assert any(other[k] != first[k] for k in keys), "seed 8 drew the same random actions as seed 7"


def test_near_uncertain_start_is_a_grid_probability_checked_at_the_door():
    """env.near_uncertain_start: a probability (else ConfigError naming the key), grid only (config and
    factory refuse it for the pipe); the grid stack gets it (evaluation turns it off: the test above)."""
    from laqbl_rl.envs import make_grid_env, make_pipe_env

    for bad in (-0.5, 1.5):
        with pytest.raises(ConfigError, match="env.near_uncertain_start=.*a probability in \\[0, 1\\]"):
            from_dict({"env": {"near_uncertain_start": bad}})
    with pytest.raises(ConfigError, match="env.near_uncertain_start > 0.*grid only"):
        from_dict({"env": {"name": "pipe", "near_uncertain_start": 0.5}})
    with pytest.raises(ValueError, match="near_uncertain_start > 0 is a grid option"):
        make_pipe_env(1, "ours", 0, near_uncertain_start=0.5, render="cache")
    assert from_dict({"env": {"near_uncertain_start": 0.75}}).env.near_uncertain_start == 0.75
    assert make_grid_env(2, "ours", 0, near_uncertain_start=0.25).base_env.near_uncertain_start == 0.25


def test_agent_centric_is_a_grid_setting_kept_by_evaluation(tmp_path, tiny_checkpoint):
    """env.agent_centric: refused for the pipe (config and factory, naming the key); a checkpoint trained with
    it is evaluated with it (it is the policy's input, not a training aid); a checkpoint whose config has no
    such key (older runs) is evaluated with the fixed view it was trained with."""
    from laqbl_rl.envs import make_pipe_env
    from laqbl_rl.training.checkpoint import load_policy_for_eval

    with pytest.raises(ConfigError, match="env.agent_centric=true.*grid only"):
        from_dict({"env": {"name": "pipe", "agent_centric": True}})
    with pytest.raises(ValueError, match="agent_centric=True is a grid option"):
        make_pipe_env(1, "ours", 0, agent_centric=True, render="cache")
    state = load_checkpoint(tiny_checkpoint)
    state["config"]["env"]["agent_centric"] = True
    save_checkpoint(tmp_path / "centric.pt", state)
    env, _policy, info = load_policy_for_eval(tmp_path / "centric.pt", None, 2, seed=10_000)
    assert env.base_env.agent_centric is True and info["settings"]["agent_centric"] is True
    del state["config"]["env"]["agent_centric"]
    save_checkpoint(tmp_path / "old.pt", state)
    env, _policy, info = load_policy_for_eval(tmp_path / "old.pt", None, 2, seed=10_000)
    assert env.base_env.agent_centric is False and info["settings"]["agent_centric"] is False


def test_wrong_given_through_script_hand_computed(tmp_path):
    """scripts/wrong_given_through.py: per window the means of the three Expert logs and wrong / (ab * through),
    hand-computed on a fake run folder, and the measured share where the run logs it; a folder without logs
    exits 2 naming it."""
    expert = tmp_path / "run" / "logs" / "scalars" / "train" / "expert"
    expert.mkdir(parents=True)
    logs = {"wrong_branch": [(50, 0.2), (100, 0.4), (150, 0.1)], "queried_ab": [(50, 1.0), (100, 0.5), (150, 0.8)],
            "through_after_ab": [(50, 0.5), (100, 0.5), (150, 0.25)]}
    for name, rows in logs.items():
        (expert / f"{name}.csv").write_text("".join(f"{f},{v}\n" for f, v in rows))
    res = _run([REPO / "scripts" / "wrong_given_through.py", tmp_path / "run", "--window", 100, "--every", 100])
    assert res.returncode == 0, res.stderr
    lines = [ln for ln in res.stdout.splitlines() if ln.startswith("| 0.0")]
    # window (0, 100]: wrong 0.3, ab 0.75, through 0.5 -> 0.3 / 0.375 = 0.80; (100, 200]: 0.1 / (0.8 * 0.25) = 0.50
    assert lines == ["| 0.0M | 0.300 | 0.750 | 0.500 | 0.80 | - |", "| 0.0M | 0.100 | 0.800 | 0.250 | 0.50 | - |"]
    # a run that logs the measured share: its window mean, NaN updates (no through episode) left out
    (expert / "wrong_after_through.csv").write_text("50,0.6\n100,nan\n150,0.3\n")
    res = _run([REPO / "scripts" / "wrong_given_through.py", tmp_path / "run", "--window", 100, "--every", 100])
    lines = [ln for ln in res.stdout.splitlines() if ln.startswith("| 0.0")]
    assert [ln.rsplit("|", 2)[1].strip() for ln in lines] == ["0.60", "0.30"]
    empty = _run([REPO / "scripts" / "wrong_given_through.py", tmp_path])
    assert empty.returncode == 2 and "no training logs" in empty.stderr and str(tmp_path) in empty.stderr


def test_zero_critic_coefficient_trains_the_actor_and_leaves_the_critic_head(tmp_path):
    """loss.critic_coeff=0: ClipPPOLoss writes no loss_critic; the update still runs (it used to fail with a
    KeyError), moves the actor head and leaves each critic head exactly as it was."""
    import copy

    from laqbl_rl.training import trainer as tm

    cfg = from_dict({"env": {"num_envs": 4}, "optim": {"lr": 0.01}, "loss": {"critic_coeff": 0.0, "epochs": 1},
                     "collector": {"frames_per_batch": 256, "total_frames": 256, "async_collection": False},
                     "logger": {"log_dir": str(tmp_path), "progress_bar": False}})
    env = tm.make_env_for(cfg, 4, 0, map_seed=0)
    models = tm.build_models(cfg, env)
    learners = tm._make_learners(cfg, models)
    batch = _first_batch(cfg, env, models)
    before = copy.deepcopy(models.state_dict())
    out = tm.ppo_step(batch, learners, cfg)
    after = models.state_dict()
    assert set(out) == {"action", "query"} and out["action"]["loss_critic"] == 0.0
    for key in ("action", "query"):
        critic = [k for k in after if k.startswith(f"policies.{key}.module.2.")]  # the critic head
        actor = [k for k in after if k.startswith(f"policies.{key}.module.1.")]
        assert critic and actor
        assert all(torch.equal(before[k], after[k]) for k in critic)
        assert any(not torch.equal(before[k], after[k]) for k in actor)


def test_compose_recipe_gives_the_recipe_dict_with_overrides():
    """compose_recipe: the dict train_grid.py gets from Hydra (experiment file and overrides applied, no
    hydra key), valid for from_dict; a key the recipe lacks is Hydra's error, not a silent new key."""
    from hydra.errors import ConfigCompositionException
    from omegaconf.errors import ConfigAttributeError, ConfigKeyError

    from laqbl_rl.training import compose_recipe

    recipes = Path(__file__).resolve().parents[1] / "recipes"
    d = compose_recipe(recipes, "config_grid", ["+experiment=table1", "seed=3", "loss.lmbda=0.9"])
    assert "hydra" not in d and d["seed"] == 3 and d["loss"]["lmbda"] == 0.9
    assert d["env"]["query_failure_prob"] == 0.1 and d["logger"]["exp_name"] == "table1_ours_seed3"
    assert from_dict(d).loss.normalize_advantage is True
    pipe = compose_recipe(recipes, "config_pipe", ["env.render=cache"])
    assert pipe["env"]["name"] == "pipe" and pipe["env"]["render"] == "cache"
    with pytest.raises((ConfigCompositionException, ConfigAttributeError, ConfigKeyError)):
        compose_recipe(recipes, "config_grid", ["loss.no_such_key=1"])
