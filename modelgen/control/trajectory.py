"""Optimal swing-up: a minimum-effort trajectory by direct collocation (docs/trajopt.md).

The model's own derived equations (``M``, ``h``, ``B``, ``zdot`` of the
:class:`~modelgen.dynamics.mechanics.DerivedModel`) are converted from sympy to CasADi ``SX``
by walking the expression tree (:func:`to_casadi`), the accelerations are
``qdd = solve(M, B u - h)``, and a Hermite-Simpson collocation problem is handed to IPOPT:
from rest at ``x_from`` to rest at ``x_to`` (exact angles), inputs within ``control.limits``,
free final time up to ``horizon``, cost ``integral (u / limit)^2 dt + w T``. Several initial
guesses are tried and the best converged solution is kept.

The solution is then replayed at the model's sample time with ``NumericModel.rk4_step``:
open loop (inputs held piecewise constant) and closed loop with the time-varying LQR of
:mod:`modelgen.control.tvlqr`; the closed-loop miss is the one that must stay within the
tolerance.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Collection, Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import sympy as sp

from ..dynamics.analysis import rk4_substeps
from ..dynamics.mechanics import DerivedModel
from ..dynamics.numeric import NumericModel, wrap_angle
from ..errors import ModelError
from .built import DesignedModel
from .tvlqr import tvlqr_gains

#: the closed-loop replay must end this close to ``x_to`` (Euclidean norm of the state error,
#: rad and rad/s or m and m/s)
REPLAY_TOLERANCE = 0.05
#: weight of the final time T in the cost (the effort term is normalised by the limits)
TIME_WEIGHT = 0.01
#: the planner keeps this fraction of each input limit, leaving the rest to the TVLQR feedback
PLAN_MARGIN = 0.9
#: replay sample time when the model gives none (s)
DEFAULT_SAMPLE_TIME = 1e-3


# -- sympy -> CasADi -----------------------------------------------------------------------


def _casadi() -> Any:
    import casadi

    return casadi


def _wrap(ca: Any, a: Any) -> Any:
    return a - 2 * math.pi * ca.floor((a + math.pi) / (2 * math.pi))


_UNARY: dict[str, Callable[[Any, Any], Any]] = {
    "sin": lambda ca, a: ca.sin(a),
    "cos": lambda ca, a: ca.cos(a),
    "tan": lambda ca, a: ca.tan(a),
    "exp": lambda ca, a: ca.exp(a),
    "log": lambda ca, a: ca.log(a),
    "sinh": lambda ca, a: ca.sinh(a),
    "cosh": lambda ca, a: ca.cosh(a),
    "tanh": lambda ca, a: ca.tanh(a),
    "asin": lambda ca, a: ca.asin(a),
    "acos": lambda ca, a: ca.acos(a),
    "atan": lambda ca, a: ca.atan(a),
    "Abs": lambda ca, a: ca.fabs(a),
    "sign": lambda ca, a: ca.sign(a),
    "wrap": _wrap,
    "step": lambda ca, a: ca.if_else(a < 0, 0, 1),
}


def to_casadi(expr: sp.Basic, symbols: Mapping[sp.Symbol, Any]) -> Any:
    """The CasADi expression of the sympy ``expr``, ``symbols`` mapped to CasADi symbols.

    Walks the tree (Add, Mul, Pow, numbers, symbols and the functions of ``_UNARY`` plus
    ``atan2``, ``Min``, ``Max``, ``Piecewise``); anything else raises ``TypeError`` rather than
    being guessed. Shared subexpressions are converted once.
    """
    ca = _casadi()
    memo: dict[sp.Basic, Any] = {}

    def walk(e: sp.Basic) -> Any:
        if e in memo:
            return memo[e]
        if isinstance(e, sp.Symbol):
            if e not in symbols:
                raise TypeError(f"free symbol {e} has no CasADi counterpart")
            r = symbols[e]
        elif e is sp.pi:
            r = math.pi
        elif e is sp.E:
            r = math.e
        elif isinstance(e, sp.Number):
            r = float(e)
        elif isinstance(e, sp.Add):
            r = walk(e.args[0])
            for a in e.args[1:]:
                r = r + walk(a)
        elif isinstance(e, sp.Mul):
            r = walk(e.args[0])
            for a in e.args[1:]:
                r = r * walk(a)
        elif isinstance(e, sp.Pow):
            base, ex = e.args
            if ex == sp.Rational(1, 2):
                r = ca.sqrt(walk(base))
            elif isinstance(ex, sp.Integer) and int(ex) == -1:
                r = 1.0 / walk(base)
            elif isinstance(ex, sp.Integer) and 0 < int(ex) <= 4:
                b = walk(base)
                r = b
                for _ in range(int(ex) - 1):
                    r = r * b
            else:
                r = walk(base) ** walk(ex)
        elif isinstance(e, sp.Function) and type(e).__name__ in _UNARY and len(e.args) == 1:
            r = _UNARY[type(e).__name__](ca, walk(e.args[0]))
        elif isinstance(e, sp.atan2):
            r = ca.atan2(walk(e.args[0]), walk(e.args[1]))
        elif isinstance(e, sp.Min | sp.Max):
            op = ca.fmin if isinstance(e, sp.Min) else ca.fmax
            r = walk(e.args[0])
            for a in e.args[1:]:
                r = op(r, walk(a))
        elif isinstance(e, sp.Piecewise):
            r = None
            for value, cond in reversed(e.args):
                v = walk(value)
                r = v if r is None or cond is sp.true else ca.if_else(walk(cond), v, r)
        elif isinstance(e, sp.core.relational.Relational):
            a, b = walk(e.lhs), walk(e.rhs)
            ops = {"<": a < b, "<=": a <= b, ">": a > b, ">=": a >= b}
            if e.rel_op not in ops:
                raise TypeError(f"cannot convert relation {e}")
            r = ops[e.rel_op]
        else:
            raise TypeError(f"cannot convert {type(e).__name__} ({e}) to CasADi")
        memo[e] = r
        return r

    return walk(sp.sympify(expr))


def casadi_dynamics(dm: DerivedModel) -> Any:
    """``casadi.Function('f', [x, u], [x_dot])`` of the derived model ``dm``."""
    ca = _casadi()
    nx, nq, nu = dm.nx, dm.nq, dm.nu
    x = ca.SX.sym("x", nx)
    u = ca.SX.sym("u", nu)
    symbols: dict[sp.Symbol, Any] = {s: x[i] for i, s in enumerate(dm.states)}
    symbols.update({s: u[j] for j, s in enumerate(dm.u)})

    def mat(m: Any, rows: int, cols: int) -> Any:
        n = dm.numeric(m)
        out = ca.SX.zeros(rows, cols)
        for i in range(rows):
            for j in range(cols):
                out[i, j] = to_casadi(n[i, j], symbols)
        return out

    M, h, B = mat(dm.M, nq, nq), mat(dm.h, nq, 1), mat(dm.B, nq, nu)
    qdd = ca.solve(M, ca.mtimes(B, u) - h)
    xdot = ca.SX.zeros(nx, 1)
    for k, s in enumerate(dm.q):
        xdot[dm.state_index(s)] = x[dm.state_index(dm.qd[k])]
    for k, s in enumerate(dm.qd):
        xdot[dm.state_index(s)] = qdd[k]
    nz = len(dm.z)
    if nz:
        zd = mat(dm.zdot, nz, 1)
        for k, s in enumerate(dm.z):
            xdot[dm.state_index(s)] = zd[k]
    return ca.Function("f", [x, u], [xdot])


# -- the result ----------------------------------------------------------------------------


@dataclass
class Trajectory:
    """A planned swing-up and its replays.

    ``t`` (N+1,) knot times, ``x`` (N+1, NX), ``u`` (N+1, NU) at the knots, ``u_mid`` (N, NU)
    at the Hermite-Simpson midpoints. ``ts``, ``xs``, ``us`` the reference at the sample time
    (``us`` held over each step), ``K`` (steps, NU, NX) the TVLQR gains (u = us - K (x - xs)),
    ``x_open``/``x_closed`` the open- and closed-loop replays from ``x_from``.
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    u_mid: np.ndarray
    x_from: np.ndarray
    x_to: np.ndarray
    cost: float
    solve_time: float
    attempts: list[str] = field(default_factory=list)
    dt: float = DEFAULT_SAMPLE_TIME
    ts: np.ndarray = field(default_factory=lambda: np.zeros(0))
    xs: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    us: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    K: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 0)))
    x_open: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    x_closed: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    u_closed: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    open_loop_error: float = math.nan
    closed_loop_error: float = math.nan
    tolerance: float = REPLAY_TOLERANCE
    #: the resolution it was planned at (:meth:`Resolution.to_json`)
    resolution: dict[str, Any] = field(default_factory=dict)

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    def summary(self) -> str:
        return " | ".join(self.attempts)

    def sample(self, f: Any, tk: float) -> tuple[np.ndarray, np.ndarray]:
        """(x, u) of the collocation interpolant at time ``tk`` (cubic Hermite in x with the
        knot derivatives ``f``, quadratic in u through knot, midpoint, knot)."""
        t = self.t
        if tk >= t[-1]:
            return self.x[-1].copy(), self.u[-1].copy()
        k = int(np.clip(np.searchsorted(t, tk, side="right") - 1, 0, len(t) - 2))
        h = t[k + 1] - t[k]
        s = (tk - t[k]) / h
        x0, x1 = self.x[k], self.x[k + 1]
        f0 = np.asarray(f(x0, self.u[k])).reshape(-1)
        f1 = np.asarray(f(x1, self.u[k + 1])).reshape(-1)
        h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
        h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
        x = h00 * x0 + h10 * h * f0 + h01 * x1 + h11 * h * f1
        u0, um, u1 = self.u[k], self.u_mid[k], self.u[k + 1]
        u = 2 * (s - 0.5) * (s - 1) * u0 - 4 * s * (s - 1) * um + 2 * s * (s - 0.5) * u1
        return x, u

    def to_json(self, state_names: list[str], input_names: list[str]) -> dict[str, Any]:
        return {
            "states": state_names,
            "inputs": input_names,
            "duration": self.duration,
            "cost": self.cost,
            "solve_time": self.solve_time,
            "sample_time": self.dt,
            "knots": {"t": self.t.tolist(), "x": self.x.tolist(), "u": self.u.tolist()},
            "times": self.ts.tolist(),
            "x": self.xs.tolist(),
            "u": self.us.tolist(),
            "gains": self.K.tolist(),
            "open_loop_error": self.open_loop_error,
            "closed_loop_error": self.closed_loop_error,
            "tolerance": self.tolerance,
            "resolution": self.resolution,
            "attempts": self.attempts,
        }


# -- planning ------------------------------------------------------------------------------


def _equilibria(
    built: DesignedModel, start: str | None = None, end: str | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(x_from, x_to) of the equilibria ``start`` and ``end``; defaults: to the balance
    equilibrium (else ``upright``), from ``down`` (else the other equilibrium of lowest
    potential energy)."""
    eq = built.analysis.equilibria
    key = "control.swingup"
    target = end or (built.design.equilibrium if built.design is not None else "upright")
    if target not in eq:
        raise built.spec.source.error("equilibria", f"no equilibrium {target} to swing up to")
    others = [n for n in eq if n != target]
    if start is not None and start not in others:
        raise built.spec.source.error(
            f"{key}.from", f"the start {start!r} must be an equilibrium other than {target!r}"
        )
    if not others:
        raise built.spec.source.error("equilibria", "a swing-up needs a second equilibrium")
    if start is None:
        start = (
            "down" if "down" in others else min(others, key=lambda n: built.numeric.energy(eq[n]))
        )
    return np.array(eq[start], float), np.array(eq[target], float)


def holding_input(built: DesignedModel, x: np.ndarray) -> np.ndarray | None:
    """The input that holds the equilibrium ``x`` (from its linearisation), if known."""
    for name, xe in built.analysis.equilibria.items():
        lin = built.analysis.linearizations.get(name)
        if lin is not None and np.array_equal(np.asarray(xe, float), x):
            return np.asarray(lin.u, float).reshape(-1)
    return None


def input_limits(built: DesignedModel) -> tuple[np.ndarray, np.ndarray]:
    lim = built.spec.control.limits
    names = list(built.spec.inputs)
    lo = np.array([lim[n][0] if n in lim else -np.inf for n in names], float)
    hi = np.array([lim[n][1] if n in lim else np.inf for n in names], float)
    return lo, hi


#: the resolutions tried in turn where the model file leaves them to the planner, cheapest
#: first: (knots, horizon in s, whether the speeds are bounded as :func:`speed_bounds` gives)
LADDER = ((40, 4.0, False), (100, 6.0, False), (150, 10.0, True))
#: the initial guesses, in order: (final time as a fraction of the horizon, amplitude and
#: periods of the growing oscillation added to the straight line)
GUESSES = ((1.0, 0.0, 0), (0.6, 0.0, 0), (1.0, 1.0, 2), (1.0, 0.5, 3))
#: a resolution stops after this many converged guesses and keeps the cheapest
CONVERGED = 2
#: the guesses of the refinement's later resolutions (:func:`plan_refined`), where the first
#: converged one is kept: the straight line over the horizon and the pumping one
REFINED_GUESSES = (GUESSES[0], GUESSES[2])
#: a coordinate's declared travel is planned within this fraction of it, about its middle
TRAVEL_MARGIN = 0.9


@dataclass(frozen=True)
class Resolution:
    """What one plan is solved at: ``knots`` collocation intervals, a ``horizon`` (s), box
    ``bounds`` on named states, and whether the free coordinates end exactly at the target
    (``exact_end``: tried when the whole controller refuses a plan that ends elsewhere in them,
    a balance law that weighs such a coordinate heavily, say)."""

    knots: int
    horizon: float
    bounds: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    exact_end: bool = False

    def label(self) -> str:
        named = f", bounds on {', '.join(self.bounds)}" if self.bounds else ""
        exact = ", exact end" if self.exact_end else ""
        return f"{self.knots} knots over {self.horizon:g} s{named}{exact}"

    def to_json(self) -> dict[str, Any]:
        return {
            "knots": self.knots,
            "horizon": self.horizon,
            "bounds": {k: [float(lo), float(hi)] for k, (lo, hi) in self.bounds.items()},
            "exact_end": self.exact_end,
        }

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> Resolution:
        bounds = {k: (float(v[0]), float(v[1])) for k, v in data["bounds"].items()}
        exact = bool(data.get("exact_end", False))
        return cls(int(data["knots"]), float(data["horizon"]), bounds, exact)


class PlanRefused(ModelError):
    """No swing-up was found: the error (with its hint), and ``best``, the trajectory that came
    closest (the smallest replay miss), None when IPOPT converged at no resolution."""

    def __init__(self, error: ModelError, best: Trajectory | None) -> None:
        super().__init__(error.file, error.line, error.key, error.message, error.hint)
        self.best = best


@dataclass
class _Problem:
    """The planning problem of one model, whatever the resolution: dynamics, ends, limits."""

    f: Any
    nx: int
    nu: int
    x_from: np.ndarray
    x_to: np.ndarray
    lo: np.ndarray  # the planner's input bounds (PLAN_MARGIN of the limits)
    hi: np.ndarray
    scale: np.ndarray
    u_ends: tuple[np.ndarray | None, np.ndarray | None]
    weights: tuple[float, float]
    free: tuple[int, ...]  # states whose end is free (free coordinates)
    turns: tuple[int, ...]  # states whose end is modulo a full turn (the other angles)
    tolerance: float


class _Log:
    """Counts the IPOPT attempts of a planning, keeps their lines, tells ``progress``."""

    def __init__(self, progress: Callable[[str], None] | None) -> None:
        self.progress = progress
        self.began = time.perf_counter()
        self.lines: list[str] = []

    def attempt(self, res: Resolution, guess: str, status: str, seconds: float) -> None:
        line = f"{res.label()}; {guess}: {status}; {seconds:.2f} s"
        self.lines.append(line)
        if self.progress is not None:
            self.progress(
                f"planning: attempt {len(self.lines)}, {res.knots} knots, horizon "
                f"{res.horizon:g} s{', exact end' if res.exact_end else ''}, {guess}: "
                f"{status.split(', cost')[0]} "
                f"({time.perf_counter() - self.began:.1f} s)"
            )


def _problem(
    built: DesignedModel,
    x_from: np.ndarray | None,
    x_to: np.ndarray | None,
    weights: tuple[float, float],
    start: str | None,
    end: str | None,
    tolerance: float,
    ends: tuple[Collection[str], Collection[str]] = ((), ()),
) -> _Problem:
    """The :class:`_Problem` of ``built``: ends (default the equilibria), limits, and which
    coordinates end free and which (angles) modulo a turn, by name (``ends``)."""
    dm = built.derived
    d_from, d_to = _equilibria(built, start, end)
    lo, hi = input_limits(built)
    free = [q for q in dm.q if str(q) in ends[0]]
    turns = [q for q in dm.q if str(q) in ends[1] and str(q) not in ends[0]]
    return _Problem(
        f=casadi_dynamics(dm),
        nx=dm.nx,
        nu=dm.nu,
        x_from=d_from if x_from is None else np.asarray(x_from, float),
        x_to=d_to if x_to is None else np.asarray(x_to, float),
        lo=PLAN_MARGIN * lo,
        hi=PLAN_MARGIN * hi,
        scale=np.where(np.isfinite(hi), np.maximum(np.abs(lo), np.abs(hi)), 1.0),
        u_ends=(
            holding_input(built, d_from) if x_from is None else None,
            holding_input(built, d_to) if x_to is None else None,
        ),
        weights=weights,
        free=tuple(sorted(dm.state_index(q) for q in free)),
        turns=tuple(sorted(dm.state_index(q) for q in turns)),
        tolerance=tolerance,
    )


def _solve_once(
    problem: _Problem,
    knots: int,
    horizon: float,
    bounds: Mapping[int, tuple[float, float]],
    guess: tuple[float, float, int],
) -> tuple[bool, str, float, dict[str, np.ndarray]]:
    """One IPOPT solve of the Hermite-Simpson problem from one initial guess."""
    ca = _casadi()
    f, nx, nu = problem.f, problem.nx, problem.nu
    x_from, lo, hi = problem.x_from, problem.lo, problem.hi
    T0, amp, periods = guess
    opti = ca.Opti()
    X = opti.variable(nx, knots + 1)
    Xm = opti.variable(nx, knots)
    U = opti.variable(nu, knots + 1)
    Um = opti.variable(nu, knots)
    T = opti.variable()
    h = T / knots
    cost = 0
    for k in range(knots):
        fk, fk1 = f(X[:, k], U[:, k]), f(X[:, k + 1], U[:, k + 1])
        fm = f(Xm[:, k], Um[:, k])
        opti.subject_to(Xm[:, k] == (X[:, k] + X[:, k + 1]) / 2 + h / 8 * (fk - fk1))
        opti.subject_to(X[:, k + 1] - X[:, k] == h / 6 * (fk + 4 * fm + fk1))
        e0 = ca.sumsqr(U[:, k] / problem.scale)
        em = ca.sumsqr(Um[:, k] / problem.scale)
        e1 = ca.sumsqr(U[:, k + 1] / problem.scale)
        cost = cost + h / 6 * (e0 + 4 * em + e1)
    w_input, w_time = problem.weights
    objective = w_input * cost + w_time * T
    opti.minimize(objective)
    opti.subject_to(X[:, 0] == x_from)
    _end_constraints(opti, problem, X[:, knots])
    for col, u_end in zip((0, knots), problem.u_ends, strict=True):
        if u_end is not None:  # at rest in an equilibrium: its holding input, no acceleration
            opti.subject_to(U[:, col] == u_end)
    for j in range(nu):
        if np.isfinite(lo[j]):
            opti.subject_to(opti.bounded(lo[j], U[j, :], hi[j]))
            opti.subject_to(opti.bounded(lo[j], Um[j, :], hi[j]))
    for i, (blo, bhi) in bounds.items():
        opti.subject_to(opti.bounded(blo, X[i, :], bhi))
        opti.subject_to(opti.bounded(blo, Xm[i, :], bhi))
    opti.subject_to(opti.bounded(0.1 * horizon, T, horizon))
    # the guess: a straight line between the two states plus a growing oscillation (pumping)
    s = np.linspace(0.0, 1.0, knots + 1)
    sm = (s[:-1] + s[1:]) / 2

    aim = _nearest_end(problem)

    def line(ss: np.ndarray) -> np.ndarray:
        xs = x_from[:, None] + (aim - x_from)[:, None] * ss[None, :]
        xs = xs + amp * ss * np.sin(2 * math.pi * periods * ss)[None, :] * (aim != x_from)[:, None]
        return xs

    opti.set_initial(X, line(s))
    opti.set_initial(Xm, line(sm))
    opti.set_initial(U, np.zeros((nu, knots + 1)))
    opti.set_initial(Um, np.zeros((nu, knots)))
    opti.set_initial(T, T0)
    opti.solver(
        "ipopt",
        {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes", "expand": True},
        {"max_iter": 400, "tol": 1e-8},
    )
    try:
        sol = opti.solve()
        ok = True
        stats = sol.stats()
        get = sol.value
    except RuntimeError:
        ok = False
        stats = opti.stats()
        get = opti.debug.value
    status = str(stats.get("return_status", "?"))
    iters = int(stats.get("iter_count", -1))
    values = {
        "X": np.atleast_2d(get(X)),
        "Xm": np.atleast_2d(get(Xm)),
        "U": np.atleast_2d(get(U)).reshape(nu, knots + 1),
        "Um": np.atleast_2d(get(Um)).reshape(nu, knots),
        "T": np.array(float(get(T))),
    }
    return ok, f"{status} in {iters} it", float(get(objective)), values


def _bounds(
    built: DesignedModel, bounds: Mapping[str, tuple[float, float]]
) -> dict[int, tuple[float, float]]:
    """``bounds`` by state index (a name that is no state is refused)."""
    names = [str(s) for s in built.derived.states]
    out: dict[int, tuple[float, float]] = {}
    for key, (blo, bhi) in bounds.items():
        if key not in names:
            raise built.spec.source.error("coordinates", f"no state {key} to bound")
        out[names.index(key)] = (float(blo), float(bhi))
    return out


def travel_bounds(built: DesignedModel) -> dict[str, tuple[float, float]]:
    """The state bounds of the coordinates' declared travel (``travel``): within
    :data:`TRAVEL_MARGIN` of it, about its middle."""
    out = {}
    for name, (lo, hi) in built.spec.travel.items():
        mid, half = (lo + hi) / 2, TRAVEL_MARGIN * (hi - lo) / 2
        out[str(name)] = (mid - half, mid + half)
    return out


def speed_bounds(built: DesignedModel, problem: _Problem) -> dict[str, tuple[float, float]]:
    """Speed bounds from the model: for each coordinate that is not free, the speed at which it
    alone, at the target, would carry the energy the swing-up adds (sqrt(2 dE / M_ii))."""
    num, dm = built.numeric, built.derived
    gain = abs(num.energy(problem.x_to) - num.energy(problem.x_from))
    M = num.mass_matrix(problem.x_to)
    out = {}
    for i, (q, qd) in enumerate(zip(dm.q, dm.qd, strict=True)):
        if dm.state_index(q) in problem.free or not gain > 0:
            continue
        v = math.sqrt(2 * gain / M[i, i])
        out[str(qd)] = (-v, v)
    return out


def resolutions(
    built: DesignedModel,
    problem: _Problem,
    knots: int | None,
    horizon: float | None,
    bounds: Mapping[str, tuple[float, float]] | None,
) -> list[Resolution]:
    """The resolutions to try in turn, cheapest first: the :data:`LADDER`, with what the model
    file gives (``knots``, ``horizon``, ``bounds``; None or empty: not given) kept fixed. The
    coordinates' declared travel bounds them unless ``bounds`` names them; speed bounds from
    the model (:func:`speed_bounds`) are only added when no ``bounds`` are given."""
    base = {**travel_bounds(built), **(bounds or {})}
    out: list[Resolution] = []
    for k, h, speeds in LADDER:
        extra = speed_bounds(built, problem) if speeds and not bounds else {}
        res = Resolution(
            knots if knots is not None else k,
            horizon if horizon is not None else h,
            {**extra, **base},
        )
        if res not in out:
            out.append(res)
    return out


def _nearest_end(problem: _Problem) -> np.ndarray:
    """The end the initial guesses aim at: the target, but in an angle whose end is modulo a
    turn and that is more than half a turn from the start, the whole turns nearer to it."""
    aim = problem.x_to.copy()
    for i in problem.turns:
        gap = problem.x_to[i] - problem.x_from[i]
        if abs(gap) > math.pi:
            aim[i] = problem.x_from[i] + wrap_angle(gap)
    return aim


def _end_constraints(opti: Any, problem: _Problem, x_end: Any) -> None:
    """The end at rest at the target: exactly, but free in a free coordinate and modulo a
    full turn in an angle (2 sin(e / 2) = 0, zero at every whole turn, slope 1 there)."""
    ca = _casadi()
    for i in range(problem.nx):
        if i in problem.free:
            continue
        if i in problem.turns:
            opti.subject_to(2 * ca.sin((x_end[i] - problem.x_to[i]) / 2) == 0)
        else:
            opti.subject_to(x_end[i] == problem.x_to[i])


def plan_swingup(
    built: DesignedModel,
    horizon: float = 4.0,
    knots: int = 40,
    x_from: np.ndarray | None = None,
    x_to: np.ndarray | None = None,
    state_bounds: Mapping[str, tuple[float, float]] | None = None,
    tolerance: float = REPLAY_TOLERANCE,
    weights: tuple[float, float] = (1.0, TIME_WEIGHT),
    start: str | None = None,
    end: str | None = None,
    progress: Callable[[str], None] | None = None,
    ends: tuple[Collection[str], Collection[str]] = ((), ()),
) -> Trajectory:
    """Plan, replay and check a swing-up of ``built`` (a :class:`modelgen.pipeline.Built`) at
    one resolution.

    The end is free in the coordinates named in ``ends[0]`` (the free ones,
    :func:`modelgen.pipeline.plan_ends`; their speed still ends at 0) and modulo a full turn in
    the angles of ``ends[1]``; the trajectory's ``x_to`` is where the plan really ends.

    Parameters
    ----------
    horizon : float
        Longest duration (s); the final time is free in [0.1, 1] of it.
    knots : int
        Collocation intervals (Hermite-Simpson, so 2 * knots + 1 points in time).
    x_from, x_to : array, optional
        Start and end states (at rest); default the ``down`` and the balance equilibrium.
    state_bounds : dict state name -> (lo, hi), optional
        Box bounds on states (a cart's rail, say).
    tolerance : float
        Largest norm of the closed-loop (TVLQR) replay's final error.
    weights : (float, float)
        The cost's weights of the normalised input effort and of the final time.
    start, end : str, optional
        The equilibria to start from and end at (``x_from``/``x_to`` win), by name.
    progress : callable, optional
        Told one line per IPOPT attempt (attempt number, knots, horizon, elapsed seconds).

    Raises
    ------
    PlanRefused
        At ``control.limits`` when no guess converges, at ``control.swingup`` when the
        closed-loop replay misses by more than ``tolerance``; both with a hint.
    """
    problem = _problem(built, x_from, x_to, weights, start, end, tolerance, ends)
    res = Resolution(knots, horizon, dict(state_bounds or {}))
    return _plan_at(built, problem, res, _Log(progress))


def plan_refined(
    built: DesignedModel,
    knots: int | None = None,
    horizon: float | None = None,
    bounds: Mapping[str, tuple[float, float]] | None = None,
    weights: tuple[float, float] = (1.0, TIME_WEIGHT),
    start: str | None = None,
    end: str | None = None,
    check: Callable[[Trajectory], None] | None = None,
    progress: Callable[[str], None] | None = None,
    ends: tuple[Collection[str], Collection[str]] = ((), ()),
) -> Trajectory:
    """A swing-up of ``built`` at the first of its :func:`resolutions` whose plan converges,
    whose TVLQR replay meets its tolerance and which ``check`` (the whole controller's replay,
    raising :class:`PlanRefused` when it refuses the plan; any other error ends the planning)
    accepts; the trajectory's ``resolution`` says which.

    Raises
    ------
    PlanRefused
        At ``control.limits`` when IPOPT converged at no resolution, else at
        ``control.swingup`` with the best miss and the resolutions tried; both with a hint
        naming the keys to try, and the best trajectory tried.
    """
    problem = _problem(built, None, None, weights, start, end, REPLAY_TOLERANCE, ends)
    log = _Log(progress)
    tried = resolutions(built, problem, knots, horizon, bounds)
    best: Trajectory | None = None
    refusals: list[str] = []  # the last one's, and the best trajectory's
    for n, res in enumerate(tried):
        guesses = (GUESSES, CONVERGED) if n == 0 else (REFINED_GUESSES, 1)
        for variant in (res, replace(res, exact_end=True)):
            traj: Trajectory | None = None
            try:
                traj = _plan_at(built, problem, variant, log, *guesses)
                if check is not None:
                    check(traj)
                return traj
            except PlanRefused as exc:  # by IPOPT, the TVLQR replay or ``check``
                traj = exc.best
                refusals = [exc.message, refusals[1] if refusals else ""]
            if traj is not None and (
                best is None or traj.closed_loop_error < best.closed_loop_error
            ):
                best, refusals[1] = traj, refusals[0]
            if traj is None or not problem.free:  # nothing planned, or nothing free to fix
                break
    raise _refused(built, problem, tried, refusals, best, bounds)


def _hint(tried: list[Resolution], bounds: Mapping[str, Any] | None) -> str:
    """What to try: more knots and a longer horizon than the ``tried`` ones, speed bounds (or
    wider ``bounds``, when the file gives them), a larger limit."""
    knots = max(r.knots for r in tried)
    horizon = max(r.horizon for r in tried)
    which = "wider" if bounds else "on the speeds"
    return (
        f"try control.swingup.knots (more than {knots}), control.swingup.horizon (longer than "
        f"{horizon:g} s), control.swingup.bounds ({which}) or a larger control.limits "
        "(modelgen trajopt FILE shows the best attempt)"
    )


def _refused(
    built: DesignedModel,
    problem: _Problem,
    tried: list[Resolution],
    refusals: list[str],
    best: Trajectory | None,
    bounds: Mapping[str, Any] | None,
) -> PlanRefused:
    """The error of a refinement that found nothing (:func:`plan_refined`)."""
    hint = _hint(tried, bounds)
    where = "; ".join(r.label() for r in tried)
    if best is None:
        message = (
            f"no swing-up within the limits: IPOPT converged at none of {where} "
            f"(last: {refusals[0].rsplit('(', 1)[-1].rstrip(')')})"
        )
        return PlanRefused(built.spec.source.error("control.limits", message, hint), None)
    label = Resolution.from_json(best.resolution).label()
    miss = f"ends {best.closed_loop_error:.3g} from the target in the TVLQR replay"
    if best.closed_loop_error <= problem.tolerance:
        why = f"{miss}, but the whole controller's replay refuses it ({refusals[1]})"
    else:
        why = f"{miss} (tolerance {problem.tolerance:g})"
    message = f"no planned swing-up ends in balance: the best, at {label}, {why}; tried {where}"
    return PlanRefused(built.spec.source.error("control.swingup", message, hint), best)


def _plan_at(
    built: DesignedModel,
    problem: _Problem,
    res: Resolution,
    log: _Log,
    guesses: tuple[tuple[float, float, int], ...] = GUESSES,
    enough: int = CONVERGED,
) -> Trajectory:
    """Plan at ``res`` from each of ``guesses`` (stopping after ``enough`` converged ones),
    keep the cheapest, replay it."""
    began = time.perf_counter()
    bounds = _bounds(built, res.bounds)
    if res.exact_end:
        problem = replace(problem, free=())
    best: tuple[float, dict[str, np.ndarray]] | None = None
    converged = 0
    first = len(log.lines)
    for fraction, amp, periods in guesses:
        t0 = time.perf_counter()
        guess = (fraction * res.horizon, amp, periods)
        ok, status, cost, values = _solve_once(problem, res.knots, res.horizon, bounds, guess)
        label = f"guess T={guess[0]:.3g} s amp={amp:g}"
        log.attempt(
            res, label, status + (f", cost {cost:.4g}" if ok else ""), time.perf_counter() - t0
        )
        if ok:
            converged += 1
            if best is None or cost < best[0]:
                best = (cost, values)
            if converged >= enough:
                break
    if best is None:
        status = log.lines[-1].split("; ")[-2].split(": ")[-1]
        message = f"no swing-up within the limits: IPOPT found none at {res.label()} ({status})"
        hint = "try more knots, a longer horizon, other bounds or a larger control.limits"
        raise PlanRefused(built.spec.source.error("control.limits", message, hint), None)
    traj = _trajectory(problem, res, best, log.lines[first:], time.perf_counter() - began)
    dt = built.spec.control.sample_time or DEFAULT_SAMPLE_TIME
    replay(built, traj, problem.f, float(dt), *input_limits(built))
    if not traj.closed_loop_error <= problem.tolerance:
        message = (
            f"the TVLQR replay at {res.label()} ends {traj.closed_loop_error:.3g} from the "
            f"target (tolerance {problem.tolerance:g}; open loop {traj.open_loop_error:.3g})"
        )
        hint = "try more knots, a longer horizon or bounds on the speeds"
        raise PlanRefused(built.spec.source.error("control.swingup", message, hint), traj)
    return traj


def _trajectory(
    problem: _Problem,
    res: Resolution,
    best: tuple[float, dict[str, np.ndarray]],
    attempts: list[str],
    solve_time: float,
) -> Trajectory:
    """The :class:`Trajectory` of a solution, ending where it really ends: anywhere in a free
    coordinate, at the target plus the whole turns the plan made in an angle."""
    cost, v = best
    X = v["X"].T.copy()
    x_to = problem.x_to.copy()
    for i in problem.turns:
        x_to[i] += 2 * math.pi * round((X[-1, i] - x_to[i]) / (2 * math.pi))
    for i in problem.free:
        x_to[i] = X[-1, i]
    T = float(v["T"])
    return Trajectory(
        t=np.linspace(0.0, T, res.knots + 1),
        x=X,
        u=v["U"].T.copy(),
        u_mid=v["Um"].T.copy(),
        x_from=problem.x_from,
        x_to=x_to,
        cost=cost,
        solve_time=solve_time,
        attempts=attempts,
        tolerance=problem.tolerance,
        resolution=res.to_json(),
    )


def replay(
    built: DesignedModel, traj: Trajectory, f: Any, dt: float, lo: np.ndarray, hi: np.ndarray
) -> None:
    """Fill ``traj``'s sampled reference, TVLQR gains and open/closed-loop replays."""
    num = built.numeric
    steps = int(math.ceil(traj.duration / dt - 1e-9))
    ts = np.arange(steps + 1) * dt
    xs = np.zeros((steps + 1, num.nx))
    us = np.zeros((steps, num.nu))
    for k in range(steps + 1):
        x, u = traj.sample(f, min(ts[k], traj.duration))
        xs[k] = x
        if k < steps:
            us[k] = traj.sample(f, min(ts[k] + dt / 2, traj.duration))[1]  # the step's midpoint
    xs[-1] = traj.x_to
    us = np.clip(us, lo, hi)
    Q, R, S_N = final_weights(built, dt)
    K = tvlqr_gains(num, xs[:-1], us, dt, Q, R, S_N)
    xo = np.zeros_like(xs)
    xc = np.zeros_like(xs)
    uc = np.zeros_like(us)
    xo[0] = xc[0] = traj.x_from
    n = replay_substeps(built, dt)
    for k in range(steps):
        xo[k + 1] = held_step(num, xo[k], us[k], dt, n)
        uc[k] = np.clip(us[k] - K[k] @ (xc[k] - xs[k]), lo, hi)
        xc[k + 1] = held_step(num, xc[k], uc[k], dt, n)
    traj.dt, traj.ts, traj.xs, traj.us, traj.K = dt, ts, xs, us, K
    traj.x_open, traj.x_closed, traj.u_closed = xo, xc, uc
    traj.open_loop_error = miss(num, xo[-1], traj.x_to)
    traj.closed_loop_error = miss(num, xc[-1], traj.x_to)


def replay_substeps(built: DesignedModel, dt: float) -> int:
    """RK4 steps per sample time in a replay: as the estimator's prediction takes them, so that
    the fastest mode of the model (a motor current, say) stays within RK4's reach."""
    return rk4_substeps(built.analysis, dt)


def held_step(
    num: NumericModel, x: np.ndarray, u: np.ndarray, dt: float, substeps: int
) -> np.ndarray:
    """``substeps`` RK4 steps over ``dt`` with ``u`` held."""
    for _ in range(substeps):
        x = num.rk4_step(x, u, dt / substeps)
    return x


def miss(num: NumericModel, x: np.ndarray, target: np.ndarray) -> float:
    """How far ``x`` ends from ``target``: the Euclidean norm of the coordinates' and the
    velocities' errors (extra states, such as a motor current that follows the last held
    input within a tick, are not judged); infinite when not finite."""
    idx = np.concatenate([num.iq, num.iqd])
    e = float(np.linalg.norm(np.asarray(x, float)[idx] - np.asarray(target, float)[idx]))
    return e if math.isfinite(e) else math.inf


def final_weights(
    built: DesignedModel,
    dt: float,
    Q: np.ndarray | None = None,
    R: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Q, R, S_N) of the discrete TVLQR at ``dt``: the weights ``Q`` and ``R`` (default the
    balance design's), read as that design reads them, and its final cost. A discrete design
    (``dlqr``) at the same sample time takes them as per-step weights and ends in its own S;
    a continuous one has its running cost integrated over a step (Q dt, R dt). S_N is otherwise
    the discrete Riccati solution of those weights at the target (which tends to the continuous
    S as dt -> 0), also for a robust balance gain, whose S is its own closed loop's and not an
    optimal cost."""
    import scipy.linalg

    from .tvlqr import discretise

    design = built.design
    nx, nu = built.numeric.nx, built.numeric.nu
    gain = design.balance if design is not None else None
    if Q is None:
        Q = gain.Q if gain is not None and gain.Q is not None else np.eye(nx)
    if R is None:
        R = gain.R if gain is not None and gain.R is not None else np.eye(nu)
    an_dt = built.analysis.discrete.dt if built.analysis.discrete is not None else None
    Qd, Rd = np.asarray(Q, float), np.asarray(R, float)
    discrete = gain is not None and gain.method == "dlqr" and an_dt == dt
    if gain is not None and discrete and gain.S is not None and gain.robust is None:
        return Qd, Rd, np.asarray(gain.S, float)
    if not discrete:
        Qd, Rd = Qd * dt, Rd * dt
    x_eq = design.x_eq if design is not None else np.zeros(nx)
    u_eq = design.u_eq if design is not None else np.zeros(nu)
    Ad, Bd = discretise(built.numeric, x_eq, u_eq, dt)
    S = scipy.linalg.solve_discrete_are(Ad, Bd, Qd, Rd)
    return Qd, Rd, (S + S.T) / 2
