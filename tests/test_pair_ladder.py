"""scripts/pair_ladder.py: two levers' ladder runs paired by (map, seed // 100), with hand-computed tests."""

import json

import pytest
from _scripts import load_script

pair = load_script("pair_ladder")


def test_fisher_exact_matches_hand_computed_tables():
    # 3 of 3 against 0 of 3: the observed table and its mirror are the two least likely of the four with
    # margins (3, 3), each 1 / C(6, 3) = 1/20, so p = 2/20
    assert pair.fisher_exact(3, 3, 0, 3) == pytest.approx(0.1)
    # 24 of 38 against 11 of 38: the figure of docs/reactivity_log.md, "More seeds per map"
    assert pair.fisher_exact(24, 38, 11, 38) == pytest.approx(0.0054, abs=5e-5)
    assert pair.fisher_exact(2, 4, 2, 4) == pytest.approx(1.0)


def test_sign_test_matches_hand_computed_values():
    assert pair.sign_test(14, 1) == pytest.approx(2 * (1 + 15) / 2 ** 15)
    assert pair.sign_test(6, 1) == pytest.approx(2 * (1 + 7) / 2 ** 7)  # 0.125
    assert pair.sign_test(2, 2) == 1.0 and pair.sign_test(0, 0) == 1.0


def _rows(path, lever, runs):
    with path.open("a") as f:
        for seed, map_, behaviour in runs:
            f.write(json.dumps({"lever": lever, "seed": seed, "map": map_, "behaviour": behaviour,
                                "return_mean": 1.0 + 0.1 * (behaviour == "reactive"),
                                "reactivity_accuracy": 0.95 if behaviour == "reactive" else 0.5}) + "\n")


def test_runs_pair_by_map_and_replicate_and_the_counts_follow(tmp_path, capsys):
    f = tmp_path / "rows.jsonl"
    # lever "new": maps 0, 1 in replicate 0 (seeds 0, 1) and 1 (seeds 100, 101), map 2 only in replicate 0
    _rows(f, "new", [(0, 0, "reactive"), (1, 1, "reactive"), (100, 0, "avoid"), (101, 1, "reactive"),
                     (2, 2, "reactive")])
    # lever "old": the same keys but map 2; seed 100 is on map 0 as in new
    _rows(f, "old", [(0, 0, "through"), (1, 1, "reactive"), (100, 0, "reactive"), (101, 1, "avoid")])
    (_, a), (_, b) = pair.load_side(f"new={f}:new"), pair.load_side(f"old={f}:old")
    result = pair.compare(a, b)
    assert result["keys"] == [(0, 0), (1, 0), (0, 1), (1, 1)]  # map 2 has no partner
    assert (result["reactive_a"], result["reactive_b"], result["gained"], result["lost"]) == (3, 2, 2, 1)
    assert result["sign_p"] == pytest.approx(1.0)
    assert pair.main([f"new={f}:new", f"old={f}:old"]) == 0
    out = capsys.readouterr().out
    assert "replicate 0 (seeds 0 + map): 2 pairs, maps [0, 1]" in out
    assert "  new RR\n  old TR\n" in out and "  new AR\n  old RA\n" in out
    assert "paired: 2 gained, 1 lost" in out


def test_bad_input_is_refused_at_the_door(tmp_path):
    f = tmp_path / "rows.jsonl"
    _rows(f, "new", [(0, 0, "reactive"), (5, 0, "avoid")])  # two seeds of replicate 0 on map 0
    with pytest.raises(SystemExit, match="two runs on map 0 in replicate 0"):
        pair.load_side(f"new={f}")
    with pytest.raises(SystemExit, match="with lever 'other'"):
        pair.load_side(f"x={f}:other")
    with pytest.raises(SystemExit, match="no result file"):
        pair.load_side(f"x={tmp_path / 'missing.jsonl'}")
    with pytest.raises(SystemExit, match="LABEL=FILE"):
        pair.load_side(str(f))
