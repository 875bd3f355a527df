"""The Monte Carlo criterion of ``modelgen robustness`` on every shipped model with a swing-up.

Run: python3 benchmarks/monte_carlo.py [MODEL ...] [--plants N] [--span S] [--jobs J]
     (writes benchmarks/results/monte_carlo.md; MODEL defaults to the six below)

For the seed and RealAIGym models with a swing-up law (pendubot, cartpole, furuta,
realaigym_pendubot and its trajectory variant, realaigym_acrobot; the tracking-only models have
no swing-up to test, the other trajectory variants are in ``swingup_laws.py``), the Monte Carlo
alone, as
``modelgen robustness models/<name>.yaml --monte-carlo-only`` runs it: ``plants`` random plants
(200), each with every swept parameter drawn at once, uniformly within +-``span`` (10 %) of
nominal from the fixed seed, the controller on its nominal design, from rest at down, success by
the sweep's settle test; in both configurations (controller alone, and with the generated
estimator). Reported per model and configuration: the success fraction and the failed plants
with their draws and why they failed; beside them, whether the nominal plant passes the same
test (controller alone), the baseline the draws move away from.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from modelgen.pipeline import build  # noqa: E402
from modelgen.sim.criteria import (  # noqa: E402
    MONTE_CARLO_PLANTS,
    MONTE_CARLO_SPAN,
    MonteCarlo,
    nominal_success,
    parameter_roles,
)
from modelgen.sim.robustness import Result, monte_carlo_markdown, report  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results" / "monte_carlo.md"
MODELS = (
    "pendubot",
    "cartpole",
    "furuta",
    "realaigym_pendubot",
    "realaigym_pendubot_trajectory",
    "realaigym_acrobot",
)
CONFIGURATIONS = ("controller alone", "with the generated estimator")


Row = tuple[str, tuple[Result, ...], bool, float]


def run_model(name: str, mc: MonteCarlo, jobs: int) -> Row:
    """Both configurations' Monte Carlo on ``models/<name>.yaml``, whether the nominal plant
    passes, and the Monte Carlo's wall time, s."""
    built = build(ROOT / "models" / f"{name}.yaml")
    t0 = time.perf_counter()
    results = report(built, jobs=jobs, progress=True, monte_carlo=mc, swept=False)
    wall = time.perf_counter() - t0
    return name, results, nominal_success(built), wall


def fraction_cell(res: Result) -> str:
    """``0.985 (197/200)``."""
    runs = res.monte_carlo
    assert runs is not None
    return f"{runs.fraction:.3f} ({int(runs.ok.sum())}/{len(runs.ok)})"


def causes(res: Result) -> str:
    """The failed plants' causes with their counts, the most frequent first; ``-`` for none."""
    runs = res.monte_carlo
    assert runs is not None
    whys = [runs.why(i) for i in runs.failed]
    counts = sorted(((whys.count(w), w) for w in set(whys)), key=lambda c: (-c[0], c[1]))
    return ", ".join(f"{w} {k}" for k, w in counts) or "-"


def summary(rows: list[Row]) -> list[str]:
    """The table of every model: parameters, the nominal plant, the fraction per
    configuration, the causes."""
    lines = [
        "| model | varied parameters | nominal plant | controller alone | with the generated "
        "estimator | failures, alone | failures, with the estimator | wall time (s) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, results, nominal, wall in rows:
        params = ", ".join(parameter_roles(results[0].built))
        cells = [fraction_cell(r) for r in results] + ["-"] * (2 - len(results))
        why = [causes(r) for r in results] + ["-"] * (2 - len(results))
        passes = "passes" if nominal else "fails"
        row = [name, params, passes, *cells, *why, f"{wall:.1f}"]
        lines.append("| " + " | ".join(row) + " |")
    return lines


def details(rows: list[Row]) -> list[str]:
    """Per model and configuration, the draw and the table of failed plants."""
    lines: list[str] = []
    for name, results, _, _ in rows:
        for config, res in zip(CONFIGURATIONS, results, strict=False):
            assert res.monte_carlo is not None
            lines += ["", f"## {name}, {config}", "", *monte_carlo_markdown(res.monte_carlo)]
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("models", nargs="*", default=list(MODELS))
    ap.add_argument("--plants", type=int, default=MONTE_CARLO_PLANTS)
    ap.add_argument("--span", type=float, default=MONTE_CARLO_SPAN)
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args()
    mc = MonteCarlo(args.plants, args.span)
    rows = []
    t0 = time.perf_counter()
    for name in args.models:
        rows.append(run_model(name, mc, args.jobs))
        print(f"{name}: " + " / ".join(fraction_cell(r) for r in rows[-1][1]), flush=True)
    total = time.perf_counter() - t0
    runs = sum(len(r.monte_carlo.ok) for _, res, _, _ in rows for r in res if r.monte_carlo)
    argv = " ".join(sys.argv[1:])
    lines = [
        "# Monte Carlo of the plant parameters",
        "",
        f"`python3 benchmarks/monte_carlo.py{' ' + argv if argv else ''}`: per model "
        f"{mc.plants} random plants, every swept parameter drawn at once, independently and "
        f"uniformly within +-{100 * mc.span:g} % of nominal (plant i by numpy's "
        f"`default_rng(({mc.seed}, i))`), the controller on its nominal design; from rest at "
        "down, success = settled at upright within 15 s and held 3 s (the robustness sweep's "
        "test). Each cell: success fraction (successes/plants); *nominal plant*: the model's "
        "own parameters, controller alone, by the same test; the wall time is the Monte "
        "Carlo's, both configurations.",
        f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}; {args.jobs} processes; {runs} closed-loop runs "
        f"in {total:.0f} s (model builds included).",
        "",
        *summary(rows),
        *details(rows),
        "",
        "Failures: *no balance* never reached BALANCE; *lost balance* reached it but did not "
        "keep it to the end; *velocity* / *position* balanced to the end but a velocity above "
        "0.1 (a coordinate off upright) in the last 3 s; *rail* |x| > 0.5 m; *diverged* "
        "non-finite state; *FAULT* after a label: the controller returned its FAULT mode at "
        "some tick.",
    ]
    RESULTS.write_text("\n".join(lines) + "\n")
    print("\n".join(lines[: 7 + len(rows)]))


if __name__ == "__main__":
    main()
