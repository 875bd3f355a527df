"""The trajectory swing-up law on every shipped model that uses it: planning time and what the
plan and its C tables are.

For each ``models/*.yaml`` with ``law: trajectory``: the model is built from scratch (the plan
solved anew, no cache; the time of ``modelgen.control.trajectory_law.plan`` alone and of the
whole build are reported), then

* the plan: its duration, IPOPT's attempts, the peak planned input against the limit;
* the tables: points, sample times between points, and their size in flash in float and in
  double (reference states, slopes, inputs and gains: ``points * (2 NX + NU + NU NX)`` reals);
* the replay of the whole law in Python (tracking, handover, balance) from rest at the start:
  its final cost-to-go as a fraction of the handover level;
* the generated C in closed loop (``modelgen.sim.closedloop``, double, nominal plant, from rest
  at the start): the settle time by the robustness criterion.

Usage: ``python3 benchmarks/trajectory.py [MODEL.yaml ...]``; writes
``benchmarks/results/trajectory.md`` when run on all of them.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import modelgen.control.trajectory_law as trajectory_law  # noqa: E402
from modelgen.pipeline import build, law_check, plan_ends  # noqa: E402
from modelgen.sim import criteria  # noqa: E402
from modelgen.sim.closedloop import ClosedLoop  # noqa: E402
from modelgen.sim.simulate import initial_state  # noqa: E402


def trajectory_models() -> list[Path]:
    out = []
    for p in sorted((ROOT / "models").glob("*.yaml")):
        sw = (yaml.safe_load(p.read_text()).get("control") or {}).get("swingup") or {}
        if sw.get("law") == "trajectory":
            out.append(p)
    return out


def measure(path: Path) -> dict:
    trajectory_law._SOLVED.clear()
    t0 = time.perf_counter()
    b = build(path)
    total = time.perf_counter() - t0
    law, spec = b.laws.trajectory, b.spec
    t0 = time.perf_counter()
    request = spec.control.swingup.trajectory
    # as derive plans: refined until the whole controller's replay accepts, free ends free
    traj = trajectory_law.plan(b, request, check=law_check(b, request), ends=plan_ends(b))
    plan_time = time.perf_counter() - t0
    nx, nu = b.numeric.nx, b.numeric.nu
    reals = law.points * (2 * nx + nu + nu * nx)
    limits = np.array([spec.control.limits[n][1] for n in spec.inputs])
    cl = ClosedLoop(b, substeps=criteria.plant_step_substeps(b))
    run = cl.run(initial_state(b), criteria.DURATION, None)
    ok, settle = criteria.success(b, run)
    return {
        "model": path.stem,
        "build": total,
        "plan": plan_time,
        "attempts": len(traj.attempts),
        "duration": law.duration,
        "peak": float(np.max(np.abs(law.u) / limits)),
        "points": law.points,
        "per_point": law.per_point,
        "dt": law.dt,
        "float_bytes": 4 * reals,
        "double_bytes": 8 * reals,
        "replay": law.replay_cost,
        "settle": settle if ok else None,
    }


def table(rows: list[dict]) -> str:
    out = [
        "| model | plan (IPOPT) | whole build | attempts | swing-up | peak input / limit | "
        "table points x spacing | tables float / double | law replay: final cost / handover | "
        "C closed loop settles |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        settle = "no" if r["settle"] is None else f"{r['settle']:.2f} s"
        out.append(
            f"| {r['model']} | {r['plan']:.1f} s | {r['build']:.1f} s | {r['attempts']} | "
            f"{r['duration']:.2f} s | {r['peak']:.2f} | {r['points']} x "
            f"{r['per_point'] * r['dt'] * 1e3:.3g} ms | {r['float_bytes']} / "
            f"{r['double_bytes']} B | {r['replay']:.2g} | {settle} |"
        )
    return "\n".join(out) + "\n"


def main(args: list[str]) -> None:
    paths = [Path(a) for a in args] or trajectory_models()
    rows = [measure(p) for p in paths]
    text = table(rows)
    print(text)
    if not args:
        res = ROOT / "benchmarks" / "results" / "trajectory.md"
        res.write_text(
            "# The trajectory swing-up law\n\n"
            "Made by `python3 benchmarks/trajectory.py` on a 2-core machine: every shipped model "
            "with `law: trajectory`, planned from scratch (no cache).\n\n" + text
        )
        print(f"written {res.relative_to(ROOT)}")


if __name__ == "__main__":
    main(sys.argv[1:])
