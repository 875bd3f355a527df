"""The figures the commands write: a run (``simulate``, ``firmware``), a planned swing-up
(``trajopt``) and a search (``tune``); one function per kind, one :func:`save` for all.

The figures are :class:`matplotlib.figure.Figure` objects drawn without pyplot, so no GUI
backend is ever chosen (importing modelgen switches none).

A run is drawn in one panel per kind of quantity, each with its SI unit
(:func:`state_kinds`, :func:`input_unit`): angles (rad) wrapped about their target (the balance
equilibrium), positions (m) with the declared ``travel``, angular velocities (rad/s),
velocities (m/s), the extra states, and the inputs (N for a force on a position, N m for a
torque on an angle) with their limits; the controller's mode shades every panel, and the
estimate, where an estimator runs, is drawn dotted (black) over the true state.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Patch
from matplotlib.ticker import FuncFormatter, MaxNLocator, MultipleLocator
from matplotlib.typing import ColorType

from ..control.laws import periodic_coordinates
from ..control.reference import MODE_NAMES, Mode
from ..control.trajectory import Trajectory
from ..dynamics.numeric import wrap_angle
from ..files import save_figure
from ..pipeline import Built

#: each kind of state, in the order of the panels, with its unit
STATE_KINDS = {
    "angle": "rad",
    "position": "m",
    "angular velocity": "rad/s",
    "velocity": "m/s",
    "extra state": "",
}
#: the background of each mode
MODE_COLOURS = {
    Mode.SWINGUP: "#fde7c8",
    Mode.COAST: "#e4e4e4",
    Mode.BALANCE: "#d9f0d3",
    Mode.FAULT: "#f7c6c6",
}
#: the phases of a planned swing-up, shaded as the modes are
PHASE_COLOURS = {"swing-up": MODE_COLOURS[Mode.SWINGUP], "upright": MODE_COLOURS[Mode.BALANCE]}
DPI = 90
PANEL_HEIGHT = 1.9  # inches per panel
WIDTH = 10.0  # inches


@dataclass(frozen=True)
class Trace:
    """What a run figure draws: per tick ``t``, the state ``x``, the input ``u``, and
    optionally the ``mode``, the estimate ``xhat`` and references by state name."""

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    mode: np.ndarray | None = None
    xhat: np.ndarray | None = None
    references: Mapping[str, np.ndarray] | None = None


def state_kinds(built: Built) -> list[str]:
    """Per state, its kind (a key of :data:`STATE_KINDS`).

    The model file gives no units; they follow from the model: a coordinate that turns a body
    or enters the equations only through sin, cos and tan is an angle
    (:func:`modelgen.control.laws.periodic_coordinates`), any other coordinate a position; a
    velocity is of its coordinate's kind; an extra state (``extra_states``) has no known unit.
    """
    dm = built.derived
    angles = periodic_coordinates(dm)
    kinds = {q: "angle" if q in angles else "position" for q in dm.q}
    kinds.update(
        {
            v: "angular velocity" if q in angles else "velocity"
            for q, v in zip(dm.q, dm.qd, strict=True)
        }
    )
    return [kinds.get(s, "extra state") for s in dm.states]


def input_unit(built: Built, j: int) -> str:
    """The unit of input ``j``: N m when it acts (through ``B``) on angles only, N on positions
    only, else "" (an input of the extra states, such as a motor voltage, or of both)."""
    dm = built.derived
    angles = periodic_coordinates(dm)
    on = {q in angles for i, q in enumerate(dm.q) if dm.B[i, j] != 0} if dm.nu else set()
    return {frozenset({True}): "N m", frozenset({False}): "N"}.get(frozenset(on), "")


def target_state(built: Built) -> np.ndarray:
    """The state the angles are wrapped about: the balance equilibrium, else ``upright``, else
    the first equilibrium."""
    if built.design is not None:
        return np.asarray(built.design.x_eq, dtype=float)
    eq = built.analysis.equilibria
    return np.asarray(eq.get("upright", next(iter(eq.values()))), dtype=float)


def wrapped(built: Built, x: np.ndarray, target: np.ndarray | None = None) -> np.ndarray:
    """``x`` (rows of states) with every angle within +-pi of its ``target`` (default
    :func:`target_state`)."""
    target = target_state(built) if target is None else target
    out = np.array(x, dtype=float, copy=True)
    for i, kind in enumerate(state_kinds(built)):
        if kind == "angle":
            out[:, i] = target[i] + wrap_angle(out[:, i] - target[i])
    return out


def broken(t: np.ndarray, y: np.ndarray, jump: float = math.pi) -> tuple[np.ndarray, np.ndarray]:
    """``(t, y)`` with a gap (NaN) where ``y`` jumps by more than ``jump``: a wrapped angle drawn
    without a vertical line across the panel at each turn."""
    cut = np.flatnonzero(np.abs(np.diff(y)) > jump) + 1
    return np.insert(t.astype(float), cut, np.nan), np.insert(y.astype(float), cut, np.nan)


def pi_label(value: float, _position: object = None) -> str:
    """A tick at a multiple of pi/2 as ``-pi``, ``pi/2``, ``3pi/2``, ..."""
    n = int(round(value / (math.pi / 2)))
    pi = "\N{GREEK SMALL LETTER PI}"
    if n == 0:
        return "0"
    sign = "-" if n < 0 else ""
    if n % 2:
        return f"{sign}{'' if abs(n) == 1 else abs(n)}{pi}/2"
    return f"{sign}{'' if abs(n) == 2 else abs(n) // 2}{pi}"


def save(fig: Figure, path: Path | str) -> Path:
    """Write ``fig`` to ``path`` (PNG, no software stamp, so that a rerun is identical)."""
    save_figure(fig, path, dpi=DPI, metadata={"Software": None})
    return Path(path)


def _panels(kinds: Sequence[str], extra: int) -> tuple[Figure, list[Axes]]:
    n = len(kinds) + extra
    fig = Figure(figsize=(WIDTH, 1.2 + PANEL_HEIGHT * n), layout="constrained")
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    for ax in axes:
        ax.grid(alpha=0.3)
    return fig, list(axes)


def _shade(
    axes: Sequence[Axes],
    t: np.ndarray,
    labels: np.ndarray,
    colours: Mapping[Mode, str] | Mapping[str, str],
) -> list[Patch]:
    """Shade each stretch of equal ``labels`` in its colour on every axis; the legend patches."""
    if len(t) == 0:
        return []
    starts = np.concatenate([[0], np.flatnonzero(labels[1:] != labels[:-1]) + 1])
    ends = np.concatenate([starts[1:], [len(t) - 1]])
    seen: dict = {}
    for a, b in zip(starts, ends, strict=True):
        key = labels[a].item() if hasattr(labels[a], "item") else labels[a]
        colour = colours.get(key, "#ffffff")
        for ax in axes:
            ax.axvspan(t[a], t[b], color=colour, lw=0, zorder=0)
        seen[key] = colour
    return [
        Patch(color=c, label=MODE_NAMES[Mode(k)] if isinstance(k, int) else str(k))
        for k, c in seen.items()
    ]


def _legend(ax: Axes, extra: Sequence[Patch] = ()) -> None:
    handles, labels = ax.get_legend_handles_labels()
    handles, labels = handles + list(extra), labels + [p.get_label() for p in extra]
    if handles:
        ax.legend(
            handles,
            labels,
            loc="upper left",
            bbox_to_anchor=(1.005, 1.0),
            fontsize=8,
            frameon=False,
        )


def _state_panel(
    ax: Axes,
    built: Built,
    kind: str,
    trace: Trace,
    target: np.ndarray,
    colours: dict[str, ColorType],
) -> None:
    """The states of ``kind``: true (solid), estimate (dotted), reference (dashed), target."""
    names = [str(s) for s in built.derived.states]
    kinds = state_kinds(built)
    x = wrapped(built, trace.x, target)
    xhat = None if trace.xhat is None else wrapped(built, trace.xhat, target)
    for i, n in enumerate(names):
        if kinds[i] != kind:
            continue
        t, y = broken(trace.t, x[:, i]) if kind == "angle" else (trace.t, x[:, i])
        (line,) = ax.plot(t, y, lw=1.2, label=n)
        colours[n] = line.get_color()
        if xhat is not None:
            th, yh = broken(trace.t, xhat[:, i]) if kind == "angle" else (trace.t, xhat[:, i])
            ax.plot(th, yh, ":", lw=1.3, color="k", alpha=0.75, label=f"{n} estimate")
        if trace.references and n in trace.references:
            ref = np.asarray(trace.references[n], dtype=float)
            ax.plot(trace.t, ref, "--", lw=1, color=line.get_color(), label=f"{n} reference")
        if kind in ("angle", "position"):
            ax.axhline(target[i], color=line.get_color(), ls=(0, (1, 3)), lw=1, alpha=0.9)
    if kind == "position":
        for q, (lo, hi) in built.spec.travel.items():
            for v in (lo, hi):
                ax.axhline(v, color="k", ls="-.", lw=0.8)
            ax.plot([], [], "k-.", lw=0.8, label=f"{q} travel")
    lo, hi = ax.get_ylim()
    if kind == "angle" and hi - lo >= math.pi:  # ticks at multiples of pi/2 once they fit
        ax.yaxis.set_major_locator(MultipleLocator(math.pi / 2))
        ax.yaxis.set_major_formatter(FuncFormatter(pi_label))
    unit = STATE_KINDS[kind]
    ax.set_ylabel(f"{kind} [{unit}]" if unit else f"{kind}\n(model units)")


def input_groups(built: Built) -> dict[str, list[int]]:
    """The inputs by unit (:func:`input_unit`), one panel each."""
    groups: dict[str, list[int]] = {}
    for j in range(built.derived.nu):
        groups.setdefault(input_unit(built, j), []).append(j)
    return groups


def _input_panel(
    ax: Axes,
    built: Built,
    unit: str,
    columns: list[int],
    series: Sequence[tuple[np.ndarray, np.ndarray, str, str]],
) -> None:
    """The inputs ``columns`` of ``unit``: each of ``series`` ((t, u, style, suffix)) and the
    limits."""
    names = list(built.spec.inputs)
    limits = built.spec.control.limits
    for j in columns:
        colour = None
        for t, u, style, suffix in series:
            (line,) = ax.step(
                t, u[:, j], where="post", ls=style, lw=1.1, color=colour, label=names[j] + suffix
            )
            colour = line.get_color()
        if names[j] in limits:
            for v in limits[names[j]]:
                ax.axhline(v, color=colour, ls="--", lw=0.8, alpha=0.8)
            ax.plot([], [], "--", color=colour, lw=0.8, label=f"{names[j]} limits")
    label = {"N": "force", "N m": "torque"}.get(unit, "input")
    ax.set_ylabel(f"{label} [{unit}]" if unit else f"{label}\n(model units)")


def present_kinds(built: Built) -> list[str]:
    """The kinds of :data:`STATE_KINDS` the model's states have, in panel order."""
    have = set(state_kinds(built))
    return [k for k in STATE_KINDS if k in have]


def run_figure(built: Built, trace: Trace, title: str) -> Figure:
    """A run: one panel per kind of state, one per unit of input, the mode shaded."""
    kinds = present_kinds(built)
    groups = input_groups(built)
    fig, axes = _panels(kinds, len(groups))
    target = target_state(built)
    colours: dict[str, ColorType] = {}
    for ax, kind in zip(axes, kinds, strict=False):
        _state_panel(ax, built, kind, trace, target, colours)
    for ax, (unit, cols) in zip(axes[len(kinds) :], groups.items(), strict=True):
        _input_panel(ax, built, unit, cols, [(trace.t, trace.u, "-", "")])
    patches = (
        [] if trace.mode is None else _shade(axes, trace.t, np.asarray(trace.mode), MODE_COLOURS)
    )
    for i, ax in enumerate(axes):
        _legend(ax, patches if i == 0 else ())
        if len(trace.t) > 1:
            ax.set_xlim(trace.t[0], trace.t[-1])
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(title)
    return fig


def plot_run(built: Built, trace: Trace, title: str, path: Path | str) -> Path:
    """Write :func:`run_figure` to ``path``."""
    return save(run_figure(built, trace, title), path)


def upright_time(built: Built, xs: np.ndarray, ts: np.ndarray, tolerance: float) -> float:
    """When a planned swing-up ``xs`` (at times ``ts``) reaches its end to stay: the first time
    from which the coordinates' and velocities' error from the last state (angles wrapped)
    stays within ``tolerance`` (Euclidean norm, as the replay's miss)."""
    kinds = state_kinds(built)
    judged = [i for i, k in enumerate(kinds) if k != "extra state"]
    err = np.asarray(xs, dtype=float) - np.asarray(xs, dtype=float)[-1]
    for i in judged:
        if kinds[i] == "angle":
            err[:, i] = wrap_angle(err[:, i])
    far = np.flatnonzero(np.linalg.norm(err[:, judged], axis=1) > tolerance)
    return float(ts[0] if far.size == 0 else ts[min(far[-1] + 1, len(ts) - 1)])


def trajectory_figure(built: Built, traj: Trajectory) -> Figure:
    """A planned swing-up (``modelgen.control.trajectory.Trajectory``): the plan (solid) and
    its TVLQR replay (dashed) per kind of state, the inputs with their limits, the TVLQR gains;
    the swing-up and the upright phases shaded; the title says when the plan is upright."""
    kinds = present_kinds(built)
    groups = input_groups(built)
    fig, axes = _panels(kinds, len(groups) + 1)
    target = np.asarray(traj.x_to, dtype=float)
    plan = Trace(traj.ts, traj.xs, traj.us)
    replay = Trace(traj.ts, traj.x_closed, traj.u_closed)
    names = [str(s) for s in built.derived.states]
    for ax, kind in zip(axes, kinds, strict=False):
        colours: dict[str, ColorType] = {}
        _state_panel(ax, built, kind, plan, target, colours)
        x = wrapped(built, replay.x, target)
        for i, n in enumerate(names):
            if n in colours:
                t, y = broken(replay.t, x[:, i]) if kind == "angle" else (replay.t, x[:, i])
                ax.plot(t, y, "--", lw=0.9, color=colours[n], label=f"{n} TVLQR replay")
    series = [
        (traj.ts[:-1], traj.us, "-", " planned"),
        (traj.ts[:-1], traj.u_closed, "--", " replay"),
    ]
    for ax, (unit, cols) in zip(axes[len(kinds) :], groups.items(), strict=False):
        _input_panel(ax, built, unit, cols, series)
    gains = axes[-1]
    inputs = list(built.spec.inputs)
    for j in range(traj.K.shape[1]):
        for i, n in enumerate(names):
            gains.plot(traj.ts[:-1], traj.K[:, j, i], lw=1, label=f"K[{inputs[j]}, {n}]")
    gains.set_ylabel("TVLQR gain\n(input per state unit)")
    up = upright_time(built, traj.xs, traj.ts, traj.tolerance)
    phases = np.where(np.asarray(traj.ts) < up, "swing-up", "upright")
    patches = _shade(axes, np.asarray(traj.ts), phases, PHASE_COLOURS)
    for i, ax in enumerate(axes):
        _legend(ax, patches if i == 0 else ())
    axes[-1].set_xlabel("t [s]")
    axes[-1].set_xlim(traj.ts[0], traj.ts[-1])
    fig.suptitle(
        f"{built.spec.name}: planned swing-up, upright at {up:.2f} s "
        f"(plan {traj.duration:.2f} s long)"
    )
    return fig


def search_figure(
    numbers: Sequence[int],
    scores: Sequence[float],
    best: int,
    criteria: Mapping[str, Mapping[str, float]],
) -> Figure:
    """A search (``modelgen tune``): the score of each trial (whole numbers on the axis) with
    the best so far, and the best trial's (number ``best``) score per criterion and
    configuration (``criteria``: configuration -> criterion -> score), legend outside the bars."""
    fig = Figure(figsize=(12, 4.2), layout="constrained")
    a, b = fig.subplots(1, 2, width_ratios=(1, 1.25))
    a.plot(numbers, scores, "o", ms=4, label="trial")
    a.step(
        numbers,
        np.maximum.accumulate(np.asarray(scores, dtype=float)),
        where="post",
        label="best so far",
    )
    a.xaxis.set_major_locator(MaxNLocator(integer=True))
    a.set_xlabel("trial")
    a.set_ylabel("score (0 to 1)")
    a.set_ylim(-0.03, 1.03)
    a.set_title(f"{len(numbers)} trials")
    a.grid(alpha=0.3)
    a.legend(loc="best", fontsize=8)
    configs = list(criteria)
    names = list(criteria[configs[0]]) if configs else []
    width = 0.8 / max(1, len(configs))
    for i, c in enumerate(configs):
        b.barh(
            [k + i * width for k in range(len(names))],
            [criteria[c][n] for n in names],
            height=width,
            label=c,
        )
    b.set_yticks([k + width * (len(configs) - 1) / 2 for k in range(len(names))], names)
    b.invert_yaxis()
    b.set_xlim(0, 1)
    b.set_xlabel("success per criterion (0 to 1)")
    best_score = dict(zip(numbers, scores, strict=True)).get(best, math.nan)
    b.set_title(f"trial {best}: score {best_score:.3f}")
    if configs:
        b.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    return fig
