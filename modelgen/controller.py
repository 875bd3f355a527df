"""The Python reference of the generated controller: same laws, same state machine.

Evaluates :class:`~modelgen.laws.ControlLaws` with numpy (lambdify), independently of the C
printer, so that the generated ``<name>_controller_step`` can be checked step for step.
"""

from __future__ import annotations

import numpy as np

from .laws import TIME_SYMBOL, ControlLaws
from .mechanics import DerivedModel
from .numeric import lambdify, wrap_angle

MODE_SWINGUP, MODE_COAST, MODE_BALANCE, MODE_FAULT = 0, 1, 2, 3
MODE_NAMES = {MODE_SWINGUP: "swingup", MODE_COAST: "coast", MODE_BALANCE: "balance",
              MODE_FAULT: "fault"}


class PyController:
    """``step(x, t) -> (u, mode)``, mirroring ``<name>_controller_step``."""

    def __init__(self, dm: DerivedModel, laws: ControlLaws) -> None:
        self.laws = laws
        args = [list(dm.states), TIME_SYMBOL]
        self._balance_when = lambdify(args, laws.balance_when) if laws.balance_when is not None \
            else None
        self._coast_when = lambdify(args, laws.coast_when) if laws.coast_when is not None \
            else None
        self._swingup = lambdify(args, list(laws.swingup)) if laws.swingup is not None else None
        self._reference = lambdify(args, list(laws.reference)) if laws.reference else None
        self._periodic = np.array(laws.periodic, dtype=bool)

    def reset(self) -> None:
        """Nothing to reset yet; kept for symmetry with ``<name>_controller_init``."""

    def mode(self, x: np.ndarray, t: float) -> int:
        if not np.all(np.isfinite(x)):
            return MODE_FAULT
        if self._balance_when is None or bool(self._balance_when(x, t)):
            return MODE_BALANCE
        if self._coast_when is not None and bool(self._coast_when(x, t)):
            return MODE_COAST
        return MODE_SWINGUP if self._swingup is not None else MODE_COAST

    def balance(self, x: np.ndarray, t: float) -> np.ndarray:
        ref = self.laws.x_eq if self._reference is None else \
            np.asarray(self._reference(x, t), dtype=float)
        dx = x - ref
        dx[self._periodic] = wrap_angle(dx[self._periodic])
        return self.laws.u_eq - self.laws.K @ dx

    def step(self, x, t: float) -> tuple[np.ndarray, int]:
        x = np.asarray(x, dtype=float)
        mode = self.mode(x, t)
        if mode == MODE_BALANCE:
            u = self.balance(x, t)
        elif mode == MODE_SWINGUP:
            u = np.asarray(self._swingup(x, t), dtype=float).reshape(-1)
        else:
            u = np.zeros(len(self.laws.u_min))
        return np.clip(u, self.laws.u_min, self.laws.u_max), mode
