"""Deep and wide formulas (issue 10, section 4): the LTL core has no recursion limit.

``parse``, ``str``, the prefix-tuple conversions, pickling, ``simplify``, ``implies`` and ``progress`` work
on formulas thousands of levels deep (nested parentheses, nested ``F``, chained ``U``) and thousands of
operands wide (long disjunctions), where they used to raise ``RecursionError``. Results are checked
exactly: against hand-derived formulas, and against the plain recursive implementation (the one used for
small formulas, unchanged) run in a thread with a large stack and recursion limit. A hypothesis property
builds deep and wide formulas and checks the ``str``/``parse`` round trip; another checks that the
explicit-stack functions give the same results as the recursive ones on random small formulas, and that
the printer writes exactly what the original recursive printer wrote.
"""

from __future__ import annotations

import pickle
import random
import sys
import threading

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from laqbl_rl.ltl import (
    FALSE,
    TRUE,
    CoSafeError,
    Formula,
    LTLSyntaxError,
    always,
    conj,
    disj,
    eventually,
    from_tuple,
    implies,
    neg,
    next_,
    parse,
    progress,
    progress_trace,
    progression,
    prop,
    simplify,
    until,
)
from laqbl_rl.ltl import formula as formula_module

DEEP = 5000
WIDE = 2000

a, b, c = prop("a"), prop("b"), prop("c")


@pytest.fixture(autouse=True)
def _forget_large_formulas():
    """The progression caches hold their formulas: let each test's large ones go when it ends."""
    yield
    progression.clear_caches()


def _recursively(fn, *args):
    """``fn(*args)`` computed by the plain recursive functions only (``RECURSION_NODES`` unbounded), from
    empty caches, in a thread with a big stack: the reference the explicit-stack versions must match."""
    out = {}

    def target():
        try:
            out["value"] = fn(*args)
        except BaseException as e:  # noqa: BLE001 - re-raised in the caller
            out["error"] = e

    saved_nodes, saved_limit = progression.RECURSION_NODES, sys.getrecursionlimit()
    saved_stack = threading.stack_size()
    try:
        progression.RECURSION_NODES = 10**9
        progression.clear_caches()
        sys.setrecursionlimit(1_000_000)
        threading.stack_size(512 * 2**20)
        thread = threading.Thread(target=target)
        thread.start()
        thread.join()
    finally:
        threading.stack_size(saved_stack)
        sys.setrecursionlimit(saved_limit)
        progression.RECURSION_NODES = saved_nodes
        progression.clear_caches()
    if "error" in out:
        raise out["error"]
    return out["value"]


def _iteratively(fn, *args):
    """``fn(*args)`` from empty caches (so the explicit-stack functions do the work on large formulas)."""
    progression.clear_caches()
    return fn(*args)


def _left_chain(op, operands):
    f = operands[0]
    for g in operands[1:]:
        f = op(f, g)
    return f


def _sequence(names, last):
    """F(n0 & F(n1 & ... F last)), built without recursion."""
    f = eventually(last)
    for n in reversed(names):
        f = eventually(conj(prop(n), f))
    return f


# -- parse and print ---------------------------------------------------------------------------------

def test_deeply_nested_parentheses_parse():
    f = parse("(" * DEEP + "a & b" + ")" * DEEP)
    assert f is conj(a, b)
    assert str(f) == "a & b"
    f = parse("(" * DEEP + "a" + ")" * DEEP + " | " + "(" * DEEP + "b" + ")" * DEEP)
    assert f is disj(a, b)


def test_deep_unbalanced_parentheses_are_syntax_errors():
    text = "(" * DEEP + "a" + ")" * (DEEP - 1)
    with pytest.raises(LTLSyntaxError) as info:
        parse(text)
    assert info.value.position == len(text)
    assert info.value.expected == "')'"
    with pytest.raises(LTLSyntaxError) as info:
        parse("(" * DEEP + "a &" + ")" * DEEP)
    assert info.value.position == DEEP + 3
    assert "a proposition" in info.value.expected


def test_nested_unary_operators_parse_print_and_round_trip():
    text = "F " * DEEP + "a"
    f = parse(text)
    assert f.size == DEEP + 1
    assert f.op == "eventually" and f.args[0].op == "eventually"
    assert str(f) == text
    assert parse(str(f)) is f
    text = "!X F G " * (DEEP // 4) + "a"
    f = parse(text)
    assert f.size == DEEP + 1
    assert str(f) == text
    assert parse(str(f)) is f


def test_nested_parenthesised_sequence_parses_and_prints():
    names = [f"p{i % 7}" for i in range(DEEP)]
    text = "".join(f"F ({n} & " for n in names) + "F q" + ")" * DEEP
    f = parse(text)
    assert f is _sequence(names, prop("q"))
    assert f.size == 3 * DEEP + 2
    assert str(f) == text
    assert parse(str(f)) is f


def test_chained_until_is_right_associative_at_any_length():
    names = [f"p{i % 5}" for i in range(DEEP)]
    text = " U ".join(names)
    f = parse(text)
    expected = prop(names[-1])
    for n in reversed(names[:-1]):
        expected = until(prop(n), expected)
    assert f is expected
    assert str(f) == text
    # left-nested until needs its parentheses, which the printer writes back
    left = "(" * (DEEP - 2) + "p0" + "".join(f" U {n})" for n in names[1:-1]) + f" U {names[-1]}"
    g = parse(left)
    assert g is _left_chain(until, [prop(n) for n in names])
    assert str(g) == left
    assert parse(str(g)) is g


@pytest.mark.parametrize("symbol, build", [("&", conj), ("|", disj)])
def test_long_left_associative_chains(symbol, build):
    names = [f"v{i % 10}" for i in range(DEEP)]
    text = f" {symbol} ".join(names)
    f = parse(text)
    assert f is _left_chain(build, [prop(n) for n in names])
    assert str(f) == text
    # the right-nested chain keeps its parentheses
    right = f" {symbol} (".join(names[:-1]) + f" {symbol} {names[-1]}" + ")" * (DEEP - 2)
    g = parse(right)
    assert str(g) == right
    assert parse(str(g)) is g


def test_wide_disjunction_parse_print_round_trip():
    text = " | ".join(f"F (a{i % 50} & F b{i // 50})" for i in range(WIDE))
    f = parse(text)
    assert f.size == 5 * WIDE + (WIDE - 1)
    assert str(f) == text
    assert repr(f) == f"Formula({text!r})"
    assert parse(str(f)) is f


def test_printing_subformulas_of_a_deep_formula():
    names = [f"p{i % 3}" for i in range(DEEP)]
    f = _sequence(names, prop("q"))
    g = f
    for _ in range(DEEP // 2):
        g = g.args[0].args[1]  # F(n & g') -> g'
    assert str(g) == "".join(f"F ({n} & " for n in names[DEEP // 2:]) + "F q" + ")" * (DEEP - DEEP // 2)
    assert str(f).endswith(str(g) + ")" * (DEEP // 2))


# -- the other helpers ----------------------------------------------------------------------------------

def test_deep_tuple_conversion_and_pickle():
    names = [f"p{i % 4}" for i in range(DEEP)]
    f = _sequence(names, prop("q"))
    t = f.to_tuple()
    depth, node = 0, t
    while isinstance(node, tuple):
        node = node[1] if node[0] == "eventually" else node[2]
        depth += 1
    assert node == "q" and depth == 2 * DEEP + 1
    assert from_tuple(t) is f
    for protocol in range(pickle.HIGHEST_PROTOCOL + 1):
        assert pickle.loads(pickle.dumps(f, protocol=protocol)) is f
    # a deep list nesting converts too
    nested = "a"
    for _ in range(DEEP):
        nested = ["next", nested]
    g = from_tuple(nested)
    assert g.size == DEEP + 1 and g.op == "next"


def test_pickles_holding_prefix_tuples_still_load():
    # earlier versions pickled a formula as _rebuild(prefix tuple)
    assert formula_module._rebuild(("until", ("not", "a"), "b")) is parse("!a U b")
    assert formula_module._rebuild("True") is TRUE
    assert formula_module._rebuild("a") is a


def test_deep_bad_tuples_give_clear_errors():
    bad = ("foo", "a")
    for _ in range(DEEP):
        bad = ("not", bad)
    with pytest.raises(ValueError, match="unknown operator 'foo'"):
        from_tuple(bad)
    deep = "a"
    for _ in range(DEEP):
        deep = ("next", deep)
    with pytest.raises(ValueError, match="takes 1 argument"):  # its repr would recurse: shown abbreviated
        from_tuple(("not", deep, "b"))
    cyclic = ["not"]
    cyclic.append(cyclic)
    with pytest.raises(ValueError, match="cyclic"):
        from_tuple(cyclic)


def test_deep_size_subformulas_props():
    f = parse("X " * DEEP + "(a U b)")
    assert f.size == DEEP + 3
    assert sum(1 for _ in f.subformulas()) == DEEP + 3
    assert f.props == frozenset({"a", "b"})


def test_simplify_deep_and_wide():
    assert simplify(parse("X " * DEEP + "true")) is TRUE
    assert simplify(parse("!" * DEEP + "false")) is FALSE  # an even number of negations of false
    assert simplify(parse("F " * DEEP + "a")) is parse("F a")
    assert simplify(parse(" | ".join(["a & b"] * WIDE))) is conj(a, b)
    wide = _left_chain(disj, [eventually(prop(f"x{i}")) for i in range(1000)])
    assert simplify(wide) is wide  # nothing to simplify: same (hash-consed) object


def test_implies_deep():
    names = [f"p{i % 3}" for i in range(300)]
    f = _sequence(names, b)
    assert _iteratively(implies, f, eventually(b)) is True
    assert implies(eventually(b), f) is False
    assert _iteratively(implies, f, parse("F p0")) is True
    assert implies(f, parse("F c")) is False
    deep_x = parse("X " * DEEP + "a")
    assert _iteratively(implies, deep_x, parse("X " * DEEP + "(a | b)")) is True
    assert implies(deep_x, parse("X " * (DEEP - 1) + "a")) is False


# -- progression ------------------------------------------------------------------------------------

def test_progress_nested_eventually():
    f = parse("F " * DEEP + "a")
    assert progress(f, {"a"}) is TRUE
    assert progress(f, set()) is parse("F a")  # F F a simplifies to F a
    # F X F X ... a: a must hold at some step >= 300; implies() answers O(depth^2) questions here
    g = parse("F X " * 300 + "a")
    r = _iteratively(progress, g, set())
    assert r is _recursively(progress, g, set())
    assert r is parse("F X " * 299 + "a")
    assert progress_trace(g, [set()] * 300) is parse("a | F X a")  # F a, as the rules write it
    assert progress_trace(g, [set()] * 300 + [{"a"}]) is TRUE
    assert progress_trace(g, [set()] * 299 + [{"a"}]) is not TRUE


def test_progress_deep_sequence():
    names = [f"p{i % 7}" for i in range(DEEP)]
    seq = _sequence(names, prop("q"))
    f = eventually(conj(prop("start"), seq))
    assert progress(f, {"start"}) is seq  # F(start & S) | S simplifies to S, which F(start & S) implies
    assert progress(f, set()) is f
    assert progress(f, {"q"}) is f
    assert progress_trace(f, [{"start"}, {"q"}]) is seq
    # distinct propositions: the first step of the sequence leaves the rest of it
    names = [f"u{i}" for i in range(1000)]
    seq = _sequence(names, prop("q"))
    assert progress(seq, {"u0"}) is _sequence(names[1:], prop("q"))


def test_progress_deep_sequence_shared_props_matches_recursive():
    names = [f"p{i % 3}" for i in range(300)]
    f = _sequence(names, prop("q"))
    for sigma in ({"p0"}, {"p1"}, set(), {"q"}):
        assert _iteratively(progress, f, sigma) is _recursively(progress, f, sigma)


def test_progress_chained_until():
    names = [f"p{i % 5}" for i in range(DEEP)]
    f = parse(" U ".join(names))
    assert progress(f, set()) is FALSE
    assert progress(f, {"p4"}) is TRUE  # p0 U ... U p4 U ...: p4 at once
    g = parse(" U ".join(names[:300]))
    for sigma in ({"p0"}, {"p1"}, {"p0", "p1", "p2"}):  # the results grow as the square of the chain
        assert _iteratively(progress, g, sigma) is _recursively(progress, g, sigma)
    # distinct propositions: progressing by the k-th leaves the chain from the k-th on
    names = [f"u{i}" for i in range(1000)]
    h = parse(" U ".join(names))
    assert progress(h, {"u400"}) is parse(" U ".join(names[400:]))
    assert progress(h, {"u999"}) is TRUE


def test_progress_wide_disjunction():
    text = " | ".join(f"F (x{i} & X x{i})" for i in range(WIDE))
    f = parse(text)
    # one disjunct progresses to x1990 | F (x1990 & X x1990), the others stay (near the end of the chain, so
    # that few new prefixes are made: each holds the set of its propositions)
    r = progress(f, {"x1990"})
    assert r is parse(text.replace("F (x1990 & X x1990)", "(x1990 | F (x1990 & X x1990))"))
    assert progress(r, {"x1990"}) is TRUE
    assert progress(f, set()) is f
    assert progress_trace(f, [{f"x{WIDE - 1}"}, {f"x{WIDE - 1}"}]) is TRUE


def test_progress_wide_disjunction_shared_props_matches_recursive():
    rng = random.Random(0)
    props = "abcdefghijkl"
    disjuncts = [f"F ({rng.choice(props)} & F {rng.choice(props)})" for _ in range(1200)]
    f = parse(" | ".join(disjuncts))
    assert str(f) == " | ".join(disjuncts)
    for sigma in ({"a"}, {"c"}, set()):
        assert _iteratively(progress, f, sigma) is _recursively(progress, f, sigma)
    wide_and = parse(" & ".join(f"F {p}" for p in props * 150))
    for sigma in ({"a"}, set()):
        assert _iteratively(progress, wide_and, sigma) is _recursively(progress, wide_and, sigma)


def test_deep_cosafe_error_is_not_a_recursion_error():
    f = parse("F " * DEEP + "!(a & b)")
    with pytest.raises(CoSafeError, match=r"negation !\(a & b\)"):
        progress(f, set())


# -- properties -----------------------------------------------------------------------------------------

_LEAVES = [a, b, c, prop("door_2"), TRUE, FALSE]
_UNARY = [neg, next_, eventually, always]
_BINARY = [conj, disj, until]


@st.composite
def deep_and_wide_formulas(draw):
    """A formula built by a stack machine from runs of one operation each (so that a few draws make
    formulas thousands of nodes deep or wide): push a leaf, wrap the top in a unary operator, extend
    the top with a binary operator and a new leaf (on the left for ``U``: right-nested chains, on the
    right otherwise: left-nested), or combine the top two."""
    runs = draw(st.lists(st.tuples(st.integers(0, 9), st.integers(1, 1500), st.integers(0, 5)),
                         min_size=1, max_size=8))
    stack: list[Formula] = []
    for kind, count, seed in runs:
        for k in range(count):
            leaf = _LEAVES[(seed + k) % len(_LEAVES)]
            if kind <= 1 or not stack:
                stack.append(leaf)
            elif kind <= 5:
                stack.append(_UNARY[kind - 2](stack.pop()))
            elif kind <= 8:
                op = _BINARY[kind - 6]
                top = stack.pop()
                stack.append(op(leaf, top) if op is until else op(top, leaf))
            elif len(stack) >= 2:
                right, left = stack.pop(), stack.pop()
                stack.append(_BINARY[(seed + k) % 3](left, right))
    f = stack.pop()
    while stack:
        f = disj(stack.pop(), f)
    return f


def _fully_parenthesised(f: Formula) -> str:
    """Every compound operand in parentheses (an independent, recursion-free writer)."""
    out: list[str] = []
    stack: list = [f]
    while stack:
        item = stack.pop()
        if isinstance(item, str):
            out.append(item)
            continue
        if item.op in ("true", "false"):
            out.append(item.op)
        elif item.op == "prop":
            out.append(item.name)
        elif len(item.args) == 1:
            symbol = {"not": "!", "next": "X ", "eventually": "F ", "always": "G "}[item.op]
            stack += [")", item.args[0], symbol + "("]
        else:
            symbol = {"and": " & ", "or": " | ", "until": " U "}[item.op]
            stack += [")", item.args[1], symbol, item.args[0], "("]
    return "".join(out)


DEEP_SETTINGS = settings(max_examples=40, deadline=None,
                         suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


@DEEP_SETTINGS
@given(deep_and_wide_formulas())
def test_round_trip_of_deep_and_wide_formulas(f):
    text = str(f)
    assert parse(text) is f
    assert str(parse(text)) == text
    assert parse(_fully_parenthesised(f)) is f
    assert parse("(" * 300 + text + ")" * 300) is f
    assert from_tuple(f.to_tuple()) is f
    assert pickle.loads(pickle.dumps(f)) is f


# The printer as it was (recursive): the text of every formula must stay exactly the same, since other
# code sorts by it.
_PREC = {"or": 1, "and": 2, "until": 3, "not": 4, "next": 4, "eventually": 4, "always": 4}
_SYMBOL = {"or": "|", "and": "&", "until": "U", "not": "!", "next": "X", "eventually": "F", "always": "G"}


def _reference_text(f: Formula) -> str:
    if f.op in ("true", "false"):
        return f.op
    if f.op == "prop":
        return f.name

    def wrap(g, min_prec):
        s = _reference_text(g)
        return s if _PREC.get(g.op, 5) >= min_prec else f"({s})"

    p = _PREC[f.op]
    if len(f.args) == 1:
        inner = wrap(f.args[0], p)
        return f"!{inner}" if f.op == "not" else f"{_SYMBOL[f.op]} {inner}"
    left, right = f.args
    if f.op == "until":
        return f"{wrap(left, p + 1)} U {wrap(right, p)}"
    return f"{wrap(left, p)} {_SYMBOL[f.op]} {wrap(right, p + 1)}"


_atoms = st.sampled_from([a, b, c])
_small = st.recursive(
    st.one_of(st.sampled_from([TRUE, FALSE]), _atoms, _atoms.map(neg)),
    lambda sub: st.one_of(
        st.tuples(st.sampled_from([next_, eventually, always, neg]), sub).map(lambda t: t[0](t[1])),
        st.tuples(st.sampled_from(_BINARY), sub, sub).map(lambda t: t[0](t[1], t[2])),
    ),
    max_leaves=40,
)
SMALL_SETTINGS = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@SMALL_SETTINGS
@given(_small)
def test_printed_text_is_unchanged(f):
    assert str(f) == _reference_text(f)


def _outcome(fn, *args):
    try:
        return fn(*args)
    except CoSafeError as e:
        return ("CoSafeError", str(e))


@SMALL_SETTINGS
@given(_small, _small, st.frozensets(st.sampled_from("abc")))
def test_explicit_stack_functions_match_recursive_ones(f, g, sigma):
    """With ``RECURSION_NODES = 0`` every formula takes the explicit-stack path; from empty caches, it
    must give the very same results (and the same co-safety error) as the recursive functions."""
    saved = progression.RECURSION_NODES
    try:
        progression.clear_caches()
        recursive = (_outcome(progress, f, sigma), simplify(f), implies(f, g), implies(g, f),
                     implies(simplify(f), simplify(g)))
        progression.clear_caches()
        progression.RECURSION_NODES = 0
        iterative = (_outcome(progress, f, sigma), simplify(f), implies(f, g), implies(g, f),
                     implies(simplify(f), simplify(g)))
    finally:
        progression.RECURSION_NODES = saved
        progression.clear_caches()
    assert iterative == recursive
