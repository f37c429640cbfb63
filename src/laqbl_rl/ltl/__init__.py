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
    "Formula",
    "TRUE",
    "FALSE",
    "prop",
    "neg",
    "conj",
    "disj",
    "next_",
    "eventually",
    "always",
    "until",
    "from_tuple",
    "to_tuple",
    "parse",
    "to_text",
    "LTLSyntaxError",
    "progress",
    "progress_trace",
    "simplify",
    "implies",
    "CoSafeError",
]
