"""The RealAIGym v2 robustness protocol, as published, on the generated C controller.

Source read (not copied): ``dfki-ric-underactuated-lab/double_pendulum``,
``leaderboard/pendubot/robustness_v2/benchmark_controller.py`` (the settings),
``src/python/double_pendulum/analysis/benchmark.py`` (the runs), ``analysis/benchmark_scores.py``
(the scores), ``simulation/simulation.py`` and ``simulation/perturbations.py`` (noise, delay,
torque response, pulses), ``analysis/leaderboard.py`` (the performance metrics). See
``docs/realaigym.md``.

Each run: the closed loop of :mod:`modelgen.sim.closedloop` (plant RK4 at 2 ms, as many
substeps per controller period as make 2 ms), 10 s from the model's down equilibrium.
Success: the *final* state alone within ``EPS`` of the balance equilibrium (angles wrapped to a
full turn, their ``wrap_angles_top``; velocities not). Six criteria, 21 steps each; the score is
the mean of their success fractions (velocity and torque noise: a level passes when more than
half of its ``REPETITIONS`` runs pass). Every run is seeded by its index, so the result does not
depend on the executor.
"""

from __future__ import annotations

import math
import os
import sys
from dataclasses import dataclass, field, replace

import numpy as np
import numpy.typing as npt

from ..pipeline import Built
from . import REALAIGYM_STEPS
from .closedloop import ClosedLoop, Disturbances, LoopRun, closed_loop, pulse_samples
from .criteria import Task
from .executors import Executor, LocalProcesses, SweepJob
from .simulate import balance_error, initial_state

DT = 0.002  # s, their integrator step and control period
T_FINAL = 10.0  # s
STEPS = REALAIGYM_STEPS
EPS = (0.35, 0.35, 1.0, 1.0)  # final state: positions, velocities
REPETITIONS = 10  # per noise level
MEAS_NOISE_MAX = 0.5  # rad/s, velocities only ("vel")
U_NOISE_MAX = 1.1  # N m, actuated joints
U_RESPONSE = (0.1, 2.0)
DELAY_MAX = 0.04  # s, positions and velocities ("posvel")
PERTURBATION_RUNS = 50
PERTURBATIONS_PER_JOINT = 3
PERTURBATION_MIN_T_DIST = 1.0  # s
PERTURBATION_SIGMA = (0.05, 0.1)  # s
PERTURBATION_AMPLITUDE = (0.5, 5.0)  # N m
GEAR_RATIO = 6.0  # their DoublePendulumPlant default, which the benchmark's plants use
#: their model-parameter variations, in their order: (key, how, range)
#: how: "abs" the value itself, "rel" a factor on the nominal (their get_par_list)
MODEL_VARIATIONS = (
    ("Ir", "abs", (0.0, 1e-4)),
    ("m1r1", "rel", (0.75, 1.25)),
    ("I1", "rel", (0.75, 1.25)),
    ("b1", "abs", (-0.1, 0.1)),
    ("cf1", "abs", (-0.2, 0.2)),
    ("m2r2", "rel", (0.75, 1.25)),
    ("m2", "rel", (0.75, 1.25)),
    ("I2", "rel", (0.75, 1.25)),
    ("b2", "abs", (-0.1, 0.1)),
    ("cf2", "abs", (-0.2, 0.2)),
)
CRITERIA = (
    ("model", "Model"),
    ("measurement_noise", "Velocity noise"),
    ("u_noise", "Torque noise"),
    ("u_responsiveness", "Torque step response"),
    ("delay", "Time delay"),
    ("perturbation", "Perturbations"),
)
#: their simulation_v2 performance leaderboard: weights and normalisations of the RealAI score
PERF_WEIGHTS = {
    "swingup_time": 1.0,
    "energy": 1.0,
    "tau_cost": 1.0,
    "tau_smoothness": 1.0,
    "velocity_cost": 1.0,
}
PERF_NORMALIZE = {
    "swingup_time": 20.0,
    "energy": 60.0,
    "tau_cost": 20.0,
    "tau_smoothness": 0.1,
    "velocity_cost": 400.0,
}


def par_list(x0: float, lo: float, hi: float, n: int) -> np.ndarray:
    """Their ``get_par_list``: ``x0`` times ``linspace(lo, hi, n)`` (n made odd; from 0 when
    ``x0`` is 0)."""
    if x0 != 0:
        n = n + 1 if n % 2 == 0 else n
        return np.linspace(lo, hi, n) * x0
    return np.linspace(0, hi, n) * x0


def steps_of(how: str, rng: tuple[float, float], nominal: float, steps: int) -> np.ndarray:
    return (
        np.linspace(rng[0], rng[1], steps)
        if how == "abs"
        else par_list(nominal, rng[0], rng[1], steps)
    )


# -- what maps to what --------------------------------------------------------------------------
@dataclass(frozen=True)
class Mapping:
    """How one of their model variations reaches this model's plant (or why it does not)."""

    key: str
    target: str | None  # the parameter set, "friction[i]" or None: not mapped
    how: str  # text for the report
    nominal: float = 0.0  # their nominal of the varied quantity (m1 r1, I1, ...)


def model_mapping(built: Built) -> list[Mapping]:
    """Their 10 variations on this model, by parameter name (their names: m1 m2 l1 l2 r1 r2 I1
    I2 Ir gr b1 b2 cf1 cf2). ``m1r1``: ``r1 = value / m1`` (m1 kept); ``m2r2`` likewise;
    ``b1``/``b2``: the parameter when the model has it, else extra viscous friction of that
    value on coordinate 1/2 (their nominal b is 0); ``Ir``, ``cf``: the parameter or nothing."""
    prm = dict(built.spec.parameters)
    nq = built.derived.nq
    out = []
    for key, _how, _rng in MODEL_VARIATIONS:
        if key in ("m1r1", "m2r2"):
            m, r = f"m{key[1]}", f"r{key[1]}"
            if m in prm and r in prm:
                out.append(Mapping(key, r, f"{r} = value / {m} ({m} kept)", prm[m] * prm[r]))
            else:
                out.append(Mapping(key, None, f"not mapped: no parameters {m} and {r}"))
        elif key in ("b1", "b2"):
            i = int(key[1]) - 1
            if key in prm:
                out.append(Mapping(key, key, f"parameter {key} = value", prm[key]))
            elif i < nq:
                out.append(
                    Mapping(
                        key,
                        f"friction[{i}]",
                        f"no parameter {key}: extra viscous friction of coordinate "
                        f"{built.derived.q[i]} = value",
                        0.0,
                    )
                )
            else:
                out.append(Mapping(key, None, f"not mapped: no parameter {key}"))
        elif key in prm:
            out.append(Mapping(key, key, f"parameter {key}", prm[key]))
        else:
            out.append(Mapping(key, None, f"not mapped: no parameter {key}"))
    return out


# -- the runs ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Run:
    """One run of the protocol: its criterion, its step (level), its repetition."""

    criterion: str
    step: int
    rep: int
    value: float
    label: str
    disturbances: Disturbances = field(repr=False)


def gauss_pulses(
    rng: np.random.RandomState, n_per_joint: int = PERTURBATIONS_PER_JOINT
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Their ``get_random_gauss_perturbation_array`` draws, in their order, from ``rng``:
    (mu, sigma, amplitude), each 2 x ``n_per_joint`` (joint 1, joint 2)."""
    n = 2 * n_per_joint
    wiggle = (T_FINAL - (n + 1) * PERTURBATION_MIN_T_DIST) / n
    mu: list[float] = []
    for i in range(n):
        mu.append((0.0 if i == 0 else mu[-1]) + PERTURBATION_MIN_T_DIST + rng.rand() * wiggle)
    rng.shuffle(mu)
    mu_a = np.reshape(mu, (2, n_per_joint))
    s0, s1 = PERTURBATION_SIGMA
    sigma = s0 + rng.rand(2, n_per_joint) * (s1 - s0)
    a0, a1 = PERTURBATION_AMPLITUDE
    amp = rng.uniform(-(a1 - a0), a1 - a0, size=(2, n_per_joint))
    amp += a0 * np.sign(amp)
    return mu_a, sigma, amp


def pulse_array(mu: np.ndarray, sigma: np.ndarray, amp: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Their ``get_gaussian_perturbation_array`` at times ``t``: 2 x len(t)."""
    return np.array(
        [
            np.sum(
                [
                    a * np.exp(-((t - m) ** 2) / (2 * s**2))
                    for m, s, a in zip(mu[j], sigma[j], amp[j], strict=True)
                ],
                axis=0,
            )
            for j in range(2)
        ]
    )


def their_step_indices(n: int, dt: float = DT) -> np.ndarray:
    """The pulse sample their simulator applies at step k: ``int(t / dt)`` with ``t`` summed up
    ``dt`` by ``dt`` in floating point (80 % of the steps then take the sample before)."""
    out = np.empty(n, dtype=int)
    t = 0.0
    for k in range(n):
        out[k] = int(t / dt)
        t += dt
    return out


def joint_inputs(built: Built) -> dict[int, int]:
    """Their joint i -> our input j whose column of B is the unit torque on coordinate i alone
    (a joint no input drives alone gets no pulse: their plant multiplies the passive joint's
    torque by 0)."""
    import sympy as sp

    dm = built.derived
    B = sp.Matrix(dm.B).xreplace({s: sp.Float(v) for s, v in dm.params.items()})
    out: dict[int, int] = {}
    for j in range(dm.nu):
        col = [B[i, j] for i in range(dm.nq)]
        nz = [i for i, c in enumerate(col) if c != 0]
        if len(nz) == 1 and col[nz[0]].is_number and float(col[nz[0]]) == 1.0:
            out.setdefault(nz[0], j)
    return out


def protocol_runs(
    built: Built,
    loop: ClosedLoop,
    steps: int = STEPS,
    seed: int = 1,
    repetitions: int = REPETITIONS,
    perturbation_runs: int = PERTURBATION_RUNS,
) -> list[Run]:
    """Every run of the protocol on ``built``, in their order; run ``i`` is seeded ``seed + i``
    (noise generator, and numpy's RandomState for the pulses)."""
    dm = built.derived
    runs: list[Run] = []

    def add(crit: str, step: int, rep: int, value: float, label: str, d: Disturbances) -> None:
        runs.append(Run(crit, step, rep, float(value), label, d))

    si = 0
    for m, (key, how, rng) in zip(model_mapping(built), MODEL_VARIATIONS, strict=True):
        if m.target is None:
            continue
        for v in steps_of(how, rng, m.nominal, steps):
            add("model", si, 0, v, key, _variation_of(m, v, dm.nq, built))
            si += 1
    vel = [dm.state_index(v) for v in dm.qd]
    for k, s in enumerate(np.linspace(0.0, MEAS_NOISE_MAX, steps)):
        std = np.zeros(dm.nx)
        std[vel] = s
        for r in range(repetitions):
            add("measurement_noise", k, r, s, "sigma", Disturbances(meas_std=tuple(std)))
    for k, s in enumerate(np.linspace(0.0, U_NOISE_MAX, steps)):
        for r in range(repetitions):
            add("u_noise", k, r, s, "sigma", Disturbances(u_std=(float(s),) * dm.nu))
    for k, v in enumerate(np.linspace(U_RESPONSE[0], U_RESPONSE[1], steps)):
        add("u_responsiveness", k, 0, v, "k", Disturbances(u_response=float(v)))
    for k, v in enumerate(np.linspace(0.0, DELAY_MAX, steps)):
        # their delay: int(delay / dt) steps of 2 ms, positions and velocities
        add("delay", k, 0, v, "s", Disturbances(delay=int(v / DT) * DT))
    ji = joint_inputs(built)
    for r in range(perturbation_runs):
        add("perturbation", r, 0, float(r), "run", Disturbances())
    seeded = []
    for i, run in enumerate(runs):
        d = run.disturbances
        if run.criterion == "perturbation":
            d = Disturbances(pulse=_pulses(loop, np.random.RandomState(seed + i), ji))
        seeded.append(replace(run, disturbances=replace(d, seed=seed + i)))
    return seeded


def _variation_of(m: Mapping, value: float, nq: int, built: Built) -> Disturbances:
    target = m.target
    if target is None:
        raise ValueError(f"variation {m.key} is not mapped to this model: {m.how}")
    if target.startswith("friction["):
        fr = [0.0] * nq
        fr[int(target[len("friction[") : -1])] = float(value)
        return Disturbances(friction=tuple(fr), signed_friction=True)
    if m.key in ("m1r1", "m2r2"):
        mass = float(built.spec.parameters[f"m{m.key[1]}"])
        return Disturbances(params={target: float(value) / mass})
    return Disturbances(params={target: float(value)})


def _pulses(loop: ClosedLoop, rng: np.random.RandomState, ji: dict[int, int]) -> tuple:
    mu, sigma, amp = gauss_pulses(rng)
    h = loop.h
    ticks = int(round(T_FINAL / loop.dt)) + 1
    n = ticks * loop.substeps
    if abs(h - DT) < 1e-12:  # their samples, as their simulator indexes them
        grid = pulse_array(mu, sigma, amp, np.arange(0, T_FINAL, DT))
        idx = their_step_indices(n)
        ok = idx < grid.shape[1]
        per = np.zeros((2, n))
        per[:, ok] = grid[:, idx[ok]]
    else:  # another plant step: the pulses at the start of each substep
        per = pulse_array(mu, sigma, amp, np.arange(n) * h)
    return pulse_samples(loop, T_FINAL, {j: per[i] for i, j in ji.items()})


def protocol_substeps(built: Built) -> int:
    """Plant steps per controller period: the period in steps of 2 ms (at least 1)."""
    dt = float(built.spec.control.sample_time or 0.01)
    return max(1, int(round(dt / DT)))


def nominal_success(built: Built) -> bool:
    """Whether the nominal run (no disturbance) passes :func:`final_success`."""
    loop = closed_loop(built, substeps=protocol_substeps(built))
    return final_success(built, loop.run(initial_state(built), T_FINAL, Disturbances(seed=1)))


def final_success(built: Built, run: LoopRun) -> bool:
    """Their success test (``check_only_final_state``): the last state within ``EPS`` of the
    goal, positions wrapped to a full turn, no divergence. No other condition (their plant clips
    the torque, as ours does to the model's limits)."""
    if run.diverged or not len(run.t):
        return False
    return final_state_within(built, run.x[-1])


def final_state_within(built: Built, x: npt.ArrayLike) -> bool:
    dm = built.derived
    err = np.abs(balance_error(built, np.asarray(x, dtype=float)))
    pos = [dm.state_index(q) for q in dm.q]
    vel = [dm.state_index(v) for v in dm.qd]
    pe = EPS[0] if len(pos) else 0.0
    return bool(np.all(err[pos] < pe) and np.all(err[vel] < EPS[2]))


# -- workers -------------------------------------------------------------------------------------
_STATE: dict = {}


@dataclass(frozen=True, slots=True)
class RunResult:
    """The verdict of one run of the protocol (:func:`run`); a Dask worker sends its fields in
    this order (:data:`RESULT_FIELDS`)."""

    #: the run's index in the protocol's runs (:func:`protocol_runs`)
    index: int
    #: its success test (:func:`final_success`)
    success: bool
    diverged: bool
    #: the final state
    final: tuple[float, ...]


#: the fields of a :class:`RunResult`, in order, as a Dask worker's answer is checked
#: (:func:`~modelgen.sim.executors.plain_results`)
RESULT_FIELDS = ("task", "bool", "bool", "numbers")


def prepare(built: Built, job: SweepJob) -> None:
    """The protocol interface of :mod:`modelgen.sim.executors`: this process gets the job's
    runs, rebuilt from its settings (the same in every process: each run is seeded)."""
    opts = dict(job.options)
    loop = closed_loop(built, substeps=job.substeps)
    runs = protocol_runs(
        built, loop, job.steps, job.seed, opts["repetitions"], opts["perturbation_runs"]
    )
    _STATE.update(built=built, runs=runs, x0=initial_state(built), loop=loop)


def run(task: Task) -> RunResult:
    """The protocol interface's run: run ``task[0]`` of the prepared job."""
    i, _ = task
    run: Run = _STATE["runs"][i]
    loop: ClosedLoop = _STATE["loop"]
    res = loop.run(_STATE["x0"], T_FINAL, run.disturbances)
    return RunResult(
        i, final_success(_STATE["built"], res), res.diverged, tuple(map(float, res.x[-1]))
    )


@dataclass
class Report:
    built: Built
    runs: list[Run]
    ok: np.ndarray
    diverged: np.ndarray
    final: np.ndarray
    substeps: int
    mapping: list[Mapping]
    metrics: dict
    steps: int

    def fractions(self) -> dict[str, float]:
        out = {}
        for c, _ in CRITERIA:
            idx = [i for i, r in enumerate(self.runs) if r.criterion == c]
            if not idx:
                out[c] = float("nan")
                continue
            if c in ("measurement_noise", "u_noise"):
                levels = sorted({self.runs[i].step for i in idx})
                passed = [
                    np.mean([self.ok[i] for i in idx if self.runs[i].step == k]) > 0.5
                    for k in levels
                ]
                out[c] = float(np.mean(passed))
            else:
                out[c] = float(np.mean(self.ok[idx]))
        return out

    @property
    def score(self) -> float:
        return float(np.mean(list(self.fractions().values())))


def run_protocol(
    built: Built,
    steps: int = STEPS,
    jobs: int | None = None,
    seed: int = 1,
    progress: bool = False,
    executor: Executor | None = None,
    repetitions: int = REPETITIONS,
    perturbation_runs: int = PERTURBATION_RUNS,
) -> Report:
    """All runs of the protocol on ``executor`` (default ``jobs`` local processes, forked, or
    this process); ``steps``, ``repetitions``, ``perturbation_runs`` below the published 21, 10,
    50 only for tests."""
    from tqdm import tqdm

    substeps = protocol_substeps(built)
    loop = closed_loop(built, substeps=substeps)
    runs = protocol_runs(built, loop, steps, seed, repetitions, perturbation_runs)
    ok = np.zeros(len(runs), dtype=bool)
    div = np.zeros(len(runs), dtype=bool)
    final = np.zeros((len(runs), built.derived.nx))
    bar = tqdm(
        total=len(runs),
        desc=f"realaigym {built.spec.name}",
        unit="run",
        file=sys.stderr,
        disable=not progress,
    )

    def record(r: RunResult) -> None:
        ok[r.index], div[r.index], final[r.index] = r.success, r.diverged, r.final
        bar.update()

    job = SweepJob.of(
        built,
        substeps,
        steps,
        seed,
        False,
        protocol=__name__,
        options=(("repetitions", repetitions), ("perturbation_runs", perturbation_runs)),
    )
    executor = executor or LocalProcesses(jobs or os.cpu_count() or 1)
    try:
        executor.map(job, built, [(i, 0) for i in range(len(runs))], record)
    finally:
        bar.close()
    nominal = loop.run(initial_state(built), T_FINAL, Disturbances(seed=seed))
    return Report(
        built,
        runs,
        ok,
        div,
        final,
        substeps,
        model_mapping(built),
        performance(built, nominal),
        steps,
    )


# -- performance metrics of the nominal run (their analysis/leaderboard.py) ----------------------
def joint_torques(built: Built, u: np.ndarray) -> np.ndarray:
    """Per tick, the torque on each coordinate, ``B u`` (B at the nominal parameters, taken as
    constant)."""
    import sympy as sp

    dm = built.derived
    B = np.array(
        sp.Matrix(dm.B).xreplace({s: sp.Float(v) for s, v in dm.params.items()}), dtype=float
    )
    return np.asarray(u, dtype=float) @ B.T


def performance(built: Built, run: LoopRun) -> dict:
    """Their performance metrics of one run: T, X (true state) and the applied torque U per
    step, the last state dropped (their CSV keeps the shortest of T, X, U)."""
    dm = built.derived
    n = len(run.t) - 1
    T = run.t[:n]
    pos = [dm.state_index(q) for q in dm.q]
    vel = [dm.state_index(v) for v in dm.qd]
    X = run.x[:n]
    U = joint_torques(built, run.ua[:n])
    dT = np.diff(T)
    energy = float(sum(np.sum(np.abs(np.diff(X[:, p]) * U[:-1, i])) for i, p in enumerate(pos)))
    st = swingup_time(built, T, X)
    metrics: dict[str, float] = {
        "energy": energy,
        "max_tau": float(np.max(np.abs(U))) if U.size else 0.0,
        "integ_tau": float(np.sum(np.abs(U[:-1]) * dT[:, None])),
        "tau_cost": float(np.einsum("ij,i,ij->", U[:-1], dT, U[:-1])),
        "tau_smoothness": float(sum(np.std(np.diff(U[:, i])) for i in range(U.shape[1]))),
        "velocity_cost": float(np.einsum("ij,i,ij->", X[:-1][:, vel], dT, X[:-1][:, vel])),
    }
    out: dict[str, object] = {
        "swingup_time": st,
        **metrics,
        "final_state": list(map(float, run.x[-1])),
        "success": final_success(built, run),
    }
    if st is None:
        out["realai_score"] = None
        out["swingup_note"] = "needs link lengths l1, l2 and RealAIGym's angle convention"
    else:
        succ = float(st < T[-1])
        perf = {"swingup_time": st, **metrics}
        out["swingup_success"] = bool(succ)
        out["realai_score"] = succ * (
            1.0
            - sum(
                math.tanh(math.pi * PERF_WEIGHTS[k] * perf[k] / PERF_NORMALIZE[k])
                for k in PERF_WEIGHTS
            )
            / len(PERF_WEIGHTS)
        )
    return out


def swingup_time(built: Built, T: np.ndarray, X: np.ndarray) -> float | None:
    """Their ``get_swingup_time`` (method "height", 0.9, has_to_stay): the first time from which
    the tip stays above 0.9 (l1 + l2), tip height ``-l1 cos q1 - l2 cos(q1 + q2)`` (their
    convention: q1 = 0 down, q2 relative). Only for a model with RealAIGym's names l1, l2, r1
    and its down state at q = 0; None otherwise."""
    prm = built.spec.parameters
    dm = built.derived
    if not {"l1", "l2", "r1"} <= set(prm) or dm.nq != 2:
        return None
    down = initial_state(built)
    pos = [dm.state_index(q) for q in dm.q]
    if np.any(np.abs(down[pos]) > 1e-9):
        return None
    q1, q2 = X[:, pos[0]], X[:, pos[1]]
    y = -prm["l1"] * np.cos(q1) - prm["l2"] * np.cos(q1 + q2)
    up = y > 0.9 * (prm["l1"] + prm["l2"])
    idx = len(T) - 1
    for i in range(len(up) - 2, 0, -1):
        if up[i]:
            idx = i
        else:
            break
    return float(T[idx])
