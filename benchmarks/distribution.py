"""Where a robustness sweep runs: one process, two local processes, a two-worker Dask cluster.

Run: python3 benchmarks/distribution.py [MODEL] [--steps S]
     (writes benchmarks/results/distribution.md; MODEL defaults to pendubot)

One model's sweep (controller alone, ``steps`` values per criterion, the tuning noise seeds),
side by side on the three executors of ``modelgen.sim.executors``:

* ``InProcess``: every run in this process, in order (the reference);
* ``LocalProcesses(2)``: a pool of two forked processes (what ``--jobs 2`` does);
* ``DaskCluster``: a ``distributed.LocalCluster`` of two worker processes on this machine,
  reached over TCP as a remote cluster would be (what ``--scheduler`` does). Its workers
  rebuild the model from its text the first time they see a sweep, so the first sweep on a
  fresh cluster includes that; the table shows the first and a second sweep.

Reported: wall time, closed-loop runs per second, and the distribution's cost per run against
an ideal split of the in-process time over two workers. The three sweeps are checked to give
the same scores before anything is written.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from modelgen.pipeline import build  # noqa: E402
from modelgen.sim.executors import DaskCluster, InProcess, LocalProcesses  # noqa: E402
from modelgen.sim.robustness import sweep  # noqa: E402
from modelgen.tune import TUNING_SEED  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results" / "distribution.md"


def timed(built, steps: int, executor) -> tuple[float, object]:
    t0 = time.perf_counter()
    res = sweep(built, steps, seed=TUNING_SEED, executor=executor, progress=False)
    return time.perf_counter() - t0, res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("model", nargs="?", default="pendubot")
    ap.add_argument("--steps", type=int, default=11)
    args = ap.parse_args()
    from distributed import Client, LocalCluster

    built = build(ROOT / "models" / f"{args.model}.yaml")
    timed(built, 2, InProcess())  # compile the closed loop once, outside the timings
    rows = []
    t1, ref = timed(built, args.steps, InProcess())
    runs = ref.ok.size
    rows.append(("in process (1)", t1))
    t2, local = timed(built, args.steps, LocalProcesses(2))
    rows.append(("local processes (2)", t2))
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as lc, Client(lc) as client:
        td1, dask1 = timed(built, args.steps, DaskCluster(client))
        td2, dask2 = timed(built, args.steps, DaskCluster(client))
    rows += [("Dask LocalCluster (2), first sweep", td1),
             ("Dask LocalCluster (2), second sweep", td2)]
    for other in (local, dask1, dask2):
        assert np.array_equal(other.ok, ref.ok), "an executor changed the result"
        assert np.array_equal(other.settle, ref.settle, equal_nan=True)
    ideal = t1 / 2
    lines = [
        "# Robustness sweep by executor",
        "",
        f"`python3 benchmarks/distribution.py {args.model} --steps {args.steps}`: "
        f"{args.model}, controller alone, {len(ref.crits)} criteria x {args.steps} steps = "
        f"{runs} closed-loop runs, mean score {ref.mean:.3f} on every executor.",
        f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}.",
        "",
        "| executor | wall time (s) | runs/s | cost per run vs an ideal 2-way split (ms) |",
        "|---|---|---|---|",
    ]
    for name, t in rows:
        extra = "" if name.startswith("in process") else f"{(t - ideal) / runs * 1e3:+.1f}"
        lines.append(f"| {name} | {t:.2f} | {runs / t:.1f} | {extra} |")
    lines += [
        "",
        "The first Dask sweep includes each worker rebuilding the model from its text "
        "(derivation and C compilation); a search pays that once per candidate and worker.",
    ]
    RESULTS.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
