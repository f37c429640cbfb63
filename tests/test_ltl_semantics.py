"""Property-based tests (hypothesis) of LTL progression, simplification and implication against semantics.

The reference is an evaluator written here, independently of ``laqbl_rl.ltl.progression``: a formula is
evaluated on a finite trace ``sigma_0 .. sigma_{n-1}`` followed by an infinite suffix of empty sets.
Positions are ``0 .. n``, where position ``n`` stands for the whole stationary empty suffix (all
positions ``>= n`` satisfy the same formulas), so ``X`` at ``n`` stays at ``n`` and ``F``/``G``/``U`` only
need to look at ``i .. n``.

Properties checked on random formulas over ``{a, b, c}`` (negation only of propositions, depth <= 4) and
random traces (length 0..6):

(a) progressing through a trace and evaluating the result on the all-empty suffix agrees with
    evaluating the original formula on the trace;
(b) once progression says ``true`` (``false``), every continuation of that prefix satisfies (violates)
    the original formula;
(c) ``simplify(f)`` is semantically equivalent to ``f``;
(d) ``implies(x, y)`` is sound: it only answers ``True`` when every trace satisfying ``x`` satisfies ``y``;
(e) ``parse(str(f)) is f`` (also for formulas with negation over arbitrary subformulas).
"""

from __future__ import annotations

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from laqbl_rl.ltl import (
    FALSE,
    TRUE,
    Formula,
    always,
    conj,
    disj,
    eventually,
    implies,
    neg,
    next_,
    parse,
    progress,
    prop,
    simplify,
    until,
)

PROPS = ("a", "b", "c")
SETTINGS = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])


# -- independent reference semantics ---------------------------------------------------------------

class Evaluator:
    """Truth of formulas at positions ``0..n`` of ``trace`` followed by an all-empty infinite suffix."""

    def __init__(self, trace):
        self.trace = [frozenset(s) for s in trace]
        self.n = len(self.trace)
        self._memo: dict[tuple[int, int], bool] = {}

    def holds(self, f: Formula, i: int = 0) -> bool:
        key = (id(f), i)  # formulas are kept alive by the caller for the evaluator's lifetime
        r = self._memo.get(key)
        if r is None:
            r = self._memo[key] = self._holds(f, i)
        return r

    def _holds(self, f: Formula, i: int) -> bool:
        n, op = self.n, f.op
        if op == "true":
            return True
        if op == "false":
            return False
        if op == "prop":
            return i < n and f.name in self.trace[i]
        if op == "not":
            return not self.holds(f.args[0], i)
        if op == "and":
            return self.holds(f.args[0], i) and self.holds(f.args[1], i)
        if op == "or":
            return self.holds(f.args[0], i) or self.holds(f.args[1], i)
        if op == "next":
            return self.holds(f.args[0], min(i + 1, n))
        if op == "eventually":
            return any(self.holds(f.args[0], j) for j in range(i, n + 1))
        if op == "always":
            return all(self.holds(f.args[0], j) for j in range(i, n + 1))
        if op == "until":
            left, right = f.args
            return any(
                self.holds(right, j) and all(self.holds(left, k) for k in range(i, j)) for j in range(i, n + 1)
            )
        raise AssertionError(f"unknown operator {op!r}")


def holds(f: Formula, trace) -> bool:
    return Evaluator(trace).holds(f, 0)


def test_reference_evaluator_sanity():
    # A few hand-checked values, so the properties below rest on a trustworthy reference.
    a, b = prop("a"), prop("b")
    assert holds(eventually(a), [set(), {"a"}])
    assert not holds(eventually(a), [set(), {"b"}])
    assert holds(always(neg(a)), [])  # the empty suffix never has a
    assert not holds(always(a), [{"a"}, {"a"}])  # ... so G a fails eventually
    assert holds(next_(a), [set(), {"a"}])
    assert not holds(next_(a), [{"a"}])
    assert holds(next_(next_(next_(neg(a)))), [{"a"}])
    assert holds(until(a, b), [{"a"}, {"a"}, {"b"}])
    assert not holds(until(a, b), [{"a"}, set(), {"b"}])
    assert holds(until(a, b), [{"b"}])
    assert not holds(until(a, b), [{"a"}, {"a"}])
    assert holds(until(TRUE, neg(a)), [{"a"}, {"a"}])
    assert not holds(until(a, FALSE), [{"a"}])
    assert holds(eventually(conj(a, eventually(b))), [{"a"}, {"b"}])
    assert not holds(eventually(conj(a, eventually(b))), [{"b"}, {"a"}])
    assert holds(eventually(conj(a, eventually(b))), [{"a", "b"}])


# -- strategies ------------------------------------------------------------------------------------

_atoms = st.sampled_from([prop(p) for p in PROPS])
_leaves = st.one_of(
    st.sampled_from([TRUE, FALSE]),
    _atoms,
    _atoms.map(neg),
)


def _formulas(depth: int, leaves, negate_anything: bool = False):
    """Formulas of depth <= ``depth`` built with the plain (non-simplifying) constructors."""
    strategy = leaves
    for _ in range(depth):
        sub = strategy
        unary = [next_, eventually, always] + ([neg] if negate_anything else [])
        strategy = st.one_of(
            leaves,
            st.tuples(st.sampled_from(unary), sub).map(lambda t: t[0](t[1])),
            st.tuples(st.sampled_from([conj, disj, until]), sub, sub).map(lambda t: t[0](t[1], t[2])),
        )
    return strategy


cosafe_formulas = _formulas(4, _leaves)
small_formulas = _formulas(2, _leaves)
any_formulas = _formulas(4, _leaves, negate_anything=True)


def traces(max_size: int = 6):
    return st.lists(st.frozensets(st.sampled_from(PROPS)), max_size=max_size)


# -- (a) progression agrees with the semantics -----------------------------------------------------

@SETTINGS
@given(cosafe_formulas, traces())
def test_progression_matches_semantics(f, trace):
    expected = holds(f, trace)
    g = f
    for k, sigma in enumerate(trace):
        g = progress(g, sigma)
        # after each prefix, the residual evaluated on the rest of the trace agrees with the original
        assert holds(g, trace[k + 1:]) == expected, f"{f} on {trace}: after {k + 1} steps {g}"
    # the property as stated: the fully progressed formula, on the all-empty suffix
    assert holds(g, []) == expected, f"{f} on {trace}: progressed to {g}"


# -- (b) a decided formula stays decided -----------------------------------------------------------

@SETTINGS
@given(cosafe_formulas, traces(), st.lists(traces(4), min_size=1, max_size=4))
def test_decided_progression_holds_for_every_continuation(f, trace, continuations):
    g = f
    for k, sigma in enumerate(trace):
        g = progress(g, sigma)
        if g.is_constant:
            prefix = trace[: k + 1]
            for cont in [[], *continuations]:
                assert holds(f, prefix + cont) == (g is TRUE), (
                    f"{f} progressed to {g} after {prefix}, but continuation {cont} disagrees"
                )
            # progressing a constant further keeps it
            assert progress(g, {"a"}) is g
            break


# -- (c) simplify is an equivalence ----------------------------------------------------------------

@SETTINGS
@given(cosafe_formulas, st.lists(traces(), min_size=1, max_size=4))
def test_simplify_preserves_semantics(f, trace_list):
    s = simplify(f)
    for trace in trace_list:
        assert holds(s, trace) == holds(f, trace), f"simplify({f}) = {s} differs on {trace}"
    # progress simplifies its input first, so one step from f and from simplify(f) coincide.
    for sigma in trace_list[0][:1]:
        assert progress(f, sigma) is progress(s, sigma)


# -- (d) implies is sound --------------------------------------------------------------------------

def _related_pairs():
    """(x, y) pairs where ``implies`` often answers True in non-trivial ways (the test also tries (y, x))."""
    def combos(t):
        x, y, z = t
        return st.sampled_from([
            (x, y),
            (x, disj(y, x)),
            (conj(x, z), disj(z, y)),
            (x, eventually(y)),
            (eventually(x), eventually(disj(x, y))),
            (always(conj(x, y)), eventually(y)),
            (next_(conj(x, y)), eventually(x)),
            (until(z, conj(x, y)), eventually(x)),
            (until(conj(x, z), y), until(z, disj(y, x))),
            (simplify(x), simplify(disj(x, y))),
            (progress(x, {"a"}), progress(disj(x, y), {"a"})),
        ])
    return st.tuples(small_formulas, small_formulas, small_formulas).flatmap(combos)


@SETTINGS
@given(_related_pairs(), cosafe_formulas, st.lists(traces(), min_size=1, max_size=4))
def test_implies_is_sound(pair, f, trace_list):
    x, y = pair
    s = simplify(f)
    subs = set(f.subformulas()) | set(s.subformulas())
    candidates = [(x, y), (y, x)] + [(u, v) for u in subs for v in subs]  # all pairs of subformulas of f
    evaluators = [Evaluator(trace) for trace in trace_list]
    for u, v in candidates:
        if implies(u, v):
            for ev in evaluators:
                assert not ev.holds(u) or ev.holds(v), f"implies({u}, {v}) but {ev.trace} satisfies only {u}"


# -- (e) printing round trip -----------------------------------------------------------------------

@SETTINGS
@given(st.one_of(cosafe_formulas, any_formulas))
def test_str_parse_round_trip(f):
    text = str(f)
    assert parse(text) is f, f"{f.to_tuple()} printed as {text!r}"
