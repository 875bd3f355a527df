"""Discrete time-varying LQR along a sampled trajectory (docs/trajopt.md).

Each step is linearised with the model's exact Jacobians (``NumericModel.jacobian``: the
derived symbolic derivatives, evaluated numerically) at the step's reference (x_k, u_k) and
discretised with a zero-order hold (the matrix exponential of [[A, B], [0, 0]] dt); the gains
come from the backward Riccati recursion from the final cost S_N.

The exponentials are taken by :func:`expm_batch` (numpy's stacked products) rather than
``scipy.linalg.expm``, whose stacked form runs OpenBLAS's threads on every small matrix: 100 times
slower on a loaded two-core machine.
"""

from __future__ import annotations

import math

import numpy as np

from ..dynamics.numeric import NumericModel

#: :func:`expm_batch` scales each matrix to a 1-norm of at most this, and sums the Taylor
#: series to this degree (remainder below 1 / 19! = 8e-18 of the scaled norm)
EXPM_NORM, EXPM_DEGREE = 1.0, 18


def expm_batch(M: np.ndarray) -> np.ndarray:
    """exp of each matrix of the stack ``M`` (steps, n, n): scaling and squaring of a Taylor
    series (:data:`EXPM_NORM`, :data:`EXPM_DEGREE`), the same scaling for the whole stack."""
    norm = float(np.max(np.abs(M).sum(axis=-2))) if M.size else 0.0
    squarings = max(0, math.ceil(math.log2(norm / EXPM_NORM))) if norm > EXPM_NORM else 0
    A = M / 2.0**squarings
    term = np.broadcast_to(np.eye(M.shape[-1]), M.shape).copy()
    out = term.copy()
    for k in range(1, EXPM_DEGREE + 1):
        term = term @ A / k
        out += term
    for _ in range(squarings):
        out = out @ out
    return out


def discretise(
    num: NumericModel, x: np.ndarray, u: np.ndarray, dt: float
) -> tuple[np.ndarray, np.ndarray]:
    """(Ad, Bd): zero-order-hold discretisation of the linearisation at (x, u)."""
    Ad, Bd = discretise_along(num, np.asarray(x, float)[None], np.asarray(u, float)[None], dt)
    return Ad[0], Bd[0]


def discretise_along(
    num: NumericModel, xs: np.ndarray, us: np.ndarray, dt: float
) -> tuple[np.ndarray, np.ndarray]:
    """(Ad, Bd) stacked (steps, NX, NX) and (steps, NX, NU): the zero-order-hold
    discretisation of the linearisation at each (x_k, u_k), by one batched matrix
    exponential of [[A, B], [0, 0]] dt."""
    steps, nx, nu = len(xs), num.nx, num.nu
    blk = np.zeros((steps, nx + nu, nx + nu))
    for k in range(steps):
        A, B = num.jacobian(xs[k], us[k])
        blk[k, :nx, :nx] = A
        blk[k, :nx, nx:] = B
    e = expm_batch(blk * dt)
    return e[:, :nx, :nx], e[:, :nx, nx:]


def tvlqr_gains(
    num: NumericModel,
    xs: np.ndarray,
    us: np.ndarray,
    dt: float,
    Q: np.ndarray,
    R: np.ndarray,
    S_N: np.ndarray,
) -> np.ndarray:
    """Gains K_k (steps, NU, NX) of u_k = us_k - K_k (x_k - xs_k), minimising
    sum dx' Q dx + du' R du + dx_N' S_N dx_N along the reference ``xs`` (steps, NX), ``us``
    (steps, NU)."""
    steps = len(us)
    nx, nu = xs.shape[1], us.shape[1]
    K = np.zeros((steps, nu, nx))
    S = np.asarray(S_N, float)
    Ads, Bds = discretise_along(num, xs, us, dt)
    for k in range(steps - 1, -1, -1):
        Ad, Bd = Ads[k], Bds[k]
        BtS = Bd.T @ S
        K[k] = np.linalg.solve(R + BtS @ Bd, BtS @ Ad)
        S = Q + Ad.T @ S @ (Ad - Bd @ K[k])
        S = (S + S.T) / 2
    return K
