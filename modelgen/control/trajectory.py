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
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import sympy as sp

from ..dynamics.analysis import rk4_substeps
from ..errors import ModelError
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


def casadi_dynamics(dm: Any) -> Any:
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

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    def summary(self) -> str:
        return "; ".join(self.attempts)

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
        }


# -- planning ------------------------------------------------------------------------------


def _equilibria(
    built: Any, start: str | None = None, end: str | None = None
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


def holding_input(built: Any, x: np.ndarray) -> np.ndarray | None:
    """The input that holds the equilibrium ``x`` (from its linearisation), if known."""
    for name, xe in built.analysis.equilibria.items():
        lin = built.analysis.linearizations.get(name)
        if lin is not None and np.array_equal(np.asarray(xe, float), x):
            return np.asarray(lin.u, float).reshape(-1)
    return None


def input_limits(built: Any) -> tuple[np.ndarray, np.ndarray]:
    lim = built.spec.control.limits
    names = list(built.spec.inputs)
    lo = np.array([lim[n][0] if n in lim else -np.inf for n in names], float)
    hi = np.array([lim[n][1] if n in lim else np.inf for n in names], float)
    return lo, hi


def _limit_error(built: Any, message: str) -> ModelError:
    return built.spec.source.error("control.limits", f"no swing-up within the limits: {message}")


def _solve_once(
    f: Any,
    nx: int,
    nu: int,
    knots: int,
    horizon: float,
    x_from: np.ndarray,
    x_to: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    scale: np.ndarray,
    bounds: Mapping[int, tuple[float, float]],
    guess: tuple[float, float, int],
    u_ends: tuple[np.ndarray | None, np.ndarray | None],
    weights: tuple[float, float] = (1.0, TIME_WEIGHT),
) -> tuple[bool, str, float, dict[str, np.ndarray]]:
    """One IPOPT solve of the Hermite-Simpson problem from one initial guess."""
    ca = _casadi()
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
        e0 = ca.sumsqr(U[:, k] / scale)
        em = ca.sumsqr(Um[:, k] / scale)
        e1 = ca.sumsqr(U[:, k + 1] / scale)
        cost = cost + h / 6 * (e0 + 4 * em + e1)
    w_input, w_time = weights
    objective = w_input * cost + w_time * T
    opti.minimize(objective)
    opti.subject_to(X[:, 0] == x_from)
    opti.subject_to(X[:, knots] == x_to)
    for col, u_end in zip((0, knots), u_ends, strict=True):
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

    def line(ss: np.ndarray) -> np.ndarray:
        xs = x_from[:, None] + (x_to - x_from)[:, None] * ss[None, :]
        xs = xs + amp * ss * np.sin(2 * math.pi * periods * ss)[None, :] * (x_to != x_from)[:, None]
        return xs

    opti.set_initial(X, line(s))
    opti.set_initial(Xm, line(sm))
    opti.set_initial(U, np.zeros((nu, knots + 1)))
    opti.set_initial(Um, np.zeros((nu, knots)))
    opti.set_initial(T, T0)
    opti.solver(
        "ipopt",
        {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes"},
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


def plan_swingup(
    built: Any,
    horizon: float = 4.0,
    knots: int = 40,
    x_from: np.ndarray | None = None,
    x_to: np.ndarray | None = None,
    state_bounds: Mapping[str, tuple[float, float]] | None = None,
    tolerance: float = REPLAY_TOLERANCE,
    weights: tuple[float, float] = (1.0, TIME_WEIGHT),
    start: str | None = None,
    end: str | None = None,
) -> Trajectory:
    """Plan, replay and check a swing-up of ``built`` (a :class:`modelgen.pipeline.Built`).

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

    Raises
    ------
    ModelError
        At ``control.limits`` when no guess converges, or the closed-loop replay misses by
        more than ``tolerance``.
    """
    dm = built.derived
    f = casadi_dynamics(dm)
    d_from, d_to = _equilibria(built, start, end)
    xa = d_from if x_from is None else np.asarray(x_from, float)
    xb = d_to if x_to is None else np.asarray(x_to, float)
    lo, hi = input_limits(built)
    u_ends = (
        holding_input(built, d_from) if x_from is None else None,
        holding_input(built, d_to) if x_to is None else None,
    )
    scale = np.where(np.isfinite(hi), np.maximum(np.abs(lo), np.abs(hi)), 1.0)
    plo, phi = PLAN_MARGIN * lo, PLAN_MARGIN * hi
    names = [str(s) for s in dm.states]
    bounds: dict[int, tuple[float, float]] = {}
    for key, (blo, bhi) in (state_bounds or {}).items():
        if key not in names:
            raise built.spec.source.error("coordinates", f"no state {key} to bound")
        bounds[names.index(key)] = (float(blo), float(bhi))
    guesses = [
        (horizon, 0.0, 0),
        (0.6 * horizon, 0.0, 0),
        (horizon, 1.0, 2),
        (horizon, 0.5, 3),
    ]
    began = time.perf_counter()
    attempts: list[str] = []
    best: tuple[float, dict[str, np.ndarray]] | None = None
    for g in guesses:
        t0 = time.perf_counter()
        ok, status, cost, values = _solve_once(
            f, dm.nx, dm.nu, knots, horizon, xa, xb, plo, phi, scale, bounds, g, u_ends, weights
        )
        label = f"guess T={g[0]:.3g} s amp={g[1]:g}: {status}, {time.perf_counter() - t0:.2f} s"
        attempts.append(label + (f", cost {cost:.4g}" if ok else ""))
        if ok and (best is None or cost < best[0]):
            best = (cost, values)
        if best is not None and len([a for a in attempts if "cost" in a]) >= 2:
            break
    solve_time = time.perf_counter() - began
    if best is None:
        raise _limit_error(
            built, f"IPOPT found none in {len(guesses)} attempts ({attempts[-1].split(': ')[-1]})"
        )
    cost, v = best
    T = float(v["T"])
    traj = Trajectory(
        t=np.linspace(0.0, T, knots + 1),
        x=v["X"].T.copy(),
        u=v["U"].T.copy(),
        u_mid=v["Um"].T.copy(),
        x_from=xa,
        x_to=xb,
        cost=cost,
        solve_time=solve_time,
        attempts=attempts,
        tolerance=tolerance,
    )
    dt = built.spec.control.sample_time or DEFAULT_SAMPLE_TIME
    replay(built, traj, f, float(dt), lo, hi)
    if not traj.closed_loop_error <= tolerance:
        raise _limit_error(
            built,
            f"the TVLQR replay ends {traj.closed_loop_error:.3g} from the target "
            f"(tolerance {tolerance:g}; open loop {traj.open_loop_error:.3g})",
        )
    return traj


def replay(built: Any, traj: Trajectory, f: Any, dt: float, lo: np.ndarray, hi: np.ndarray) -> None:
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


def replay_substeps(built: Any, dt: float) -> int:
    """RK4 steps per sample time in a replay: as the estimator's prediction takes them, so that
    the fastest mode of the model (a motor current, say) stays within RK4's reach."""
    return rk4_substeps(built.analysis, dt)


def held_step(num: Any, x: np.ndarray, u: np.ndarray, dt: float, substeps: int) -> np.ndarray:
    """``substeps`` RK4 steps over ``dt`` with ``u`` held."""
    for _ in range(substeps):
        x = num.rk4_step(x, u, dt / substeps)
    return x


def miss(num: Any, x: np.ndarray, target: np.ndarray) -> float:
    """How far ``x`` ends from ``target``: the Euclidean norm of the coordinates' and the
    velocities' errors (extra states, such as a motor current that follows the last held
    input within a tick, are not judged); infinite when not finite."""
    idx = np.concatenate([num.iq, num.iqd])
    e = float(np.linalg.norm(np.asarray(x, float)[idx] - np.asarray(target, float)[idx]))
    return e if math.isfinite(e) else math.inf


def final_weights(
    built: Any,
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


def plot_trajectory(traj: Trajectory, state_names: list[str], input_names: list[str], path: Any):
    """States, inputs and TVLQR gains over time, written to ``path`` (PNG, matplotlib Agg)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(9, 9), sharex=True)
    for i, n in enumerate(state_names):
        (line,) = axes[0].plot(traj.ts, traj.xs[:, i], label=f"{n} planned")
        axes[0].plot(traj.ts, traj.x_closed[:, i], "--", color=line.get_color(), lw=0.8)
    axes[0].set_ylabel("state (planned; dashed: TVLQR replay)")
    axes[0].legend(fontsize=7, loc="best")
    for j, n in enumerate(input_names):
        axes[1].step(traj.ts[:-1], traj.us[:, j], where="post", label=f"{n} planned")
        axes[1].plot(traj.ts[:-1], traj.u_closed[:, j], "--", lw=0.8, label=f"{n} closed loop")
    axes[1].set_ylabel("input")
    axes[1].legend(fontsize=7, loc="best")
    for j in range(traj.K.shape[1]):
        for i, n in enumerate(state_names):
            axes[2].plot(traj.ts[:-1], traj.K[:, j, i], label=f"K[{j}, {n}]")
    axes[2].set_ylabel("TVLQR gain")
    axes[2].set_xlabel("t (s)")
    axes[2].legend(fontsize=7, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
