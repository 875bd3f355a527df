"""Plan once: `modelgen derive`, then `modelgen simulate`, on every model with `law: trajectory`.

For each ``models/*.yaml`` whose swing-up is ``law: trajectory``, in a fresh temporary folder,
with a user plan cache of its own (``MODELGEN_PLANS`` in that folder, so no plan is shared
between models, runs or the user's cache; the C compile cache ``MODELGEN_CACHE`` is the
user's, so a first run also times the compiles): the wall time of ``modelgen derive MODEL``
(which plans the swing-up and writes ``generated/<name>/<name>_trajectory.json``), then of
``modelgen simulate MODEL`` (which must reuse that plan, not plan again), each with its
default output folder, a subprocess of ``sys.executable -m modelgen`` run from that folder.
The simulate row also says whether its output named the plan as reused. A command that fails
is reported with its error line.

Usage: ``python3 benchmarks/plan_once.py [MODEL.yaml ...]``; writes
``benchmarks/results/plan_once.md`` when run on all of them. It plans every trajectory model
once from scratch (a minute or more each): run it on an otherwise idle machine.
"""

from __future__ import annotations

import os
import platform
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from trajectory import trajectory_models  # noqa: E402

#: a command that takes longer is stopped and reported as such (s)
TIMEOUT = 1800
#: the simulated time of the `simulate` run (s): the swing-up and the settle test's hold
DURATION = 10.0


def timed(args: list[str], cwd: Path, env: dict[str, str]) -> tuple[float, int, str]:
    """(wall time in s, exit status, stdout and stderr) of ``python -m modelgen ARGS``."""
    start = time.perf_counter()
    try:
        proc = subprocess.run(
            [sys.executable, "-m", "modelgen", *args],
            cwd=cwd,
            env=env,
            capture_output=True,
            text=True,
            timeout=TIMEOUT,
        )
    except subprocess.TimeoutExpired:
        return time.perf_counter() - start, -1, f"error: stopped after {TIMEOUT} s"
    return time.perf_counter() - start, proc.returncode, proc.stdout + proc.stderr


def verdict(status: int, output: str) -> str:
    """``ok`` or the command's first error line."""
    if status == 0:
        return "ok"
    errors = [line for line in output.splitlines() if line.startswith("error")]
    return (errors[0] if errors else f"exit status {status}").replace("|", "/")


def reused(output: str) -> str:
    """Whether the command's output says it reused a plan (``yes``), planned (``no``), or
    neither (``?``)."""
    text = output.lower()
    if re.search(r"\breus", text):
        return "yes"
    if re.search(r"\bplann?ing\b|\battempt\b", text):
        return "no"
    return "?"


def measure(path: Path) -> dict:
    """Derive, then simulate, ``path`` in a fresh folder with a plan cache of its own."""
    with tempfile.TemporaryDirectory(prefix="plan_once-") as tmp:
        work = Path(tmp)
        env = dict(os.environ, MODELGEN_PLANS=str(work / "plans"))
        env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(
            os.pathsep
        )
        model = str(path.resolve())
        t_derive, s_derive, o_derive = timed(["derive", model], work, env)
        t_sim, s_sim, o_sim = timed(
            ["simulate", model, "--duration", str(DURATION), "--out", "simulation"], work, env
        )
    return {
        "model": path.stem,
        "derive": t_derive,
        "derive_verdict": verdict(s_derive, o_derive),
        "simulate": t_sim,
        "simulate_verdict": verdict(s_sim, o_sim),
        "reused": reused(o_sim),
    }


def table(rows: list[dict]) -> str:
    """The Markdown table of :func:`measure`'s rows."""
    lines = [
        "| model | derive (plans) [s] | derive | simulate after derive [s] | simulate | "
        "simulate says reused |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['model']} | {r['derive']:.1f} | {r['derive_verdict']} | {r['simulate']:.1f} | "
            f"{r['simulate_verdict']} | {r['reused']} |"
        )
    return "\n".join(lines) + "\n"


def machine() -> str:
    """The machine, as the other benchmarks name it."""
    return (
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}"
    )


def main(args: list[str]) -> None:
    paths = [Path(a) for a in args] or trajectory_models()
    rows = []
    for p in paths:
        rows.append(measure(p))
        print(table(rows[-1:]).splitlines()[-1], flush=True)
    text = table(rows)
    print(text)
    if not args:
        res = ROOT / "benchmarks" / "results" / "plan_once.md"
        res.write_text(
            "# Plan once: derive, then simulate\n\n"
            "Made by `python3 benchmarks/plan_once.py` on "
            f"{machine()}: every model of `models/` with `law: trajectory`, each in a fresh "
            "folder with a plan cache of its own (`MODELGEN_PLANS`), so `derive` plans from "
            f"scratch and `simulate --duration {DURATION:g}` (a subprocess, as a user runs it) "
            "should reuse derive's plan. Wall times of the whole command, including Python's "
            "start and, where the compile cache does not hold it yet, the C compile.\n\n" + text
        )
        print(f"written {res.relative_to(ROOT)}")


if __name__ == "__main__":
    main(sys.argv[1:])
