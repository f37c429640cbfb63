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

Parser and printer use explicit stacks, not recursion: any nesting depth and any number of operands
parse and print, and ``parse(str(f)) is f`` for every formula.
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


class _Paren:
    """Marker on the parser's stack for an open parenthesis."""


_OPEN = _Paren()
_OPERAND = "a proposition, 'true', 'false', '(' or a unary operator (! X F G)"
# binary operator token -> (precedence, constructor); U is right-associative, & and | left-associative
_BINARY = {("punct", "|"): (1, disj), ("punct", "&"): (2, conj), ("kw", "U"): (3, until)}
_UNTIL_PREC = 3
_CONSTANTS = {"true": TRUE, "True": TRUE, "false": FALSE, "False": FALSE}


def _fail(text: str, tok: tuple[str, str, int], expected: str):
    kind, value, pos = tok
    found = "end of input" if kind == "end" else repr(value)
    raise LTLSyntaxError(text, pos, expected, found)


def _parse(text: str, toks: list[tuple[str, str, int]]) -> Formula:
    """Shift-reduce parse of the grammar in the module docstring with an explicit stack (no recursion, so
    any nesting depth and any number of operands parse). Stack entries: a unary constructor (pending
    ``! X F G``), :data:`_OPEN` (a pending ``(``), or ``(precedence, constructor, left operand)``."""
    if toks[0][0] == "end":
        _fail(text, toks[0], "a formula")
    stack: list = []
    i = 0
    while True:
        # -- an operand: unary operators and '(' are pushed, then an atom
        tok = toks[i]
        kind, value = tok[0], tok[1]
        while (kind == "punct" and value in "!(") or (kind == "kw" and value in _UNARY):
            stack.append(_OPEN if value == "(" else _UNARY[value])
            i += 1
            tok = toks[i]
            kind, value = tok[0], tok[1]
        if kind == "name":
            f = prop(value)
        elif kind == "kw" and value in _CONSTANTS:
            f = _CONSTANTS[value]
        else:
            _fail(text, tok, _OPERAND)
        i += 1
        # -- after an operand: apply pending unary operators, reduce, then shift a binary operator, close a
        #    parenthesis (and go on after the parenthesised operand) or end
        while True:
            while stack and callable(stack[-1]):
                f = stack.pop()(f)
            tok = toks[i]
            binary = _BINARY.get(tok[:2])
            prec = binary[0] if binary is not None else 0
            while stack and stack[-1].__class__ is tuple:
                top_prec = stack[-1][0]
                if top_prec < prec or (top_prec == prec == _UNTIL_PREC):
                    break
                _, build, left = stack.pop()
                f = build(left, f)
            if binary is not None:
                stack.append((prec, binary[1], f))
                i += 1
                break
            if stack:  # an open parenthesis is on top
                if tok[:2] != ("punct", ")"):
                    _fail(text, tok, "')'")
                stack.pop()
                i += 1
                continue
            if tok[0] != "end":
                _fail(text, tok, "'&', '|', 'U' or end of input")
            return f


def parse(text: str) -> Formula:
    """Parse infix LTL text (module docstring has the grammar). Raises :class:`LTLSyntaxError`."""
    if not isinstance(text, str):
        raise TypeError(f"parse() takes a string, got {type(text).__name__}")
    return _parse(text, _tokenize(text))


# Precedence levels used by the printer (higher binds tighter).
_PREC = {"or": 1, "and": 2, "until": 3, "not": 4, "next": 4, "eventually": 4, "always": 4}
_SYMBOL = {"or": "|", "and": "&", "until": "U", "not": "!", "next": "X", "eventually": "F", "always": "G"}
_ATOM = 5


def _prec(f: Formula) -> int:
    return _PREC.get(f.op, _ATOM)


#: subformulas of up to this many nodes keep their printed text (``Formula._text``) when a larger formula is
#: printed; larger ones are printed again when asked for (so a wide formula's text is not stored once per
#: prefix: memory stays linear in its size).
_CACHE_NODES = 256


def _known(g: Formula) -> str | None:
    """``g``'s text if it is already known (a leaf, or printed before), else ``None``."""
    t = g._text
    if t is None:
        op = g.op
        if op == "prop":
            return g.name
        if op == "true" or op == "false":
            return op
    return t


def to_text(f: Formula) -> str:
    """Write ``f`` with the fewest parentheses that :func:`parse` reads back to the same formula.

    The operand of a unary operator is parenthesised unless it is unary or atomic; the left operand of
    ``U`` unless it is unary or atomic, its right operand if it binds looser than ``U``; the left operand
    of ``&``/``|`` if it binds looser, the right operand unless it binds tighter. Any depth and width
    print (explicit stack, no recursion)."""
    op = f.op
    if op == "true" or op == "false":
        return op
    if op == "prop":
        return f.name
    # fast path: the operands' texts are known (a new formula built on printed ones, e.g. by progression)
    p = _PREC[op]
    args = f.args
    if len(args) == 1:
        inner = _known(args[0])
        if inner is not None:
            if _prec(args[0]) < p:
                inner = f"({inner})"
            return f"!{inner}" if op == "not" else f"{_SYMBOL[op]} {inner}"
    else:
        left, right = args
        lt = _known(left)
        rt = _known(right)
        if lt is not None and rt is not None:
            if op == "until":  # right-associative
                lp, rp = p + 1, p
            else:
                lp, rp = p, p + 1
            if _prec(left) < lp:
                lt = f"({lt})"
            if _prec(right) < rp:
                rt = f"({rt})"
            return f"{lt} {_SYMBOL[op]} {rt}"
    return _render(f)


def _push_operand(stack: list, g: Formula, min_prec: int) -> None:
    if _prec(g) >= min_prec:
        stack.append(g)
    else:
        stack.append(")")
        stack.append(g)
        stack.append("(")


def _render(f: Formula) -> str:
    """:func:`to_text` with an explicit stack. Work items: a formula to write, a string to emit, or
    ``(start, g)``: ``g``'s text is ``out[start:]``, joined and remembered (small ``g`` only)."""
    out: list[str] = []
    stack: list = [f]
    setattr_ = object.__setattr__
    while stack:
        item = stack.pop()
        cls = item.__class__
        if cls is str:
            out.append(item)
            continue
        if cls is tuple:
            start, g = item
            t = "".join(out[start:])
            del out[start:]
            out.append(t)
            setattr_(g, "_text", t)
            continue
        g = item
        t = _known(g)
        if t is not None:
            out.append(t)
            continue
        if g.size <= _CACHE_NODES:
            stack.append((len(out), g))
        op = g.op
        p = _PREC[op]
        args = g.args
        if len(args) == 1:
            out.append("!" if op == "not" else _SYMBOL[op] + " ")
            _push_operand(stack, args[0], p)
        elif op == "until":  # right-associative
            _push_operand(stack, args[1], p)
            stack.append(" U ")
            _push_operand(stack, args[0], p + 1)
        else:
            _push_operand(stack, args[1], p + 1)
            stack.append(f" {_SYMBOL[op]} ")
            _push_operand(stack, args[0], p)
    return "".join(out)
