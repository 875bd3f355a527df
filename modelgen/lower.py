"""Built model -> one small view-model per generated C file.

Every decision about names, types and literals is made here and in :mod:`modelgen.printing`;
the templates only loop over what these dataclasses hold and never see sympy.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import sympy as sp

from .laws import TIME_SYMBOL, ControlLaws, control_laws, periodic_coordinates
from .mechanics import DerivedModel
from .pipeline import Built
from .printing import CBlock, c_literal, print_block


@dataclass(frozen=True)
class Entry:
    """One documented vector element: index macro, name and unit."""

    index: int
    name: str
    macro: str
    unit: str


@dataclass(frozen=True)
class Common:
    """What every file shares: prefix, scalar type, provenance and literals."""

    p: str            # symbol prefix, e.g. "pendubot"
    P: str            # macro prefix, e.g. "PENDUBOT"
    real: str         # "pendubot_real"
    scalar: str       # "double" | "float"
    model_file: str
    model_hash: str
    description: str
    nx: int
    nq: int
    nu: int
    ny: int
    zero: str
    one: str
    two: str
    half: str
    six: str
    math_suffix: str  # "" or "f": sin / sinf for hand-written calls in templates


@dataclass(frozen=True)
class HeaderView:
    c: Common
    states: tuple[Entry, ...]
    inputs: tuple[Entry, ...]
    outputs: tuple[Entry, ...]
    limits: tuple[tuple[str, str, str], ...]  # (input, lo, hi) as literals


@dataclass(frozen=True)
class ModelView:
    c: Common
    q_index: tuple[int, ...]      # state index of each coordinate
    qd_index: tuple[int, ...]     # state index of each velocity
    z_index: tuple[int, ...]      # state index of each extra state
    forward: CBlock               # M[], rhs[] = B u - h, zdot[]
    mass_matrix: CBlock
    bias: CBlock
    input_matrix: CBlock
    jacobian: CBlock              # after qdd is known: rjx[], Bq[], zjx[], zju[]
    energy: CBlock
    outputs: CBlock


@dataclass(frozen=True)
class ControllerView:
    c: Common
    K: tuple[str, ...]            # row-major literals
    x_eq: tuple[str, ...]
    u_eq: tuple[str, ...]
    u_min: tuple[str, ...]
    u_max: tuple[str, ...]
    periodic: tuple[int, ...]     # indices of wrapped states
    reference: CBlock | None      # xref[i] = x_ref_i(t)
    balance_when: CBlock | None   # flag = ...
    coast_when: CBlock | None
    swingup: CBlock | None        # u[i] = ...
    uses_time: bool


def _common(b: Built, scalar: str) -> Common:
    p = b.spec.name
    lit = lambda v: c_literal(v, scalar)  # noqa: E731
    return Common(
        p=p, P=p.upper(), real=f"{p}_real", scalar=scalar,
        model_file=Path(b.path).name, model_hash=b.spec.source.sha256[:16],
        description=" ".join(b.spec.description.split()),
        nx=b.derived.nx, nq=b.derived.nq, nu=b.derived.nu, ny=len(b.derived.outputs),
        zero=lit(0.0), one=lit(1.0), two=lit(2.0), half=lit(0.5), six=lit(6.0),
        math_suffix="f" if scalar == "float" else "",
    )


def _state_names(dm: DerivedModel) -> dict[sp.Symbol, str]:
    names = {s: f"x[{i}]" for i, s in enumerate(dm.states)}
    names.update({s: f"u[{i}]" for i, s in enumerate(dm.u)})
    return names


def _block(c: Common, outputs, names, **kw) -> CBlock:
    return print_block(outputs, names, scalar=c.scalar, prefix=c.p, **kw)


def _flat(lhs: str, matrix) -> list[tuple[str, sp.Expr]]:
    return [(f"{lhs}[{k}]", e) for k, e in enumerate(sp.Matrix(matrix))]


def lower_header(b: Built, scalar: str) -> HeaderView:
    c = _common(b, scalar)
    dm, spec = b.derived, b.spec
    per = periodic_coordinates(dm)
    qd_of = dict(zip(dm.qd, dm.q))

    def unit(s: sp.Symbol) -> str:
        if s in dm.q:
            return "rad" if s in per else "m"
        if s in qd_of:
            return "rad/s" if qd_of[s] in per else "m/s"
        return "-"

    states = tuple(Entry(i, str(s), f"{c.P}_X_{str(s).upper()}", unit(s))
                   for i, s in enumerate(dm.states))
    inputs = tuple(Entry(i, n, f"{c.P}_U_{n.upper()}", "-") for i, n in enumerate(spec.inputs))
    outputs = tuple(Entry(i, lab, f"{c.P}_Y{i}", "-") for i, lab in enumerate(spec.output_labels))
    limits = tuple((n, c_literal(lo, scalar) if np.isfinite(lo) else "-inf",
                    c_literal(hi, scalar) if np.isfinite(hi) else "inf")
                   for n, (lo, hi) in ((n, spec.control.limits.get(n, (-np.inf, np.inf)))
                                        for n in spec.inputs))
    return HeaderView(c, states, inputs, outputs, limits)


def lower_model(b: Built, scalar: str) -> ModelView:
    c = _common(b, scalar)
    dm = b.derived
    num = dm.numeric
    names = _state_names(dm)
    M, h, B = num(dm.M), num(dm.h), num(dm.B)
    rhs = (B * sp.Matrix(dm.u) if dm.u else sp.zeros(dm.nq, 1)) - h
    zdot = num(dm.zdot)
    forward = _block(c, _flat("M", M) + _flat("rhs", rhs) + _flat("zdot", zdot), names)
    jnames = dict(names)
    jnames.update({s: f"qdd[{i}]" for i, s in enumerate(dm.qdd)})
    jac = _block(c, _flat("rjx", num(dm.residual_jac_x)) + _flat("Bq", B)
                 + _flat("zjx", num(dm.zdot_jac_x)) + _flat("zju", num(dm.zdot_jac_u)), jnames,
                 temp_name="s")
    idx = {s: i for i, s in enumerate(dm.states)}
    return ModelView(
        c=c, q_index=tuple(idx[s] for s in dm.q), qd_index=tuple(idx[s] for s in dm.qd),
        z_index=tuple(idx[s] for s in dm.z), forward=forward,
        mass_matrix=_block(c, _flat("M", M), names), bias=_block(c, _flat("h", h), names),
        input_matrix=_block(c, _flat("B", B), names), jacobian=jac,
        energy=_block(c, [("e", num(dm.energy))], names),
        outputs=_block(c, _flat("y", num(dm.outputs)), names),
    )


def lower_controller(b: Built, scalar: str, laws: ControlLaws | None = None) -> ControllerView:
    c = _common(b, scalar)
    dm = b.derived
    laws = laws or control_laws(b.spec, dm, b.design)
    names = _state_names(dm)
    names[TIME_SYMBOL] = "t"
    lit = lambda v: c_literal(float(v), scalar)  # noqa: E731

    def lim(v: float) -> str:
        return lit(v) if np.isfinite(v) else ("-HUGE_VAL" if v < 0 else "HUGE_VAL") + (
            "F" if scalar == "float" else "")

    def cond(e):
        return None if e is None else _block(c, [("flag", e)], names)

    blocks = [laws.reference, laws.balance_when, laws.coast_when, laws.swingup]
    uses_time = any(TIME_SYMBOL in sp.Tuple(*(b if isinstance(b, tuple) else (b,))).free_symbols
                    for b in blocks if b is not None)
    return ControllerView(
        c=c, K=tuple(lit(v) for v in laws.K.reshape(-1)), x_eq=tuple(lit(v) for v in laws.x_eq),
        u_eq=tuple(lit(v) for v in laws.u_eq), u_min=tuple(lim(v) for v in laws.u_min),
        u_max=tuple(lim(v) for v in laws.u_max),
        periodic=tuple(i for i, p in enumerate(laws.periodic) if p),
        reference=None if laws.reference is None else
        _block(c, _flat("xref", sp.Matrix(laws.reference)), names),
        balance_when=cond(laws.balance_when), coast_when=cond(laws.coast_when),
        swingup=None if laws.swingup is None else
        _block(c, _flat("u", sp.Matrix(laws.swingup)), names),
        uses_time=uses_time,
    )
