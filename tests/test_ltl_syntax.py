"""Unit tests of the LTL infix syntax and formula representation (``laqbl_rl.ltl.syntax`` / ``formula``).

Covers: operator precedence and associativity (checked through ``to_tuple()``), proposition names and
constants, hash-consing (identity of structurally equal formulas, pickling, copying), the ``str``/``parse``
round trip on tricky parenthesisations, ``LTLSyntaxError`` positions and messages, LTL2Action prefix
tuples (``from_tuple``/``to_tuple``), and that ``import laqbl_rl.ltl`` does not pull in torch.
"""

from __future__ import annotations

import copy
import pickle
import subprocess
import sys

import pytest

from laqbl_rl.ltl import (
    FALSE,
    TRUE,
    Formula,
    LTLSyntaxError,
    always,
    conj,
    disj,
    eventually,
    from_tuple,
    neg,
    next_,
    parse,
    prop,
    to_text,
    to_tuple,
    until,
)

a, b, c, d = (prop(n) for n in "abcd")


# -- precedence and associativity ------------------------------------------------------------------

@pytest.mark.parametrize(
    "text, expected",
    [
        # unary > U > & > |
        ("!a U b & c | d", ("or", ("and", ("until", ("not", "a"), "b"), "c"), "d")),
        ("a | b & c", ("or", "a", ("and", "b", "c"))),
        ("a & b | c", ("or", ("and", "a", "b"), "c")),
        ("a & b U c", ("and", "a", ("until", "b", "c"))),
        ("a U b & c", ("and", ("until", "a", "b"), "c")),
        ("a | b U c", ("or", "a", ("until", "b", "c"))),
        ("X a U b", ("until", ("next", "a"), "b")),
        ("a U F b", ("until", "a", ("eventually", "b"))),
        ("G a & F b", ("and", ("always", "a"), ("eventually", "b"))),
        ("!a & !b", ("and", ("not", "a"), ("not", "b"))),
        ("F G a", ("eventually", ("always", "a"))),
        ("! X F G a", ("not", ("next", ("eventually", ("always", "a"))))),
        ("!!a", ("not", ("not", "a"))),
        # & and | are left-associative
        ("a & b & c", ("and", ("and", "a", "b"), "c")),
        ("a | b | c", ("or", ("or", "a", "b"), "c")),
        ("a & b & c & d", ("and", ("and", ("and", "a", "b"), "c"), "d")),
        # U is right-associative
        ("a U b U c", ("until", "a", ("until", "b", "c"))),
        ("a U b U c U d", ("until", "a", ("until", "b", ("until", "c", "d")))),
        # parentheses override
        ("(a | b) & c", ("and", ("or", "a", "b"), "c")),
        ("a & (b & c)", ("and", "a", ("and", "b", "c"))),
        ("(a U b) U c", ("until", ("until", "a", "b"), "c")),
        ("X (a U b)", ("next", ("until", "a", "b"))),
        ("!(a & b)", ("not", ("and", "a", "b"))),
        ("((a))", "a"),
        # white space is optional around punctuation, required between words
        ("F(a&F b)|F(c&F d)", ("or", ("eventually", ("and", "a", ("eventually", "b"))),
                               ("eventually", ("and", "c", ("eventually", "d"))))),
        ("  a\t&\nb  ", ("and", "a", "b")),
    ],
)
def test_precedence_and_associativity(text, expected):
    assert parse(text).to_tuple() == expected
    assert to_tuple(parse(text)) == expected


# -- propositions and constants --------------------------------------------------------------------

@pytest.mark.parametrize("name", ["door_open", "key2", "_x", "A", "aB_9", "Fa", "Xb", "Ga", "Ua", "trueish",
                                  "false_alarm", "TRUE", "FALSE"])
def test_multi_character_proposition_names(name):
    f = parse(name)
    assert f.op == "prop"
    assert f.name == name
    assert f is prop(name)
    assert f.to_tuple() == name
    assert f.props == frozenset({name})


def test_keyword_prefixed_names_are_not_operators():
    # "Fa" is a proposition, "F a" is eventually a.
    assert parse("Fa").to_tuple() == "Fa"
    assert parse("F a").to_tuple() == ("eventually", "a")
    assert parse("Fa U Gb").to_tuple() == ("until", "Fa", "Gb")
    assert parse("F(a)").to_tuple() == ("eventually", "a")


def test_names_in_compound_formula():
    f = parse("!door_open U (key2 & F door_open)")
    assert f.to_tuple() == ("until", ("not", "door_open"), ("and", "key2", ("eventually", "door_open")))
    assert f.props == frozenset({"door_open", "key2"})


def test_true_false():
    assert parse("true") is TRUE
    assert parse("false") is FALSE
    assert TRUE.to_tuple() == "True"
    assert FALSE.to_tuple() == "False"
    assert TRUE.is_constant and FALSE.is_constant
    assert not prop("a").is_constant
    assert parse("true & false | a").to_tuple() == ("or", ("and", "True", "False"), "a")
    assert str(TRUE) == "true" and str(FALSE) == "false"
    assert parse("true").props == frozenset()


@pytest.mark.parametrize("bad", ["true", "false", "X", "F", "G", "U", "True", "False", "", "1a", "a-b", "a b",
                                 "é"])
def test_prop_rejects_invalid_names(bad):
    with pytest.raises(ValueError):
        prop(bad)


def test_constructors_reject_non_formulas():
    with pytest.raises(TypeError):
        conj(a, "b")
    with pytest.raises(TypeError):
        neg("a")
    with pytest.raises(TypeError):
        parse(None)


def test_formula_is_immutable_and_not_instantiable():
    f = parse("a & b")
    with pytest.raises(AttributeError):
        f.op = "or"
    with pytest.raises(TypeError):
        Formula()


def test_size_and_subformulas():
    f = parse("a U (b & X c)")
    assert f.size == 6
    assert [g.to_tuple() for g in f.subformulas()] == [
        ("until", "a", ("and", "b", ("next", "c"))),
        "a",
        ("and", "b", ("next", "c")),
        "b",
        ("next", "c"),
        "c",
    ]


# -- hash-consing ----------------------------------------------------------------------------------

@pytest.mark.parametrize("text", ["a", "true", "F(a & F b) | F(c & F d)", "!a U b", "X X G a"])
def test_parse_is_hash_consed(text):
    assert parse(text) is parse(text)


def test_structurally_equal_formulas_are_identical():
    built = disj(eventually(conj(a, eventually(b))), eventually(conj(c, eventually(d))))
    assert parse("F(a & F b) | F(c & F d)") is built
    assert parse("(a | b) & c") is conj(disj(a, b), c)
    assert parse("a U b U c") is until(a, until(b, c))
    assert parse("!X a") is neg(next_(a))
    assert parse("G a") is always(a)
    assert from_tuple(("until", ("not", "a"), "b")) is parse("!a U b")
    # different structure, different object
    assert parse("a & b") is not parse("b & a")
    assert parse("(a & b) & c") is not parse("a & (b & c)")
    # equality is identity, hashing agrees
    assert parse("a & b") == conj(a, b)
    assert parse("a & b") != parse("a | b")
    assert hash(parse("a & b")) == hash(conj(a, b))
    assert len({parse("a & b"), conj(a, b), from_tuple(("and", "a", "b"))}) == 1


@pytest.mark.parametrize("text", ["a", "true", "false", "F(a & F b) | F(c & F d)", "!a U (b U c)", "X (a | G b)"])
def test_pickle_returns_identical_object(text):
    f = parse(text)
    for protocol in range(pickle.HIGHEST_PROTOCOL + 1):
        assert pickle.loads(pickle.dumps(f, protocol=protocol)) is f
    # also inside containers
    assert pickle.loads(pickle.dumps([f, (f, {"k": f})]))[1][1]["k"] is f


def test_copy_returns_identical_object():
    f = parse("a U (b & F c)")
    assert copy.copy(f) is f
    assert copy.deepcopy(f) is f
    assert copy.deepcopy({"x": [f]})["x"][0] is f


# -- str / parse round trip ------------------------------------------------------------------------

@pytest.mark.parametrize(
    "text",
    [
        "(a | b) & c",
        "a | (b | c)",
        "a & (b & c)",
        "(a & b) & c",
        "(a U b) U c",
        "a U (b U c)",
        "!(a & b)",
        "!(a U b)",
        "!!a",
        "!X a",
        "X (a U b)",
        "X a U b",
        "F G a",
        "G (a | b)",
        "(a | b) U c",
        "a U (b | c)",
        "a U b & c",
        "a U (b & c)",
        "(a | b) & (c | d)",
        "a & b | c & d",
        "!a U b & c | d",
        "F(a & F b) | F(c & F d)",
        "true U false",
        "X true & !false",
        "door_open U (key2 & F door_open)",
    ],
)
def test_str_round_trip(text):
    f = parse(text)
    s = str(f)
    assert s == to_text(f)
    assert parse(s) is f
    assert str(parse(s)) == s  # printing is canonical


@pytest.mark.parametrize(
    "text, printed",
    [
        ("(a | b) & c", "(a | b) & c"),
        ("a | (b | c)", "a | (b | c)"),
        ("((a | b) | c)", "a | b | c"),
        ("(a U b) U c", "(a U b) U c"),
        ("a U (b U c)", "a U b U c"),
        ("!(a & b)", "!(a & b)"),
        ("X (a U b)", "X (a U b)"),
        ("F G a", "F G a"),
        ("(!a) U b", "!a U b"),
        ("F(a & F b) | F(c & F d)", "F (a & F b) | F (c & F d)"),
    ],
)
def test_printer_uses_few_parentheses(text, printed):
    assert str(parse(text)) == printed
    assert repr(parse(text)) == f"Formula({printed!r})"


# -- syntax errors ---------------------------------------------------------------------------------

@pytest.mark.parametrize(
    "text, position, expected_fragment, found",
    [
        ("a &", 3, "a proposition", "end of input"),
        ("a |", 3, "a proposition", "end of input"),
        ("(a | b", 6, "')'", "end of input"),
        ("a b", 2, "'&', '|', 'U' or end of input", "'b'"),
        ("a $ b", 2, "a proposition, an operator or a parenthesis", "'$'"),
        ("", 0, "a formula", "end of input"),
        ("   ", 3, "a formula", "end of input"),
        ("U a", 0, "a proposition", "'U'"),
        ("a U", 3, "a proposition", "end of input"),
        ("a)", 1, "'&', '|', 'U' or end of input", "')'"),
        ("()", 1, "a proposition", "')'"),
        ("a & & b", 4, "a proposition", "'&'"),
        ("F", 1, "a proposition", "end of input"),
        ("a & (b | c))", 11, "end of input", "')'"),
    ],
)
def test_syntax_error_position_and_message(text, position, expected_fragment, found):
    with pytest.raises(LTLSyntaxError) as info:
        parse(text)
    err = info.value
    assert isinstance(err, ValueError)
    assert err.position == position
    assert err.text == text
    assert expected_fragment in err.expected
    assert err.found == found
    msg = str(err)
    assert f"position {position}" in msg
    assert f"expected {err.expected}" in msg
    assert f"found {found}" in msg
    # the message shows the text with a caret under the offending character
    assert msg.splitlines()[-1] == "  " + " " * position + "^"


def test_syntax_error_for_operand_missing_says_what_was_expected():
    with pytest.raises(LTLSyntaxError) as info:
        parse("a &")
    # the message names the things that could have started an operand
    for what in ("proposition", "'true'", "'false'", "'('"):
        assert what in str(info.value)


@pytest.mark.parametrize("text, position", [("a & caf\u00e9", 7), ("a\u00b2", 1), ("\u00e9", 0)])
def test_non_ascii_names_are_syntax_errors(text, position):
    # names are ASCII only (PROPOSITION_NAME); a non-ASCII character is an LTLSyntaxError at that character
    with pytest.raises(LTLSyntaxError) as info:
        parse(text)
    assert info.value.position == position


def test_ltl2action_constant_spelling_parses_as_constants():
    # LTL2Action writes the constants True/False; parse reads them as the constants, never as propositions
    assert parse("True") is TRUE
    assert parse("a & False") is conj(prop("a"), FALSE)


# -- LTL2Action prefix tuples ----------------------------------------------------------------------

@pytest.mark.parametrize(
    "t, text",
    [
        ("a", "a"),
        ("True", "true"),
        ("False", "false"),
        (("not", "a"), "!a"),
        (("and", "a", ("eventually", "b")), "a & F b"),
        (("or", "True", "False"), "true | false"),
        (("until", ("not", "a"), "b"), "!a U b"),
        (("next", ("always", "c")), "X G c"),
        (("until", "True", ("and", "a", "False")), "true U (a & false)"),
        (("eventually", ("and", "a", ("eventually", ("and", "b", ("eventually", "c"))))), "F (a & F (b & F c))"),
    ],
)
def test_from_tuple_to_tuple(t, text):
    f = from_tuple(t)
    assert f is parse(text)
    assert f.to_tuple() == t
    assert from_tuple(f.to_tuple()) is f


def test_from_tuple_accepts_lowercase_constants_lists_and_formulas():
    assert from_tuple("true") is TRUE
    assert from_tuple("false") is FALSE
    assert from_tuple(["and", "a", ["not", "b"]]) is parse("a & !b")
    f = parse("a U b")
    assert from_tuple(f) is f
    assert from_tuple(("or", f, "c")) is parse("(a U b) | c")


@pytest.mark.parametrize("t", [("foo", "a"), ("implies", "a", "b"), ("prop", "a"), ("AND", "a", "b"), ("true",)])
def test_from_tuple_unknown_operator(t):
    with pytest.raises(ValueError, match="unknown operator"):
        from_tuple(t)


@pytest.mark.parametrize(
    "t",
    [("not",), ("not", "a", "b"), ("and", "a"), ("and", "a", "b", "c"), ("until", "a"), ("next",),
     ("eventually", "a", "b"), ("always",)],
)
def test_from_tuple_wrong_arity(t):
    with pytest.raises(ValueError, match="argument"):
        from_tuple(t)


@pytest.mark.parametrize("t", [(), 3, None, (1, "a"), ("not", 3)])
def test_from_tuple_garbage(t):
    with pytest.raises(ValueError):
        from_tuple(t)


def test_from_tuple_invalid_proposition_name():
    with pytest.raises(ValueError, match="invalid proposition name"):
        from_tuple(("and", "a", "X"))


# -- no torch --------------------------------------------------------------------------------------

def test_import_does_not_import_torch():
    code = "import laqbl_rl.ltl, sys; assert 'torch' not in sys.modules, 'laqbl_rl.ltl imported torch'"
    proc = subprocess.run([sys.executable, "-c", code], check=False, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
