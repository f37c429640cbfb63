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

No depth limit: formulas of up to :data:`RECURSION_NODES` nodes go through plain recursive functions
(bounded recursion, the fast path), larger ones through explicit-stack versions of the same rules with
the same results, so formulas thousands of levels deep or wide progress without ``RecursionError``. The
rules themselves can be quadratic in the size of such formulas (``implies`` along a long chain).
"""

from __future__ import annotations

from collections.abc import Iterable
from collections.abc import Set as AbstractSet

from .formula import FALSE, TRUE, Formula, always, conj, disj, eventually, neg, next_, until

__all__ = [
    "CACHE_LIMIT",
    "RECURSION_NODES",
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

#: formulas (pairs, for :func:`implies`) of up to this many nodes are handled by the plain recursive
#: functions below (fast on the small formulas of the hot path; their depth, hence the Python recursion,
#: is bounded by this); larger ones by explicit-stack versions of the same rules, which work at any depth
#: and width and give the same results.
RECURSION_NODES = 100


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
        if x.size + y.size <= RECURSION_NODES:
            r = _remember(_implies_cache, key, _implies(x, y))
        else:
            r = _remember(_implies_cache, key, _implies_iterative(x, y))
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


def _implies_steps(x: Formula, y: Formula):
    """:func:`_implies` as a generator, for :func:`_implies_iterative`: the same rules in the same order,
    with each ``implies(p, q)`` replaced by ``(yield (p, q))`` (the driver sends the answer back)."""
    xo, yo = x.op, y.op
    if xo == "or":
        return (yield (x.args[0], y)) and (yield (x.args[1], y))
    if yo == "and":
        return (yield (x, y.args[0])) and (yield (x, y.args[1]))
    if xo == "and" and ((yield (x.args[0], y)) or (yield (x.args[1], y))):
        return True
    if yo == "or" and ((yield (x, y.args[0])) or (yield (x, y.args[1]))):
        return True
    if yo == "eventually":
        target = y.args[0]
        if (yield (x, target)):
            return True
        if xo == "eventually" and (yield (x.args[0], y)):
            return True
        if xo == "next" and (yield (x.args[0], y)):
            return True
        if xo == "until" and (yield (x.args[1], y)):
            return True
        if xo == "always" and (yield (x.args[0], y)):
            return True
        return False
    if xo == "always":
        if (yield (x.args[0], y)):
            return True
        if yo == "always" and (yield (x.args[0], y.args[0])):
            return True
        return False
    if xo == "next" and yo == "next":
        return (yield (x.args[0], y.args[0]))
    if xo == "until" and yo == "until":
        a, b = x.args
        c, d = y.args
        return (yield (a, c)) and (yield (b, d))
    return False


def _implies_iterative(x: Formula, y: Formula) -> bool:
    """:func:`_implies` for large formulas: the rules of :func:`_implies_steps` driven with an explicit
    stack (any depth). Answers go into the shared cache, as with :func:`_implies`, and into a memo of this
    call (the shared cache may be cleared meanwhile); a small sub-question goes to :func:`implies`."""
    memo: dict[tuple[Formula, Formula], bool] = {}
    cache_get, memo_get = _implies_cache.get, memo.get
    stack: list = []
    key = (x, y)
    steps = _implies_steps(x, y)
    answer = None
    while True:
        try:
            question = steps.send(answer)
        except StopIteration as done:
            answer = done.value
            memo[key] = answer
            _remember(_implies_cache, key, answer)
            if not stack:
                return answer
            key, steps = stack.pop()
            continue
        a, b = question
        if a is b or a is FALSE or b is TRUE:
            answer = True
        elif a.props.isdisjoint(b.props):
            answer = False
        else:
            answer = cache_get(question)
            if answer is None:
                answer = memo_get(question)
                if answer is None:
                    if a.size + b.size <= RECURSION_NODES:
                        answer = implies(a, b)
                    else:  # a new frame, started by the next send(None)
                        stack.append((key, steps))
                        key, steps = question, _implies_steps(a, b)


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
        if f.size > RECURSION_NODES:
            return _simplify_iterative(f)
        r = _remember(_simplify_cache, f, _SIMPLE[f.op](*(simplify(a) for a in f.args)))
    return r


def _simplify_iterative(f: Formula) -> Formula:
    """:func:`simplify` bottom-up with an explicit stack (any depth)."""
    done: dict[Formula, Formula] = {}  # this call's results (the shared cache may be cleared meanwhile)
    stack = [f]
    while stack:
        g = stack[-1]
        if g in done:
            stack.pop()
            continue
        if g.op in ("true", "false", "prop"):
            done[g] = g
            stack.pop()
            continue
        r = _simplify_cache.get(g)
        if r is not None:
            done[g] = r
            stack.pop()
            continue
        todo = [a for a in g.args if a not in done]
        if todo:
            stack.extend(reversed(todo))
            continue
        stack.pop()
        done[g] = _remember(_simplify_cache, g, _SIMPLE[g.op](*(done[a] for a in g.args)))
    return done[f]


# -- progression ----------------------------------------------------------------------------------

def progress(formula: Formula, true_props: AbstractSet[str] | Iterable[str] = frozenset()) -> Formula:
    """Progress ``formula`` through one step at which exactly ``true_props`` hold.

    ``true_props`` is a set (or frozenset, or other iterable) of proposition names, e.g. ``{"a"}``; a
    bare string raises ``TypeError`` (``"ab"`` is not read as ``{"a", "b"}``). Raises
    :class:`CoSafeError` if progression has to negate something other than a proposition.
    """
    if isinstance(true_props, frozenset):
        sigma = true_props
    else:
        if isinstance(true_props, (str, bytes)):
            raise _bare_string("progress", true_props)
        sigma = frozenset(true_props)
    key = (formula, sigma)
    r = _progress_cache.get(key)
    if r is None:
        if not isinstance(formula, Formula):
            raise TypeError(f"progress() takes a Formula, got {type(formula).__name__}; use ltl.parse(text)")
        f = simplify(formula)
        r = _remember(_progress_cache, key, _prog(f, sigma) if f.size <= RECURSION_NODES else _prog_iterative(f, sigma))
    return r


def _bare_string(where: str, value) -> TypeError:
    return TypeError(
        f"{where}() takes the set of true propositions as a set or frozenset of proposition names, e.g. "
        f"{{'a'}} or frozenset({{'a', 'b'}}), not a bare {type(value).__name__} ({value!r} would be read as "
        "the set of its characters)"
    )


def _cosafe_error(f: Formula) -> CoSafeError:
    return CoSafeError(
        f"cannot progress the negation {f}: co-safe LTL negates only propositions; "
        "push the negation inward (e.g. !F a is G !a) before progressing"
    )


def _prog(f: Formula, s: frozenset) -> Formula:
    op = f.op
    if op == "true" or op == "false":
        return f
    if op == "prop":
        return TRUE if f.name in s else FALSE
    if op == "not":
        a = f.args[0]
        if a.op != "prop":
            raise _cosafe_error(f)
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


def _prog_iterative(f: Formula, s: frozenset) -> Formula:
    """:func:`_prog` bottom-up with an explicit stack (any depth). Operands are visited in the order
    :func:`_prog` visits them, so the same negation is reported if several break co-safety."""
    done: dict[Formula, Formula] = {}
    stack: list[tuple[Formula, bool]] = [(f, False)]
    while stack:
        g, operands_done = stack.pop()
        op = g.op
        if operands_done:
            if op == "and":
                done[g] = and_(done[g.args[0]], done[g.args[1]])
            elif op == "or":
                done[g] = or_(done[g.args[0]], done[g.args[1]])
            elif op == "eventually":
                done[g] = or_(done[g.args[0]], g)
            elif op == "always":
                done[g] = and_(done[g.args[0]], g)
            else:  # until
                a, b = g.args
                done[g] = or_(done[b], and_(done[a], g))
            continue
        if g in done:
            continue
        if op == "true" or op == "false":
            done[g] = g
        elif op == "prop":
            done[g] = TRUE if g.name in s else FALSE
        elif op == "not":
            a = g.args[0]
            if a.op != "prop":
                raise _cosafe_error(g)
            done[g] = FALSE if a.name in s else TRUE
        elif op == "next":
            done[g] = g.args[0]
        else:
            stack.append((g, True))
            if op == "until":  # _prog progresses b, then a
                stack.append((g.args[0], False))
                stack.append((g.args[1], False))
            else:
                stack.extend((a, False) for a in reversed(g.args))
    return done[f]


def progress_trace(formula: Formula, trace: Iterable[AbstractSet[str]]) -> Formula:
    """Progress through each step of ``trace`` in turn (stops early once a constant is reached).

    ``trace`` is an iterable of sets of true propositions (``[{"a"}, set(), {"b"}]``); a bare string as
    the trace, or as a step progressed through, raises ``TypeError`` (as in :func:`progress`)."""
    if isinstance(trace, (str, bytes)):
        raise TypeError(
            f"progress_trace() takes a sequence of sets of true propositions, e.g. [{{'a'}}, set()], not a "
            f"bare {type(trace).__name__} ({trace!r})"
        )
    for sigma in trace:
        if formula.is_constant:
            break
        if isinstance(sigma, (str, bytes)):
            raise _bare_string("progress_trace", sigma)
        formula = progress(formula, sigma)
    return formula
