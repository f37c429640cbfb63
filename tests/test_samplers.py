"""Task samplers: the paper's grid task space (structure, constraints, size), fixed and LTL2Action samplers."""

import itertools
import random

import pytest

from laqbl_rl.ltl import FALSE, parse, progress_trace
from laqbl_rl.ltl.samplers import (
    SECTION_VA_TASKS,
    EventuallyTaskSampler,
    FixedTaskSampler,
    GridTaskSampler,
    UntilTaskSampler,
    make_sampler,
    parse_depth,
    sequence,
)
from laqbl_rl.policies.scripted import sequences


def _parts(task):
    unc = task.uncertain
    f = task.formula
    assert f.op == "or" and unc in f.args
    third = f.args[1] if f.args[0] is unc else f.args[0]
    (sa, sb), (sc,) = sequences(unc), sequences(third)
    return sa, sb, sc


def test_grid_task_structure_and_constraints():
    rng = random.Random(0)
    s = GridTaskSampler(depth="2-4")
    sides = set()
    for _ in range(500):
        t = s(rng)
        sa, sb, sc = _parts(t)
        sides.add(t.formula.args[0] is t.uncertain)
        assert sa[0] == "a" and sb[0] == "b" and "a" not in sc and "b" not in sc
        for seq in (sa, sb, sc):
            assert 2 <= len(seq) <= 4 and len(set(seq)) == len(seq)
        assert not set(sc) & (set(sa[1:]) | set(sb[1:]))  # the third disjunct is disjoint from the tails
        it = iter(sa[1:])
        assert not all(p in it for p in sb[1:])  # b's tail is no subsequence of a's tail
    assert sides == {True, False}  # the uncertain disjunction is placed left and right


def test_grid_task_every_trace_completes_exactly_its_branch():
    rng = random.Random(1)
    s = GridTaskSampler(depth=5)
    for _ in range(200):
        t = s(rng)
        sa, sb, sc = _parts(t)
        for seq, through in ((sa, True), (sb, True), (sc, False)):
            trace = [{p} for p in seq]
            assert progress_trace(t.formula, trace).op == "true"
            assert (progress_trace(t.uncertain, trace).op == "true") == through


def _enumerate(depths, others):
    """Brute force: every formula the sampler's rules allow."""
    out = set()

    def sub(x, y):  # x is a subsequence of y
        it = iter(y)
        return all(p in it for p in x)

    def seqs(pool, lengths):
        for n in lengths:
            yield from itertools.permutations(pool, n)
    for third in seqs(others, depths):
        rest = [p for p in others if p not in third]
        for ta in seqs(rest, [d - 1 for d in depths]):
            for tb in seqs(rest, [d - 1 for d in depths]):
                if sub(ta, tb) or sub(tb, ta):
                    continue
                unc = parse(f"{sequence(['a', *ta])} | {sequence(['b', *tb])}")
                c = sequence(list(third))
                out.add(parse(f"({unc}) | {c}"))
                out.add(parse(f"{c} | ({unc})"))
    return out


@pytest.mark.parametrize("depth, others", [("2-3", "cdefg"), ("2-2", "cdef"), ("3-3", "cdefgh")])
def test_count_matches_enumeration(depth, others):
    s = GridTaskSampler(depth=depth, others=tuple(others))
    lo, hi = parse_depth(depth)
    assert s.count() == len(_enumerate(range(lo, hi + 1), tuple(others)))


def test_paper_space_size():
    assert GridTaskSampler().count() == 348_324_480
    assert GridTaskSampler(depth=5).count() == 863_654_400


def test_bad_depths():
    with pytest.raises(ValueError, match="depth must be <= 5"):
        GridTaskSampler(depth=6)
    with pytest.raises(ValueError, match="depth >= 2"):
        GridTaskSampler(depth="1-3")
    with pytest.raises(ValueError, match="lo <= hi"):
        parse_depth("4-2")
    with pytest.raises(ValueError):
        parse_depth("deep")


def test_fixed_and_ltl2action_samplers():
    rng = random.Random(0)
    fixed = FixedTaskSampler()
    assert fixed.count() == len(SECTION_VA_TASKS)
    seen = {fixed(rng).formula for _ in range(200)}
    assert len(seen) == len(SECTION_VA_TASKS)
    assert all(any(s.op == "until" for s in f.subformulas()) for f in seen)
    until = make_sampler("Until_1_3_1_2")
    assert isinstance(until, UntilTaskSampler)
    for _ in range(50):
        f = until(rng).formula
        names = [s.name for s in f.subformulas() if s.op == "prop"]
        assert len(names) == len(set(names))  # all propositions distinct
        assert until(rng).uncertain is FALSE
    ev = make_sampler("Eventually_1_5_1_4")
    assert isinstance(ev, EventuallyTaskSampler)
    assert all(ev(rng).formula.op in ("eventually", "and") for _ in range(50))
    with pytest.raises(ValueError, match="unknown task sampler"):
        make_sampler("Nope_1_2")
