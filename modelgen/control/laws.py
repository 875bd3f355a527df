"""Design -> ControlLaws: every control law of the model as a sympy expression with numbers in.

One source for both evaluators: the C printer (generated controller) and
:mod:`modelgen.control.reference` (the Python reference), so the two cannot drift apart.
Expressions are over the state symbols, ``t`` and the law's named constants
(:attr:`ControlLaws.constants`: the swing-up gains, the PFL's kp, kd and target, the kick),
which stay symbols so that the generated C declares them by name, and the LQR cost-to-go
``cost`` (:attr:`ControlLaws.cost` = dx' S dx), which stays a symbol so that the generated C
computes it once; the model parameters and the energy names (E, E_target, T, V) are substituted
here. Evaluate with :meth:`ControlLaws.numeric` for the constants' values and the cost.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
import numpy.typing as npt
import sympy as sp

from ..dynamics.mechanics import DerivedModel
from ..model.spec import ModelSpec
from ..model.sym import TIME, law_symbol, symbol, wrap
from .design import Design
from .trajectory_law import TrajectoryLaw

_TRIG = (sp.sin, sp.cos, sp.tan)

#: Default bound on |x_i| per kind of state; beyond it (or not finite) the controller faults.
#: A coordinate with a declared ``travel`` (and its velocity's kind) is bounded by its travel.
STATE_BOUNDS = {"angle": 1e4, "position": 1e3, "velocity": 1e4, "extra": 1e6}
#: A guarded quantity is singular below this fraction of its value at the balance equilibrium
GUARD_RELATIVE = 1e-6
#: ... or below this where that value is 0 (representable as a normal float)
GUARD_ABSOLUTE = 1e-30
#: The blocks of a controller that can carry guards, in the order the controller evaluates them
GUARDED_BLOCKS = ("balance_when", "coast_when", "reference", "swingup")


@dataclass(frozen=True)
class Guard:
    """A quantity a law divides by (or, ``positive``, one that must stay positive).

    The controller evaluates it before the law and faults when ``|expr| < eps`` (``expr < eps``
    for a positive one) or it is not finite, so the law never divides by (near) zero.
    ``level`` orders nested denominators: a guard of level k divides only by guards of levels
    below k, which are checked first.
    """

    expr: sp.Expr
    eps: float
    positive: bool = False
    level: int = 0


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
    u_reference : tuple of Expr or None
        u_ref(t) per input (feedforward, replacing u_eq) when the reference names an input.
    balance_when, coast_when : Boolean or None
        The switcher's conditions (None: balance always, no coast).
    swingup : tuple of Expr or None
        Raw swing-up input per input, before saturation.
    u_min, u_max : ndarray
        Saturation limits (infinite where the model gives none).
    constants : tuple of (Symbol, float)
        The law's named constants, in the model file's order: each symbol is named by its key
        in the model file (``control.swingup.gains.kE``, ``control.swingup.kp``; a dotted name
        no model identifier can take) and appears in the expressions above in place of its
        value. Only the constants some expression reads are listed.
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
    #: per state: x_i below x_min_i or above x_max_i (or not finite) gives FAULT
    x_min: np.ndarray = field(default_factory=lambda: np.zeros(0))
    x_max: np.ndarray = field(default_factory=lambda: np.zeros(0))
    #: block name (:data:`GUARDED_BLOCKS`) -> its guards, inner ones first
    guards: dict = field(default_factory=dict)
    #: method pid: NU x NI integral gain, the integrated state indices, and the sample time
    Ki: np.ndarray | None = None
    integrated: tuple[int, ...] = ()
    dt: float | None = None
    u_reference: tuple[sp.Expr, ...] | None = None
    constants: tuple[tuple[sp.Symbol, float], ...] = ()
    #: dx' S dx (angles of dx wrapped) that the symbol ``cost`` stands for, or None
    cost: sp.Expr | None = None
    #: law trajectory: the planned swing-up's tables and bands (``swingup`` is then None)
    trajectory: TrajectoryLaw | None = None

    def state_within(self, x: npt.ArrayLike) -> bool:
        """Whether every state of ``x`` is finite and within [x_min, x_max] (else FAULT)."""
        x = np.asarray(x, dtype=float)
        return bool(np.all((x >= self.x_min) & (x <= self.x_max)))  # NaN fails both

    def numeric(self, expr: sp.Basic | None) -> sp.Basic | None:
        """``expr`` (an expression, or None) with the named constants replaced by their values
        and ``cost`` by :attr:`cost`."""
        if expr is None:
            return expr
        subs: dict = {s: sp.Float(v) for s, v in self.constants}
        if self.cost is not None:
            subs[COST] = self.cost
        return sp.sympify(expr).xreplace(subs) if subs else expr


def spec_parameters(spec: ModelSpec) -> dict[sp.Symbol, float]:
    """The model's parameters by symbol, their values."""
    return {symbol(k): float(v) for k, v in spec.parameters.items()}


def constant_symbol(key: str) -> sp.Symbol:
    """The symbol of the law constant at ``key`` in the model file (``control.swingup.kp``)."""
    return symbol(key)


def constant_name(c: sp.Symbol) -> str:
    """The short name of a law constant (``kp`` of ``control.swingup.kp``)."""
    return c.name.rsplit(".", 1)[-1]


def periodic_coordinates(dm: DerivedModel) -> set[sp.Symbol]:
    """Angles: coordinates that turn a body, or enter the equations and energy only through
    sin, cos and tan."""
    exprs = list(dm.M) + list(dm.h) + list(dm.B) + list(dm.zdot) + [dm.energy]
    out = set(dm.rotations)
    for q in dm.q:

        def hide(e: sp.Expr, q: sp.Symbol = q) -> sp.Expr:
            return e.replace(lambda a: isinstance(a, _TRIG) and a.has(q), lambda a: sp.Integer(0))

        if any(e.has(q) for e in exprs) and not any(hide(e).has(q) for e in exprs):
            out.add(q)
    return out


def free_coordinates(dm: DerivedModel, declared: Iterable[str] = ()) -> set[sp.Symbol]:
    """The coordinates with no restoring target: those ``declared`` (``control.free``) and the
    angles that nothing in the equations depends on (a Furuta arm, a reaction wheel). No force
    brings them back, so a swing-up may end anywhere in them and only their speed is judged."""
    exprs = list(dm.M) + list(dm.h) + list(dm.B) + list(dm.zdot)
    per = periodic_coordinates(dm)
    names = set(declared)
    return {q for q in dm.q if str(q) in names or (q in per and not any(e.has(q) for e in exprs))}


def state_error(
    dm: DerivedModel, x_ref: Sequence[sp.Expr], periodic: Sequence[bool]
) -> list[sp.Expr]:
    """dx_i = x_i - x_ref_i, wrapped for periodic states."""
    return [wrap(s - r) if p else s - r for s, r, p in zip(dm.states, x_ref, periodic, strict=True)]


def periodic_states(dm: DerivedModel) -> tuple[bool, ...]:
    """Per state: whether it is an angle (:func:`periodic_coordinates`)."""
    per = periodic_coordinates(dm)
    return tuple(s in per for s in dm.states)


def control_laws(
    spec: ModelSpec,
    dm: DerivedModel,
    de: Design,
    trajectory: TrajectoryLaw | None = None,
    keep_parameters: bool = False,
) -> ControlLaws:
    """Collect the controller of ``spec`` as expressions (see :class:`ControlLaws`);
    ``trajectory`` is the ``trajectory`` law's design (:mod:`modelgen.control.trajectory_law`).

    ``keep_parameters``: the model's parameters stay symbols in the expressions (the generated
    C's run-time parameters, ``codegen.parameters: runtime``) instead of their values; the
    tables (gain, equilibrium, bounds), the guards' thresholds and :attr:`ControlLaws.E_target`
    are the same numbers either way.
    """
    constants = _constants(spec, dm, trajectory)  # numbers in either case
    at_nominal: dict[sp.Symbol, sp.Float] = {}
    if keep_parameters:
        dm = replace(dm, params={})  # dm.numeric leaves the parameters as they are
        at_nominal = {s: sp.Float(v) for s, v in spec_parameters(spec).items()}
    per = periodic_coordinates(dm)
    periodic = periodic_states(dm)
    x_eq = np.asarray(de.x_eq, dtype=float)
    K = np.asarray(de.balance.K, dtype=float)
    subs = _substitutions(spec, dm, de, x_eq, periodic)
    subs.update({_key_symbol(c): c for c, _ in constants if _key_symbol(c) is not None})
    ctl = spec.control
    bal = ctl.balance
    reference = u_reference = None
    names = [str(s) for s in dm.states]
    if bal is not None and any(k in names for k in bal.reference):
        reference = tuple(
            dm.numeric(bal.reference[str(s)]).xreplace(subs)
            if str(s) in bal.reference
            else _number(v)
            for s, v in zip(dm.states, x_eq, strict=True)
        )
    if bal is not None and any(k in spec.inputs for k in bal.reference):
        u_reference = tuple(
            dm.numeric(bal.reference[n]).xreplace(subs) if n in bal.reference else _number(v)
            for n, v in zip(spec.inputs, de.u_eq, strict=True)
        )
    sw = ctl.switch
    conds = [
        None if sw is None or c is None else dm.numeric(c).xreplace(subs)
        for c in ((sw.balance_when, sw.coast_when) if sw else (None, None))
    ]
    if trajectory is not None and conds[0] is None:  # balance takes over below the handover
        conds[0] = sp.StrictLessThan(COST, constant_symbol(HANDOVER_KEY))
    lo = np.array([ctl.limits.get(n, (-np.inf, np.inf))[0] for n in spec.inputs], dtype=float)
    hi = np.array([ctl.limits.get(n, (-np.inf, np.inf))[1] for n in spec.inputs], dtype=float)
    swingup, positive = _swingup(spec, dm, subs, dict(constants))
    blocks = {
        "balance_when": (conds[0],),
        "coast_when": (conds[1],),
        "reference": (reference or ()) + (u_reference or ()),
        "swingup": swingup,
    }
    cost = _cost(dm, de, x_eq, periodic)
    _check_cost_defined(spec, blocks, cost)
    used = set().union(
        *(sp.sympify(e).free_symbols for v in blocks.values() for e in v or () if e is not None)
    )
    kept = tuple((c, v) for c, v in constants if c in used)
    at_eq = dict(zip(dm.states, (sp.Float(v) for v in x_eq), strict=True))
    at_eq[TIME_SYMBOL] = sp.Integer(0)
    at_eq.update({c: sp.Float(v) for c, v in kept})
    at_eq[COST] = sp.Integer(0)  # dx' S dx vanishes at the equilibrium
    at_eq.update(at_nominal)
    known = frozenset(c for c, _ in kept) | frozenset(at_nominal)
    guards = {
        k: find_guards(
            [e for e in (v or ()) if e is not None],
            at_eq,
            positive if k == "swingup" else (),
            constants=known,
        )
        for k, v in blocks.items()
    }
    g = de.balance
    x_min, x_max = state_bounds(dm, per, spec.travel)
    return ControlLaws(
        x_eq=x_eq,
        u_eq=np.asarray(de.u_eq, dtype=float),
        K=K,
        S=g.S,
        periodic=periodic,
        reference=reference,
        balance_when=conds[0],
        coast_when=conds[1],
        swingup=swingup,
        u_min=lo,
        u_max=hi,
        u_reference=u_reference,
        E_target=float(subs[law_symbol("E_target")].xreplace(at_nominal)),
        x_min=x_min,
        x_max=x_max,
        guards={k: v for k, v in guards.items() if v},
        Ki=g.Ki,
        integrated=g.integrated,
        dt=ctl.sample_time if g.Ki is not None else None,
        constants=kept,
        cost=cost,
        trajectory=trajectory,
    )


def _number(v: float) -> sp.Expr:
    """``v`` as a sympy number (an exact 0, which the C printer takes, for zero)."""
    return sp.Integer(0) if v == 0 else sp.Float(float(v))


def state_bounds(
    dm: DerivedModel, per: set, travel: Mapping[str, tuple[float, float]] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(x_min, x_max) the controller accepts, per state: a coordinate's declared ``travel``
    (``ModelSpec.travel``), else +-:data:`STATE_BOUNDS` by kind of state."""
    kind = {}
    for q, qd in zip(dm.q, dm.qd, strict=True):
        kind[q] = "angle" if q in per else "position"
        kind[qd] = "velocity"
    hi = np.array([STATE_BOUNDS[kind.get(s, "extra")] for s in dm.states], dtype=float)
    lo = -hi
    for q, (a, b) in (travel or {}).items():
        i = dm.state_index(q)
        lo[i], hi[i] = a, b
    return lo, hi


def denominators(e: sp.Basic, constants: frozenset = frozenset()) -> list[sp.Expr]:
    """The non-constant denominators of ``e``, inner ones before the ones containing them.

    A denominator over numbers and ``constants`` (the law's named constants) alone is constant.
    """
    out: list[sp.Expr] = []

    def visit(a: sp.Basic) -> None:
        for b in a.args:
            visit(b)
        if (
            isinstance(a, sp.Pow)
            and a.exp.is_number
            and a.exp.is_negative
            and a.base.free_symbols - constants
            and a.base not in out
        ):
            out.append(a.base)

    visit(e)
    return out


def find_guards(
    exprs: Iterable[sp.Expr],
    at_eq: Mapping[sp.Symbol, sp.Expr],
    positive: Sequence[sp.Expr] = (),
    constants: frozenset[sp.Symbol] = frozenset(),
) -> tuple[Guard, ...]:
    """Guards for every denominator of ``exprs`` (found in the expressions) and for each
    expression of ``positive``; eps from their values at the balance equilibrium (``at_eq``
    gives the states, ``t`` and the named ``constants`` their values)."""
    found: list[tuple[sp.Expr, bool]] = []
    for e in list(positive) + list(exprs):
        for d in denominators(e, constants):
            if all(d != f for f, _ in found):
                found.append((d, False))
    found += [(p, True) for p in positive]
    out: list[Guard] = []
    for d, pos in found:
        inner = [g for g in out if any(g.expr == b for b in denominators(d, constants))]
        level = 1 + max((g.level for g in inner), default=-1)
        try:
            nominal = abs(complex(d.xreplace(at_eq).evalf()))
        except (TypeError, ValueError):
            nominal = float("nan")
        eps = GUARD_RELATIVE * nominal if np.isfinite(nominal) and nominal > 0 else GUARD_ABSOLUTE
        out.append(Guard(d, float(max(eps, GUARD_ABSOLUTE)), pos, level))
    return tuple(sorted(out, key=lambda g: g.level))


def _substitutions(
    spec: ModelSpec, dm: DerivedModel, de: Design, x_eq: np.ndarray, periodic: Sequence[bool]
) -> dict[sp.Symbol, sp.Expr]:
    """Numbers and expressions for the law-language names."""
    num = dm.numeric
    E = num(dm.energy)
    E_target = E.xreplace(dict(zip(dm.states, (sp.Float(v) for v in x_eq), strict=True)))
    subs = {
        law_symbol("E"): E,
        law_symbol("E_target"): sp.Float(float(E_target)) if E_target.is_number else E_target,
        law_symbol("T"): num(dm.kinetic),
        law_symbol("V"): num(dm.potential),
    }
    return subs


def _cost(
    dm: DerivedModel, de: Design, x_eq: np.ndarray, periodic: Sequence[bool]
) -> sp.Expr | None:
    """dx' S dx at the balance equilibrium, angles of dx wrapped; None without S."""
    if de.balance.S is None:
        return None
    dx = sp.Matrix(state_error(dm, [sp.Float(v) for v in x_eq], periodic))
    return (dx.T * sp.Matrix(de.balance.S.tolist()) * dx)[0]


def _constants(
    spec: ModelSpec, dm: DerivedModel, trajectory: TrajectoryLaw | None = None
) -> list[tuple[sp.Symbol, float]]:
    """The swing-up law's named constants, in the model file's order (see
    :attr:`ControlLaws.constants`): an expression law's gains then its kick, the collocated
    PFL's target (when it is a number: it may name the state), kp and kd, the trajectory law's
    handover."""
    law = spec.control.swingup
    key = "control.swingup"
    out: list[tuple[sp.Symbol, float]] = []
    if law is None:
        return out
    if trajectory is not None:
        return [(constant_symbol(HANDOVER_KEY), float(trajectory.handover))]
    if law.law == "collocated_pfl_pd":
        assert law.kp is not None and law.kd is not None  # required keys of this law (load)
        target = dm.numeric(sp.sympify(law.target))
        if not target.free_symbols:
            out.append((constant_symbol(f"{key}.target"), float(target)))
        out += [(constant_symbol(f"{key}.kp"), float(law.kp))]
        out += [(constant_symbol(f"{key}.kd"), float(law.kd))]
        return out
    out += [(constant_symbol(f"{key}.gains.{g}"), float(v)) for g, v in law.gains.items()]
    if law.options.get("kick") is not None:
        out.append((constant_symbol(f"{key}.kick"), float(law.options["kick"])))
    return out


def _key_symbol(c: sp.Symbol) -> sp.Symbol | None:
    """The model-language symbol a gain constant stands for (``kE`` of
    ``control.swingup.gains.kE``), or None for the other constants."""
    prefix = "control.swingup.gains."
    return symbol(c.name[len(prefix) :]) if c.name.startswith(prefix) else None


def _check_cost_defined(spec: ModelSpec, blocks: dict, cost: sp.Expr | None) -> None:
    """``cost`` read where the design has no cost-to-go (pole placement without Q and R):
    refused rather than read as 0, which would make ``cost < c`` always true."""
    if cost is not None:
        return
    for name, exprs in blocks.items():
        if any(e is not None and COST in sp.sympify(e).free_symbols for e in exprs or ()):
            key = {"swingup": "control.swingup", "reference": "control.balance.reference"}.get(
                name, f"control.switch.{name}"
            )
            raise spec.source.error(
                key,
                "'cost' needs a cost-to-go: an LQR design, or Q and R "
                "next to the poles of a placed gain",
            )


def _swingup(
    spec: ModelSpec,
    dm: DerivedModel,
    subs: Mapping[sp.Symbol, sp.Expr],
    constants: Mapping[sp.Symbol, float],
) -> tuple[tuple[sp.Expr, ...] | None, tuple[sp.Expr, ...]]:
    """(raw swing-up input per input or None, the quantities the law needs positive);
    ``constants`` maps the law's named constants (:func:`_constants`) to their values."""
    law = spec.control.swingup
    if law is None or law.law == "trajectory":  # the tracking law is tables, not expressions
        return None, ()
    if law.law == "expression":
        raw = [
            dm.numeric(law.expression[n]).xreplace(subs) if n in law.expression else sp.Integer(0)
            for n in spec.inputs
        ]
        if law.options.get("kick") is not None:
            # a pendulum at rest exactly at the bottom gives an energy law nothing to work
            # with (sign(0) = 0): push with `kick` whenever the law's output is exactly zero
            kick = constant_symbol("control.swingup.kick")
            raw = [sp.Piecewise((kick, sp.Eq(e, 0)), (e, True)) for e in raw]
        return tuple(raw), ()
    if law.law == "collocated_pfl_pd":
        names = {constant_name(c): c for c in constants}
        target = names.get("target", law.target)
        assert law.coordinate is not None  # a required key of this law (load)
        u, beta = collocated_pfl(spec, dm, law.coordinate, target, names["kp"], names["kd"])
        return (u,), (beta,)
    raise spec.source.error("control.swingup.law", f"no generator for law {law.law!r}")


def collocated_pfl(
    spec: ModelSpec,
    dm: DerivedModel,
    coordinate: str,
    target: float | str | sp.Basic,
    kp: float | sp.Symbol,
    kd: float | sp.Symbol,
) -> tuple[sp.Expr, sp.Expr]:
    """u making q_a'' = v, v = kp (target - q_a) - kd q_a' (Spong's collocated PFL).

    ``target``, ``kp`` and ``kd`` are numbers or (the law's named constants) symbols.

    With a the actuated coordinate and r the rest, ``u = (beta v - alpha) / B_a`` where
    ``beta = M_aa - M_ar M_rr^-1 M_ra`` and ``alpha = -h_a + M_ar M_rr^-1 h_r``.
    Returns ``(u, beta)``: beta, the Schur complement of M_rr, is positive while M is
    positive definite, and the controller faults where it is not.
    """
    key = "control.swingup"
    a = spec.coordinates.index(coordinate)
    rest = [i for i in range(dm.nq) if i != a]
    M, h, B = dm.numeric(dm.M), dm.numeric(dm.h), dm.numeric(dm.B)
    if len(rest) > 2:
        raise spec.source.error(key, "collocated PFL is generated for up to 3 coordinates")
    if any(B[i, 0] != 0 for i in rest) or B[a, 0] == 0:
        raise spec.source.error(
            f"{key}.coordinate", f"the input must act on '{coordinate}' alone for collocated PFL"
        )
    Mrr = M.extract(rest, rest)
    Mar = M.extract([a], rest)
    Mrr_inv = Mrr.inv() if rest else Mrr
    beta = M[a, a] - (Mar * Mrr_inv * Mar.T)[0] if rest else M[a, a]
    alpha = -h[a] + (Mar * Mrr_inv * h.extract(rest, [0]))[0] if rest else -h[a]
    q, qd = dm.q[a], dm.qd[a]
    v = _value(kp) * (dm.numeric(sp.sympify(target)) - q) - _value(kd) * qd
    return (beta * v - alpha) / B[a, 0], beta


def _value(k: float | sp.Symbol) -> sp.Expr:
    """A gain: a symbol as it is, a number as a Float."""
    return k if isinstance(k, sp.Symbol) else sp.Float(k)


TIME_SYMBOL = symbol(TIME)
#: the trajectory law's handover level, a named constant
HANDOVER_KEY = "control.swingup.handover"
#: the law-language ``cost``: the LQR cost-to-go (:attr:`ControlLaws.cost`)
COST = law_symbol("cost")
