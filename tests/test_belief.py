"""Tests of the belief over possible LTLs (laqbl_rl.belief): paper Section IV.A Eq. 2 and its worked
examples ("Example of updating the belief", "Example of reward calculation"), the truth progression,
the reward with the r~ bonus (Section V.B.1), termination, the K cap, the most-likely variant and
persistence."""

import math
import random

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from laqbl_rl.belief import EMPTY, Belief, EpisodeBelief, annealed_bonus
from laqbl_rl.ltl import FALSE, TRUE, parse
from laqbl_rl.ltl.samplers import GridTaskSampler, Task

PHI = "F (a & F b) | F (c & F d)"
PHI_A = "F b | F (c & F d)"  # prog(sigma^a, phi), as printed in the paper
PHI_C = "F (a & F b) | F d"  # prog(sigma^c, phi)
GRID_PROPS = tuple("abcdefghijkl")


def s(*props):
    return frozenset(props)


def ev(*pairs):
    """Evidence [(sigma^p, O(p))] from (name or None for null, O) pairs."""
    return [(EMPTY if p is None else s(p), o) for p, o in pairs]


def formula_weights(belief):
    return {f: w for f, w in belief.formulas().items()}


# -- the paper's worked example (Section IV.A) -----------------------------------------------------
def test_paper_example_belief_update():
    b = Belief(parse(PHI))
    assert b.update(ev(("a", 0.8), ("c", 0.2)))
    got = formula_weights(b)
    assert set(got) == {parse(PHI_A), parse(PHI_C)}  # identity: formulas are hash-consed
    assert got[parse(PHI_A)] == pytest.approx(0.8)
    assert got[parse(PHI_C)] == pytest.approx(0.2)
    assert b.most_likely() is parse(PHI_A)
    assert not b.decided


def _example_episode(uncertain: str) -> EpisodeBelief:
    """The paper's example after the first step, with psi_truth = phi_a (L(s_t+1) = a)."""
    ep = EpisodeBelief(Task(parse(PHI), parse(uncertain)), bonus=0.4)
    out = ep.step(ev(("a", 0.8), ("c", 0.2)), {"a"})
    assert not out.terminated and out.reward == 0.0 and out.changed
    assert ep.truth is parse(PHI_A)
    assert set(ep.belief.formulas()) == {parse(PHI_A), parse(PHI_C)}
    return ep


@pytest.mark.parametrize(
    "uncertain, reward, truth_u",
    [
        ("F (c & F d)", 1.0, False),  # the truth completes the other disjunct: no bonus
        ("false", 1.0, False),  # no uncertain disjunct at all
        ("F (a & F b)", 1.4, True),  # the truth completes the uncertain disjunct: r~ = 0.4
    ],
)
def test_paper_reward_example_b_detected(uncertain, reward, truth_u):
    ep = _example_episode(uncertain)
    out = ep.step(ev(("b", 1.0)), {"b"})
    assert out.terminated
    assert out.success
    assert ep.truth is TRUE
    assert out.reward == pytest.approx(reward)
    assert out.truth_uncertain is truth_u
    assert out.completed_uncertain is truth_u  # the branch that became true is the truth's branch


def test_paper_reward_example_d_detected():
    ep = _example_episode("F (a & F b)")
    out = ep.step(ev(("d", 1.0)), {"d"})
    # only prog(sigma^d, phi_c) = true; the truth phi_a is not
    assert out.terminated
    assert out.reward == 0.0
    assert not out.success and not out.truth_uncertain
    assert ep.truth is parse(PHI_A)
    assert TRUE in ep.belief.formulas()
    assert ep.belief.formulas()[TRUE] == pytest.approx(0.2)


# -- Eq. 2 mechanics ---------------------------------------------------------------------------------
def test_merging_of_identical_progressions():
    # a and b both progress "F a | F b" to true; c leaves it unchanged
    b = Belief(parse("F (a | b) & F c"))
    b.update(ev(("a", 0.3), ("b", 0.5), ("c", 0.2)))
    got = formula_weights(b)
    assert len(b) == 2 and len(got) == 2
    assert got[parse("F c")] == pytest.approx(0.8)  # a and b merged: 0.3 + 0.5
    assert got[parse("F (a | b)")] == pytest.approx(0.2)


def test_merging_with_null():
    # d is irrelevant to phi: progressing by {d} equals progressing by the empty set
    b = Belief(parse(PHI))
    b.update(ev(("a", 0.5), ("e", 0.3), (None, 0.2)))
    got = formula_weights(b)
    assert got == pytest.approx({parse(PHI_A): 0.5, parse(PHI): 0.5})


def test_null_only_evidence_leaves_weights_unchanged():
    b = Belief(parse(PHI))
    b.update(ev(("a", 0.7), ("c", 0.3)))
    before = dict(b.weights)
    assert not b.update(ev((None, 1.0)))
    assert b.weights == before
    # also through an episode: the belief and an untouched truth stay put
    ep = EpisodeBelief(Task(parse(PHI), FALSE))
    ep.step(ev(("a", 0.6), ("c", 0.4)), {"c"})
    before = dict(ep.belief.weights)
    out = ep.step(ev((None, 1.0)), ())
    assert not out.changed and not out.terminated
    assert ep.belief.weights == before
    assert ep.truth is parse(PHI_C)


def test_null_only_evidence_still_progresses_next():
    # null evidence is progression by the empty set, which does change X formulas
    b = Belief(parse("X (F a)"))
    assert b.update(ev((None, 1.0)))
    assert formula_weights(b) == {parse("F a"): 1.0}


def test_evidence_without_positive_mass_raises():
    b = Belief(parse(PHI))
    with pytest.raises(ValueError):
        b.update(ev(("a", 0.0), ("c", 0.0)))


def test_unnormalised_evidence_is_normalised():
    b = Belief(parse(PHI))
    b.update(ev(("a", 2.0), ("c", 6.0)))
    got = formula_weights(b)
    assert got[parse(PHI_A)] == pytest.approx(0.25)
    assert got[parse(PHI_C)] == pytest.approx(0.75)
    assert sum(b.weights.values()) == pytest.approx(1.0)


def test_belief_of_two_steps_is_the_product():
    b = Belief(parse(PHI))
    b.update(ev(("a", 0.8), ("c", 0.2)))
    b.update(ev(("b", 0.5), ("d", 0.5)))
    got = formula_weights(b)
    # phi_a --b--> true (0.4); phi_a --d--> phi_a (0.4); phi_c --b--> phi_c (0.1); phi_c --d--> true (0.1)
    assert got == pytest.approx({TRUE: 0.5, parse(PHI_A): 0.4, parse(PHI_C): 0.1})
    assert b.decided


# -- random evidence on the paper's grid tasks -------------------------------------------------------
@st.composite
def evidence_rows(draw, props=GRID_PROPS):
    """A small-support detector output: 1..3 distinct members of P' with positive probabilities."""
    support = draw(st.lists(st.sampled_from(props + (None,)), min_size=1, max_size=3, unique=True))
    raw = draw(st.lists(st.floats(0.01, 1.0), min_size=len(support), max_size=len(support)))
    total = sum(raw)
    return [(p, r / total) for p, r in zip(support, raw)]


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(task_seed=st.integers(0, 2**31), rows=st.lists(evidence_rows(), min_size=1, max_size=6),
       k=st.sampled_from([2, 3, 8]))
def test_belief_sums_to_one_on_grid_tasks(task_seed, rows, k):
    task = GridTaskSampler()(random.Random(task_seed))
    b = Belief(task.formula, task.uncertain, max_support=k)
    for row in rows:
        b.update(ev(*row))
        assert sum(b.weights.values()) == pytest.approx(1.0, abs=1e-9)
        assert all(w > 0.0 for w in b.weights.values())
        assert len(b) <= k
        assert sum(b.formulas().values()) == pytest.approx(1.0, abs=1e-9)
        assert 0.0 <= b.pruned_mass
        assert (b.pruned_branches == 0) == (b.pruned_mass == 0.0)


@st.composite
def true_traces(draw, props=GRID_PROPS):
    """Steps (truth, evidence): the true proposition (None = no event) always has O > 0."""
    steps = []
    for _ in range(draw(st.integers(1, 7))):
        truth = draw(st.sampled_from(props + (None,)))
        others = draw(st.lists(st.sampled_from(props + (None,)), max_size=2, unique=True))
        support = [truth] + [p for p in others if p != truth]
        raw = draw(st.lists(st.floats(0.01, 1.0), min_size=len(support), max_size=len(support)))
        total = sum(raw)
        steps.append((truth, [(p, r / total) for p, r in zip(support, raw)]))
    return steps


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(task_seed=st.integers(0, 2**31), trace=true_traces())
def test_truth_is_in_the_support(task_seed, trace):
    task = GridTaskSampler()(random.Random(task_seed))
    ep = EpisodeBelief(task, max_support=10**6)
    for truth, row in trace:
        out = ep.step(ev(*row), () if truth is None else {truth})
        assert ep.belief.pruned_branches == 0  # K is not hit
        assert (ep.truth, ep.truth_u) in ep.belief.weights  # the truth's branch, not only its formula
        assert ep.truth in ep.belief.formulas()
        if out.terminated:
            break


# -- K cap -------------------------------------------------------------------------------------------
def test_k_cap_drops_the_lightest_branch():
    # one update with three distinct results (a, c, null); the null branch (phi itself) is the lightest
    b = Belief(parse(PHI), max_support=2)
    b.update(ev(("a", 0.5), ("c", 0.3), (None, 0.2)))
    got = formula_weights(b)
    assert len(b) == 2
    assert set(got) == {parse(PHI_A), parse(PHI_C)}  # phi itself (the null branch, 0.2) is dropped
    assert got[parse(PHI_A)] == pytest.approx(0.5 / 0.8)
    assert got[parse(PHI_C)] == pytest.approx(0.3 / 0.8)
    assert sum(b.weights.values()) == pytest.approx(1.0)
    assert b.pruned_mass == pytest.approx(0.2)
    assert b.pruned_branches == 1
    # a second capped update accumulates
    b.update(ev(("b", 0.5), ("d", 0.25), (None, 0.25)))
    assert len(b) == 2
    assert b.pruned_branches > 1
    assert b.pruned_mass > 0.2


def test_k_cap_not_hit_keeps_everything():
    b = Belief(parse(PHI), max_support=3)
    b.update(ev(("a", 0.5), ("c", 0.3), (None, 0.2)))
    assert len(b) == 3 and b.pruned_mass == 0.0 and b.pruned_branches == 0


def test_max_support_must_be_positive():
    with pytest.raises(ValueError):
        Belief(parse(PHI), max_support=0)


# -- truth -------------------------------------------------------------------------------------------
def test_truth_progresses_by_truth_props_only():
    ep = EpisodeBelief(Task(parse(PHI), FALSE))
    # the detector says c, but the labeling function says a: the truth follows the labels
    ep.step(ev(("c", 0.9), ("a", 0.1)), {"a"})
    assert ep.truth is parse(PHI_A)
    # not queried: truth_props is empty even though the state has an event
    ep.step(ev((None, 1.0)), ())
    assert ep.truth is parse(PHI_A)
    ep.step(ev((None, 1.0)), frozenset())
    assert ep.truth is parse(PHI_A)
    out = ep.step(ev(("b", 1.0)), ["b"])  # any iterable of names
    assert ep.truth is TRUE and out.success


# -- termination on false ----------------------------------------------------------------------------
def test_terminates_when_a_branch_becomes_false():
    ep = EpisodeBelief(Task(parse("!c U a"), FALSE))
    out = ep.step(ev(("c", 1.0)), {"c"})
    assert out.terminated and ep.belief.decided
    assert ep.truth is FALSE
    assert out.reward == 0.0 and not out.success


def test_false_branch_terminates_with_reward_of_the_truth():
    # the detector is unsure between c (violation) and a (success); the truth is a
    ep = EpisodeBelief(Task(parse("!c U a"), FALSE))
    out = ep.step(ev(("c", 0.4), ("a", 0.6)), {"a"})
    assert out.terminated and out.success and out.reward == 1.0
    assert set(ep.belief.formulas()) == {TRUE, FALSE}
    # the truth is c: terminated with reward 0
    ep = EpisodeBelief(Task(parse("!c U a"), FALSE))
    out = ep.step(ev(("c", 0.4), ("a", 0.6)), {"c"})
    assert out.terminated and not out.success and out.reward == 0.0
    # a false branch with an undecided truth: terminated, reward 0
    ep = EpisodeBelief(Task(parse("!c U a"), FALSE))
    out = ep.step(ev(("c", 0.5), ("e", 0.5)), {"e"})
    assert out.terminated and not out.success and out.reward == 0.0
    assert ep.truth is parse("!c U a")


def test_no_termination_while_undecided():
    ep = EpisodeBelief(Task(parse("!c U a"), FALSE))
    out = ep.step(ev(("e", 0.5), (None, 0.5)), {"e"})
    assert not out.terminated and out.reward == 0.0 and not out.success


# -- bonus --------------------------------------------------------------------------------------------
GRID_LIKE = "F (a & F c) | F (b & F d) | F (e & F f)"
GRID_LIKE_U = "F (a & F c) | F (b & F d)"


@pytest.mark.parametrize(
    "trace, reward, truth_u",
    [
        (["a", "c"], 1.4, True),  # completes the uncertain disjunct F(a & F c)
        (["b", "d"], 1.4, True),  # the other member of the uncertain disjunct
        (["e", "f"], 1.0, False),  # completes the third disjunct
    ],
)
def test_bonus(trace, reward, truth_u):
    ep = EpisodeBelief(Task(parse(GRID_LIKE), parse(GRID_LIKE_U)), bonus=0.4)
    out = None
    for p in trace:
        out = ep.step(ev((p, 1.0)), {p})
    assert out.terminated and out.success
    assert out.reward == pytest.approx(reward)
    assert out.truth_uncertain is truth_u
    assert out.completed_uncertain is truth_u


def test_bonus_amount_is_configurable():
    ep = EpisodeBelief(Task(parse(GRID_LIKE), parse(GRID_LIKE_U)), bonus=0.25)
    ep.step(ev(("a", 1.0)), {"a"})
    out = ep.step(ev(("c", 1.0)), {"c"})
    assert out.reward == pytest.approx(1.25)


@pytest.mark.parametrize("frames, expected", [(0, 0.8), (25, 0.7), (50, 0.6), (100, 0.4), (1000, 0.4), (-5, 0.8)])
def test_annealed_bonus_goes_linearly_from_start_to_the_bonus(frames, expected):
    assert annealed_bonus(frames, 0.4, start=0.8, anneal_frames=100) == pytest.approx(expected)


def test_annealed_bonus_without_a_schedule_is_the_bonus():
    assert annealed_bonus(0, 0.4) == annealed_bonus(10**9, 0.4) == 0.4
    assert annealed_bonus(0, 0.4, start=0.8, anneal_frames=0) == 0.4


def test_completed_uncertain_without_truth():
    # the belief completes the uncertain disjunct through a wrong detection: no reward, no bonus
    ep = EpisodeBelief(Task(parse(GRID_LIKE), parse(GRID_LIKE_U)), bonus=0.4)
    ep.step(ev(("a", 0.5), ("b", 0.5)), {"a"})
    out = ep.step(ev(("d", 1.0)), {"d"})
    assert out.terminated and not out.success and out.reward == 0.0
    assert out.completed_uncertain and not out.truth_uncertain


# -- most likely (LTL2Action baseline) ----------------------------------------------------------------
def test_most_likely_keeps_one_branch():
    ep = EpisodeBelief(Task(parse(PHI), FALSE), most_likely=True)
    rng = random.Random(0)
    ep.step(ev(("a", 0.8), ("c", 0.2)), {"c"}, rng)
    assert len(ep.belief) == 1
    assert ep.belief.formulas() == {parse(PHI_A): 1.0}
    assert ep.truth is parse(PHI_C)  # the truth still follows the labels
    ep.step(ev(("b", 0.3), ("d", 0.7)), {"d"}, rng)
    assert len(ep.belief) == 1
    assert ep.belief.formulas() == {parse(PHI_A): 1.0}  # d does not progress phi_a


def test_most_likely_ties_broken_by_rng():
    rng = random.Random(1234)
    seen = set()
    for _ in range(200):
        b = Belief(parse(PHI), max_support=1)
        b.update_most_likely(ev(("a", 0.5), ("c", 0.5)), rng)
        assert len(b) == 1
        seen.add(b.most_likely())
    assert seen == {parse(PHI_A), parse(PHI_C)}
    # the draw is reproducible from the seed
    def draws(seed):
        r = random.Random(seed)
        out = []
        for _ in range(30):
            b = Belief(parse(PHI), max_support=1)
            b.update_most_likely(ev(("a", 0.5), ("c", 0.5)), r)
            out.append(b.most_likely())
        return out

    assert draws(7) == draws(7)


def test_most_likely_without_tie_is_deterministic():
    for seed in range(20):
        b = Belief(parse(PHI), max_support=1)
        b.update_most_likely(ev(("a", 0.45), ("c", 0.55)), random.Random(seed))
        assert b.most_likely() is parse(PHI_C)


# -- persistence -------------------------------------------------------------------------------------
def _busy_episode():
    ep = EpisodeBelief(Task(parse(GRID_LIKE), parse(GRID_LIKE_U)), bonus=0.3, max_support=3)
    ep.step(ev(("a", 0.5), ("b", 0.3), ("e", 0.15), (None, 0.05)), {"b"})
    ep.step(ev(("c", 0.6), ("d", 0.4)), ())
    return ep


def test_belief_state_round_trip():
    b = _busy_episode().belief
    assert b.pruned_branches > 0  # the round trip covers the pruning bookkeeping
    b2 = Belief.from_state(b.to_state())
    assert b2.weights == b.weights  # same branches (by identity) and the same floats
    assert b2.branches() == b.branches()
    assert b2.max_support == b.max_support
    assert b2.pruned_mass == b.pruned_mass
    assert b2.pruned_branches == b.pruned_branches


def test_episode_state_round_trip():
    ep = _busy_episode()
    ep2 = EpisodeBelief.from_state(ep.to_state())
    assert ep2.belief.weights == ep.belief.weights
    assert ep2.truth is ep.truth and ep2.truth_u is ep.truth_u
    assert ep2.task == ep.task
    assert ep2.bonus == ep.bonus and ep2.most_likely == ep.most_likely
    assert ep2.belief.pruned_mass == ep.belief.pruned_mass
    assert ep2.belief.max_support == ep.belief.max_support
    # and both continue identically
    for row, truth in [(ev(("c", 1.0)), {"c"}), (ev(("d", 1.0)), {"d"})]:
        o1, o2 = ep.step(row, truth), ep2.step(row, truth)
        assert o1 == o2
        assert ep.belief.weights == ep2.belief.weights


def test_state_is_plain_data():
    import json

    state = _busy_episode().to_state()
    again = json.loads(json.dumps(state))
    ep = EpisodeBelief.from_state(again)
    assert math.isclose(sum(ep.belief.weights.values()), 1.0)


def test_episode_step_rejects_a_bare_string_of_truths():
    from laqbl_rl.belief import EMPTY, EpisodeBelief
    from laqbl_rl.ltl import parse
    from laqbl_rl.ltl.samplers import Task

    ep = EpisodeBelief(Task(parse("F a | F b")))
    with pytest.raises(TypeError, match="set of proposition names"):
        ep.step([(EMPTY, 1.0)], "ab")


# -- the light-branch reading (env.light_query_veto, beyond the paper) ---------------------------------------
_VETO_TASK = parse("F (a & F g) | F (b & F (c & F i)) | F (f & F j)")


def _after_reading(favoured: str, other: str, w: float) -> Belief:
    b = Belief(_VETO_TASK)
    b.update([(frozenset({favoured}), w), (frozenset({other}), 1.0 - w)])
    return b


@pytest.mark.parametrize(("sigma", "favoured", "expected"), [
    ({"g"}, "b", True),  # b favoured: g completes the light branch (F g) alone
    ({"c"}, "b", False),  # the favoured branch's own step completes nothing
    ({"f"}, "b", False),  # the other disjunct's first step: nothing completes
    ({"g"}, "a", False),  # a favoured: g completes the heavy branch itself
    (set(), "b", False),  # the null proposition reports nothing
])
def test_completes_light_branch_only_after_an_expert_reading(sigma, favoured, expected):
    other = "a" if favoured == "b" else "b"
    assert _after_reading(favoured, other, 0.95).completes_light_branch_only(frozenset(sigma), 0.5) is expected


def test_completes_light_branch_only_spares_even_beliefs_single_branches_and_the_shared_goal():
    assert _after_reading("b", "a", 0.5).completes_light_branch_only(frozenset({"g"}), 0.5) is False  # 0.5 is not < 0.5
    assert _after_reading("b", "a", 0.95).completes_light_branch_only(frozenset({"g"}), 0.04) is False  # 0.05 >= 0.04
    assert Belief(_VETO_TASK).completes_light_branch_only(frozenset({"g"}), 0.5) is False  # one branch
    b = _after_reading("b", "a", 0.95)
    b.update([(frozenset({"f"}), 1.0)])  # both branches keep F j, so j completes the heavy one too
    assert b.completes_light_branch_only(frozenset({"j"}), 0.5) is False
