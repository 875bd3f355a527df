"""Cost of the firmware control step on the emulated Cortex-M4F, per seed model.

Builds each model's firmware (float, the generated EKF + controller, ``modelgen.firmware.run``),
runs it under QEMU and reports:

* sizes (``arm-none-eabi-size``): ``.text``/``.data``/``.bss`` of the generated code alone
  (``<name>_model.o`` + ``<name>_estimator.o`` + ``<name>_controller.o``, and
  ``<name>_trajectory.o`` with its ``static const`` tables for ``law: trajectory``) and of the
  whole image;
* the worst stack of ``fw_control_step`` (estimator + controller + saturation), from
  ``-fstack-usage`` over the call graph (libm leaves not counted; the path is printed);
* instructions executed per call of ``fw_control_step`` (QEMU exec trace, one instruction per
  translation block: exact counts), over the first ``CALLS`` ticks from rest at the down
  equilibrium (swing-up mode) and from upright + 0.05 rad (balance mode); the first call of a
  run (update only, no prediction) is left out;
* the settle time by the swing-up criterion from rest at down (encoders only), on the host and
  on the M4F, clean and with 1 count of encoder noise plus a 1-tick actuator delay (the runs of
  ``tests/test_firmware.py``, same durations);
* that count as a fraction of a 1 kHz period on a 168 MHz part, assuming one instruction per
  cycle (the M4's single-cycle ALU/FPU ops; loads, branches and the FPU's 14-cycle divide and
  square root cost more, so the cycle count is higher by a model-dependent factor; the column
  at 2 cycles/instruction is a pessimistic bound), and as a fraction of the model's own period.

Usage: ``python3 benchmarks/firmware_cost.py [MODEL ...]``; writes
``benchmarks/results/firmware_cost.md`` when run on all of :data:`MODELS` (the seed systems with
their hand-made laws and with ``law: trajectory``, and the models that have only the latter).

``python3 benchmarks/firmware_cost.py --parameters [MODEL ...]`` measures each model twice, its
C generated with literal and with run-time parameters (``codegen.parameters``; the firmware
passes ``<name>_params_default``), and prints the two side by side; on all of
:data:`PARAMETER_MODELS` it writes ``benchmarks/results/firmware_cost_parameters.md``.
"""

from __future__ import annotations

import statistics
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from modelgen.control.plans import plan_file, read_plan  # noqa: E402
from modelgen.firmware import icount  # noqa: E402
from modelgen.firmware.run import GENERATED, run_firmware  # noqa: E402
from modelgen.pipeline import build  # noqa: E402

MODELS = (
    "cartpole",
    "furuta",
    "pendubot",
    "cartpole_trajectory",
    "furuta_trajectory",
    "pendubot_trajectory",
    "spong_acrobot",
    "wheel_pendulum",
    "pendulum_weak",
    "double_cartpole_lab",
    "reaction_wheel_lab",
    "furuta_torque",
    "cartpole_equations",
    "acrobot_lab",
)
#: the state offset from upright for the balance-mode count
POLE = {"cartpole": 2, "pendubot": 1, "furuta": 1, "cartpole_trajectory": 2,
        "pendubot_trajectory": 1, "furuta_trajectory": 1, "spong_acrobot": 1,
        "wheel_pendulum": 0, "pendulum_weak": 0, "double_cartpole_lab": 1,
        "reaction_wheel_lab": 0, "furuta_torque": 1, "cartpole_equations": 1, "acrobot_lab": 1}
#: the models of the literal / runtime comparison: the seed systems' hand-made laws (PFL, an
#: energy law with the online noise tuning, the Furuta's motor current as an extra state)
PARAMETER_MODELS = ("cartpole", "furuta", "pendubot")
CALLS = 20
CLOCK_HZ = 168e6
PERIOD_1KHZ = 1e-3
#: seconds of each settle-time run (tests/test_firmware.py's)
SETTLE_RUN = {"cartpole": 7.5, "furuta": 6.5, "pendubot": 5.0, "cartpole_trajectory": 7.5,
              "furuta_trajectory": 6.5, "pendubot_trajectory": 5.0, "spong_acrobot": 10.0,
              "wheel_pendulum": 8.0, "pendulum_weak": 8.0, "double_cartpole_lab": 8.0,
              "reaction_wheel_lab": 8.0, "furuta_torque": 8.0, "cartpole_equations": 8.0,
              "acrobot_lab": 10.0}


def measure(model: str, parameters: str | None = None) -> dict:
    # the plan derive wrote beside the committed C (planned again only if its problem changed)
    committed = ROOT / "generated"
    b = build(
        ROOT / "models" / f"{model}.yaml",
        lambda n, k: read_plan(committed / n / plan_file(n), k),
    )
    dt = b.spec.control.sample_time
    upright = np.array(b.analysis.equilibria[b.design.equilibrium], dtype=float)
    offset = 0.05
    if b.laws.trajectory is not None:  # inside the handover region, else it comes to rest
        i = POLE[model]
        offset = min(offset, float(np.sqrt(0.5 * b.laws.trajectory.handover / b.laws.S[i, i])))
    upright[POLE[model]] += offset
    counts: dict[str, list[int]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for label, x0 in (("swing-up", None), ("balance", upright)):
            r = run_firmware(b, "cortex-m4f", (CALLS + 2) * dt, Path(tmp) / label, x0,
                             parameters=parameters)
            counts[label] = icount.count_calls(r.elf, "fw_control_step", calls=CALLS + 1)[1:]
        est = icount.count_calls(r.elf, f"{model}_estimator_step", calls=CALLS + 1)[1:]
        ctl = icount.count_calls(r.elf, f"{model}_controller_step", calls=CALLS + 1)[1:]
        settle = {}
        for target in ("host", "cortex-m4f"):
            for label, sim in (("clean", {}), ("noise + delay", {"noise_counts": 1.0,
                                                                 "delay_ticks": 1})):
                rs = run_firmware(b, target, SETTLE_RUN[model], Path(tmp) / f"{target}{label}",
                                  parameters=parameters, **sim)
                settle[(target, label)] = rs.summary["settle_time"] \
                    if rs.summary["settled"] else None
    worst = max(max(c) for c in counts.values())
    return {
        "model": model, "parameters": r.summary["parameters"], "dt": dt,
        "sizes": r.summary["sizes"], "stack": r.summary["stack"],
        "stack_path": r.summary["stack_path"], "counts": counts, "worst": worst,
        "estimator": statistics.median(est), "controller": statistics.median(ctl),
        "frac_1khz": worst / (CLOCK_HZ * PERIOD_1KHZ),
        "frac_own": worst / (CLOCK_HZ * dt), "settle": settle,
    }


def table(rows: list[dict]) -> str:
    def sz(d: dict) -> str:
        return f"{d['text']} / {d['data']} / {d['bss']}"

    out = ["| model | generated .text/.data/.bss (B) | of which estimator .text | of which "
           "trajectory tables and law .text | whole image .text/.data/.bss (B) | worst stack of "
           "the control step (B) |", "|---|---|---|---|---|---|"]
    for r in rows:
        s = r["sizes"]
        tj = s["trajectory"]["text"] if "trajectory" in s else "-"
        out.append(f"| {r['model']} | {sz(s['generated'])} | {s['estimator']['text']} | {tj} | "
                   f"{sz(s['image'])} | {r['stack']['fw_control_step']} |")
    out += ["", "| model | instructions per control step, worst (swing-up / balance median) | "
            "estimator / controller (median, balance) | of a 1 kHz period at 168 MHz, "
            "1 cycle/instr (at 2 cycles/instr) | of its own period (dt) |", "|---|---|---|---|---|"]
    for r in rows:
        c = r["counts"]
        out.append(
            f"| {r['model']} | {r['worst']} ({statistics.median(c['swing-up']):.0f} / "
            f"{statistics.median(c['balance']):.0f}) | {r['estimator']:.0f} / "
            f"{r['controller']:.0f} | {100 * r['frac_1khz']:.2f} % "
            f"({200 * r['frac_1khz']:.2f} %) | {100 * r['frac_own']:.2f} % "
            f"(dt {r['dt'] * 1e3:.3g} ms) |")
    out += ["", "| model | settle time, host | Cortex-M4F | host, noise 1 count + 1-tick delay | "
            "Cortex-M4F, noise + delay |", "|---|---|---|---|---|"]
    for r in rows:
        cells = [("-" if v is None else f"{v:.2f} s") for v in (
            r["settle"][(t, lab)] for t in ("host", "cortex-m4f")
            for lab in ("clean", "noise + delay"))]
        out.append(f"| {r['model']} | {cells[0]} | {cells[2]} | {cells[1]} | {cells[3]} |")
    return "\n".join(out) + "\n"


def parameters_table(rows: list[dict]) -> str:
    """Literal and runtime rows of each model side by side, the runtime's cost relative."""
    by = {(r["model"], r["parameters"]): r for r in rows}
    models = list(dict.fromkeys(r["model"] for r in rows))
    out = ["| model | parameters | generated .text (B) | worst stack of the control step (B) | "
           "instructions per control step, worst (swing-up / balance median) | estimator / "
           "controller (median, balance) | settle time, M4F clean / noise + delay |",
           "|---|---|---|---|---|---|---|"]
    for m in models:
        lit = by[(m, "literal")]
        for mode in ("literal", "runtime"):
            r = by[(m, mode)]
            c = r["counts"]

            def rel(v: float, ref: float, mode: str = mode) -> str:
                return "" if mode == "literal" else f" ({100 * (v / ref - 1):+.1f} %)"

            text = r["sizes"]["generated"]["text"]
            stack = r["stack"]["fw_control_step"]
            settle = [("-" if v is None else f"{v:.2f} s") for v in (
                r["settle"][("cortex-m4f", lab)] for lab in ("clean", "noise + delay"))]
            out.append(
                f"| {m} | {mode} | {text}{rel(text, lit['sizes']['generated']['text'])} | "
                f"{stack}{rel(stack, lit['stack']['fw_control_step'])} | "
                f"{r['worst']}{rel(r['worst'], lit['worst'])} "
                f"({statistics.median(c['swing-up']):.0f} / "
                f"{statistics.median(c['balance']):.0f}) | "
                f"{r['estimator']:.0f}{rel(r['estimator'], lit['estimator'])} / "
                f"{r['controller']:.0f}{rel(r['controller'], lit['controller'])} | "
                f"{settle[0]} / {settle[1]} |")
    return "\n".join(out) + "\n"


def main_parameters(models: list[str]) -> None:
    rows = [measure(m, mode) for m in models or PARAMETER_MODELS
            for mode in ("literal", "runtime")]
    text = parameters_table(rows)
    print(text)
    if not models:
        res = ROOT / "benchmarks" / "results" / "firmware_cost_parameters.md"
        res.write_text("# Run-time parameters on the emulated Cortex-M4F (QEMU mps2-an386)\n\n"
                       "Made by `python3 benchmarks/firmware_cost.py --parameters` (float, -O2, "
                       "arm-none-eabi-gcc): each model's firmware with its C generated with "
                       "literal and with run-time parameters (`codegen.parameters: runtime`, the "
                       "firmware passing `<name>_params_default`). Generated .text includes "
                       "`<name>_params.o`, the defaults (`.rodata`). In brackets: the runtime "
                       "build against the literal one.\n\n" + text)
        print(f"written {res.relative_to(ROOT)}")


def main(models: list[str]) -> None:
    rows = [measure(m) for m in models or MODELS]
    text = table(rows)
    print(text)
    for r in rows:
        path = " -> ".join(p.rsplit(":", 1)[-1] for p in r["stack_path"])
        print(f"{r['model']}: stack path {path}")
    if not models:
        res = ROOT / "benchmarks" / "results" / "firmware_cost.md"
        res.write_text("# Firmware cost on the emulated Cortex-M4F (QEMU mps2-an386)\n\n"
                       "Made by `python3 benchmarks/firmware_cost.py` (float, -O2, "
                       f"arm-none-eabi-gcc; generated code = {', '.join(GENERATED)}).\n"
                       "Instruction counts are exact (QEMU exec trace); the fractions assume "
                       "the stated cycles per instruction.\n\n" + text)
        print(f"written {res.relative_to(ROOT)}")


if __name__ == "__main__":
    if sys.argv[1:2] == ["--parameters"]:
        main_parameters(sys.argv[2:])
    else:
        main(sys.argv[1:])
