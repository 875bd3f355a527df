"""Closed-loop simulation of the generated controller on the model's plant.

The controller runs every ``sample_time`` (its input held in between); the plant is integrated
with RK4 at a finer step. With ``plant="c"`` the whole loop runs in one C call
(:mod:`modelgen.sim.closedloop`: the generated controller on the generated plant equations); with
``plant="python"`` the plant is the Python reference (independent of the generated code),
stepped from a Python loop. A plant that blows up is never silent: :class:`Run` carries the
divergence flag and time.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import numpy.typing as npt

from ..codegen.build import build_c
from ..control.reference import Mode
from ..dynamics.numeric import wrap_angle
from ..pipeline import Built
from . import HOLD_TIME
from .closedloop import Disturbances

#: the settle criterion (a free coordinate's: :func:`position_tolerances`,
#: :func:`velocity_tolerances`)
ANGLE_TOL = 0.05
VELOCITY_TOL = 0.1
#: a balance controller alone (no swing-up) starts outside its balance region when an angle
#: is farther than this from the balance equilibrium (rad): the rod below the horizontal
BALANCE_REGION = math.pi / 2


class Controller(Protocol):
    """A controller as the loops run it: the generated C one
    (:meth:`~modelgen.codegen.build.CModel.controller`) or its Python reference
    (:class:`~modelgen.control.reference.PyController`)."""

    def step(self, x: np.ndarray, t: float) -> tuple[np.ndarray, int]:
        """``(u, mode)`` at the state ``x`` and time ``t``."""
        ...


@dataclass(frozen=True)
class Run:
    t: np.ndarray  # controller ticks, (N,)
    x: np.ndarray  # state at each tick, (N, NX)
    u: np.ndarray  # input applied from each tick, (N, NU)
    mode: np.ndarray  # mode at each tick, (N,)
    diverged: bool = False  # the plant state became non-finite (the run stops there)
    t_diverged: float | None = None  # when it did
    xhat: np.ndarray | None = None  # the estimate at each tick, (N, NX) (estimator runs only)


def initial_state(
    built: Built, overrides: dict[str, float] | None = None, equilibrium: str = "down"
) -> np.ndarray:
    """A state vector: an equilibrium with some entries overridden by state name.

    Parameters
    ----------
    built : Built
        The model.
    overrides : dict of str to float, optional
        State name -> value (m, rad, m/s, rad/s as the state is).
    equilibrium : str
        The equilibrium to start from; the model's first one when it has none of that name.

    Returns
    -------
    numpy.ndarray
        The state, NX entries in state order.
    """
    an = built.analysis
    x = np.array(an.equilibria.get(equilibrium, next(iter(an.equilibria.values()))), dtype=float)
    for k, v in (overrides or {}).items():
        x[built.derived.state_index(k)] = v
    return x


def simulate(
    built: Built,
    x0: npt.ArrayLike,
    duration: float,
    *,
    plant: str = "c",
    substeps: int = 10,
    open_loop: bool = False,
    controller: Controller | None = None,
    estimator: bool = False,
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
    estimator : bool
        Run the generated estimator in the loop (``plant="c"``, the generated controller only):
        the controller gets the estimate formed from the model's outputs, its coordinates read
        as the firmware's encoders read them (:func:`~modelgen.control.estimator.counts_per_unit`),
        as the robustness sweep's estimator configuration does; the run's ``xhat`` is the
        estimate per tick.

    Returns
    -------
    Run
        One row per controller tick; when the plant state turns non-finite the run stops after
        the tick whose integration failed, with ``diverged`` set and ``t_diverged`` the time.
    """
    if plant not in ("c", "python"):
        raise ValueError(f"plant must be 'c' or 'python', not {plant!r}")
    if estimator and (plant != "c" or controller is not None):
        raise ValueError("the estimator runs in the C loop with the generated controller only")
    if plant == "c" and controller is None:
        from .closedloop import closed_loop

        loop = closed_loop(built, substeps=substeps)
        r = loop.run(x0, duration, _estimated(built) if estimator else None, open_loop=open_loop)
        return Run(r.t, r.x, r.u, r.mode, r.diverged, r.t_diverged, r.xhat)
    cm = build_c(built)
    ctl = controller or cm.controller()
    stepper = cm.rk4_step if plant == "c" else built.numeric.rk4_step
    return python_loop(built, x0, duration, stepper, ctl, substeps=substeps, open_loop=open_loop)


def _estimated(built: Built) -> Disturbances:
    """The loop's disturbances of an estimator run: none but the estimator on the encoders."""
    from ..control.estimator import counts_per_unit

    cpu = tuple(map(float, counts_per_unit(built.spec, built.derived)))
    return Disturbances(estimator=True, counts_per_unit=cpu)


def python_loop(
    built: Built,
    x0: npt.ArrayLike,
    duration: float,
    stepper: Callable[[np.ndarray, np.ndarray, float], np.ndarray],
    controller: Controller,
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
            u, mode = np.zeros(nu), int(Mode.COAST)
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


def outside_balance(built: Built, x0: npt.ArrayLike) -> dict[str, float]:
    """The angles of ``x0`` farther than :data:`BALANCE_REGION` from the balance equilibrium
    (wrapped), by name, with that distance; empty for a model with a swing-up (which brings
    the state there) or without a balance design."""
    from ..control.laws import periodic_coordinates

    if built.design is None or built.spec.control.swingup is not None:
        return {}
    err = balance_error(built, np.asarray(x0, dtype=float))
    angles = {str(s) for s in periodic_coordinates(built.derived)}
    names = [str(s) for s in built.derived.states]
    return {
        n: float(abs(err[i]))
        for i, n in enumerate(names)
        if n in angles and abs(err[i]) > BALANCE_REGION
    }


def settle_time(
    built: Built,
    run: Run,
    *,
    tolerances: Tolerances | None = None,
    hold: float = HOLD_TIME,
) -> float | None:
    """First time from which the state stays settled at the balance equilibrium for ``hold`` s.

    Settled: every coordinate within its tolerance of the balance equilibrium (periodic ones
    wrapped) and every velocity below its tolerance (:func:`position_tolerances` and
    :func:`velocity_tolerances`: 0.05 and 0.1, a free coordinate judged by its speed alone), in
    BALANCE mode. ``tolerances`` are :func:`settle_tolerances` of ``built`` (computed when not
    given).
    """
    tol = tolerances or settle_tolerances(built)
    err = balance_error(built, run.x)
    ok = run.mode == Mode.BALANCE
    for i, v in tol.position.items():
        ok &= np.abs(err[:, i]) <= v
    for i, v in tol.velocity.items():
        ok &= np.abs(run.x[:, i]) < v
    dt = run.t[1] - run.t[0] if len(run.t) > 1 else 1.0
    need = int(round(hold / dt))
    bad = np.flatnonzero(~ok)
    start = 0 if bad.size == 0 else bad[-1] + 1
    if len(ok) - start >= need and start < len(ok):
        return float(run.t[start])
    return None


@dataclass(frozen=True)
class Tolerances:
    """The settle test's tolerances by state index: ``position`` per coordinate (of the error
    from the balance equilibrium), ``velocity`` per velocity (of the speed)."""

    position: dict[int, float]
    velocity: dict[int, float]


def settle_tolerances(built: Built) -> Tolerances:
    """The tolerances of the settle test of ``simulate``, ``firmware`` and ``robustness``
    alike: :func:`position_tolerances` and :func:`velocity_tolerances`."""
    return Tolerances(position_tolerances(built), velocity_tolerances(built))


def free_coordinates(built: Built) -> list[int]:
    """State indices of the free coordinates (:func:`modelgen.control.laws.free_coordinates`):
    no restoring force, so they may settle anywhere and only their speed is judged."""
    from ..control.laws import free_coordinates as free

    dm = built.derived
    found = free(dm, built.spec.control.free)
    return [dm.state_index(q) for q in dm.q if q in found]


def position_tolerances(built: Built) -> dict[int, float]:
    """Per coordinate (by state index), how far from the balance equilibrium it counts as
    settled: ``ANGLE_TOL`` (rad or m), infinite for a free coordinate (any position)."""
    dm, free = built.derived, set(free_coordinates(built))
    return {dm.state_index(q): math.inf if dm.state_index(q) in free else ANGLE_TOL for q in dm.q}


def velocity_tolerances(built: Built) -> dict[int, float]:
    """Per velocity (by state index), the speed below which it counts as settled.

    ``VELOCITY_TOL`` (0.1 rad/s or m/s), but for a free coordinate ``VELOCITY_TOL`` times
    ``max(1, M_hh / M_ff)``: ``M_ff`` its own diagonal inertia and ``M_hh`` the largest of the
    other (held) coordinates', in M(q) at the balance equilibrium. A free coordinate lighter than
    what it balances carries at that speed no more momentum than a held coordinate at 0.1 (a
    reaction wheel 28 times lighter than its rod may spin at 2.8 rad/s); one heavier (a Furuta
    arm) keeps 0.1.
    """
    dm = built.derived
    indices = set(free_coordinates(built))
    free = [q for q in dm.q if dm.state_index(q) in indices]
    out = {dm.state_index(v): VELOCITY_TOL for v in dm.qd}
    if not free:
        return out
    M = balance_inertias(built)
    held = [M[j] for j, q in enumerate(dm.q) if q not in free]
    for j, (q, v) in enumerate(zip(dm.q, dm.qd, strict=True)):
        if q in free:
            out[dm.state_index(v)] = VELOCITY_TOL * max(1.0, float(max(held, default=0.0) / M[j]))
    return out


def balance_inertias(built: Built) -> np.ndarray:
    """The diagonal of M(q) at the balance equilibrium (at the first equilibrium without a
    balance design): each coordinate's own inertia (kg m^2 or kg) where the model balances."""
    x_eq = built.design.x_eq if built.design is not None else initial_state(built)
    return np.diag(
        np.asarray(built.numeric.mass_matrix(np.asarray(x_eq, dtype=float)), dtype=float)
    )


def off_travel(built: Built, x: np.ndarray) -> list[str]:
    """The coordinates that leave their declared ``travel`` (``ModelSpec.travel``) in some row
    of the states ``x``; none without a declared travel."""
    dm = built.derived
    x = np.atleast_2d(np.asarray(x, dtype=float))
    out = []
    for q, (lo, hi) in built.spec.travel.items():
        col = x[:, dm.state_index(q)]
        if np.any(col < lo) or np.any(col > hi):
            out.append(q)
    return out
