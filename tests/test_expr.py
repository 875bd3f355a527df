"""Tests of the safe expression reader :mod:`modelgen.model.expr`."""

from __future__ import annotations

import math
import string
import time

import pytest
import sympy as sp
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from modelgen.errors import ModelError
from modelgen.model import sym
from modelgen.model.expr import parse_expression, parse_number

DECLARED = [
    "x", "theta1", "theta2", "theta1_dot", "tau", "t", "m", "g", "l",
    "I", "E", "S", "N", "O", "Q", "beta", "gamma", "E_target",
]  # fmt: skip
NAMES = {n: sym.symbol(n) for n in DECLARED}
x, theta1, theta1_dot, tau, t = (NAMES[n] for n in ["x", "theta1", "theta1_dot", "tau", "t"])
WHERE = {"file": "model.yaml", "line": 7, "key": "forces.theta1"}
# Time limits are on CPU time, so that a loaded test machine does not make them flaky.


def parse(text, condition=False, names=NAMES):
    return parse_expression(text, names, condition=condition, **WHERE)


def refused(text, condition=False, names=NAMES) -> ModelError:
    """Assert ``text`` is refused with a located one-line ModelError within 2 s."""
    start = time.process_time()
    with pytest.raises(ModelError) as info:
        parse(text, condition, names)
    assert time.process_time() - start < 2.0
    err = info.value
    assert (err.file, err.line, err.key) == ("model.yaml", 7, "forces.theta1")
    assert "\n" not in err.message and err.message
    return err


# --- what is accepted ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    "text, expected",
    [
        ("x + 1", x + 1),
        ("x - theta1", x - theta1),
        ("2*x*theta1", 2 * x * theta1),
        ("x / theta1", x / theta1),
        ("1 + 2*x", 1 + 2 * x),
        ("(1 + 2)*x", 3 * x),
        ("x - theta1 - tau", x - theta1 - tau),
        ("x / theta1 / tau", x / (theta1 * tau)),
        ("-x**2", -(x**2)),
        ("(-x)**2", x**2),
        ("-x + +theta1", -x + theta1),
        ("- - x", x),
        ("x**2", x**2),
        ("x**-1", 1 / x),
        ("2**3**2", sp.Integer(512)),
        ("x**0.5", x ** sp.Float(0.5)),
        ("0.5*m*x**2", sp.Float(0.5) * NAMES["m"] * x**2),
        ("tau - 0.1*theta1_dot", tau - sp.Float(0.1) * theta1_dot),
        (" x\n  + 1 ", x + 1),
    ],
)
def test_arithmetic(text, expected):
    assert sp.simplify(parse(text) - expected) == 0
    assert parse(text) == expected


def test_numbers_are_exact():
    assert parse("22*pi/180") == sp.Rational(11, 90) * sp.pi
    assert parse("1/150") == sp.Rational(1, 150)
    assert parse("3") == sp.Integer(3) and isinstance(parse("3"), sp.Integer)
    assert parse("0.1") == sp.Float(0.1) and float(parse("0.1")) == 0.1
    assert parse("1e-3") == sp.Float(1e-3)
    assert parse(0.1) == sp.Float(0.1) and isinstance(parse(0.1), sp.Float)
    assert parse(4) == sp.Integer(4) and isinstance(parse(4), sp.Integer)
    assert parse("pi") is sp.pi


@pytest.mark.parametrize(
    "text, expected",
    [
        ("sin(x)", sp.sin(x)),
        ("cos(x)", sp.cos(x)),
        ("tan(x)", sp.tan(x)),
        ("asin(x)", sp.asin(x)),
        ("acos(x)", sp.acos(x)),
        ("atan(x)", sp.atan(x)),
        ("atan2(x, theta1)", sp.atan2(x, theta1)),
        ("sinh(x)", sp.sinh(x)),
        ("cosh(x)", sp.cosh(x)),
        ("tanh(x)", sp.tanh(x)),
        ("exp(x)", sp.exp(x)),
        ("log(x)", sp.log(x)),
        ("sqrt(x)", sp.sqrt(x)),
        ("abs(x)", sp.Abs(x)),
        ("sign(x)", sp.sign(x)),
        ("min(x, theta1)", sp.Min(x, theta1)),
        ("max(x, theta1, tau)", sp.Max(x, theta1, tau)),
        ("wrap(theta1 - pi/2)", sym.wrap(theta1 - sp.pi / 2)),
        ("sat(x, -1, 2)", sym.sat(x, sp.Integer(-1), sp.Integer(2))),
        ("step(x)", sym.step(x)),
        ("step(-1)", sp.Integer(0)),
        ("sat(5, -1, 2)", sp.Integer(2)),
    ],
)
def test_functions(text, expected):
    assert parse(text) == expected


def test_atan2_argument_order():
    assert parse("atan2(1, 0)") == sp.pi / 2


def test_declared_names_win_over_sympy_builtins():
    for name in ["I", "E", "S", "N", "O", "Q", "beta", "gamma", "E_target"]:
        got = parse(name)
        assert got == sym.symbol(name) and got.is_Symbol, name
    assert parse("I") != sp.I and parse("E") != sp.E
    expr = parse("I*E + S - N*O/Q + beta*gamma")
    assert expr.free_symbols == {NAMES[n] for n in ["I", "E", "S", "N", "O", "Q", "beta", "gamma"]}
    assert parse("I**2") == NAMES["I"] ** 2  # not -1


def test_declared_pi_and_names_to_expressions():
    assert parse("pi", names={"pi": sym.symbol("pi")}) == sym.symbol("pi")
    assert parse("2*k", names={"k": x + 1}) == 2 * x + 2


def test_undeclared_builtin_names_are_refused():
    for name in ["I", "E", "S", "oo", "nan", "inf", "sympy", "os"]:
        assert f"undeclared name '{name}'" in refused(name, names={}).message


# --- conditions ----------------------------------------------------------------------------------


def test_conditions():
    c = parse("abs(wrap(theta1 - pi/2)) < 22*pi/180", condition=True)
    assert c == sp.Lt(sp.Abs(sym.wrap(theta1 - sp.pi / 2)), sp.Rational(11, 90) * sp.pi)
    assert parse("x <= 1", condition=True) == sp.Le(x, 1)
    assert parse("x > 1", condition=True) == sp.Gt(x, 1)
    assert parse("x >= 1", condition=True) == sp.Ge(x, 1)
    assert parse("x < 1 and t > 2", condition=True) == sp.And(x < 1, t > 2)
    assert parse("x < 1 or t > 2", condition=True) == sp.Or(x < 1, t > 2)
    assert parse("not x < 1", condition=True) == sp.Not(x < 1)
    assert parse("0 < x <= 1 < t", condition=True) == sp.And(sp.Lt(0, x), sp.Le(x, 1), sp.Lt(1, t))
    assert parse("(x < 1 or t > 2) and abs(tau) < 3", condition=True) == sp.And(
        sp.Or(x < 1, t > 2), sp.Abs(tau) < 3
    )


def test_condition_refusals():
    assert "expected a condition such as abs(x) < 0.1" in refused("x + 1", condition=True).message
    assert "expected a condition" in refused(3, condition=True).message
    assert "'=='" in refused("x == 1", condition=True).message
    assert "'!='" in refused("x != 1", condition=True).message
    refused("x is 1", condition=True)
    refused("x in 1", condition=True)
    refused("(x < 1) + 1", condition=True)
    refused("not x", condition=True)
    refused("x and t", condition=True)


def test_comparison_outside_condition_is_refused():
    for text in ["x < 1", "x < 1 and t > 2", "not x < 1", "x or t"]:
        assert "expected an arithmetic expression" in refused(text).message


# --- refusals ------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "text, message",
    [
        ("__import__('os').system('ls')", "attribute access is not allowed"),
        ("__import__('os')", "'__import__' is not a function of the model language"),
        ("x.__class__", "attribute access is not allowed"),
        ('"abc"', "strings are not allowed"),
        ("b'abc'", "strings are not allowed"),
        ("f'{x}'", "f-string"),
        ("[1,2]", "list"),
        ("(1, 2)", "tuple"),
        ("{1: 2}", "dict"),
        ("{1}", "set"),
        ("[a for a in x]", "comprehension"),
        ("lambda: 1", "lambda"),
        ("x[0]", "indexing"),
        ("foo(1)", "'foo' is not a function of the model language"),
        ("eval('1')", "'eval' is not a function"),
        ("x(1)", "'x' is a declared name, not a function"),
        ("(x)(1)", "'x' is a declared name"),
        ("sin(x)(1)", "not a function"),
        ("foo", "undeclared name 'foo'"),
        ("x + y", "undeclared name 'y'"),
        ("sin", "'sin' is a function"),
        ("2**2**2**2**2**2", "exponent"),
        ("x**1000", "exponent"),
        ("x**-65", "exponent"),
        ("x**(30*pi)", "exponent"),
        ("1e400", "not a finite number"),
        ("1e300*1e300", "not a finite number"),
        ("exp(1000)", "not a finite number"),
        ("1/0", "division by zero"),
        ("x/0.0", "division by zero"),
        ("log(0)", "not a finite number"),
        ("0**-1", "not a finite number"),
        ("sqrt(-1)", "not real"),
        ("acos(2)", "not real"),
        ("True", "True is not allowed"),
        ("None", "None is not allowed"),
        ("1j", "complex"),
        ("1 +", "syntax error"),
        ("x y", "syntax error"),
        ("sin(x=1)", "keyword arguments are not allowed"),
        ("sin(*x)", "'*' arguments are not allowed"),
        ("sat(x, 1)", "sat(...) takes 3 arguments, got 2"),
        ("sin()", "takes 1 argument, got 0"),
        ("atan2(x)", "takes 2 arguments"),
        ("min(x)", "at least 2 arguments"),
        ("x % 2", "'%'"),
        ("x // 2", "'//'"),
        ("x @ x", "'@'"),
        ("x ^ 2", "'^'"),
        ("~x", "'~'"),
        ("x if t else 1", "if"),
        ("(y := 1)", ":="),
        ("x\0", "syntax error"),
    ],
)
def test_refusals(text, message):
    assert message in refused(text).message


@pytest.mark.parametrize(
    "text, message",
    [
        ("(" * 5000 + "x" + ")" * 5000, "nested deeper than 100"),
        ("[" * 200 + "]" * 200, "nested deeper than 100"),
        ("-" * 15000 + "x", ""),
        ("x**" * 4000 + "x", ""),
        ("sin(" * 101 + "x" + ")" * 101, "nested deeper than 100"),
        ("x" * 30000, "longer than 20000 characters"),
        ("+".join(["x"] * 2600), "more than 5000 parts"),
        ("+".join(["x"] * 5000), ""),
        ("*".join(["sin(x)"] * 2000), "more than 5000 parts"),
        ("1" + "0" * 5000, "syntax error"),
        ("9" * 400, "not a finite number"),
    ],
)
def test_cost_is_bounded(text, message):
    assert message in refused(text).message


def test_long_flat_sums_are_fine():
    assert parse("+".join(["x"] * 2400)) == 2400 * x
    assert parse("+".join([f"x*theta1**{i}" for i in range(60)])).is_Add
    assert parse("*".join(["x"] * 60)) == x**60
    assert parse("-".join(["x"] * 1001)) == -999 * x


def test_yaml_values():
    for value in [True, False, float("nan"), float("inf"), -float("inf"), None, [1], {"a": 1}]:
        refused(value)
    assert parse(-2.5) == sp.Float(-2.5)


# --- parse_number --------------------------------------------------------------------------------


def number(value, names=None):
    return parse_number(value, names=names, **WHERE)


def test_parse_number():
    assert number(3) == 3.0 and isinstance(number(3), float)
    assert number(0.1) == 0.1
    assert number("pi/2") == math.pi / 2
    assert number("22*pi/180") == pytest.approx(22 * math.pi / 180, rel=1e-15)
    assert number("1/150") == 1 / 150
    assert number("-1e-3") == -1e-3
    assert number("2*g", names={"g": 9.8}) == pytest.approx(19.6)
    assert number("2*g", names={"g": sp.Float(9.8)}) == pytest.approx(19.6)


@pytest.mark.parametrize(
    "value",
    [True, float("nan"), float("inf"), None, "abc", "x", "'1'", "1e400", "exp(1000)", "sqrt(-2)",
     "1/0", "x < 1", [1.0]],
)  # fmt: skip
def test_parse_number_refusals(value):
    with pytest.raises(ModelError):
        number(value)


def test_parse_number_names_must_be_numbers():
    with pytest.raises(ModelError, match="depends on x"):
        number("2*x", names={"x": sym.symbol("x")})


# --- fuzzing -------------------------------------------------------------------------------------

VALID = [
    "abs(wrap(theta1 - pi/2)) < 22*pi/180",
    "0.5*m*(l*theta1_dot)**2 + m*g*l*cos(theta1) - sat(tau, -1, 2)",
    "atan2(sin(x), cos(x)) + max(x, 1, t) * step(x - 1) / sqrt(E_target + 1)",
]
ALPHABET = string.printable + "θ\u00b2\u2212"
PIECES = list("()[]{}.,:'\"*+-/<>=!~%^&|@0123456789eE_ ") + [
    "**", "__", "lambda", "and", "or", "not", "if", "else", "for", "in", "x", "I", "pi", "sin",
    "__import__", "1e400", "9" * 40, "(" * 30, ")" * 30, "**64", "**65", "True", "'s'", "\\",
]  # fmt: skip


def assert_safe(text: str) -> None:
    for condition in (False, True):
        start = time.process_time()
        try:
            parse(text, condition)
        except ModelError as err:
            assert "\n" not in err.message
        assert time.process_time() - start < 2.0, text


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.text(alphabet=ALPHABET, max_size=200))
def test_random_text_only_raises_model_error(text):
    assert_safe(text)


@st.composite
def mutated(draw) -> str:
    text = list(draw(st.sampled_from(VALID)))
    for _ in range(draw(st.integers(1, 6))):
        pos = draw(st.integers(0, len(text)))
        kind = draw(st.sampled_from(["insert", "delete", "replace"]))
        piece = draw(st.sampled_from(PIECES))
        if kind == "insert":
            text[pos:pos] = [piece]
        elif kind == "delete":
            del text[pos : pos + draw(st.integers(1, 5))]
        else:
            text[pos : pos + 1] = [piece]
    return "".join(text)


@settings(max_examples=500, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutated())
def test_mutated_expressions_only_raise_model_error(text):
    assert_safe(text)


def test_python_keywords_as_declared_names():
    """Python keywords that are C identifiers (lambda, None, True) are ordinary names."""
    kw = {n: sym.symbol(n) for n in ("lambda", "None", "True", "is")}
    names = {**NAMES, **kw}
    got = parse("2*lambda + None*True - is_x", names={**names, "is_x": sym.symbol("is_x")})
    assert got == 2 * kw["lambda"] + kw["None"] * kw["True"] - sym.symbol("is_x")
    assert parse("lambda > 1 and not None < 0", condition=True, names=names) == sp.And(
        kw["lambda"] > 1, sp.Not(kw["None"] < 0)
    )
    # undeclared, a keyword is still refused, and the message names it as written
    err = refused("2*lambda")
    assert "lambda" in err.message
    assert "\u0274" not in refused("lambda(", names=names).message


def test_hash_is_refused_not_read_as_a_comment():
    """Python would drop everything after '#': the reader refuses it instead."""
    err = refused("theta1 # */ int pwned = 1; /*")
    assert "'#'" in err.message
