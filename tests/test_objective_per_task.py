"""scripts/objective_per_task.py: the scripted policies' discounted values on each task of a subset alone."""

import json

import pytest
from _scripts import load_script

from laqbl_rl.ltl.samplers import make_sampler
from laqbl_rl.objective import objective_table
from laqbl_rl.policies.scripted import SCRIPTED_POLICIES


def test_each_row_is_the_objective_of_that_task_alone_on_the_map(tmp_path, capsys):
    script = load_script("objective_per_task")
    out = tmp_path / "objective.json"
    assert script.main(["--subset", "2", "--map-seed", "5", "--episodes", "6", "--gammas", "0.9", "1.0",
                        "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["objective.json"]  # no temp file left
    assert {k: result[k] for k in ("n", "map_seed", "episodes", "seed", "gammas", "clock", "p_expert")} == {
        "n": 2, "map_seed": 5, "episodes": 6, "seed": 10000, "gammas": [0.9, 1.0], "clock": "per_decision",
        "p_expert": 0.5}
    tasks = make_sampler("grid_subset_2").tasks
    assert [r["task"] for r in result["rows"]] == [0, 1]
    printed = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert printed == result["rows"]  # each row printed as it was done
    for k, row in enumerate(result["rows"]):
        assert row["formula"] == str(tasks[k].formula)
        alone = objective_table(((0.9, "per_decision"),), 6, seed=10000, policies=("through", "switch"),
                                p_expert=0.5, query_failure_prob=0.0, task_sampler=f"grid_subset_2@{k}", map_seed=5)
        for policy in ("through", "switch"):
            assert row[f"{policy}@0.9"] == pytest.approx(alone[policy][(0.9, "per_decision")])
            assert row[f"{policy}_return"] == pytest.approx(alone[policy]["return"])
        for policy in SCRIPTED_POLICIES:  # gamma 1 discounts nothing; gamma 0.9 discounts the rewards after the start
            assert row[f"{policy}@1.0"] == pytest.approx(row[f"{policy}_return"])
            assert row[f"{policy}@0.9"] < row[f"{policy}@1.0"]


def test_bad_arguments_are_refused_before_any_episode(tmp_path, capsys):
    script = load_script("objective_per_task")
    with pytest.raises(SystemExit) as e:
        script.main(["--subset", "2", "--map-seed", "0", "--gammas", "1.5"])
    assert e.value.code == 2 and "--gammas are discounts in (0, 1]" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        script.main(["--subset", "0", "--map-seed", "0"])
    assert "--subset and --episodes must be >= 1" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        script.main(["--subset", "2", "--map-seed", "0", "--clock", "per_hour"])
    assert "invalid choice" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        script.main(["--subset", "2", "--map-seed", "0", "--tasks", "2"])
    assert "--tasks are indices 0..1 of grid_subset_2, got [2]" in capsys.readouterr().err


def test_only_the_tasks_asked_for(capsys):
    script = load_script("objective_per_task")
    assert script.main(["--subset", "3", "--map-seed", "5", "--episodes", "2", "--tasks", "2", "0"]) == 0
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    tasks = make_sampler("grid_subset_3").tasks
    assert [(r["task"], r["formula"]) for r in rows] == [(2, str(tasks[2].formula)), (0, str(tasks[0].formula))]
