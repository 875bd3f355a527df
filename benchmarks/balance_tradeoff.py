"""Linear screen of discrete LQR balance gains: joint friction range against delay margin.

Run: python3 benchmarks/balance_tradeoff.py [MODEL] [N] [SEED]   (default: pendubot 1500 5)

For a gain K the screen asks what the robustness sweep's friction and delay criteria ask of
the balance loop alone, linearised at upright and sampled at the model's sample time (ZOH):

* friction: on the plant with viscous joint friction f * mu added (mu = the pendubot's specified
  0.007, 0.002 N m s/rad, as ``modelgen.robustness``), f = 0, 0.05, ..., 1 (21 steps), is
  Ad(f) - Bd(f) K stable?
* delay: on the nominal plant with the measurement D ticks old, D over the sweep's 21 steps of
  0..40 ms, is the loop x+ = Ad x - Bd K x(k - D) stable?

Each is the fraction of its 21 steps that are stable: an upper bound on what the sweep can score
for that criterion (the sweep also needs the swing-up and the catch to work). It prints the
model file's own K and the best of N random weightings (Q x 10^+-2, R x 10^-3..1 around the
model file's), all designed on the nominal (frictionless) model, and writes
``benchmarks/results/balance_tradeoff_<MODEL>.json``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import control
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from modelgen.pipeline import build  # noqa: E402
from modelgen.robustness import DELAY, PENDUBOT_MU  # noqa: E402

STEPS = 21


def friction_plants(built, fractions) -> list[tuple[np.ndarray, np.ndarray]]:
    """(Ad, Bd) at the balance equilibrium with viscous friction ``f * mu`` per fraction."""
    dm, lin = built.derived, built.analysis.linearization
    dt = float(built.spec.control.sample_time)
    minv = np.linalg.inv(built.numeric.mass_matrix(lin.x))
    mu = np.array([PENDUBOT_MU[min(i, 1)] for i in range(dm.nq)])
    vel = [dm.states.index(v) for v in dm.qd]
    out = []
    for f in fractions:
        A = lin.A.copy()
        A[np.ix_(vel, vel)] -= minv @ np.diag(f * mu)
        sysd = control.c2d(control.ss(A, lin.B, np.eye(dm.nx), 0), dt, method="zoh")
        out.append((np.asarray(sysd.A), np.asarray(sysd.B)))
    return out


def delayed_radius(Ad: np.ndarray, Bd: np.ndarray, K: np.ndarray, ticks: int) -> float:
    """Spectral radius of x+ = Ad x - Bd K x(k - ticks), on the stacked delay line."""
    n = Ad.shape[0]
    big = np.zeros((n * (ticks + 1), n * (ticks + 1)))
    big[:n, :n] = Ad
    big[:n, n * ticks:n * ticks + n] -= Bd @ K
    for i in range(ticks):
        big[n * (i + 1):n * (i + 2), n * i:n * (i + 1)] = np.eye(n)
    return float(max(abs(np.linalg.eigvals(big))))


def screen(built, K: np.ndarray, plants=None) -> tuple[float, float]:
    """(fraction of the friction steps, fraction of the delay steps) with a stable loop."""
    plants = plants or friction_plants(built, np.linspace(0, 1, STEPS))
    dt = float(built.spec.control.sample_time)
    ticks = np.round(np.linspace(0, DELAY, STEPS) / dt).astype(int)
    fr = np.mean([max(abs(np.linalg.eigvals(A - B @ K))) < 1 for A, B in plants])
    de = np.mean([delayed_radius(*plants[0], K, int(d)) < 1 for d in ticks])
    return float(fr), float(de)


def main() -> None:
    name = sys.argv[1] if len(sys.argv) > 1 else "pendubot"
    n = int(sys.argv[2]) if len(sys.argv) > 2 else 1500
    rng = np.random.default_rng(int(sys.argv[3]) if len(sys.argv) > 3 else 5)
    b = build(ROOT / "models" / f"{name}.yaml")
    g = b.design.balance
    plants = friction_plants(b, np.linspace(0, 1, STEPS))
    Ad, Bd = plants[0]
    own = screen(b, g.K, plants)
    print(f"model file K {np.round(g.K, 3).tolist()}: friction {own[0]:.2f} delay {own[1]:.2f}")
    rows = []
    q0, r0 = np.diag(g.Q), float(g.R[0, 0])
    for _ in range(n):
        Q = q0 * 10 ** rng.uniform(-2, 2, len(q0))
        R = r0 * 10 ** rng.uniform(-3, 1)
        try:
            K = np.asarray(control.dlqr(Ad, Bd, np.diag(Q), R)[0])
        except (ValueError, np.linalg.LinAlgError, control.ControlArgument):
            continue
        fr, de = screen(b, K, plants)
        rows.append({"friction": fr, "delay": de, "Q": Q.tolist(), "R": R,
                     "K": K.ravel().tolist()})
    # the Pareto front: no other gain is at least as good on both and better on one
    front = [r for r in rows if not any(o["friction"] >= r["friction"]
                                        and o["delay"] >= r["delay"]
                                        and (o["friction"], o["delay"])
                                        != (r["friction"], r["delay"]) for o in rows)]
    front = sorted({(r["friction"], r["delay"]): r for r in front}.values(),
                   key=lambda r: -r["friction"])
    for r in front:
        print(f"friction {r['friction']:.2f} delay {r['delay']:.2f} "
              f"K {np.round(r['K'], 3).tolist()}")
    out = ROOT / "benchmarks" / "results" / f"balance_tradeoff_{name}.json"
    out.write_text(json.dumps({"command": "python3 benchmarks/balance_tradeoff.py "
                               + " ".join(sys.argv[1:]),
                               "model_file": {"friction": own[0], "delay": own[1],
                                              "K": g.K.ravel().tolist()},
                               "candidates": len(rows), "pareto_front": front}, indent=1) + "\n")
    print(f"wrote {out.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
