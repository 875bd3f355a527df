"""Cost of the firmware control step on the emulated Cortex-M4F, per model.

Builds each model's firmware (balance from upright + 0.05 rad), runs it, and prints the
generated code's size, the worst stack of fw_control_step and the instructions executed by
fw_control_step (estimator + controller + saturation) on its first ticks (QEMU trace).
Usage: python3 benchmarks/firmware_cost.py [MODEL ...]
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

from modelgen import toolchain as tc
from modelgen.firmware import run_firmware
from modelgen.pipeline import build

ROOT = Path(__file__).resolve().parents[1]
POLE = {"cartpole": 2, "pendubot": 1, "furuta": 1}


def main(models: list[str]) -> None:
    for model in models or sorted(POLE):
        b = build(ROOT / "models" / f"{model}.yaml")
        x0 = np.array(b.analysis.equilibria[b.design.equilibrium], dtype=float)
        x0[POLE[model]] += 0.05
        with tempfile.TemporaryDirectory() as tmp:
            r = run_firmware(b, "cortex-m4f", 0.05, Path(tmp), x0)
            n = tc.count_calls(r.elf, "fw_control_step", calls=5)
            ctl = tc.count_calls(r.elf, f"{model}_controller_step", calls=5)
        gen = r.summary["sizes"]["generated"]
        print(f"{model}: generated text+data {gen['text'] + gen['data']} B, "
              f"image text {r.summary['sizes']['image']['text']} B, "
              f"stack fw_control_step {r.summary['stack']['fw_control_step']} B, "
              f"instructions/step {n} (controller_step {ctl}), dt {b.spec.control.sample_time:g} s")


if __name__ == "__main__":
    main(sys.argv[1:])
