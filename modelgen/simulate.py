"""Closed-loop simulation of the generated controller on the model's plant.

The controller runs every ``sample_time`` (its input held in between); the plant is integrated
with RK4 at a finer step. The plant is the generated C (``plant="c"``, fast) or the Python
reference (``plant="python"``, independent of the generated code).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .build import build_c
from .pipeline import Built

#: the settle criterion of the swing-up issue
ANGLE_TOL = 0.05
VELOCITY_TOL = 0.1
HOLD_TIME = 3.0


@dataclass(frozen=True)
class Run:
    t: np.ndarray      # controller ticks, (N,)
    x: np.ndarray      # state at each tick, (N, NX)
    u: np.ndarray      # input applied from each tick, (N, NU)
    mode: np.ndarray   # mode at each tick, (N,)


def initial_state(built: Built, overrides: dict[str, float] | None = None,
                  equilibrium: str = "down") -> np.ndarray:
    """The ``down`` equilibrium (or the first one) with ``overrides`` by state name."""
    an = built.analysis
    x = np.array(an.equilibria.get(equilibrium, next(iter(an.equilibria.values()))), dtype=float)
    names = [str(s) for s in built.derived.states]
    for k, v in (overrides or {}).items():
        x[names.index(k)] = v
    return x


def simulate(built: Built, x0, duration: float, *, plant: str = "c", substeps: int = 10,
             open_loop: bool = False, controller=None) -> Run:
    """Run the closed loop from ``x0`` for ``duration`` seconds.

    Parameters
    ----------
    plant : "c" or "python"
        Which implementation integrates the plant.
    substeps : int
        RK4 steps of the plant per controller period.
    controller : object with ``step(x, t) -> (u, mode)``, optional
        Defaults to the generated C controller.
    """
    dt = built.spec.control.sample_time or 0.01
    cm = build_c(built)
    ctl = controller or cm.controller()
    stepper = cm.rk4_step if plant == "c" else built.numeric.rk4_step
    n = int(round(duration / dt)) + 1
    nx, nu = built.derived.nx, built.derived.nu
    T, X, U, MODE = np.zeros(n), np.zeros((n, nx)), np.zeros((n, nu)), np.zeros(n, dtype=int)
    x = np.asarray(x0, dtype=float).copy()
    h = dt / substeps
    for k in range(n):
        t = k * dt
        if open_loop:
            u, mode = np.zeros(nu), 1
        else:
            u, mode = ctl.step(x, t)
        T[k], X[k], U[k], MODE[k] = t, x, u, mode
        if k == n - 1:
            break
        for _ in range(substeps):
            x = stepper(x, u, h)
        if not np.all(np.isfinite(x)):
            T, X, U, MODE = T[: k + 1], X[: k + 1], U[: k + 1], MODE[: k + 1]
            break
    return Run(T, X, U, MODE)


def settle_time(built: Built, run: Run, *, position_tol: dict[int, float] | None = None,
                hold: float = HOLD_TIME) -> float | None:
    """First time from which the state stays settled at the balance equilibrium for ``hold`` s.

    Settled: every coordinate within 0.05 (rad or m) of upright (periodic ones wrapped), every
    velocity below 0.1, BALANCE mode. ``position_tol`` overrides the tolerance per state index
    (e.g. the Furuta arm may settle anywhere within 0.3 rad of its start).
    """
    from .laws import control_laws

    laws = control_laws(built.spec, built.derived, built.design)
    dm = built.derived
    idx = {s: i for i, s in enumerate(dm.states)}
    err = run.x - laws.x_eq
    per = np.array(laws.periodic)
    err[:, per] = np.mod(err[:, per] + np.pi, 2 * np.pi) - np.pi
    ok = run.mode == 2
    for s in dm.q:
        i = idx[s]
        tol = (position_tol or {}).get(i, ANGLE_TOL)
        ok &= np.abs(err[:, i]) <= tol
    for s in dm.qd:
        ok &= np.abs(run.x[:, idx[s]]) < VELOCITY_TOL
    dt = run.t[1] - run.t[0] if len(run.t) > 1 else 1.0
    need = int(round(hold / dt))
    bad = np.flatnonzero(~ok)
    start = 0 if bad.size == 0 else bad[-1] + 1
    if len(ok) - start >= need and start < len(ok):
        return float(run.t[start])
    return None


def free_coordinates(built: Built) -> list[int]:
    """State indices of angles that nothing in the equations depends on (the Furuta arm).

    Such a coordinate has no restoring force and may settle anywhere near its start.
    """
    from .laws import periodic_coordinates

    dm = built.derived
    exprs = list(dm.M) + list(dm.h) + list(dm.B) + list(dm.zdot)
    idx = {s: i for i, s in enumerate(dm.states)}
    per = periodic_coordinates(dm)
    return [idx[q] for q in dm.q if q in per and not any(e.has(q) for e in exprs)]
