"""Random search over the cart-pole energy-shaping swing-up gains (models/cartpole.yaml).

    python3 research/tune_cartpole.py [N] [seed]                 # random search
    python3 research/tune_cartpole.py local kE,kB,kx,kv N SPREAD  # neighbours of a point

Found with: ``1000 0`` (2 of 1000 pass; best kE=5.92, kB=8.4e4, kx=12.6, kv=0.68), then
``local 5.921,83730,12.56,0.679 200 0.2`` (53 % of +-20 % neighbours pass; the passing ones with
the least travel have kE ~ 5, kx ~ 15), then ``local 5,85000,15.5,0.6 200 0.15``: the centre
settles at 3.41 s with |x| <= 0.333 m and 88 % of its +-15 % neighbours pass.

Law (control.swingup of the model file):
    f = -kE*(E_target - Ep)*sign(theta_dot*cos(theta)) - kB*x**11 - kx*x - kv*x_dot
with Ep the pole energy.  Candidates are scored in a vectorised batch (research/tune_batch.py,
2 ms plant steps, 2 processes); a candidate passes if it settles (within 0.05 of upright,
velocities below 0.1, in balance, held 3 s) within 15 s with the cart inside |x| < 0.45 m.
Prints the best passing rows; check them with ``modelgen simulate``.
"""
import sys
from multiprocessing import Pool
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from tune_batch import Batch  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
NAMES = ["kE", "kB", "kx", "kv"]


def _work(G):
    from modelgen.pipeline import build
    from modelgen.sim.simulate import initial_state
    b = build(ROOT / "models" / "cartpole.yaml")
    return Batch(b, NAMES).run(G, initial_state(b), 15.0, substeps=5, cart=0)


def main(n=2000, seed=0):
    rng = np.random.default_rng(seed)
    G = np.column_stack([10 ** rng.uniform(0, 2, n), 10 ** rng.uniform(2, 5, n),
                         rng.uniform(0, 15, n), rng.uniform(0, 5, n)])
    with Pool(2) as p:
        parts = p.map(_work, np.array_split(G, 8))
    r = {k: np.concatenate([q[k] for q in parts]) for k in parts[0]}
    good = np.isfinite(r["settle"]) & (r["cartmax"] < 0.45)
    print(f"{good.sum()} of {n} pass")
    order = np.argsort(np.where(good, r["settle"], np.inf))[:15]
    for i in order:
        if good[i]:
            print(" ".join(f"{k}={v:.4g}" for k, v in zip(NAMES, G[i], strict=True)),
                  f"settle={r['settle'][i]:.2f} cart={r['cartmax'][i]:.3f}")
    np.savez("/tmp/tune_cartpole.npz", G=G, **r)


def local(center, n=200, spread=0.15, seed=1):
    """Score ``center`` and ``n - 1`` log-uniform neighbours within a factor exp(+-spread)."""
    c = np.array([float(v) for v in center.split(",")])
    rng = np.random.default_rng(seed)
    G = c * np.exp(rng.uniform(-spread, spread, (n, len(c))))
    G[0] = c
    with Pool(2) as p:
        parts = p.map(_work, np.array_split(G, 4))
    r = {k: np.concatenate([q[k] for q in parts]) for k in parts[0]}
    good = np.isfinite(r["settle"]) & (r["cartmax"] < 0.45)
    print(f"centre: settle={r['settle'][0]:.2f} cart={r['cartmax'][0]:.3f}; "
          f"{good.mean():.0%} of the neighbours pass")
    for i in np.argsort(np.where(good, r["cartmax"], np.inf))[:8]:
        print(" ".join(f"{k}={v:.4g}" for k, v in zip(NAMES, G[i], strict=True)),
              f"settle={r['settle'][i]:.2f} cart={r['cartmax'][i]:.3f}")


if __name__ == "__main__":
    if sys.argv[1:2] == ["local"]:
        local(sys.argv[2], *(int(a) for a in sys.argv[3:4]),
              *(float(a) for a in sys.argv[4:5]))
    else:
        main(*(int(a) for a in sys.argv[1:3]))
