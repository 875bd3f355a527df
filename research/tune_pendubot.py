"""Search for a pendubot swing-up that works on the physical model (models/pendubot.yaml).

    python3 research/tune_pendubot.py [N] [seed]

The UFSC report's law (collocated PFL of theta1, v = kp*(target - theta1) - kd*theta1_dot, with
kp = 90, kd = 12, target = pi/2, switch at 22/23 deg of theta1) fails on the physically derived
model.  This script scans, from rest at (-pi/2, 0, 0, 0):
    kp in 20..400 (log), kd in 2..40 (log), target = pi/2 + d, d in -0.4..0.4,
    balance_when: cost < c (c in 0.5..200, log; cost = dx' S dx with the LQR Riccati S),
    coast_when:   cost < r*c (r in 1..4),
with the LQR balance design unchanged (Q = diag(20, 30, 5, 1), R = 3), |tau| <= 0.8.  All
candidates are run as one vectorised batch (research/tune_batch.py: the model's own equations,
RK4 at the 1 kHz controller rate, the same state machine and saturation as the generated C) over
2 processes; a candidate passes if it settles (within 0.05 rad of upright, velocities below
0.1, in balance, held 3 s) within 15 s.  The best
are printed with the fraction of their +-10 % neighbours that also pass (robustness), and the
winner can be checked with the generated C controller: ``modelgen simulate models/pendubot.yaml``.
"""
import sys
from multiprocessing import Pool
from pathlib import Path

import numpy as np
import sympy as sp

sys.path.insert(0, str(Path(__file__).resolve().parent))
from tune_batch import Batch  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
NAMES = ["kp", "kd", "target", "c", "r"]
DURATION = 15.0


def _cost(laws, states):
    from modelgen.model.sym import wrap
    dx = sp.Matrix([wrap(s - v) if p else s - v
                    for s, v, p in zip(states, laws.x_eq, laws.periodic, strict=True)])
    return (dx.T * sp.Matrix(laws.S.tolist()) * dx)[0]


def _work(G):
    from modelgen.model.sym import symbol
    from modelgen.pipeline import build
    from modelgen.sim.simulate import initial_state
    b = build(ROOT / "models" / "pendubot.yaml")
    st = list(b.derived.states)
    c, r = symbol("c"), symbol("r")
    bt = Batch(b, NAMES, balance_when=lambda L: _cost(L, st) < c,
               coast_when=lambda L: _cost(L, st) < r * c)
    return bt.run(G, initial_state(b), DURATION, substeps=1)


def run_all(G):
    with Pool(2) as p:
        parts = p.map(_work, np.array_split(G, max(2, len(G) // 100)))
    return {k: np.concatenate([q[k] for q in parts]) for k in parts[0]}


def sample(rng, n):
    return np.column_stack([10 ** rng.uniform(np.log10(20), np.log10(400), n),
                            10 ** rng.uniform(np.log10(2), np.log10(40), n),
                            np.pi / 2 + rng.uniform(-0.4, 0.4, n),
                            10 ** rng.uniform(np.log10(0.5), np.log10(200), n),
                            rng.uniform(1, 4, n)])


def main(n=2000, seed=0, neighbours=40):
    rng = np.random.default_rng(seed)
    G = sample(rng, n)
    r = run_all(G)
    good = np.isfinite(r["settle"])
    print(f"{good.sum()} of {n} pass")
    best = np.argsort(np.where(good, r["settle"], np.inf))[:min(10, good.sum())]
    rows = []
    for i in best:
        N = G[i] * np.exp(rng.uniform(-0.1, 0.1, (neighbours, len(NAMES))))
        N[:, 2] = G[i, 2] + rng.uniform(-0.05, 0.05, neighbours)  # target: absolute +-0.05
        frac = np.isfinite(run_all(N)["settle"]).mean()
        rows.append((frac, i))
        print(" ".join(f"{k}={v:.4g}" for k, v in zip(NAMES, G[i], strict=True)),
              f"settle={r['settle'][i]:.3f} robust={frac:.2f}", flush=True)
    np.savez("/tmp/tune_pendubot.npz", G=G, **r)
    if rows:
        frac, i = max(rows, key=lambda fr: (fr[0], -r["settle"][fr[1]]))
        print("chosen:", " ".join(f"{k}={v:.4g}" for k, v in zip(NAMES, G[i], strict=True)),
              f"settle={r['settle'][i]:.3f} robust={frac:.2f}")
        print("generated C controller + C plant:", check_c(*G[i]))


def check_c(kp, kd, target, c, r):
    """Settle time of one candidate with the generated C controller (a temporary model file)."""
    import tempfile

    from modelgen.pipeline import build
    from modelgen.sim.simulate import initial_state, settle_time, simulate
    text = (ROOT / "models" / "pendubot.yaml").read_text()
    text = text[: text.index("  swingup:")] + (
        f"  swingup:\n    law: collocated_pfl_pd\n    coordinate: theta1\n"
        f"    target: {target!r}\n    kp: {kp!r}\n    kd: {kd!r}\n"
        f"  switch:\n    balance_when: cost < {c!r}\n    coast_when: cost < {r * c!r}\n")
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "pendubot.yaml"
        path.write_text(text)
        b = build(path)
        run = simulate(b, initial_state(b), DURATION, plant="c", substeps=1)
        return settle_time(b, run)


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:3]))
