"""Design -> ControlLaws: every control law of the model as a sympy expression with numbers in.

One source for both evaluators: the C printer (generated controller) and
:mod:`modelgen.controller` (the Python reference), so the two cannot drift apart.
Expressions are over the state symbols and ``t`` only: parameters, gains, the energy names
(E, E_target, T, V) and the LQR cost-to-go (``cost`` = dx' S dx) are substituted here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy as sp

from .design import Design
from .mechanics import DerivedModel
from .spec import ModelSpec
from .sym import TIME, law_symbol, symbol, wrap

_TRIG = (sp.sin, sp.cos, sp.tan)


@dataclass(frozen=True)
class ControlLaws:
    """The controller, as expressions and tables.

    Attributes
    ----------
    x_eq, u_eq : ndarray
        The balance equilibrium.
    K : ndarray
        NU x NX gain, ``u = u_eq - K dx``.
    periodic : tuple of bool
        Per state: an angle whose error is wrapped to (-pi, pi] in the balance law.
    reference : tuple of Expr or None
        x_ref(t) per state when ``control.balance.reference`` tracks something.
    balance_when, coast_when : Boolean or None
        The switcher's conditions (None: balance always, no coast).
    swingup : tuple of Expr or None
        Raw swing-up input per input, before saturation.
    u_min, u_max : ndarray
        Saturation limits (infinite where the model gives none).
    """

    x_eq: np.ndarray
    u_eq: np.ndarray
    K: np.ndarray
    S: np.ndarray | None
    periodic: tuple[bool, ...]
    reference: tuple[sp.Expr, ...] | None
    balance_when: sp.Basic | None
    coast_when: sp.Basic | None
    swingup: tuple[sp.Expr, ...] | None
    u_min: np.ndarray
    u_max: np.ndarray
    E_target: float


def periodic_coordinates(dm: DerivedModel) -> set[sp.Symbol]:
    """Angles: coordinates that turn a body, or enter the equations and energy only through
    sin, cos and tan."""
    exprs = list(dm.M) + list(dm.h) + list(dm.B) + list(dm.zdot) + [dm.energy]
    out = set(dm.rotations)
    for q in dm.q:
        def hide(e, q=q):
            return e.replace(lambda a: isinstance(a, _TRIG) and a.has(q), lambda a: sp.Integer(0))
        if any(e.has(q) for e in exprs) and not any(hide(e).has(q) for e in exprs):
            out.add(q)
    return out


def state_error(dm: DerivedModel, x_ref, periodic) -> list[sp.Expr]:
    """dx_i = x_i - x_ref_i, wrapped for periodic states."""
    return [wrap(s - r) if p else s - r for s, r, p in zip(dm.states, x_ref, periodic)]


def control_laws(spec: ModelSpec, dm: DerivedModel, de: Design) -> ControlLaws:
    """Collect the controller of ``spec`` as expressions (see :class:`ControlLaws`)."""
    per = periodic_coordinates(dm)
    periodic = tuple(s in per for s in dm.states)
    x_eq = np.asarray(de.x_eq, dtype=float)
    K = np.asarray(de.balance.K, dtype=float)
    subs = _substitutions(spec, dm, de, x_eq, periodic)
    ctl = spec.control
    bal = ctl.balance
    reference = None
    if bal is not None and bal.reference:
        reference = tuple(
            dm.numeric(bal.reference[str(s)]).xreplace(subs) if str(s) in bal.reference
            else sp.Float(float(v)) for s, v in zip(dm.states, x_eq))
    sw = ctl.switch
    conds = [None if sw is None or c is None else dm.numeric(c).xreplace(subs)
             for c in ((sw.balance_when, sw.coast_when) if sw else (None, None))]
    lo = np.array([ctl.limits.get(n, (-np.inf, np.inf))[0] for n in spec.inputs], dtype=float)
    hi = np.array([ctl.limits.get(n, (-np.inf, np.inf))[1] for n in spec.inputs], dtype=float)
    return ControlLaws(
        x_eq=x_eq, u_eq=np.asarray(de.u_eq, dtype=float), K=K, S=de.balance.S,
        periodic=periodic, reference=reference, balance_when=conds[0], coast_when=conds[1],
        swingup=_swingup(spec, dm, subs), u_min=lo, u_max=hi,
        E_target=float(subs[law_symbol("E_target")]),
    )


def _substitutions(spec, dm, de, x_eq, periodic) -> dict:
    """Numbers and expressions for the law-language names."""
    num = dm.numeric
    E = num(dm.energy)
    E_target = E.xreplace(dict(zip(dm.states, (sp.Float(v) for v in x_eq))))
    subs = {law_symbol("E"): E, law_symbol("E_target"): sp.Float(float(E_target)),
            law_symbol("T"): num(dm.kinetic), law_symbol("V"): num(dm.potential)}
    if spec.control.swingup is not None:
        subs.update({symbol(g): sp.Float(v) for g, v in spec.control.swingup.gains.items()})
    if de.balance.S is not None:
        dx = sp.Matrix(state_error(dm, [sp.Float(v) for v in x_eq], periodic))
        subs[law_symbol("cost")] = (dx.T * sp.Matrix(de.balance.S.tolist()) * dx)[0]
    else:
        subs[law_symbol("cost")] = sp.Integer(0)
    return subs


def _swingup(spec: ModelSpec, dm: DerivedModel, subs) -> tuple[sp.Expr, ...] | None:
    law = spec.control.swingup
    if law is None:
        return None
    if law.law == "expression":
        raw = [dm.numeric(law.expression[n]).xreplace(subs) if n in law.expression
               else sp.Integer(0) for n in spec.inputs]
        kick = law.options.get("kick")
        if kick is not None:
            # a pendulum at rest exactly at the bottom gives an energy law nothing to work
            # with (sign(0) = 0): push with `kick` whenever the law's output is exactly zero
            raw = [sp.Piecewise((sp.Float(kick), sp.Eq(e, 0)), (e, True)) for e in raw]
        return tuple(raw)
    if law.law == "collocated_pfl_pd":
        return (collocated_pfl(spec, dm, law.coordinate, law.target, law.kp, law.kd),)
    raise spec.source.error("control.swingup.law", f"no generator for law {law.law!r}")


def collocated_pfl(spec, dm, coordinate, target, kp, kd) -> sp.Expr:
    """u making q_a'' = v, v = kp (target - q_a) - kd q_a' (Spong's collocated PFL).

    With a the actuated coordinate and r the rest, ``u = (beta v - alpha) / B_a`` where
    ``beta = M_aa - M_ar M_rr^-1 M_ra`` and ``alpha = -h_a + M_ar M_rr^-1 h_r``.
    """
    key = "control.swingup"
    a = spec.coordinates.index(coordinate)
    rest = [i for i in range(dm.nq) if i != a]
    M, h, B = dm.numeric(dm.M), dm.numeric(dm.h), dm.numeric(dm.B)
    if len(rest) > 2:
        raise spec.source.error(key, "collocated PFL is generated for up to 3 coordinates")
    if any(B[i, 0] != 0 for i in rest) or B[a, 0] == 0:
        raise spec.source.error(f"{key}.coordinate",
                                f"the input must act on '{coordinate}' alone for collocated PFL")
    Mrr = M.extract(rest, rest)
    Mar = M.extract([a], rest)
    Mrr_inv = Mrr.inv() if rest else Mrr
    beta = M[a, a] - (Mar * Mrr_inv * Mar.T)[0] if rest else M[a, a]
    alpha = -h[a] + (Mar * Mrr_inv * h.extract(rest, [0]))[0] if rest else -h[a]
    q, qd = dm.q[a], dm.qd[a]
    v = sp.Float(kp) * (dm.numeric(target) - q) - sp.Float(kd) * qd
    return (beta * v - alpha) / B[a, 0]


TIME_SYMBOL = symbol(TIME)
