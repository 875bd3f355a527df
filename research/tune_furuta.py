"""Random search over the Furuta energy swing-up gains (models/furuta.yaml).

    python3 research/tune_furuta.py [N] [seed]

Law (control.swingup of the model file), a torque command turned into a voltage through the
motor model (V = Rm/Km*tau + Km*theta1_dot):
    tau = -kE*(Ep_target - Ep)*sign(theta2_dot*cos(theta2)) - kp*theta1 - kd*theta1_dot
with Ep the pendulum energy (0 hanging, 2*m2*g*l2 upright); balance when
|wrap(theta2 - pi)| < th.  Vectorised batch (research/tune_batch.py), 5 plant steps per
controller period (the motor pole is at -939 1/s), 2 processes.  A candidate passes if it
settles (arm within 0.3 rad) within 15 s.

Found with ``400 0``: 296 of 400 pass; the file uses a rounded kE=10.88, kp=0.0817, kd=0.0054,
th=0.3965 (settle 1.59 s in the batch; 94 % of +-20 % neighbours pass, checked with the same
batch), i.e. kE=11, kp=0.08, kd=0.005, th=0.4: 1.91 s with the generated C controller.
"""
import sys
from multiprocessing import Pool
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from tune_batch import Batch  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
NAMES = ["kE", "kp", "kd", "th"]


def _work(G):
    from modelgen.pipeline import build
    from modelgen.sim.simulate import initial_state
    b = build(ROOT / "models" / "furuta.yaml")
    return Batch(b, NAMES, position_tol={0: 0.3}).run(G, initial_state(b), 15.0, substeps=5,
                                                       cart=0)


def main(n=1000, seed=0):
    rng = np.random.default_rng(seed)
    G = np.column_stack([10 ** rng.uniform(0, 2.5, n), 10 ** rng.uniform(-3, 0, n),
                         10 ** rng.uniform(-4, -1, n), rng.uniform(0.2, 0.8, n)])
    with Pool(2) as p:
        parts = p.map(_work, np.array_split(G, 8))
    r = {k: np.concatenate([q[k] for q in parts]) for k in parts[0]}
    good = np.isfinite(r["settle"])
    print(f"{good.sum()} of {n} pass")
    order = np.argsort(np.where(good, r["settle"], np.inf))[:15]
    for i in order:
        if good[i]:
            print(" ".join(f"{k}={v:.4g}" for k, v in zip(NAMES, G[i], strict=True)),
                  f"settle={r['settle'][i]:.2f} arm_max={r['cartmax'][i]:.3f}")
    np.savez("/tmp/tune_furuta.npz", G=G, **r)


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:3]))
