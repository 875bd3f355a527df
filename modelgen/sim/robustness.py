"""``modelgen robustness``: how far the generated controller holds when the plant is not the model.

Every criterion of :mod:`modelgen.sim.criteria` (its docstring has the criteria and the success
test) swept at ``steps`` values, one closed-loop run per value, run by an
:class:`~modelgen.sim.executors.Executor` (this process, local processes or a Dask cluster: the
same scores on each). Score: the fraction of successes per criterion; the overall score is the
mean of the criterion scores. Beside them, in the same runs' executor, the Monte Carlo criterion
(random plants, every parameter drawn at once), reported by its success fraction and its failed
plants. Written as JSON, Markdown and PNG.
"""

from __future__ import annotations

import json
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..control.estimator import encoders
from ..files import save_figure, write_file
from ..pipeline import Built
from . import SWEEP_SEED
from .closedloop import closed_loop
from .criteria import (
    DEFAULT_STEPS,
    DURATION,
    FEASIBLE,
    FINAL_POSITION_EPS,
    FINAL_VELOCITY_EPS,
    HOLD_TIME,
    SETTLE_WITHIN,
    Criterion,
    MonteCarlo,
    RunResult,
    input_noise_bound,
    job_criteria,
    plant_step_substeps,
    sweep_ranges,
)
from .executors import Executor, LocalProcesses, SweepJob
from .margins import MarginCheck
from .simulate import VELOCITY_TOL

#: failed plants of the Monte Carlo listed in the terminal summary (all are in the files)
CONSOLE_FAILURES = 20


@dataclass
class MonteCarloRuns:
    """The Monte Carlo criterion's runs in one configuration, plant by plant
    (:func:`~modelgen.sim.criteria.monte_carlo`)."""

    crit: Criterion  # its plants: ``crit.parameters``, ``crit.deviations``
    settings: MonteCarlo
    ok: np.ndarray  # (plants,) bool
    settle: np.ndarray  # (plants,) float, nan where not settled
    reasons: list[str | None]  # per plant, the sweep's failure label
    fault: np.ndarray  # (plants,) bool: the controller returned FAULT at some tick
    ok_final: np.ndarray  # (plants,) bool, by final_state_success

    @property
    def fraction(self) -> float:
        """The fraction of plants that pass the success test."""
        return float(self.ok.mean())

    @property
    def failed(self) -> list[int]:
        """The indices of the plants that failed, in order."""
        return [int(i) for i in np.flatnonzero(~self.ok)]

    def why(self, i: int) -> str:
        """Why plant ``i`` failed: its failure label, and ``FAULT`` when the controller
        returned it."""
        return f"{self.reasons[i]}" + (", FAULT" if self.fault[i] else "")

    def deviations(self, i: int) -> dict[str, float]:
        """Plant ``i``'s drawn relative deviation of each parameter."""
        return dict(zip(self.crit.parameters, self.crit.deviations[i], strict=True))

    def summary(self) -> str:
        """One line: the success fraction, the plants and the span."""
        return (
            f"{self.fraction:.3f}  ({int(self.ok.sum())} of {len(self.ok)} plants, every "
            f"parameter drawn within +-{100 * self.settings.span:g} %, seed {self.settings.seed})"
        )

    def lines(self) -> list[str]:
        """The terminal summary: the success fraction, then the failed plants (at most
        ``CONSOLE_FAILURES``)."""
        out = [f"{'monte carlo':>20s}  {self.summary()}"]
        for i in self.failed[:CONSOLE_FAILURES]:
            out.append(f"{f'plant {i}':>20s}  {self.why(i)}: {_percentages(self.deviations(i))}")
        if (more := len(self.failed) - CONSOLE_FAILURES) > 0:
            out.append(f"{'':>20s}  and {more} more failed plants (in robustness.md)")
        return out


def _percentages(deviations: dict[str, float]) -> str:
    """``m1 +7.3 %, m2 -2.1 %, ...``."""
    return ", ".join(f"{n} {100 * r:+.1f} %" for n, r in deviations.items())


@dataclass
class _Runs:
    """The verdicts of a block of runs, ``(rows, columns)``: the swept criteria by step, or the
    Monte Carlo's one row by plant."""

    ok: np.ndarray
    settle: np.ndarray
    diverged: np.ndarray
    final: np.ndarray
    fault: np.ndarray
    reasons: list[list[str | None]]

    @classmethod
    def empty(cls, rows: int, columns: int) -> _Runs:
        def flags() -> np.ndarray:
            return np.zeros((rows, columns), dtype=bool)

        reasons: list[list[str | None]] = [[None] * columns for _ in range(rows)]
        return cls(flags(), np.full((rows, columns), np.nan), flags(), flags(), flags(), reasons)

    def record(self, row: int, r: RunResult) -> None:
        """Keep run ``r`` (of :func:`~modelgen.sim.criteria.run_task`) in ``row``."""
        col = r.step
        self.ok[row, col], self.diverged[row, col] = r.success, r.diverged
        self.final[row, col], self.fault[row, col] = r.final, r.fault
        self.reasons[row][col] = r.failure
        self.settle[row, col] = np.nan if r.settle is None else r.settle

    def monte_carlo(self, crit: Criterion, settings: MonteCarlo) -> MonteCarloRuns:
        """The first row as the runs of the Monte Carlo criterion ``crit``."""
        return MonteCarloRuns(
            crit,
            settings,
            self.ok[0],
            self.settle[0],
            self.reasons[0],
            self.fault[0],
            self.final[0],
        )


@dataclass
class Result:
    """All runs of one sweep (``crits`` empty when it ran the Monte Carlo alone)."""

    built: Built
    crits: list[Criterion]
    ok: np.ndarray  # (criteria, steps) bool
    settle: np.ndarray  # (criteria, steps) float, nan where not settled
    diverged: np.ndarray  # (criteria, steps) bool
    substeps: int
    reasons: list[list[str | None]] = field(default_factory=list)  # per criterion and step
    estimator: bool = False  # the generated estimator in the loop (see :func:`sweep`)
    ok_final: np.ndarray | None = None  # (criteria, steps) bool, by final_state_success
    monte_carlo: MonteCarloRuns | None = None  # the Monte Carlo criterion, when it ran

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
        """The terminal summary: the configuration, a line per criterion, the means, then the
        Monte Carlo's success fraction and failed plants."""
        lines = [CONFIG_ESTIMATOR if self.estimator else CONFIG_ALONE]
        for c, sc, ok, why in zip(self.crits, self.scores, self.ok, self.reasons, strict=True):
            fails = failure_counts(why)
            lines.append(
                f"{c.name:>20s}  {sc:.2f}  {''.join('#' if v else '.' for v in ok)}"
                + (f"  {fails}" if fails else "")
            )
        if self.crits:
            lines.append(f"{'mean':>20s}  {self.mean:.3f}")
            lines.append(
                f"{'final state only':>20s}  {self.final_scores.mean():.3f}  (RealAIGym's "
                "test, for comparison)"
            )
        if self.monte_carlo is not None:
            lines += self.monte_carlo.lines()
        return "\n".join(lines)


def sweep(
    built: Built,
    steps: int = DEFAULT_STEPS,
    jobs: int | None = None,
    progress: bool = True,
    substeps: int | None = None,
    seed: int = SWEEP_SEED,
    estimator: bool = False,
    executor: Executor | None = None,
    monte_carlo: MonteCarlo | None = None,
    swept: bool = True,
) -> Result:
    """Run every criterion at every step on ``executor`` (default: ``jobs`` local processes,
    all cores when None); the runs are seeded from ``seed``, so the result does not depend on
    where they run. ``steps`` levels of each criterion from none to the model's top;
    ``progress`` draws a bar on stderr; ``substeps`` RK4 steps of the plant per controller
    period (default :func:`plant_step_substeps`).

    ``estimator``: the configuration "controller + generated estimator" -- the measured state
    (delayed, noisy) reaches the controller only through the model's outputs, of its coordinates
    read by the model's encoders, 8192 counts by default
    (:func:`~modelgen.control.estimator.counts_per_unit`),
    and the generated ``<name>_estimator_step`` (:class:`~modelgen.sim.closedloop.Disturbances`);
    False: "controller alone", fed the measured full state.

    ``monte_carlo``: also run the Monte Carlo criterion with these settings, in the same
    executor's runs (its draws are fixed by its seed); ``swept`` False: the Monte Carlo alone,
    without the swept criteria.

    Returns
    -------
    Result
        ``crits`` (the criteria), ``ok``, ``settle`` and ``diverged`` (criteria x steps
        arrays), ``mean`` (the fraction of runs that pass, averaged over the criteria),
        ``table()`` (the terminal table) and, asked for,
        ``monte_carlo``.
    """
    from tqdm import tqdm

    if not swept and monte_carlo is None:
        raise ValueError("nothing to run: neither the swept criteria nor a Monte Carlo")
    substeps = substeps or plant_step_substeps(built)
    options = () if monte_carlo is None else (("monte_carlo", monte_carlo),)
    job = SweepJob.of(built, substeps, steps, seed, estimator, options=options)
    every, mc = job_criteria(built, job)
    crits = every if swept else []
    closed_loop(built, substeps=substeps)  # compile once, before the workers start
    tasks = [(ci, si) for ci in range(len(crits)) for si in range(steps)]
    if monte_carlo is not None:
        tasks += [(len(every), i) for i in range(monte_carlo.plants)]
    runs = _Runs.empty(len(crits), steps)
    plants = _Runs.empty(1, 0 if monte_carlo is None else monte_carlo.plants)
    bar = tqdm(
        total=len(tasks),
        desc=f"robustness {built.spec.name}" + (" + estimator" if estimator else ""),
        unit="run",
        file=sys.stderr,
        disable=not progress,
    )

    def record(r: RunResult) -> None:
        if r.criterion == len(every):
            plants.record(0, r)
        else:
            runs.record(r.criterion, r)
        bar.update()

    executor = executor or LocalProcesses(jobs or os.cpu_count() or 1)
    executor.map(job, built, tasks, record)
    bar.close()
    mcr = None if mc is None or monte_carlo is None else plants.monte_carlo(mc, monte_carlo)
    return Result(
        built,
        crits,
        runs.ok,
        runs.settle,
        runs.diverged,
        substeps,
        runs.reasons,
        estimator,
        runs.final,
        mcr,
    )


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


def _scores_json(res: Result) -> dict:
    """The swept criteria and their scores (none, the scores null, for the Monte Carlo
    alone)."""
    if not res.crits:
        return {"criteria": [], "mean_score": None, "min_score": None, "final_state": None}
    return {
        "criteria": _criteria_json(res),
        "mean_score": res.mean,
        "min_score": float(res.scores.min()),
        "final_state": _final_json(res),
    }


MONTE_CARLO_NOTE = (
    "plant i is drawn by numpy.random.default_rng((seed, i)): for each parameter, in the order "
    "of parameters, a relative deviation uniform within +-span, independent of the others; the "
    "plant has nominal * (1 + deviation) for every parameter at once, the controller the "
    "nominal design; success and failure labels as the swept criteria's"
)


def _monte_carlo_json(mc: MonteCarloRuns, built: Built) -> dict:
    """The Monte Carlo's runs: per plant its draw and verdict, the fraction, the failures."""
    nominal = built.spec.parameters
    return {
        "plants": mc.settings.plants,
        "span": mc.settings.span,
        "seed": mc.settings.seed,
        "detail": mc.crit.detail,
        "parameters": {n: float(nominal[n]) for n in mc.crit.parameters},
        "deviations": [list(row) for row in mc.crit.deviations],
        "success": [bool(v) for v in mc.ok],
        "settle_time": [None if np.isnan(v) else float(v) for v in mc.settle],
        "failure": list(mc.reasons),
        "success_fraction": mc.fraction,
        "success_final_state": [bool(v) for v in mc.ok_final],
        "fraction_final_state": float(mc.ok_final.mean()),
        "failures": [
            {
                "index": i,
                "deviations": mc.deviations(i),
                "failure": mc.reasons[i],
                "fault": bool(mc.fault[i]),
            }
            for i in mc.failed
        ],
        "note": MONTE_CARLO_NOTE,
    }


def to_json(res: Result, command: str, with_estimator: Result | None = None) -> dict:
    """The content of ``robustness.json``: the configuration "controller alone" at the top
    level, "controller + generated estimator" under ``with_estimator`` when given."""
    b = res.built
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
        **_scores_json(res),
        "input_noise_bound": {
            "std": dict(zip(b.spec.inputs, map(float, input_noise_bound(b)), strict=True)),
            "note": "the top of the input-noise sweep: white noise held over each control "
            "period at which even an ideal controller keeps the most sensitive "
            f"velocity below {VELOCITY_TOL:g} through the {HOLD_TIME:g} s hold only "
            f"with probability {FEASIBLE:g}",
        },
    }
    if res.monte_carlo is not None:
        out["monte_carlo"] = _monte_carlo_json(res.monte_carlo, b)
    if with_estimator is not None:
        e = with_estimator
        out["with_estimator"] = {
            "configuration": CONFIG_ESTIMATOR,
            **_scores_json(e),
            "note": "measurement noise: only the outputs (positions) of the noisy measured "
            "state reach the estimator, so the velocity noise of the sweep does not "
            "apply in this configuration; the position noise does",
        }
        if e.monte_carlo is not None:
            out["with_estimator"]["monte_carlo"] = _monte_carlo_json(e.monte_carlo, b)
    return out


def failure_counts(why: list[str | None]) -> str:
    """``no balance 3, rail 2``: how many runs failed for each reason, in order of first
    appearance (empty when none failed)."""
    counts = {r: why.count(r) for r in dict.fromkeys(w for w in why if w)}
    return ", ".join(f"{r} {k}" for r, k in counts.items())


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
        fails = failure_counts(why) or "-"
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


def monte_carlo_markdown(mc: MonteCarloRuns) -> list[str]:
    """The Monte Carlo's Markdown lines: how the plants are drawn, the success fraction, and a
    table of the failed plants with their draws and why they failed."""
    c = mc.crit
    lines = [
        f"{c.detail[0].upper()}{c.detail[1:]}. Plant i is drawn by numpy's "
        f"`default_rng(({mc.settings.seed}, i))`; the controller keeps the nominal design. "
        f"Success fraction **{mc.fraction:.3f}** ({int(mc.ok.sum())} of {len(mc.ok)} plants); "
        f"by the RealAIGym final-state test {mc.ok_final.mean():.3f}.",
        "",
    ]
    if not mc.failed:
        return [*lines, "No plant failed."]
    lines += [
        "| plant | " + " | ".join(c.parameters) + " | failure |",
        "|---|" + "---|" * (len(c.parameters) + 1),
    ]
    for i in mc.failed:
        draw = " | ".join(f"{100 * r:+.1f} %" for r in c.deviations[i])
        lines.append(f"| {i} | {draw} | {mc.why(i)} |")
    return lines


def _section(res: Result) -> list[str]:
    """One configuration's tables: the swept criteria, then the Monte Carlo."""
    lines = _table(res) if res.crits else []
    if res.monte_carlo is not None:
        lines += [*([""] if lines else []), "### Monte Carlo", ""]
        lines += monte_carlo_markdown(res.monte_carlo)
    return lines


def _scope(res: Result) -> str:
    """What ran, for the report's first line."""
    mc = res.monte_carlo
    plants = "" if mc is None else f"{len(mc.ok)} random plants"
    if not res.crits:
        return f"the Monte Carlo criterion alone: {plants}"
    steps = f"one criterion at a time, {res.ok.shape[1]} steps each"
    return steps + (f"; then the Monte Carlo criterion: {plants}" if plants else "")


def ruled_note(built: Built) -> list[str]:
    """The report's note on the sweep's tops the model file does not give (scaled to the model
    by :func:`~modelgen.sim.criteria.sweep_ranges`); none when the file gives them all."""
    r = sweep_ranges(built)
    if not r.ruled:
        return []
    return [
        "",
        f"Scaled to the model (its instability rate {r.rate:.3g} /s; the model file's "
        f"`robustness` section gives the others): {', '.join(r.ruled)}.",
    ]


def to_markdown(res: Result, command: str, with_estimator: Result | None = None) -> str:
    """Tables: criterion, what is swept, score, success per step (``#`` pass, ``.`` fail), one
    per configuration, each followed by its Monte Carlo (success fraction, failed plants with
    their draws) when it ran."""
    lines = [
        f"# Robustness of {res.built.spec.name}",
        "",
        f"`{command}`: from rest at the down equilibrium, {_scope(res)}; success = settled "
        f"within {SETTLE_WITHIN:g} s and held {HOLD_TIME:g} s (angles modulo a full turn).",
        *ruled_note(res.built),
        "",
        f"## {CONFIG_ALONE[0].upper()}{CONFIG_ALONE[1:]}",
        "",
        *_section(res),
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
            "the controller gets."
            + (
                " The estimator measures no velocity: the measurement-"
                "noise sweep's velocity noise does not reach it, only its position noise "
                "(the noise that would give that velocity noise if the velocities were "
                "differenced); that criterion's velocity-noise reading holds only for the "
                "controller alone."
                if with_estimator.crits
                else ""
            ),
            "",
            *_section(with_estimator),
        ]
    lines += [
        "",
        "Failures: *no balance* never reached BALANCE; *lost balance* reached it but "
        "did not keep it to the end; *velocity* / *position* balanced to the end but a "
        "velocity above its tolerance (a coordinate off upright) in the last 3 s; *rail* a "
        "coordinate beyond its declared travel; *diverged* non-finite state."
        + (
            " Monte Carlo: *FAULT* after a label, the controller returned its FAULT mode at "
            "some tick (a state beyond its bounds, a law near a singularity or not finite)."
            if res.monte_carlo is not None
            else ""
        ),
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
    save_figure(fig, path, dpi=110)
    plt.close(fig)


# -- the whole report --------------------------------------------------------------------------
def report(
    built: Built,
    steps: int = DEFAULT_STEPS,
    jobs: int | None = None,
    progress: bool = False,
    monte_carlo: MonteCarlo | None = None,
    swept: bool = True,
) -> tuple[Result, ...]:
    """The sweep of the controller alone, then (when the model has one) with the estimator;
    ``monte_carlo`` and ``swept`` as in :func:`sweep`."""
    res = sweep(built, steps, jobs, progress=progress, monte_carlo=monte_carlo, swept=swept)
    if not closed_loop(built, substeps=res.substeps).has_estimator:
        return (res,)
    est = sweep(
        built, steps, jobs, progress=progress, estimator=True, monte_carlo=monte_carlo, swept=swept
    )
    return res, est


def write_report(
    results: tuple[Result, ...], command: str, out: Path, margins: MarginCheck | None = None
) -> None:
    """``robustness.json``, ``.md`` and, with the swept criteria, a PNG per configuration into
    ``out``; with ``margins`` (:func:`~modelgen.sim.margins.margin_check`) its table too."""
    res, est = results[0], (results[1] if len(results) > 1 else None)
    data, text = to_json(res, command, est), to_markdown(res, command, est)
    if margins is not None:
        data["margins"] = margins.to_json()
        text += "\n" + margins.markdown()
    write_file(out / "robustness.json", json.dumps(data, indent=2) + "\n")
    write_file(out / "robustness.md", text)
    if not res.crits:
        return
    plot(res, out / "robustness.png")
    if est is not None:
        plot(est, out / "robustness_estimator.png")
