"""Plans made once (docs/cli.md#plans-made-once): the time of ``modelgen simulate`` with no
stored plan, of ``modelgen derive``, and of ``simulate`` after it, for every shipped model with
``law: trajectory``.

Each model runs in a fresh working folder with a fresh plan cache (``$MODELGEN_PLANS``) and the
real command line (``python -m modelgen``, a new process each, as a user runs it):

1. ``simulate MODEL --duration 2`` with nothing stored: it plans (what every command did
   before plans were reused);
2. the cache emptied, ``derive MODEL``: it plans and writes ``generated/<name>/``;
3. the cache emptied again, ``simulate MODEL --duration 2``: it reuses derive's plan.

The C compile cache (``$MODELGEN_CACHE``) is left as it is: the compilation is not what this
measures, and the second ``simulate`` compiles what the first did.

Usage: ``python3 benchmarks/plan_once.py [MODEL.yaml ...]``; writes
``benchmarks/results/plan_once.md`` when run on all of them.
"""

from __future__ import annotations

import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from trajectory import trajectory_models  # noqa: E402

#: seconds simulated by each ``simulate``
DURATION = "2"


def _cpu() -> float:
    """CPU seconds (user and system) of the finished child processes so far."""
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def run(args: list[str], cwd: Path, env: dict[str, str]) -> tuple[float, float, str]:
    """Run ``python -m modelgen ARGS`` in ``cwd``: (wall seconds, CPU seconds, its stderr's
    last plan line). On a shared machine the CPU time is the steadier of the two."""
    t0, c0 = time.perf_counter(), _cpu()
    p = subprocess.run(
        [sys.executable, "-m", "modelgen", *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )
    took, cpu = time.perf_counter() - t0, _cpu() - c0
    if p.returncode != 0:
        raise RuntimeError(f"modelgen {' '.join(args)}: exit {p.returncode}: {p.stderr}")
    plan = [line for line in p.stderr.splitlines() if line.startswith("plan: ")]
    return took, cpu, plan[-1] if plan else ""


def measure(model: Path) -> dict:
    """The three times of the module docstring for ``model``."""
    with tempfile.TemporaryDirectory(prefix="plan-once-") as tmp:
        here = Path(tmp)
        shutil.copy(model, here / model.name)
        cache = here / "cache"
        env = dict(os.environ, MODELGEN_PLANS=str(cache), PYTHONPATH=str(ROOT))
        sim = ["simulate", model.name, "--duration", DURATION, "--out", "sim"]
        fresh = run(sim, here, env)
        shutil.rmtree(cache, ignore_errors=True)
        derive = run(["derive", model.name], here, env)
        shutil.rmtree(cache, ignore_errors=True)
        after = run(sim, here, env)
    return {"model": model.stem, "fresh": fresh, "derive": derive, "after": after}


def _time(r: tuple[float, float, str]) -> str:
    return f"{r[0]:.1f} s ({r[1]:.1f} s CPU)"


def main(argv: list[str]) -> None:
    models = [Path(a) for a in argv] or trajectory_models()
    rows = []
    for m in models:
        r = measure(m)
        rows.append(r)
        print(
            f"{r['model']}: simulate with no plan {_time(r['fresh'])}, derive {_time(r['derive'])}"
            f", simulate after derive {_time(r['after'])}: {r['after'][2]}",
            flush=True,
        )
    if argv:
        return
    lines = [
        "# Plans made once",
        "",
        "Made by `python3 benchmarks/plan_once.py` on a 2-core machine: each shipped model with "
        f"`law: trajectory`, `simulate --duration {DURATION}` with no stored plan (it plans), "
        "then `derive`, then `simulate` again (it reuses derive's plan); each a fresh process, "
        "wall time (CPU time of the process).",
        "",
        "| model | simulate, no plan | derive | simulate after derive |",
        "|---|---|---|---|",
        *(
            f"| {r['model']} | {_time(r['fresh'])} | {_time(r['derive'])} | {_time(r['after'])} |"
            for r in rows
        ),
        "",
    ]
    out = ROOT / "benchmarks" / "results" / "plan_once.md"
    out.write_text("\n".join(lines))
    print(f"wrote {out}")


if __name__ == "__main__":
    main(sys.argv[1:])
