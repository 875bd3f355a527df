"""The Python reference of the generated controller: same laws, same state machine.

Evaluates :class:`~modelgen.control.laws.ControlLaws` with numpy (lambdify), independently of the C
printer, so that the generated ``<name>_controller_step`` can be checked step for step. The
order of the checks and of the integrator update is the C template's, step for step.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from enum import IntEnum
from typing import Any

import numpy as np
import numpy.typing as npt
import sympy as sp

from ..dynamics.mechanics import DerivedModel
from ..dynamics.numeric import lambdify, wrap_angle
from .laws import GUARDED_BLOCKS, TIME_SYMBOL, ControlLaws


class Mode(IntEnum):
    """The controller modes: the return value of ``<name>_controller_step``.

    The one definition in Python; the values are the generated header's ``<NAME>_MODE_*``
    macros (templates/model.h.j2), which :func:`modelgen.codegen.build.build_c` checks.
    """

    SWINGUP = 0
    COAST = 1
    BALANCE = 2
    FAULT = 3


#: display name of each mode (``Mode -> "swingup"``, ...)
MODE_NAMES = {m: m.name.lower() for m in Mode}


class PyController:
    """``step(x, t) -> (u, mode)``, mirroring ``<name>_controller_step``.

    Safety, as in the C: a state that is not finite or outside ``[laws.x_min, laws.x_max]``, a
    guarded quantity near zero (a denominator of a law, the PFL's beta) or a non-finite law
    output gives FAULT, and the output is then 0 saturated to the limits.
    """

    def __init__(self, dm: DerivedModel, laws: ControlLaws) -> None:
        self.laws = laws
        args = [list(dm.states), TIME_SYMBOL]
        num = laws.numeric  # the named constants' values in (as the C's static consts)

        def fn(e: sp.Basic | None) -> Callable[..., Any] | None:
            return None if e is None else lambdify(args, num(e))

        def vec(es: Sequence[sp.Basic] | None) -> Callable[..., Any] | None:
            return lambdify(args, [num(e) for e in es]) if es else None

        self._balance_when = fn(laws.balance_when)
        self._coast_when = fn(laws.coast_when)
        self._swingup = vec(laws.swingup)
        self._reference = vec(laws.reference)
        self._u_reference = vec(laws.u_reference)
        self._periodic = np.array(laws.periodic, dtype=bool)
        self._guards = {
            name: [(lambdify(args, num(g.expr)), g.eps, g.positive) for g in laws.guards[name]]
            for name in GUARDED_BLOCKS
            if name in laws.guards
        }
        self._Ki = laws.Ki
        self.reset()

    def reset(self) -> None:
        """As ``<name>_controller_init``: integrators zero, last mode swing-up; the trajectory
        law at rest, tick 0."""
        self.z = np.zeros(len(self.laws.integrated))
        self.last_mode = Mode.SWINGUP
        self.tracking = False  # the trajectory law's phase: tracking, else coming to rest
        self.tick = 0

    def track(self, x: np.ndarray) -> np.ndarray:
        """One step of the trajectory law (``<name>_trajectory_step``), in mode SWINGUP: u
        along the planned swing-up (``tracking``), or coming to rest at its start."""
        law = self.laws.trajectory
        assert law is not None
        if self.last_mode == Mode.BALANCE:  # fell out of balance: back to the plan
            if not self.tracking or self.tick > law.end_tick:
                self.tick = law.end_tick  # its end, held for a catch
            self.tracking = True
        if not self.tracking and law.at_rest(x):
            self.tracking, self.tick = True, 0
        if self.tracking:
            u = law.track(self.tick, x)
            if u is not None:
                self.tick += 1
                return u
        self.tracking = False
        return law.come_to_rest(x)

    def _guards_ok(self, name: str, x: np.ndarray, t: float) -> bool:
        for f, eps, positive in self._guards.get(name, ()):
            v = float(f(x, t))
            if not (v >= eps if positive else abs(v) >= eps):  # NaN fails both
                return False
        return True

    def state_ok(self, x: np.ndarray) -> bool:
        """Every state finite and within its bound."""
        return self.laws.state_within(x)

    def mode(self, x: np.ndarray, t: float) -> Mode:
        if not self.state_ok(x):
            return Mode.FAULT
        if self._balance_when is None:
            return Mode.BALANCE
        if not self._guards_ok("balance_when", x, t):
            return Mode.FAULT
        if bool(self._balance_when(x, t)):
            return Mode.BALANCE
        if self._coast_when is not None:
            if not self._guards_ok("coast_when", x, t):
                return Mode.FAULT
            if bool(self._coast_when(x, t)):
                return Mode.COAST
        swings = self._swingup is not None or self.laws.trajectory is not None
        return Mode.SWINGUP if swings else Mode.COAST

    def balance(self, x: np.ndarray, t: float) -> np.ndarray | None:
        """u = u_eq - K dx (- Ki z with the summed PIDs); None where the reference is singular.

        The integrators: ``z' = z + dt e`` and the output from ``z'``; ``z'`` is kept only when
        that output is finite and within the limits (anti-windup by conditional integration),
        else the output is made from the old ``z``.
        """
        if not self._guards_ok("reference", x, t):
            return None
        ref = (
            self.laws.x_eq
            if self._reference is None
            else np.asarray(self._reference(x, t), dtype=float)
        )
        dx = x - ref
        dx[self._periodic] = wrap_angle(dx[self._periodic])
        u_ref = (
            self.laws.u_eq
            if self._u_reference is None
            else np.asarray(self._u_reference(x, t), dtype=float)
        )
        u = u_ref - self.laws.K @ dx
        if self._Ki is None:
            return u
        zt = self.z + self.laws.dt * dx[list(self.laws.integrated)]
        ut = u - self._Ki @ zt
        if (
            np.all(np.isfinite(ut))
            and np.all(ut >= self.laws.u_min)
            and np.all(ut <= self.laws.u_max)
        ):
            self.z = zt
            return ut
        return u - self._Ki @ self.z

    def step(self, x: npt.ArrayLike, t: float) -> tuple[np.ndarray, int]:
        x = np.asarray(x, dtype=float)
        nu = len(self.laws.u_min)
        with np.errstate(all="ignore"):
            mode = self.mode(x, t)
            u = None
            if mode == Mode.BALANCE:
                if self.last_mode != Mode.BALANCE:
                    self.z = np.zeros_like(self.z)
                law = self.laws.trajectory
                if law is not None and self.tick <= law.end_tick:  # the plan's clock runs on
                    self.tick += 1
                u = self.balance(x, t)
            elif mode == Mode.SWINGUP and self.laws.trajectory is not None:
                u = self.track(x)
            elif mode == Mode.SWINGUP and self._swingup and self._guards_ok("swingup", x, t):
                u = np.asarray(self._swingup(x, t), dtype=float).reshape(-1)
            driven = mode in (Mode.BALANCE, Mode.SWINGUP) or u is not None
            if driven and (u is None or not np.all(np.isfinite(u))):
                mode = Mode.FAULT
            if mode == Mode.FAULT or u is None:
                u = np.zeros(nu)
        assert u is not None  # every mode without an output became FAULT, which outputs zeros
        self.last_mode = mode
        return np.clip(u, self.laws.u_min, self.laws.u_max), mode
