"""scripts/per_task_reactivity.py: a subset-trained checkpoint evaluated on each of its tasks alone."""

import json
import math

import pytest
from _scripts import load_script

from laqbl_rl.evaluate import evaluate
from laqbl_rl.ltl.samplers import make_sampler
from laqbl_rl.training import from_dict, train
from laqbl_rl.training.checkpoint import load_policy_for_eval


@pytest.fixture(scope="module")
def subset_checkpoint(tmp_path_factory):
    """2048 frames of ``ours`` on ``grid_subset_2``."""
    log_dir = tmp_path_factory.mktemp("subset")
    cfg = from_dict({"env": {"num_envs": 4, "task_sampler": "grid_subset_2"},
                     "collector": {"frames_per_batch": 1024, "total_frames": 2048},
                     "logger": {"progress_bar": False, "checkpoint_interval": 1, "log_dir": str(log_dir)}})
    train(cfg)
    return str(log_dir / cfg.run_name / "checkpoint.pt")


def test_each_row_is_the_evaluation_of_that_task_alone(subset_checkpoint, tmp_path):
    script = load_script("per_task_reactivity")
    out = tmp_path / "per_task.json"
    assert script.main(["--checkpoint", subset_checkpoint, "--episodes", "6", "--num-envs", "3",
                        "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    tasks = make_sampler("grid_subset_2").tasks
    assert result["task_sampler"] == "grid_subset_2" and [r["task"] for r in result["tasks"]] == [0, 1]
    assert result["checkpoint_frames"] == 2048 and result["checkpoint"] == subset_checkpoint
    assert result["map_seed"] == 0  # the run's seed (0, the default), its map
    for k, row in enumerate(result["tasks"]):
        assert row["formula"] == str(tasks[k].formula) and row["uncertain"] == str(tasks[k].uncertain)
        env, policy, _ = load_policy_for_eval(subset_checkpoint, None, 3, 10000, task_sampler=f"grid_subset_2@{k}",
                                              p_expert=0.5)
        alone = evaluate(env, policy, 6, seed=10000)
        assert row["return"] == pytest.approx(alone["return_mean"])
        assert row["success"] == pytest.approx(alone["success_rate"])
        for name in ("beginner_switched", "expert_switched"):
            key = name.replace("_", "/") + "_after_ab"
            assert row[name] == pytest.approx(alone[key], nan_ok=True)
        if math.isfinite(row["gap"]):
            assert row["gap"] == pytest.approx(row["beginner_switched"] - row["expert_switched"])


def test_a_checkpoint_not_trained_on_a_subset_needs_the_subset_named(subset_checkpoint, capsys):
    script = load_script("per_task_reactivity")
    assert script.main(["--checkpoint", subset_checkpoint, "--task-sampler", "fig5", "--episodes", "2"]) == 2
    err = capsys.readouterr().err
    assert "not a task subset: pass --task-sampler grid_subset_<n>" in err
    assert f"{subset_checkpoint} trained on" in err  # the run's own path, not the snapshot's
    assert script.main(["--checkpoint", subset_checkpoint, "--task-sampler", "grid_subset_2@1", "--episodes", "2"]) == 2
    assert "not a task subset" in capsys.readouterr().err  # one member already: nothing to split
    assert script.main(["--checkpoint", "no/such.pt", "--episodes", "2"]) == 2
    assert "no checkpoint at" in capsys.readouterr().err
