"""A balance gain for a set of plants (``control.balance.robust``), and the closed loops of a
gain over such a set.

A plant of the set is the model linearised at the balance equilibrium with some parameters
changed (a new :class:`~modelgen.dynamics.numeric.NumericModel` over the same derived equations)
and extra viscous friction on some coordinates, then discretised by zero-order hold at the
sample time. A measurement delay of ``d`` ticks closes the loop as ``u[k] = -K x[k-d]``: the
same recursion as the command held back ``d`` ticks, so the loop's state is the plant's and the
``d`` commands in flight (``NX + d NU`` states; the delayed-state form has the same nonzero
eigenvalues and ``d NX`` more zeros).

The robust gain is the static ``K`` that minimises the worst spectral radius over every plant
and delay of the set, found from the nominal design's gain: a smooth maximum (log-sum-exp of
every eigenvalue's decay rate ``log|z|/dt``, at shrinking temperatures) minimised by BFGS, then
the true maximum polished by Nelder-Mead, on an active subset of the loops that grows by the
worst of the others until no loop outside it is worse. Deterministic, with bounded work.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import minimize

from ..dynamics.analysis import zoh
from ..dynamics.numeric import NumericModel
from ..model.spec import ModelSpec, Robust

#: the smooth maximum's temperatures, relative to the rate scale of the problem
TEMPERATURES = (0.3, 0.1, 0.03, 0.01, 0.003, 0.001, 0.0003)
#: BFGS iterations per temperature, and Nelder-Mead evaluations of the final polish
BFGS_ITERATIONS = 60
POLISH_EVALUATIONS = 200
#: rounds of the active set, and the loops each round adds (the worst outside it)
ROUNDS = 6
ADDED_PER_ROUND = 6
#: the gain's entries move in units of their nominal magnitude, at least this share of the
#: largest entry of their row
SCALE_FLOOR = 0.01
#: the Nelder-Mead polish's first simplex: each entry moved by this many units
POLISH_STEP = 0.05
#: |z| below this counts as this (the log of a delay line's zero eigenvalues)
TINY = 1e-300


# -- plants ------------------------------------------------------------------------------------
def with_parameters(model: NumericModel, params: Mapping[str, float]) -> NumericModel:
    """The model's equations with ``params`` (name -> value) changed; ``model`` when none."""
    if not params:
        return model
    dm = model.dm
    values = {s: float(params.get(s.name, v)) for s, v in dm.params.items()}
    return NumericModel(replace(dm, params=values))


def linearise(
    model: NumericModel, x: np.ndarray, u: np.ndarray, friction: Sequence[float] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of the model at (x, u) with extra viscous friction ``friction[i] * q_dot_i``
    against each coordinate ``i`` (N m s/rad or N s/m).

    At an equilibrium the velocities are 0, so the friction moves only ``d qdd / d q_dot``, by
    ``-M^-1 diag(friction)``.
    """
    A, B = model.jacobian(x, u)
    if friction is not None and np.any(friction):
        iqd = np.ix_(model.iqd, model.iqd)
        A[iqd] -= np.linalg.solve(model.mass_matrix(x), np.diag(np.asarray(friction, float)))
    return A, B


@dataclass(frozen=True)
class PlantSet:
    """Discrete plants ``x[k+1] = Ad x[k] + Bd u[k]`` (stacked: P x N x N, P x N x NU), each
    closed over every measurement delay of ``delays`` (ticks); ``labels`` name the plants."""

    Ad: np.ndarray
    Bd: np.ndarray
    delays: tuple[int, ...]
    labels: tuple[str, ...]
    dt: float

    @property
    def loops(self) -> int:
        """Plants times delays."""
        return len(self.labels) * len(self.delays)


def plant_set(
    plants: Sequence[tuple[np.ndarray, np.ndarray]],
    labels: Sequence[str],
    dt: float,
    delays: Sequence[int] = (0,),
) -> PlantSet:
    """The :class:`PlantSet` of continuous plants ``(A, B)``, discretised at ``dt``."""
    disc = [zoh(A, B, dt) for A, B in plants]
    return PlantSet(
        np.stack([d[0] for d in disc]),
        np.stack([d[1] for d in disc]),
        tuple(delays),
        tuple(labels),
        dt,
    )


def design_set(
    spec: ModelSpec, model: NumericModel, x: np.ndarray, u: np.ndarray, robust: Robust
) -> PlantSet:
    """The plants of ``control.balance.robust``: every parameter point with every friction
    point (labelled by what differs from the model), over the delays 0 to the most."""
    dt = spec.control.sample_time
    assert dt is not None  # the loader asks for it
    plants, labels = [], []
    coords = list(spec.coordinates)
    for rel in robust.parameter_points():
        base = with_parameters(
            model, {n: spec.parameters[n] * (1 + r) for n, r in rel.items() if r}
        )
        for fr in robust.friction_points():
            vec = [fr.get(q, 0.0) for q in coords]
            plants.append(linearise(base, x, u, friction=vec))
            labels.append(_label(rel, fr))
    return plant_set(plants, labels, dt, range(robust.delay_ticks(dt) + 1))


def _label(rel: Mapping[str, float], friction: Mapping[str, float]) -> str:
    parts = [f"{n} {100 * r:+.3g} %" for n, r in rel.items() if r]
    extra = [f"{q} {v:.3g}" for q, v in friction.items() if v]
    parts += ["friction " + ", ".join(extra)] if extra else []
    return ", ".join(parts) or "nominal"


# -- controllers and loops ---------------------------------------------------------------------
@dataclass(frozen=True)
class Controller:
    """A discrete linear controller of the measured plant state ``x``:
    ``xi[k+1] = Ac xi[k] + Bc x[k]``, ``u[k] = Cc xi[k] + Dc x[k]``."""

    Ac: np.ndarray
    Bc: np.ndarray
    Cc: np.ndarray
    Dc: np.ndarray

    def measuring(self, n: int) -> Controller:
        """The same controller on a plant of ``n`` states whose first ones it measures (the
        rest, an actuator's state say, it does not see)."""
        pad = n - self.Dc.shape[1]
        return replace(
            self,
            Bc=np.pad(self.Bc, ((0, 0), (0, pad))),
            Dc=np.pad(self.Dc, ((0, 0), (0, pad))),
        )


def state_feedback(K: np.ndarray) -> Controller:
    """``u = -K x``."""
    nu, nx = K.shape
    return Controller(np.zeros((0, 0)), np.zeros((0, nx)), np.zeros((nu, 0)), -K)


def pid_controller(
    K: np.ndarray, Ki: np.ndarray, integrated: Sequence[int], dt: float
) -> Controller:
    """The summed PIDs as generated: each tick ``z' = z + dt e`` first (``e`` the errors of the
    ``integrated`` states), then ``u = -K x - Ki z'``."""
    nx, ni = K.shape[1], len(integrated)
    C = np.zeros((ni, nx))
    for r, i in enumerate(integrated):
        C[r, i] = 1.0
    return Controller(np.eye(ni), dt * C, -Ki, -(K + dt * Ki @ C))


def closed_loop(Ad: np.ndarray, Bd: np.ndarray, ctl: Controller, delay: int = 0) -> np.ndarray:
    """The closed-loop matrix of plant (Ad, Bd) (or a stack of them) under ``ctl`` with the
    measurement ``delay`` ticks old, on the state ``[x; xi; u[k-1]; ...; u[k-delay]]``."""
    n, m, nc = Ad.shape[-1], Bd.shape[-1], ctl.Ac.shape[0]
    size = n + nc + delay * m
    L = np.zeros(Ad.shape[:-2] + (size, size))
    x, c = slice(0, n), slice(n, n + nc)
    L[..., c, x] = ctl.Bc
    L[..., c, c] = ctl.Ac
    if delay == 0:
        L[..., x, x] = Ad + Bd @ ctl.Dc
        L[..., x, c] = Bd @ ctl.Cc
        return L
    L[..., x, x] = Ad
    L[..., x, size - m :] = Bd  # the oldest command acts
    first = slice(n + nc, n + nc + m)
    L[..., first, x] = ctl.Dc
    L[..., first, c] = ctl.Cc
    shifted = np.arange(n + nc + m, size)  # each older command is the one before it
    L[..., shifted, shifted - m] = 1.0
    return L


def radii(ps: PlantSet, ctl: Controller) -> np.ndarray:
    """Spectral radius of every loop: P x len(delays)."""
    return np.stack(
        [np.abs(np.linalg.eigvals(closed_loop(ps.Ad, ps.Bd, ctl, d))).max(-1) for d in ps.delays],
        axis=1,
    )


@dataclass(frozen=True)
class Worst:
    """The worst loop of a set: its spectral radius, its plant and its delay (s)."""

    radius: float
    plant: str
    delay: float

    @property
    def margin(self) -> float:
        """``1 - max |z|``: how far the worst loop is from instability."""
        return 1.0 - self.radius

    @property
    def where(self) -> str:
        """The plant, and the delay when there is one."""
        return self.plant + (f", delay {self.delay * 1e3:g} ms" if self.delay else "")

    def as_dict(self) -> dict:
        """For the JSON outputs: ``abs_z``, ``margin``, ``plant``, ``delay``."""
        return {
            "abs_z": self.radius,
            "margin": self.margin,
            "plant": self.plant,
            "delay": self.delay,
        }


def worst(ps: PlantSet, ctl: Controller) -> Worst:
    """The worst loop of ``ps`` under ``ctl``."""
    r = radii(ps, ctl)
    p, d = np.unravel_index(int(np.argmax(r)), r.shape)
    return Worst(float(r[p, d]), ps.labels[p], ps.delays[d] * ps.dt)


# -- the min-max design ------------------------------------------------------------------------
@dataclass(frozen=True)
class RobustResult:
    """A robust design: the gain, the nominal design's gain it started from, and the worst loop
    of each over the set."""

    K: np.ndarray
    K_nominal: np.ndarray
    worst: Worst
    nominal_worst: Worst
    plants: int
    loops: int


class _Problem:
    """The min-max over ``ps`` in the coordinates ``theta``: ``K = K0 + scale * theta``."""

    def __init__(self, ps: PlantSet, K0: np.ndarray) -> None:
        self.ps, self.K0 = ps, K0
        row = np.abs(K0).max(axis=1, keepdims=True)
        self.scale = np.maximum(np.abs(K0), SCALE_FLOOR * np.where(row > 0, row, 1.0))

    def gain(self, theta: np.ndarray) -> np.ndarray:
        return self.K0 + self.scale * theta.reshape(self.K0.shape)

    def groups(self, active: np.ndarray) -> Iterator[tuple[int, np.ndarray]]:
        """Per delay with active loops: the delay and the indices of their plants."""
        for j, d in enumerate(self.ps.delays):
            idx = np.flatnonzero(active[:, j])
            if idx.size:
                yield d, idx

    def rates(self, theta: np.ndarray, active: np.ndarray) -> np.ndarray:
        """``log|z| / dt`` of every eigenvalue of the ``active`` loops (P x delays mask)."""
        ps, ctl = self.ps, state_feedback(self.gain(theta))
        out = [
            np.abs(np.linalg.eigvals(closed_loop(ps.Ad[idx], ps.Bd[idx], ctl, d))).ravel()
            for d, idx in self.groups(active)
        ]
        return np.log(np.maximum(np.concatenate(out), TINY)) / ps.dt

    def smooth(self, theta: np.ndarray, active: np.ndarray, tau: float) -> tuple[float, np.ndarray]:
        """The smooth maximum ``tau log sum exp(rate / tau)`` of the active loops' rates, and
        its gradient in ``theta``.

        With ``L = V diag(lambda) V^-1``, a change ``dK`` moves the loop by ``dL = -P dK X``
        (``P`` where K enters: Bd's rows without delay, the newest command's with one; ``X``
        picks the plant state), so ``d lambda_i = -(V^-1 P)[i] dK V[x, i]`` and
        ``d rate_i = Re(d lambda_i / lambda_i) / dt``.
        """
        ps, K = self.ps, self.gain(theta)
        ctl = state_feedback(K)
        nu, nx = K.shape
        parts = []
        for d, idx in self.groups(active):
            L = closed_loop(ps.Ad[idx], ps.Bd[idx], ctl, d)
            lam, V = np.linalg.eig(L)
            if d == 0:
                P = ps.Bd[idx]
            else:
                P = np.zeros((L.shape[-1], nu))
                P[nx : nx + nu] = np.eye(nu)
            parts.append((lam, np.linalg.solve(V, np.broadcast_to(P, L.shape[:-1] + (nu,))), V))
        rate = [np.log(np.maximum(np.abs(lam), TINY)) / ps.dt for lam, _, _ in parts]
        top = max(float(r.max()) for r in rate)
        weights = [np.exp((r - top) / tau) for r in rate]
        total = sum(float(w.sum()) for w in weights)
        grad = np.zeros((nu, nx))
        for (lam, G, V), w in zip(parts, weights, strict=True):
            f = np.where(w > 0, w / np.where(w > 0, lam, 1.0), 0.0)
            grad -= np.einsum("kia,kbi,ki->ab", G, V[:, :nx, :], f).real
        value = top + tau * float(np.log(total))
        return value, (grad / (total * ps.dt) * self.scale).ravel()

    def hard(self, theta: np.ndarray, active: np.ndarray) -> float:
        return float(self.rates(theta, active).max())

    def descend(self, theta: np.ndarray, active: np.ndarray, taus: Iterable[float]) -> np.ndarray:
        """BFGS on the smooth maximum at each temperature of ``taus`` (1/s) in turn, each
        result kept when it lowers the maximum."""
        for tau in taus:
            r = minimize(
                self.smooth,
                theta,
                args=(active, float(tau)),
                jac=True,
                method="BFGS",
                options={"maxiter": BFGS_ITERATIONS},
            )
            if np.all(np.isfinite(r.x)) and self.hard(r.x, active) < self.hard(theta, active):
                theta = r.x
        return theta

    def polish(self, theta: np.ndarray, active: np.ndarray) -> np.ndarray:
        """Nelder-Mead on the maximum itself, from ``theta``."""
        simplex = np.vstack([theta, theta + POLISH_STEP * np.eye(theta.size)])
        r = minimize(
            self.hard,
            theta,
            args=(active,),
            method="Nelder-Mead",
            options={
                "initial_simplex": simplex,
                "maxfev": POLISH_EVALUATIONS,
                "xatol": 1e-9,
                "fatol": 1e-9,
            },
        )
        return r.x if r.fun < self.hard(theta, active) else theta


def robust_gain(ps: PlantSet, K0: np.ndarray) -> np.ndarray:
    """The static gain that minimises the worst spectral radius over ``ps``, from ``K0``.

    The active loops start as the first (nominal) plant without delay and with the longest,
    and the ADDED_PER_ROUND worst loops at ``K0``. Each round descends on them through the
    TEMPERATURES (relative to the larger of the worst and the median loop's decay rate at
    ``K0``; each round after the first warm from the last one's gain and one temperature
    lower) and adds the worst loops outside them, until none outside is worse than the worst
    inside; a Nelder-Mead polish ends it. Of ``K0``, the descent's and the polished gain, the
    one with the least worst radius over the whole set (``K0`` on a tie).
    """
    prob = _Problem(ps, np.atleast_2d(np.asarray(K0, dtype=float)))
    theta = np.zeros(prob.K0.size)
    r0 = radii(ps, state_feedback(prob.K0))
    active = np.zeros(r0.shape, dtype=bool)
    active[0, [0, -1]] = True
    _add_worst(active, r0)
    rates = np.log(np.maximum(r0, TINY)) / ps.dt
    scale = max(abs(float(rates.max())), abs(float(np.median(rates))), 1e-6 / ps.dt)
    taus = scale * np.array(TEMPERATURES)
    for _ in range(ROUNDS):
        theta = prob.descend(theta, active, taus)
        r = radii(ps, state_feedback(prob.gain(theta)))
        if r.max() <= r[active].max():
            break
        _add_worst(active, r)
        taus = taus[1:] if len(taus) > 1 else taus
    candidates = [prob.K0, prob.gain(theta), prob.gain(prob.polish(theta, active))]
    return min(candidates, key=lambda K: float(radii(ps, state_feedback(K)).max()))


def _add_worst(active: np.ndarray, r: np.ndarray) -> None:
    """Add to ``active`` the ADDED_PER_ROUND worst loops outside it."""
    outside = np.where(active, -np.inf, r).ravel()
    for i in np.argsort(-outside, kind="stable")[:ADDED_PER_ROUND]:
        if np.isfinite(outside[i]):
            active.flat[i] = True


def robust_design(
    spec: ModelSpec, model: NumericModel, x: np.ndarray, u: np.ndarray, K0: np.ndarray
) -> RobustResult:
    """The robust gain of ``control.balance.robust`` from the nominal design's ``K0``.

    Raises
    ------
    ModelError
        At ``control.balance.robust`` when no gain found keeps every loop of the set stable
        (worst |z| >= 1), with the worst loop.
    """
    bal = spec.control.balance
    assert bal is not None and bal.robust is not None  # called for a robust request only
    ps = design_set(spec, model, x, u, bal.robust)
    K = robust_gain(ps, K0)
    best, nominal = worst(ps, state_feedback(K)), worst(ps, state_feedback(K0))
    if best.radius >= 1.0:
        raise spec.source.error(
            "control.balance.robust",
            f"no static gain found that stabilises every plant of the set: worst |z| "
            f"{best.radius:.6g} ({best.plant}, delay {best.delay:g} s; the {bal.method} gain's "
            f"{nominal.radius:.6g})",
        )
    return RobustResult(K, np.asarray(K0, float), best, nominal, len(ps.labels), ps.loops)
