"""scripts/light_branch_goal.py: after an ab reading, which of the two branches it splits the task into
does the agent complete first, walking the cells it moves onto (docs/reactivity_log.md, "Neither method
reads the reading")."""

from pathlib import Path

import pytest
from _scripts import load_script

from laqbl_rl.ltl import parse

TASK = parse("F (a & F g) | F (b & F (c & F i)) | F (f & F j)")
CHECKPOINT = Path(__file__).resolve().parents[1] / "docs" / "checkpoints" / "fig3b_ours_seed0.pt"


def _script():
    return load_script("light_branch_goal")


def _walk(pair, cells):
    """The outcome of walking ``pair`` over ``cells`` (sets of propositions), or None if none came true."""
    s = _script()
    for cell in cells:
        outcome, pair = s.advance(pair, frozenset(cell))
        if outcome is not None:
            return outcome
    return None


def test_split_progresses_by_the_favoured_and_by_the_other_proposition():
    heavy, light = _script().split(TASK, "b", "a")
    assert heavy == parse("F (a & F g) | F (c & F i) | F (f & F j)")
    assert light == parse("F g | F (b & F (c & F i)) | F (f & F j)")


@pytest.mark.parametrize(("cells", "expected"), [
    ([{"g"}], "light_first"),  # the light branch's goal: its F g is done, the heavy one still needs a first
    ([{"c"}, {"e"}, {"i"}], "heavy_first"),  # the favoured branch's c, then i
    ([{"f"}, {"j"}], "both"),  # the other disjunct, which both branches keep: the switch
    ([{"c"}, {"h"}], None),  # nothing came true yet
    ([{"i"}, {"c"}], None),  # order matters: i before c completes nothing
])
def test_advance_names_the_branch_that_came_true_first(cells, expected):
    pair = _script().split(TASK, "b", "a")
    assert _walk(pair, cells) == expected


def test_advance_keeps_walking_until_an_outcome():
    s = _script()
    pair = s.split(TASK, "b", "a")
    outcome, nxt = s.advance(pair, frozenset({"c"}))
    assert outcome is None
    assert nxt == (parse("F (a & F g) | F i | F (f & F j)"), parse("F g | F (b & F (c & F i)) | F (f & F j)"))
    outcome, nxt = s.advance(nxt, frozenset({"i"}))
    assert (outcome, nxt) == ("heavy_first", None)


def test_count_on_a_checkpoint_adds_up():
    out = _script().count(str(CHECKPOINT), episodes=8, seed=10000, num_envs=4, p_expert=1.0)
    outcomes = [out[k] for k in ("heavy_first", "light_first", "both", "neither")]
    assert out["episodes"] == 8
    assert sum(outcomes) == out["with_ab_reading"] <= 8
    assert out["with_ab_reading"] > 0  # the checkpoint queries the ab cell in most Expert episodes
    went = out["heavy_first"] + out["light_first"]
    if went:
        assert out["light_share_of_through"] == pytest.approx(out["light_first"] / went)
