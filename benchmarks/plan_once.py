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


def run(args: list[str], cwd: Path, env: dict[str, str]) -> tuple[float, str]:
    """Run ``python -m modelgen ARGS`` in ``cwd``: (seconds, its stderr's plan lines)."""
    t0 = time.perf_counter()
    p = subprocess.run(
        [sys.executable, "-m", "modelgen", *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )
    took = time.perf_counter() - t0
    if p.returncode != 0:
        raise RuntimeError(f"modelgen {' '.join(args)}: exit {p.returncode}: {p.stderr}")
    plan = [line for line in p.stderr.splitlines() if line.startswith("plan: ")]
    return took, plan[-1] if plan else ""


def measure(model: Path) -> dict:
    """The three times of the module docstring for ``model``."""
    with tempfile.TemporaryDirectory(prefix="plan-once-") as tmp:
        here = Path(tmp)
        shutil.copy(model, here / model.name)
        cache = here / "cache"
        env = dict(os.environ, MODELGEN_PLANS=str(cache), PYTHONPATH=str(ROOT))
        sim = ["simulate", model.name, "--duration", DURATION, "--out", "sim"]
        fresh, _ = run(sim, here, env)
        shutil.rmtree(cache, ignore_errors=True)
        derive, _ = run(["derive", model.name], here, env)
        shutil.rmtree(cache, ignore_errors=True)
        after, said = run(sim, here, env)
    return {"model": model.stem, "fresh": fresh, "derive": derive, "after": after, "said": said}


def main(argv: list[str]) -> None:
    models = [Path(a) for a in argv] or trajectory_models()
    rows = []
    for m in models:
        r = measure(m)
        rows.append(r)
        print(
            f"{r['model']}: simulate with no plan {r['fresh']:.1f} s, derive {r['derive']:.1f} s, "
            f"simulate after derive {r['after']:.1f} s ({r['said']})",
            flush=True,
        )
    if argv:
        return
    lines = [
        "# Plans made once",
        "",
        "Made by `python3 benchmarks/plan_once.py` on a 2-core machine: each shipped model with "
        f"`law: trajectory`, `simulate --duration {DURATION}` with no stored plan (it plans), "
        "then `derive`, then `simulate` again (it reuses derive's plan); each a fresh process.",
        "",
        "| model | simulate, no plan | derive | simulate after derive |",
        "|---|---|---|---|",
        *(
            f"| {r['model']} | {r['fresh']:.1f} s | {r['derive']:.1f} s | {r['after']:.1f} s |"
            for r in rows
        ),
        "",
    ]
    out = ROOT / "benchmarks" / "results" / "plan_once.md"
    out.write_text("\n".join(lines))
    print(f"wrote {out}")


if __name__ == "__main__":
    main(sys.argv[1:])
