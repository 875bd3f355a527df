"""The validated model: frozen dataclasses, the only thing later stages see of the YAML file.

Expressions are sympy objects built by :mod:`modelgen.model.expr` over the symbols of
:mod:`modelgen.model.sym`; numbers are Python floats. Source lines are kept in :class:`Source` so
that later stages (equilibrium check, design) can still report ``FILE:LINE: KEY``.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import ClassVar

import sympy as sp

from ..errors import ModelError
from .schema import (
    ADAPT,
    CODEGEN,
    ESTIMATOR,
    GATE,
    ROBUST,
    TRAJECTORY,
    WEIGHTS,
    default_number,
    default_text,
)


@dataclass(frozen=True)
class Source:
    """Where each key of the model file stands: dotted key path -> 1-based line."""

    file: str
    lines: Mapping[str, int] = field(default_factory=dict)
    sha256: str = ""  # of the text that was parsed, for the generated files' provenance

    def line(self, key: str) -> int:
        """Line of ``key``, or of its nearest parent key that has one."""
        k = key
        while k:
            if k in self.lines:
                return self.lines[k]
            k = k.rpartition(".")[0]
        return 1

    def error(self, key: str, message: str, hint: str | None = None) -> ModelError:
        """A :class:`ModelError` located at ``key`` (``hint``: what to try, its second line)."""
        return ModelError(self.file, self.line(key), key, message, hint)

    def warning(self, key: str, message: str) -> str:
        """The line ``warning: FILE:LINE: KEY: message`` located at ``key`` (not an error: the
        command goes on)."""
        return f"warning: {self.file}:{self.line(key)}: {key}: {' '.join(message.split())}"


@dataclass(frozen=True)
class Body:
    """A rigid body (or a point mass when ``inertia`` is None).

    Planar bodies have a scalar ``inertia`` about the COM and an absolute ``angle``;
    spatial bodies have ``rotation`` (body-to-world, applied left to right) and a 3x3
    ``inertia`` about the COM in body axes.
    """

    name: str
    mass: sp.Expr
    com: tuple[sp.Expr, ...]
    inertia: sp.Expr | sp.ImmutableMatrix | None = None
    angle: sp.Expr | None = None
    rotation: tuple[tuple[str, sp.Expr], ...] | None = None


@dataclass(frozen=True)
class Mechanics:
    """Exactly one of the three forms of docs/model-format.md."""

    kind: str  # "bodies" | "energies" | "equations"
    bodies: tuple[Body, ...] = ()
    kinetic: sp.Expr | None = None
    potential: sp.Expr | None = None
    mass_matrix: sp.ImmutableMatrix | None = None
    bias: sp.ImmutableMatrix | None = None


@dataclass(frozen=True)
class Balance:
    """The balance design request."""

    equilibrium: str
    method: str  # lqr | dlqr | place | acker | pid
    Q: tuple[tuple[float, ...], ...] | None = None
    R: tuple[tuple[float, ...], ...] | None = None
    poles: tuple[complex, ...] | None = None
    reference: Mapping[str, sp.Expr] = field(default_factory=dict)
    #: method pid: coordinate -> (kp, ki, kd), in the order of the file
    pid: Mapping[str, tuple[float, float, float]] = field(default_factory=dict)
    #: the plants the gain must stabilise together (``control.balance.robust``), or None
    robust: Robust | None = None


@dataclass(frozen=True)
class Robust:
    """``control.balance.robust``: the set of plants the balance gain must stabilise together.

    ``parameters`` maps model parameters to a relative span ``s`` (0 < s < 1): each at
    ``1 - s``, 1 and ``1 + s`` times its value; ``friction`` maps coordinates to the most extra
    viscous friction on them (N m s/rad or N s/m), from 0; ``delay`` is the longest measurement
    delay (s, a whole number of sample times), from 0 tick by tick. The set is every combination
    of :meth:`parameter_points`, :meth:`friction_points` and the delays of :meth:`delay_ticks`.
    """

    parameters: Mapping[str, float] = field(default_factory=dict)
    friction: Mapping[str, float] = field(default_factory=dict)
    delay: float = default_number(ROBUST, "delay")
    #: up to this many parameters, every combination of -s, 0 and +s; beyond, the vertices
    #: (every combination of -s and +s) and the nominal point
    GRID: ClassVar[int] = 3

    def parameter_points(self) -> list[dict[str, float]]:
        """The relative change of each parameter, one mapping per point, the nominal first."""
        names = list(self.parameters)
        grid = len(names) <= self.GRID
        levels = (0.0, -1.0, 1.0) if grid else (-1.0, 1.0)
        points = [
            {n: c * self.parameters[n] for n, c in zip(names, combo, strict=True)}
            for combo in itertools.product(levels, repeat=len(names))
        ]
        return points if grid else [dict.fromkeys(names, 0.0), *points]

    def friction_points(self) -> list[dict[str, float]]:
        """The extra friction of each named coordinate, one mapping per point: every combination
        of 0 and the most (none first), then every coordinate at half its most (``[{}]`` when
        none is named)."""
        names = list(self.friction)
        points = [
            {n: c * self.friction[n] for n, c in zip(names, combo, strict=True)}
            for combo in itertools.product((0.0, 1.0), repeat=len(names))
        ]
        return points + ([{n: 0.5 * v for n, v in self.friction.items()}] if names else [])

    def delay_ticks(self, dt: float) -> int:
        """The longest delay in sample times of ``dt``."""
        return int(round(self.delay / dt))

    def loops(self, dt: float) -> int:
        """How many closed loops the set has at sample time ``dt``."""
        points = len(self.parameter_points()) * len(self.friction_points())
        return points * (self.delay_ticks(dt) + 1)


@dataclass(frozen=True)
class TrajectoryRequest:
    """``control.swingup`` with ``law: trajectory``: what the planner is asked for
    (:mod:`modelgen.control.trajectory`) and how the generated controller follows it
    (:mod:`modelgen.control.tracking`). None stands for the documented default.

    ``start``/``end`` name equilibria (``from``/``to`` in the file); ``horizon`` (s) is the
    longest swing-up; ``knots`` the collocation intervals (also the table's resolution: the C
    tables hold 2 knots + 1 points at most), both None when the file leaves them to the planner,
    which then refines them itself; ``bounds`` box state limits by state name (empty: the
    planner's defaults);
    ``input_weight``/``time_weight`` the planner's cost ``input_weight * integral (u/limit)^2 dt
    + time_weight * T``; ``Q``/``R`` the TVLQR weights (default the balance design's);
    ``handover`` the balance cost-to-go below which balance takes over; ``deviation`` the largest
    tracking error per coordinate before the swing-up is abandoned; ``settle`` (s) how long the
    controller holds the trajectory's end for a catch; ``rest`` the band around ``start`` (per
    state) inside which the arm counts as at rest and a swing-up starts.
    """

    start: str = default_text(TRAJECTORY, "from")
    end: str | None = None
    horizon: float | None = None
    knots: int | None = None
    bounds: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    input_weight: float = default_number(WEIGHTS, "input")
    time_weight: float = default_number(WEIGHTS, "time")
    Q: tuple[tuple[float, ...], ...] | None = None
    R: tuple[tuple[float, ...], ...] | None = None
    handover: float | None = None
    deviation: Mapping[str, float] = field(default_factory=dict)
    settle: float = default_number(TRAJECTORY, "settle")
    rest: Mapping[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class Swingup:
    """A swing-up law. ``law`` selects it; the other fields are the law's options
    (``trajectory`` only for ``law: trajectory``)."""

    law: str
    coordinate: str | None = None
    target: sp.Expr | None = None
    kp: float | None = None
    kd: float | None = None
    expression: Mapping[str, sp.Expr] = field(default_factory=dict)
    gains: Mapping[str, float] = field(default_factory=dict)
    options: Mapping[str, float] = field(default_factory=dict)
    trajectory: TrajectoryRequest | None = None


@dataclass(frozen=True)
class Switch:
    """Mode conditions, tested in the order balance, coast, else swing-up."""

    balance_when: sp.Basic | None = None
    coast_when: sp.Basic | None = None


@dataclass(frozen=True)
class Estimator:
    """The state estimator's noise levels (``control.estimator``); what is not given is None
    and gets the documented default (:mod:`modelgen.control.estimator`).

    ``process_noise`` and ``initial_std`` map state names, ``measurement_noise`` output
    indices, to standard deviations; ``substeps`` is the number of RK4 steps per tick;
    ``input_noise`` maps input names to the standard deviation of the actuator's noise (white,
    held over each tick, in the input's units); ``latency`` (s, a whole number of sample
    times) is the loop latency the firmware compensates: the estimate is predicted that far
    ahead with the commands still in flight before the controller acts on it; ``adapt``, when
    given, tunes each output's measurement noise online (:class:`Adapt`); ``encoder_counts``
    (per revolution) and ``pulley_radius`` (m, the belt pulley of a linear coordinate) describe
    the encoders the coordinates are read by: the default measurement noise is their
    quantisation, and the firmware simulator and the robustness sweep read them so; ``gate``,
    the innovation test of each measurement (:class:`Gate`; None: every finite one is used).
    """

    process_noise: Mapping[str, float] = field(default_factory=dict)
    measurement_noise: Mapping[int, float] = field(default_factory=dict)
    initial_std: Mapping[str, float] = field(default_factory=dict)
    substeps: int | None = None
    input_noise: Mapping[str, float] = field(default_factory=dict)
    latency: float = default_number(ESTIMATOR, "latency")
    adapt: Adapt | None = None
    encoder_counts: int | None = None
    pulley_radius: float | None = None
    gate: Gate | None = field(default_factory=lambda: Gate())


@dataclass(frozen=True)
class Gate:
    """``control.estimator.gate``: each measurement tested on its innovation before the
    update (:mod:`modelgen.control.estimator`). ``probability``: the chi-square probability
    whose quantile, for the number of outputs, times ``scale^2`` is the largest normalised
    innovation squared an update accepts: the chance that a sample passes, were the
    innovations' spread ``scale`` times the filter's own (its noise levels are those of the
    sensors, and the plant is never quite its model); ``reset_after``: after this many
    rejections in a row the filter restarts from the measurement (None: the default of
    :func:`~modelgen.control.estimator.estimator_design`)."""

    probability: float = default_number(GATE, "probability")
    scale: float = default_number(GATE, "scale")
    reset_after: int | None = None


@dataclass(frozen=True)
class Adapt:
    """``control.estimator.adapt``: each output's measurement-noise variance tuned by the
    whiteness of its innovations (:mod:`modelgen.control.estimator`). ``window`` (s): the averaging
    time of the innovations' square and lag-1 product; ``rate`` (1/s): how fast the log of the
    variance moves per unit of lag-1 correlation; ``max_ratio``: the largest standard
    deviation, as a multiple of the output's ``measurement_noise`` (the least is that)."""

    window: float = default_number(ADAPT, "window")
    rate: float = default_number(ADAPT, "rate")
    max_ratio: float = default_number(ADAPT, "max_ratio")


@dataclass(frozen=True)
class Control:
    sample_time: float | None = None
    limits: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    balance: Balance | None = None
    swingup: Swingup | None = None
    switch: Switch | None = None
    estimator: Estimator | None = None
    #: coordinates declared free (no restoring target: judged by speed only, a swing-up may end
    #: anywhere in them); modelgen.control.laws.free_coordinates adds those found from the model
    free: tuple[str, ...] = ()


@dataclass(frozen=True)
class SweepRanges:
    """The top-level ``robustness`` section: the top of the robustness sweep's criteria
    (:mod:`modelgen.sim.criteria`). What is not given (empty, None) is scaled to the model by the
    rule of :func:`modelgen.sim.criteria.sweep_ranges`.

    ``friction`` maps coordinates to the most extra viscous friction on them (N m s/rad or
    N s/m); ``velocity_noise`` coordinates to the most measurement noise std on their velocity
    (rad/s or m/s); ``lag`` is the longest first-order actuator lag's time constant (s);
    ``delay`` the longest measurement delay (s).
    """

    friction: Mapping[str, float] = field(default_factory=dict)
    velocity_noise: Mapping[str, float] = field(default_factory=dict)
    lag: float | None = None
    delay: float | None = None


@dataclass(frozen=True)
class TuneParam:
    """One number of the model file that ``modelgen tune`` may change, and its range."""

    key: str  # dotted key of the number in the file, e.g. ``control.balance.Q.1``
    low: float
    high: float
    log: bool  # searched on a log scale
    value: float  # the value the file holds


@dataclass(frozen=True)
class CodegenOptions:
    """The top-level ``codegen`` section: ``parameters`` is ``literal`` (every number printed
    into the C) or ``runtime`` (the physical parameters, gains, limits, law constants and noise
    matrices in a ``<name>_params`` struct the functions read; docs/c-api.md)."""

    parameters: str = default_text(CODEGEN, "parameters")


@dataclass(frozen=True)
class ModelSpec:
    """A model file, validated. Names are strings; expressions are sympy over ``sym.symbol``."""

    name: str
    description: str
    coordinates: tuple[str, ...]
    inputs: tuple[str, ...]
    parameters: Mapping[str, float]
    gravity: tuple[sp.Expr, ...]  # () when omitted (energies and equations forms)
    mechanics: Mechanics
    forces: Mapping[str, sp.Expr]
    extra_states: Mapping[str, sp.Expr]
    state_order: tuple[str, ...]
    outputs: tuple[sp.Expr, ...]
    output_labels: tuple[str, ...]
    equilibria: Mapping[str, Mapping[str, float]]
    control: Control
    source: Source
    tune: tuple[TuneParam, ...] = ()  # the ``tune`` section (empty when absent)
    #: ``travel``: coordinate -> (lo, hi), the range the mechanism allows (a cart's rail)
    travel: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    #: ``robustness``: the sweep's ranges the file gives (the rest scaled to the model)
    robustness: SweepRanges = field(default_factory=SweepRanges)
    #: ``draw.points``: point name -> its position (2 or 3 expressions of the coordinates and
    #: parameters), drawn in order, each joined to the one before; empty: none declared
    draw: Mapping[str, tuple[sp.Expr, ...]] = field(default_factory=dict)
    #: ``codegen``: how the C is generated
    codegen: CodegenOptions = field(default_factory=CodegenOptions)

    @property
    def velocities(self) -> tuple[str, ...]:
        return tuple(q + "_dot" for q in self.coordinates)

    @property
    def spatial(self) -> bool:
        """Whether the bodies are spatial (3 gravity entries); False without gravity."""
        return len(self.gravity) == 3
