"""The Python reference model: the derived equations evaluated with numpy.

Built with ``sympy.lambdify`` straight from the symbolic expressions, a path independent of the
C printer, so that the generated C can be checked against it. Forward dynamics solve
``M qdd = B u - h`` with ``numpy.linalg.solve``; Jacobians use the residual derivatives of
:class:`~modelgen.dynamics.mechanics.DerivedModel`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, overload

import numpy as np
import numpy.typing as npt
import sympy as sp

from .mechanics import DerivedModel


@overload
def wrap_angle(a: float) -> float: ...
@overload
def wrap_angle(a: np.ndarray) -> np.ndarray: ...
def wrap_angle(a: npt.ArrayLike) -> np.ndarray | float:
    """Angle to (-pi, pi] (numpy-aware): a float for a number, else an array."""
    r = np.mod(np.asarray(a, dtype=float) + math.pi, 2 * math.pi) - math.pi
    r = np.where(r == -math.pi, math.pi, r)
    return r if np.ndim(r) else float(r)


def unit_step(a: npt.ArrayLike) -> np.ndarray | float:
    """0 for a < 0, else 1."""
    r = np.where(np.asarray(a) < 0, 0.0, 1.0)
    return r if np.ndim(r) else float(r)


NUMPY_FUNCS = {"wrap": wrap_angle, "step": unit_step}


def lambdify(args: object, expr: object) -> Callable[..., Any]:
    """``sympy.lambdify`` with the model language's extra functions, numpy backend.

    The function does not depend on what the model calls things: every symbol of ``args`` is
    replaced by a fresh Dummy first. sympy writes the expression's symbols into the generated
    function by name and puts them into its namespace, so a state called ``e`` would otherwise
    read as Euler's number and one called ``array`` or ``sin`` hide numpy's function.
    """
    safe = {s: sp.Dummy("a", real=True) for s in _symbols(args)}
    return sp.lambdify(
        _renamed(args, safe), _renamed(expr, safe), modules=[NUMPY_FUNCS, "numpy"], cse=True
    )


def _symbols(args: object) -> list[sp.Symbol]:
    """The symbols of a (nested) argument list, in order."""
    if isinstance(args, list | tuple):
        return [s for a in args for s in _symbols(a)]
    return [args]


def _renamed(obj: object, safe: dict[sp.Symbol, sp.Dummy]) -> object:
    """``obj`` (an expression, a matrix, or nested lists of them) with ``safe`` substituted."""
    if isinstance(obj, list | tuple):
        return type(obj)(_renamed(o, safe) for o in obj)
    if isinstance(obj, sp.Basic | sp.MatrixBase):
        return obj.xreplace(safe)
    return obj


class NumericModel:
    """Numeric functions of one derived model, parameters folded in.

    All state arguments are full state vectors in state order; ``u`` the input vector.
    """

    def __init__(self, dm: DerivedModel) -> None:
        self.dm = dm
        x, u, qdd = list(dm.states), list(dm.u), list(dm.qdd)
        num = dm.numeric
        self._M = lambdify([x], num(dm.M))
        self._h = lambdify([x], num(dm.h))
        self._B = lambdify([x], num(dm.B))
        self._zdot = lambdify([x, u], num(dm.zdot))
        self._rjx = lambdify([x, u, qdd], num(dm.residual_jac_x))
        self._zjx = lambdify([x, u], num(dm.zdot_jac_x))
        self._zju = lambdify([x, u], num(dm.zdot_jac_u))
        self._energy = lambdify([x], num(dm.energy))
        self._outputs = lambdify([x, u], num(dm.outputs))
        self.iq = np.array([dm.state_index(s) for s in dm.q], dtype=int)
        self.iqd = np.array([dm.state_index(s) for s in dm.qd], dtype=int)
        self.iz = np.array([dm.state_index(s) for s in dm.z], dtype=int)
        self.nx, self.nq, self.nu = dm.nx, dm.nq, dm.nu

    # -- pieces ------------------------------------------------------------------------------
    def mass_matrix(self, x: npt.ArrayLike) -> np.ndarray:
        return np.asarray(self._M(np.asarray(x, float)), dtype=float).reshape(self.nq, self.nq)

    def bias(self, x: npt.ArrayLike) -> np.ndarray:
        return np.asarray(self._h(np.asarray(x, float)), dtype=float).reshape(self.nq)

    def input_matrix(self, x: npt.ArrayLike) -> np.ndarray:
        return np.asarray(self._B(np.asarray(x, float)), dtype=float).reshape(self.nq, self.nu)

    def energy(self, x: npt.ArrayLike) -> float:
        return float(self._energy(np.asarray(x, float)))

    def outputs(self, x: npt.ArrayLike, u: npt.ArrayLike | None = None) -> np.ndarray:
        u = np.zeros(self.nu) if u is None else np.asarray(u, float)
        return np.asarray(self._outputs(np.asarray(x, float), u), dtype=float).reshape(-1)

    def accelerations(self, x: npt.ArrayLike, u: npt.ArrayLike) -> np.ndarray:
        x, u = np.asarray(x, float), np.asarray(u, float)
        rhs = self.input_matrix(x) @ u - self.bias(x)
        return np.linalg.solve(self.mass_matrix(x), rhs)

    # -- the state-space model ---------------------------------------------------------------
    def dynamics(self, x: npt.ArrayLike, u: npt.ArrayLike) -> np.ndarray:
        """x_dot = f(x, u)."""
        x, u = np.asarray(x, float), np.asarray(u, float)
        xdot = np.empty(self.nx)
        xdot[self.iq] = x[self.iqd]
        xdot[self.iqd] = self.accelerations(x, u)
        if len(self.iz):
            xdot[self.iz] = np.asarray(self._zdot(x, u), dtype=float).reshape(-1)
        return xdot

    def jacobian(self, x: npt.ArrayLike, u: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """(d x_dot/dx, d x_dot/du) at (x, u), exact (symbolic derivatives, numeric solve)."""
        x, u = np.asarray(x, float), np.asarray(u, float)
        Mx = self.mass_matrix(x)
        qdd = np.linalg.solve(Mx, self.input_matrix(x) @ u - self.bias(x))
        A = np.zeros((self.nx, self.nx))
        Bm = np.zeros((self.nx, self.nu))
        A[self.iq, self.iqd] = 1.0
        rjx = np.asarray(self._rjx(x, u, qdd), dtype=float).reshape(self.nq, self.nx)
        A[self.iqd, :] = np.linalg.solve(Mx, rjx)
        Bm[self.iqd, :] = np.linalg.solve(Mx, self.input_matrix(x))
        if len(self.iz):
            A[self.iz, :] = np.asarray(self._zjx(x, u), dtype=float).reshape(len(self.iz), -1)
            Bm[self.iz, :] = np.asarray(self._zju(x, u), dtype=float).reshape(len(self.iz), -1)
        return A, Bm

    def rk4_step(self, x: npt.ArrayLike, u: npt.ArrayLike, dt: float) -> np.ndarray:
        """One classical Runge-Kutta step with u held."""
        x = np.asarray(x, float)
        k1 = self.dynamics(x, u)
        k2 = self.dynamics(x + 0.5 * dt * k1, u)
        k3 = self.dynamics(x + 0.5 * dt * k2, u)
        k4 = self.dynamics(x + dt * k3, u)
        return x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
