"""Analysis -> Design: the balance gain (LQR, discrete LQR, pole placement) with python-control,
made robust over a set of plants when the model asks (:mod:`modelgen.control.robust`)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import control
import numpy as np
import scipy.linalg

from ..dynamics.analysis import Analysis, Linearization
from ..dynamics.numeric import NumericModel
from ..model.spec import ModelSpec
from .robust import RobustResult, closed_loop, pid_controller, robust_design


@dataclass(frozen=True)
class Gain:
    method: str
    K: np.ndarray  # NU x NX, u = -K (x - x_eq)
    closed_loop_eigenvalues: np.ndarray
    Q: np.ndarray | None = None
    R: np.ndarray | None = None
    S: np.ndarray | None = None  # Riccati solution: cost-to-go x' S x
    poles: np.ndarray | None = None
    #: method pid: NU x NI integral gain on the integrated state errors, u = ... - Ki z
    Ki: np.ndarray | None = None
    #: method pid: state index of each integrated coordinate (the order of ``Ki``'s columns)
    integrated: tuple[int, ...] = ()
    #: method pid: coordinate -> {kp, ki, kd} as the model file gives them
    pid: dict | None = None
    #: with ``control.balance.robust``: the min-max design over its plants (K is its gain)
    robust: RobustResult | None = None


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


def _check_stabilisable(spec: ModelSpec, A: np.ndarray, B: np.ndarray, discrete: bool) -> None:
    """PBH test on every mode that is not asymptotically stable."""
    n = A.shape[0]
    for lam in np.linalg.eigvals(A):
        unstable = abs(lam) >= 1 - 1e-12 if discrete else lam.real >= -1e-12
        if unstable:
            pbh = np.hstack([A - lam * np.eye(n), B])
            if np.linalg.matrix_rank(pbh, tol=1e-9 * max(1.0, np.abs(pbh).max())) < n:
                idle = [name for j, name in enumerate(spec.inputs) if not np.any(B[:, j])]
                why = (
                    f"input{'s' if len(idle) > 1 else ''} {', '.join(idle)} "
                    f"appear{'' if len(idle) > 1 else 's'} in no force (B is zero), so "
                    if idle
                    else ""
                )
                raise spec.source.error(
                    "control.balance",
                    f"not stabilisable: {why}the mode {lam:.6g} cannot be moved by the inputs",
                )


def _check_detectable(spec: ModelSpec, closed_loop: np.ndarray, discrete: bool) -> None:
    """An LQR closed loop must be asymptotically stable. It is not when (A, Q^1/2) is not
    detectable: a mode on the stability boundary (a free cart position, say) that Q does not
    weigh stays there, and the Riccati solution exists without stabilising it."""
    for lam in closed_loop:
        marginal = abs(lam) >= 1 - 1e-9 if discrete else lam.real >= -1e-9
        if marginal:
            lam = complex(lam)
            shown = f"{lam.real:.6g}" if abs(lam.imag) < 1e-12 else f"{lam:.6g}"
            raise spec.source.error(
                "control.balance.Q",
                f"the closed loop keeps the mode {shown} on the stability boundary: "
                "Q must weigh every marginally stable mode ((A, Q) detectable)",
            )


def design(spec: ModelSpec, an: Analysis, model: NumericModel | None = None) -> Design | None:
    """The balance design the model file asks for (None without ``control.balance``).

    ``model``, the numeric model behind ``an``, is needed by ``control.balance.robust`` only
    (its plants are linearised with other parameter values).
    """
    bal = spec.control.balance
    if bal is None:
        return None
    lin = an.linearizations[bal.equilibrium]
    src = spec.source
    use_discrete = bal.method == "dlqr" or (
        bal.method in ("place", "acker") and an.discrete is not None
    )
    A, B = (an.discrete.Ad, an.discrete.Bd) if use_discrete and an.discrete else (lin.A, lin.B)
    Q = np.array(bal.Q, dtype=float) if bal.Q is not None else None
    R = np.array(bal.R, dtype=float) if bal.R is not None else None
    if Q is not None and R is not None:
        _check_weights(spec, Q, R)
    if bal.method == "pid":
        return Design(bal.equilibrium, lin.x, lin.u, _pid(spec, an), None)
    if bal.method in ("lqr", "dlqr"):
        _check_stabilisable(spec, A, B, discrete=use_discrete)
        try:
            solve = control.dlqr if use_discrete else control.lqr
            K, S, E = solve(A, B, Q, R)
        except (ValueError, np.linalg.LinAlgError, control.ControlArgument) as exc:
            raise src.error("control.balance", f"{bal.method} failed: {exc}") from None
        _check_detectable(spec, np.asarray(E), discrete=use_discrete)
        gain = Gain(bal.method, np.asarray(K), np.asarray(E), Q, R, np.asarray(S))
    else:
        gain = _place(spec, bal.method, A, B, np.array(bal.poles))
        if Q is not None and R is not None:
            gain = replace(gain, Q=Q, R=R, S=_cost_to_go(spec, A, B, gain.K, Q, R, use_discrete))
    if bal.robust is not None:
        gain = _robust(spec, model, gain, lin, (A, B), use_discrete)
    pp = None
    if bal.poles is not None and bal.method in ("lqr", "dlqr"):
        Ap, Bp = (an.discrete.Ad, an.discrete.Bd) if an.discrete else (lin.A, lin.B)
        pp = _place(spec, "acker" if B.shape[1] == 1 else "place", Ap, Bp, np.array(bal.poles))
    return Design(bal.equilibrium, lin.x, lin.u, gain, pp)


def _robust(
    spec: ModelSpec,
    model: NumericModel | None,
    gain: Gain,
    lin: Linearization,
    plant: tuple[np.ndarray, np.ndarray],
    discrete: bool,
) -> Gain:
    """``gain`` with the robust gain of ``control.balance.robust`` in its place, designed about
    the balance equilibrium of ``lin``: the eigenvalues of the nominal ``plant`` (A, B) under
    it and, given Q and R, its cost-to-go under them (so that ``cost`` and the switch keep
    their meaning)."""
    if model is None:
        raise ValueError("control.balance.robust needs the numeric model of the analysis")
    res = robust_design(spec, model, lin.x, lin.u, gain.K)
    A, B = plant
    S = None
    if gain.Q is not None and gain.R is not None:
        key = "control.balance.robust"
        S = _cost_to_go(spec, A, B, res.K, gain.Q, gain.R, discrete, key, "nominal")
    eig = np.linalg.eigvals(A - B @ res.K)
    return replace(gain, K=res.K, closed_loop_eigenvalues=eig, S=S, robust=res)


def _cost_to_go(
    spec: ModelSpec,
    A: np.ndarray,
    B: np.ndarray,
    K: np.ndarray,
    Q: np.ndarray,
    R: np.ndarray,
    discrete: bool,
    key: str = "control.balance.poles",
    what: str = "placed",
) -> np.ndarray:
    """S of the cost-to-go x' S x of the gain ``K`` (u = -K x) under the weights Q, R: the sum
    (discrete) or integral of x'Qx + u'Ru along the closed loop, so that a placed (or robust)
    gain has a ``cost`` as an LQR has (for the LQR's own K this S is the Riccati solution).
    Refused at ``key`` when the (``what``) loop is not stable."""
    Acl = A - B @ K
    W = Q + K.T @ R @ K
    eig = np.linalg.eigvals(Acl)
    if (np.max(np.abs(eig)) >= 1.0) if discrete else (np.max(eig.real) >= 0.0):
        raise spec.source.error(key, f"the {what} loop is not stable: it has no finite cost-to-go")
    if discrete:
        S = scipy.linalg.solve_discrete_lyapunov(Acl.T, W)
    else:
        S = scipy.linalg.solve_continuous_lyapunov(Acl.T, -W)
    return (S + S.T) / 2  # positive semidefinite: the loop is stable and W is


def _place(spec: ModelSpec, method: str, A: np.ndarray, B: np.ndarray, poles: np.ndarray) -> Gain:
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


def pid_closed_loop(
    Ad: np.ndarray,
    Bd: np.ndarray,
    K: np.ndarray,
    Ki: np.ndarray,
    integrated: Sequence[int],
    dt: float,
) -> np.ndarray:
    """The discrete closed loop of the summed PIDs on the augmented state ``[dx; z]``.

    It is the controller exactly as generated: each tick ``z' = z + dt e`` first, then
    ``u = -K dx - Ki z'``, where ``e`` are the errors of the ``integrated`` states. So
    ``u = -(K + dt Ki C) dx - Ki z`` and ``z_next = z + dt C dx`` with ``C`` selecting them.
    """
    return closed_loop(Ad, Bd, pid_controller(K, Ki, integrated, dt))


def _pid(spec: ModelSpec, an: Analysis) -> Gain:
    """``method: pid``: one PID per listed coordinate on e = state - reference, summed.

    K holds the PD part (kp at the coordinate, kd at its velocity: the derivative is the
    measured velocity error), Ki the integral gains; the eigenvalues are those of the
    augmented discrete loop (:func:`pid_closed_loop`), which must not be unstable.
    """
    bal = spec.control.balance
    assert bal is not None  # called by design() only with a balance request
    states = list(spec.state_order)
    nx = len(states)
    K = np.zeros((1, nx))
    Ki = np.zeros((1, len(bal.pid)))
    integrated = []
    for r, (q, (kp, ki, kd)) in enumerate(bal.pid.items()):
        i = states.index(q)
        K[0, i] += kp
        K[0, states.index(q + "_dot")] += kd
        Ki[0, r] = ki
        integrated.append(i)
    d = an.discrete
    if d is None:
        raise ValueError("method pid needs a discretised model (control.sample_time, an input)")
    eig = np.linalg.eigvals(pid_closed_loop(d.Ad, d.Bd, K, Ki, integrated, d.dt))
    worst = eig[np.argmax(np.abs(eig))]
    if abs(worst) > 1 + 1e-9:
        raise spec.source.error(
            "control.balance.pid",
            f"these gains do not stabilise the linearised loop: "
            f"eigenvalue {worst:.6g} (|z| = {abs(worst):.6g} > 1) of the augmented system",
        )
    pid = {q: dict(zip(("kp", "ki", "kd"), g, strict=True)) for q, g in bal.pid.items()}
    return Gain("pid", K, eig, Ki=Ki, integrated=tuple(integrated), pid=pid)
