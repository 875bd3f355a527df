"""A linear screen of the two noise criteria of ``modelgen robustness``, 100 times cheaper.

Run: python3 research/noise_screen.py MODEL            (the model file as it stands)
or   python3 research/noise_screen.py search MODEL N [SEED]   (random search, see :func:`search`)
or   python3 research/noise_screen.py adapt MODEL [--rates R1,R2] [--windows W1,W2]
     (the estimator's measurement-noise tuning varied, see :func:`adapt_scan`)
or   python3 research/noise_screen.py ceiling MODEL [--counts C1,C2] [Q1,...,Qn,R ...]
     (the best the estimator configuration's noise criteria can reach, see :func:`ceiling`)

MODEL is a name under models/ (``cartpole``, ``furuta``, ``pendubot``) or a path.

The robustness sweep's input-noise and measurement-noise criteria fail, when they fail, in the
3 s hold at upright, not in the swing-up: a velocity crosses the criterion's 0.1. That hold is
the linear loop at the balance equilibrium -- the ZOH model ``(Ad, Bd)``, the gain ``K`` and,
as flashed, the estimator -- so it can be screened without the nonlinear plant, the C runner
or the swing-up: :func:`hold_probability` runs many noise draws of that loop at once, from
the equilibrium, and counts those that keep every velocity below 0.1 and every coordinate
within its tolerance through ``hold`` seconds after ``burn`` seconds of settling. The estimator
is its steady-state Kalman filter (:func:`kalman_gain`, the EKF's covariance at its fixed point)
or, with ``control.estimator.adapt``, the same filter with its measurement noise tuned online
(:class:`AdaptiveFilter`), on the model's outputs, quantised by the encoders the sweep assumes;
the controller alone gets
the noisy full state. :func:`scores` averages that probability over the sweep's own 21 steps of
each criterion, so it predicts the sweep's score (printed side by side with the last committed
``docs/robustness/<model>/robustness.json`` when it exists).

What it ignores: input saturation, the swing-up and the switch (a catch that never settles is
a failure the screen cannot see), the nonlinear plant between samples, the EKF's transient and
the estimator's latency compensation. So it ranks candidates for the noise criteria only; a
candidate goes into a model file only after the full sweep
(``robustness_tune.py variants``) has measured it on every criterion.
"""

from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from scipy.linalg import solve_discrete_are

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from modelgen.control.estimator import (  # noqa: E402
    COUNTS_PER_REV,
    PROCESS_STD,
    counts_per_unit,
    encoders,
)
from modelgen.pipeline import Built, build  # noqa: E402
from modelgen.sim.criteria import (  # noqa: E402
    DEFAULT_STEPS,
    VELOCITY_NOISE,
    input_noise_bound,
)
from modelgen.sim.simulate import HOLD_TIME, VELOCITY_TOL, position_tolerances  # noqa: E402

POSITION_TOL = 0.05
BURN = 3.0


@dataclass(frozen=True)
class LinearLoop:
    """The balance loop of one model, linear at upright: ``Ad``, ``Bd``, ``dt``, the output
    matrix ``H`` (positions), the index sets of coordinates and velocities, the per-coordinate
    tolerances, the encoders' counts per unit of each output, and the sweep's input-noise
    bound (per input)."""

    name: str
    Ad: np.ndarray
    Bd: np.ndarray
    dt: float
    H: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    pos_tol: np.ndarray
    counts: np.ndarray
    u_bound: np.ndarray

    @classmethod
    def of(cls, built: Built) -> LinearLoop:
        dm, disc = built.derived, built.analysis.discrete
        ed = built.estimator
        if disc is None or ed is None:
            raise ValueError(f"{built.spec.name}: no control.sample_time, nothing to screen")
        pos = np.array([dm.states.index(q) for q in dm.q])
        vel = np.array([dm.states.index(v) for v in dm.qd])
        free = position_tolerances(built)
        tol = np.array([free.get(int(i), POSITION_TOL) for i in pos])
        return cls(built.spec.name, disc.Ad, disc.Bd, float(disc.dt),
                   np.array(ed.H.tolist(), dtype=float), pos, vel, tol,
                   counts_per_unit(built.spec, built.derived), input_noise_bound(built))


def kalman_gain(Ad: np.ndarray, H: np.ndarray, Qd: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Steady-state gain of the predict-then-update Kalman filter: ``L = P H' (H P H' + R)^-1``
    with ``P`` the predicted covariance, the stabilising solution of the filter's Riccati
    equation (scipy's DARE on the dual system)."""
    P = solve_discrete_are(Ad.T, H.T, Qd, R)
    return P @ H.T @ np.linalg.inv(H @ P @ H.T + R)


class SteadyFilter:
    """The steady-state Kalman filter of gain ``L``: predict with the applied input, update with
    the outputs."""

    def __init__(self, loop: LinearLoop, L: np.ndarray) -> None:
        self.loop, self.L = loop, L

    def reset(self, n: int) -> None:
        self.xh = np.zeros((n, self.loop.Ad.shape[0]))

    def step(self, y: np.ndarray, u: np.ndarray) -> np.ndarray:
        lp = self.loop
        xp = self.xh @ lp.Ad.T + u @ lp.Bd.T
        self.xh = xp + (y - xp @ lp.H.T) @ self.L.T
        return self.xh


class AdaptiveFilter:
    """The time-varying Kalman filter with each output's measurement-noise variance tuned by the
    whiteness of its innovations, as the generated one with ``control.estimator.adapt``
    (:mod:`modelgen.control.estimator`): with ``m2`` and ``m1`` exponential averages (weight
    ``beta``) of ``nu_k^2`` and ``nu_k nu_{k-1}``, the lag-1 correlation ``rho = m1 / m2`` is
    negative when the filter trusts the outputs too much (white noise differenced) and positive
    when it lags; ``log(r / r_nominal)`` moves by ``-gain * rho`` per tick (``gain`` = rate
    dt), within ``[0, log(r_max / r_nominal)]``. One covariance per draw."""

    def __init__(self, loop: LinearLoop, Qd: np.ndarray, r: np.ndarray, beta: float,
                 r_max: np.ndarray, gain: float = 0.05) -> None:
        self.loop, self.Qd, self.r0, self.beta, self.gain = loop, Qd, r, beta, gain
        self.top = np.log(r_max / r)
        self.P0 = solve_discrete_are(loop.Ad.T, loop.H.T, Qd, np.diag(r))

    def reset(self, n: int) -> None:
        nx, ny = self.loop.Ad.shape[0], len(self.r0)
        self.xh = np.zeros((n, nx))
        self.P = np.repeat(self.P0[None], n, axis=0)   # predicted covariance
        self.m1 = np.zeros((n, ny))
        self.m2 = np.repeat(self.r0[None], n, axis=0)
        self.last = np.zeros((n, ny))
        self.lam = np.zeros((n, ny))
        self.first = True

    def step(self, y: np.ndarray, u: np.ndarray) -> np.ndarray:
        lp = self.loop
        if not self.first:
            self.P = np.einsum("ij,njk,lk->nil", lp.Ad, self.P, lp.Ad) + self.Qd
        self.first = False
        xp = self.xh @ lp.Ad.T + u @ lp.Bd.T
        nu = y - xp @ lp.H.T
        self.m2 = (1 - self.beta) * self.m2 + self.beta * nu ** 2
        self.m1 = (1 - self.beta) * self.m1 + self.beta * nu * self.last
        self.last = nu
        rho = np.clip(self.m1 / self.m2, -1.0, 1.0)
        self.lam = np.clip(self.lam - self.gain * rho, 0.0, self.top)
        r = self.r0 * np.exp(self.lam)
        PHt = np.einsum("nij,kj->nik", self.P, lp.H)
        S = np.einsum("ki,nil->nkl", lp.H, PHt) + r[:, :, None] * np.eye(len(self.r0))[None]
        G = np.linalg.solve(S, np.transpose(PHt, (0, 2, 1))).transpose(0, 2, 1)
        self.xh = xp + np.einsum("nij,nj->ni", G, nu)
        P = self.P - np.einsum("nij,nkj->nik", G, PHt)
        self.P = (P + np.transpose(P, (0, 2, 1))) / 2
        return self.xh


def hold_probability(loop: LinearLoop, K: np.ndarray, L, u_std: np.ndarray,
                     v_std: np.ndarray, trials: int = 200, seed: int = 0,
                     burn: float = BURN, hold: float = HOLD_TIME) -> np.ndarray:
    """Per level, the fraction of ``trials`` noise draws in which the linear loop holds.

    ``u_std``: levels x NU input noise std (white, held over each tick, as the sweep's);
    ``v_std``: levels velocity-noise std, the position noise ``v_std dt / sqrt 2`` as the
    sweep's. ``L`` None: the controller alone, fed the full state with that noise; a gain
    matrix: the steady-state filter of that gain (:class:`SteadyFilter`); or a filter object
    (``reset(n)``, ``step(y, u) -> xhat``), fed the quantised, noisy outputs ``H x``. The plant
    starts at the equilibrium (as does the filter); success: after ``burn`` s, ``hold`` s with
    every velocity below VELOCITY_TOL and every coordinate within its tolerance.
    """
    rng = np.random.default_rng(seed)
    u_std = np.atleast_2d(np.asarray(u_std, dtype=float))
    v_std = np.asarray(v_std, dtype=float)
    levels = len(v_std)
    n, nx, nu = levels * trials, loop.Ad.shape[0], loop.Bd.shape[1]
    su = np.repeat(u_std, trials, axis=0)                       # n x nu
    sv = np.repeat(v_std, trials)[:, None]                      # n x 1
    sq = sv * loop.dt / math.sqrt(2.0)
    filt = SteadyFilter(loop, L) if isinstance(L, np.ndarray) else L
    if filt is not None:
        filt.reset(n)
    x = np.zeros((n, nx))
    u = np.zeros((n, nu))
    ok = np.ones(n, dtype=bool)
    ticks_burn = int(round(burn / loop.dt))
    ticks = ticks_burn + int(round(hold / loop.dt))
    AdT, BdT, KT = loop.Ad.T, loop.Bd.T, K.T
    cpu = loop.counts[None, :]
    for k in range(ticks):
        if filt is None:
            xhat = x.copy()
            xhat[:, loop.vel] += sv * rng.standard_normal((n, len(loop.vel)))
            xhat[:, loop.pos] += sq * rng.standard_normal((n, len(loop.pos)))
        else:
            y = x @ loop.H.T + sq * rng.standard_normal((n, loop.H.shape[0]))
            xhat = filt.step((np.floor(y * cpu) + 0.5) / cpu, u)
        u = -xhat @ KT
        x = x @ AdT + (u + su * rng.standard_normal((n, nu))) @ BdT
        if k >= ticks_burn:
            ok &= np.all(np.abs(x[:, loop.vel]) < VELOCITY_TOL, axis=1)
            ok &= np.all(np.abs(x[:, loop.pos]) <= loop.pos_tol, axis=1)
    return ok.reshape(levels, trials).mean(axis=1)


def scores(loop: LinearLoop, K: np.ndarray, L, trials: int = 200,
           seed: int = 0, steps: int = DEFAULT_STEPS) -> tuple[float, float]:
    """(input-noise, measurement-noise) predicted scores: the mean hold probability over the
    sweep's ``steps`` levels of each criterion (0 to the feasibility bound; 0 to 0.5 on the
    velocities)."""
    frac = np.linspace(0.0, 1.0, steps)
    nu = loop.Bd.shape[1]
    inp = hold_probability(loop, K, L, frac[:, None] * loop.u_bound[None, :],
                           np.zeros(steps), trials, seed)
    meas = hold_probability(loop, K, L, np.zeros((steps, nu)),
                            frac * VELOCITY_NOISE, trials, seed + 1)
    return float(inp.mean()), float(meas.mean())


def _write(name: str, payload: dict) -> None:
    """``research/results/<name>``: ``payload`` with the command that made it."""
    out = ROOT / "research" / "results" / name
    out.write_text(json.dumps({"command": "python3 research/noise_screen.py "
                               + " ".join(sys.argv[1:]), **payload}, indent=1) + "\n")
    print(f"wrote {out.relative_to(ROOT)}")


def model_path(arg: str) -> Path:
    p = Path(arg)
    return p if p.suffix in (".yaml", ".yml") else ROOT / "models" / f"{arg}.yaml"


def filter_gain(built: Built, loop: LinearLoop) -> np.ndarray:
    """The steady-state gain of the model's generated estimator (its ``Qd`` and ``R``)."""
    ed = built.estimator
    return kalman_gain(loop.Ad, loop.H, ed.Qd, np.diag(ed.r))


def model_filter(built: Built, loop: LinearLoop):
    """The model's generated estimator, linear at upright: :class:`AdaptiveFilter` with its
    ``control.estimator.adapt`` numbers when it has them, else its steady-state gain."""
    ed = built.estimator
    if ed.adapt is None:
        return filter_gain(built, loop)
    return AdaptiveFilter(loop, ed.Qd, ed.r, ed.beta, ed.r_max, ed.adapt_step)


def _committed(path: Path) -> dict[str, dict[str, float]]:
    """The last committed sweep's noise scores, per configuration, if there is one."""
    f = ROOT / "docs" / "robustness" / path.stem / "robustness.json"
    if not f.exists():
        return {}
    data = json.loads(f.read_text())
    out = {}
    for key, conf in (("controller", "controller"), ("estimator", "with_estimator")):
        block = data if conf == "controller" else data.get(conf)
        if not block:
            continue
        crit = {c["name"]: c["score"] for c in block.get("criteria", [])}
        out[key] = {k: crit.get(k, math.nan) for k in ("input noise", "measurement noise")}
    return out


def screen(arg: str, trials: int = 200) -> None:
    path = model_path(arg)
    built = build(path)
    loop = LinearLoop.of(built)
    K = built.design.balance.K
    ref = _committed(path)
    print(f"{built.spec.name}: predicted (input noise, measurement noise), "
          f"{trials} draws per level; the committed sweep's beside it")
    for key, L in (("controller", None), ("estimator", model_filter(built, loop))):
        t0 = time.perf_counter()
        inp, meas = scores(loop, K, L, trials)
        got = ref.get(key, {})
        print(f"  {key:10s} screen {inp:.2f} {meas:.2f}   sweep "
              f"{got.get('input noise', math.nan):.2f} {got.get('measurement noise', math.nan):.2f}"
              f"   ({time.perf_counter() - t0:.1f} s)")


def search(arg: str, n: int, seed: int = 1, trials: int = 100) -> list[dict]:
    """Random search of the balance LQR weights and the estimator's noise levels for the two
    noise criteria with the estimator: diagonal ``Q`` and ``R`` of the model's (d)LQR each times
    10^U(-1, 1), the filter's velocity process noise times 10^U(-1, 1), its input-noise std
    between 0 and the input-noise bound (log-uniform from 1 % of it), its measurement noise
    times 10^U(0, 1). Objective: ``min(input, measurement) + 0.1 (input + measurement)``.
    Candidate 0 is the model file as it stands. Writes
    ``research/results/noise_screen_<model>.json``."""
    import control

    path = model_path(arg)
    built = build(path)
    loop = LinearLoop.of(built)
    bal = built.spec.control.balance
    ed = built.estimator
    q0 = np.diag(np.asarray(bal.Q, dtype=float))
    r0 = np.diag(np.asarray(bal.R, dtype=float))
    vel = loop.vel
    rng = np.random.default_rng(seed)
    rows = []
    for i in range(n + 1):
        if i == 0:
            q, r, pv, su, rs = q0, r0, ed.process[vel], None, 1.0
            K, L = built.design.balance.K, model_filter(built, loop)
        else:
            q = q0 * 10 ** rng.uniform(-1, 1, len(q0))
            q = np.where(q0 == 0, 10 ** rng.uniform(-2, 1, len(q0)) * (rng.random(len(q0)) < 0.5),
                         q)
            r = r0 * 10 ** rng.uniform(-1, 1, len(r0))
            pv = ed.process[vel] * 10 ** rng.uniform(-1, 1)
            su = loop.u_bound * 10 ** rng.uniform(-2, 0)
            rs = 10 ** rng.uniform(0, 1)
            K = control.dlqr(loop.Ad, loop.Bd, np.diag(q), np.diag(r))[0]
            proc = ed.process.copy()
            proc[vel] = pv
            cand = replace(ed, process=proc, input_cov=loop.Bd @ np.diag(su ** 2) @ loop.Bd.T)
            L = kalman_gain(loop.Ad, loop.H, cand.Qd, np.diag(ed.r * rs ** 2))
        if np.max(np.abs(np.linalg.eigvals(loop.Ad - loop.Bd @ K))) >= 1.0:
            continue
        inp, meas = scores(loop, K, L, trials, seed=1000 + i)
        ex_inp, _ = scores(loop, K, None, trials, seed=1000 + i)
        row = {"candidate": i, "Q": list(map(float, q)), "R": list(map(float, r)),
               "process_velocity": list(map(float, pv)),
               "input_noise": None if su is None else list(map(float, su)),
               "measurement_scale": float(rs), "input": inp, "measurement": meas,
               "input_exact_state": ex_inp,
               "objective": min(inp, meas) + 0.1 * (inp + meas)}
        rows.append(row)
        print(f"{i:3d} input {inp:.2f} meas {meas:.2f} (exact-state input {ex_inp:.2f}) "
              f"obj {row['objective']:.3f}", flush=True)
    rows.sort(key=lambda r: -r["objective"])
    _write(f"noise_screen_{path.stem}.json", {"model": str(path.relative_to(ROOT)), "seed": seed,
                                              "trials": trials, "ranking": rows})
    print(f"best: {json.dumps(rows[0])}")
    return rows


def oracle_scores(loop: LinearLoop, K: np.ndarray, ed, trials: int = 150,
                  steps: int = DEFAULT_STEPS) -> tuple[float, float]:
    """(input-noise, measurement-noise) scores of the *oracle* filter: at every step of each
    criterion, the steady-state Kalman filter told that step's true noise (input noise through
    ``Bd`` into ``Qd``; position noise added to ``R``) -- no fixed or adaptive filter can know
    more. With the encoders' quantisation in ``R`` and in the outputs, as the sweep's; the
    process noise besides is the estimator's default (the model is right: the linear plant
    here has no other noise), not the model file's."""
    frac = np.linspace(0.0, 1.0, steps)
    nx, nu = loop.Ad.shape[0], loop.Bd.shape[1]
    std = np.full(nx, PROCESS_STD["extra"])
    std[loop.pos], std[loop.vel] = PROCESS_STD["coordinate"], PROCESS_STD["velocity"]
    qd = replace(ed, process=std).qd
    inp, meas = [], []
    for i, f in enumerate(frac):
        su = f * loop.u_bound
        Qd = np.diag(qd) + loop.Bd @ np.diag(su ** 2) @ loop.Bd.T
        L = kalman_gain(loop.Ad, loop.H, Qd, np.diag(ed.r))
        inp.append(hold_probability(loop, K, L, su[None, :], np.zeros(1), trials, 5 + i)[0])
        sq = f * VELOCITY_NOISE * loop.dt / math.sqrt(2.0)
        L = kalman_gain(loop.Ad, loop.H, np.diag(qd), np.diag(ed.r + sq ** 2))
        meas.append(hold_probability(loop, K, L, np.zeros((1, nu)), np.array([f * VELOCITY_NOISE]),
                                     trials, 500 + i)[0])
    return float(np.mean(inp)), float(np.mean(meas))


def ceiling(arg: str, counts: list[int], gains: list[str], trials: int = 150) -> list[dict]:
    """What the estimator configuration's noise criteria can reach at best, per encoder
    resolution (counts per revolution; the sweep's is 8192) and balance gain (the model's, and
    each ``Q1,...,Qn,R`` of ``gains``, a discrete LQR with those diagonal weights): the exact
    state's input-noise score (the gain's own limit) and the oracle filter's two scores
    (:func:`oracle_scores`: the information limit of position-only, quantised measurements).
    Writes ``research/results/noise_screen_ceiling_<model>.json``."""
    from dataclasses import replace

    import control

    path = model_path(arg)
    built = build(path)
    base = LinearLoop.of(built)
    ed = built.estimator
    Ks = [("model file", built.design.balance.K)]
    nx, nu = base.Ad.shape[0], base.Bd.shape[1]
    for g in gains:
        w = [float(v) for v in g.split(",")]
        if len(w) != nx + 1:
            raise SystemExit(f"gain {g}: expected {nx} state weights and R")
        Ks.append((f"dlqr Q {w[:nx]} R {w[nx]}",
                   control.dlqr(base.Ad, base.Bd, np.diag(w[:nx]), np.diag([w[nx]] * nu))[0]))
    rows = []
    for cpr in counts:
        scale = cpr / encoders(built.spec)[0]
        loop = replace(base, counts=base.counts * scale)
        edc = replace(ed, measurement=ed.measurement / scale)
        for label, K in Ks:
            exact_inp, _ = scores(loop, K, None, trials)
            inp, meas = oracle_scores(loop, K, edc, trials)
            rows.append({"counts_per_rev": cpr, "gain": label, "K": K.tolist(),
                         "input_exact_state": exact_inp, "input_oracle": inp,
                         "measurement_oracle": meas})
            print(f"{cpr:8d} counts/rev  {label:40s} exact-state input {exact_inp:.2f}   "
                  f"oracle filter: input {inp:.2f}, measurement {meas:.2f}", flush=True)
    _write(f"noise_screen_ceiling_{path.stem}.json", {"trials": trials, "rows": rows})
    return rows


def adapt_scan(arg: str, rates: list[float], windows: list[float],
               trials: int = 100) -> list[dict]:
    """The model's estimator with ``control.estimator.adapt``'s ``rate`` (1/s) and ``window``
    (s) varied, the rest of the design as the model file has it: the two predicted noise
    scores per pair (how the defaults were chosen). Writes
    ``research/results/noise_screen_adapt_<model>.json``."""
    path = model_path(arg)
    built = build(path)
    loop = LinearLoop.of(built)
    ed = built.estimator
    K = built.design.balance.K
    rows = []
    for w in windows:
        for r in rates:
            f = AdaptiveFilter(loop, ed.Qd, ed.r, ed.dt / w, ed.r * 1e8, r * ed.dt)
            inp, meas = scores(loop, K, f, trials)
            rows.append({"window": w, "rate": r, "input": inp, "measurement": meas})
            print(f"window {w:g} s, rate {r:g} 1/s: input {inp:.2f}, measurement {meas:.2f}",
                  flush=True)
    _write(f"noise_screen_adapt_{path.stem}.json", {"trials": trials, "rows": rows})
    return rows


def main(argv: list[str]) -> int:
    if not argv:
        print(__doc__)
        return 2
    if argv[0] == "ceiling":
        import argparse

        ap = argparse.ArgumentParser(prog="noise_screen.py ceiling")
        ap.add_argument("model")
        ap.add_argument("gains", nargs="*", help="Q1,...,Qn,R of a discrete LQR")
        ap.add_argument("--counts", default=str(COUNTS_PER_REV),
                        help="encoder counts per revolution, comma-separated")
        a = ap.parse_args(argv[1:])
        ceiling(a.model, [int(v) for v in a.counts.split(",")], a.gains)
    elif argv[0] == "adapt":
        import argparse

        ap = argparse.ArgumentParser(prog="noise_screen.py adapt")
        ap.add_argument("model")
        ap.add_argument("--rates", default="5,10,15,25,50,100", help="1/s, comma-separated")
        ap.add_argument("--windows", default="0.5", help="s, comma-separated")
        a = ap.parse_args(argv[1:])
        adapt_scan(a.model, [float(v) for v in a.rates.split(",")],
                   [float(v) for v in a.windows.split(",")])
    elif argv[0] == "search":
        search(argv[1], int(argv[2]) if len(argv) > 2 else 30,
               int(argv[3]) if len(argv) > 3 else 1)
    else:
        screen(argv[0])
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
