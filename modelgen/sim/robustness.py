"""``modelgen robustness``: how far the generated controller holds when the plant is not the model.

In the manner of the RealAIGym double-pendulum benchmark: from rest at the down equilibrium,
one criterion at a time, each swept over ``steps`` values (21 by default), one closed-loop run per
value through the C runner (:mod:`modelgen.sim.closedloop`), success by the settle criterion.
Criteria:

* every mass, length, inertia and friction parameter of the plant from -25 % to +25 % (the
  controller keeps the nominal design); which parameters these are is read from the model's
  structure (:func:`parameter_roles`), so gravity, motor constants and the like are not swept;
* extra viscous joint friction from 0 to the pendubot's specified mu (models/pendubot_friction.yaml:
  0.007 and 0.002 N m s/rad) on the first and the other coordinates;
* Gaussian measurement noise from 0 to 0.5 rad/s (m/s) on the velocities, with the position noise
  that gives such velocity noise when velocities are differenced from positions at the sample
  time (sigma_q = sigma_v dt / sqrt 2);
* Gaussian input noise, white and held over each control period, from 0 to the *feasibility
  bound* of :func:`input_noise_bound`: the level at which even an ideal controller (one that
  cancels each period's noise at the next sample) keeps the most sensitive velocity below the
  criterion's 0.1 through the 3 s hold only half the time. Beyond it no causal controller can
  pass more often than not, so the sweep spans the range in which the criterion can be met;
* a first-order actuator lag with time constant 0 to 20 ms (RealAIGym's slowest torque response,
  factor 0.1 per 2 ms step, is about 19 ms);
* a transport delay of the measurement from 0 to 40 ms.

Success: the state reaches, within 15 s, and then holds for 3 s every coordinate within 0.05 rad
(m) of upright (a free coordinate such as the Furuta arm within 0.3 rad of its start; angles,
the arm's too, modulo a full turn, as the controller counts them) and every velocity below 0.1,
in BALANCE mode, with the controller's input always within its limits, every
linear coordinate (the cart) within 0.5 m, and no divergence. Score: the fraction of successes
per criterion; the overall score is the mean of the criterion scores.

Beside it, from the same runs, the score by the RealAIGym leaderboard's own success test
(:func:`final_state_success`): only the *final* state counts, each coordinate within 0.35 rad
(m) of upright and each velocity within 1.0 rad/s (its ``eps = [0.35, 0.35, 1.0, 1.0]`` with
``check_only_final_state = True``), the input and rail limits as above. It is 7 to 10 times
looser than the swing-up criterion and does not ask for a hold, so it is reported for comparison
with that leaderboard's scores only; the swing-up criterion stays the score.
"""

from __future__ import annotations

import json
import math
import multiprocessing as mp
import os
import sys
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import sympy as sp

from ..control.estimator import counts_per_unit, encoders
from ..control.reference import Mode
from ..pipeline import Built
from .closedloop import ClosedLoop, Disturbances, LoopRun, closed_loop
from .simulate import (
    HOLD_TIME,
    VELOCITY_TOL,
    Run,
    balance_error,
    initial_state,
    position_tolerances,
    settle_time,
)

SETTLE_WITHIN = 15.0  # s
DURATION = SETTLE_WITHIN + HOLD_TIME  # s
RAIL = 0.5  # m, |linear coordinate| limit (the cart-pole's rail)
PARAM_SPAN = 0.25  # +-25 %
PENDUBOT_MU = (0.007, 0.002)  # N m s/rad, models/pendubot_friction.yaml
VELOCITY_NOISE = 0.5  # rad/s (m/s), top of the sweep
FEASIBLE = 0.5  # ideal controller's hold probability at the top
LAG = 0.02  # s, top of the sweep
DELAY = 0.04  # s, top of the sweep
PLANT_STEP = 0.5e-3  # s, at most: the plant's RK4 step
DEFAULT_STEPS = 21
FINAL_POSITION_EPS = 0.35  # rad (m), RealAIGym leaderboard: final state only
FINAL_VELOCITY_EPS = 1.0  # rad/s (m/s)


@dataclass(frozen=True)
class Criterion:
    """One swept criterion: its name, what is swept, the swept values and how a value becomes
    a :class:`~modelgen.sim.closedloop.Disturbances`."""

    name: str
    kind: str  # parameter | friction | measurement_noise | input_noise | lag | delay
    unit: str
    values: tuple[float, ...]  # the swept quantity per step (in ``unit``)
    disturbances: tuple[Disturbances, ...] = field(repr=False)
    detail: str = ""


def parameter_roles(built: Built) -> dict[str, str]:
    """Which parameters are masses, lengths, inertias or frictions, by where they stand.

    A parameter in a body's ``mass`` is a mass, in its ``inertia`` an inertia, in its ``com``
    (the geometry) a length; a parameter whose generalised force depends on a velocity through
    it (``-b*x_dot``) is a friction. Gravity and everything else (motor constants, ...) have no
    role and are not swept. Models without bodies (energies or equations forms) fall back on the
    conventional names: ``m*``/``M*`` mass, ``l*``/``L*`` length, ``I*``/``J*``/``j*`` inertia,
    ``b*``/``mu*`` friction.
    """
    spec, dm = built.spec, built.derived
    names = set(spec.parameters)
    roles: dict[str, str] = {}

    def mark(exprs, role):
        for e in exprs:
            for s in sp.sympify(e).free_symbols:
                if s.name in names and s.name not in roles:
                    roles[s.name] = role

    bodies = spec.mechanics.bodies
    for b in bodies:
        mark([b.mass], "mass")
    for b in bodies:
        if b.inertia is not None:
            mark(
                list(sp.Matrix(b.inertia)) if isinstance(b.inertia, sp.MatrixBase) else [b.inertia],
                "inertia",
            )
    for b in bodies:
        mark(b.com, "length")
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


def plant_step_substeps(built: Built) -> int:
    """Plant RK4 steps per controller period: a plant step of at most 0.5 ms, at least 2."""
    dt = float(built.spec.control.sample_time or 0.01)
    return max(2, math.ceil(dt / PLANT_STEP - 1e-9))


def joint_friction_mu(built: Built) -> np.ndarray:
    """The top of the joint-friction sweep per coordinate: the pendubot's specified mu, the
    first value on the first coordinate, the second on every other."""
    return np.array([PENDUBOT_MU[min(i, 1)] for i in range(built.derived.nq)])


def criteria(built: Built, steps: int = DEFAULT_STEPS, seed: int = 1) -> list[Criterion]:
    """The swept criteria of ``built`` (see the module docstring); the noise runs are seeded
    ``seed``, ``seed + 1``, ... in order."""
    spec, dm = built.spec, built.derived
    dt = float(spec.control.sample_time or 0.01)
    seeds = iter(range(seed, seed + 10**9))
    out: list[Criterion] = []
    for name, role in parameter_roles(built).items():
        nominal = spec.parameters[name]
        rel = np.linspace(-PARAM_SPAN, PARAM_SPAN, steps)
        vals = tuple(float(nominal * (1 + r)) for r in rel)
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
    mu = joint_friction_mu(built)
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
    sig_v = np.linspace(0.0, VELOCITY_NOISE, steps)

    def meas(sv: float) -> tuple[float, ...]:
        std = np.zeros(dm.nx)
        for q, v in zip(dm.q, dm.qd, strict=True):
            std[dm.state_index(v)] = sv
            std[dm.state_index(q)] = sv * dt / math.sqrt(2.0)
        return tuple(map(float, std))

    out.append(
        Criterion(
            "measurement noise",
            "measurement_noise",
            "velocity std",
            tuple(map(float, sig_v)),
            tuple(Disturbances(meas_std=meas(s), seed=next(seeds)) for s in sig_v),
            f"velocities 0..{VELOCITY_NOISE:g}, "
            f"positions 0..{VELOCITY_NOISE * dt / math.sqrt(2):.3g}",
        )
    )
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
    lag = np.linspace(0.0, LAG, steps)
    out.append(
        Criterion(
            "actuator lag",
            "lag",
            "s",
            tuple(map(float, lag)),
            tuple(Disturbances(lag=float(v)) for v in lag),
            f"first-order, time constant 0..{LAG * 1e3:g} ms",
        )
    )
    delay = np.linspace(0.0, DELAY, steps)
    out.append(
        Criterion(
            "delay",
            "delay",
            "s",
            tuple(map(float, delay)),
            tuple(Disturbances(delay=float(v)) for v in delay),
            f"measurement, 0..{DELAY * 1e3:g} ms",
        )
    )
    return out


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
    all stay below the criterion's ``VELOCITY_TOL`` with probability
    ``(2 Phi(VELOCITY_TOL / (|Bd[v, j]| sigma)) - 1)^N``. This returns, per input ``j`` alone,
    the ``sigma`` that makes that ``probability`` for its most sensitive velocity ``v``: an upper
    bound on what any causal controller can hold (other velocities, plant steps between samples
    and a longer hold only make it harder). A model without a sample time is taken at the
    sweep's 0.01 s; an input that does not reach any velocity within one period has no such
    bound, and its sweep goes up to its limit (1 where unlimited) instead.
    """
    from scipy.stats import norm

    from ..dynamics.analysis import zoh

    dm, disc = built.derived, built.analysis.discrete
    if disc is not None:
        dt, Bd = disc.dt, disc.Bd
    else:
        dt = float(built.spec.control.sample_time or 0.01)
        lin = built.analysis.linearization
        Bd = zoh(lin.A, lin.B, dt)[1]
    vel = [dm.state_index(v) for v in dm.qd]
    n = max(1, int(round(hold / dt)))
    c = float(norm.ppf((1.0 + probability ** (1.0 / n)) / 2.0))
    kick = np.max(np.abs(Bd[vel, :]), axis=0)
    with np.errstate(divide="ignore"):
        bound = VELOCITY_TOL / (c * kick)
    return np.where(kick > 0, bound, input_limits(built))


def success(
    built: Built, run: LoopRun, tol: dict[int, float] | None = None
) -> tuple[bool, float | None]:
    """(passed, settle time) of one run by the swing-up criterion (module docstring)."""
    if run.diverged:
        return False, None
    ts = settle_time(
        built,
        Run(run.t, run.x, run.u, run.mode),
        position_tol=position_tolerances(built) if tol is None else tol,
    )
    ok = ts is not None and ts <= SETTLE_WITHIN + 1e-9
    return bool(ok and _within_limits(built, run)), ts


def final_state_success(built: Built, run: LoopRun) -> bool:
    """The RealAIGym leaderboard's success test (module docstring), for comparison: the last
    state within ``FINAL_POSITION_EPS`` of upright on every coordinate and within
    ``FINAL_VELOCITY_EPS`` on every velocity, whatever the mode, with the input within its
    limits and no linear coordinate off the rail."""
    if run.diverged or not len(run.t):
        return False
    dm = built.derived
    err = np.abs(balance_error(built, run.x[-1]))
    pos = [dm.state_index(q) for q in dm.q]
    vel = [dm.state_index(v) for v in dm.qd]
    near = bool(np.all(err[pos] < FINAL_POSITION_EPS) and np.all(err[vel] < FINAL_VELOCITY_EPS))
    return near and _within_limits(built, run)


def _within_limits(built: Built, run: LoopRun) -> bool:
    """The controller's input within its limits at every tick and no linear coordinate off
    the rail."""
    lim = built.spec.control.limits
    for j, n in enumerate(built.spec.inputs):
        lo, hi = lim.get(n, (-math.inf, math.inf))
        if not (np.all(run.u[:, j] >= lo - 1e-9) and np.all(run.u[:, j] <= hi + 1e-9)):
            return False
    return not off_the_rail(built, run)


def off_the_rail(built: Built, run: LoopRun) -> bool:
    """Whether a linear (non-angle) coordinate went beyond RAIL at any tick."""
    from ..control.laws import periodic_coordinates

    dm = built.derived
    per = periodic_coordinates(dm)
    return any(np.max(np.abs(run.x[:, dm.state_index(q)])) > RAIL for q in dm.q if q not in per)


def failure(built: Built, run: LoopRun, ok: bool) -> str | None:
    """Why a run failed, the first that applies: ``diverged``; ``rail`` (a linear coordinate
    beyond 0.5 m); ``no balance`` (never in BALANCE mode); ``lost balance`` (BALANCE reached but
    not kept through the last 3 s); ``velocity`` or ``position`` (in BALANCE to the end, but a
    velocity above 0.1 or a coordinate off upright). None for a success."""
    if ok:
        return None
    if run.diverged:
        return "diverged"
    if off_the_rail(built, run):
        return "rail"
    dm = built.derived
    if not np.any(run.mode == Mode.BALANCE):
        return "no balance"
    dt = run.t[1] - run.t[0] if len(run.t) > 1 else 1.0
    tail = slice(len(run.t) - int(round(HOLD_TIME / dt)), None)
    if not np.all(run.mode[tail] == Mode.BALANCE):
        return "lost balance"
    if any(np.max(np.abs(run.x[tail, dm.state_index(v)])) >= 0.1 for v in dm.qd):
        return "velocity"
    return "position"


# -- the sweep, over processes -------------------------------------------------------------------
_WORKER: dict = {}


def _init_worker(
    built: Built, substeps: int, crits: list[Criterion], estimator: bool = False
) -> None:
    _WORKER.update(
        built=built,
        loop=closed_loop(built, substeps=substeps),
        crits=crits,
        x0=initial_state(built),
        tol=position_tolerances(built),
        estimator=estimator,
        cpu=tuple(map(float, counts_per_unit(built.spec, built.derived))),
    )


def _one(task: tuple[int, int]) -> tuple[int, int, bool, float | None, bool, str | None, bool]:
    ci, si = task
    w = _WORKER
    loop: ClosedLoop = w["loop"]
    d = w["crits"][ci].disturbances[si]
    if w["estimator"]:  # as flashed: the estimator reads the model's encoders
        d = replace(d, estimator=True, counts_per_unit=w["cpu"])
    run = loop.run(w["x0"], DURATION, d)
    ok, ts = success(w["built"], run, w["tol"])
    return (
        ci,
        si,
        ok,
        ts,
        run.diverged,
        failure(w["built"], run, ok),
        final_state_success(w["built"], run),
    )


@dataclass
class Result:
    """All runs of one sweep."""

    built: Built
    crits: list[Criterion]
    ok: np.ndarray  # (criteria, steps) bool
    settle: np.ndarray  # (criteria, steps) float, nan where not settled
    diverged: np.ndarray  # (criteria, steps) bool
    substeps: int
    reasons: list[list[str | None]] = field(default_factory=list)  # per criterion and step
    estimator: bool = False  # the generated estimator in the loop (see :func:`sweep`)
    ok_final: np.ndarray | None = None  # (criteria, steps) bool, by final_state_success

    @property
    def scores(self) -> np.ndarray:
        return self.ok.mean(axis=1)

    @property
    def mean(self) -> float:
        return float(self.scores.mean())

    @property
    def final_scores(self) -> np.ndarray:
        """Per criterion, the fraction of runs that pass :func:`final_state_success`."""
        return self.ok_final.mean(axis=1)

    def table(self) -> str:
        """The terminal summary: the configuration, a line per criterion, the means."""
        lines = [CONFIG_ESTIMATOR if self.estimator else CONFIG_ALONE]
        for c, sc, ok in zip(self.crits, self.scores, self.ok, strict=True):
            lines.append(f"{c.name:>20s}  {sc:.2f}  {''.join('#' if v else '.' for v in ok)}")
        lines.append(f"{'mean':>20s}  {self.mean:.3f}")
        lines.append(
            f"{'final state only':>20s}  {self.final_scores.mean():.3f}  (RealAIGym's "
            "test, for comparison)"
        )
        return "\n".join(lines)


def sweep(
    built: Built,
    steps: int = DEFAULT_STEPS,
    jobs: int | None = None,
    progress: bool = True,
    substeps: int | None = None,
    seed: int = 1,
    estimator: bool = False,
) -> Result:
    """Run every criterion at every step, over ``jobs`` processes (default: all cores).

    ``estimator``: the configuration "controller + generated estimator" -- the measured state
    (delayed, noisy) reaches the controller only through the model's outputs, of its coordinates
    read by the model's encoders, 8192 counts by default
    (:func:`~modelgen.control.estimator.counts_per_unit`),
    and the generated ``<name>_estimator_step`` (:class:`~modelgen.sim.closedloop.Disturbances`);
    False: "controller alone", fed the measured full state."""
    from tqdm import tqdm

    substeps = substeps or plant_step_substeps(built)
    crits = criteria(built, steps, seed)
    closed_loop(built, substeps=substeps)  # compile once, before the workers start
    tasks = [(ci, si) for ci in range(len(crits)) for si in range(steps)]
    ok = np.zeros((len(crits), steps), dtype=bool)
    settle = np.full((len(crits), steps), np.nan)
    div = np.zeros((len(crits), steps), dtype=bool)
    final = np.zeros((len(crits), steps), dtype=bool)
    jobs = jobs or os.cpu_count() or 1
    bar = tqdm(
        total=len(tasks),
        desc=f"robustness {built.spec.name}" + (" + estimator" if estimator else ""),
        unit="run",
        file=sys.stderr,
        disable=not progress,
    )

    reasons: list[list[str | None]] = [[None] * steps for _ in crits]

    def record(r):
        ci, si, good, ts, dv, why, fin = r
        ok[ci, si], div[ci, si], final[ci, si] = good, dv, fin
        reasons[ci][si] = why
        settle[ci, si] = np.nan if ts is None else ts
        bar.update()

    if jobs == 1:
        _init_worker(built, substeps, crits, estimator)
        for t in tasks:
            record(_one(t))
    else:
        ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
        with ctx.Pool(
            jobs, initializer=_init_worker, initargs=(built, substeps, crits, estimator)
        ) as pool:
            for r in pool.imap_unordered(_one, tasks, chunksize=max(1, len(tasks) // (8 * jobs))):
                record(r)
    bar.close()
    return Result(built, crits, ok, settle, div, substeps, reasons, estimator, final)


# -- output ---------------------------------------------------------------------------------
CONFIG_ALONE = "controller alone (fed the measured full state)"
CONFIG_ESTIMATOR = (
    "controller + generated estimator (fed the estimate from the measured outputs only)"
)


def _criteria_json(res: Result) -> list[dict]:
    crit = []
    for c, ok, st, dv, sc, why, fin, fsc in zip(
        res.crits,
        res.ok,
        res.settle,
        res.diverged,
        res.scores,
        res.reasons,
        res.ok_final,
        res.final_scores,
        strict=True,
    ):
        crit.append(
            {
                "name": c.name,
                "kind": c.kind,
                "unit": c.unit,
                "detail": c.detail,
                "values": list(c.values),
                "success": [bool(v) for v in ok],
                "settle_time": [None if np.isnan(v) else float(v) for v in st],
                "diverged": [bool(v) for v in dv],
                "failure": list(why),
                "score": float(sc),
                "success_final_state": [bool(v) for v in fin],
                "score_final_state": float(fsc),
            }
        )
    return crit


FINAL_STATE_NOTE = (
    f"for comparison with the RealAIGym leaderboard only: its success test, the final state "
    f"alone within {FINAL_POSITION_EPS:g} rad (m) of upright on every coordinate and "
    f"{FINAL_VELOCITY_EPS:g} rad/s on every velocity (eps = [0.35, 0.35, 1.0, 1.0], "
    f"check_only_final_state), on the same runs; the score is the swing-up criterion's"
)


def _final_json(res: Result) -> dict:
    return {
        "mean_score": float(res.final_scores.mean()),
        "min_score": float(res.final_scores.min()),
        "note": FINAL_STATE_NOTE,
    }


def to_json(res: Result, command: str, with_estimator: Result | None = None) -> dict:
    """The content of ``robustness.json``: the configuration "controller alone" at the top
    level, "controller + generated estimator" under ``with_estimator`` when given."""
    b = res.built
    crit = _criteria_json(res)
    out = {
        "model": b.spec.name,
        "command": command,
        "steps": int(res.ok.shape[1]),
        "x0": "down",
        "duration": DURATION,
        "settle_within": SETTLE_WITHIN,
        "hold": HOLD_TIME,
        "sample_time": float(b.spec.control.sample_time or 0.01),
        "plant_substeps": res.substeps,
        "configuration": CONFIG_ALONE,
        "criteria": crit,
        "mean_score": res.mean,
        "min_score": float(res.scores.min()),
        "final_state": _final_json(res),
        "input_noise_bound": {
            "std": dict(zip(b.spec.inputs, map(float, input_noise_bound(b)), strict=True)),
            "note": "the top of the input-noise sweep: white noise held over each control "
            "period at which even an ideal controller keeps the most sensitive "
            f"velocity below {VELOCITY_TOL:g} through the {HOLD_TIME:g} s hold only "
            f"with probability {FEASIBLE:g}",
        },
    }
    if with_estimator is not None:
        e = with_estimator
        out["with_estimator"] = {
            "configuration": CONFIG_ESTIMATOR,
            "criteria": _criteria_json(e),
            "mean_score": e.mean,
            "min_score": float(e.scores.min()),
            "final_state": _final_json(e),
            "note": "measurement noise: only the outputs (positions) of the noisy measured "
            "state reach the estimator, so the velocity noise of the sweep does not "
            "apply in this configuration; the position noise does",
        }
    return out


def _table(res: Result) -> list[str]:
    lines = [
        "| criterion | swept | score | per step (# pass, . fail) | failures "
        "| final state only (RealAIGym) |",
        "|---|---|---|---|---|---|",
    ]
    for c, ok, sc, why, fsc in zip(
        res.crits, res.ok, res.scores, res.reasons, res.final_scores, strict=True
    ):
        marks = "".join("#" if v else "." for v in ok)
        counts = {r: why.count(r) for r in dict.fromkeys(w for w in why if w)}
        fails = ", ".join(f"{r} {k}" for r, k in counts.items()) or "-"
        detail = c.detail
        if res.estimator and c.kind == "measurement_noise":
            detail += " (only the position noise reaches the estimator)"
        lines.append(f"| {c.name} | {detail} | {sc:.2f} | `{marks}` | {fails} | {fsc:.2f} |")
    f = res.final_scores
    lines += [
        "",
        f"Mean score: **{res.mean:.3f}** (lowest criterion {res.scores.min():.2f}); "
        f"by the RealAIGym leaderboard's final-state test {f.mean():.3f} (lowest "
        f"{f.min():.2f})",
    ]
    return lines


def to_markdown(res: Result, command: str, with_estimator: Result | None = None) -> str:
    """Tables: criterion, what is swept, score, success per step (``#`` pass, ``.`` fail), one
    per configuration."""
    lines = [
        f"# Robustness of {res.built.spec.name}",
        "",
        f"`{command}`: from rest at the down equilibrium, one criterion at a time, "
        f"{res.ok.shape[1]} steps each; success = settled within {SETTLE_WITHIN:g} s and "
        f"held {HOLD_TIME:g} s (angles modulo a full turn).",
        "",
        f"## {CONFIG_ALONE[0].upper()}{CONFIG_ALONE[1:]}",
        "",
        *_table(res),
    ]
    if with_estimator is not None:
        lines += [
            "",
            f"## {CONFIG_ESTIMATOR[0].upper()}{CONFIG_ESTIMATOR[1:]}",
            "",
            "As flashed (firmware_sim/): each tick the outputs y of the measured state "
            "(delayed, with noise), its coordinates read by "
            f"{encoders(res.built.spec)[0]}-count encoders as the "
            "firmware's are, go to the generated `_estimator_step`, whose estimate "
            "the controller gets. The estimator measures no velocity: the measurement-"
            "noise sweep's velocity noise does not reach it, only its position noise "
            "(the noise that would give that velocity noise if the velocities were "
            "differenced); that criterion's velocity-noise reading holds only for the "
            "controller alone.",
            "",
            *_table(with_estimator),
        ]
    lines += [
        "",
        "Failures: *no balance* never reached BALANCE; *lost balance* reached it but "
        "did not keep it to the end; *velocity* / *position* balanced to the end but a "
        "velocity above 0.1 (a coordinate off upright) in the last 3 s; *rail* |x| > 0.5 m; "
        "*diverged* non-finite state.",
        "",
        f"Final state only (RealAIGym): {FINAL_STATE_NOTE}.",
        "",
    ]
    return "\n".join(lines)


def plot(res: Result, path: Path) -> None:
    """Heat map of success per criterion and step."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    n, steps = res.ok.shape
    fig, ax = plt.subplots(figsize=(9, 0.45 * n + 1.6))
    ax.imshow(
        res.ok.astype(float),
        cmap=ListedColormap(["#d62728", "#2ca02c"]),
        vmin=0,
        vmax=1,
        aspect="auto",
        interpolation="nearest",
    )
    ax.set_yticks(
        range(n),
        [
            (f"{c.unit} {c.name}" if c.kind == "parameter" else c.name) + f"  {s:.2f}"
            for c, s in zip(res.crits, res.scores, strict=True)
        ],
    )
    ticks = sorted({0, steps // 2, steps - 1})
    ax.set_xticks(ticks, ["min" if t == 0 else "max" if t == steps - 1 else "mid" for t in ticks])
    ax.set_xlabel("step of the sweep (parameters: -25 % .. +25 %; disturbances: 0 .. max)")
    ax.set_title(
        f"{res.built.spec.name}"
        + (" + estimator" if res.estimator else ", controller alone")
        + f": robustness, mean score {res.mean:.3f} (green: swung up and balanced)"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# -- the whole report --------------------------------------------------------------------------
def report(
    built: Built, steps: int = DEFAULT_STEPS, jobs: int | None = None, progress: bool = False
) -> tuple[Result, ...]:
    """The sweep of the controller alone, then (when the model has one) with the estimator."""
    res = sweep(built, steps, jobs, progress=progress)
    if not closed_loop(built, substeps=res.substeps).has_estimator:
        return (res,)
    return res, sweep(built, steps, jobs, progress=progress, estimator=True)


def write_report(results: tuple[Result, ...], command: str, out: Path) -> None:
    """``robustness.json``, ``.md`` and a PNG per configuration into ``out``."""
    res, est = results[0], (results[1] if len(results) > 1 else None)
    out.mkdir(parents=True, exist_ok=True)
    (out / "robustness.json").write_text(json.dumps(to_json(res, command, est), indent=2) + "\n")
    (out / "robustness.md").write_text(to_markdown(res, command, est))
    plot(res, out / "robustness.png")
    if est is not None:
        plot(est, out / "robustness_estimator.png")
