"""Immutable, hash-consed co-safe LTL formulas (paper Section III.A).

Every formula is built through the interning table in this module, so two structurally equal formulas
are the *same object*: equality is identity and hashing is O(1) (``object.__hash__``). This is what
makes progression memoisation and belief merging (paper Eq. 2, "identical results merge") cheap.

Operators: ``true``, ``false``, proposition (any identifier, multi-character names allowed), ``!`` (not),
``&`` (and), ``|`` (or), ``X`` (next), ``F`` (eventually), ``G`` (always), ``U`` (until).
"""

from __future__ import annotations

import re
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


class Formula:
    """One node of an LTL syntax tree. Do not instantiate directly: use the constructors below.

    Attributes:
        op: one of :data:`OPERATORS`.
        args: the operand formulas (empty for constants and propositions).
        name: the proposition's name (``None`` for other operators).
        size: number of nodes of the syntax tree.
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
            object.__setattr__(f, "size", 1 + sum(a.size for a in args))
            props = frozenset((name,)) if op == "prop" else frozenset().union(*(a.props for a in args))
            object.__setattr__(f, "props", props)
            object.__setattr__(f, "_text", None)
            _TABLE[key] = f
        return f

    def __setattr__(self, key, value):
        raise AttributeError("Formula is immutable")

    # Structural equality is identity thanks to hash-consing; keep object's eq/hash.
    def __reduce__(self):
        return (_rebuild, (self.to_tuple(),))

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
        """LTL2Action's prefix tuple: ``('until', ('not', 'a'), 'b')``; constants ``'True'``/``'False'``."""
        if self.op == "true":
            return "True"
        if self.op == "false":
            return "False"
        if self.op == "prop":
            return self.name
        return (self.op, *(a.to_tuple() for a in self.args))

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


def _rebuild(t) -> Formula:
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


def from_tuple(t) -> Formula:
    """Convert LTL2Action's prefix tuples (``('and', 'a', ('eventually', 'b'))``) to a :class:`Formula`."""
    if isinstance(t, Formula):
        return t
    if isinstance(t, str):
        if t in ("True", "true"):
            return TRUE
        if t in ("False", "false"):
            return FALSE
        return prop(t)
    if isinstance(t, (tuple, list)) and t and isinstance(t[0], str):
        op, *rest = t
        if op not in _BUILD:
            raise ValueError(f"unknown operator {op!r} in tuple {t!r}; known: {sorted(_BUILD)}")
        arity = OPERATORS[op]
        if len(rest) != arity:
            raise ValueError(f"operator {op!r} takes {arity} argument(s), got {len(rest)} in {t!r}")
        return _BUILD[op](*(from_tuple(x) for x in rest))
    raise ValueError(f"cannot read {t!r} as an LTL2Action formula tuple")


def to_tuple(f: Formula):
    return f.to_tuple()
