"""The robustness criteria: what is swept, what one run is, and when it succeeds.

:mod:`modelgen.sim.robustness` sweeps them; :mod:`modelgen.sim.executors` runs them.

In the manner of the RealAIGym double-pendulum benchmark: from rest at the down equilibrium,
one criterion at a time, each swept over ``steps`` values (21 by default), one closed-loop run per
value through the C runner (:mod:`modelgen.sim.closedloop`), success by the settle criterion.
Criteria:

* every mass, length, inertia and friction parameter of the plant from -25 % to +25 % (the
  controller keeps the nominal design); which parameters these are is read from the model's
  structure (:func:`parameter_roles`), so gravity, motor constants and the like are not swept;
* extra viscous joint friction on every coordinate, from 0 to its top;
* Gaussian measurement noise on the velocities from 0 to their top, with the position noise
  that gives such velocity noise when velocities are differenced from positions at the sample
  time (sigma_q = sigma_v dt / sqrt 2);
* Gaussian input noise, white and held over each control period, from 0 to the *feasibility
  bound* of :func:`input_noise_bound`: the level at which even an ideal controller (one that
  cancels each period's noise at the next sample) keeps the most sensitive velocity below the
  criterion's 0.1 through the 3 s hold only half the time. Beyond it no causal controller can
  pass more often than not, so the sweep spans the range in which the criterion can be met;
* a first-order actuator lag with time constant from 0 to its top;
* a transport delay of the measurement from 0 to its top.

The tops of friction, noise, lag and delay are the model file's ``robustness`` section, and
what it does not give is scaled to the model's own physics (:func:`sweep_ranges`). The seed
models give today's: the pendubot's specified friction (models/pendubot_friction.yaml: 0.007
and 0.002 N m s/rad on the first and the other coordinates), 0.5 rad/s (m/s) of velocity noise,
20 ms of lag (RealAIGym's slowest torque response, factor 0.1 per 2 ms step, is about 19 ms)
and 40 ms of delay.

Beside the swept criteria, which move one thing at a time, the *Monte Carlo* criterion
(:class:`MonteCarlo`, :func:`monte_carlo`): ``plants`` random plants (200 by default), each with
every parameter of :func:`parameter_roles` drawn at once, independently and uniformly within
``+-span`` (10 % by default) of its nominal value, plant ``i`` from
``numpy.random.default_rng((seed, i))`` with the fixed seed ``MONTE_CARLO_SEED`` (so a plant's
draw depends on neither the number of plants nor where it runs). The controller keeps the
nominal design; success by the same test. It is reported by its success fraction and its
failures, apart from the scores.

Success: the state reaches, within 15 s, and then holds for 3 s every coordinate within 0.05 rad
(m) of upright (angles modulo a full turn, as the controller counts them) and every velocity
below 0.1, in BALANCE mode (a free coordinate such as the Furuta arm or a reaction wheel judged
by its speed alone: :func:`modelgen.sim.simulate.settle_tolerances`), with the controller's
input always within its limits, every coordinate within its declared ``travel`` (a cart's
rail; no check where none is declared), and no divergence. Score: the fraction of successes
per criterion; the overall score is the mean of the criterion scores.

Beside it, from the same runs, the score by the RealAIGym leaderboard's own success test
(:func:`final_state_success`): only the *final* state counts, each coordinate within 0.35 rad
(m) of upright and each velocity within 1.0 rad/s (its ``eps = [0.35, 0.35, 1.0, 1.0]`` with
``check_only_final_state = True``), the input and travel limits as above. It is 7 to 10 times
looser than the swing-up criterion and does not ask for a hold, so it is reported for comparison
with that leaderboard's scores only; the swing-up criterion stays the score.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field, replace
from typing import Any, Protocol

import numpy as np
import sympy as sp

from ..control.estimator import counts_per_unit
from ..control.reference import Mode
from ..pipeline import Built
from . import DEFAULT_STEPS, MONTE_CARLO_PLANTS, MONTE_CARLO_SPAN, SWEEP_SEED
from .closedloop import ClosedLoop, Disturbances, LoopRun, closed_loop
from .simulate import (
    HOLD_TIME,
    Run,
    Tolerances,
    balance_error,
    balance_inertias,
    initial_state,
    off_travel,
    settle_time,
    settle_tolerances,
    velocity_tolerances,
)

SETTLE_WITHIN = 15.0  # s
DURATION = SETTLE_WITHIN + HOLD_TIME  # s
PARAM_SPAN = 0.25  # +-25 %
FEASIBLE = 0.5  # ideal controller's hold probability at the top
#: the rule of :func:`sweep_ranges` for what the model's ``robustness`` section does not give:
#: friction as this damping ratio of each coordinate's inertia at the instability rate,
FRICTION_DAMPING = 0.1
#: the lag's and the delay's tops as these fractions of the instability's time constant,
LAG_FRACTION = 0.15
DELAY_FRACTION = 0.3
#: and the velocity noise's top as this fraction of the instability rate times the
#: coordinate's scale (1 rad for an angle; half the travel, else 1 m, for a position)
NOISE_FRACTION = 0.05
PLANT_STEP = 0.5e-3  # s, at most: the plant's RK4 step
FINAL_POSITION_EPS = 0.35  # rad (m), RealAIGym leaderboard: final state only
FINAL_VELOCITY_EPS = 1.0  # rad/s (m/s)
MONTE_CARLO_SEED = 1  # plant i is drawn by numpy.random.default_rng((MONTE_CARLO_SEED, i))


@dataclass(frozen=True)
class Criterion:
    """One swept criterion: its name, what is swept, the swept values and how a value becomes
    a :class:`~modelgen.sim.closedloop.Disturbances`."""

    name: str
    kind: str  # parameter | friction | measurement_noise | input_noise | lag | delay | monte_carlo
    unit: str
    values: tuple[float, ...]  # the swept quantity per step (in ``unit``)
    disturbances: tuple[Disturbances, ...] = field(repr=False)
    detail: str = ""
    #: the Monte Carlo's: the varied parameters, and per plant their drawn relative deviations
    parameters: tuple[str, ...] = ()
    deviations: tuple[tuple[float, ...], ...] = field(default=(), repr=False)


class JobSettings(Protocol):
    """What the sweep reads of its job (a :class:`~modelgen.sim.executors.SweepJob`, which runs
    the sweep and so comes after it)."""

    @property
    def substeps(self) -> int:
        """Plant RK4 steps per controller period."""
        ...

    @property
    def steps(self) -> int:
        """Steps per swept criterion."""
        ...

    @property
    def seed(self) -> int:
        """The first noise seed."""
        ...

    @property
    def estimator(self) -> bool:
        """Whether the generated estimator runs in the loop."""
        ...

    @property
    def options(self) -> tuple[tuple[str, Any], ...]:
        """The sweep's own settings: ``monte_carlo``, a :class:`MonteCarlo`, when it has one."""
        ...


@dataclass(frozen=True)
class MonteCarlo:
    """The settings of the Monte Carlo criterion (module docstring).

    Attributes
    ----------
    plants : int
        How many random plants, at least 1.
    span : float
        Half-width of each parameter's relative draw: 0.1 draws within +-10 % of nominal.
    seed : int
        Plant ``i`` is drawn by ``numpy.random.default_rng((seed, i))``.
    """

    plants: int = MONTE_CARLO_PLANTS
    span: float = MONTE_CARLO_SPAN
    seed: int = MONTE_CARLO_SEED

    def __post_init__(self) -> None:
        if self.plants < 1:
            raise ValueError(f"a Monte Carlo needs at least 1 plant, got {self.plants}")
        if not 0 < self.span < 1:
            raise ValueError(f"the Monte Carlo span must be above 0 and below 1, got {self.span}")


def parameter_roles(built: Built) -> dict[str, str]:
    """Which parameters are masses, lengths, inertias or frictions, by where they stand.

    A parameter in a body's ``mass`` is a mass, else in its ``com`` (the geometry) a length,
    else in its ``inertia`` an inertia (a rod's ``m*L**2/12`` leaves ``L`` a length); a
    parameter whose generalised force depends on a velocity through it (``-b*x_dot``) is a
    friction. Gravity and everything else (motor constants, ...) have no role and are not swept.
    Models without bodies (energies or equations forms) fall back on the conventional names:
    ``m*``/``M*`` mass, ``l*``/``L*`` length, ``I*``/``J*``/``j*`` inertia, ``b*``/``mu*``
    friction.
    """
    spec, dm = built.spec, built.derived
    names = set(spec.parameters)
    roles: dict[str, str] = {}

    def mark(exprs: Iterable[sp.Basic], role: str) -> None:
        for e in exprs:
            for s in sp.sympify(e).free_symbols:
                if s.name in names and s.name not in roles:
                    roles[s.name] = role

    bodies = spec.mechanics.bodies
    for b in bodies:
        mark([b.mass], "mass")
    for b in bodies:  # before the inertias: a rod's m*L**2/12 does not make L an inertia
        mark(b.com, "length")
    for b in bodies:
        if b.inertia is not None:
            mark(
                list(sp.Matrix(b.inertia)) if isinstance(b.inertia, sp.MatrixBase) else [b.inertia],
                "inertia",
            )
    velocities = {s.name: s for s in dm.qd}
    for force in spec.forces.values():
        for v in velocities.values():
            mark([sp.diff(force, v)], "friction")
    gravity = set().union(*(sp.sympify(g).free_symbols for g in spec.gravity))
    for s in gravity:
        roles.pop(s.name, None)
    if not bodies:
        for n in names - {s.name for s in gravity}:
            for prefixes, role in (
                (("mu", "b"), "friction"),
                (("m", "M"), "mass"),
                (("I", "J", "j"), "inertia"),
                (("l", "L"), "length"),
            ):
                if n.startswith(prefixes) and n not in roles:
                    roles[n] = role
    order = list(spec.parameters)
    return {k: roles[k] for k in sorted(roles, key=order.index)}


def monte_carlo_draws(built: Built, mc: MonteCarlo) -> np.ndarray:
    """The relative deviations of the Monte Carlo's plants, ``(plants, parameters)``.

    Row ``i`` is plant ``i``: for each parameter of :func:`parameter_roles`, in its order, a
    deviation drawn uniformly within ``+-mc.span`` by ``numpy.random.default_rng((mc.seed, i))``,
    independently of the other parameters and plants.
    """
    n = len(parameter_roles(built))
    rows = [
        np.random.default_rng((mc.seed, i)).uniform(-mc.span, mc.span, n) for i in range(mc.plants)
    ]
    return np.array(rows, dtype=float).reshape(mc.plants, n)


def monte_carlo(built: Built, mc: MonteCarlo) -> Criterion:
    """The Monte Carlo criterion of ``built``: one run per plant of :func:`monte_carlo_draws`,
    every varied parameter at ``nominal * (1 + deviation)`` at once."""
    nominal = built.spec.parameters
    names = tuple(parameter_roles(built))
    draws = monte_carlo_draws(built, mc)
    return Criterion(
        "monte carlo",
        "monte_carlo",
        "plant",
        tuple(float(i) for i in range(mc.plants)),
        tuple(
            Disturbances(
                params={n: _scaled(nominal[n], r) for n, r in zip(names, row, strict=True)}
            )
            for row in draws
        ),
        f"{mc.plants} plants, every parameter ({', '.join(names)}) drawn at once, uniformly "
        f"within +-{100 * mc.span:g} % of nominal (seed {mc.seed})" + _zeros(names, nominal),
        names,
        tuple(tuple(map(float, row)) for row in draws),
    )


def _zeros(names: tuple[str, ...], nominal: Mapping[str, float]) -> str:
    """The note on the parameters whose nominal value is 0, which a relative draw leaves at 0
    (as the sweep's parameter criterion does)."""
    zero = [n for n in names if nominal[n] == 0]
    return f"; {', '.join(zero)} nominally 0 and so kept at 0" if zero else ""


def _scaled(nominal: float, rel: float) -> float:
    """A parameter ``rel`` (relative) away from its ``nominal`` value."""
    return float(nominal * (1 + rel))


def job_criteria(built: Built, job: JobSettings) -> tuple[list[Criterion], Criterion | None]:
    """The criteria of ``job`` (a :class:`~modelgen.sim.executors.SweepJob`): the swept ones and
    its Monte Carlo criterion (None when its options have none). A task ``(ci, si)`` indexes
    them in that order, the Monte Carlo's ``ci`` the number of swept criteria."""
    mc = dict(job.options).get("monte_carlo")
    crits = criteria(built, job.steps, job.seed)
    return crits, (monte_carlo(built, mc) if mc is not None else None)


def plant_step_substeps(built: Built) -> int:
    """Plant RK4 steps per controller period: a plant step of at most 0.5 ms, at least 2."""
    dt = float(built.spec.control.sample_time or 0.01)
    return max(2, math.ceil(dt / PLANT_STEP - 1e-9))


@dataclass(frozen=True)
class Ranges:
    """The tops of the friction, noise, lag and delay criteria (:func:`sweep_ranges`).

    ``friction`` and ``velocity_noise`` per coordinate in the model's order; ``ruled`` names the
    entries the rule scaled (``friction.x``, ``lag``, ...), the others the file gave.
    """

    friction: np.ndarray
    velocity_noise: np.ndarray
    lag: float
    delay: float
    rate: float  # 1/s, the instability rate the rule scales by
    ruled: tuple[str, ...] = ()


def instability_rate(built: Built) -> float:
    """The balance equilibrium's fastest instability (1/s):
    :func:`~modelgen.dynamics.analysis.unstable_rate` of its continuous linearisation; where
    none is unstable, the largest eigenvalue magnitude; 1/s where that is 0."""
    from ..dynamics.analysis import unstable_rate

    an = built.analysis
    bal = built.spec.control.balance
    lin = an.linearizations[bal.equilibrium] if bal is not None else an.linearization
    rate = unstable_rate(lin)
    if rate == 0.0 and np.asarray(lin.eigenvalues).size:
        rate = float(np.max(np.abs(lin.eigenvalues)))
    return rate if rate > 1e-9 else 1.0


def sweep_ranges(built: Built) -> Ranges:
    """The tops of the friction, measurement-noise, lag and delay sweeps of ``built``: what the
    model file's ``robustness`` section gives, the rest by the rule scaled to the model.

    The rule, with ``lambda`` the :func:`instability_rate` at the balance equilibrium and
    ``tau = 1 / lambda``: friction ``2 FRICTION_DAMPING M_ii lambda`` on coordinate ``i``
    (``M_ii`` its diagonal inertia at the balance equilibrium: a damping ratio of 0.1 at the
    rate the balance must beat), lag ``LAG_FRACTION tau``, delay ``DELAY_FRACTION tau``,
    velocity noise ``NOISE_FRACTION lambda s_i`` (``s_i`` 1 rad for an angle, half the declared
    travel for a position, else 1 m).
    """
    from ..control.laws import periodic_coordinates

    spec, dm = built.spec, built.derived
    given = spec.robustness
    rate = instability_rate(built)
    M = balance_inertias(built)
    per = periodic_coordinates(dm)
    ruled: list[str] = []

    def scale(q: sp.Symbol) -> float:
        lo, hi = spec.travel.get(str(q), (-1.0, 1.0))
        return 1.0 if q in per else 0.5 * (hi - lo)

    def pick(section: str, name: str, value: float | None, rule: float) -> float:
        if value is None:
            ruled.append(f"{section}.{name}" if name else section)
            return float(rule)
        return float(value)

    friction = [
        pick("friction", str(q), given.friction.get(str(q)), 2 * FRICTION_DAMPING * M[i] * rate)
        for i, q in enumerate(dm.q)
    ]
    noise = [
        pick(
            "velocity_noise",
            str(q),
            given.velocity_noise.get(str(q)),
            NOISE_FRACTION * rate * scale(q),
        )
        for q in dm.q
    ]
    lag = pick("lag", "", given.lag, LAG_FRACTION / rate)
    delay = pick("delay", "", given.delay, DELAY_FRACTION / rate)
    return Ranges(np.array(friction), np.array(noise), lag, delay, rate, tuple(ruled))


def joint_friction_mu(built: Built) -> np.ndarray:
    """The top of the joint-friction sweep per coordinate (:func:`sweep_ranges`)."""
    return sweep_ranges(built).friction


def criteria(built: Built, steps: int = DEFAULT_STEPS, seed: int = SWEEP_SEED) -> list[Criterion]:
    """The swept criteria of ``built`` (see the module docstring); the noise runs are seeded
    ``seed``, ``seed + 1``, ... in order."""
    spec, dm = built.spec, built.derived
    dt = float(spec.control.sample_time or 0.01)
    seeds = iter(range(seed, seed + 10**9))
    out: list[Criterion] = []
    for name, role in parameter_roles(built).items():
        nominal = spec.parameters[name]
        rel = np.linspace(-PARAM_SPAN, PARAM_SPAN, steps)
        vals = tuple(_scaled(nominal, r) for r in rel)
        out.append(
            Criterion(
                name,
                "parameter",
                role,
                vals,
                tuple(Disturbances(params={name: v}) for v in vals),
                f"{role} {name} = {nominal:g} -25 %..+25 %",
            )
        )
    ranges = sweep_ranges(built)
    mu = ranges.friction
    frac = np.linspace(0.0, 1.0, steps)
    out.append(
        Criterion(
            "joint friction",
            "friction",
            "fraction of mu",
            tuple(map(float, frac)),
            tuple(Disturbances(friction=tuple(f * mu)) for f in frac),
            "viscous " + ", ".join(f"{q}: 0..{m:g}" for q, m in zip(dm.q, mu, strict=True)),
        )
    )
    out.append(_noise_criterion(built, ranges.velocity_noise, dt, steps, seeds))
    top = input_noise_bound(built)
    lim = input_limits(built)
    frac = np.linspace(0.0, 1.0, steps)
    out.append(
        Criterion(
            "input noise",
            "input_noise",
            "fraction of the feasibility bound",
            tuple(map(float, frac)),
            tuple(Disturbances(u_std=tuple(map(float, f * top)), seed=next(seeds)) for f in frac),
            "std 0.."
            + ", ".join(
                f"{t:.3g} ({100 * t / m:.2g} % of the limit {m:g})"
                for t, m in zip(top, lim, strict=True)
            )
            + ", the feasibility bound",
        )
    )
    lag = np.linspace(0.0, ranges.lag, steps)
    out.append(
        Criterion(
            "actuator lag",
            "lag",
            "s",
            tuple(map(float, lag)),
            tuple(Disturbances(lag=float(v)) for v in lag),
            f"first-order, time constant 0..{ranges.lag * 1e3:.3g} ms",
        )
    )
    delay = np.linspace(0.0, ranges.delay, steps)
    out.append(
        Criterion(
            "delay",
            "delay",
            "s",
            tuple(map(float, delay)),
            tuple(Disturbances(delay=float(v)) for v in delay),
            f"measurement, 0..{ranges.delay * 1e3:.3g} ms",
        )
    )
    return out


def _noise_criterion(
    built: Built, top: np.ndarray, dt: float, steps: int, seeds: Iterator[int]
) -> Criterion:
    """The measurement-noise criterion: velocity noise from 0 to ``top`` (per coordinate), with
    the position noise that gives it when velocities are differenced at ``dt``. Swept by the
    velocity std when every coordinate has the same top, else by the fraction of the tops."""
    dm = built.derived
    sig = [np.linspace(0.0, t, steps) for t in top]  # per coordinate, as linspace(0, top)

    def meas(k: int) -> tuple[float, ...]:
        std = np.zeros(dm.nx)
        for q, v, s in zip(dm.q, dm.qd, sig, strict=True):
            std[dm.state_index(v)] = s[k]
            std[dm.state_index(q)] = s[k] * dt / math.sqrt(2.0)
        return tuple(map(float, std))

    one = bool(np.all(top == top[0]))
    if one:
        detail = f"velocities 0..{top[0]:g}, positions 0..{top[0] * dt / math.sqrt(2):.3g}"
    else:
        detail = ", ".join(
            f"{v}: 0..{t:.3g} ({q}: 0..{t * dt / math.sqrt(2):.3g})"
            for q, v, t in zip(dm.q, dm.qd, top, strict=True)
        )
    return Criterion(
        "measurement noise",
        "measurement_noise",
        "velocity std" if one else "fraction of the top std",
        tuple(map(float, sig[0] if one else np.linspace(0.0, 1.0, steps))),
        tuple(Disturbances(meas_std=meas(k), seed=next(seeds)) for k in range(steps)),
        detail,
    )


def input_limits(built: Built) -> np.ndarray:
    """Per input, the magnitude of its limit (1 where unlimited)."""
    spec = built.spec
    out = []
    for n in spec.inputs:
        lo, hi = spec.control.limits.get(n, (-math.inf, math.inf))
        out.append(max(abs(lo), abs(hi)) if math.isfinite(lo) and math.isfinite(hi) else 1.0)
    return np.array(out, dtype=float)


def input_noise_bound(
    built: Built, hold: float = HOLD_TIME, probability: float = FEASIBLE
) -> np.ndarray:
    """Per input, the std of white input noise beyond which no controller meets the criterion.

    Noise ``n`` held over one control period moves the state, at the next sample, by
    ``Bd n`` (``Bd`` of the ZOH model at the balance equilibrium), whatever the controller
    does: the controller acts on what it has measured, and ``n`` is independent of that. The
    best any controller can do is to put each velocity's predictable part at 0, so that each
    sample's velocity is ``Bd[v, j] n`` alone; over the ``N = hold / dt`` samples of the hold,
    all stay below the criterion's tolerance ``tol_v`` (``VELOCITY_TOL``, but for a free
    coordinate: :func:`~modelgen.sim.simulate.velocity_tolerances`) with probability
    ``(2 Phi(tol_v / (|Bd[v, j]| sigma)) - 1)^N``. This returns, per input ``j`` alone,
    the ``sigma`` that makes that ``probability`` for its most sensitive velocity ``v``: an upper
    bound on what any causal controller can hold (other velocities, plant steps between samples
    and a longer hold only make it harder). A model without a sample time is taken at the
    sweep's 0.01 s; an input that does not reach any velocity within one period has no such
    bound, and its sweep goes up to its limit (1 where unlimited) instead.
    """
    from scipy.stats import norm

    from ..dynamics.analysis import zoh

    disc = built.analysis.discrete
    if disc is not None:
        dt, Bd = disc.dt, disc.Bd
    else:
        dt = float(built.spec.control.sample_time or 0.01)
        lin = built.analysis.linearization
        Bd = zoh(lin.A, lin.B, dt)[1]
    tol = velocity_tolerances(built)  # VELOCITY_TOL, but for a free coordinate
    n = max(1, int(round(hold / dt)))
    c = float(norm.ppf((1.0 + probability ** (1.0 / n)) / 2.0))
    kicks = np.abs(Bd[list(tol), :])
    with np.errstate(divide="ignore"):  # inf where a velocity is not kicked
        bound = np.min(np.array(list(tol.values()))[:, None] / (c * kicks), axis=0)
    return np.where(np.max(kicks, axis=0) > 0, bound, input_limits(built))


def success(built: Built, run: LoopRun, tol: Tolerances | None = None) -> tuple[bool, float | None]:
    """(passed, settle time) of one run by the swing-up criterion (module docstring);
    ``tol``: :func:`~modelgen.sim.simulate.settle_tolerances` of ``built`` if already known."""
    if run.diverged:
        return False, None
    ts = settle_time(built, Run(run.t, run.x, run.u, run.mode), tolerances=tol)
    ok = ts is not None and ts <= SETTLE_WITHIN + 1e-9
    return bool(ok and _within_limits(built, run)), ts


def final_state_success(built: Built, run: LoopRun) -> bool:
    """The RealAIGym leaderboard's success test (module docstring), for comparison: the last
    state within ``FINAL_POSITION_EPS`` of upright on every coordinate and within
    ``FINAL_VELOCITY_EPS`` on every velocity, whatever the mode, with the input within its
    limits and no coordinate beyond its declared travel."""
    if run.diverged or not len(run.t):
        return False
    dm = built.derived
    err = np.abs(balance_error(built, run.x[-1]))
    pos = [dm.state_index(q) for q in dm.q]
    vel = [dm.state_index(v) for v in dm.qd]
    near = bool(np.all(err[pos] < FINAL_POSITION_EPS) and np.all(err[vel] < FINAL_VELOCITY_EPS))
    return near and _within_limits(built, run)


def _within_limits(built: Built, run: LoopRun) -> bool:
    """The controller's input within its limits at every tick and no coordinate beyond its
    declared travel."""
    lim = built.spec.control.limits
    for j, n in enumerate(built.spec.inputs):
        lo, hi = lim.get(n, (-math.inf, math.inf))
        if not (np.all(run.u[:, j] >= lo - 1e-9) and np.all(run.u[:, j] <= hi + 1e-9)):
            return False
    return not off_the_rail(built, run)


def off_the_rail(built: Built, run: LoopRun) -> bool:
    """Whether a coordinate went beyond its declared travel (``travel``) at some tick; never
    for a model that declares none."""
    return bool(off_travel(built, run.x))


def failure(built: Built, run: LoopRun, ok: bool, tol: Tolerances | None = None) -> str | None:
    """Why a run failed, the first that applies: ``diverged``; ``rail`` (a coordinate beyond
    its declared travel); ``no balance`` (never in BALANCE mode); ``lost balance`` (BALANCE
    reached but not kept through the last 3 s); ``velocity`` or ``position`` (in BALANCE to the
    end, but a velocity at or above its tolerance or a coordinate off upright). None for a
    success. ``tol`` as for :func:`success`."""
    if ok:
        return None
    if run.diverged:
        return "diverged"
    if off_the_rail(built, run):
        return "rail"
    if not np.any(run.mode == Mode.BALANCE):
        return "no balance"
    dt = run.t[1] - run.t[0] if len(run.t) > 1 else 1.0
    tail = slice(len(run.t) - int(round(HOLD_TIME / dt)), None)
    if not np.all(run.mode[tail] == Mode.BALANCE):
        return "lost balance"
    speeds = (tol or settle_tolerances(built)).velocity
    if any(np.max(np.abs(run.x[tail, i])) >= v for i, v in speeds.items()):
        return "velocity"
    return "position"


# -- one run of a sweep, in whichever process runs it -----------------------------------------
#: a run of a sweep: (criterion index, step index)
Task = tuple[int, int]


@dataclass(frozen=True, slots=True)
class RunResult:
    """The verdict of one run of a sweep (:func:`run_task`), in whichever process ran it; a
    Dask worker sends its fields in this order (:data:`RESULT_FIELDS`)."""

    #: the task: the criterion's index and the step's (or the Monte Carlo plant's)
    criterion: int
    step: int
    #: the success test (:func:`success`) and the settle time it found, if any (s)
    success: bool
    settle: float | None
    diverged: bool
    #: why it failed (:func:`failure`), None when it succeeded
    failure: str | None
    #: the RealAIGym leaderboard's final-state test (:func:`final_state_success`)
    final: bool
    #: the controller in FAULT mode at some tick
    fault: bool


#: the fields of a :class:`RunResult`, in order, as a Dask worker's answer is checked
#: (:func:`~modelgen.sim.executors.plain_results`)
RESULT_FIELDS = ("task", "task", "bool", "number|none", "bool", "text|none", "bool", "bool")
_WORKER: dict = {}


def prepare_worker(
    built: Built, substeps: int, crits: list[Criterion], estimator: bool = False
) -> None:
    """Make this process ready to run tasks of the sweep of ``crits`` (see :func:`run_task`)."""
    _WORKER.update(
        built=built,
        loop=closed_loop(built, substeps=substeps),
        crits=crits,
        x0=initial_state(built),
        tol=settle_tolerances(built),
        estimator=estimator,
        cpu=tuple(map(float, counts_per_unit(built.spec, built.derived))),
    )


def run_task(task: Task) -> RunResult:
    """One closed-loop run of the prepared sweep (:func:`prepare_worker`)."""
    ci, si = task
    w = _WORKER
    loop: ClosedLoop = w["loop"]
    d = w["crits"][ci].disturbances[si]
    if w["estimator"]:  # as flashed: the estimator reads the model's encoders
        d = replace(d, estimator=True, counts_per_unit=w["cpu"])
    run = loop.run(w["x0"], DURATION, d)
    ok, ts = success(w["built"], run, w["tol"])
    return RunResult(
        ci,
        si,
        ok,
        ts,
        run.diverged,
        failure(w["built"], run, ok, w["tol"]),
        final_state_success(w["built"], run),
        bool(np.any(run.mode == Mode.FAULT)),
    )


def prepare(built: Built, job: JobSettings) -> None:
    """The protocol interface of :mod:`modelgen.sim.executors`: ready this process for the runs
    of ``job`` (a :class:`~modelgen.sim.executors.SweepJob`) on ``built``: its swept criteria,
    then its Monte Carlo criterion if it has one (:func:`job_criteria`)."""
    crits, mc = job_criteria(built, job)
    prepare_worker(built, job.substeps, crits + ([] if mc is None else [mc]), job.estimator)


#: the protocol interface's run: one task of the prepared job
run = run_task


def nominal_success(built: Built, substeps: int | None = None) -> bool:
    """Whether the controller swings up and settles on the nominal plant, from down, by the
    sweep's success test."""
    loop = closed_loop(built, substeps=substeps or plant_step_substeps(built))
    run = loop.run(initial_state(built), DURATION, Disturbances())
    return success(built, run)[0]
