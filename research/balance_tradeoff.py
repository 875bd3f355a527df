"""Linear screen of discrete LQR balance gains: joint friction range against delay margin.

Run: python3 research/balance_tradeoff.py [MODEL] [N] [SEED] [--sweep]
(default: pendubot 1500 5)
or   python3 research/balance_tradeoff.py MODEL --design-friction F...   (see
:func:`design_friction`)

For a gain K the screen asks what the robustness sweep's friction and delay criteria ask of
the balance loop alone, linearised at upright and sampled at the model's sample time (ZOH):

* friction: on the plant with viscous joint friction f * mu added (mu = the pendubot's specified
  0.007, 0.002 N m s/rad, as ``modelgen.sim.robustness``), f = 0, 0.05, ..., 1 (21 steps), is
  Ad(f) - Bd(f) K stable?
* delay: on the nominal plant with the measurement D ticks old, D over the sweep's 21 steps of
  0..40 ms, is the loop x+ = Ad x - Bd K x(k - D) stable?

Each is the fraction of its 21 steps that are stable: an upper bound on what the sweep can score
for that criterion (the sweep also needs the swing-up and the catch to work). It prints the
model file's own K and the best of N random weightings (Q x 10^+-2, R x 10^-3..1 around the
model file's), all designed on the nominal (frictionless) model, then gains optimised directly
for both (Nelder-Mead on the largest spectral radius over the friction steps and the delays up
to D ticks, from the model file's K and two front gains), and writes
``research/results/balance_tradeoff_<MODEL>.json``.

``--sweep`` also runs the full robustness sweep (both configurations, the reported noise seeds)
for the front gains with friction between 0.5 and 0.9 and for the direct ones: each gain goes
into the model file as ``method: place`` at its own closed-loop poles (with the file's Q and R,
so that the cost switch has the gain's own cost-to-go) and the switch thresholds keep their
ratio to S[0,0].
"""

from __future__ import annotations

import json
import re
import sys
import tempfile
from pathlib import Path

import control
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from modelgen.dynamics.analysis import zoh  # noqa: E402
from modelgen.pipeline import build  # noqa: E402
from modelgen.sim.criteria import DELAY, joint_friction_mu  # noqa: E402
from modelgen.sim.robustness import sweep  # noqa: E402

STEPS = 21


def friction_plants(built, fractions, mu=None) -> list[tuple[np.ndarray, np.ndarray]]:
    """(Ad, Bd) at the balance equilibrium with viscous friction ``f * mu`` per fraction (``mu``
    per coordinate, the sweep's top by default)."""
    dm, lin = built.derived, built.analysis.linearization
    dt = float(built.spec.control.sample_time)
    minv = np.linalg.inv(built.numeric.mass_matrix(lin.x))
    mu = joint_friction_mu(built) if mu is None else np.asarray(mu, dtype=float)
    vel = [dm.states.index(v) for v in dm.qd]
    out = []
    for f in fractions:
        A = lin.A.copy()
        A[np.ix_(vel, vel)] -= minv @ np.diag(f * mu)
        out.append(zoh(A, lin.B, dt))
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


def direct(built, K0: np.ndarray, ticks: int, plants) -> np.ndarray:
    """K minimising the largest spectral radius over the friction steps (every 4th) and the
    delays of 0..``ticks`` (every other sweep step), from ``K0`` (Nelder-Mead)."""
    from scipy.optimize import minimize

    dt = float(built.spec.control.sample_time)
    delays = [int(d) for d in np.round(np.linspace(0, DELAY, STEPS) / dt) if d <= ticks][::2]

    def worst(k):
        K = k.reshape(K0.shape)
        r = [max(abs(np.linalg.eigvals(A - B @ K))) for A, B in plants[::4]]
        return max(r + [delayed_radius(*plants[0], K, d) for d in delays])

    res = minimize(worst, K0.ravel(), method="Nelder-Mead",
                   options={"maxiter": 600, "xatol": 1e-5, "fatol": 1e-7})
    return res.x.reshape(K0.shape)


def _pole(z: complex) -> str:
    return repr(float(z.real)) if abs(z.imag) < 1e-14 else f"[{float(z.real)!r}, {float(z.imag)!r}]"


def swept(built, K: np.ndarray) -> tuple[float, float]:
    """Mean scores (alone, with the estimator) of the model file with its balance gain ``K``
    (``method: place`` at K's closed-loop poles; thresholds scaled to K's cost-to-go)."""
    g = built.design.balance
    Ad, Bd = built.analysis.discrete.Ad, built.analysis.discrete.Bd
    poles = sorted(np.linalg.eigvals(Ad - Bd @ K), key=lambda z: (z.real, z.imag))
    text = Path(built.path).read_text()
    text = text.replace("    method: dlqr\n", "    method: place\n    poles: ["
                        + ", ".join(map(_pole, poles)) + "]\n", 1)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / Path(built.path).name
        path.write_text(text)
        scale = build(path).design.balance.S[0, 0] / g.S[0, 0]
        for key in ("balance_when", "coast_when"):
            text = re.sub(rf"({key}: cost < )(\S+)",
                          lambda m: m.group(1) + f"{float(m.group(2)) * scale:.4g}", text)
        path.write_text(text)
        b = build(path)
        return (sweep(b, progress=False).mean,
                sweep(b, progress=False, estimator=True).mean)


def design_friction(name: str, fractions: list[float]) -> None:
    """The model file's Q and R, the discrete LQR designed on the plant *with* ``f * mu`` of
    joint friction for each f (the controller then assumes friction the nominal model does not
    have): the linear screen, and the full sweep (both configurations, the reported seeds) as
    :func:`swept` runs it. Also the screen of the model file's own K with the friction on each
    coordinate alone, to see which joint's friction the loop cannot take. Writes
    ``research/results/balance_tradeoff_<MODEL>-design-friction.json``."""
    b = build(ROOT / "models" / f"{name}.yaml")
    g = b.design.balance
    mu = joint_friction_mu(b)
    plants = friction_plants(b, np.linspace(0, 1, STEPS))
    rows = []
    for f in fractions:
        Ad, Bd = friction_plants(b, [f])[0]
        K = np.asarray(control.dlqr(Ad, Bd, np.asarray(g.Q), np.asarray(g.R))[0])
        fr, de = screen(b, K, plants)
        alone, est = swept(b, K)
        rows.append({"design_friction": f, "friction": fr, "delay": de, "sweep_mean": [alone, est],
                     "K": K.ravel().tolist()})
        print(f"designed with {f:g} mu: friction {fr:.2f} delay {de:.2f}, sweep {alone:.3f} / "
              f"{est:.3f}", flush=True)
    split = {}
    for i, q in enumerate(b.derived.q):
        only = np.zeros_like(mu)
        only[i] = mu[i]
        radius = [float(max(abs(np.linalg.eigvals(Ad - Bd @ g.K))))
                  for Ad, Bd in friction_plants(b, np.linspace(0, 1, STEPS), only)]
        split[str(q)] = radius
        print(f"model file K, friction on {q} only: stable at "
              f"{np.mean(np.array(radius) < 1):.2f} of the steps, radius at mu {radius[-1]:.5f}")
    own = swept(b, g.K)
    print(f"model file K: sweep {own[0]:.3f} / {own[1]:.3f}")
    out = ROOT / "research" / "results" / f"balance_tradeoff_{name}-design-friction.json"
    out.write_text(json.dumps({"command": "python3 research/balance_tradeoff.py "
                               + " ".join(sys.argv[1:]), "model_file_sweep_mean": own,
                               "designs": rows, "model_file_radius_friction_on_one": split},
                              indent=1) + "\n")
    print(f"wrote {out.relative_to(ROOT)}")


def main() -> None:
    if "--design-friction" in sys.argv:
        at = sys.argv.index("--design-friction")
        design_friction(sys.argv[1], [float(v) for v in sys.argv[at + 1:]])
        return
    args = [a for a in sys.argv[1:] if a != "--sweep"]
    full = "--sweep" in sys.argv
    name = args[0] if args else "pendubot"
    n = int(args[1]) if len(args) > 1 else 1500
    rng = np.random.default_rng(int(args[2]) if len(args) > 2 else 5)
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
    dt = float(b.spec.control.sample_time)
    starts = [g.K] + [np.array(r["K"]).reshape(g.K.shape) for r in front
                      if 0.6 <= r["friction"] <= 0.8][:2]
    opt = []
    for ms in (16, 20, 24):
        K = min((direct(b, k0, int(round(ms * 1e-3 / dt)), plants) for k0 in starts),
                key=lambda k: -sum(screen(b, k, plants)))
        fr, de = screen(b, K, plants)
        slow = float(max(abs(np.linalg.eigvals(Ad - Bd @ K))))
        opt.append({"delay_target_ms": ms, "friction": fr, "delay": de,
                    "slowest_abs_z": slow, "K": K.ravel().tolist()})
        print(f"direct, delays to {ms} ms: friction {fr:.2f} delay {de:.2f} slowest |z| "
              f"{slow:.6f} K {np.round(K, 4).tolist()}")
    own_sweep = None
    if full:
        own_sweep = swept(b, g.K)
        print(f"sweep, model file K: {own_sweep[0]:.3f} / {own_sweep[1]:.3f}")
        for r in [r for r in front if 0.5 <= r["friction"] <= 0.9] + opt:
            r["sweep_mean"] = swept(b, np.array(r["K"]).reshape(g.K.shape))
            print(f"sweep, friction {r['friction']:.2f} delay {r['delay']:.2f}: "
                  f"{r['sweep_mean'][0]:.3f} / {r['sweep_mean'][1]:.3f}", flush=True)
    out = ROOT / "research" / "results" / f"balance_tradeoff_{name}.json"
    out.write_text(json.dumps({"command": "python3 research/balance_tradeoff.py "
                               + " ".join(sys.argv[1:]),
                               "model_file": {"friction": own[0], "delay": own[1],
                                              "K": g.K.ravel().tolist(),
                                              "sweep_mean": own_sweep},
                               "candidates": len(rows), "pareto_front": front,
                               "direct": opt}, indent=1) + "\n")
    print(f"wrote {out.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
