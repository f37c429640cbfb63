"""Infix syntax for LTL formulas: :func:`parse` and its inverse :func:`to_text`.

Grammar, loosest binding first (``|`` and ``&`` are left-associative, ``U`` is right-associative)::

    or     := and ( '|' and )*
    and    := until ( '&' until )*
    until  := unary ( 'U' until )?
    unary  := '!' unary | 'X' unary | 'F' unary | 'G' unary | atom
    atom   := 'true' | 'false' | NAME | '(' or ')'

So unary operators bind tightest, then ``U``, then ``&``, then ``|``: ``!a U b & c | d`` reads as
``(((!a) U b) & c) | d``, and ``a U b U c`` as ``a U (b U c)``. ``NAME`` is ``[A-Za-z_][A-Za-z0-9_]*``
(ASCII only) except the keywords ``true false X F G U`` (``True``/``False``, LTL2Action's spelling,
also read as the constants); keywords and names must be separated by white space or
parentheses (``Fa`` is the proposition ``Fa``, ``F a`` is *eventually a*).
"""

from __future__ import annotations

from .formula import FALSE, TRUE, Formula, always, conj, disj, eventually, neg, next_, prop, until

__all__ = ["LTLSyntaxError", "parse", "to_text"]


class LTLSyntaxError(ValueError):
    """A formula's text could not be parsed. ``position`` is the 0-based character offset."""

    def __init__(self, text: str, position: int, expected: str, found: str):
        self.text = text
        self.position = position
        self.expected = expected
        self.found = found
        pointer = " " * position + "^"
        super().__init__(
            f"LTL syntax error at position {position}: expected {expected}, found {found}\n  {text}\n  {pointer}"
        )


_UNARY = {"!": neg, "X": next_, "F": eventually, "G": always}
_KEYWORDS = {"true", "false", "True", "False", "X", "F", "G", "U"}
_NAME_START = set("ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz_")
_NAME_CHARS = _NAME_START | set("0123456789")
_PUNCT = set("!&|()")


def _tokenize(text: str) -> list[tuple[str, str, int]]:
    """Tokens as (kind, value, position); kind is 'name', 'kw', 'punct' or 'end'."""
    toks = []
    i, n = 0, len(text)
    while i < n:
        c = text[i]
        if c.isspace():
            i += 1
        elif c in _PUNCT:
            toks.append(("punct", c, i))
            i += 1
        elif c in _NAME_START:
            j = i + 1
            while j < n and text[j] in _NAME_CHARS:
                j += 1
            word = text[i:j]
            toks.append(("kw" if word in _KEYWORDS else "name", word, i))
            i = j
        else:
            raise LTLSyntaxError(text, i, "a proposition, an operator or a parenthesis", f"{c!r}")
    toks.append(("end", "", n))
    return toks


class _Parser:
    def __init__(self, text: str):
        self.text = text
        self.toks = _tokenize(text)
        self.i = 0

    def peek(self):
        return self.toks[self.i]

    def take(self):
        t = self.toks[self.i]
        self.i += 1
        return t

    def fail(self, expected: str):
        kind, value, pos = self.peek()
        found = "end of input" if kind == "end" else repr(value)
        raise LTLSyntaxError(self.text, pos, expected, found)

    def parse(self) -> Formula:
        if self.peek()[0] == "end":
            self.fail("a formula")
        f = self.or_()
        if self.peek()[0] != "end":
            self.fail("'&', '|', 'U' or end of input")
        return f

    def or_(self) -> Formula:
        f = self.and_()
        while self.peek()[1] == "|" and self.peek()[0] == "punct":
            self.take()
            f = disj(f, self.and_())
        return f

    def and_(self) -> Formula:
        f = self.until()
        while self.peek()[1] == "&" and self.peek()[0] == "punct":
            self.take()
            f = conj(f, self.until())
        return f

    def until(self) -> Formula:
        f = self.unary()
        if self.peek() [:2] == ("kw", "U"):
            self.take()
            f = until(f, self.until())
        return f

    def unary(self) -> Formula:
        kind, value, _ = self.peek()
        if (kind == "punct" and value == "!") or (kind == "kw" and value in _UNARY):
            self.take()
            return _UNARY[value](self.unary())
        return self.atom()

    def atom(self) -> Formula:
        kind, value, _ = self.peek()
        if kind == "name":
            self.take()
            return prop(value)
        if kind == "kw" and value in ("true", "false", "True", "False"):
            self.take()
            return TRUE if value in ("true", "True") else FALSE
        if kind == "punct" and value == "(":
            self.take()
            f = self.or_()
            if self.peek()[:2] != ("punct", ")"):
                self.fail("')'")
            self.take()
            return f
        self.fail("a proposition, 'true', 'false', '(' or a unary operator (! X F G)")


def parse(text: str) -> Formula:
    """Parse infix LTL text (module docstring has the grammar). Raises :class:`LTLSyntaxError`."""
    if not isinstance(text, str):
        raise TypeError(f"parse() takes a string, got {type(text).__name__}")
    return _Parser(text).parse()


# Precedence levels used by the printer (higher binds tighter).
_PREC = {"or": 1, "and": 2, "until": 3, "not": 4, "next": 4, "eventually": 4, "always": 4}
_SYMBOL = {"or": "|", "and": "&", "until": "U", "not": "!", "next": "X", "eventually": "F", "always": "G"}
_ATOM = 5


def _prec(f: Formula) -> int:
    return _PREC.get(f.op, _ATOM)


def _wrap(f: Formula, min_prec: int) -> str:
    s = str(f)  # cached per formula
    return s if _prec(f) >= min_prec else f"({s})"


def to_text(f: Formula) -> str:
    """Write ``f`` with the fewest parentheses that :func:`parse` reads back to the same formula."""
    op = f.op
    if op == "true" or op == "false":
        return op
    if op == "prop":
        return f.name
    p = _PREC[op]
    if len(f.args) == 1:
        inner = _wrap(f.args[0], p)
        return f"!{inner}" if op == "not" else f"{_SYMBOL[op]} {inner}"
    left, right = f.args
    if op == "until":  # right-associative
        return f"{_wrap(left, p + 1)} U {_wrap(right, p)}"
    return f"{_wrap(left, p)} {_SYMBOL[op]} {_wrap(right, p + 1)}"
