"""Closed-loop simulation of the generated controller on the model's plant.

The controller runs every ``sample_time`` (its input held in between); the plant is integrated
with RK4 at a finer step. With ``plant="c"`` the whole loop runs in one C call
(:mod:`modelgen.sim.closedloop`: the generated controller on the generated plant equations); with
``plant="python"`` the plant is the Python reference (independent of the generated code),
stepped from a Python loop. A plant that blows up is never silent: :class:`Run` carries the
divergence flag and time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..codegen.build import build_c
from ..control.reference import Mode
from ..dynamics.numeric import wrap_angle
from ..pipeline import Built

#: the settle criterion
ANGLE_TOL = 0.05
VELOCITY_TOL = 0.1
HOLD_TIME = 3.0
FREE_COORDINATE_TOL = 0.3  # rad, e.g. the Furuta arm


@dataclass(frozen=True)
class Run:
    t: np.ndarray  # controller ticks, (N,)
    x: np.ndarray  # state at each tick, (N, NX)
    u: np.ndarray  # input applied from each tick, (N, NU)
    mode: np.ndarray  # mode at each tick, (N,)
    diverged: bool = False  # the plant state became non-finite (the run stops there)
    t_diverged: float | None = None  # when it did


def initial_state(
    built: Built, overrides: dict[str, float] | None = None, equilibrium: str = "down"
) -> np.ndarray:
    """The ``down`` equilibrium (or the first one) with ``overrides`` by state name."""
    an = built.analysis
    x = np.array(an.equilibria.get(equilibrium, next(iter(an.equilibria.values()))), dtype=float)
    for k, v in (overrides or {}).items():
        x[built.derived.state_index(k)] = v
    return x


def simulate(
    built: Built,
    x0,
    duration: float,
    *,
    plant: str = "c",
    substeps: int = 10,
    open_loop: bool = False,
    controller=None,
) -> Run:
    """Run the closed loop from ``x0`` for ``duration`` seconds.

    Parameters
    ----------
    plant : "c" or "python"
        Which implementation integrates the plant: ``"c"`` runs the whole loop in C (the
        generated controller and plant equations, :class:`~modelgen.sim.closedloop.ClosedLoop`);
        ``"python"`` steps the Python reference plant from a Python loop.
    substeps : int
        RK4 steps of the plant per controller period.
    controller : object with ``step(x, t) -> (u, mode)``, optional
        Defaults to the generated C controller. Given one, the loop runs in Python (with the
        generated C plant for ``plant="c"``).

    Returns
    -------
    Run
        One row per controller tick; when the plant state turns non-finite the run stops after
        the tick whose integration failed, with ``diverged`` set and ``t_diverged`` the time.
    """
    if plant not in ("c", "python"):
        raise ValueError(f"plant must be 'c' or 'python', not {plant!r}")
    if plant == "c" and controller is None:
        from .closedloop import closed_loop

        r = closed_loop(built, substeps=substeps).run(x0, duration, open_loop=open_loop)
        return Run(r.t, r.x, r.u, r.mode, r.diverged, r.t_diverged)
    cm = build_c(built)
    ctl = controller or cm.controller()
    stepper = cm.rk4_step if plant == "c" else built.numeric.rk4_step
    return python_loop(built, x0, duration, stepper, ctl, substeps=substeps, open_loop=open_loop)


def python_loop(
    built: Built,
    x0,
    duration: float,
    stepper,
    controller,
    *,
    substeps: int = 10,
    open_loop: bool = False,
) -> Run:
    """The closed loop stepped from Python: ``controller.step(x, t)`` every period, the input
    held for ``substeps`` calls of ``stepper(x, u, h)``; stops at a non-finite state."""
    dt = built.spec.control.sample_time or 0.01
    n = int(round(duration / dt)) + 1
    nx, nu = built.derived.nx, built.derived.nu
    T, X, U, MODE = np.zeros(n), np.zeros((n, nx)), np.zeros((n, nu)), np.zeros(n, dtype=int)
    x = np.asarray(x0, dtype=float).copy()
    h = dt / substeps
    for k in range(n):
        t = k * dt
        if open_loop:
            u, mode = np.zeros(nu), Mode.COAST
        else:
            u, mode = controller.step(x, t)
        T[k], X[k], U[k], MODE[k] = t, x, u, mode
        if k == n - 1:
            break
        for s in range(substeps):
            x = stepper(x, u, h)
            if not np.all(np.isfinite(x)):
                return Run(T[: k + 1], X[: k + 1], U[: k + 1], MODE[: k + 1], True, t + (s + 1) * h)
    return Run(T, X, U, MODE)


def balance_error(built: Built, x: np.ndarray) -> np.ndarray:
    """``x - x_eq`` of the balance equilibrium per row of ``x`` (or for one state), angles
    wrapped to (-pi, pi] so that upright is upright after any number of turns."""
    from ..control.laws import periodic_coordinates

    dm = built.derived
    if built.design is None:
        raise ValueError("the balance error needs a balance design (control.balance)")
    err = np.asarray(x, dtype=float) - np.asarray(built.design.x_eq, dtype=float)
    angles = periodic_coordinates(dm)
    per = np.array([s in angles for s in dm.states], dtype=bool)
    err[..., per] = wrap_angle(err[..., per])
    return err


def settle_time(
    built: Built, run: Run, *, position_tol: dict[int, float] | None = None, hold: float = HOLD_TIME
) -> float | None:
    """First time from which the state stays settled at the balance equilibrium for ``hold`` s.

    Settled: every coordinate within 0.05 (rad or m) of upright (periodic ones wrapped), every
    velocity below 0.1, BALANCE mode. ``position_tol`` overrides the tolerance per state index
    (e.g. the Furuta arm may settle anywhere within 0.3 rad of its start).
    """
    dm = built.derived
    err = balance_error(built, run.x)
    ok = run.mode == Mode.BALANCE
    for s in dm.q:
        i = dm.state_index(s)
        tol = (position_tol or {}).get(i, ANGLE_TOL)
        ok &= np.abs(err[:, i]) <= tol
    for s in dm.qd:
        ok &= np.abs(run.x[:, dm.state_index(s)]) < VELOCITY_TOL
    dt = run.t[1] - run.t[0] if len(run.t) > 1 else 1.0
    need = int(round(hold / dt))
    bad = np.flatnonzero(~ok)
    start = 0 if bad.size == 0 else bad[-1] + 1
    if len(ok) - start >= need and start < len(ok):
        return float(run.t[start])
    return None


def free_coordinates(built: Built) -> list[int]:
    """State indices of the free coordinates (:func:`modelgen.control.laws.free_coordinates`):
    no restoring force, so they may settle anywhere near their start."""
    from ..control.laws import free_coordinates as free

    dm = built.derived
    found = free(dm, built.spec.control.free)
    return [dm.state_index(q) for q in dm.q if q in found]


def position_tolerances(built: Built) -> dict[int, float]:
    """Per-state position tolerances of the settle criterion: a free coordinate with no
    restoring law (the Furuta arm) may settle within 0.3 rad of its start."""
    return {i: FREE_COORDINATE_TOL for i in free_coordinates(built)}
