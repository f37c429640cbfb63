"""scripts/habit_vs_objective.py: per-task choices set against the per-task objective's reading-blind preference."""

import json
import math

import pytest
from _scripts import load_script

FORMULAS = ["F a", "F b", "F c", "F d"]


def _objective(prefs, map_seed=3):
    """Rows whose through - switch at 0.99 is ``prefs[k]`` (at 1.0: 0 on every task)."""
    rows = [{"task": k, "formula": FORMULAS[k], "through@0.99": 0.9 + p, "switch@0.99": 0.9,
             "through@1.0": 1.0, "switch@1.0": 1.0} for k, p in enumerate(prefs)]
    return {"n": len(prefs), "map_seed": map_seed, "gammas": [0.99, 1.0], "clock": "per_decision", "rows": rows}


def _per_task(shares, **extra):
    """``shares[k] = (beginner_switched, expert_switched)``; ``None``: task k's ab cell was never read."""
    tasks = []
    for k, s in enumerate(shares):
        b, e = (math.nan, math.nan) if s is None else s
        tasks.append({"task": k, "formula": FORMULAS[k], "beginner_switched": b, "expert_switched": e,
                      "gap": b - e})
    return {"task_sampler": f"grid_subset_{len(shares)}", "checkpoint_frames": 1000, "tasks": tasks, **extra}


def test_the_summary_by_hand():
    script = load_script("habit_vs_objective")
    # task 3 unread; tasks 0-2: the more going through is worth, the less the agent switches, whatever the reading
    objective = _objective([0.0, 0.05, 0.10, 0.2])
    per_task = _per_task([(1.0, 0.97), (0.5, 0.5), (0.0, 0.03), None], map_seed=3)
    r = script.compare(objective, per_task, 0.99, "f.json")
    assert r["tasks_read"] == 3 and r["map_seed"] == 3 and r["checkpoint_frames"] == 1000
    assert r["ignores_reading"] == 3 and r["mean_gap"] == pytest.approx((0.03 + 0.0 - 0.03) / 3)
    assert r["always_through"] == [2] and r["always_round"] == [0]
    assert r["corr"]["beginner_switched"] == pytest.approx(-1.0)  # 1 - 10 x, exactly linear
    assert r["corr"]["expert_switched"] == pytest.approx(-1.0)  # 0.97 - 9.4 x
    # a reading-driven agent: gap 1 on every task, whatever the preference (so no correlation either)
    driven = script.compare(objective, _per_task([(1.0, 0.0)] * 4), 0.99)
    assert driven["tasks_read"] == 4 and driven["ignores_reading"] == 0 and driven["mean_gap"] == 1.0
    assert driven["always_through"] == driven["always_round"] == []
    assert all(math.isnan(c) for c in driven["corr"].values())
    # at gamma 1 every task's preference is 0: no correlation can be computed
    assert math.isnan(script.compare(objective, per_task, 1.0)["corr"]["gap"])
    # a gap below -0.1 does not follow the reading either
    assert script.compare(objective, _per_task([(0.2, 0.8), (1.0, 0.0), (1.0, 0.0), None]), 0.99)[
        "ignores_reading"] == 1


def test_the_one_discount_file_of_before_is_read():
    script = load_script("habit_vs_objective")
    old = {"n": 2, "map_seed": 4, "discount": [0.99, "per_decision"],
           "rows": [{"task": 0, "formula": "F a", "through": 0.8, "switch": 0.9},
                    {"task": 1, "formula": "F b", "through": 0.9, "switch": 0.7}]}
    assert script.objective_preference(old, 0.99) == pytest.approx({0: -0.1, 1: 0.2})
    with pytest.raises(ValueError, match="at discount"):
        script.objective_preference(old, 0.995)


def test_files_that_do_not_match_are_refused():
    script = load_script("habit_vs_objective")
    objective = _objective([0.0, 0.1])
    with pytest.raises(ValueError, match="gammas \\[0.99, 1.0\\], not 0.995: pass one of them"):
        script.compare(objective, _per_task([(1, 0), (1, 0)]), 0.995)
    with pytest.raises(ValueError, match="on 'grid_subset_3', the objective on grid_subset_2"):
        script.compare(objective, _per_task([(1, 0)] * 3), 0.99)
    other = _per_task([(1, 0), (1, 0)])
    other["tasks"][1]["formula"] = "F z"
    with pytest.raises(ValueError, match="task 1 is 'F z', the objective's is 'F b'"):
        script.compare(objective, other, 0.99)
    with pytest.raises(ValueError, match="map of seed 4, the objective on that of seed 3"):
        script.compare(objective, _per_task([(1, 0), (1, 0)], map_seed=4), 0.99)


def test_command_line(tmp_path, capsys):
    script = load_script("habit_vs_objective")
    obj, pt = tmp_path / "obj.json", tmp_path / "pt.json"
    obj.write_text(json.dumps(_objective([0.0, 0.05, 0.10, 0.2])))
    pt.write_text(json.dumps(_per_task([(1.0, 0.97), (0.5, 0.5), (0.0, 0.03), None])))
    assert script.main(["--objective", str(obj), "--json", str(pt)]) == 0
    captured = capsys.readouterr()
    row = json.loads(captured.out)
    assert row["per_task"] == str(pt) and row["always_round"] == [0]
    assert "does not record its map; taken to be the objective's (seed 3)" in captured.err
    assert script.main(["--objective", str(obj), str(pt)]) == 0
    table = capsys.readouterr().out.splitlines()
    assert table[-1].startswith("| pt.json | 1000 | 3 | 3 | +0.00 | [2] | [0] | -1.00 | -1.00 |")
    assert script.main(["--objective", str(pt), str(pt)]) == 2
    assert "missing: pass a file of scripts/objective_per_task.py as --objective" in capsys.readouterr().err
    assert script.main(["--objective", str(tmp_path / "none.json"), str(pt)]) == 2
    assert "No such file" in capsys.readouterr().err
