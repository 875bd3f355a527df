"""C99 text for sympy expressions, produced before any template runs (SymForce style).

:func:`print_block` turns output expressions into a :class:`CBlock` of temporaries ``w0,
w1, ...`` (CSE over all outputs; not ``t0``, which reads as the time ``t``) and output
assignments, which a template renders as ``const {{ real }} {{ a.lhs }} = {{ a.rhs }};`` and
``{{ a.lhs }} = {{ a.rhs }};``.
Literals are exact, small integer powers are products, sin/cos of sums are expanded so each
``sin(q)``/``cos(q)`` is computed once, and the float build is ``-Wdouble-promotion`` clean.
"""

from __future__ import annotations

import itertools
import math
import re
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import numpy as np
import sympy as sp
from sympy.core.sorting import default_sort_key
from sympy.logic.boolalg import Boolean
from sympy.printing.c import C99CodePrinter

MAX_INT_POW = 8  # x**n with |n| <= this prints as a product
MAX_TRIG_MULTIPLE = 4  # sin(n*q) with |n| <= this is expanded
_MANTISSA = {"double": 53, "float": 24}
#: a fraction p/q of small terms (1/3, 2/3, 1/12) that is not a decimal prints as ``p/q``
SMALL_FRACTION = 4096
_OR, _AND, _REL, _ADD, _MUL, _ATOM = 1, 2, 3, 10, 20, 100  # C precedence levels used here
_FUNCS = {
    n: n
    for n in (
        "sin cos tan asin acos atan atan2 sinh cosh tanh asinh acosh atanh exp log floor erf erfc"
    ).split()
}
_FUNCS |= {"Abs": "fabs", "ceiling": "ceil", "gamma": "tgamma", "loggamma": "lgamma"}
_HELPERS = ("sign", "wrap", "step")  # provided by the generated header as <prefix>_<name>
_TOKEN = re.compile(r"->|[A-Za-z_]\w*|(?:\d+\.\d*|\.\d+|\d+)(?:[eE][+-]?\d+)?[fF]?|\S")


@dataclass(frozen=True)
class CAssign:
    """One assignment ``lhs = rhs`` (both C text)."""

    lhs: str
    rhs: str


@dataclass(frozen=True)
class OpCount:
    """Arithmetic in the printed C: binary +/- , ``*``, ``/`` and function calls."""

    add: int
    mul: int
    div: int
    call: int

    @property
    def total(self) -> int:  # noqa: D102
        return self.add + self.mul + self.div + self.call


@dataclass(frozen=True)
class CBlock:
    """Printed block: ``const <real> lhs = rhs;`` temporaries, then ``lhs = rhs;`` outputs."""

    temporaries: tuple[CAssign, ...]
    outputs: tuple[CAssign, ...]
    ops: OpCount


#: largest finite float (FLT_MAX)
FLOAT_MAX = 3.4028234663852886e38


class UnprintableNumber(ValueError):
    """A constant of the model that has no C literal in the scalar type (not finite, not
    real, or beyond float's range): the model's numbers, not the generator, are at fault."""


def _nearest_float(v: Fraction) -> float:
    """The float (IEEE single) nearest ``v``, ties to even, as a Python float (exact)."""
    f = np.float32(float(v))  # may round twice: rational -> double -> float
    near = [np.nextafter(f, np.float32(s), dtype=np.float32) for s in (-FLOAT_MAX, FLOAT_MAX)]
    best = min(
        [f, *near],
        key=lambda c: (abs(Fraction(float(c)) - v), int(c.view(np.uint32)) & 1),
    )
    return float(best)


def rounded(value: float | Fraction, scalar: str) -> float:
    """``value`` rounded once, to nearest, into the scalar type (a Python float holding it).

    Raises
    ------
    UnprintableNumber
        For a non-finite value, or one beyond float's range in float.
    ValueError
        For an unknown scalar type.
    """
    if scalar not in _MANTISSA:
        raise ValueError(f"scalar must be 'double' or 'float', not {scalar!r}")
    if not isinstance(value, Fraction):
        value = float(value)
        if not math.isfinite(value):
            raise UnprintableNumber(f"cannot print non-finite literal {value!r}")
    try:
        v = float(value)  # a Fraction: int / int, correctly rounded
    except OverflowError:
        raise UnprintableNumber(f"the constant {value} is beyond double's range") from None
    if scalar == "float" and abs(v) > FLOAT_MAX:
        raise UnprintableNumber(f"the constant {v!r} is beyond float's range")
    if scalar == "float":
        exact = value if isinstance(value, Fraction) else Fraction(v)
        return math.copysign(_nearest_float(exact), v) if exact else v
    return v


def c_literal(value: float | Fraction, scalar: str) -> str:
    """Exact C literal of ``value`` rounded into the scalar type: the shortest digits that
    read back as that number in that type (``2.0``, ``1e-05``; ``0.0285376f`` in float, not
    the double's ``0.028537600000000007f``). A Fraction is rounded once, from its exact value.

    Raises
    ------
    UnprintableNumber
        For a non-finite value, or one beyond float's range in float.
    ValueError
        For an unknown scalar type.
    """
    v = rounded(value, scalar)
    if scalar == "float":
        return str(np.float32(v)) + "f"
    return repr(v)


def decimal(value: float) -> Fraction:
    """The exact value of the decimal a double prints as (``repr``): what the model file says
    (``0.1`` is 1/10, not the double nearest it), for constants computed exactly from it."""
    return Fraction(repr(float(value)))


def c_bound(value: float | Fraction, scalar: str) -> str:
    """:func:`c_literal`, or ``HUGE_VAL`` (``HUGE_VALF`` in float, <math.h>) with its sign for an
    infinite bound such as a missing saturation limit (a Fraction is exact, never infinite)."""
    if isinstance(value, Fraction):
        return c_literal(value, scalar)
    v = float(value)
    if math.isinf(v):
        return ("-" if v < 0 else "") + ("HUGE_VALF" if scalar == "float" else "HUGE_VAL")
    return c_literal(v, scalar)


def _exact_in(v: Fraction, scalar: str) -> bool:
    """Whether ``v`` is exactly representable in the scalar type."""
    try:
        return Fraction(rounded(v, scalar)) == v
    except UnprintableNumber:
        return False


def _real(e: sp.Expr) -> sp.Float:
    """A constant expression (``pi``, ``sqrt(2)``, ``sin(1)``) as a 30-digit Float."""
    val = e.evalf(30)
    if val.is_zero:  # evalf gives sympy's exact Zero for 0.0, 0*pi, sin(0), ...
        return sp.Float(0, 30)
    if not val.is_Float:
        raise UnprintableNumber(f"cannot print non-real number {e}")
    return sp.Float(val, 30)


def _fraction(e: sp.Expr) -> Fraction:
    """The exact value of a constant's 30-digit Float (see :func:`_real`), for one rounding."""
    r = sp.Rational(_real(e))
    return Fraction(int(r.p), int(r.q))


def _is_bool(e: sp.Basic) -> bool:
    """Boolean-valued (a Symbol is a sympy Boolean too, so exclude Exprs)."""
    return isinstance(e, Boolean) and not isinstance(e, sp.Expr)


def _small_pow(e: sp.Basic) -> bool:
    """``x**n`` printed as a product (``|n| >= 2``); exponents are Rationals after _prepare."""
    return bool(e.is_Pow and e.exp.is_Integer and 2 <= abs(e.exp) <= MAX_INT_POW)


def _neg_pow(e: sp.Basic) -> bool:
    """``x**-r`` printed as a division."""
    return bool(e.is_Pow and e.exp.is_Rational and e.exp.is_negative)


class _CPrinter(C99CodePrinter):
    """C99 printer with exact literals, product powers, ternaries and float-suffixed calls."""

    def __init__(self, names: Mapping[sp.Symbol, str], scalar: str, prefix: str) -> None:
        super().__init__({"strict": True})
        self._names, self._scalar, self._prefix = names, scalar, prefix
        self._one = c_literal(1.0, scalar)

    def _fn(self, name: str) -> str:
        return name + ("f" if self._scalar == "float" else "")

    def _lit(self, v: float | Fraction) -> str:
        return c_literal(v, self._scalar)

    def _rational(self, r: sp.Rational) -> tuple[str, int]:
        """Text and precedence: the literal of an exact number or of a decimal fraction (a
        parameter's decimal, rounded once), ``p/q`` of a small fraction (1/3: the division is
        rounded once), else the literal of the value rounded once."""
        v = Fraction(int(r.p), int(r.q))
        q = v.denominator
        while q % 2 == 0 or q % 5 == 0:
            q //= 2 if q % 2 == 0 else 5
        small = max(abs(v.numerator), v.denominator) <= SMALL_FRACTION
        if _exact_in(v, self._scalar) or q == 1 or not small:
            return self._lit(v), _ADD if v < 0 else _ATOM
        return f"{self._lit(v.numerator)} / {self._lit(v.denominator)}", _ADD if v < 0 else _MUL

    def prec(self, e: sp.Basic) -> int:
        """Precedence of the text this printer produces for ``e``."""
        if _is_bool(e):
            if isinstance(e, sp.Ne):
                return _ATOM  # !(a <= b && a >= b)
            if isinstance(e, sp.Eq):
                return _AND  # a <= b && a >= b
            return {sp.And: _AND, sp.Or: _OR}.get(type(e), _REL if e.is_Relational else _ATOM)
        if e.is_Rational:
            return self._rational(e)[1]
        if e.is_number:
            return _ADD if e.is_negative else _ATOM
        if e.is_Add or (e.is_Mul and e.as_coeff_Mul()[0].is_negative):
            return _ADD
        return _MUL if e.is_Mul or _neg_pow(e) or _small_pow(e) else _ATOM

    def parenthesize(self, item: sp.Basic, level: int, strict: bool = False) -> str:
        text = self._print(item)
        return f"({text})" if self.prec(item) < level else text

    def _print(self, expr: Any, **kwargs: Any) -> str:
        name = type(expr).__name__
        if expr is sp.true or expr is sp.false:
            return "1" if expr else "0"
        if isinstance(expr, sp.Function) and name in _FUNCS:  # before C99's _print_sin etc.
            return f"{self._fn(_FUNCS[name])}({', '.join(map(self._print, expr.args))})"
        if isinstance(expr, sp.Function) and name in _HELPERS:
            return f"{self._prefix}_{name}({self._print(expr.args[0])})"
        if isinstance(expr, sp.Expr) and expr.is_number:
            return self._rational(expr)[0] if expr.is_Rational else self._lit(_fraction(expr))
        return super()._print(expr, **kwargs)

    def _print_Symbol(self, expr: sp.Symbol) -> str:
        if expr not in self._names:
            raise ValueError(f"unknown symbol {expr.name!r}")
        return self._names[expr]

    _print_Dummy = _print_Symbol

    def _print_not_supported(self, expr: sp.Basic, *args: Any) -> str:
        raise ValueError(f"cannot print {type(expr).__name__} to C: {expr}")

    _print_math_func = _print_Mod = _print_not_supported  # C99's: no float variants / fmod

    def _print_Add(self, expr: sp.Add, order: str | None = None) -> str:
        out: list[str] = []
        for term in expr.as_ordered_terms():
            neg = term.as_coeff_Mul()[0].is_negative
            text = self.parenthesize(-term, _MUL) if neg else self.parenthesize(term, _ADD)
            out.append(("-" if neg else "") + text if not out else (" - " if neg else " + ") + text)
        return "".join(out)

    def _print_Mul(self, expr: sp.Mul) -> str:
        coeff, rest = expr.as_coeff_Mul()
        sign = "-" if coeff.is_negative else ""
        coeff = -coeff if coeff.is_negative else coeff
        num: list[str] = []
        den: list[sp.Expr] = []
        if coeff.is_Rational and self._rational(coeff)[1] == _MUL:
            num += [self._lit(coeff.p)] if coeff.p != 1 else []
            den.append(sp.Integer(coeff.q))
        elif coeff != 1:
            num.append(self._print(coeff))
        for f in sp.Mul.make_args(rest) if rest != 1 else ():
            if _neg_pow(f):
                den.append(sp.Pow(f.base, -f.exp))
            else:
                num.append(self.parenthesize(f, _MUL))
        text = sign + (" * ".join(num) if num else self._one)
        if len(den) == 1:
            return f"{text} / {self.parenthesize(den[0], _ATOM)}"
        if den:
            return f"{text} / ({' * '.join(self.parenthesize(d, _MUL) for d in den)})"
        return text

    def _print_Pow(self, expr: sp.Pow, rational: bool = False) -> str:
        b, x = expr.base, expr.exp
        if x.is_Integer and 1 <= abs(x) <= MAX_INT_POW:
            prod = " * ".join([self.parenthesize(b, _ATOM)] * abs(int(x)))
            return prod if x > 0 else f"{self._one} / {prod if x == -1 else f'({prod})'}"
        if x == sp.S.Half:
            return f"{self._fn('sqrt')}({self._print(b)})"
        if _neg_pow(expr):
            return f"{self._one} / {self.parenthesize(sp.Pow(b, -x), _ATOM)}"
        return f"{self._fn('pow')}({self._print(b)}, {self._print(x)})"

    def _print_MinMax(self, expr: sp.Min | sp.Max) -> str:
        name = self._fn("fmin" if isinstance(expr, sp.Min) else "fmax")
        text = self._print(expr.args[0])
        for a in expr.args[1:]:
            text = f"{name}({text}, {self._print(a)})"
        return text

    _print_Min = _print_Max = _print_MinMax

    def _print_Piecewise(self, expr: sp.Piecewise) -> str:
        if expr.args[-1].cond is not sp.true:
            raise ValueError(f"Piecewise needs a final (expr, True) branch: {expr}")
        head = "".join(f"{self._print(c)} ? {self._print(e)} : " for e, c in expr.args[:-1])
        return f"({head}{self._print(expr.args[-1].expr)})"

    def _print_Relational(self, expr: sp.core.relational.Relational) -> str:
        lhs, rhs = (self.parenthesize(a, _REL + 1) for a in (expr.lhs, expr.rhs))
        if expr.rel_op in ("==", "!="):  # IEEE equality, NaN unequal, without == (-Wfloat-equal)
            same = f"{lhs} <= {rhs} && {lhs} >= {rhs}"
            return same if expr.rel_op == "==" else f"!({same})"
        return f"{lhs} {expr.rel_op} {rhs}"

    def _print_AndOr(self, expr: sp.And | sp.Or) -> str:
        # an `&&` inside `||` is parenthesised (-Wparentheses)
        op, level = (" && ", _AND) if isinstance(expr, sp.And) else (" || ", _AND + 1)
        return op.join(self.parenthesize(a, level) for a in sorted(expr.args, key=default_sort_key))

    _print_And = _print_Or = _print_AndOr

    def _print_Not(self, expr: sp.Not) -> str:
        return "!" + self.parenthesize(expr.args[0], _ATOM)

    def value(self, expr: sp.Basic) -> str:
        """C text of an expression; a boolean is the condition itself, an ``int`` (0 or 1)."""
        return self._print(expr)


def _expandable(arg: sp.Expr) -> bool:
    """Whether ``arg`` is a sum / small multiple of symbols, e.g. ``q1 - 2*q2``."""
    terms = [t.as_coeff_Mul() for t in sp.Add.make_args(arg)]
    return (len(terms) > 1 or abs(terms[0][0]) > 1) and all(
        c.is_Integer and 1 <= abs(c) <= MAX_TRIG_MULTIPLE and r.is_Symbol for c, r in terms
    )


def _prepare(expr: sp.Basic, expand_trig: bool) -> sp.Basic:
    """Targeted trig expansion, then numeric constants (pi, sqrt(2), sin(1)) folded to Floats."""
    if expand_trig:
        expr = expr.replace(
            lambda e: isinstance(e, (sp.sin, sp.cos)) and _expandable(e.args[0]), sp.expand_trig
        )
    expr = expr.replace(
        lambda e: isinstance(e, sp.Expr) and e.is_number and not e.is_Rational and not e.is_Float,
        _real,
    )
    return expr.replace(  # x**2.0 -> x**2, x**0.5 -> sqrt(x): exact halves become Rationals
        lambda e: e.is_Pow and e.exp.is_Float and float(2 * e.exp).is_integer(),
        lambda e: sp.Pow(e.base, sp.Rational(int(2 * e.exp), 2)),
    )


def _hoist(e: sp.Basic, memo: dict, temps: list, fresh: Iterator[sp.Dummy]) -> sp.Basic:
    """Move non-atomic bases of small integer powers into temporaries (so x*x repeats a name)."""
    if not e.args:
        return e
    args = tuple(_hoist(a, memo, temps, fresh) for a in e.args)
    e = e.func(*args) if args != e.args else e
    if _small_pow(e) and not e.base.is_Symbol:
        if e.base not in memo:
            memo[e.base] = next(fresh)
            temps.append((memo[e.base], e.base))
        e = sp.Pow(memo[e.base], e.exp)
    return e


def count_ops(texts: Sequence[str]) -> OpCount:
    """Count binary +/-, ``*``, ``/`` and calls in C expression texts."""
    add = mul = div = call = 0
    for text in texts:
        toks = _TOKEN.findall(text)
        for i, tok in enumerate(toks):
            prev = toks[i - 1] if i else ""
            operand = bool(prev) and (prev[0].isalnum() or prev[0] in "_.)]")
            nxt = toks[i + 1] if i + 1 < len(toks) else ""
            add += tok in ("+", "-") and operand
            mul += tok == "*"
            div += tok == "/"
            call += (tok[0].isalpha() or tok[0] == "_") and nxt == "("
    return OpCount(add, mul, div, call)


def print_block(
    outputs: Sequence[tuple[str, sp.Expr]],
    inputs: Mapping[sp.Symbol, str],
    *,
    scalar: str = "double",
    prefix: str,
    temp_name: str = "w",
    expand_trig: bool = True,
) -> CBlock:
    """Print output expressions as C, sharing common subexpressions as temporaries.

    Parameters
    ----------
    outputs : sequence of (str, sympy expression)
        C lvalue (e.g. ``"xdot[2]"``) and its expression; a boolean prints as the condition
        (an ``int``, for an ``int`` lvalue or an ``if``).
    inputs : mapping of Symbol to str
        C access text of every symbol the expressions may use (``theta1 -> "x[0]"``).
    scalar : {"double", "float"}
        C floating type; ``"float"`` uses ``sinf``/``1.0f``-style names and literals.
    prefix : str
        Prefix of the helper functions ``<prefix>_sign``, ``<prefix>_wrap``, ``<prefix>_step``.
    temp_name : str
        Temporaries are named ``<temp_name>0``, ``<temp_name>1``, ... in order of use.
    expand_trig : bool
        Expand sin/cos of sums and small multiples into sin/cos of single symbols.

    Returns
    -------
    CBlock
        Temporaries, outputs and the operation count, identical for identical input.

    Raises
    ------
    ValueError
        For a free symbol not in ``inputs``, a name clash, or an unprintable expression.
    """
    c_literal(0.0, scalar)  # checks the scalar type
    if not re.fullmatch(r"[A-Za-z_]\w*", temp_name) or not re.fullmatch(r"[A-Za-z_]\w*", prefix):
        raise ValueError(f"temp_name {temp_name!r} and prefix {prefix!r} must be C identifiers")
    if clash := sorted(t for t in inputs.values() if re.fullmatch(rf"{temp_name}\d+", t)):
        raise ValueError(f"input access text clashes with temporaries: {', '.join(clash)}")
    exprs = [sp.sympify(e) for _, e in outputs]
    if unknown := set().union(*(e.free_symbols for e in exprs)) - set(inputs):
        names = ", ".join(sorted(str(s) for s in unknown))
        hint = (
            " (same name, other assumptions: use modelgen.model.sym.symbol)"
            if {s.name for s in unknown} & {s.name for s in inputs}
            else ""
        )
        raise ValueError(f"expression uses symbols that are not inputs: {names}{hint}")
    exprs = [_prepare(e, expand_trig) for e in exprs]
    fresh = (sp.Dummy(f"_t{i:06d}") for i in itertools.count())
    repl, reduced = sp.cse(exprs, symbols=fresh)
    inline: dict[sp.Symbol, sp.Basic] = {}
    memo: dict[sp.Basic, sp.Dummy] = {}
    temps: list[tuple[sp.Dummy, sp.Basic]] = []
    for sym, e in repl:
        e = e.xreplace(inline)
        if _is_bool(e) or (-e).is_Atom:  # no boolean or `-x` temporaries
            inline[sym] = e
            continue
        e = _hoist(e, memo, temps, fresh)
        temps.append((sym, e))
    reduced = [_hoist(e.xreplace(inline), memo, temps, fresh) for e in reduced]
    c_names = dict(inputs) | {s: f"{temp_name}{k}" for k, (s, _) in enumerate(temps)}
    printer = _CPrinter(c_names, scalar, prefix)
    temporaries = tuple(CAssign(c_names[s], printer.value(e)) for s, e in temps)
    outs = tuple(
        CAssign(lhs, printer.value(e)) for (lhs, _), e in zip(outputs, reduced, strict=True)
    )
    return CBlock(temporaries, outs, count_ops([a.rhs for a in temporaries + outs]))
