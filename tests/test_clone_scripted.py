"""scripts/clone_scripted.py: DAgger cloning of a scripted policy into the run's models (docs/reactivity_log.md,
"Can the models represent the reactive policy?")."""

import json
import math

import pytest
import torch
from _scripts import load_script

from laqbl_rl.evaluate import evaluate
from laqbl_rl.training.checkpoint import load_checkpoint, load_policy_for_eval


def _script():
    return load_script("clone_scripted")


ONE_TASK = ["+experiment=ladder_one_task", "seed=0", "threads=1"]


def test_cloning_the_reactive_policy_on_one_task(tmp_path):
    """On the Fig. 5 task the learners' disagreement with the scripted labels falls, beta follows its
    schedule, the log has one row per round, the critic heads are fitted once beta is 0, and the
    checkpoint is a laqbl_rl checkpoint that evaluation loads, with the composed config (the one-task
    sampler) and the cloned behaviour's name."""
    torch.manual_seed(0)
    out, log = tmp_path / "bc.pt", tmp_path / "bc.jsonl"
    _script().main([*ONE_TASK, "--rounds", "6", "--beta-rounds", "2", "--num-envs", "8", "--steps", "32",
                    "--grad-steps", "40", "--critic-steps", "10", "--save-every", "4",
                    "--out", str(out), "--log", str(log)])
    rows = [json.loads(line) for line in log.read_text().splitlines()]
    assert [r["round"] for r in rows] == list(range(6))
    assert [r["beta"] for r in rows] == [1.0, 0.5, 0.0, 0.0, 0.0, 0.0]
    first, last = rows[0], rows[-1]
    assert first["action/disagreement"] > 0.4  # untrained: about 3/4 of four moves disagree
    assert last["action/disagreement"] < 0.5 * first["action/disagreement"]
    assert last["query/disagreement"] < first["query/disagreement"]
    assert rows[-1]["action/buffer"] > rows[0]["action/buffer"]
    # the critic heads are fitted on the learners' own episodes only (beta 0)
    fitted = [("action/critic_loss" in r, "query/critic_loss" in r) for r in rows]
    assert fitted == [(False, False)] * 2 + [(True, True)] * 4
    assert all(math.isfinite(r["action/critic_loss"]) for r in rows[2:])
    state = load_checkpoint(out)
    assert state["cloned_from"] == "reactive" and state["rounds"] == 6
    assert state["config"]["env"]["task_sampler"] == "fig5"
    env, policy, info = load_policy_for_eval(out, "grid", 8, 123)
    assert info["method"] == "ours"
    summary = evaluate(env, policy, 16, seed=1)
    assert summary["episodes"] == 16


def test_cloning_refuses_bad_input(tmp_path):
    """An existing --out is never overwritten; another method or a bad count is refused at the door."""
    script = _script()
    out = tmp_path / "bc.pt"
    out.write_bytes(b"keep me")
    with pytest.raises(SystemExit, match="exists"):
        script.main([*ONE_TASK, "--out", str(out)])
    assert out.read_bytes() == b"keep me"
    with pytest.raises(SystemExit, match="method=ours"):
        script.main([*ONE_TASK, "method=ltl2action", "--out", str(tmp_path / "other.pt")])
    with pytest.raises(SystemExit, match="--rounds"):
        script.main([*ONE_TASK, "--rounds", "0", "--out", str(tmp_path / "other.pt")])
    assert not (tmp_path / "other.pt").exists()
