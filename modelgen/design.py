"""Analysis -> Design: the balance gain (LQR, discrete LQR, pole placement) with python-control."""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from .analysis import Analysis
from .spec import ModelSpec


@dataclass(frozen=True)
class Gain:
    method: str
    K: np.ndarray                  # NU x NX, u = -K (x - x_eq)
    closed_loop_eigenvalues: np.ndarray
    Q: np.ndarray | None = None
    R: np.ndarray | None = None
    S: np.ndarray | None = None    # Riccati solution: cost-to-go x' S x
    poles: np.ndarray | None = None


@dataclass(frozen=True)
class Design:
    equilibrium: str
    x_eq: np.ndarray
    u_eq: np.ndarray
    balance: Gain
    pole_placement: Gain | None  # reported when poles are given (Ackermann for one input)


def _check_weights(spec: ModelSpec, Q: np.ndarray, R: np.ndarray) -> None:
    src = spec.source
    if not np.allclose(Q, Q.T) or np.min(np.linalg.eigvalsh((Q + Q.T) / 2)) < -1e-12:
        raise src.error("control.balance.Q", "Q must be symmetric positive semidefinite")
    if not np.allclose(R, R.T) or np.min(np.linalg.eigvalsh((R + R.T) / 2)) <= 0:
        raise src.error("control.balance.R", "R must be symmetric positive definite")


def _check_stabilisable(spec: ModelSpec, A, B, discrete: bool) -> None:
    """PBH test on every mode that is not asymptotically stable."""
    n = A.shape[0]
    for lam in np.linalg.eigvals(A):
        unstable = abs(lam) >= 1 - 1e-12 if discrete else lam.real >= -1e-12
        if unstable:
            pbh = np.hstack([A - lam * np.eye(n), B])
            if np.linalg.matrix_rank(pbh, tol=1e-9 * max(1.0, np.abs(pbh).max())) < n:
                raise spec.source.error(
                    "control.balance",
                    f"not stabilisable: the mode {lam:.6g} cannot be moved by the inputs")


def design(spec: ModelSpec, an: Analysis) -> Design | None:
    """The balance design the model file asks for (None without ``control.balance``)."""
    bal = spec.control.balance
    if bal is None:
        return None
    lin = an.linearizations[bal.equilibrium]
    src = spec.source
    use_discrete = bal.method == "dlqr" or (
        bal.method in ("place", "acker") and an.discrete is not None)
    A, B = (an.discrete.Ad, an.discrete.Bd) if use_discrete and an.discrete else (lin.A, lin.B)
    Q = np.array(bal.Q, dtype=float) if bal.Q is not None else None
    R = np.array(bal.R, dtype=float) if bal.R is not None else None
    if Q is not None and R is not None:
        _check_weights(spec, Q, R)
    if bal.method in ("lqr", "dlqr"):
        _check_stabilisable(spec, A, B, discrete=use_discrete)
        try:
            solve = control.dlqr if use_discrete else control.lqr
            K, S, E = solve(A, B, Q, R)
        except (ValueError, np.linalg.LinAlgError, control.ControlArgument) as exc:
            raise src.error("control.balance", f"{bal.method} failed: {exc}") from None
        gain = Gain(bal.method, np.asarray(K), np.asarray(E), Q, R, np.asarray(S))
    else:
        gain = _place(spec, bal.method, A, B, np.array(bal.poles))
    pp = None
    if bal.poles is not None and bal.method in ("lqr", "dlqr"):
        Ap, Bp = (an.discrete.Ad, an.discrete.Bd) if an.discrete else (lin.A, lin.B)
        pp = _place(spec, "acker" if B.shape[1] == 1 else "place", Ap, Bp, np.array(bal.poles))
    return Design(bal.equilibrium, lin.x, lin.u, gain, pp)


def _place(spec: ModelSpec, method: str, A, B, poles) -> Gain:
    key = "control.balance.poles"
    if not np.allclose(np.sort_complex(poles), np.sort_complex(np.conj(poles))):
        raise spec.source.error(key, "complex poles must come with their conjugates")
    if np.linalg.matrix_rank(control.ctrb(A, B)) < A.shape[0]:
        raise spec.source.error(key, "pole placement needs a controllable pair")
    try:
        if method == "acker":
            if B.shape[1] != 1:
                raise spec.source.error("control.balance.method", "acker needs one input")
            K = control.acker(A, B, poles)
        else:
            K = control.place(A, B, poles)
    except ValueError as exc:
        raise spec.source.error(key, f"{method} failed: {exc}") from None
    K = np.atleast_2d(np.asarray(K, dtype=float))
    return Gain(method, K, np.linalg.eigvals(A - B @ K), poles=poles)
