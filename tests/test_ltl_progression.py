"""Unit tests of LTL progression (``laqbl_rl.ltl.progression``).

Covers the progression rules of the module docstring on small formulas (constants, propositions, negated
propositions, ``X``/``F``/``G``/``U``), the paper's worked example, the co-safe restriction
(``CoSafeError``), memoisation, the accepted types of the ``true_props`` argument (a bare string is a
``TypeError``), ``progress_trace``, and a few results of ``simplify`` and ``implies``. Semantic
(property-based) checks are in ``test_ltl_semantics.py``; deep and wide formulas in ``test_ltl_deep.py``.
"""

from __future__ import annotations

import pytest

from laqbl_rl.ltl import (
    FALSE,
    TRUE,
    CoSafeError,
    implies,
    parse,
    progress,
    progress_trace,
    progression,
    prop,
    simplify,
)

P = parse


# -- single steps ----------------------------------------------------------------------------------

@pytest.mark.parametrize(
    "text, sigma, expected",
    [
        ("true", set(), "true"),
        ("false", {"a"}, "false"),
        ("a", {"a"}, "true"),
        ("a", {"b"}, "false"),
        ("!a", {"a"}, "false"),
        ("!a", set(), "true"),
        ("a & b", {"a", "b"}, "true"),
        ("a & b", {"a"}, "false"),
        ("a | b", {"b"}, "true"),
        ("a | b", set(), "false"),
        ("F a", {"a"}, "true"),
        ("F a", set(), "F a"),
        ("F a", {"b"}, "F a"),
        ("X a", set(), "a"),
        ("X a", {"a"}, "a"),
        ("X X a", {"a"}, "X a"),
        ("G a", set(), "false"),
        ("G a", {"a"}, "G a"),
        ("G !a", set(), "G !a"),
        ("G !a", {"a"}, "false"),
        ("a U b", {"b"}, "true"),
        ("a U b", {"a", "b"}, "true"),
        ("a U b", {"a"}, "a U b"),
        ("a U b", set(), "false"),
        ("!a U b", {"a"}, "false"),
        ("!a U b", set(), "!a U b"),
        ("!a U b", {"b"}, "true"),
        ("F(a & F b)", {"a"}, "F b"),
        ("F(a & F b)", {"a", "b"}, "true"),
        ("F(a & X b)", {"a"}, "b | F(a & X b)"),
        ("a & F b", {"a"}, "F b"),
        ("G a & F b", {"a"}, "G a & F b"),
        ("G a & F b", {"a", "b"}, "G a"),
    ],
)
def test_progress_single_step(text, sigma, expected):
    assert progress(P(text), sigma) is P(expected)


def test_progress_named_cases():
    assert progress(P("F a"), {"a"}) is TRUE
    assert progress(P("X a"), set()) is prop("a")
    assert progress(P("X a"), set()) is not FALSE
    assert progress(P("G a"), set()) is FALSE
    a_until_b = P("a U b")
    assert progress(a_until_b, {"b"}) is TRUE
    assert progress(a_until_b, {"a"}) is a_until_b
    assert progress(a_until_b, set()) is FALSE
    assert progress(P("!a U b"), {"a"}) is FALSE


def test_paper_example():
    phi = P("F(a & F b) | F(c & F d)")
    assert progress(phi, {"a"}) is P("F b | F(c & F d)")
    assert progress(phi, {"c"}) is P("F(a & F b) | F d")
    assert progress(phi, set()) is phi
    assert progress(progress(phi, {"a"}), {"b"}) is TRUE
    assert progress(progress(phi, {"c"}), {"b"}) is P("F(a & F b) | F d")
    assert str(progress(phi, {"a"})) == "F b | F (c & F d)"


def test_progress_ignores_irrelevant_propositions():
    phi = P("F(a & F b) | F(c & F d)")
    assert progress(phi, {"a", "zzz", "other"}) is progress(phi, {"a"})


# -- co-safety -------------------------------------------------------------------------------------

@pytest.mark.parametrize("text", ["!F a", "!(a & b)", "!X a", "F !G a", "a U !(b | c)", "!!a"])
def test_cosafe_error(text):
    with pytest.raises(CoSafeError, match="co-safe"):
        progress(P(text), set())


def test_cosafe_error_is_value_error():
    assert issubclass(CoSafeError, ValueError)
    with pytest.raises(ValueError):
        progress(P("!F a"), {"a"})


def test_negated_constants_are_simplified_not_rejected():
    # !true / !false are not propositions, but simplify folds them before progression.
    assert progress(P("!true | a"), {"a"}) is TRUE
    assert progress(P("!false & F a"), set()) is P("F a")


def test_progress_rejects_non_formula():
    with pytest.raises(TypeError):
        progress("F a", set())


# -- memoisation -----------------------------------------------------------------------------------

def test_memoisation():
    phi = P("F(q1 & F q2) | G(q3 U q4)")
    sigma = {"q1", "q3"}
    first = progress(phi, sigma)
    key = (phi, frozenset(sigma))
    assert key in progression._progress_cache
    assert progression._progress_cache[key] is first
    assert progress(phi, sigma) is first
    assert progress(phi, frozenset(sigma)) is first


def test_clear_caches_keeps_results():
    phi = P("F(m1 & F m2)")
    before = progress(phi, {"m1"})
    progression.clear_caches()
    assert (phi, frozenset({"m1"})) not in progression._progress_cache
    assert progress(phi, {"m1"}) is before  # hash-consing: recomputed result is the same object


@pytest.mark.parametrize(
    "make_sigma",
    [lambda: {"a"}, lambda: frozenset({"a"}), lambda: ["a"], lambda: ("a",), lambda: ["a", "a"],
     lambda: iter(["a"]), lambda: {"a": 1}.keys()],
    ids=["set", "frozenset", "list", "tuple", "list-with-duplicates", "iterator", "dict-keys"],
)
def test_progress_accepts_set_frozenset_list(make_sigma):
    assert progress(P("F(a & F b)"), make_sigma()) is P("F b")
    assert progress(P("a U b"), make_sigma()) is P("a U b")


@pytest.mark.parametrize("sigma", ["ab", "a", "", b"a"])
def test_progress_rejects_bare_string(sigma):
    # a str is an iterable of its characters: progress(f, "ab") used to mean {"a", "b"} without a word
    with pytest.raises(TypeError, match=r"set or frozenset of proposition names, e\.g\. \{'a'\}"):
        progress(P("F a"), sigma)


def test_progress_trace_rejects_bare_strings():
    with pytest.raises(TypeError, match="sequence of sets of true propositions"):
        progress_trace(P("F a"), "ab")
    with pytest.raises(TypeError, match="progress_trace\\(\\) takes the set of true propositions"):
        progress_trace(P("F (a & F b)"), [{"a"}, "b"])
    assert progress_trace(P("F (a & F b)"), [{"a"}, ["b"]]) is TRUE  # any other iterable of names is fine


def test_progress_sigma_types_agree():
    phi = P("F(a & F b) | (c U d)")
    expected = progress(phi, frozenset({"a", "c"}))
    assert progress(phi, {"a", "c"}) is expected
    assert progress(phi, ["a", "c"]) is expected
    assert progress(phi, ["c", "a", "c"]) is expected
    assert progress(phi, ("a", "c")) is expected
    assert progress(phi, []) is progress(phi, set()) is progress(phi, frozenset()) is progress(phi)


# -- progress_trace --------------------------------------------------------------------------------

def test_progress_trace():
    phi = P("F(a & F b) | F(c & F d)")
    assert progress_trace(phi, []) is phi
    assert progress_trace(phi, [set(), {"a"}, set()]) is P("F b | F(c & F d)")
    assert progress_trace(phi, [{"a"}, {"b"}]) is TRUE
    assert progress_trace(phi, [{"a"}, {"b"}, {"x"}, set()]) is TRUE  # stays decided
    assert progress_trace(P("G !a"), [set(), {"a"}, set()]) is FALSE
    assert progress_trace(P("X X a"), [set(), set(), {"a"}]) is TRUE


# -- simplify and implies --------------------------------------------------------------------------

@pytest.mark.parametrize(
    "text, expected",
    [
        ("a & true", "a"),
        ("false | a", "a"),
        ("a & false", "false"),
        ("a | true", "true"),
        ("a & a", "a"),
        ("!true", "false"),
        ("!false", "true"),
        ("X true", "true"),
        ("X false", "false"),
        ("F F a", "F a"),
        ("G G a", "G a"),
        ("F true", "true"),
        ("G false", "false"),
        ("a U true", "true"),
        ("a U false", "false"),
        ("false U a", "a"),
        ("true U a", "F a"),
        ("a U a", "a"),
        ("(a & b) U b", "b"),
        ("a | F a", "F a"),
        ("a & F a", "a"),
        ("F(a & F b) | F b", "F b"),
        ("G a & a", "G a"),
        ("a U b", "a U b"),
    ],
)
def test_simplify(text, expected):
    assert simplify(P(text)) is P(expected)


@pytest.mark.parametrize(
    "x, y",
    [
        ("a", "a"),
        ("false", "a"),
        ("a", "true"),
        ("a", "a | b"),
        ("a & b", "a"),
        ("a", "F a"),
        ("F F a", "F a"),
        ("X a", "F a"),
        ("G a", "a"),
        ("G a", "F a"),
        ("a U b", "F b"),
        ("F(a & F b)", "F b"),
        ("G(a & b)", "G a"),
        ("X(a & b)", "X a"),
        ("(a & b) U c", "a U (c | d)"),
    ],
)
def test_implies_true(x, y):
    assert implies(P(x), P(y)) is True


@pytest.mark.parametrize(
    "x, y",
    [("a", "b"), ("a | b", "a"), ("F a", "a"), ("a", "G a"), ("F b", "a U b"), ("F a", "X a"), ("true", "a"),
     ("a", "false"), ("a", "!a")],
)
def test_implies_false(x, y):
    assert implies(P(x), P(y)) is False
