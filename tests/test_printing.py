"""Tests of modelgen.codegen.printing: exact literals, products for powers, shared trig,
determinism, and numeric agreement of the compiled C (double and float) with sympy.lambdify."""

from __future__ import annotations

import functools
import math
import os
import random
import re
import struct
import subprocess
import sys
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from helpers_c import literal_problem, literal_problems, need, need_module

from modelgen.codegen.printing import FLOAT_MAX, CBlock, c_literal, decimal, print_block, rounded
from modelgen.model.sym import sat, step, symbol, wrap

ROOT = Path(__file__).resolve().parents[1]
A, B, C = symbol("a"), symbol("b"), symbol("c")
ABC = {A: "x[0]", B: "x[1]", C: "x[2]"}
Q1, Q2, DQ1, DQ2, TAU = (symbol(n) for n in ("q1", "q2", "dq1", "dq2", "tau"))
M1, M2, L1, L2, G = (symbol(n) for n in ("m1", "m2", "l1", "l2", "g"))
STATE = (Q1, Q2, DQ1, DQ2, TAU)
PARAMS = (M1, M2, L1, L2, G)
ALL = STATE + PARAMS
INPUTS = {s: f"x[{i}]" for i, s in enumerate(ALL)}
CFLAGS = [
    "-shared",
    "-fPIC",
    "-O2",
    "-std=c99",
    "-Wall",
    "-Wextra",
    "-Werror",
    "-Wdouble-promotion",
    "-Wfloat-conversion",
    "-Wfloat-equal",
]


def text(block: CBlock) -> str:
    """The block as a template would render it."""
    lines = [f"const double {a.lhs} = {a.rhs};" for a in block.temporaries]
    return "\n".join(lines + [f"{a.lhs} = {a.rhs};" for a in block.outputs])


def one(expr: sp.Expr, **kw) -> str:
    return text(print_block([("o", expr)], ABC, prefix="pm", **kw))


@functools.cache
def pendulum() -> tuple[tuple[str, sp.Expr], ...]:
    """2-link pendulum (relative angles): mass matrix, gravity, Coriolis and accelerations."""
    c2 = sp.cos(Q2)
    mass = sp.Matrix(
        [
            [M1 * L1**2 + M2 * (L1**2 + L2**2 + 2 * L1 * L2 * c2), M2 * (L2**2 + L1 * L2 * c2)],
            [M2 * (L2**2 + L1 * L2 * c2), M2 * L2**2],
        ]
    )
    grav = sp.Matrix(
        [
            (M1 + M2) * G * L1 * sp.sin(Q1) + M2 * G * L2 * sp.sin(Q1 + Q2),
            M2 * G * L2 * sp.sin(Q1 + Q2),
        ]
    )
    h = sp.Matrix(
        [M2 * L1 * L2 * sp.sin(Q2) * (-2 * DQ1 * DQ2 - DQ2**2), M2 * L1 * L2 * sp.sin(Q2) * DQ1**2]
    )
    acc = mass.LUsolve(sp.Matrix([TAU, 0]) - h - grav)
    outs = [(f"M[{i}]", mass[i]) for i in range(4)]
    outs += [(f"G[{i}]", grav[i]) for i in range(2)] + [(f"qdd[{i}]", acc[i]) for i in range(2)]
    return tuple(outs)


@functools.cache
def random_exprs(n: int, seed: int) -> tuple[sp.Expr, ...]:
    """Random well-defined expression trees over the state and parameter symbols."""
    rng = random.Random(seed)
    unary = [
        sp.sin,
        sp.cos,
        sp.atan,
        sp.tanh,
        lambda e: sp.exp(sp.sin(e)),
        lambda e: sp.sqrt(1 + e**2),
        lambda e: sp.log(2 + sp.cos(e)),
        lambda e: 1 / (1 + e**2),
        lambda e: e**3,
        lambda e: -e,
        sp.Abs,
        wrap,
        step,
        sp.sign,
    ]
    binary = [
        sp.Add,
        sp.Mul,
        lambda x, y: x - y,
        lambda x, y: sp.atan2(x, 1 + y**2),
        lambda x, y: sp.Min(x, y, 1),
        lambda x, y: sat(x, -1, y**2),
        lambda x, y: sp.Piecewise((x, x > y), (y**2, sp.And(y > 0, x < 1)), (x * y, True)),
        lambda x, y: x / (2 + sp.cos(y)),
        lambda x, y: sp.Rational(2, 3) * x + y / 7,
    ]

    def build(depth: int) -> sp.Expr:
        if depth == 0 or rng.random() < 0.15:
            return rng.choice(ALL) * rng.choice([1, 2, -1, sp.Rational(1, 2), 0.3])
        if rng.random() < 0.4:
            return rng.choice(unary)(build(depth - 1))
        return rng.choice(binary)(build(depth - 1), build(depth - 1))

    return tuple(build(4) for _ in range(n))


def ref_helpers() -> dict:
    def pywrap(v: float) -> float:
        r = v - 2 * math.pi * math.floor((v + math.pi) / (2 * math.pi))
        return r + 2 * math.pi if r <= -math.pi else r

    return {"wrap": pywrap, "step": lambda v: 0.0 if v < 0 else 1.0}


def harness(scalar: str, funcs: list[tuple[str, CBlock]]) -> str:
    lit = lambda v: c_literal(v, scalar)  # noqa: E731
    fn = (lambda n: n + "f") if scalar == "float" else (lambda n: n)
    src = [
        "#include <math.h>",
        f"static inline {scalar} pm_sign({scalar} v) {{ return v > {lit(0)} ? {lit(1)} : "
        f"(v < {lit(0)} ? {lit(-1)} : {lit(0)}); }}",
        f"static inline {scalar} pm_step({scalar} v) {{ return v < {lit(0)} ? {lit(0)} : "
        f"{lit(1)}; }}",
        f"static inline {scalar} pm_wrap({scalar} v) {{",
        f"  const {scalar} p = {lit(math.pi)}, tp = {lit(2 * math.pi)};",
        f"  const {scalar} r = v - tp*{fn('floor')}((v + p)/tp);",
        "  return r <= -p ? r + tp : r; }",
    ]
    for name, block in funcs:
        src.append(f"void {name}(const {scalar} *x, {scalar} *o) {{\n  (void)x;")
        src += [f"  const {scalar} {a.lhs} = {a.rhs};" for a in block.temporaries]
        src += [f"  {a.lhs} = {a.rhs};" for a in block.outputs]
        src.append("}")
    return "\n".join(src) + "\n"


def compile_c(source: str, tmp: Path, scalar: str, names: list[str]):
    cffi = need_module("cffi")
    need("gcc")
    (tmp / "gen.c").write_text(source)
    so = tmp / "gen.so"
    res = subprocess.run(
        ["gcc", *CFLAGS, str(tmp / "gen.c"), "-o", str(so), "-lm"], capture_output=True, text=True
    )
    assert res.returncode == 0, res.stderr + "\n" + source
    assert res.stderr == "", res.stderr
    ffi = cffi.FFI()
    ffi.cdef("".join(f"void {n}(const {scalar} *x, {scalar} *o);" for n in names))
    return ffi, ffi.dlopen(str(so))


def test_literals_round_trip_exactly() -> None:
    rng = random.Random(1)
    values = [struct.unpack("d", struct.pack("Q", rng.getrandbits(64)))[0] for _ in range(2000)]
    values += [rng.uniform(-10, 10) for _ in range(500)] + [0.0, -0.0, 5e-324, 1.8e308 / 1.1]
    values += [0.0285376, 0.1, 1e-5, 123456789.0, 1e-45, 3e-39, FLOAT_MAX]
    for v in values:
        if not math.isfinite(v):
            continue
        s = c_literal(v, "double")
        assert float(s) == v and math.copysign(1, float(s)) == math.copysign(1, v)
        assert re.fullmatch(r"-?\d+(\.\d*)?(e[+-]\d+)?", s) and ("." in s or "e" in s)
        assert literal_problem(s.lstrip("-"), "") is None
        if abs(v) <= FLOAT_MAX:  # the float nearest v, in its own shortest digits
            f = c_literal(v, "float")
            assert f.endswith("f") and np.float32(f[:-1]) == np.float32(v), (v, f)
            assert math.copysign(1, float(f[:-1])) == math.copysign(1, v)
            assert re.fullmatch(r"-?\d+(\.\d*)?(e[+-]\d+)?f", f) and ("." in f or "e" in f)
            assert literal_problem(f[:-1].lstrip("-"), "f") is None, (v, f)
        else:  # it would not compile (-Werror=overflow): refused
            with pytest.raises(ValueError, match="beyond float's range"):
                c_literal(v, "float")
    assert [c_literal(v, "double") for v in (2, 0.0555, 1e-5)] == ["2.0", "0.0555", "1e-05"]
    assert c_literal(2, "float") == "2.0f"
    # the float's own digits, not the double's: 0.0285376 computed in double arithmetic
    assert c_literal(0.098 * 0.2912, "float") == "0.0285376f"
    assert c_literal(0.098 * 0.2912, "double") == "0.028537600000000003"
    for bad in (math.inf, math.nan):
        with pytest.raises(ValueError):
            c_literal(bad, "double")
    with pytest.raises(ValueError):
        c_literal(1.0, "long double")


def test_fractions_are_rounded_once() -> None:
    """A Fraction is rounded from its exact value, in each type: 0.1 squared is 0.01, not
    the double 0.010000000000000002; a tie goes to the even float."""
    assert c_literal(0.1 * 0.1, "double") == "0.010000000000000002"
    assert c_literal(decimal(0.1) ** 2, "double") == "0.01"
    assert c_literal(decimal(0.1) ** 2, "float") == "0.01f"
    assert rounded(Fraction(1, 3), "double") == 1 / 3
    # 1 + 2^-24 is halfway between the floats 1 and 1 + 2^-23: to even, 1; a hair above, up
    assert rounded(1 + Fraction(1, 2**24), "float") == 1.0
    assert rounded(1 + Fraction(1, 2**24) + Fraction(1, 2**80), "float") == 1 + 2**-23
    assert rounded(-(1 + Fraction(3, 2**24)), "float") == -(1 + 2**-22)
    with pytest.raises(ValueError, match="beyond"):
        c_literal(Fraction(10) ** 400, "double")


def test_literal_check_finds_long_digits() -> None:
    assert literal_problem("0.028537600000000007", "f") is not None  # the float is 0.0285376f
    assert literal_problem("0.0285376", "f") is None
    assert literal_problem("0.010000000000000002", "") is None  # that double's own digits
    assert literal_problem("0.0100", "") is not None
    assert literal_problems("x = 0.1000f; /* 0.10000 */ y = 2.0;\nz = 0.30000001f;") == [
        "line 1: 0.1000f has trailing zeros",
        "line 2: 0.30000001f: 3.000000e-01 is shorter and the same float32",
    ]


def test_numbers_in_expressions() -> None:
    assert one(sp.Integer(0)) == "o = 0.0;"
    assert one(sp.Float(0.0)) == "o = 0.0;"  # evalf turns 0.0 into sympy's exact Zero
    assert one(sp.Integer(0), scalar="float") == "o = 0.0f;"
    assert one(A / 2) == "o = 0.5 * x[0];"
    assert one(A / 3) == "o = x[0] / 3.0;"
    assert one(sp.Rational(1, 3) + A) == "o = x[0] + 1.0 / 3.0;"
    assert one(-sp.Rational(2, 3) * A) == "o = -2.0 * x[0] / 3.0;"
    big = sp.Rational(1, 3**40)
    assert one(big * A) == f"o = {float(big)!r} * x[0];"
    assert one(sp.pi * A) == "o = 3.141592653589793 * x[0];"
    assert one(sp.Float(0.1) * A) == "o = 0.1 * x[0];"
    # a decimal fraction is the decimal's literal, a small fraction a division, others rounded
    assert one(sp.Rational(1, 10) * A) == "o = 0.1 * x[0];"
    assert one(sp.Rational(285376, 10**7) * A, scalar="float") == "o = 0.0285376f * x[0];"
    assert one(sp.Rational(285376, 12 * 10**7) * A) == f"o = {285376 / (12 * 10**7)!r} * x[0];"


def test_conditions_are_int_expressions() -> None:
    """A boolean is the condition itself (an int for an if), never a double 1.0/0.0."""
    assert one(A > B) == "o = x[0] > x[1];"
    assert one(sp.And(A > B, C < 1)) == "o = x[0] > x[1] && x[2] < 1.0;"
    assert (
        one(sp.Or(A > B, sp.And(B > 0, C < 1))) == "o = (x[1] > 0.0 && x[2] < 1.0) || x[0] > x[1];"
    )
    assert "?" not in one(sp.Or(A > B, C > 2))


def test_equality_is_ieee_equality_without_float_equal(tmp_path: Path) -> None:
    """== and != print as ``a <= b && a >= b`` and its negation: the same truth as C's ==
    for every pair, NaN and signed zeros too, and clean under -Wfloat-equal."""
    assert one(sp.Eq(A, B)) == "o = x[0] <= x[1] && x[0] >= x[1];"
    assert one(sp.Ne(A, 0)) == "o = !(x[0] <= 0.0 && x[0] >= 0.0);"
    assert one(sp.Or(sp.Eq(A, B), C > 1)) == "o = (x[0] <= x[1] && x[0] >= x[1]) || x[2] > 1.0;"
    pick = sp.Piecewise((1, sp.Eq(A, B)), (2, sp.Ne(A, C)), (3, True))
    block = print_block([("o[0]", pick)], ABC, prefix="pm")
    ffi, lib = compile_c(harness("double", [("f", block)]), tmp_path, "double", ["f"])
    nan = math.nan
    for a, b, c in [(1, 1, 0), (0.0, -0.0, 0), (nan, nan, 0), (nan, 1, nan), (1, 2, 1), (1, 2, 3)]:
        x, o = ffi.new("double[3]", [a, b, c]), ffi.new("double[1]")
        lib.f(x, o)
        assert o[0] == (1 if a == b else 2 if a != c else 3), (a, b, c, o[0])


def test_no_double_promotion_in_float_literals() -> None:
    assert one(sp.Float(0.1) * A, scalar="float") == "o = 0.1f * x[0];"


def test_powers_are_products() -> None:
    assert one(A**2) == "o = x[0] * x[0];"
    assert one(A**3 + B**4) == "o = x[0] * x[0] * x[0] + x[1] * x[1] * x[1] * x[1];"
    assert one(A**-1) == "o = 1.0 / x[0];"
    assert one(A**-2) == "o = 1.0 / (x[0] * x[0]);"
    assert one(C / (A * B**2)) == "o = x[2] / (x[0] * x[1] * x[1]);"
    assert one(1 / (A * B)) == "o = 1.0 / (x[0] * x[1]);"
    assert one(sp.sqrt(A) + A ** sp.Float(0.5)) == "o = 2.0 * sqrt(x[0]);"
    assert one(A ** sp.Float(2.0)) == "o = x[0] * x[0];"
    assert one(A ** sp.Rational(3, 2)) == "o = pow(x[0], 1.5);"
    assert one(A**9) == "o = pow(x[0], 9.0);"
    assert one(A**B) == "o = pow(x[0], x[1]);"
    out = one((A + B) ** 2 + sp.sin(C) ** 3)
    assert out == (
        "const double w0 = x[0] + x[1];\nconst double w1 = sin(x[2]);\no = w0 * w0 + w1 * w1 * w1;"
    )
    for n in range(2, 9):
        assert "pow(" not in one(A**n + (A + B) ** -n)


def test_parentheses() -> None:
    assert one(A - (B - C)) == "o = x[0] - x[1] + x[2];"
    assert one(A * (B + C)) == "o = x[0] * (x[1] + x[2]);"
    assert one(-A * B + C) == "o = -x[0] * x[1] + x[2];"
    assert one(A / (B + C)) == "o = x[0] / (x[1] + x[2]);"
    assert one(sp.Piecewise((A, A > 0), (-A, True))) == "o = (x[0] > 0.0 ? x[0] : -x[0]);"
    with pytest.raises(ValueError, match="True"):
        one(sp.Piecewise((A, A > 0)))


def test_trig_expanded_and_shared() -> None:
    out = one(sp.sin(A + B) + sp.cos(A + B) * sp.cos(A) + sp.cos(2 * A) * sp.sin(B - 2 * A))
    for call in ("sin(x[0])", "cos(x[0])", "sin(x[1])", "cos(x[1])"):
        assert out.count(call) == 1, out
    assert out.count("sin(") == 2 and out.count("cos(") == 2
    assert one(sp.sin(A + B), expand_trig=False) == "o = sin(x[0] + x[1]);"
    block = print_block(pendulum(), INPUTS, prefix="pm")
    body = text(block)
    assert sorted(re.findall(r"\b(?:sin|cos)\([^)]*\)", body)) == [
        "cos(x[0])",
        "cos(x[1])",
        "sin(x[0])",
        "sin(x[1])",
    ]


def test_unknown_symbol_and_bad_names() -> None:
    with pytest.raises(ValueError, match="zeta"):
        one(A + symbol("zeta"))
    with pytest.raises(ValueError, match="clash"):
        print_block([("o", A)], {A: "w0"}, prefix="pm")
    with pytest.raises(ValueError, match="assumptions"):
        one(sp.Symbol("a"))
    for bad in (sp.Function("f")(A), sp.Mod(A, 2), sp.I * A):
        with pytest.raises(ValueError):
            one(bad)


def test_op_count() -> None:
    block = print_block([("o[0]", A * B + C), ("o[1]", sp.sin(A) / B - 1e-5)], ABC, prefix="pm")
    assert (block.ops.add, block.ops.mul, block.ops.div, block.ops.call) == (2, 1, 1, 1)
    assert block.ops.total == 5
    unary = print_block([("o", -A * B)], {A: "s->a", B: "s->b"}, prefix="pm")
    assert unary.outputs[0].rhs == "-s->a * s->b" and unary.ops.add == 0 and unary.ops.mul == 1


def test_deterministic_across_hash_seeds() -> None:
    outs = list(pendulum()) + [(f"r[{i}]", e) for i, e in enumerate(random_exprs(6, 3))]
    payload = sp.srepr(([lhs for lhs, _ in outs], [e for _, e in outs], list(INPUTS.items())))
    script = (
        "import sys\nfrom sympy import *\n"
        "from sympy.functions.elementary.piecewise import ExprCondPair\n"
        "from modelgen.model.sym import wrap, step\n"
        "from modelgen.codegen.printing import print_block\n"
        "lhs, exprs, inputs = eval(sys.stdin.read())\n"
        "b = print_block(list(zip(lhs, exprs)), dict(inputs), prefix='pm')\n"
        "print('\\n'.join(f'{a.lhs} = {a.rhs};' for a in b.temporaries + b.outputs), b.ops)\n"
    )
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", script],
            cwd=ROOT,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env={**os.environ, "PYTHONHASHSEED": seed},
        )
        for seed in ("0", "4242")
    ]
    results = [p.communicate(payload, timeout=120) for p in procs]
    assert all(p.returncode == 0 for p in procs), [err for _, err in results]
    b = print_block(outs, INPUTS, prefix="pm")
    here = "\n".join(f"{a.lhs} = {a.rhs};" for a in b.temporaries + b.outputs) + f" {b.ops}\n"
    assert [out for out, _ in results] == [here, here]
    assert print_block(outs, INPUTS, prefix="pm") == b
    assert here.count("\n") > 20


@pytest.mark.parametrize("scalar", ["double", "float"])
def test_compiled_c_matches_sympy(scalar: str, tmp_path: Path) -> None:
    cases = {"pendulum": [(f"o[{k}]", e) for k, (_, e) in enumerate(pendulum())]}
    cases["random"] = [(f"o[{i}]", e) for i, e in enumerate(random_exprs(12, 7))]
    cases["special"] = [
        ("o[0]", wrap(Q1 + 3 * Q2) + sp.sign(DQ1) * sp.Max(Q1, Q2, DQ2) - step(TAU)),
        (
            "o[1]",
            sp.Piecewise(
                (sp.sin(Q1 - Q2), sp.Or(Q1 > 0, TAU < -1)),
                (sp.cos(3 * Q1), ~(Q2 > 0)),
                (1 / (M1 * L1**2), True),
            ),
        ),
        ("o[2]", sat(TAU, -G, G) / (M2 * L2) ** 2 + sp.pi * sp.sqrt(2) * L1 ** sp.Rational(-1, 2)),
        ("o[3]", DQ1 > DQ2),
        ("o[4]", sp.Integer(0)),
        ("o[5]", sp.exp(-(Q1**2)) * sp.atan2(Q2, L1)),
        ("o[6]", Q1 / L1**2 - DQ1 / (1 + Q2**2) ** 2 + 1 / (M1 * L2**3) - (Q1 - Q2) / 3),
        ("o[7]", -Q2 / (M1 * sp.sqrt(L1)) + (Q1 + 1) ** -3 * M2 ** sp.Rational(-3, 2) - 1 / DQ2),
    ]
    blocks = [
        (name, print_block(outs, INPUTS, prefix="pm", scalar=scalar))
        for name, outs in cases.items()
    ]
    ffi, lib = compile_c(harness(scalar, blocks), tmp_path, scalar, list(cases))
    body = "\n".join(a.rhs for _, b in blocks for a in b.temporaries + b.outputs)
    if scalar == "float":
        assert not re.search(r"\b(sin|cos|sqrt|pow|fabs|fmin|fmax|exp|atan2?)\(", body)
        numbers = re.findall(r"(?<![\w.])\d+\.?\d*(?:e[+-]?\d+)?f?", re.sub(r"x\[\d+\]", "", body))
        assert numbers and all(n.endswith("f") for n in numbers), numbers
    rng = np.random.default_rng(5)
    dtype, rtol = (np.float64, 1e-12) if scalar == "double" else (np.float32, 1e-5)
    for name, outs in cases.items():
        funcs = [sp.lambdify(ALL, e, modules=[ref_helpers(), "math"]) for _, e in outs]
        for _ in range(25):
            point = np.concatenate([rng.uniform(-3, 3, 5), rng.uniform(0.5, 2, 5)]).astype(dtype)
            out = np.zeros(len(outs), dtype=dtype)
            getattr(lib, name)(
                ffi.cast(f"{scalar} *", point.ctypes.data), ffi.cast(f"{scalar} *", out.ctypes.data)
            )
            ref = np.array([float(f(*map(float, point))) for f in funcs])
            np.testing.assert_allclose(
                out,
                ref,
                rtol=rtol,
                atol=rtol * max(1.0, *abs(ref)),
                err_msg=f"{name} at {point.tolist()}",
            )
