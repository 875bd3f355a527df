"""``modelgen trajopt``'s steps: the request, the plan and its replay, its files and summary.

A planned swing-up is written as ``<name>_trajectory.json`` (the best attempt and why it was
refused, or null) and, when an attempt converged, ``<name>_trajectory.png`` (docs/trajopt.md).
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..control.trajectory import PlanRefused, Trajectory
from ..control.trajectory_law import plan
from ..files import write_file
from ..model.spec import TrajectoryRequest
from ..pipeline import Built, law_check, plan_ends
from .plotting import save, trajectory_figure


def trajopt_request(
    built: Built, horizon: float | None, knots: int | None
) -> tuple[TrajectoryRequest, bool]:
    """The planning problem asked: the model's law trajectory's (else the planner's defaults)
    with ``horizon`` and ``knots`` in place of its own when given; and whether the model has a
    law trajectory of its own (whose design the plan must then accept)."""
    sw = built.spec.control.swingup
    own = sw is not None and sw.trajectory is not None
    request = (sw.trajectory if sw is not None else None) or TrajectoryRequest()
    request = dataclasses.replace(
        request,
        horizon=request.horizon if horizon is None else horizon,
        knots=request.knots if knots is None else knots,
    )
    return request, own


def plan_swingup(
    built: Built, horizon: float | None, knots: int | None, say: Callable[[str], None]
) -> tuple[Trajectory | None, PlanRefused | None]:
    """The swing-up of :func:`trajopt_request`, planned now (never from a cache).

    Parameters
    ----------
    built : Built
        The model, built without its plan.
    horizon, knots : float, int or None
        The longest swing-up and the collocation intervals (None: the model's, else refined).
    say : callable
        Where the planner's progress lines go.

    Returns
    -------
    tuple
        The trajectory (the best attempt when refused, None when no attempt converged) and
        the refusal (None: accepted).
    """
    request, own = trajopt_request(built, horizon, knots)
    check = law_check(built, request) if own and built.design is not None else None
    try:
        return plan(built, request, say, check, plan_ends(built)), None
    except PlanRefused as exc:
        return exc.best, exc


def trajopt_document(
    built: Built, traj: Trajectory | None, refused: PlanRefused | None
) -> dict[str, Any]:
    """The JSON of ``<name>_trajectory.json``: the model, the trajectory (when an attempt
    converged) and why it was refused (null: accepted)."""
    data: dict[str, Any] = {"model": built.spec.name}
    if traj is not None:
        data.update(traj.to_json([str(s) for s in built.derived.states], list(built.spec.inputs)))
    data["refused"] = None if refused is None else refused.format()
    return data


def write_trajopt(
    out: Path, built: Built, traj: Trajectory | None, refused: PlanRefused | None
) -> list[Path]:
    """The JSON and, when an attempt converged, its PNG, in ``out``; the paths written."""
    name = built.spec.name
    path = out / f"{name}_trajectory.json"
    write_file(path, json.dumps(trajopt_document(built, traj, refused), indent=1) + "\n")
    files = [path]
    if traj is not None:
        files.append(save(trajectory_figure(built, traj), out / f"{name}_trajectory.png"))
    return files


def trajopt_lines(built: Built, traj: Trajectory) -> str:
    """The summary of a trajectory for a person: duration, attempts, peaks, replay errors."""
    states = [str(s) for s in built.derived.states]
    peak = ", ".join(
        f"{n} {float(np.max(np.abs(traj.u_closed[:, j]))):.4g}"
        for j, n in enumerate(built.spec.inputs)
    )
    res = traj.resolution
    lines = [
        f"{built.spec.name}: swing-up in {traj.duration:.3f} s at {res['knots']} knots over "
        f"{res['horizon']:g} s, solved in {traj.solve_time:.2f} s",
        f"  attempts: {traj.summary()}",
        f"  peak input (closed loop): {peak}",
    ]
    speeds = ", ".join(
        f"{v} {float(np.max(np.abs(traj.x[:, states.index(v)]))):.3g}"
        for v in built.spec.velocities  # by name: state_order may place them anywhere
    )
    lines.append(f"  peak speed (planned, at the knots): {speeds}")
    lines.append(
        f"  replay error: open loop {traj.open_loop_error:.3g}, TVLQR {traj.closed_loop_error:.3g}"
        f" (tolerance {traj.tolerance:g})"
    )
    return "\n".join(lines)
