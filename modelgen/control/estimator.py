"""The state estimator: an extended Kalman filter on the generated model, and its numpy reference.

One design (:func:`estimator_design`: noise levels from ``control.estimator`` with the defaults
below, substeps, output Jacobian) feeds both the generated ``<name>_estimator.c`` (through
:mod:`modelgen.codegen.lower`) and :class:`PyEstimator`, the reference it is checked against.

One step, from the last measurement to this one (``dt`` = ``control.sample_time``):

1. Predict (skipped on the first step after init): ``A = df/dx`` at the old estimate and the
   input actually applied over the interval; the estimate by ``substeps`` RK4 steps with that
   input held; the covariance by ``P = Phi P Phi' + Qd`` with the A-stable transition
   ``Phi = (I - dt/2 A)^-1 (I + dt/2 A)`` (stable for the Furuta's stiff motor pole too) and
   ``Qd = diag(process_noise^2) dt + G diag(input_noise^2) G'``, the second term the
   actuator's noise (white, held over each tick) through ``G = Bd``, the ZOH input matrix at
   the balance equilibrium: the covariance that noise adds in one tick near that equilibrium.
2. Update from the measured outputs only: ``H = dy/dx`` (printed from the model's outputs),
   the innovation ``nu = y - y(x)``, ``S = H P H' + diag(R)``, factored by Cholesky
   ``S = L L'``; the gate (below) may reject the sample here; else ``K = P H' S^-1``,
   ``x += K nu``, ``P = (I - K H) P (I - K H)' + K R K'`` (Joseph's form, which stays
   positive semi-definite in float where ``P -= K (P H')'`` cancels: a coordinate's variance
   after an update is the encoder's, 1e-12 m^2 on the cart, beside its velocity's 1e-4),
   computed as one triangle and mirrored, so ``P`` stays exactly symmetric.
   ``R`` is ``measurement_noise^2``, or, with ``control.estimator.adapt``, tuned after each
   accepted update for the next (below).
3. Gate (``control.estimator.gate``, on by default): the normalised innovation squared
   ``nis = nu' S^-1 nu = |L^-1 nu|^2`` is chi-square with NY degrees of freedom for a
   consistent filter. This one is not consistent by design (its noise levels are the sensors',
   and the plant is never quite its model: under the robustness sweep's actuator lag and delay
   ``nis`` reaches 1e5 on the pendubot), so the threshold, ``gate_threshold``, is the
   chi-square quantile of ``gate.probability`` (default 1 - 1e-9) for innovations ``scale``
   (default 100) times the filter's own spread: ``scale^2 chi2.ppf(probability, NY)``. A
   sample above it (on the pendubot, an innovation beyond about 0.15 rad) or with a non-finite
   entry is rejected: the step only predicts (status bit ``REJECTED``), ``rejected`` counts
   it and ``misses`` the rejections in a row. The ``reset_after``-th in a row (default: the
   samples of 20 ms, at least 5), if finite, restarts the filter from it (status bits
   ``REJECTED | RESET``).
4. Safety: a non-finite input is taken as 0; if the estimate or the covariance is no longer
   finite, ``S`` or ``I - dt/2 A`` is singular, or a variance is not positive, the filter
   restarts from the measurement with the velocities and extra states 0 (status bit
   ``RESET``). A restart sets each coordinate that an output measures to that output (if
   finite), keeps the other states (the estimate of this step; before the step, for the
   safety restart), and puts ``P``, ``R`` and the misses back to their initial values: a state
   consistent with the measurement and the covariance, never the corrupted estimate. The
   returned estimate is therefore always finite.

Measurement-noise tuning (``control.estimator.adapt``: ``window``, ``rate``, ``max_ratio``):
the filter's ``R`` is right when its innovations are white. Per output ``i``, exponential
averages over ``window`` (weight ``beta = dt / window`` of the newest) of ``nu_i^2`` (from
``R_i``) and of ``nu_i(k) nu_i(k-1)`` (from 0) give the lag-1 correlation ``rho`` (clipped to
[-1, 1]): negative when the estimate follows noise the outputs have and ``R`` does not (white
noise, differenced by the update), positive when the estimate lags the plant (``R`` too large).
Each accepted update, after ``P``, multiplies ``R_i`` by ``exp(-rate dt rho)`` and clips it to
``[measurement_noise_i^2, (max_ratio measurement_noise_i)^2]``: never more trust than the
sensor's own resolution. An average that overflows or underflows starts again. This is the
classic innovation-whiteness test of Mehra (1970) used as a slow, bounded feedback on the noise
level, for sensors noisier than the design says (``modelgen robustness``'s measurement-noise
criterion) without giving up the fast filter the input-noise criterion needs (see
``research/noise_screen.py``).

Defaults (documented in docs/estimator.md): measurement noise of an encoder with 8192 counts per
revolution (``control.estimator.encoder_counts``), quantisation ``step/sqrt(12)``, ``step = 2
pi/8192`` rad on an angle (and on any output that is not a linear coordinate), ``2 pi
0.01/8192`` m on a linear coordinate (belt pulley of 1 cm radius, ``pulley_radius``, the
firmware simulator's default); process noise (continuous white
noise on each state's rate, in state units per sqrt(s)) 1e-3 on coordinates, 2e-3 on
velocities, 0.5 on extra states; no input noise; no tuning of R (``adapt: true``: window
0.5 s, rate 15 1/s, max_ratio 1e4); initial standard deviation 0.1 on
coordinates, 1 on the rest; a gate at probability 1 - 1e-9 and scale 100 (threshold 3.73e5
for one output, 4.14e5 for two), restarting after the rejections of 20 ms in a row (at least
5); substeps: enough RK4 steps that ``|eig(A)| h <= 2.5`` at every equilibrium (inside RK4's
real stability bound of 2.78).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import sympy as sp
from scipy.stats import chi2

from ..dynamics.analysis import Analysis, rk4_substeps
from ..dynamics.mechanics import DerivedModel
from ..dynamics.numeric import NumericModel, lambdify
from ..model.schema import MAX_GATE_RESET_AFTER
from ..model.spec import Adapt, Gate, ModelSpec
from .laws import periodic_coordinates

COUNTS_PER_REV = 8192
PULLEY_RADIUS = 0.01


def quantisation_std(counts_per_rev: int, radius: float = 1.0) -> float:
    """Standard deviation of an encoder's quantisation, ``step / sqrt(12)``: ``step = 2 pi
    radius / counts_per_rev`` (rad for ``radius`` 1, m through a pulley of ``radius`` m)."""
    return 2 * math.pi * radius / counts_per_rev / math.sqrt(12)


ANGLE_STD = quantisation_std(COUNTS_PER_REV)
LINEAR_STD = quantisation_std(COUNTS_PER_REV, PULLEY_RADIUS)
PROCESS_STD = {"coordinate": 1e-3, "velocity": 2e-3, "extra": 0.5}
INITIAL_STD = {"coordinate": 0.1, "velocity": 1.0, "extra": 1.0}
#: largest variance the printed covariance algebra may hold (float's range is 3.4e38)
MAX_VARIANCE = 1e30
STATUS_OK, STATUS_REJECTED, STATUS_RESET = 0, 1, 2
#: the gate's default restart: after the rejections in a row of this long (s), at least
#: GATE_MIN_RESET_AFTER of them (a burst shorter than that is coasted through on the model)
GATE_RESET_TIME, GATE_MIN_RESET_AFTER = 0.02, 5
#: what one update did: used the sample, rejected it by the gate, failed (S not positive)
_UPDATED, _GATED, _FAILED = 1, -1, 0


@dataclass(frozen=True)
class EstimatorDesign:
    """Numbers of one estimator: ``dt``, RK4 ``substeps`` per tick, per-state process noise
    (``process``, continuous, units/sqrt(s)) and ``initial`` standard deviations, per-output
    ``measurement`` standard deviations, ``H`` = dy/dx (sympy, NY x NX, parameters in), and
    ``input_cov``, the covariance per tick of the actuator's noise through ``Bd`` (NX x NX),
    ``latency``, the ticks of loop latency the firmware compensates, ``adapt``, the online
    tuning of the measurement noise, or None, ``gate``, the innovation gate, or None,
    ``reset_after``, the rejections in a row that restart the filter, and ``y_coordinate``,
    per output the state index of the coordinate it is, or -1 (``control.estimator``)."""

    dt: float
    substeps: int
    process: np.ndarray
    measurement: np.ndarray
    initial: np.ndarray
    H: sp.Matrix
    input_cov: np.ndarray
    latency: int = 0
    adapt: Adapt | None = None
    gate: Gate | None = None
    reset_after: int = GATE_MIN_RESET_AFTER
    y_coordinate: tuple[int, ...] = ()

    @property
    def gate_threshold(self) -> float:
        """The largest normalised innovation squared an update accepts: the chi-square
        quantile of ``gate.probability`` for NY degrees of freedom times ``gate.scale^2``
        (infinite without a gate)."""
        if self.gate is None:
            return math.inf
        return float(chi2.ppf(self.gate.probability, self.H.rows)) * self.gate.scale**2

    @property
    def qd(self) -> np.ndarray:
        """Process noise variance added per tick by ``process`` alone (diagonal)."""
        return self.process**2 * self.dt

    @property
    def Qd(self) -> np.ndarray:
        """The process noise covariance added per tick (symmetric NX x NX)."""
        return np.diag(self.qd) + self.input_cov

    @property
    def r(self) -> np.ndarray:
        """Measurement noise variances (diagonal of R)."""
        return self.measurement**2

    @property
    def p0(self) -> np.ndarray:
        """Initial variances (diagonal of P0)."""
        return self.initial**2

    def _tuning(self) -> Adapt:
        """``adapt``, which the online tuning's numbers below need."""
        if self.adapt is None:
            raise ValueError("the online noise tuning needs control.estimator.adapt")
        return self.adapt

    @property
    def beta(self) -> float:
        """The innovation averages' weight of the newest sample, ``dt / window``."""
        return self.dt / self._tuning().window

    @property
    def adapt_step(self) -> float:
        """Per tick, the most the log of a tuned variance moves (``rate dt``)."""
        return self._tuning().rate * self.dt

    @property
    def r_max(self) -> np.ndarray:
        """The largest tuned variance per output, ``(max_ratio measurement)^2``."""
        return (self._tuning().max_ratio * self.measurement) ** 2


def _kind(dm: DerivedModel, s: sp.Symbol) -> str:
    return "coordinate" if s in dm.q else "velocity" if s in dm.qd else "extra"


def encoders(
    spec: ModelSpec, counts_per_rev: int | None = None, pulley_radius: float | None = None
) -> tuple[int, float]:
    """(counts per revolution, belt pulley radius in m) of the encoders: those given, else the
    model's ``control.estimator.encoder_counts`` and ``pulley_radius``, else 8192 and 0.01."""
    given = spec.control.estimator
    cpr = counts_per_rev or (given and given.encoder_counts) or COUNTS_PER_REV
    radius = pulley_radius or (given and given.pulley_radius) or PULLEY_RADIUS
    return int(cpr), float(radius)


def counts_per_unit(
    spec: ModelSpec,
    dm: DerivedModel,
    counts_per_rev: int | None = None,
    pulley_radius: float | None = None,
) -> np.ndarray:
    """Encoder counts per rad (angles) or per m (a linear coordinate, through a belt pulley of
    ``pulley_radius``) of each coordinate: the encoders of :func:`encoders`, the ones the
    default measurement noise assumes and the firmware simulator reads."""
    counts_per_rev, pulley_radius = encoders(spec, counts_per_rev, pulley_radius)
    per = periodic_coordinates(dm)
    return np.array(
        [
            counts_per_rev / (2 * math.pi)
            if q in per
            else counts_per_rev / (2 * math.pi * pulley_radius)
            for q in dm.q
        ]
    )


def estimator_design(
    spec: ModelSpec, dm: DerivedModel, analysis: Analysis
) -> EstimatorDesign | None:
    """The estimator of the model, or None when it has no ``control.sample_time``."""
    dt = spec.control.sample_time
    if dt is None:
        return None
    given = spec.control.estimator
    proc = given.process_noise if given else {}
    init = given.initial_std if given else {}
    meas = given.measurement_noise if given else {}
    per = periodic_coordinates(dm)
    names = [str(s) for s in dm.states]
    kinds = [_kind(dm, s) for s in dm.states]
    process = np.array([proc.get(n, PROCESS_STD[k]) for n, k in zip(names, kinds, strict=True)])
    initial = np.array([init.get(n, INITIAL_STD[k]) for n, k in zip(names, kinds, strict=True)])
    outputs: list[sp.Expr] = list(dm.outputs)

    cpr, radius = encoders(spec)
    angle_std, linear_std = quantisation_std(cpr), quantisation_std(cpr, radius)

    def default_r(y: sp.Expr) -> float:
        return linear_std if y in dm.q and y not in per else angle_std

    measurement = np.array([meas.get(i, default_r(y)) for i, y in enumerate(outputs)])
    H = dm.numeric(sp.Matrix(outputs).jacobian(sp.Matrix(dm.states)))
    substeps = (given.substeps if given and given.substeps else None) or rk4_substeps(analysis, dt)
    unoise = np.array([(given.input_noise if given else {}).get(n, 0.0) for n in spec.inputs])
    G = (
        analysis.discrete.Bd
        if analysis.discrete is not None
        else np.zeros((dm.nx, len(spec.inputs)))
    )
    input_cov = G @ np.diag(unoise**2) @ G.T
    latency = int(round((given.latency if given else 0.0) / dt))
    gate = given.gate if given else Gate()
    if not np.all(np.abs(input_cov) <= MAX_VARIANCE):
        raise spec.source.error(
            "control.estimator.input_noise",
            f"its variance per tick through Bd exceeds {MAX_VARIANCE:g}",
        )
    return EstimatorDesign(
        float(dt),
        int(substeps),
        process,
        measurement,
        initial,
        H,
        (input_cov + input_cov.T) / 2,
        latency,
        given.adapt if given else None,
        gate,
        reset_after(gate, float(dt)),
        tuple(dm.state_index(y) if y in dm.q else -1 for y in outputs),
    )


def reset_after(gate: Gate | None, dt: float) -> int:
    """The rejections in a row after which the filter restarts from the measurement: the
    gate's ``reset_after``, else those of ``GATE_RESET_TIME`` (at least
    ``GATE_MIN_RESET_AFTER``)."""
    if gate is not None and gate.reset_after is not None:
        return gate.reset_after
    ticks = math.ceil(GATE_RESET_TIME / dt - 1e-9)
    return min(max(GATE_MIN_RESET_AFTER, ticks), MAX_GATE_RESET_AFTER)


class PyEstimator:
    """The numpy reference of ``<name>_estimator``: ``init(x0)``, ``step(y, u) -> (xhat,
    status)``, the same algorithm step for step (see the module docstring). Beside ``x``,
    ``P`` and ``R``: ``rejected``, the samples the gate rejected since init, ``misses``, those
    in a row, and ``nis``, the normalised innovation squared of the last finite sample."""

    def __init__(self, numeric: NumericModel, design: EstimatorDesign | None) -> None:
        if design is None:
            raise ValueError("the model has no control.sample_time: no estimator")
        self.design: EstimatorDesign = design
        self.num: NumericModel = numeric
        dm = numeric.dm
        self._H = lambdify([list(dm.states), list(dm.u)], self.design.H)
        self.nx, self.ny = dm.nx, len(dm.outputs)
        self.init(np.zeros(self.nx))

    def init(self, x0: npt.ArrayLike) -> None:
        """Start from ``x0`` (non-finite entries taken as 0) with the initial covariance."""
        x0 = np.asarray(x0, dtype=float)
        self.x = np.where(np.isfinite(x0), x0, 0.0)
        self.P = np.diag(self.design.p0)
        self.started = False
        self.status = STATUS_OK
        self.rejected, self.misses, self.nis = 0, 0, 0.0
        self._adapt_init()

    def _restart(self, y: np.ndarray) -> None:
        """A state consistent with the measurement ``y``: each coordinate an output measures
        set to it (if finite), the other states kept; ``P``, ``R`` and the misses back to their
        initial values."""
        for i, j in enumerate(self.design.y_coordinate):
            if j >= 0 and np.isfinite(y[i]):
                self.x[j] = y[i]
        self.P = np.diag(self.design.p0)
        self._adapt_init()
        self.misses = 0

    def _adapt_init(self) -> None:
        """The measurement-noise variances in use back to the design's, the innovation
        statistics to their start (square average ``r``, lag-1 product 0, no last one)."""
        r = self.design.r
        self.R = r.copy()
        self.nu_sq, self.nu_lag, self.nu_last = r.copy(), np.zeros_like(r), np.zeros_like(r)

    def _adapt(self, nu: np.ndarray) -> None:
        """Tune ``R`` by the whiteness of the innovations ``nu`` (module docstring)."""
        d = self.design
        b = d.beta
        self.nu_sq = (1 - b) * self.nu_sq + b * nu * nu
        self.nu_lag = (1 - b) * self.nu_lag + b * nu * self.nu_last
        self.nu_last = nu.copy()
        for i in range(len(nu)):
            if not (
                np.isfinite(self.nu_sq[i]) and np.isfinite(self.nu_lag[i]) and self.nu_sq[i] > 0
            ):
                self.nu_sq[i], self.nu_lag[i], self.nu_last[i] = d.r[i], 0.0, 0.0
                continue
            rho = min(max(self.nu_lag[i] / self.nu_sq[i], -1.0), 1.0)
            self.R[i] = min(max(self.R[i] * math.exp(-d.adapt_step * rho), d.r[i]), d.r_max[i])

    def H(self, x: npt.ArrayLike, u: npt.ArrayLike) -> np.ndarray:
        """dy/dx at (x, u), NY x NX."""
        return np.asarray(self._H(x, u), dtype=float).reshape(self.ny, self.nx)

    def _predict(self, u: np.ndarray) -> bool:
        d = self.design
        A, _ = self.num.jacobian(self.x, u)
        h = d.dt / d.substeps
        for _ in range(d.substeps):
            self.x = self.num.rk4_step(self.x, u, h)
        eye = np.eye(self.nx)
        lhs = eye - 0.5 * d.dt * A
        if not np.all(np.isfinite(lhs)) or abs(np.linalg.det(lhs)) == 0.0:
            return False
        Phi = np.linalg.solve(lhs, eye + 0.5 * d.dt * A)
        P = Phi @ self.P @ Phi.T
        self.P = np.tril(P) + np.tril(P, -1).T + d.Qd
        return True

    def _update(self, y: np.ndarray, u: np.ndarray) -> int:
        """Update with ``y``: ``_UPDATED``, ``_GATED`` (rejected, nothing changed) or
        ``_FAILED`` (``S`` not positive definite)."""
        H = self.H(self.x, u)
        nu = y - self.num.outputs(self.x, u)
        PHt = self.P @ H.T
        S = H @ PHt + np.diag(self.R)
        try:
            L = np.linalg.cholesky(S)
        except np.linalg.LinAlgError:
            return _FAILED
        if not np.all(np.isfinite(L)):
            return _FAILED
        z = np.linalg.solve(L, nu)
        self.nis = float(z @ z)
        if self.design.gate is not None and not self.nis <= self.design.gate_threshold:
            return _GATED
        K = np.linalg.solve(L.T, np.linalg.solve(L, PHt.T)).T
        self.x = self.x + K @ nu
        IKH = np.eye(self.nx) - K @ H
        P = IKH @ self.P @ IKH.T + K @ np.diag(self.R) @ K.T
        self.P = np.tril(P) + np.tril(P, -1).T
        if self.design.adapt is not None:
            self._adapt(nu)
        return _UPDATED

    def _rejected(self, y: np.ndarray) -> int:
        """Count a rejected sample; the ``reset_after``-th in a row, if finite, restarts the
        filter from it. Returns the status bits."""
        self.rejected += 1
        self.misses += 1
        if self.misses >= self.design.reset_after and np.all(np.isfinite(y)):
            self._restart(y)
            return STATUS_REJECTED | STATUS_RESET
        return STATUS_REJECTED

    def predict(self, xhat: npt.ArrayLike, u_hist: npt.ArrayLike) -> tuple[np.ndarray, int]:
        """The reference of ``<name>_estimator_predict``: ``xhat`` carried ``len(u_hist) - 1``
        ticks ahead over the commands still in flight (``u_hist[d]``: the command of ``d + 1``
        ticks ago; the oldest in flight, ``u_hist[ticks - 1]``, first), each held one sample
        time over ``substeps`` RK4 steps, non-finite entries taken as 0. Returns (x_ahead,
        status); a prediction that is not finite gives ``xhat`` back and ``STATUS_RESET``."""
        d = self.design
        hist = np.asarray(u_hist, dtype=float).reshape(-1, self.num.nu)
        x = np.asarray(xhat, dtype=float).copy()
        h = d.dt / d.substeps
        with np.errstate(all="ignore"):
            for ud in hist[:-1][::-1]:  # the commands in flight, the oldest first
                ud = np.where(np.isfinite(ud), ud, 0.0)
                for _ in range(d.substeps):
                    x = self.num.rk4_step(x, ud, h)
        if not np.all(np.isfinite(x)):
            return np.asarray(xhat, dtype=float).copy(), STATUS_RESET
        return x, STATUS_OK

    def step(self, y: npt.ArrayLike, u: npt.ArrayLike) -> tuple[np.ndarray, int]:
        """One tick: predict with the input ``u`` applied since the last step, update with
        the measured outputs ``y``; returns the estimate and the status bits."""
        y, u = np.asarray(y, dtype=float), np.asarray(u, dtype=float)
        u = np.where(np.isfinite(u), u, 0.0)
        before = self.x.copy()
        status = STATUS_OK
        ok = True
        with np.errstate(all="ignore"):
            if self.started:
                ok = self._predict(u)
            self.started = True
            if ok:
                done = self._update(y, u) if np.all(np.isfinite(y)) else _GATED
                ok = done != _FAILED
                if done == _GATED:
                    status |= self._rejected(y)
                elif ok:
                    self.misses = 0
            ok = ok and bool(
                np.all(np.isfinite(self.x))
                and np.all(np.isfinite(self.P))
                and np.all(np.diag(self.P) > 0)
            )
        if not ok:  # restart at rest: the velocities and extra states diverged with the rest
            self.x = np.where(np.isin(np.arange(self.nx), self.num.iq), before, 0.0)
            self._restart(y)
            status |= STATUS_RESET
        self.status = status
        return self.x.copy(), status
