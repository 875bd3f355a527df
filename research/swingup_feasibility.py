"""Does a swing-up exist at all? Trajectory optimisation of the Furuta pendulum under friction.

Run: python3 research/swingup_feasibility.py [FRACTION ...] [--horizons S ...]
(default: fractions 0.6 0.7 0.8 0.9 1.0, horizons 3 4 5 s)

The robustness sweep's joint-friction criterion adds viscous friction ``f * mu`` (mu = the
pendubot's 0.007 and 0.002 N m s/rad, ``modelgen.sim.robustness.joint_friction_mu``) to the Furuta's
arm and pendulum. Its energy law stops swinging up from f = 0.8 (``docs/robustness/furuta``). Is
that the law, or is there no swing-up within the 10 V limit? For each f and horizon T this
solves, with CasADi and IPOPT,

    minimise  integral of V^2 dt   over V(t) piecewise constant, |V| <= 10 V,
    subject to the Furuta's dynamics (motor current included) with that friction,
               from rest hanging down to the pendulum upright (theta2 = +-pi) at rest at T
               (arm angle free, arm velocity 0),

by direct collocation (Radau IIA, 3 points per interval, 50 intervals per second: the stiff motor
current, Lm/Rm = 1.1 ms, needs an implicit scheme). The dynamics are the hand-typed CasADi
Lagrangian of ``benchmarks/codegen.py`` (checked there against the model's own equations to
1e-10), with b1 and b2 raised by the friction. Each (f, T) is tried swinging either way (theta2
ending at +pi or -pi) from a growing-swing initial guess.

IPOPT's "infeasible" is local: it says that this start found no trajectory, not that none
exists. A solved case counts (``confirmed``) only when its input sequence, replayed through
modelgen's own equations of the model (:func:`replay`, RK4 at 40 steps per interval, the
friction added as the sweep adds it), ends within 0.01 rad of upright with every velocity below
0.05: a solution the collocation resolves too coarsely (a fast-spinning arm) fails that and is
not counted. A case no start confirms is evidence, not proof, of a physical limit. Writes
``research/results/swingup_feasibility_furuta.json`` (with each solution's input sequence
``V``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import casadi as ca
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from codegen import casadi_furuta  # noqa: E402

from modelgen.pipeline import build  # noqa: E402
from modelgen.sim.criteria import joint_friction_mu  # noqa: E402

INTERVALS_PER_S = 50
DEGREE = 3
GUESS_PERIOD = 0.8  # s, of the initial guess's swing (the pendulum's small-swing period ~0.6 s)
REPLAY_ANGLE_TOL = 0.01     # rad: a replayed solution must end this close to upright
REPLAY_VELOCITY_TOL = 0.05  # rad/s: and this close to rest


def radau_coefficients(degree: int) -> tuple[list[float], np.ndarray]:
    """Collocation times (0 and the Radau points) and the derivative matrix C, C[j, r] =
    d l_j / d tau at tau_r for the Lagrange polynomials l_j on those times."""
    tau = [0.0] + list(ca.collocation_points(degree, "radau"))
    C = np.zeros((degree + 1, degree + 1))
    for j in range(degree + 1):
        poly = np.poly1d([1.0])
        for r in range(degree + 1):
            if r != j:
                poly *= np.poly1d([1.0, -tau[r]]) / (tau[j] - tau[r])
        dp = np.polyder(poly)
        for r in range(degree + 1):
            C[j, r] = dp(tau[r])
    return tau, C


def solve(params: dict, limit: float, horizon: float, sign: float) -> dict:
    """One swing-up OCP (module docstring); the solver's status and the trajectory's figures."""
    cm = casadi_furuta(params)
    f = ca.Function("f", [cm.x, cm.u], [cm.xdot])
    nx = cm.x.shape[0]
    n = int(round(horizon * INTERVALS_PER_S))
    h = horizon / n
    _, C = radau_coefficients(DEGREE)
    opti = ca.Opti()
    X = opti.variable(nx, n + 1)               # state at the interval ends
    Xc = opti.variable(nx, n * DEGREE)         # state at the collocation points
    U = opti.variable(1, n)
    opti.subject_to(X[:, 0] == 0)              # hanging at rest, no current
    for k in range(n):
        for j in range(1, DEGREE + 1):
            slope = C[0, j] * X[:, k]
            for r in range(1, DEGREE + 1):
                slope += C[r, j] * Xc[:, k * DEGREE + r - 1]
            opti.subject_to(slope == h * f(Xc[:, k * DEGREE + j - 1], U[:, k]))
        opti.subject_to(X[:, k + 1] == Xc[:, k * DEGREE + DEGREE - 1])  # Radau: last point
    opti.subject_to(opti.bounded(-limit, U, limit))
    opti.subject_to(X[1, n] == sign * np.pi)   # pendulum upright
    opti.subject_to(X[2, n] == 0)
    opti.subject_to(X[3, n] == 0)
    opti.minimize(h * ca.sumsqr(U))
    t = np.linspace(0.0, horizon, n + 1)
    opti.set_initial(X[1, :], sign * np.pi * t / horizon
                     * np.abs(np.sin(2 * np.pi * t / GUESS_PERIOD)))
    opti.set_initial(U, limit * np.sign(np.sin(2 * np.pi * t[:-1] / GUESS_PERIOD)))
    opti.solver("ipopt", {"print_time": False},
                {"max_iter": 3000, "print_level": 0, "tol": 1e-6, "sb": "yes"})
    start = time.perf_counter()
    try:
        sol = opti.solve()
    except RuntimeError:
        return {"solved": False, "status": opti.stats()["return_status"],
                "seconds": round(time.perf_counter() - start, 1)}
    x, u = sol.value(X), np.atleast_1d(sol.value(U))
    return {"solved": True, "status": opti.stats()["return_status"], "V": u.tolist(),
            "seconds": round(time.perf_counter() - start, 1),
            "max_abs_V": float(np.max(np.abs(u))),
            "fraction_at_limit": float(np.mean(np.abs(u) > 0.99 * limit)),
            "energy_V2s": float(h * np.sum(u ** 2)),
            "arm_travel_rad": [float(x[0].min()), float(x[0].max())],
            "max_arm_speed": float(np.max(np.abs(x[2]))),
            "final_arm_angle": float(x[0, -1])}


def replay(built, frac: float, V, horizon: float, substeps: int = 40) -> np.ndarray:
    """The state after the piecewise-constant ``V`` of :func:`solve`, integrated through
    modelgen's own equations of the model (``NumericModel``, RK4 at ``substeps`` steps per
    interval) with the sweep's friction ``frac * mu`` added: an independent check that the
    collocation solution is a trajectory of the model."""
    num, dm = built.numeric, built.derived
    mu = joint_friction_mu(built)
    h = horizon / len(V) / substeps
    x = np.zeros(dm.nx)

    def f(x, u):
        xd = num.dynamics(x, u)
        minv = np.linalg.inv(num.mass_matrix(x))
        xd[num.iqd] -= minv @ (frac * mu * x[num.iqd])
        return xd

    for v in V:
        u = np.array([v])
        for _ in range(substeps):
            k1 = f(x, u)
            k2 = f(x + 0.5 * h * k1, u)
            k3 = f(x + 0.5 * h * k2, u)
            k4 = f(x + h * k3, u)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("fractions", nargs="*", type=float, default=[0.6, 0.7, 0.8, 0.9, 1.0])
    ap.add_argument("--horizons", nargs="+", type=float, default=[3.0, 4.0, 5.0])
    args = ap.parse_args()
    built = build(ROOT / "models" / "furuta.yaml")
    mu = joint_friction_mu(built)
    limit = float(built.spec.control.limits["V"][1])
    rows = []
    for frac in args.fractions:
        params = dict(built.spec.parameters)
        params["b1"] += frac * float(mu[0])
        params["b2"] += frac * float(mu[1])
        for horizon in args.horizons:
            for sign in (1.0, -1.0):
                r = {"friction_fraction": frac, "horizon": horizon, "theta2_end": sign * np.pi,
                     **solve(params, limit, horizon, sign)}
                if r["solved"]:
                    x = replay(built, frac, r["V"], horizon)
                    vel = [built.derived.states.index(v) for v in built.derived.qd]
                    r["replay_theta2_error"] = float(abs(x[1] - sign * np.pi))
                    r["replay_max_abs_velocity"] = float(np.max(np.abs(x[vel])))
                r["confirmed"] = bool(r["solved"] and r["replay_theta2_error"] < REPLAY_ANGLE_TOL
                                      and r["replay_max_abs_velocity"] < REPLAY_VELOCITY_TOL)
                rows.append(r)
                print(json.dumps({k: v for k, v in r.items() if k != "V"}), flush=True)
    summary = {f: any(r["confirmed"] for r in rows if r["friction_fraction"] == f)
               for f in args.fractions}
    print("swing-up found:", ", ".join(f"{f:g}: {'yes' if s else 'no'}"
                                       for f, s in summary.items()))
    out = ROOT / "research" / "results" / "swingup_feasibility_furuta.json"
    out.write_text(json.dumps({
        "command": "python3 research/swingup_feasibility.py " + " ".join(sys.argv[1:]),
        "limit_V": limit, "mu": [float(m) for m in mu], "intervals_per_s": INTERVALS_PER_S,
        "found": {f"{f:g}": s for f, s in summary.items()}, "rows": rows}, indent=1) + "\n")
    print(f"wrote {out.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
