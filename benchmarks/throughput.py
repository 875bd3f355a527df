"""Closed-loop simulation throughput: the C runner against a pure-numpy loop, side by side.

Run: python3 benchmarks/throughput.py   (writes benchmarks/results/throughput.md)

The same loop both ways, per seed model, from rest at the down equilibrium (swing-up, then
balance), the controller at the model's sample time, the plant integrated by RK4 with the
robustness sweep's plant step (``modelgen.sim.robustness.plant_step_substeps``):

* C: ``modelgen.sim.closedloop.ClosedLoop.run`` -- the generated controller and the parametric
  plant, the whole simulation in one C call;
* numpy: ``modelgen.sim.simulate.python_loop`` with ``modelgen.control.reference.PyController`` and
  ``modelgen.dynamics.numeric.NumericModel.rk4_step`` (lambdified sympy, numpy.linalg.solve).

Reported: closed-loop steps (controller ticks, each with its plant substeps) per second, best
of several repeats, and the ratio. The two runs are checked to agree before timing.
"""

from __future__ import annotations

import platform
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from timing import best_of  # noqa: E402

from modelgen.control.reference import PyController  # noqa: E402
from modelgen.pipeline import build  # noqa: E402
from modelgen.sim.closedloop import closed_loop  # noqa: E402
from modelgen.sim.criteria import plant_step_substeps  # noqa: E402
from modelgen.sim.simulate import initial_state, python_loop  # noqa: E402

MODELS = ("pendubot", "cartpole", "furuta")
C_DURATION = 18.0      # s simulated per C call (one robustness run)
NUMPY_DURATION = 1.0   # s simulated by the numpy loop (it is slow)


def measure(name: str) -> dict:
    b = build(ROOT / "models" / f"{name}.yaml")
    substeps = plant_step_substeps(b)
    cl = closed_loop(b, substeps=substeps)
    ctl = PyController(b.derived, b.laws)
    x0 = initial_state(b)
    # same loop: compare the first second before timing
    ref = python_loop(b, x0, NUMPY_DURATION, b.numeric.rk4_step, ctl, substeps=substeps)
    c = cl.run(x0, NUMPY_DURATION)
    agree = float(np.max(np.abs(ref.x - c.x)))
    ticks_c = int(round(C_DURATION / cl.dt))
    ticks_np = int(round(NUMPY_DURATION / cl.dt))
    t_c = best_of(lambda: cl.run(x0, C_DURATION), 5)
    t_np = best_of(lambda: python_loop(b, x0, NUMPY_DURATION, b.numeric.rk4_step, ctl,
                                       substeps=substeps), 2)
    return {"model": name, "dt": cl.dt, "substeps": substeps, "agree": agree,
            "c": ticks_c / t_c, "numpy": ticks_np / t_np}


def main() -> None:
    rows = [measure(n) for n in MODELS]
    lines = [
        "# Closed-loop simulation throughput", "",
        "`python3 benchmarks/throughput.py` on "
        f"{platform.machine()} / Python {platform.python_version()} / numpy {np.__version__}.",
        "Closed-loop steps (controller ticks, each with its RK4 plant substeps) per second, the "
        "same loop through the C runner (`modelgen.sim.closedloop`) and in pure numpy "
        "(`PyController` + `NumericModel.rk4_step`), best of repeats.", "",
        "| model | dt (s) | plant substeps | C steps/s | numpy steps/s | C / numpy | max state "
        "difference over 1 s |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(f"| {r['model']} | {r['dt']:.4g} | {r['substeps']} | {r['c']:,.0f} | "
                     f"{r['numpy']:,.0f} | {r['c'] / r['numpy']:,.0f} x | {r['agree']:.1e} |")
    lines += ["", "Target: the C runner at least 100 x the numpy loop.", ""]
    text = "\n".join(lines)
    out = ROOT / "benchmarks" / "results" / "throughput.md"
    out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
