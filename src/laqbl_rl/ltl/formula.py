"""Immutable, hash-consed co-safe LTL formulas (paper Section III.A).

Every formula is built through the interning table in this module, so two structurally equal formulas
are the *same object*: equality is identity and hashing is O(1) (``object.__hash__``). This is what
makes progression memoisation and belief merging (paper Eq. 2, "identical results merge") cheap.

Operators: ``true``, ``false``, proposition (any identifier, multi-character names allowed), ``!`` (not),
``&`` (and), ``|`` (or), ``X`` (next), ``F`` (eventually), ``G`` (always), ``U`` (until).
"""

from __future__ import annotations

import re
import reprlib
import weakref
from collections.abc import Iterator

__all__ = [
    "FALSE",
    "OPERATORS",
    "PROPOSITION_NAME",
    "TRUE",
    "Formula",
    "always",
    "conj",
    "disj",
    "eventually",
    "neg",
    "next_",
    "prop",
    "until",
]

#: operator name -> arity; ``prop`` carries a name instead of arguments.
OPERATORS = {
    "true": 0,
    "false": 0,
    "prop": 0,
    "not": 1,
    "and": 2,
    "or": 2,
    "next": 1,
    "eventually": 1,
    "always": 1,
    "until": 2,
}

#: what a proposition name may look like: a letter or underscore, then letters, digits, underscores;
#: the keywords of the syntax (``true``, ``false``, ``X``, ``F``, ``G``, ``U``) are reserved.
PROPOSITION_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
RESERVED = frozenset({"true", "false", "X", "F", "G", "U", "True", "False"})

# Weak values: a formula nobody holds is forgotten. A key holds the ids of the arguments, which the
# (live) formula keeps alive, so an id is never reused while its entry exists.
_TABLE: weakref.WeakValueDictionary[tuple, Formula] = weakref.WeakValueDictionary()
_NO_PROPS: frozenset[str] = frozenset()


class Formula:
    """One node of an LTL syntax tree. Do not instantiate directly: use the constructors below.

    Attributes:
        op: one of :data:`OPERATORS`.
        args: the operand formulas (empty for constants and propositions).
        name: the proposition's name (``None`` for other operators).
        size: number of nodes of the syntax tree.
        props: the set of proposition names that occur in it.
    """

    __slots__ = ("__weakref__", "_text", "args", "name", "op", "props", "size")

    op: str
    args: tuple[Formula, ...]
    name: str | None
    size: int
    props: frozenset[str]

    def __new__(cls, *a, **k):  # pragma: no cover - guard
        raise TypeError("build formulas with laqbl_rl.ltl.parse or the constructors (prop, conj, ...)")

    @classmethod
    def _make(cls, op: str, args: tuple[Formula, ...] = (), name: str | None = None) -> Formula:
        key = (op, name, *map(id, args))
        f = _TABLE.get(key)
        if f is None:
            f = object.__new__(cls)
            object.__setattr__(f, "op", op)
            object.__setattr__(f, "args", args)
            object.__setattr__(f, "name", name)
            if not args:
                object.__setattr__(f, "size", 1)
                object.__setattr__(f, "props", frozenset((name,)) if op == "prop" else _NO_PROPS)
            elif len(args) == 1:  # shares its operand's set
                object.__setattr__(f, "size", 1 + args[0].size)
                object.__setattr__(f, "props", args[0].props)
            else:  # shares an operand's set that holds the other's
                x, y = args
                object.__setattr__(f, "size", 1 + x.size + y.size)
                px, py = x.props, y.props
                object.__setattr__(f, "props", px if py <= px else py if px <= py else px | py)
            object.__setattr__(f, "_text", None)
            _TABLE[key] = f
        return f

    def __setattr__(self, key, value):
        raise AttributeError("Formula is immutable")

    # Structural equality is identity thanks to hash-consing; keep object's eq/hash.
    def __reduce__(self):
        # the text, not the prefix tuple: a flat string pickles at any nesting depth (the pickler recurses
        # into nested tuples), and ``parse`` reads it back to this very object
        return (_rebuild, (str(self),))

    def __copy__(self):
        return self

    def __deepcopy__(self, memo):
        return self

    def __repr__(self) -> str:
        return f"Formula({str(self)!r})"

    def __str__(self) -> str:
        text = self._text
        if text is None:  # computed once per formula (used as a sort key on the hot path)
            from .syntax import to_text

            text = to_text(self)
            object.__setattr__(self, "_text", text)
        return text

    # -- conversions ---------------------------------------------------------------------------------
    def to_tuple(self):
        """LTL2Action's prefix tuple: ``('until', ('not', 'a'), 'b')``; constants ``'True'``/``'False'``.

        Built with an explicit stack, so any depth converts (a shared subformula gives one shared tuple)."""
        leaf = _leaf_tuple(self)
        if leaf is not None:
            return leaf
        done: dict[Formula, object] = {}
        stack = [self]
        while stack:
            f = stack[-1]
            if f in done:
                stack.pop()
                continue
            leaf = _leaf_tuple(f)
            if leaf is not None:
                done[f] = leaf
                stack.pop()
                continue
            todo = [a for a in f.args if a not in done]
            if todo:
                stack.extend(todo)
                continue
            stack.pop()
            done[f] = (f.op, *(done[a] for a in f.args))
        return done[self]

    @property
    def is_constant(self) -> bool:
        return self.op in ("true", "false")

    def subformulas(self) -> Iterator[Formula]:
        """Pre-order traversal (root first, then arguments left to right)."""
        stack = [self]
        while stack:
            f = stack.pop()
            yield f
            stack.extend(reversed(f.args))


def _leaf_tuple(f: Formula):
    op = f.op
    if op == "prop":
        return f.name
    if op == "true":
        return "True"
    if op == "false":
        return "False"
    return None


def _rebuild(t) -> Formula:
    # pickles hold the formula's text; older pickles held its prefix tuple (a leaf tuple is a name or a
    # constant, which ``parse`` reads the same way)
    if isinstance(t, str):
        from .syntax import parse

        return parse(t)
    return from_tuple(t)


TRUE = Formula._make("true")
FALSE = Formula._make("false")


def prop(name: str) -> Formula:
    """A proposition. Raises ``ValueError`` for a name the parser could not read back."""
    if not isinstance(name, str) or not PROPOSITION_NAME.match(name) or name in RESERVED:
        raise ValueError(
            f"invalid proposition name {name!r}: use a letter or '_' followed by letters, digits or '_', "
            f"and none of the reserved words {sorted(RESERVED)}"
        )
    return Formula._make("prop", name=name)


def _check(*fs):
    for f in fs:
        if not isinstance(f, Formula):
            raise TypeError(f"expected a Formula, got {type(f).__name__}: {f!r}")


def neg(f: Formula) -> Formula:
    _check(f)
    return Formula._make("not", (f,))


def conj(a: Formula, b: Formula) -> Formula:
    _check(a, b)
    return Formula._make("and", (a, b))


def disj(a: Formula, b: Formula) -> Formula:
    _check(a, b)
    return Formula._make("or", (a, b))


def next_(f: Formula) -> Formula:
    _check(f)
    return Formula._make("next", (f,))


def eventually(f: Formula) -> Formula:
    _check(f)
    return Formula._make("eventually", (f,))


def always(f: Formula) -> Formula:
    _check(f)
    return Formula._make("always", (f,))


def until(a: Formula, b: Formula) -> Formula:
    _check(a, b)
    return Formula._make("until", (a, b))


_BUILD = {
    "not": neg,
    "and": conj,
    "or": disj,
    "next": next_,
    "eventually": eventually,
    "always": always,
    "until": until,
}


class _Apply:
    """Work item of :func:`from_tuple`: build ``op`` from the last ``arity`` values; ``ref`` is the id of the
    tuple or list being converted (to detect a list that contains itself)."""

    __slots__ = ("arity", "build", "ref")

    def __init__(self, build, arity: int, ref: int):
        self.build, self.arity, self.ref = build, arity, ref


def _show(t) -> str:
    try:
        return repr(t)
    except RecursionError:  # a very deeply nested tuple
        return reprlib.repr(t)


def from_tuple(t) -> Formula:
    """Convert LTL2Action's prefix tuples (``('and', 'a', ('eventually', 'b'))``) to a :class:`Formula`.

    Lists are read as tuples, and a :class:`Formula` inside stands for itself. Any depth converts
    (explicit stack); nodes are checked root first, operands left to right."""
    values: list[Formula] = []
    stack: list = [t]
    open_refs: set[int] = set()  # the tuples/lists being converted: one met again inside itself is a cycle
    while stack:
        item = stack.pop()
        if item.__class__ is _Apply:
            n = item.arity
            args = values[-n:]
            del values[-n:]
            values.append(item.build(*args))
            open_refs.discard(item.ref)
            continue
        if isinstance(item, Formula):
            values.append(item)
        elif isinstance(item, str):
            if item in ("True", "true"):
                values.append(TRUE)
            elif item in ("False", "false"):
                values.append(FALSE)
            else:
                values.append(prop(item))
        elif isinstance(item, (tuple, list)) and item and isinstance(item[0], str):
            op, *rest = item
            if op not in _BUILD:
                raise ValueError(f"unknown operator {op!r} in tuple {_show(item)}; known: {sorted(_BUILD)}")
            arity = OPERATORS[op]
            if len(rest) != arity:
                raise ValueError(f"operator {op!r} takes {arity} argument(s), got {len(rest)} in {_show(item)}")
            ref = id(item)
            if ref in open_refs:
                raise ValueError(f"cannot read a cyclic structure as an LTL2Action formula tuple: {_show(item)}")
            open_refs.add(ref)
            stack.append(_Apply(_BUILD[op], arity, ref))
            stack.extend(reversed(rest))
        else:
            raise ValueError(f"cannot read {_show(item)} as an LTL2Action formula tuple")
    return values[0]


def to_tuple(f: Formula):
    return f.to_tuple()
