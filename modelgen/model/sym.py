"""The symbols and special functions every stage shares.

All model symbols are real sympy Symbols created through :func:`symbol`, so that two stages
that name the same thing get the same object. The model language's functions that sympy lacks
(``wrap``, ``step``) are small sympy Functions with the derivative the controller needs.
"""

from __future__ import annotations

import sympy as sp

TIME = "t"
VELOCITY_SUFFIX = "_dot"


def symbol(name: str) -> sp.Symbol:
    """The model symbol called ``name`` (real-valued)."""
    return sp.Symbol(name, real=True)


def velocity_name(coordinate: str) -> str:
    """``theta1`` -> ``theta1_dot``."""
    return coordinate + VELOCITY_SUFFIX


class wrap(sp.Function):  # noqa: N801 - the model language's name
    """Angle wrapped to (-pi, pi]. Derivative 1 almost everywhere."""

    nargs = 1

    @classmethod
    def eval(cls, a: sp.Basic) -> sp.Basic | None:
        if a.is_Number:
            v = sp.Float(a) if not a.is_Rational else a
            two_pi = 2 * sp.pi
            r = v - two_pi * sp.floor((v + sp.pi) / two_pi)
            # map -pi to +pi so the range is (-pi, pi]
            if sp.simplify(r + sp.pi) == 0:
                return sp.pi
            return r
        return None

    def fdiff(self, argindex: int = 1) -> sp.Basic:
        return sp.Integer(1)


class step(sp.Function):  # noqa: N801 - the model language's name
    """Unit step: 0 for a < 0, else 1. Derivative 0 almost everywhere."""

    nargs = 1

    @classmethod
    def eval(cls, a: sp.Basic) -> sp.Basic | None:
        if a.is_Number:
            return sp.Integer(0) if a < 0 else sp.Integer(1)
        return None

    def fdiff(self, argindex: int = 1) -> sp.Basic:
        return sp.Integer(0)


def sat(v: sp.Expr, lo: sp.Expr, hi: sp.Expr) -> sp.Expr:
    """``v`` clamped to [lo, hi]."""
    return sp.Min(sp.Max(v, lo), hi)


def strip_distributions(expr: sp.Expr) -> sp.Expr:
    """Replace DiracDelta terms (derivatives of sign/abs at 0) by 0: measure-zero kinks."""
    return expr.replace(lambda e: isinstance(e, sp.DiracDelta), lambda e: sp.Integer(0))


#: Names the swing-up and switch expressions may use for the energy and the LQR cost-to-go.
#: They get reserved internal symbols, so that a declared parameter called ``E`` or ``V`` (which
#: always wins) can never be confused with them.
LAW_NAMES = ("E", "E_target", "T", "V", "cost")


def law_symbol(name: str) -> sp.Symbol:
    """The internal symbol behind the law-language name ``name`` (E, E_target, T, V, cost)."""
    return symbol("__" + name)
