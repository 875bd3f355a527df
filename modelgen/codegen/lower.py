"""Built model -> one small view-model per generated C file.

Every decision about names, types and literals is made here and in :mod:`modelgen.codegen.printing`;
the templates only loop over what these dataclasses hold and never see sympy.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt
import sympy as sp

from ..control.laws import (
    COST,
    TIME_SYMBOL,
    ControlLaws,
    constant_name,
    control_laws,
    periodic_coordinates,
    periodic_states,
)
from ..dynamics.mechanics import DerivedModel
from ..model.bounds import PARAMETER_MODES
from ..pipeline import Built
from .printing import CBlock, c_bound, c_literal, decimal, print_block

if TYPE_CHECKING:
    from ..control.estimator import EstimatorDesign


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

    p: str  # symbol prefix, e.g. "pendubot"
    P: str  # macro prefix, e.g. "PENDUBOT"
    real: str  # "pendubot_real"
    scalar: str  # "double" | "float"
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
    three: str
    half: str
    six: str
    math_suffix: str  # "" or "f": sin / sinf for hand-written calls in templates
    #: codegen.parameters runtime: the functions read a ``<p>_params`` struct (see ParamsView)
    runtime: bool = False
    prm_decl: str = ""  # runtime: "const <p>_params *prm, ", the first parameter
    prm_tail: str = ""  # runtime: ", const <p>_params *prm", after an instance pointer
    prm_pass: str = ""  # runtime: "prm, ", the first argument of a call
    prm_unused: tuple[str, ...] = ()  # runtime: ("prm",), for m.block's (void) casts


@dataclass(frozen=True)
class HeaderView:
    c: Common
    states: tuple[Entry, ...]
    inputs: tuple[Entry, ...]
    outputs: tuple[Entry, ...]
    limits: tuple[tuple[str, str, str], ...]  # (input, lo, hi) as literals
    ni: int = 0  # integrators in the controller (method pid)
    #: (state, low, high): the range of each state the controller accepts
    bounds: tuple[tuple[str, str, str], ...] = ()
    trajectory: bool = False  # law trajectory: the controller keeps its phase and tick
    periodic: tuple[int, ...] = ()  # indices of the angle states, wrapped in state errors
    params: ParamsView | None = None  # codegen.parameters runtime: the struct's members


@dataclass(frozen=True)
class ModelView:
    c: Common
    q_index: tuple[int, ...]  # state index of each coordinate
    qd_index: tuple[int, ...]  # state index of each velocity
    z_index: tuple[int, ...]  # state index of each extra state
    forward: CBlock  # M[], rhs[] = B u - h, zdot[]
    mass_matrix: CBlock
    bias: CBlock
    input_matrix: CBlock
    jacobian: CBlock  # after qdd is known: rjx[], Bq[], zjx[], zju[]
    energy: CBlock
    outputs: CBlock


@dataclass(frozen=True)
class GuardCheck:
    """``g[index]`` must satisfy ``fabs(g) >= eps`` (``g >= eps`` when ``positive``)."""

    index: int
    eps: str
    positive: bool


@dataclass(frozen=True)
class GuardLevel:
    """One level of a block's guards: ``g[k] = ...`` printed together, then checked."""

    block: CBlock
    checks: tuple[GuardCheck, ...]


@dataclass(frozen=True)
class Needs:
    """What a static function of the controller reads: the time ``t`` (then it takes it as a
    parameter), the cost-to-go (then it computes ``cost = <p>_cost(dx_eq)``) and the state
    ``x`` (always a parameter: cast to void where a law does not read it)."""

    time: bool
    cost: bool
    state: bool
    params: bool = False  # runtime: it reads the <p>_params struct (then it takes prm)


@dataclass(frozen=True)
class LawConstant:
    """``static const <real> <name> = <value>; /* from <source> */``: a named constant of a law."""

    name: str  # C name, <p>_<short name>
    value: str  # literal, repr-exact
    source: str  # its key in the model file, e.g. control.swingup.gains.kE


@dataclass(frozen=True)
class ControllerView:
    c: Common
    K: tuple[str, ...]  # row-major literals
    S: tuple[str, ...]  # the LQR cost-to-go matrix, NX x NX row-major (empty without one)
    x_eq: tuple[str, ...]
    u_eq: tuple[str, ...]
    u_min: tuple[str, ...]
    u_max: tuple[str, ...]
    periodic: tuple[int, ...]  # indices of wrapped states
    reference: CBlock | None  # xref[i] = x_ref_i(t)
    balance_when: CBlock | None  # "flag" = the condition: the int expression an if tests
    coast_when: CBlock | None
    swingup: CBlock | None  # u[i] = ...
    #: "select", "balance", "swingup" -> what that function reads (see Needs)
    needs: dict[str, Needs]
    x_min: tuple[str, ...]  # x[i] below it gives FAULT
    x_max: tuple[str, ...]  # x[i] above it gives FAULT
    #: block name -> levels of guards evaluated before it (see modelgen.control.laws.Guard)
    guards: dict[str, tuple[GuardLevel, ...]]
    n_guards: dict[str, int]
    Ki: tuple[str, ...] = ()  # method pid: NU x NI row-major
    integrated: tuple[int, ...] = ()
    dt: str = ""
    u_reference: CBlock | None = None  # uref[i] = u_ref_i(t), feedforward replacing u_eq
    constants: tuple[LawConstant, ...] = ()  # the laws' named constants, model-file order
    #: the numbers written in the switch conditions, named (literals in both parameter modes)
    thresholds: tuple[LawConstant, ...] = ()
    trajectory: bool = False  # law trajectory: the swing-up is <p>_trajectory_step
    #: the C access of each table the template reads by hand: K, Ki, x_eq, u_eq, u_min,
    #: u_max, S (``<p>_K``; runtime: ``prm->control.K``)
    t: dict[str, str] | None = None


@dataclass(frozen=True)
class TableRow:
    """One row of a 2-D table: its literals and the comment after it."""

    values: tuple[str, ...]
    note: str


@dataclass(frozen=True)
class TrajectoryView:
    """The ``trajectory`` law's file (``<name>_trajectory.c``): tables and bands as literals."""

    c: Common
    points: int
    per_point: int
    end_tick: int
    settle_ticks: int
    spacing: str  # s between table points, for the comments
    duration: str
    x: tuple[TableRow, ...]
    slope: tuple[TableRow, ...]
    u: tuple[TableRow, ...]
    K: tuple[TableRow, ...]
    x_from: tuple[str, ...]
    u_from: tuple[str, ...]
    K_rest: tuple[str, ...]
    deviation: tuple[str, ...]
    rest: tuple[str, ...]
    per_point_real: str
    two_per_point_real: str


#: what the generated C files (the controller and the headers it includes, the estimator, the
#: closed loop) name ``<p>_<suffix>`` at file scope, and the printer's helpers: a law constant
#: of one of these names gets ``<p>_law_<name>`` instead
CONTROLLER_NAMES = frozenset(
    "K Ki S all_finite balance bias cl_config cl_finite cl_gauss cl_result cl_rng cl_seed "
    "cl_uniform closed_loop command_push controller controller_init controller_step cost "
    "covariance_init dynamics energy est_iq est_iv est_ivw est_iw est_p0 est_r est_r_max est_yq "
    "estimator estimator_init estimator_predict estimator_step input_matrix integrated "
    "internal jacobian ldl_factor ldl_solve mass_matrix noise_adapt noise_init outputs "
    "plant_dynamics plant_rk4_step predict restart rk4_step saturate select_mode state_error "
    "state_ok "
    "swingup transition u_eq u_max u_min update wrap x_min x_max x_eq real sign step "
    "trajectory_init "
    "trajectory_step traj_x traj_slope traj_u traj_K traj_x_from traj_u_from traj_K_rest "
    "traj_deviation traj_rest traj_reference traj_feedback traj_within".split()
)


def constant_names(p: str, laws: ControlLaws) -> dict[sp.Symbol, str]:
    """C name of each named constant of the laws: ``<p>_<name>`` (``pendubot_kp``), with
    ``law_`` inserted before a name the controller already uses."""
    out: dict[sp.Symbol, str] = {}
    for sym, _ in laws.constants:
        short = constant_name(sym)
        while short in CONTROLLER_NAMES or f"{p}_{short}" in out.values():
            short = "law_" + short
        out[sym] = f"{p}_{short}"
    return out


SWITCH_KEYS = ("balance_when", "coast_when")


def switch_thresholds(
    p: str, laws: ControlLaws, taken: set[str]
) -> dict[sp.Symbol, tuple[str, sp.Float, str]]:
    """The numbers written in the switch conditions (``cost < 7.443e+05``), each a named
    constant like the laws' own: symbol -> (C name ``<p>_<key>`` or ``<p>_<key>_<k>``, value,
    its key ``control.switch.<key>``), in the order they appear: every float, and an integer
    a comparison's side is (``cost < 1064``; the 0 of ``theta > 0`` and an integer factor inside
    an expression stay as they are written)."""
    out: dict[sp.Symbol, tuple[str, sp.Number, str]] = {}
    for key in SWITCH_KEYS:
        e = getattr(laws, key)
        floats = [] if e is None else list(dict.fromkeys(_threshold_numbers(e)))
        for k, v in enumerate(floats):
            short = key if len(floats) == 1 else f"{key}_{k}"
            while short in CONTROLLER_NAMES or f"{p}_{short}" in taken:
                short = "switch_" + short
            taken.add(f"{p}_{short}")
            sym = sp.Symbol(f"control.switch.{short}")
            out[sym] = (f"{p}_{short}", v, f"control.switch.{key}")
    return out


def _threshold_numbers(e: sp.Basic) -> list[sp.Number]:
    """The numbers of a switch condition that are named: its floats, and the integers (not 0)
    that are a side of one of its comparisons."""
    out: list[sp.Number] = []
    for a in sp.preorder_traversal(e):
        if isinstance(a, sp.Float):
            out.append(a)
        elif isinstance(a, sp.core.relational.Relational):
            out.extend(x for x in a.args if isinstance(x, sp.Integer) and x != 0)
    return out


def comment_safe(text: str) -> str:
    """Free text (the model's description, its file name) made safe inside a C block comment:
    a stranger's ``*/`` must not end the comment and let what follows be compiled."""
    text = "".join(ch if ch.isprintable() else " " for ch in text)
    while "*/" in text or "/*" in text:
        text = text.replace("*/", "* /").replace("/*", "/ *")
    return text


def common_view(b: Built, scalar: str, parameters: str = "literal") -> Common:
    """What every file shares; ``parameters`` is the ``codegen.parameters`` mode."""
    if parameters not in PARAMETER_MODES:
        raise ValueError(f"parameters must be one of {', '.join(PARAMETER_MODES)}")
    p = b.spec.name
    lit = lambda v: c_literal(v, scalar)  # noqa: E731
    runtime = parameters == "runtime"
    return Common(
        p=p,
        P=p.upper(),
        real=f"{p}_real",
        scalar=scalar,
        model_file=comment_safe(Path(b.path).name),
        model_hash=b.spec.source.sha256[:16],
        description=comment_safe(" ".join(b.spec.description.split())),
        nx=b.derived.nx,
        nq=b.derived.nq,
        nu=b.derived.nu,
        ny=len(b.derived.outputs),
        zero=lit(0.0),
        one=lit(1.0),
        two=lit(2.0),
        three=lit(3.0),
        half=lit(0.5),
        six=lit(6.0),
        math_suffix="f" if scalar == "float" else "",
        runtime=runtime,
        prm_decl=f"const {p}_params *prm, " if runtime else "",
        prm_tail=f", const {p}_params *prm" if runtime else "",
        prm_pass="prm, " if runtime else "",
        prm_unused=("prm",) if runtime else (),
    )


def exact_numeric(dm: DerivedModel) -> Callable[[Any], Any]:
    """``dm.numeric`` with each parameter the exact value of its decimal (a sympy Rational):
    products of parameters (``m2*l2**2``) are exact, and the printer rounds each once (no
    ``0.028537600000000007`` where the model's numbers give 0.0285376)."""
    values = {s: decimal(v) for s, v in dm.params.items()}
    subs = {s: sp.Rational(q.numerator, q.denominator) for s, q in values.items()}
    return lambda expr: expr.xreplace(subs)


def _state_names(dm: DerivedModel) -> dict[sp.Symbol, str]:
    names = {s: f"x[{dm.state_index(s)}]" for s in dm.states}
    names.update({s: f"u[{i}]" for i, s in enumerate(dm.u)})
    return names


def _block(
    c: Common,
    outputs: Sequence[tuple[str, sp.Expr]],
    names: Mapping[sp.Symbol, str],
    **kw: Any,
) -> CBlock:
    return print_block(outputs, names, scalar=c.scalar, prefix=c.p, **kw)


def _flat(lhs: str, matrix: Any) -> list[tuple[str, sp.Expr]]:
    return [(f"{lhs}[{k}]", e) for k, e in enumerate(sp.Matrix(matrix))]


def lower_header(b: Built, scalar: str, parameters: str = "literal") -> HeaderView:
    c = common_view(b, scalar, parameters)
    dm, spec = b.derived, b.spec
    per = periodic_coordinates(dm)
    qd_of = dict(zip(dm.qd, dm.q, strict=True))

    def unit(s: sp.Symbol) -> str:
        if s in dm.q:
            return "rad" if s in per else "m"
        if s in qd_of:
            return "rad/s" if qd_of[s] in per else "m/s"
        return "-"

    states = tuple(
        Entry(i, str(s), f"{c.P}_X_{str(s).upper()}", unit(s)) for i, s in enumerate(dm.states)
    )
    inputs = tuple(Entry(i, n, f"{c.P}_U_{n.upper()}", "-") for i, n in enumerate(spec.inputs))
    outputs = tuple(
        Entry(i, comment_safe(lab), f"{c.P}_Y{i}", "-") for i, lab in enumerate(spec.output_labels)
    )
    limits = tuple(
        (
            n,
            c_literal(lo, scalar) if np.isfinite(lo) else "-inf",
            c_literal(hi, scalar) if np.isfinite(hi) else "inf",
        )
        for n, (lo, hi) in ((n, spec.control.limits.get(n, (-np.inf, np.inf))) for n in spec.inputs)
    )
    bounds: tuple[tuple[str, str, str], ...] = ()
    ni = 0
    if b.design is not None and b.laws is not None:  # the controller's own range check
        ni = len(b.design.balance.integrated)
        lo, hi = b.laws.x_min, b.laws.x_max
        bounds = tuple(
            (str(s), f"{a:g}", f"{z:g}") for s, a, z in zip(dm.states, lo, hi, strict=True)
        )
    trajectory = b.laws is not None and b.laws.trajectory is not None
    periodic = tuple(i for i, p in enumerate(periodic_states(dm)) if p)
    params = lower_params(b, scalar) if c.runtime else None
    return HeaderView(c, states, inputs, outputs, limits, ni, bounds, trajectory, periodic, params)


def _parameter_names(c: Common, dm: DerivedModel, via: str = "prm") -> dict[sp.Symbol, str]:
    """Runtime: each physical parameter's C access (``prm->model.m1``); literal: none."""
    return {s: param_access("model", s.name, via) for s in dm.params} if c.runtime else {}


def _numeric(c: Common, dm: DerivedModel) -> Callable[[Any], Any]:
    """What the lowering applies to the model's expressions: the parameters' values in
    (literal, exact: :func:`exact_numeric`), or nothing (runtime: they stay symbols, read from
    the struct)."""
    return (lambda e: e) if c.runtime else exact_numeric(dm)


def lower_model(b: Built, scalar: str, parameters: str = "literal") -> ModelView:
    c = common_view(b, scalar, parameters)
    dm = b.derived
    num = _numeric(c, dm)
    names = _state_names(dm) | _parameter_names(c, dm)
    M, h, B = num(dm.M), num(dm.h), num(dm.B)
    rhs = (B * sp.Matrix(dm.u) if dm.u else sp.zeros(dm.nq, 1)) - h
    zdot = num(dm.zdot)
    forward = _block(c, _flat("M", M) + _flat("rhs", rhs) + _flat("zdot", zdot), names)
    jnames = dict(names)
    jnames.update({s: f"qdd[{i}]" for i, s in enumerate(dm.qdd)})
    jac = _block(
        c,
        _flat("rjx", num(dm.residual_jac_x))
        + _flat("Bq", B)
        + _flat("zjx", num(dm.zdot_jac_x))
        + _flat("zju", num(dm.zdot_jac_u)),
        jnames,
        temp_name="s",
    )
    return ModelView(
        c=c,
        q_index=tuple(dm.state_index(s) for s in dm.q),
        qd_index=tuple(dm.state_index(s) for s in dm.qd),
        z_index=tuple(dm.state_index(s) for s in dm.z),
        forward=forward,
        mass_matrix=_block(c, _flat("M", M), names),
        bias=_block(c, _flat("h", h), names),
        input_matrix=_block(c, _flat("B", B), names),
        jacobian=jac,
        energy=_block(c, [("e", num(dm.energy))], names),
        outputs=_block(c, _flat("y", num(dm.outputs)), names),
    )


def lower_controller(b: Built, scalar: str, parameters: str = "literal") -> ControllerView:
    c = common_view(b, scalar, parameters)
    dm = b.derived
    if b.laws is None:
        raise ValueError("the controller needs control laws (a balance design)")
    # the laws with the parameters as symbols, then (literal) their exact decimals: a product
    # of parameters prints as the model's numbers give it (0.0285376), not as floats multiply
    laws = runtime_laws(b)
    exact = _numeric(c, dm)
    names = _state_names(dm) | _parameter_names(c, dm)
    names[TIME_SYMBOL] = "t"
    names[COST] = "cost"  # = <p>_cost(dx) in C, computed once per step
    cnames = constant_names(c.p, laws)
    # the laws' named constants print as their static consts (runtime: the struct's members)
    names.update(
        {s: param_access("control", n[len(c.p) + 1 :]) for s, n in cnames.items()}
        if c.runtime
        else cnames
    )
    tables = ("K", "Ki", "x_eq", "u_eq", "u_min", "u_max", "S")
    t = {k: param_access("control", k) if c.runtime else f"{c.p}_{k}" for k in tables}
    read_prm = set(dm.params) | set(cnames) | {COST} if c.runtime else set()
    lit = lambda v: c_literal(float(v), scalar)  # noqa: E731
    thresholds = switch_thresholds(c.p, laws, set(cnames.values()))
    names.update({sym: name for sym, (name, _, _) in thresholds.items()})
    as_named = {
        key: {v: sym for sym, (_, v, k) in thresholds.items() if k.endswith(key)}
        for key in (*SWITCH_KEYS, *laws.guards)
    }

    def vector(lhs: str, exprs: Sequence[sp.Expr] | None) -> CBlock | None:
        if exprs is None:
            return None
        return _block(c, _flat(lhs, sp.Matrix([exact(e) for e in exprs])), names)

    def cond(key: str) -> CBlock | None:
        e = getattr(laws, key)
        if e is None:
            return None
        return _block(c, [("flag", exact(e.xreplace(as_named[key])))], names)

    def levels(key: str, guards: Sequence[Any]) -> tuple[GuardLevel, ...]:
        out = []
        for level in sorted({g.level for g in guards}):
            idx = [k for k, g in enumerate(guards) if g.level == level]
            exprs = [
                (f"g[{k}]", exact(sp.sympify(guards[k].expr).xreplace(as_named[key]))) for k in idx
            ]
            out.append(
                GuardLevel(
                    _block(c, exprs, names),
                    tuple(GuardCheck(k, lit(guards[k].eps), guards[k].positive) for k in idx),
                )
            )
        return tuple(out)

    def needs(*blocks: Any) -> Needs:
        exprs = [e for blk in blocks for e in (blk if isinstance(blk, tuple) else (blk,))]
        free = set().union(*(sp.sympify(e).free_symbols for e in exprs if e is not None))
        return Needs(
            time=TIME_SYMBOL in free,
            cost=COST in free,
            state=COST in free or any(s in free for s in dm.states),
            params=bool(free & read_prm),
        )

    def guarded(name: str) -> tuple[sp.Basic, ...]:
        return tuple(g.expr for g in laws.guards.get(name, ()))

    uses = {
        "select": needs(
            laws.balance_when, laws.coast_when, guarded("balance_when"), guarded("coast_when")
        ),
        "balance": needs(laws.reference, laws.u_reference, guarded("reference")),
        "swingup": needs(laws.swingup, guarded("swingup")),
    }
    # S and <p>_cost only where a law reads the cost (an unused static is a warning)
    S: tuple[str, ...] = ()
    if any(n.cost for n in uses.values()):
        assert laws.S is not None  # a law reads the cost only with a cost-to-go (laws.py)
        S = tuple(lit(v) for v in laws.S.reshape(-1))
    return ControllerView(
        c=c,
        K=tuple(lit(v) for v in laws.K.reshape(-1)),
        S=S,
        x_eq=tuple(lit(v) for v in laws.x_eq),
        u_eq=tuple(lit(v) for v in laws.u_eq),
        u_min=tuple(c_bound(v, scalar) for v in laws.u_min),
        u_max=tuple(c_bound(v, scalar) for v in laws.u_max),
        periodic=tuple(i for i, p in enumerate(laws.periodic) if p),
        reference=vector("xref", laws.reference),
        balance_when=cond("balance_when"),
        coast_when=cond("coast_when"),
        swingup=vector("u", laws.swingup),
        needs=uses,
        x_min=tuple(lit(v) for v in laws.x_min),
        x_max=tuple(lit(v) for v in laws.x_max),
        guards={k: levels(k, g) for k, g in laws.guards.items()},
        n_guards={k: len(g) for k, g in laws.guards.items()},
        Ki=() if laws.Ki is None else tuple(lit(v) for v in laws.Ki.reshape(-1)),
        integrated=laws.integrated,
        dt="" if laws.dt is None else lit(laws.dt),
        u_reference=vector("uref", laws.u_reference),
        constants=tuple(
            LawConstant(cnames[sym], lit(v), comment_safe(sym.name)) for sym, v in laws.constants
        ),
        thresholds=tuple(LawConstant(n, lit(v), key) for n, v, key in thresholds.values()),
        trajectory=laws.trajectory is not None,
        t=t,
    )


@dataclass(frozen=True)
class EstimatorAdapt:
    """The literals of the measurement-noise tuning (``control.estimator.adapt``)."""

    window_text: str  # window, s, for comments (%g)
    rate_text: str  # rate, 1/s, for comments (%g)
    ratio_text: str  # max_ratio, for comments (%g)
    beta: str  # weight of the newest innovation, dt / window
    keep: str  # 1 - beta
    step: str  # rate dt: the most log(R) moves per tick
    r_max: tuple[str, ...]  # the largest variance per output


@dataclass(frozen=True)
class EstimatorGate:
    """The literals of the innovation gate (``control.estimator.gate``)."""

    probability_text: str  # the chi-square probability, for comments (%.12g)
    scale_text: str  # the innovations' spread allowed, times the filter's own, for comments
    threshold: str  # its quantile for NY degrees of freedom, the largest nis accepted


@dataclass(frozen=True)
class EstimatorView:
    """The extended Kalman filter (``<name>_estimator.c``): tables, index maps and the printed
    covariance algebra (straight-line C, structural zeros of ``H`` dropped)."""

    c: Common
    dt: str
    dt_text: str  # dt for comments (%g)
    half_dt: str  # dt / 2, of the transition (I - dt/2 A)^-1 (I + dt/2 A)
    h: str  # RK4 substep dt / substeps
    substeps: int
    p0: tuple[str, ...]  # initial variance per state
    r: tuple[str, ...]  # the design's measurement-noise variance per output
    adapt: EstimatorAdapt | None  # control.estimator.adapt: R tuned online, or None
    gate: EstimatorGate | None  # control.estimator.gate: the innovation test, or None
    gate_text: str  # the gate in words, for comments
    reset_after: int  # rejections in a row that restart the filter
    y_coordinate: tuple[int, ...]  # per output, the state index of its coordinate, or -1
    noise: tuple[tuple[str, str, str], ...]  # (state, process std, initial std) for comments
    meas: tuple[tuple[str, str], ...]  # (output, std) for comments
    input_noise: tuple[tuple[str, str, str], ...]  # (input, std, equilibrium of Bd), comments
    q_index: tuple[int, ...]  # state index of each coordinate
    qd_index: tuple[int, ...]  # state index of each velocity
    w_index: tuple[int, ...]  # the states that are not coordinates (velocities, extras)
    qd_in_w: tuple[int, ...]  # position of each velocity in w_index
    spread: CBlock  # T = Phi P (P symmetric, lower triangle read)
    propagate: CBlock  # P = T Phi' + Qd
    gain: CBlock  # PHt = P H', S = H P H' + R (lower triangle)
    joseph: CBlock  # P = T - (T H') K' + K R K', T = (I - K H) P
    #: the C access of the tables p0, r, r_max (``<p>_est_p0``; runtime: ``prm->estimator.p0``,
    #: ``e->prm->estimator.r``: covariance_init takes prm, the others the estimator)
    t: dict[str, str] | None = None
    e_prm: str = ""  # runtime: "e->prm, ", the first argument of a model function's call


class _ExactEstimator:
    """The numbers of an estimator design computed exactly from the decimals of the model
    file (the sample time, the standard deviations, the tuning's window, rate and max_ratio),
    as Fractions that :func:`c_literal` rounds once: ``0.1^2`` is 0.01, not the double
    0.010000000000000002. What numerical design makes (Bd's input noise, the gate's
    chi-square quantile) is taken as it is."""

    def __init__(self, d: EstimatorDesign) -> None:
        self.d = d
        self.dt = decimal(d.dt)
        self.initial = [decimal(v) for v in d.initial]
        self.measurement = [decimal(v) for v in d.measurement]
        self.process = [decimal(v) for v in d.process]
        tuning = d.adapt
        self.beta = self.dt / decimal(tuning.window) if tuning else Fraction(0)
        self.rate = decimal(tuning.rate) if tuning else Fraction(0)
        self.max_ratio = decimal(tuning.max_ratio) if tuning else Fraction(0)

    def Qd_exact(self, i: int, j: int) -> Fraction:
        """Qd[i, j] = process_i^2 dt (on the diagonal) + the input noise through Bd."""
        q = self.process[i] ** 2 * self.dt if i == j else Fraction(0)
        return q + Fraction(float(self.d.input_cov[i, j]))

    def Qd(self, i: int, j: int) -> sp.Expr:
        """:meth:`Qd_exact` as a sympy Rational, for the covariance algebra."""
        q = self.Qd_exact(i, j)
        return sp.Rational(q.numerator, q.denominator)


def _symmetric(n: int, access: str) -> tuple[sp.Matrix, dict[sp.Symbol, str]]:
    """An n x n symmetric matrix of fresh symbols over the lower triangle of C array
    ``access`` (row-major), and the symbols' C access text."""
    syms = {(i, j): sp.Symbol(f"{access}_{i}_{j}") for i in range(n) for j in range(i + 1)}
    mat = sp.Matrix(n, n, lambda i, j: syms[max(i, j), min(i, j)])
    return mat, {s: f"{access}[{i * n + j}]" for (i, j), s in syms.items()}


def _dense(rows: int, cols: int, access: str) -> tuple[sp.Matrix, dict[sp.Symbol, str]]:
    """A rows x cols matrix of fresh symbols over the C array ``access`` (row-major)."""
    syms = [[sp.Symbol(f"{access}_{i}_{j}") for j in range(cols)] for i in range(rows)]
    return sp.Matrix(syms), {
        syms[i][j]: f"{access}[{i * cols + j}]" for i in range(rows) for j in range(cols)
    }


def _process_noise(
    c: Common, x: _ExactEstimator, nx: int
) -> tuple[sp.Matrix, dict[sp.Symbol, str]]:
    """Qd in the covariance algebra: its exact numbers, structural zeros dropped (literal), or
    the struct's lower triangle, mirrored (runtime), and those symbols' C access."""
    if not c.runtime:
        return sp.Matrix(nx, nx, x.Qd), {}
    syms = {(i, j): sp.Symbol(f"Qd_{i}_{j}") for i in range(nx) for j in range(i + 1)}
    mat = sp.Matrix(nx, nx, lambda i, j: syms[max(i, j), min(i, j)])
    via = "e->prm"
    return mat, {
        s: f"{param_access('estimator', 'Qd', via)}[{i * nx + j}]" for (i, j), s in syms.items()
    }


def lower_estimator(b: Built, scalar: str, parameters: str = "literal") -> EstimatorView | None:
    """The estimator's view-model, or None when the model has no ``control.sample_time``."""

    d = b.estimator
    if d is None:
        return None
    c = common_view(b, scalar, parameters)
    dm = b.derived
    nx, ny = dm.nx, len(dm.outputs)
    lit = lambda v: c_literal(v, scalar)  # noqa: E731
    states = [str(s) for s in dm.states]
    q_index = tuple(dm.state_index(s) for s in dm.q)
    qd_index = tuple(dm.state_index(s) for s in dm.qd)
    w_index = tuple(i for i in range(nx) if i not in q_index)
    x = _ExactEstimator(d)
    P, p_names = _symmetric(nx, "e->P")
    Phi, phi_names = _dense(nx, nx, "Phi")
    T, t_names = _dense(nx, nx, "T")
    spread = Phi * P
    Qd, q_names = _process_noise(c, x, nx)
    prop = T * Phi.T + Qd
    H = sp.Matrix(list(dm.outputs)).jacobian(sp.Matrix(dm.states)) if c.runtime else d.H
    PHt = P * H.T
    R = [sp.Symbol(f"R_{i}") for i in range(ny)]
    S = H * PHt + sp.diag(*R)
    r_names = {r: f"e->R[{i}]" for i, r in enumerate(R)}
    # Joseph's form, P = (I - K H) P (I - K H)' + K R K', from T = (I - K H) P (a loop):
    # P = T - (T H') K' + K R K', H's structural zeros dropped
    Kg, k_names = _dense(nx, ny, "K")
    joseph = T - (T * H.T) * Kg.T + Kg * sp.diag(*R) * Kg.T
    ad = d.adapt
    adapt = (
        None
        if ad is None
        else EstimatorAdapt(
            window_text=f"{ad.window:g}",
            rate_text=f"{ad.rate:g}",
            ratio_text=f"{ad.max_ratio:g}",
            beta=lit(x.beta),
            keep=lit(1 - x.beta),
            step=lit(x.rate * x.dt),
            r_max=tuple(lit((x.max_ratio * m) ** 2) for m in x.measurement),
        )
    )
    gate = (
        None
        if d.gate is None
        else EstimatorGate(
            probability_text=f"{d.gate.probability:.12g}",
            scale_text=f"{d.gate.scale:g}",
            threshold=lit(d.gate_threshold),
        )
    )
    names = {s: f"e->{a}" if a.startswith("x[") else a for s, a in _state_names(dm).items()}
    names |= _parameter_names(c, dm, "e->prm")
    return EstimatorView(
        c=c,
        dt=lit(x.dt),
        dt_text=f"{d.dt:.6g}",
        half_dt=lit(x.dt / 2),
        h=lit(x.dt / d.substeps),
        substeps=d.substeps,
        p0=tuple(lit(s * s) for s in x.initial),
        r=tuple(lit(m * m) for m in x.measurement),
        adapt=adapt,
        gate=gate,
        gate_text=(
            "control.estimator.gate: off, only non-finite samples are rejected"
            if gate is None
            else f"control.estimator.gate: chi-square probability {gate.probability_text}, "
            f"scale {gate.scale_text}"
        ),
        reset_after=d.reset_after,
        y_coordinate=d.y_coordinate,
        noise=tuple(
            (s, f"{q:.4g}", f"{p:.4g}")
            for s, q, p in zip(states, d.process, d.initial, strict=True)
        ),
        meas=tuple(
            (lab, f"{m:.4g}")
            for lab, m in zip(map(comment_safe, b.spec.output_labels), d.measurement, strict=True)
        ),
        input_noise=tuple(
            (u, f"{s:.4g}", b.analysis.primary)
            for u, s in (
                b.spec.control.estimator.input_noise.items() if b.spec.control.estimator else ()
            )
        ),
        q_index=q_index,
        qd_index=qd_index,
        w_index=w_index,
        qd_in_w=tuple(w_index.index(i) for i in qd_index),
        spread=_block(c, _flat("T", spread), {**phi_names, **p_names}, temp_name="s"),
        propagate=_block(
            c,
            [
                (f"e->P[{k}]", prop[i, j])
                for i in range(nx)
                for j in range(i + 1)
                for k in dict.fromkeys((i * nx + j, j * nx + i))
            ],
            {**t_names, **phi_names, **q_names},
            temp_name="s",
        ),
        gain=_block(
            c,
            _flat("PHt", PHt)
            + [(f"S[{i * ny + j}]", S[i, j]) for i in range(ny) for j in range(i + 1)],
            {**names, **p_names, **r_names},
            temp_name="s",
        ),
        joseph=_block(
            c,
            [
                (f"e->P[{k}]", joseph[i, j])
                for i in range(nx)
                for j in range(i + 1)
                for k in dict.fromkeys((i * nx + j, j * nx + i))
            ],
            {**names, **t_names, **k_names, **r_names},
            temp_name="s",
        ),
        t={
            "p0": param_access("estimator", "p0") if c.runtime else f"{c.p}_est_p0",
            "r": param_access("estimator", "r", "e->prm") if c.runtime else f"{c.p}_est_r",
            "r_max": (
                param_access("estimator", "r_max", "e->prm") if c.runtime else f"{c.p}_est_r_max"
            ),
        },
        e_prm="e->prm, " if c.runtime else "",
    )


def lower_trajectory(b: Built, scalar: str) -> TrajectoryView | None:
    """The view of ``<name>_trajectory.c``, or None without a ``trajectory`` law."""
    law = b.laws.trajectory if b.laws is not None else None
    if law is None:
        return None
    c = common_view(b, scalar)

    def lits(values: Any) -> tuple[str, ...]:
        return tuple(c_bound(float(v), scalar) for v in np.asarray(values).reshape(-1))

    def rows(table: Any) -> tuple[TableRow, ...]:
        return tuple(
            TableRow(lits(r), f"t = {i * law.per_point * law.dt:.6g} s")
            for i, r in enumerate(table)
        )

    return TrajectoryView(
        c=c,
        points=law.points,
        per_point=law.per_point,
        end_tick=law.end_tick,
        settle_ticks=law.settle_ticks,
        spacing=f"{law.per_point * law.dt:.6g}",
        duration=f"{law.duration:.6g}",
        x=rows(law.x),
        slope=rows(law.slope),
        u=rows(law.u),
        K=rows(law.K.reshape(law.points, -1)),
        x_from=lits(law.x_from),
        u_from=lits(law.u_from),
        K_rest=lits(law.K_rest),
        deviation=lits(law.deviation),
        rest=lits(law.rest),
        per_point_real=c_literal(float(law.per_point), scalar),
        two_per_point_real=c_literal(2.0 * law.per_point, scalar),
    )


@dataclass(frozen=True)
class ParamField:
    """One member of a ``<p>_params`` group: ``<real> name[size]; /* note */`` (``size``
    empty for a scalar), its designed values and where they come from."""

    name: str
    size: str  # C array size, e.g. "PENDUBOT_NU * PENDUBOT_NX"; "" for a scalar
    #: the designed values, row-major (a Fraction: exact from the model file's decimals)
    values: tuple[float | Fraction, ...]
    source: str  # the model file key or the design step they come from
    note: str  # what it is, for the comment


@dataclass(frozen=True)
class ParamsGroup:
    """A nested struct of ``<p>_params``: ``model`` (the physical parameters), ``control``
    (the controller's tables and law constants) or ``estimator`` (its noise matrices)."""

    name: str
    note: str
    fields: tuple[ParamField, ...]


@dataclass(frozen=True)
class ParamsView:
    """``<p>_params`` (in ``<p>.h``) and ``<p>_params_default`` (``<p>_params.c``)."""

    c: Common
    groups: tuple[ParamsGroup, ...]
    #: per group, per field, the designed values as C literals
    literals: dict[str, dict[str, tuple[str, ...]]]


def param_access(group: str, name: str, via: str = "prm") -> str:
    """``prm->model.m1``: how the generated C reads a run-time parameter."""
    return f"{via}->{group}.{name}"


def runtime_laws(b: Built) -> ControlLaws:
    """The control laws with the model's parameters kept as symbols (the runtime build)."""
    assert b.design is not None and b.laws is not None  # callers check for a controller
    return control_laws(b.spec, b.derived, b.design, b.laws.trajectory, keep_parameters=True)


def _group(name: str, note: str, fields: list[ParamField]) -> list[ParamsGroup]:
    return [ParamsGroup(name, note, tuple(fields))] if fields else []


def params_groups(b: Built) -> tuple[ParamsGroup, ...]:
    """The run-time parameters of ``b`` and their designed values: what ``<p>_params`` holds.

    A firmware that calibrates a physical parameter loads the tables derived from it (gain,
    equilibrium, process noise) from this function's result for the calibrated model file: the
    generated C does not redesign.
    """
    P = b.spec.name.upper()
    nx, nu, ny = f"{P}_NX", f"{P}_NU", f"{P}_NY"
    model = [
        ParamField(n, "", (decimal(v),), f"parameters.{n}", "")
        for n, v in b.spec.parameters.items()
    ]
    control: list[ParamField] = []
    laws = b.laws
    if b.design is not None and laws is not None:
        cnames = constant_names(b.spec.name, laws)
        control = [
            ParamField(
                "K",
                f"{nu} * {nx}",
                _flat_values(laws.K),
                "the balance design",
                "balance gain, NU x NX row-major: u = u_eq - K (x - x_eq)",
            ),
            ParamField(
                "x_eq",
                nx,
                _flat_values(laws.x_eq),
                "control.balance.equilibrium",
                "the balance equilibrium",
            ),
            ParamField(
                "u_eq", nu, _flat_values(laws.u_eq), "control.balance.equilibrium", "its input"
            ),
            ParamField(
                "u_min", nu, _flat_values(laws.u_min), "control.limits", "saturation limits"
            ),
            ParamField("u_max", nu, _flat_values(laws.u_max), "control.limits", ""),
        ]
        if laws.S is not None:
            control.append(
                ParamField(
                    "S",
                    f"{nx} * {nx}",
                    _flat_values(laws.S),
                    "the balance design",
                    "LQR cost-to-go, NX x NX row-major: cost = dx' S dx",
                )
            )
        if laws.Ki is not None:
            control.append(
                ParamField(
                    "Ki",
                    f"{nu} * {P}_NI",
                    _flat_values(laws.Ki),
                    "the balance design",
                    "the summed PIDs' integral gains, NU x NI row-major",
                )
            )
        control += [
            ParamField(
                cnames[sym][len(b.spec.name) + 1 :], "", (float(v),), comment_safe(sym.name), ""
            )
            for sym, v in laws.constants
        ]
    estimator: list[ParamField] = []
    d = b.estimator
    if d is not None:
        x = _ExactEstimator(d)
        estimator = [
            ParamField(
                "p0",
                nx,
                tuple(v * v for v in x.initial),
                "control.estimator.initial_std",
                "initial variance per state (diagonal of P0)",
            ),
            ParamField(
                "r",
                ny,
                tuple(m * m for m in x.measurement),
                "control.estimator.measurement_noise",
                "measurement-noise variance per output (diagonal of R)",
            ),
            ParamField(
                "Qd",
                f"{nx} * {nx}",
                tuple(x.Qd_exact(i, j) for i in range(len(d.Qd)) for j in range(len(d.Qd))),
                "control.estimator.process_noise, input_noise",
                "process-noise covariance per tick, NX x NX row-major (lower triangle read)",
            ),
        ]
        if d.adapt is not None:
            estimator.append(
                ParamField(
                    "r_max",
                    ny,
                    tuple((x.max_ratio * m) ** 2 for m in x.measurement),
                    "control.estimator.adapt",
                    "the largest tuned variance per output",
                )
            )
    return tuple(
        _group("model", "the physical parameters (parameters.*)", model)
        + _group("control", "the controller's tables and law constants", control)
        + _group("estimator", "the estimator's noise matrices (variances)", estimator)
    )


def _flat_values(a: npt.ArrayLike) -> tuple[float, ...]:
    return tuple(float(v) for v in np.asarray(a, dtype=float).reshape(-1))


def lower_params(b: Built, scalar: str) -> ParamsView:
    """The view of the ``<p>_params`` struct and its default (``codegen.parameters: runtime``).

    Raises
    ------
    ModelError
        At ``codegen.parameters``, when the model has nothing to put in the struct (no
        parameters, controller or estimator: C has no empty struct).
    """
    c = common_view(b, scalar, "runtime")
    groups = params_groups(b)
    if not groups:
        raise b.spec.source.error(
            "codegen.parameters",
            "runtime: the model has no parameters, controller or estimator to read at run time",
        )
    literals = {
        g.name: {f.name: tuple(c_bound(v, scalar) for v in f.values) for f in g.fields}
        for g in groups
    }
    return ParamsView(c, groups, literals)
