"""The stability margin of every shipped balance gain over the robustness sweep's plants, and a
robust design of the pendubot.

Run: python3 benchmarks/margins.py   (writes benchmarks/results/margins.md)

For each ``models/*.yaml`` with a balance design and a sample time, the margin check of
:mod:`modelgen.sim.margins`: per linear criterion of the sweep (each parameter at -25 % and
+25 %, the joint friction 0 to the specified mu, the actuator lag to 20 ms, the measurement delay
to 40 ms in whole sample times) the largest closed-loop |z| of the shipped gain and the margin
``1 - max |z|``. Then the pendubot with ``control.balance.robust`` (the specified joint friction
and up to 20 ms of delay): its design time, its worst |z| over its set beside the shipped dlqr
gain's, and its margin check.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from modelgen.errors import ModelError  # noqa: E402
from modelgen.pipeline import build, build_text  # noqa: E402
from modelgen.sim.margins import MarginCheck, margin_check  # noqa: E402

OUT = ROOT / "benchmarks" / "results" / "margins.md"
#: the robust request added to models/pendubot.yaml's balance design
ROBUST = "    robust:\n      friction: {theta1: 0.007, theta2: 0.002}\n      delay: 0.02\n"
ANCHOR = "    R: 2.178e+04\n"


def _cell(check: MarginCheck, kind: str) -> str:
    """The worst criterion of ``kind``: ``max |z| (margin)``, the parameter's name with it."""
    ms = [m for m in check.criteria if m.kind == kind]
    if not ms:
        return "-"
    m = max(ms, key=lambda m: m.worst.radius)
    name = f"{m.name}: " if kind == "parameter" else ""
    return f"{name}{m.worst.radius:.6f} ({m.worst.margin:+.2e})"


def summary_rows(checks: dict[str, MarginCheck]) -> list[str]:
    rows = [
        "| model | dt | nominal max abs z | worst parameter | joint friction | actuator lag "
        "| delay | least margin |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, c in checks.items():
        rows.append(
            f"| {name} | {c.sample_time * 1e3:.3g} ms | {c.nominal.radius:.6f} | "
            + " | ".join(_cell(c, k) for k in ("parameter", "friction", "lag", "delay"))
            + f" | {c.weakest.worst.margin:+.2e} ({c.weakest.name}) |"
        )
    return rows


def detail_rows(check: MarginCheck) -> list[str]:
    rows = ["| criterion | max abs z | margin | at |", "|---|---|---|---|"]
    for m in check.criteria:
        w = m.worst
        rows.append(f"| {m.name} | {w.radius:.6f} | {w.margin:+.2e} | {w.where} |")
    return rows


def robust_pendubot() -> tuple[list[str], MarginCheck]:
    """The robust pendubot's lines and its margin check."""
    text = (ROOT / "models" / "pendubot.yaml").read_text()
    t0 = time.perf_counter()
    build_text(text, "models/pendubot.yaml")
    plain = time.perf_counter() - t0
    t0 = time.perf_counter()
    b = build_text(text.replace(ANCHOR, ANCHOR + ROBUST), "pendubot_robust.yaml")
    robust = time.perf_counter() - t0
    res = b.design.balance.robust
    k = ", ".join(f"{v:.4g}" for v in res.K[0])
    k0 = ", ".join(f"{v:.4g}" for v in res.K_nominal[0])
    lines = [
        "## A robust pendubot",
        "",
        "`models/pendubot.yaml` with, under `control.balance`:",
        "",
        "```yaml",
        ROBUST.rstrip("\n"),
        "```",
        "",
        f"{res.plants} plants (the friction at its vertices and half) x "
        f"{res.loops // res.plants} delays (0 to 20 ticks) = {res.loops} closed loops.",
        "",
        "| gain | K | worst abs z over the set | margin | worst loop |",
        "|---|---|---|---|---|",
        f"| shipped dlqr | [{k0}] | {res.nominal_worst.radius:.6f} | "
        f"{res.nominal_worst.margin:+.2e} | {res.nominal_worst.where} |",
        f"| robust | [{k}] | {res.worst.radius:.6f} | {res.worst.margin:+.2e} | "
        f"{res.worst.where} |",
        "",
        f"Build with the robust design {robust:.1f} s, without {plain:.1f} s (wall clock, one "
        "run each). Its margin check over the sweep's plants:",
        "",
    ]
    return lines, margin_check(b)


def main() -> int:
    checks, skipped, refused = {}, [], []
    for path in sorted((ROOT / "models").glob("*.yaml")):
        try:
            check = margin_check(build(path))
        except ModelError as exc:
            refused.append(f"{path.stem} ({exc.message})")
            continue
        if check is None:
            skipped.append(path.stem)
        else:
            checks[path.stem] = check
    lines = [
        "# Stability margins of the shipped balance gains",
        "",
        "Made by `python3 benchmarks/margins.py`. The shipped gain's closed loop linearised at "
        "the balance equilibrium, ZOH at the sample time, over each linear criterion of "
        "`modelgen robustness` (each parameter at -25 % and +25 %, the joint friction 0 to "
        "mu = 0.007 / 0.002 N m s/rad, a first-order actuator lag to 20 ms, the measurement "
        "delay to 40 ms in whole sample times): max |z| and, in brackets, the margin "
        "1 - max |z| (negative: the linear loop is unstable there).",
        "",
        *summary_rows(checks),
        "",
    ]
    if skipped:
        lines += [f"No balance design or sample time: {', '.join(skipped)}.", ""]
    if refused:
        lines += [f"Refused by the loader or the design: {'; '.join(refused)}.", ""]
    for name, check in checks.items():
        lines += [f"## {name}", "", *detail_rows(check), ""]
    head, check = robust_pendubot()
    lines += [*head, *detail_rows(check), ""]
    OUT.write_text("\n".join(lines))
    print(f"wrote {OUT.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
