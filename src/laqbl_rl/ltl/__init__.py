"""Co-safe LTL core: formulas, parser, progression and task samplers (pure Python, no torch).

>>> from laqbl_rl.ltl import parse, progress
>>> phi = parse("F(a & F b) | F(c & F d)")
>>> str(progress(phi, {"a"}))
'F b | F (c & F d)'
"""

from .formula import (
    FALSE,
    TRUE,
    Formula,
    always,
    conj,
    disj,
    eventually,
    from_tuple,
    neg,
    next_,
    prop,
    to_tuple,
    until,
)
from .progression import CoSafeError, implies, progress, progress_trace, simplify
from .syntax import LTLSyntaxError, parse, to_text

__all__ = [
    "FALSE",
    "TRUE",
    "CoSafeError",
    "Formula",
    "LTLSyntaxError",
    "always",
    "conj",
    "disj",
    "eventually",
    "from_tuple",
    "implies",
    "neg",
    "next_",
    "parse",
    "progress",
    "progress_trace",
    "prop",
    "simplify",
    "to_text",
    "to_tuple",
    "until",
]
