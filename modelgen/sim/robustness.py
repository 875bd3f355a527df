"""``modelgen robustness``: how far the generated controller holds when the plant is not the model.

Every criterion of :mod:`modelgen.sim.criteria` (its docstring has the criteria and the success
test) swept at ``steps`` values, one closed-loop run per value, run by an
:class:`~modelgen.sim.executors.Executor` (this process, local processes or a Dask cluster: the
same scores on each). Score: the fraction of successes per criterion; the overall score is the
mean of the criterion scores. Written as JSON, Markdown and PNG.
"""

from __future__ import annotations

import json
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..control.estimator import encoders
from ..pipeline import Built
from .closedloop import closed_loop
from .criteria import (
    DEFAULT_STEPS,
    DURATION,
    FEASIBLE,
    FINAL_POSITION_EPS,
    FINAL_VELOCITY_EPS,
    HOLD_TIME,
    SETTLE_WITHIN,
    VELOCITY_TOL,
    Criterion,
    RunResult,
    criteria,
    input_noise_bound,
    plant_step_substeps,
)
from .executors import Executor, LocalProcesses, SweepJob


@dataclass
class Result:
    """All runs of one sweep."""

    built: Built
    crits: list[Criterion]
    ok: np.ndarray  # (criteria, steps) bool
    settle: np.ndarray  # (criteria, steps) float, nan where not settled
    diverged: np.ndarray  # (criteria, steps) bool
    substeps: int
    reasons: list[list[str | None]] = field(default_factory=list)  # per criterion and step
    estimator: bool = False  # the generated estimator in the loop (see :func:`sweep`)
    ok_final: np.ndarray | None = None  # (criteria, steps) bool, by final_state_success

    @property
    def scores(self) -> np.ndarray:
        return self.ok.mean(axis=1)

    @property
    def mean(self) -> float:
        return float(self.scores.mean())

    @property
    def final_scores(self) -> np.ndarray:
        """Per criterion, the fraction of runs that pass :func:`final_state_success`."""
        return self.final_verdicts().mean(axis=1)

    def final_verdicts(self) -> np.ndarray:
        """``ok_final``, which the final-state scores need (set by :func:`sweep`)."""
        if self.ok_final is None:
            raise ValueError("this result has no final-state verdicts (ok_final)")
        return self.ok_final

    def table(self) -> str:
        """The terminal summary: the configuration, a line per criterion, the means."""
        lines = [CONFIG_ESTIMATOR if self.estimator else CONFIG_ALONE]
        for c, sc, ok in zip(self.crits, self.scores, self.ok, strict=True):
            lines.append(f"{c.name:>20s}  {sc:.2f}  {''.join('#' if v else '.' for v in ok)}")
        lines.append(f"{'mean':>20s}  {self.mean:.3f}")
        lines.append(
            f"{'final state only':>20s}  {self.final_scores.mean():.3f}  (RealAIGym's "
            "test, for comparison)"
        )
        return "\n".join(lines)


def sweep(
    built: Built,
    steps: int = DEFAULT_STEPS,
    jobs: int | None = None,
    progress: bool = True,
    substeps: int | None = None,
    seed: int = 1,
    estimator: bool = False,
    executor: Executor | None = None,
) -> Result:
    """Run every criterion at every step on ``executor`` (default: ``jobs`` local processes,
    all cores when None); the runs are seeded from ``seed``, so the result does not depend on
    where they run.

    ``estimator``: the configuration "controller + generated estimator" -- the measured state
    (delayed, noisy) reaches the controller only through the model's outputs, of its coordinates
    read by the model's encoders, 8192 counts by default
    (:func:`~modelgen.control.estimator.counts_per_unit`),
    and the generated ``<name>_estimator_step`` (:class:`~modelgen.sim.closedloop.Disturbances`);
    False: "controller alone", fed the measured full state."""
    from tqdm import tqdm

    substeps = substeps or plant_step_substeps(built)
    crits = criteria(built, steps, seed)
    closed_loop(built, substeps=substeps)  # compile once, before the workers start
    tasks = [(ci, si) for ci in range(len(crits)) for si in range(steps)]
    ok = np.zeros((len(crits), steps), dtype=bool)
    settle = np.full((len(crits), steps), np.nan)
    div = np.zeros((len(crits), steps), dtype=bool)
    final = np.zeros((len(crits), steps), dtype=bool)
    bar = tqdm(
        total=len(tasks),
        desc=f"robustness {built.spec.name}" + (" + estimator" if estimator else ""),
        unit="run",
        file=sys.stderr,
        disable=not progress,
    )

    reasons: list[list[str | None]] = [[None] * steps for _ in crits]

    def record(r: RunResult) -> None:
        ci, si, good, ts, dv, why, fin = r
        ok[ci, si], div[ci, si], final[ci, si] = good, dv, fin
        reasons[ci][si] = why
        settle[ci, si] = np.nan if ts is None else ts
        bar.update()

    job = SweepJob(built.text, built.path, substeps, steps, seed, estimator)
    executor = executor or LocalProcesses(jobs or os.cpu_count() or 1)
    executor.map(job, built, tasks, record)
    bar.close()
    return Result(built, crits, ok, settle, div, substeps, reasons, estimator, final)


# -- output ---------------------------------------------------------------------------------
CONFIG_ALONE = "controller alone (fed the measured full state)"
CONFIG_ESTIMATOR = (
    "controller + generated estimator (fed the estimate from the measured outputs only)"
)


def _criteria_json(res: Result) -> list[dict]:
    crit = []
    for c, ok, st, dv, sc, why, fin, fsc in zip(
        res.crits,
        res.ok,
        res.settle,
        res.diverged,
        res.scores,
        res.reasons,
        res.final_verdicts(),
        res.final_scores,
        strict=True,
    ):
        crit.append(
            {
                "name": c.name,
                "kind": c.kind,
                "unit": c.unit,
                "detail": c.detail,
                "values": list(c.values),
                "success": [bool(v) for v in ok],
                "settle_time": [None if np.isnan(v) else float(v) for v in st],
                "diverged": [bool(v) for v in dv],
                "failure": list(why),
                "score": float(sc),
                "success_final_state": [bool(v) for v in fin],
                "score_final_state": float(fsc),
            }
        )
    return crit


FINAL_STATE_NOTE = (
    f"for comparison with the RealAIGym leaderboard only: its success test, the final state "
    f"alone within {FINAL_POSITION_EPS:g} rad (m) of upright on every coordinate and "
    f"{FINAL_VELOCITY_EPS:g} rad/s on every velocity (eps = [0.35, 0.35, 1.0, 1.0], "
    f"check_only_final_state), on the same runs; the score is the swing-up criterion's"
)


def _final_json(res: Result) -> dict:
    return {
        "mean_score": float(res.final_scores.mean()),
        "min_score": float(res.final_scores.min()),
        "note": FINAL_STATE_NOTE,
    }


def to_json(res: Result, command: str, with_estimator: Result | None = None) -> dict:
    """The content of ``robustness.json``: the configuration "controller alone" at the top
    level, "controller + generated estimator" under ``with_estimator`` when given."""
    b = res.built
    crit = _criteria_json(res)
    out = {
        "model": b.spec.name,
        "command": command,
        "steps": int(res.ok.shape[1]),
        "x0": "down",
        "duration": DURATION,
        "settle_within": SETTLE_WITHIN,
        "hold": HOLD_TIME,
        "sample_time": float(b.spec.control.sample_time or 0.01),
        "plant_substeps": res.substeps,
        "configuration": CONFIG_ALONE,
        "criteria": crit,
        "mean_score": res.mean,
        "min_score": float(res.scores.min()),
        "final_state": _final_json(res),
        "input_noise_bound": {
            "std": dict(zip(b.spec.inputs, map(float, input_noise_bound(b)), strict=True)),
            "note": "the top of the input-noise sweep: white noise held over each control "
            "period at which even an ideal controller keeps the most sensitive "
            f"velocity below {VELOCITY_TOL:g} through the {HOLD_TIME:g} s hold only "
            f"with probability {FEASIBLE:g}",
        },
    }
    if with_estimator is not None:
        e = with_estimator
        out["with_estimator"] = {
            "configuration": CONFIG_ESTIMATOR,
            "criteria": _criteria_json(e),
            "mean_score": e.mean,
            "min_score": float(e.scores.min()),
            "final_state": _final_json(e),
            "note": "measurement noise: only the outputs (positions) of the noisy measured "
            "state reach the estimator, so the velocity noise of the sweep does not "
            "apply in this configuration; the position noise does",
        }
    return out


def _table(res: Result) -> list[str]:
    lines = [
        "| criterion | swept | score | per step (# pass, . fail) | failures "
        "| final state only (RealAIGym) |",
        "|---|---|---|---|---|---|",
    ]
    for c, ok, sc, why, fsc in zip(
        res.crits, res.ok, res.scores, res.reasons, res.final_scores, strict=True
    ):
        marks = "".join("#" if v else "." for v in ok)
        counts = {r: why.count(r) for r in dict.fromkeys(w for w in why if w)}
        fails = ", ".join(f"{r} {k}" for r, k in counts.items()) or "-"
        detail = c.detail
        if res.estimator and c.kind == "measurement_noise":
            detail += " (only the position noise reaches the estimator)"
        lines.append(f"| {c.name} | {detail} | {sc:.2f} | `{marks}` | {fails} | {fsc:.2f} |")
    f = res.final_scores
    lines += [
        "",
        f"Mean score: **{res.mean:.3f}** (lowest criterion {res.scores.min():.2f}); "
        f"by the RealAIGym leaderboard's final-state test {f.mean():.3f} (lowest "
        f"{f.min():.2f})",
    ]
    return lines


def to_markdown(res: Result, command: str, with_estimator: Result | None = None) -> str:
    """Tables: criterion, what is swept, score, success per step (``#`` pass, ``.`` fail), one
    per configuration."""
    lines = [
        f"# Robustness of {res.built.spec.name}",
        "",
        f"`{command}`: from rest at the down equilibrium, one criterion at a time, "
        f"{res.ok.shape[1]} steps each; success = settled within {SETTLE_WITHIN:g} s and "
        f"held {HOLD_TIME:g} s (angles modulo a full turn).",
        "",
        f"## {CONFIG_ALONE[0].upper()}{CONFIG_ALONE[1:]}",
        "",
        *_table(res),
    ]
    if with_estimator is not None:
        lines += [
            "",
            f"## {CONFIG_ESTIMATOR[0].upper()}{CONFIG_ESTIMATOR[1:]}",
            "",
            "As flashed (firmware_sim/): each tick the outputs y of the measured state "
            "(delayed, with noise), its coordinates read by "
            f"{encoders(res.built.spec)[0]}-count encoders as the "
            "firmware's are, go to the generated `_estimator_step`, whose estimate "
            "the controller gets. The estimator measures no velocity: the measurement-"
            "noise sweep's velocity noise does not reach it, only its position noise "
            "(the noise that would give that velocity noise if the velocities were "
            "differenced); that criterion's velocity-noise reading holds only for the "
            "controller alone.",
            "",
            *_table(with_estimator),
        ]
    lines += [
        "",
        "Failures: *no balance* never reached BALANCE; *lost balance* reached it but "
        "did not keep it to the end; *velocity* / *position* balanced to the end but a "
        "velocity above 0.1 (a coordinate off upright) in the last 3 s; *rail* |x| > 0.5 m; "
        "*diverged* non-finite state.",
        "",
        f"Final state only (RealAIGym): {FINAL_STATE_NOTE}.",
        "",
    ]
    return "\n".join(lines)


def plot(res: Result, path: Path) -> None:
    """Heat map of success per criterion and step."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    n, steps = res.ok.shape
    fig, ax = plt.subplots(figsize=(9, 0.45 * n + 1.6))
    ax.imshow(
        res.ok.astype(float),
        cmap=ListedColormap(["#d62728", "#2ca02c"]),
        vmin=0,
        vmax=1,
        aspect="auto",
        interpolation="nearest",
    )
    ax.set_yticks(
        range(n),
        [
            (f"{c.unit} {c.name}" if c.kind == "parameter" else c.name) + f"  {s:.2f}"
            for c, s in zip(res.crits, res.scores, strict=True)
        ],
    )
    ticks = sorted({0, steps // 2, steps - 1})
    ax.set_xticks(ticks, ["min" if t == 0 else "max" if t == steps - 1 else "mid" for t in ticks])
    ax.set_xlabel("step of the sweep (parameters: -25 % .. +25 %; disturbances: 0 .. max)")
    ax.set_title(
        f"{res.built.spec.name}"
        + (" + estimator" if res.estimator else ", controller alone")
        + f": robustness, mean score {res.mean:.3f} (green: swung up and balanced)"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# -- the whole report --------------------------------------------------------------------------
def report(
    built: Built, steps: int = DEFAULT_STEPS, jobs: int | None = None, progress: bool = False
) -> tuple[Result, ...]:
    """The sweep of the controller alone, then (when the model has one) with the estimator."""
    res = sweep(built, steps, jobs, progress=progress)
    if not closed_loop(built, substeps=res.substeps).has_estimator:
        return (res,)
    return res, sweep(built, steps, jobs, progress=progress, estimator=True)


def write_report(results: tuple[Result, ...], command: str, out: Path) -> None:
    """``robustness.json``, ``.md`` and a PNG per configuration into ``out``."""
    res, est = results[0], (results[1] if len(results) > 1 else None)
    out.mkdir(parents=True, exist_ok=True)
    (out / "robustness.json").write_text(json.dumps(to_json(res, command, est), indent=2) + "\n")
    (out / "robustness.md").write_text(to_markdown(res, command, est))
    plot(res, out / "robustness.png")
    if est is not None:
        plot(est, out / "robustness_estimator.png")
