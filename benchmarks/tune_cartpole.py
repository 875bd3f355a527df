"""Random search over the cart-pole energy-shaping swing-up gains (models/cartpole.yaml).

    python benchmarks/tune_cartpole.py [N] [seed]

Law (control.swingup of the model file):
    f = -kE*(E_target - Ep)*sign(theta_dot*cos(theta)) - kB*x**11 - kx*x - kv*x_dot
with Ep the pole energy.  Candidates are scored in a vectorised batch (benchmarks/tune_batch.py,
2 ms plant steps, 2 processes); a candidate passes if it settles (criterion of the issue) within
15 s with the cart inside |x| < 0.45 m.  Prints the best passing rows; check them with
``modelgen simulate``.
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
    from modelgen.simulate import initial_state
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


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:3]))
