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
    parse_subset_spec,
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


# -- the largest formula a belief over a sampler's tasks holds (max_nodes is checked against it) ----------

def test_progression_can_make_a_formula_larger_than_the_task():
    from laqbl_rl.ltl import progress
    from laqbl_rl.ltl.samplers import max_progression_size

    phi = parse("!a U (b & (!c U d))")
    after_b = progress(phi, {"b"})
    assert after_b is parse("!c U d | !a U (b & (!c U d))") and (phi.size, after_b.size) == (9, 14)
    assert max_progression_size(phi) == 14
    assert max_progression_size(parse("F (a & F b) | F (c & F d)")) == parse("F (a & F b) | F (c & F d)").size


@pytest.mark.parametrize("depth, size", [("2-4", 35), ("5", 44), ("2-3", 26)])
def test_grid_max_formula_size_is_exact(depth, size):
    from laqbl_rl.ltl.samplers import max_progression_size

    sampler = GridTaskSampler(depth=depth)
    assert sampler.max_formula_size() == size
    rng = random.Random(0)
    tasks = [sampler(rng).formula for _ in range(300)]
    assert max(f.size for f in tasks) == size  # reached: all three sequences at the largest depth
    for f in tasks[:40]:  # progression never makes an eventually-sequence disjunction larger
        assert max_progression_size(f) == f.size


def test_until_max_formula_size_bounds_every_progression():
    from laqbl_rl.ltl.samplers import max_progression_size

    sampler = make_sampler("Until_1_3_1_2")
    assert sampler.max_formula_size() == 79  # two 3-level chains (14 nodes each) reach 39 nodes each
    rng = random.Random(0)
    reached = [max_progression_size(sampler(rng).formula) for _ in range(40)]
    assert max(reached) == 79 and all(r <= 79 for r in reached)
    assert UntilTaskSampler(tuple("abcdefgh"), 1, 2, 1, 1).max_formula_size() == 14


def test_eventually_max_formula_size_bounds_every_progression():
    from laqbl_rl.ltl.samplers import max_progression_size

    sampler = make_sampler("Eventually_1_3_1_2")
    bound = sampler.max_formula_size()
    assert bound == 5 * 3 * 2 - 1
    rng = random.Random(0)
    for _ in range(40):
        f = sampler(rng).formula
        assert f.size <= bound and max_progression_size(f) == f.size  # never grows
    assert make_sampler("Eventually_1_5_1_4").max_formula_size() == 99


def test_fixed_and_subset_max_formula_size_are_exact():
    from laqbl_rl.ltl.samplers import FIG5_TASK, TaskSubsetSampler, max_progression_size

    # the last Section V.A task has 15 nodes, its progressions up to 25: "F (a & (!k U l))" by a, then k, ...
    assert FixedTaskSampler().max_formula_size() == 25
    assert FixedTaskSampler((FIG5_TASK,)).max_formula_size() == parse(FIG5_TASK[0]).size == 17
    subset = TaskSubsetSampler(GridTaskSampler(), 8, seed=0)
    assert subset.max_formula_size() == max(max_progression_size(t.formula) for t in subset.tasks)
    assert subset.max_formula_size() <= GridTaskSampler().max_formula_size()



def test_subsets_nest_and_one_member_can_be_drawn_alone():
    sixteen, eight = make_sampler("grid_subset_16"), make_sampler("grid_subset_8")
    assert sixteen.tasks[:8] == eight.tasks  # the curriculum 8 -> 16 -> ... keeps the earlier tasks
    member = make_sampler("grid_subset_16@11")
    assert member.tasks == (sixteen.tasks[11],)
    rng = random.Random(5)
    assert all(member(rng) == sixteen.tasks[11] for _ in range(20))
    assert member.max_formula_size() <= sixteen.max_formula_size()
    assert parse_subset_spec("grid_subset_16@11") == (16, 11) and parse_subset_spec("grid_subset_16") == (16, None)
    assert parse_subset_spec("grid_subset_16@") is None and parse_subset_spec("fig5") is None


@pytest.mark.parametrize("spec, message", [
    ("grid_subset_16@16", "choose 0 .. 15"),
    ("grid_subset_16@", "unknown task sampler"),
    ("grid_subset_0@0", "n >= 1"),
])
def test_a_subset_member_outside_the_subset_is_refused(spec, message):
    with pytest.raises(ValueError, match=message):
        make_sampler(spec)

# -- FixedTaskSampler: (formula, uncertain disjunct) pairs, checked ---------------------------------------

@pytest.mark.parametrize("pair", [
    ("F (a & F c) | F (b & F d) | F e", "F (a & F c) | F (b & F d)"),  # a disjunction of top-level disjuncts
    ("F (a & F c) | F (b & F d) | F e", "F e"),  # one disjunct
    ("F (a & F c) | F (b & F d) | F e", "F (a & F c) | F e"),  # not adjacent: still disjuncts of the formula
    ("F (a & F d) | F (b & F c)", "F (a & F d) | F (b & F c)"),  # the whole formula (README's FrozenLake task)
    ("!a U c", "false"),  # none
    ("!a U c", "!a U c"),  # a formula that is no disjunction is its own only disjunct
])
def test_fixed_task_sampler_accepts_parts_of_the_formula(pair):
    task = FixedTaskSampler([pair]).tasks[0]
    assert task.formula is parse(pair[0]) and task.uncertain is parse(pair[1])


def test_fixed_task_sampler_accepts_the_shipped_tasks():
    from laqbl_rl.ltl.samplers import FIG5_TASK

    assert len(FixedTaskSampler(SECTION_VA_TASKS).tasks) == 6 and FixedTaskSampler((FIG5_TASK,)).count() == 1


@pytest.mark.parametrize("pair, stray", [
    (("F (a & F c) | F (b & F d) | F e", "F c"), "'F c'"),  # not a disjunct
    (("F (a & F c) | F (b & F d) | F e", "F (a & F c) | F f"), "'F f'"),
    (("F (a & F c) | F e", "a"), "'a'"),  # a subformula, but no disjunct
])
def test_fixed_task_sampler_rejects_an_uncertain_disjunct_outside_the_formula(pair, stray):
    with pytest.raises(ValueError) as e:
        FixedTaskSampler([("F a", "false"), pair])
    msg = str(e.value)
    assert "task 1's uncertain disjunct" in msg and "is not part of its formula" in msg
    assert f"not among its top-level disjuncts: {stray}" in msg
    assert "give 'false' (no uncertain disjunct), one of the formula's top-level disjuncts" in msg


@pytest.mark.parametrize("tasks", [["F a | F b"], [("F a",)], [("F a", "false", "F a")]])
def test_fixed_task_sampler_needs_pairs(tasks):
    with pytest.raises(ValueError, match=r"task 0 is .*each task is a \(formula, uncertain disjunct\) pair"):
        FixedTaskSampler(tasks)
