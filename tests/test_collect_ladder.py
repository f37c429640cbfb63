"""scripts/collect_ladder.py: the ladder's runs, per lever and by map; a run with env.map_seed counts on that
map, several seeds on one map show as one letter each."""

import json

from _scripts import load_script

collect = load_script("collect_ladder")


def _run(root, tag, seed, map_seed, rct, reactivity, collector=None):
    run = root / f"ladder_{tag}" / f"ladder1_ours_seed{seed}"
    run.mkdir(parents=True)
    cfg = {"env": {"map_seed": map_seed}, "loss": {}, "optim": {}}
    if collector is not None:
        cfg["collector"] = collector
    (run / "config.json").write_text(json.dumps(cfg))
    ev = {"return_mean": 1.0, "reactivity_accuracy": rct, "reactivity": reactivity, "checkpoint_frames": 450000}
    (run.parent / f"{run.name}.eval.json").write_text(json.dumps(ev))


def test_runs_are_grouped_by_their_training_map(tmp_path, capsys):
    _run(tmp_path, "lever", 2, None, 0.50, 0.95)  # its own seed's map: through
    _run(tmp_path, "lever", 20, 2, 0.93, 0.50)  # map 2 by env.map_seed: reactive
    _run(tmp_path, "lever", 21, 2, 0.50, 0.05)  # map 2: avoid
    _run(tmp_path, "lever", 3, None, 0.60, 0.50, {"guided_approach_prob": 1.0, "guided_switch_route": "clear"})
    out = tmp_path / "rows.jsonl"
    assert collect.main(["--runs", str(tmp_path), "--out", str(out)]) == 0
    rows = {r["seed"]: r for r in map(json.loads, out.read_text().splitlines())}
    assert {s: (r["map"], r["behaviour"]) for s, r in rows.items()} == {
        2: (2, "through"), 3: (3, "mixed"), 20: (2, "reactive"), 21: (2, "avoid")}
    # map 3: mixed, with guided approaches on the clear route; the guided settings a config lacks are None
    assert (rows[3]["guided_approach_prob"], rows[3]["guided_switch_route"], rows[3]["guided_switch_after"]) == (
        1.0, "clear", None)
    assert rows[2]["guided_approach_prob"] is None
    table = capsys.readouterr().out
    assert "| 1 | lever | ours | 2, 3, 20, 21 | 1 / 1 / 1 / 1 |" in table
    assert "| rung | lever | method | map 2 | map 3 |" in table
    assert "| 1 | lever | ours | TRA | M |" in table


def test_an_evaluation_without_its_config_counts_on_the_map_it_recorded(tmp_path):
    # a copy of a run's evaluation alone (no config.json beside it): the evaluation's map_seed is the map
    tagdir = tmp_path / "ladder_lever"
    tagdir.mkdir()
    ev = {"return_mean": 1.1, "reactivity_accuracy": 0.9, "reactivity": 0.5, "map_seed": 8}
    (tagdir / "ladder1_ours_seed108.eval.json").write_text(json.dumps(ev))
    (tagdir / "ladder1_ours_seed5.eval.json").write_text(json.dumps({**ev, "map_seed": None}))
    out = tmp_path / "rows.jsonl"
    assert collect.main(["--runs", str(tmp_path), "--out", str(out)]) == 0
    rows = {r["seed"]: r["map"] for r in map(json.loads, out.read_text().splitlines())}
    assert rows == {108: 8, 5: 5}
