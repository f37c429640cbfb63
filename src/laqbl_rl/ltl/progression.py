"""LTL progression (Bacchus & Kabanza 2000; paper Section III.B) with simplification.

``progress(phi, sigma)`` returns the formula that must hold from the next step on for ``phi`` to hold
now, given the set ``sigma`` of propositions true at this step. The result is simplified so that a
decided formula is one of the constants: ``progress(F a, {a})`` is ``true``, never ``(F a) | true``.

Rules (``prog`` below is progression by ``sigma``; ``&``/``|``/``F``/``G``/``X``/``U`` on the right are the
*simplifying* constructors :func:`and_`, :func:`or_`, ...)::

    prog(true) = true            prog(false) = false
    prog(p)    = true if p in sigma else false
    prog(!p)   = false if p in sigma else true        (negation only of propositions: co-safe)
    prog(a & b) = prog(a) & prog(b)                   prog(a | b) = prog(a) | prog(b)
    prog(X a)  = a
    prog(F a)  = prog(a) | F a                        prog(G a) = prog(a) & G a
    prog(a U b) = prog(b) | (prog(a) & (a U b))

The simplifying constructors fold constants, collapse identical operands, and drop an operand that
syntactically implies (for ``|``) or is implied by (for ``&``) the other one, using the sound rules of
:func:`implies`. That is what makes the paper's worked example come out as written
(``prog({a}, F(a & F b) | F(c & F d)) = F b | F(c & F d)``: ``F(a & F b)`` implies ``F b``).

Everything is memoised: a repeated progression is one dict lookup. The caches are bounded
(:data:`CACHE_LIMIT` entries each) and are cleared wholesale when full.
"""

from __future__ import annotations

from collections.abc import Iterable
from collections.abc import Set as AbstractSet

from .formula import FALSE, TRUE, Formula, always, conj, disj, eventually, neg, next_, until

__all__ = [
    "CACHE_LIMIT",
    "CoSafeError",
    "and_",
    "clear_caches",
    "implies",
    "or_",
    "progress",
    "progress_trace",
    "simplify",
]

CACHE_LIMIT = 2_000_000


class CoSafeError(ValueError):
    """Progression met a negation of a non-proposition, which co-safe LTL does not allow."""


_progress_cache: dict[tuple[Formula, frozenset], Formula] = {}
_simplify_cache: dict[Formula, Formula] = {}
_implies_cache: dict[tuple[Formula, Formula], bool] = {}


def clear_caches() -> None:
    """Forget every memoised progression, simplification and implication."""
    _progress_cache.clear()
    _simplify_cache.clear()
    _implies_cache.clear()


def _remember(cache: dict, key, value):
    if len(cache) >= CACHE_LIMIT:
        cache.clear()
    cache[key] = value
    return value


# -- sound syntactic implication ------------------------------------------------------------------

def implies(x: Formula, y: Formula) -> bool:
    """``True`` only if every trace satisfying ``x`` satisfies ``y`` (sound, incomplete)."""
    if x is y or x is FALSE or y is TRUE:
        return True
    if x.props.isdisjoint(y.props):
        # every rule below bottoms out in identity or a constant: formulas without a common proposition
        # are only related through constants, which simplification has removed (still sound: "False")
        return False
    key = (x, y)
    r = _implies_cache.get(key)
    if r is None:
        r = _remember(_implies_cache, key, _implies(x, y))
    return r


def _implies(x: Formula, y: Formula) -> bool:
    xo, yo = x.op, y.op
    if xo == "or":  # both disjuncts must imply y
        return implies(x.args[0], y) and implies(x.args[1], y)
    if yo == "and":  # x must imply both conjuncts
        return implies(x, y.args[0]) and implies(x, y.args[1])
    if xo == "and" and (implies(x.args[0], y) or implies(x.args[1], y)):
        return True
    if yo == "or" and (implies(x, y.args[0]) or implies(x, y.args[1])):
        return True
    if yo == "eventually":
        target = y.args[0]
        if implies(x, target):  # x -> y' -> F y'
            return True
        if xo == "eventually" and implies(x.args[0], y):  # x' -> F y'  gives  F x' -> F F y' = F y'
            return True
        if xo == "next" and implies(x.args[0], y):  # x' -> F y'  gives  X x' -> X F y' -> F y'
            return True
        if xo == "until" and implies(x.args[1], y):  # a U b -> F b, and b -> F y'
            return True
        if xo == "always" and implies(x.args[0], y):  # G x' -> x' -> F y'
            return True
        return False
    if xo == "always":
        if implies(x.args[0], y):  # G x' -> x'
            return True
        if yo == "always" and implies(x.args[0], y.args[0]):
            return True
        return False
    if xo == "next" and yo == "next":
        return implies(x.args[0], y.args[0])
    if xo == "until" and yo == "until":
        a, b = x.args
        c, d = y.args
        return implies(a, c) and implies(b, d)
    return False


# -- simplifying constructors ---------------------------------------------------------------------

def and_(a: Formula, b: Formula) -> Formula:
    if a is FALSE or b is FALSE:
        return FALSE
    if a is TRUE:
        return b
    if b is TRUE or a is b:
        return a
    if implies(a, b):
        return a
    if implies(b, a):
        return b
    return conj(a, b)


def or_(a: Formula, b: Formula) -> Formula:
    if a is TRUE or b is TRUE:
        return TRUE
    if a is FALSE:
        return b
    if b is FALSE or a is b:
        return a
    if implies(a, b):
        return b
    if implies(b, a):
        return a
    return disj(a, b)


def not_(a: Formula) -> Formula:
    if a is TRUE:
        return FALSE
    if a is FALSE:
        return TRUE
    return neg(a)


def next_s(a: Formula) -> Formula:
    # On a finite trace followed by an empty suffix there is always a next step, so X true = true.
    return a if a.is_constant else next_(a)


def eventually_s(a: Formula) -> Formula:
    if a.is_constant or a.op == "eventually":
        return a
    return eventually(a)


def always_s(a: Formula) -> Formula:
    if a.is_constant or a.op == "always":
        return a
    return always(a)


def until_s(a: Formula, b: Formula) -> Formula:
    if b.is_constant:
        return b  # a U true = true, a U false = false
    if a is FALSE:
        return b
    if a is TRUE:
        return eventually_s(b)
    if implies(a, b):  # once a holds so does b: a U b = b
        return b
    return until(a, b)


_SIMPLE = {"not": not_, "and": and_, "or": or_, "next": next_s, "eventually": eventually_s,
           "always": always_s, "until": until_s}


def simplify(f: Formula) -> Formula:
    """The equivalent formula the progression rules keep formulas in (constants folded, ...)."""
    if f.op in ("true", "false", "prop"):
        return f
    r = _simplify_cache.get(f)
    if r is None:
        r = _remember(_simplify_cache, f, _SIMPLE[f.op](*(simplify(a) for a in f.args)))
    return r


# -- progression ----------------------------------------------------------------------------------

def progress(formula: Formula, true_props: AbstractSet[str] | Iterable[str] = frozenset()) -> Formula:
    """Progress ``formula`` through one step at which exactly ``true_props`` hold.

    Raises :class:`CoSafeError` if progression has to negate something other than a proposition.
    """
    sigma = true_props if isinstance(true_props, frozenset) else frozenset(true_props)
    key = (formula, sigma)
    r = _progress_cache.get(key)
    if r is None:
        if not isinstance(formula, Formula):
            raise TypeError(f"progress() takes a Formula, got {type(formula).__name__}; use ltl.parse(text)")
        r = _remember(_progress_cache, key, _prog(simplify(formula), sigma))
    return r


def _prog(f: Formula, s: frozenset) -> Formula:
    op = f.op
    if op == "true" or op == "false":
        return f
    if op == "prop":
        return TRUE if f.name in s else FALSE
    if op == "not":
        a = f.args[0]
        if a.op != "prop":
            raise CoSafeError(
                f"cannot progress the negation {f}: co-safe LTL negates only propositions; "
                "push the negation inward (e.g. !F a is G !a) before progressing"
            )
        return FALSE if a.name in s else TRUE
    if op == "and":
        return and_(_prog(f.args[0], s), _prog(f.args[1], s))
    if op == "or":
        return or_(_prog(f.args[0], s), _prog(f.args[1], s))
    if op == "next":
        return f.args[0]
    if op == "eventually":
        return or_(_prog(f.args[0], s), f)
    if op == "always":
        return and_(_prog(f.args[0], s), f)
    if op == "until":
        a, b = f.args
        return or_(_prog(b, s), and_(_prog(a, s), f))
    raise AssertionError(op)


def progress_trace(formula: Formula, trace: Iterable[AbstractSet[str]]) -> Formula:
    """Progress through each step of ``trace`` in turn (stops early once a constant is reached)."""
    for sigma in trace:
        if formula.is_constant:
            break
        formula = progress(formula, sigma)
    return formula
