"""A closed-loop run's report (``modelgen simulate``): its summary, CSV, plot title and lines.

The summary is the JSON document of docs/cli.md (``<name>_simulation.json``); the title and the
lines for a person are read from it, so that the three never disagree.
"""

from __future__ import annotations

import json
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

from ..control.laws import periodic_coordinates
from ..files import write_file
from ..pipeline import Built
from .plotting import Trace
from .simulate import Run, off_travel, settle_time
from .tracking import reference_traces, tracking_errors


def tick(t: float | None, dt: float) -> float | None:
    """A tick's time ``k * dt`` as the decimal it stands for.

    ``k`` times the sample time as written (its shortest decimal), rounded once, so that the
    summary says ``4.786`` (2393 ticks of 0.002 s), not the ``4.7860000000000005`` of the
    floating-point product.

    Parameters
    ----------
    t : float or None
        A time on the tick grid (None: no time, returned as it is).
    dt : float
        The sample time.

    Returns
    -------
    float or None
        The tick's time.
    """
    return None if t is None else float(Fraction(repr(dt)) * round(t / dt))


def sample_time(built: Built) -> float:
    """The loop's tick: the model's sample time, else the loop's 0.01 s (closedloop.py)."""
    return float(built.spec.control.sample_time or 0.01)


def run_summary(built: Built, run: Run, x0: np.ndarray, open_loop: bool) -> dict[str, Any]:
    """The run's summary (docs/cli.md, ``<name>_simulation.json``).

    Parameters
    ----------
    built : Built
        The model.
    run : Run
        The closed-loop (or open-loop) run.
    x0 : numpy.ndarray
        The initial state it started from.
    open_loop : bool
        Whether it ran with u = 0 (no settle time, no tracking).

    Returns
    -------
    dict
        The JSON document, its keys in the documented order.
    """
    names = [str(s) for s in built.derived.states]
    dt = sample_time(built)
    settled = None if open_loop else tick(settle_time(built, run), dt)
    summary: dict[str, Any] = {
        "model": built.spec.name,
        "duration": tick(float(run.t[-1]), dt),
        "x0": dict(zip(names, map(float, x0), strict=True)),
        "open_loop": bool(open_loop),
        "settled": settled is not None,
        "settle_time": settled,
        "peak_input": {
            n: float(np.max(np.abs(run.u[:, j]))) for j, n in enumerate(built.spec.inputs)
        },
        "final_state": dict(zip(names, map(float, run.x[-1]), strict=True)),
        "diverged": bool(run.diverged),
        "diverged_at": run.t_diverged,
        "estimator": run.xhat is not None,
    }
    if run.xhat is not None:
        summary["max_estimate_error"] = dict(
            zip(names, map(float, np.max(np.abs(run.xhat - run.x), axis=0)), strict=True)
        )
    if not open_loop and (tracking := tracking_errors(built, run)):
        summary["tracking"] = tracking  # per referenced state: RMS and peak error
    periodic = periodic_coordinates(built.derived)
    if lin := [s for s in built.derived.q if s not in periodic]:
        summary["peak_travel"] = {
            str(s): float(np.max(np.abs(run.x[:, names.index(str(s))]))) for s in lin
        }
    return summary


def run_csv(built: Built, run: Run) -> str:
    """The run's samples as CSV: ``t``, the states, their estimates, the inputs, the mode."""
    names = [str(s) for s in built.derived.states]
    hats = [f"{n}_hat" for n in names] if run.xhat is not None else []
    xhat = run.xhat if run.xhat is not None else np.zeros((len(run.t), 0))
    rows = ["t," + ",".join(names + hats + list(built.spec.inputs) + ["mode"])]
    rows += [
        ",".join(
            [repr(float(t))]
            + [repr(float(v)) for v in x]
            + [repr(float(v)) for v in xh]
            + [repr(float(v)) for v in u]
            + [str(int(m))]
        )
        for t, x, xh, u, m in zip(run.t, run.x, xhat, run.u, run.mode, strict=True)
    ]
    return "\n".join(rows) + "\n"


def write_run(built: Built, run: Run, summary: dict[str, Any], out: Path) -> Path:
    """``OUT/<name>_simulation.csv`` and ``.json``; the path of the JSON."""
    stem = out / f"{built.spec.name}_simulation"
    write_file(stem.with_suffix(".csv"), run_csv(built, run))
    path = stem.with_suffix(".json")
    write_file(path, json.dumps(summary, indent=2) + "\n")
    return path


def run_title(summary: dict[str, Any]) -> str:
    """The plot's title: the outcome, or the tracking's RMS errors when the run tracks."""
    name = summary["model"]
    if "tracking" in summary:
        return f"{name}: tracking, RMS error " + ", ".join(
            f"{k} {v['rms']:.4g}" for k, v in summary["tracking"].items()
        )
    if summary["open_loop"]:
        return f"{name}: open loop"
    settled = summary["settle_time"]
    return f"{name}: " + ("not settled" if settled is None else f"settled at {settled:.2f} s")


def run_trace(built: Built, run: Run, open_loop: bool) -> Trace:
    """What the plot and the animation draw: the run, with the references it tracked."""
    refs = None if open_loop else reference_traces(built, run)
    return Trace(run.t, run.x, run.u, run.mode, xhat=run.xhat, references=refs)


def run_lines(summary: dict[str, Any]) -> str:
    """The report for a person: the outcome, the peak inputs, the peak travel, the tracking."""
    if summary["open_loop"]:
        how = "open loop"
    elif summary["settled"]:
        how = f"settled at {summary['settle_time']:g} s"
    else:
        how = "not settled"
    if summary["diverged"]:
        how += f", diverged at {summary['diverged_at']:g} s"
    lines = [f"{summary['model']}: {how} in {summary['duration']:g} s"]
    lines.append(
        "  peak input: " + ", ".join(f"{k} {v:.4g}" for k, v in summary["peak_input"].items())
    )
    if "peak_travel" in summary:
        lines.append(
            "  peak travel: " + ", ".join(f"{k} {v:.4g}" for k, v in summary["peak_travel"].items())
        )
    for k, v in summary.get("tracking", {}).items():
        lines.append(f"  tracking {k}: RMS error {v['rms']:.4g}, peak {v['max']:.4g}")
    return "\n".join(lines)


def diverged_warning(built: Built, run: Run) -> str | None:
    """The ``warning:`` line of a run whose plant state became non-finite (None: it did not)."""
    if not run.diverged:
        return None
    return (
        f"warning: {built.spec.name}: the plant state became non-finite at "
        f"t = {run.t_diverged:.6g} s; the run stops there"
    )


def travel_warnings(built: Built, x: np.ndarray) -> list[str]:
    """One ``warning:`` line per coordinate the run takes beyond its declared ``travel``."""
    lines = []
    for name in off_travel(built, x):
        lo, hi = built.spec.travel[name]
        column = np.asarray(x, dtype=float)[:, built.derived.state_index(name)]
        column = column[np.isfinite(column)]
        value = float(column[np.argmax(np.abs(column))])
        lines.append(
            f"warning: {built.spec.name}: {name} reached {value:.4g}, beyond its travel "
            f"[{lo:g}, {hi:g}] (the simulated plant has no end stops)"
        )
    return lines
