"""The keys of the model file, declared once: per section, each key's type, range, default and
meaning.

The model reader (:mod:`modelgen.model.reader` and the section readers) takes from here which
keys a section allows, which it requires, the kind, range and default of every plain number,
integer, choice and text; the validated model's dataclasses (:mod:`modelgen.model.spec`) take
their defaults from here; the key tables of docs/model-format.md are rendered from here between
the markers ``<!-- keys: SECTION -->`` and ``<!-- end keys -->`` (tests/test_schema.py holds
them equal). Update the docs with::

    python -m modelgen.model.schema --docs docs/model-format.md

Adding a plain key (a number, integer, choice or text) is one :class:`Key` row in its section
and a field of the same name in the section's dataclass, which the section's reader fills with
:meth:`~modelgen.model.reader.Reader.plain` (or :meth:`~modelgen.model.reader.Reader.get`). A
new section is a :class:`Section`, a row for it in its parent (``sub=`` the section), an entry
in :data:`SECTIONS` and a marker in the docs where its table goes; its reader starts with
:meth:`~modelgen.model.reader.Reader.section` (unknown and missing keys). Structured values
(expressions, bodies, matrices, per-state mappings) keep their dedicated readers; their rows
here hold the key, its meaning and what the tables say of it (and a ``range`` their numbers
are checked against).
"""

from __future__ import annotations

import argparse
import re
import sys
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from .bounds import MAX_HORIZON, MAX_KNOTS, MIN_KNOTS, PARAMETER_MODES

#: the most coordinates: the derivation's cost grows steeply with them (a planar chain with
#: absolute angles derives in 12 s at 6 links on a 2-core machine, one with relative angles takes
#: 13 s at 3 and 90 s at 4 links), and the check comes before any of it
MAX_COORDINATES = 6
#: control.sample_time, s: a microsecond to a minute
MIN_SAMPLE_TIME, MAX_SAMPLE_TIME = 1e-6, 60.0
#: control.estimator.latency and control.balance.robust.delay, at most (ticks): the prediction
#: runs this many RK4 steps, and each tick of delay is an extra state of every robust loop
MAX_LATENCY_TICKS = MAX_ROBUST_DELAY_TICKS = 64
#: control.estimator's standard deviations, at most: their variances must print as float
MAX_STD = 1e6
#: control.estimator.adapt.max_ratio, at most: the tuned variance stays printable as float
#: (MAX_STD times it, squared, is 1e30)
MAX_ADAPT_RATIO = 1e9
#: control.estimator.encoder_counts, at most (per revolution): 32-bit position counters
MAX_ENCODER_COUNTS = 2**31
#: control.estimator.gate.probability, from and to: below, the gate would reject a good filter's
#: samples often; above, the chi-square quantile is no longer distinct from 1 in double
MIN_GATE_PROBABILITY, MAX_GATE_PROBABILITY = 0.9, 1.0 - 1e-12
#: control.estimator.gate.reset_after, at most (rejections in a row)
MAX_GATE_RESET_AFTER = 10000
#: control.estimator.gate.scale, at most: the threshold stays printable as float
MAX_GATE_SCALE = 1e6
#: control.balance.robust.parameters, at most this many (each point of the set is linearised)
MAX_ROBUST_PARAMETERS = 4
#: control.balance.robust: at most this many closed loops (parameter points x friction points x
#: delays), which bounds the design's time
MAX_ROBUST_LOOPS = 1024
#: the most parameters one search may tune
MAX_TUNED = 64

#: the columns a key table may show, in this order
COLUMNS = ("key", "type", "required", "default", "meaning")
#: a bound of a :class:`Range`: a number, or the name of a value the reader knows (the sample
#: time, say) and passes in its context
Bound = float | str | None


@dataclass(frozen=True)
class Range:
    """The values a number may take: from ``low`` to ``high`` (either None: unbounded), each
    end excluded when ``above``/``below`` is set. A bound given as a name (``"sample_time"``)
    is looked up in the reader's context."""

    low: Bound = None
    high: Bound = None
    above: bool = False
    below: bool = False

    def holds(self, v: float, context: Mapping[str, float] | None = None) -> bool:
        """Whether ``v`` lies in the range."""
        lo, hi = (_value(b, context) for b in (self.low, self.high))
        if lo is not None and not (v > lo if self.above else v >= lo):
            return False
        return hi is None or (v < hi if self.below else v <= hi)

    def words(self, shown: Shown, context: Mapping[str, float] | None = None) -> str:
        """The range in words, its bounds written by ``shown`` (``from 0 to 60``,
        ``above 0 and at most 60``, ``positive``, ...), the docs' and the messages' alike; a
        message's unit follows the last bound."""
        lo = None if self.low is None else shown.bound(self.low, context)
        hi = None if self.high is None else shown.bound(self.high, context)
        last = self.high if self.high is not None else self.low
        unit = f" {shown.unit}" if shown.unit and not isinstance(last, str) else ""
        top = None if hi is None else f"{'below' if self.below else 'at most'} {hi}"
        if lo is None:
            return f"{top}{unit}" if top else "any"
        if top is None:
            if self.low == 0:
                return shown.positive if self.above else shown.not_negative
            return f"{'above' if self.above else 'at least'} {lo}{unit}"
        if not self.above and not self.below:
            return f"{shown.from_}{lo} to {hi}{unit}"
        joint = " and " if self.below else shown.joint
        return f"{'above' if self.above else 'at least'} {lo}{joint}{top}{unit}"


@dataclass(frozen=True)
class Shown:
    """How a :class:`Range` is written: in the docs' tables or in an error message."""

    number: str  # "docs" or "message"
    positive: str
    not_negative: str
    from_: str
    joint: str
    unit: str = ""

    def bound(self, b: float | str, context: Mapping[str, float] | None) -> str:
        """One bound: a number, or a named one (with its value and unit in a message)."""
        if isinstance(b, str):
            v = _value(b, context)
            unit = f" {self.unit}" if self.unit else ""
            return b if v is None or self.number == "docs" else f"{b} ({v:g}{unit})"
        return shown_in_docs(b) if self.number == "docs" else shown_in_message(b)


DOCS = Shown("docs", "above 0", ">= 0", "", ", ")
MESSAGE = Shown("message", "positive", "not negative", "from ", " and ")


def _value(b: Bound, context: Mapping[str, float] | None) -> float | None:
    if isinstance(b, str):
        return None if context is None else context.get(b)
    return b


def shown_in_message(x: float) -> str:
    """``x`` as an error message writes it: ``%g`` where that is exact, else all its digits."""
    s = f"{x:g}"
    return s if float(s) == x else repr(x)


def shown_in_docs(x: float) -> str:
    """``x`` as the docs write it: ``60``, ``0.01``, ``1e-6``, ``1e6``, an integer as it is
    (``10000``) or, a large power of two, ``2^31``."""
    if isinstance(x, int):
        return f"2^{x.bit_length() - 1}" if x >= 2**16 and x & (x - 1) == 0 else str(x)
    if x.is_integer() and abs(x) < 1e4:
        return str(int(x))
    r = repr(x)
    if "e" not in r and not 1e-3 <= abs(x) < 1e4:
        r = f"{x:e}"
    if "e" not in r:
        return r
    mantissa, exp = r.split("e")
    if "." in mantissa:
        mantissa = mantissa.rstrip("0").rstrip(".")
    return f"{mantissa}e{int(exp)}"


@dataclass(frozen=True)
class Key:
    """One key of a section (a table row; ``name`` may list several keys, ``"kp, kd"``).

    ``type``, ``needed`` (the required column when the requirement is conditional or checked
    later), ``default`` and ``meaning`` are the docs' text. ``required``: the reader refuses
    the section without the key. ``kind`` is what the reader checks of a value itself:
    ``"number"`` (within ``range``), ``"integer"`` (within ``range``), ``"choice"`` (one of
    ``choices``) or ``"text"``; empty: the section's reader reads it (``range``, when given,
    still bounds its numbers). ``unit`` follows the type in the table and the range in a
    message. ``sub``: the section of the mapping under the key, its rows shown in this table
    (``name.key``) when ``inline``. ``value``: the default the reader and the validated
    model's dataclass take (:func:`default_number`, :func:`default_text`), shown as the
    default when ``default`` gives none.
    """

    name: str
    type: str
    meaning: str
    required: bool = False
    needed: str = ""
    default: str = ""
    kind: str = ""
    unit: str = ""
    range: Range | None = None
    choices: tuple[str, ...] = ()
    sub: Section | None = None
    inline: bool = False
    value: float | str | None = None

    @property
    def names(self) -> tuple[str, ...]:
        """The keys of the row."""
        return tuple(n.strip() for n in self.name.split(","))

    def range_problem(self, v: float, context: Mapping[str, float] | None = None) -> str | None:
        """What is wrong with the number ``v`` of this key, or None when it is in range."""
        if self.range is None or self.range.holds(v, context):
            return None
        words = self.range_words(context)
        if self.kind == "integer":
            return f"expected an integer {words}"
        rule = "must not be negative" if words == MESSAGE.not_negative else f"must be {words}"
        return f"{rule}, got {shown_in_message(v)}"

    def range_words(self, context: Mapping[str, float] | None = None) -> str:
        """The range in a message's words (``from 4 to 200``), empty without one."""
        if self.range is None:
            return ""
        return self.range.words(_with_unit(MESSAGE, self.unit), context)

    def choice_problem(self, v: object) -> str | None:
        """What is wrong with the choice ``v`` of this key, or None when it is one."""
        if isinstance(v, str) and v in self.choices:
            return None
        return f"{v!r} is not one of {', '.join(self.choices)}"

    def default_text(self) -> str:
        """The default column: ``default``, else ``value`` as the docs write it."""
        if self.default or self.value is None:
            return self.default
        if isinstance(self.value, str):
            return f"`{self.value}`" if self.value else '`""`'
        return shown_in_docs(self.value)

    def type_text(self) -> str:
        """The type column: the type, the unit, the range."""
        shown = [f"`{c}`" for c in self.choices]
        listed = ", ".join(shown[:-1]) + f" or {shown[-1]}" if len(shown) > 1 else "".join(shown)
        parts = [self.type or listed]
        if self.unit:
            parts.append(self.unit)
        if self.range is not None:
            parts.append(self.range.words(DOCS))
        return ", ".join(p for p in parts if p)


def _with_unit(shown: Shown, unit: str) -> Shown:
    return Shown(shown.number, shown.positive, shown.not_negative, shown.from_, shown.joint, unit)


@dataclass(frozen=True)
class Section:
    """A mapping of the model file: its keys, in the docs' order.

    ``id`` names it (for :func:`section` and the docs' markers); ``path`` is its dotted key in
    the file (``NAME`` where the file names it: ``bodies.NAME``); ``open``: its keys are the
    file's own names (``parameters``, ``tune``), not these; ``columns``: the columns of its
    table, ``headers`` a heading other than the column's name.
    """

    id: str
    path: str
    keys: tuple[Key, ...]
    columns: tuple[str, ...] = COLUMNS
    headers: Mapping[str, str] = field(default_factory=dict)
    open: bool = False

    def names(self) -> tuple[str, ...]:
        """Every key the section allows."""
        return tuple(n for k in self.keys for n in k.names)

    def key(self, name: str) -> Key:
        """The row of key ``name``."""
        for k in self.keys:
            if name in k.names:
                return k
        raise KeyError(f"{self.id} has no key {name!r}")

    def rows(self, prefix: str = "") -> Iterator[tuple[str, Key]]:
        """(shown name, key) of every row of the table, inline subsections after their key."""
        for k in self.keys:
            yield ", ".join(f"`{prefix}{n}`" for n in k.names), k
            if k.sub is not None and k.inline:
                yield from k.sub.rows(f"{prefix}{k.name}.")


KEYS_ONLY = ("key", "type", "meaning")
NO_DEFAULT = ("key", "type", "required", "meaning")
NO_REQUIRED = ("key", "type", "default", "meaning")


# -- the sections ----------------------------------------------------------------------------
ROBUSTNESS = Section(
    "robustness",
    "robustness",
    (
        Key(
            "friction",
            "mapping coordinate: number",
            "the most extra viscous friction on the coordinate (N m s/rad or N s/m)",
            range=Range(0.0),
        ),
        Key(
            "velocity_noise",
            "number, or mapping coordinate: number",
            "the most Gaussian measurement noise (std) on the coordinate's velocity (rad/s or "
            "m/s); one number for every coordinate",
            range=Range(0.0),
        ),
        Key(
            "lag",
            "number",
            "the longest first-order actuator lag's time constant (s)",
            range=Range(0.0),
        ),
        Key(
            "delay",
            "number",
            "the longest transport delay of the measurement (s)",
            range=Range(0.0),
        ),
    ),
    KEYS_ONLY,
)

DRAW = Section(
    "draw",
    "draw",
    (
        Key(
            "points",
            "mapping name: list of 2 or 3 expressions, not empty",
            "each point's position in the world frame (m), of the coordinates and parameters "
            "only, drawn in the file's order, each joined to the one before",
            required=True,
        ),
    ),
    NO_DEFAULT,
)

CODEGEN = Section(
    "codegen",
    "codegen",
    (
        Key(
            "parameters",
            "",
            "`literal`: every number (parameters, gains, limits, law constants, noise "
            "variances) printed into the C. `runtime`: those numbers in a `<name>_params` struct "
            "that the model, controller and estimator read, its designed values in "
            "`<name>_params_default`, so that a firmware can load calibrated numbers without "
            "regenerating ([c-api.md](c-api.md#run-time-parameters))",
            kind="choice",
            choices=PARAMETER_MODES,
            value="literal",
        ),
    ),
    NO_REQUIRED,
)

BODY = Section(
    "bodies.NAME",
    "bodies.NAME",
    (
        Key("mass", "expression", "mass (kg), positive", required=True),
        Key(
            "com",
            "list of 2 (planar) or 3 (spatial) expressions",
            "the centre of mass in the world frame (m) as a function of q",
            required=True,
        ),
        Key(
            "inertia",
            "planar: expression; spatial: 3 expressions (principal moments in body axes) or a "
            "symmetric 3 x 3 list of lists",
            "inertia about the centre of mass (kg m^2). Planar: positive. Spatial: positive "
            "semidefinite and not zero; a principal moment may be 0 (a slender rod about its "
            "own axis), none negative",
            needed="no (a point mass omits it)",
        ),
        Key(
            "angle",
            "expression (planar only)",
            "the body's absolute orientation; its angular velocity is `d(angle)/dt`",
            needed="with `inertia`",
        ),
        Key(
            "rotation",
            "list of `[axis, angle]` pairs, axis `x`, `y` or `z` (spatial only)",
            "body-to-world rotation, the product left to right: `[[z, theta1], [x, theta2]]` "
            "is `R = Rz(theta1) Rx(theta2)`",
            needed="with `inertia`",
        ),
    ),
    NO_DEFAULT,
)

ENERGIES = Section(
    "energies",
    "",
    (
        Key(
            "kinetic",
            "expression T(q, q_dot)",
            "kinetic energy (J); quadratic in the velocities (terms linear in them are "
            "allowed); no time",
            needed="yes",
        ),
        Key(
            "potential",
            "expression V(q)",
            "potential energy (J) of the coordinates and parameters only",
            needed="no, default 0",
        ),
    ),
    NO_DEFAULT,
)

EQUATIONS = Section(
    "equations",
    "",
    (
        Key(
            "mass_matrix",
            "NQ x NQ list of lists of expressions",
            "M(q), symmetric positive definite",
            needed="yes",
        ),
        Key(
            "bias",
            "list of NQ expressions",
            "everything of the equations but `M q_ddot` and the `forces`: Coriolis, "
            "centrifugal, gravity, friction",
            needed="yes",
        ),
    ),
    NO_DEFAULT,
)

PID = Section(
    "control.balance.pid.COORDINATE",
    "control.balance.pid.COORDINATE",
    (
        Key("kp", "number", "the proportional gain", required=True, kind="number"),
        Key("ki", "number", "the integral gain", required=True, kind="number"),
        Key(
            "kd",
            "number",
            "the derivative gain, on the measured velocity error",
            required=True,
            kind="number",
        ),
    ),
    NO_DEFAULT,
)

ROBUST = Section(
    "control.balance.robust",
    "control.balance.robust",
    (
        Key(
            "parameters",
            "mapping parameter: number",
            "relative span `s` per parameter: each at `1 - s`, 1 and `1 + s` times its value. "
            f"At most {MAX_ROBUST_PARAMETERS} parameters",
            default="none",
            range=Range(0.0, 1.0, above=True, below=True),
        ),
        Key(
            "friction",
            "mapping coordinate: number",
            "the most extra viscous friction on each coordinate (N m s/rad, or N s/m on a "
            "position), against its velocity",
            default="none",
            range=Range(0.0, above=True),
        ),
        Key(
            "delay",
            "number",
            "the longest measurement delay: 0 or a whole number of sample times, at most "
            f"{MAX_ROBUST_DELAY_TICKS}",
            value=0.0,
            unit="s",
        ),
    ),
    NO_REQUIRED,
)

BALANCE = Section(
    "control.balance",
    "control.balance",
    (
        Key(
            "equilibrium",
            "equilibrium name",
            "the operating point x_eq, u_eq of the balance law",
            needed="yes",
        ),
        Key(
            "method",
            "",
            "`lqr`: continuous LQR; `dlqr`: LQR of the ZOH model at `sample_time`; `place`, "
            "`acker`: pole placement (discrete poles when `sample_time` is set, else "
            "continuous); `pid`: summed PIDs (below). `dlqr` and `pid` need `sample_time`; "
            "`acker` needs one input",
            value="lqr",
            kind="choice",
            choices=("lqr", "dlqr", "place", "acker", "pid"),
        ),
        Key(
            "Q",
            "number (one state), list of NX (diagonal) or NX x NX list of lists",
            "state weight, in state order; symmetric positive semidefinite",
            needed="for `lqr`, `dlqr`",
        ),
        Key(
            "R",
            "number (one input), list of NU (diagonal) or NU x NU",
            "input weight; symmetric positive definite",
            needed="with `Q`",
        ),
        Key(
            "poles",
            "list of NX numbers or `[re, im]` pairs",
            "the closed-loop poles; complex ones with their conjugates",
            needed="for `place`, `acker`",
        ),
        Key(
            "reference",
            "mapping state or input: expression",
            "tracking: a state reference x_ref(t) and, for an input, a feedforward u_ref(t) "
            "that replaces u_eq",
            default="x_eq, u_eq",
        ),
        Key(
            "pid",
            "mapping coordinate: `{kp, ki, kd}`",
            "one PID per coordinate (below)",
            needed="for `pid` only",
            sub=PID,
        ),
        Key(
            "robust",
            "mapping",
            "the set of plants the gain must stabilise together; the method's gain is replaced "
            "by the min-max one (below)",
            default="none",
            sub=ROBUST,
        ),
    ),
)

SWINGUP = Section(
    "control.swingup",
    "control.swingup",
    (
        Key(
            "law",
            "",
            "the swing-up law; each law takes only its own keys (below)",
            required=True,
            kind="choice",
            choices=("collocated_pfl_pd", "expression", "trajectory"),
        ),
    ),
    NO_DEFAULT,
)

COLLOCATED_PFL_PD = Section(
    "control.swingup.collocated_pfl_pd",
    "control.swingup",
    (
        Key(
            "coordinate",
            "coordinate name",
            "q_a, the coordinate the one input acts on alone",
            required=True,
        ),
        Key("target", "expression", "the PD's set point for q_a", required=True),
        Key("kp, kd", "numbers", "the PD gains", required=True, kind="number"),
    ),
    NO_DEFAULT,
)

EXPRESSION = Section(
    "control.swingup.expression",
    "control.swingup",
    (
        Key(
            "expression",
            "mapping input: expression",
            "the raw input in swing-up mode, before saturation",
            required=True,
            default="an input not named gets 0",
        ),
        Key(
            "gains",
            "mapping name: number",
            "constants usable, like parameters, in the swing-up expressions and the switch "
            "conditions; each name is declared",
            default="none",
        ),
        Key(
            "kick",
            "number",
            "in swing-up mode, every input whose law output is exactly 0 gets `kick` instead "
            "(an energy law at rest at the bottom gives `sign(0) = 0`): a pendulum at rest "
            "starts moving by itself",
            default="none",
            kind="number",
        ),
    ),
)

WEIGHTS = Section(
    "control.swingup.weights",
    "control.swingup.weights",
    (
        Key(
            "input",
            "number",
            "the weight `input` of the planner's cost",
            value=1.0,
            kind="number",
            range=Range(0.0, 1e6),
        ),
        Key(
            "time",
            "number",
            "the weight `time` of the planner's cost",
            value=0.01,
            kind="number",
            range=Range(0.0, 1e6),
        ),
    ),
)

TRAJECTORY = Section(
    "control.swingup.trajectory",
    "control.swingup",
    (
        Key("from", "equilibrium name", "where the swing-up starts, at rest", value="down"),
        Key(
            "to",
            "equilibrium name",
            "where it ends, at rest; not `from`",
            default="the balance equilibrium",
        ),
        Key(
            "horizon",
            "number",
            "the longest swing-up; the final time is free in [0.1, 1] of it",
            default="refined by the planner: 4, then 6, then 10",
            kind="number",
            unit="s",
            range=Range(0.0, MAX_HORIZON, above=True),
        ),
        Key(
            "knots",
            "integer",
            "collocation intervals; the C tables hold at most 2 `knots` + 1 points",
            default="refined by the planner: 40, then 100, then 150",
            kind="integer",
            range=Range(MIN_KNOTS, MAX_KNOTS),
        ),
        Key(
            "bounds",
            "mapping state: `[lo, hi]`",
            "box bounds on states along the plan: a cart's rail, or the joint speeds, for a "
            "gentler plan that friction and model error perturb less "
            "([trajopt.md](trajopt.md#bounding-the-speeds)); a state named here is bounded so "
            "and not by its travel",
            default="a coordinate's declared `travel` (within 0.9 of it), and at the planner's "
            "last resolution speed bounds from the model",
        ),
        Key(
            "weights",
            "mapping `input`, `time` (not both 0)",
            "the planner's cost `input * integral sum_j (u_j / limit_j)^2 dt + time * T`",
            default="`{input: 1, time: 0.01}`",
            sub=WEIGHTS,
            inline=True,
        ),
        Key(
            "Q, R",
            "as `control.balance.Q`/`R`",
            "the TVLQR's weights, read as the balance method reads its own (per step for "
            "`dlqr`, per second otherwise)",
            default="the balance design's",
        ),
        Key(
            "handover",
            "number",
            "balance takes over while the cost-to-go `cost` is below it",
            default="where the balance gain saturates (below)",
            kind="number",
            range=Range(0.0, above=True),
        ),
        Key(
            "deviation",
            "mapping coordinate: number",
            "the largest tracking error of a coordinate before the swing-up is abandoned",
            default="1 rad for angles, 0.25 m for positions",
            range=Range(0.0, above=True),
        ),
        Key(
            "settle",
            "number",
            "how long the trajectory's end is held for a catch",
            value=1.0,
            kind="number",
            unit="s",
            range=Range(0.0, MAX_HORIZON),
        ),
        Key(
            "rest",
            "mapping state: number",
            "the band around `from` in which the arm is at rest and a swing-up starts",
            default="0.1 rad, 0.05 m, 0.3 rad/s or m/s",
            range=Range(0.0, above=True),
        ),
    ),
    NO_REQUIRED,
)

#: the swing-up laws and the section of each one's keys
SWINGUP_LAWS = {
    "collocated_pfl_pd": COLLOCATED_PFL_PD,
    "expression": EXPRESSION,
    "trajectory": TRAJECTORY,
}

SWITCH = Section(
    "control.switch",
    "control.switch",
    (
        Key("balance_when", "condition", "balance mode while true", needed="no"),
        Key(
            "coast_when",
            "condition",
            "coast mode (u = 0, saturated) while true; tested after `balance_when`, and only "
            "when `balance_when` is given; refused with `law: trajectory`",
            needed="no",
        ),
    ),
    NO_DEFAULT,
)

ADAPT = Section(
    "control.estimator.adapt",
    "control.estimator.adapt",
    (
        Key(
            "window",
            "number",
            "averaging time of the innovations' square and lag-1 product",
            value=0.5,
            kind="number",
            unit="s",
            range=Range("sample_time", 3600.0),
        ),
        Key(
            "rate",
            "number",
            "how fast the log of the variance moves per unit of lag-1 correlation",
            value=15.0,
            kind="number",
            unit="1/s",
            range=Range(0.0, "1/sample_time", above=True),
        ),
        Key(
            "max_ratio",
            "number",
            "the largest std as a multiple of `measurement_noise` (the least is "
            "`measurement_noise` itself)",
            value=1e4,
            kind="number",
            range=Range(1.0, MAX_ADAPT_RATIO),
        ),
    ),
)

GATE = Section(
    "control.estimator.gate",
    "control.estimator.gate",
    (
        Key(
            "probability",
            "number",
            "the chi-square probability whose quantile, for the number of outputs, sets the "
            "threshold",
            value=0.999999999,
            kind="number",
            range=Range(MIN_GATE_PROBABILITY, MAX_GATE_PROBABILITY),
        ),
        Key(
            "scale",
            "number",
            "the spread of the innovations the gate allows, as a multiple of the filter's own: "
            "the threshold is `scale^2` times the quantile",
            value=100.0,
            kind="number",
            range=Range(1.0, MAX_GATE_SCALE),
        ),
        Key(
            "reset_after",
            "integer",
            "after this many rejections in a row the filter restarts from the measurement",
            default="the samples of 20 ms, at least 5 (`ceil(0.02 / sample_time)`)",
            kind="integer",
            range=Range(1, MAX_GATE_RESET_AFTER),
        ),
    ),
)

#: the range of every standard deviation under control.estimator
STD = Range(0.0, MAX_STD, above=True)

ESTIMATOR = Section(
    "control.estimator",
    "control.estimator",
    (
        Key(
            "process_noise",
            "mapping state: std, or list of NX",
            "std of white noise on each state's rate, state units per sqrt(s)",
            default="1e-3 on coordinates, 2e-3 on velocities, 0.5 on extra states",
            range=STD,
        ),
        Key(
            "measurement_noise",
            "list of NY stds, or one number for all",
            "std of each output's measurement noise, in the output's units",
            default="each output's encoder quantisation, `step/sqrt(12)`: `2 pi/encoder_counts` "
            "rad on an output that is not a position coordinate (2.2e-4 rad at 8192 counts), "
            "`2 pi pulley_radius/encoder_counts` m on a position coordinate (2.2e-6 m)",
            range=STD,
        ),
        Key(
            "initial_std",
            "mapping state: std, or list of NX",
            "std of the initial covariance P0",
            default="0.1 on coordinates, 1 on the rest",
            range=STD,
        ),
        Key(
            "substeps",
            "integer",
            "RK4 steps per sample time of the prediction",
            default="the least for which the fastest eigenvalue magnitude of A times "
            "`dt/substeps` is at most 2.5, over every equilibrium's linearisation; at least 1",
            kind="integer",
            range=Range(1, 100),
        ),
        Key(
            "input_noise",
            "mapping input: std",
            "std of the actuator's noise, white and held over each tick, in the input's units; "
            "it enters the process noise through `Bd`, the ZOH input matrix at the balance "
            "equilibrium. Its variance per tick through `Bd` must stay within 1e30",
            default="none",
            range=STD,
        ),
        Key(
            "latency",
            "number",
            "the loop latency the firmware compensates: 0 or a whole number of sample times, "
            f"at most {MAX_LATENCY_TICKS}. The generated C takes the number of ticks as an "
            "argument; this key tells `modelgen firmware` and the robustness sweep what to pass",
            value=0.0,
            unit="s",
        ),
        Key(
            "adapt",
            "`true`, `false` or mapping",
            "tune each output's measurement-noise variance online by the whiteness of its "
            "innovations",
            default="off (`true`: window 0.5, rate 15, max_ratio 1e4)",
            sub=ADAPT,
            inline=True,
        ),
        Key(
            "encoder_counts",
            "integer",
            "counts per revolution of every coordinate's encoder: behind the default "
            "measurement noise, and read by the firmware simulator and the robustness sweep's "
            "estimator configuration",
            default="8192",
            kind="integer",
            range=Range(4, MAX_ENCODER_COUNTS),
        ),
        Key(
            "pulley_radius",
            "number",
            "the belt pulley through which a position coordinate's encoder turns",
            default="0.01",
            kind="number",
            unit="m",
            range=Range(1e-4, 10.0),
        ),
        Key(
            "gate",
            "`true`, `false`, a probability, or mapping",
            "the innovation test of each sample "
            "([estimator.md](estimator.md#the-innovation-gate)): a sample whose `nu' S^-1 nu` "
            "exceeds `scale^2 chi2.ppf(probability, NY)` is not used; `false`: only non-finite "
            "samples are rejected",
            default="on (`true`: the defaults below; a number: the probability)",
            sub=GATE,
            inline=True,
        ),
    ),
    NO_REQUIRED,
    headers={"meaning": "meaning, units"},
)

CONTROL = Section(
    "control",
    "control",
    (
        Key(
            "sample_time",
            "number",
            "the controller period and the ZOH discretisation step",
            default="none (continuous design, no estimator, no discrete analysis)",
            kind="number",
            unit="s",
            range=Range(MIN_SAMPLE_TIME, MAX_SAMPLE_TIME),
        ),
        Key(
            "limits",
            "mapping input: number or `[lo, hi]`",
            "saturation per input, in the input's units. A number `L` means `[-L, L]` and must "
            "be positive; `lo < hi`",
            default="unlimited",
        ),
        Key("balance", "mapping", "see [balance](#balance)", default="none", sub=BALANCE),
        Key("swingup", "mapping", "see [swing-up](#swing-up)", default="none", sub=SWINGUP),
        Key("switch", "mapping", "see [switch](#switch)", default="none", sub=SWITCH),
        Key(
            "estimator",
            "mapping (or empty)",
            "see [estimator](#estimator)",
            default="the defaults below",
            sub=ESTIMATOR,
        ),
        Key(
            "free",
            "list of coordinates, each once",
            "coordinates with no restoring target, judged by speed alone (see [angles and "
            "positions](#angles-and-positions)); added to the ones found from the model",
            default="none (those found from the model)",
        ),
    ),
    NO_REQUIRED,
)

TUNE_ENTRY = Section(
    "tune.KEY",
    "tune.KEY",
    (
        Key("low, high", "finite numbers, `low < high`", "the range", required=True),
        Key(
            "scale",
            "",
            "`log` searches the number on a logarithmic scale and needs `low > 0`",
            value="linear",
            kind="choice",
            choices=("linear", "log"),
        ),
    ),
)

TUNE = Section(
    "tune",
    "tune",
    (
        Key(
            "KEY",
            "the dotted path of a plain number of this file",
            "the number to search: a path as in the [error messages](#errors), list entries "
            "by index (`control.balance.Q.1`, `control.balance.Q.1.1` in a full matrix, "
            "`control.swingup.gains.kE`, `control.estimator.process_noise.theta1_dot`)",
            needed=f"at least one, at most {MAX_TUNED} (`tune:` with nothing under it is no "
            "section)",
            sub=TUNE_ENTRY,
            inline=True,
        ),
    ),
    open=True,
)

MODEL = Section(
    "model",
    "",
    (
        Key(
            "name",
            "C identifier",
            "prefixes every generated C symbol (`<name>_...`, `<NAME>_...`); see [the model's "
            "name](#the-models-name)",
            required=True,
        ),
        Key(
            "description",
            "text",
            "free text, copied into the generated header",
            value="",
            kind="text",
        ),
        Key(
            "coordinates",
            f"list of names, not empty, at most {MAX_COORDINATES}",
            "the generalised coordinates q (rad or m); each declares `q` and `q_dot`. The bound "
            "is the derivation's time, which grows steeply with them (on a 2-core machine a "
            "planar chain with absolute angles derives in 12 s at 6 links; one whose angles are "
            "relative, `q1 + q2 + ...`, in 13 s at 3 and 90 s at 4); it is checked when the "
            "coordinates are read, before anything is derived",
            required=True,
        ),
        Key("inputs", "list of names", "the inputs u (N, N m, V, ...)", default="none"),
        Key(
            "parameters",
            "mapping name: number",
            "the physical constants, SI; numbers or constant expressions, never other parameters",
            default="none",
        ),
        Key(
            "gravity",
            "list of 2 or 3 expressions over parameters",
            "the gravity vector in the world frame (m/s^2): 2 entries make the bodies planar, 3 "
            "spatial. The energies and equations forms give the potential themselves, so there "
            "gravity is optional and unused",
            needed="for the `bodies` form only",
            default="none",
        ),
        Key(
            "bodies",
            "mapping",
            "see [bodies](#a-bodies)",
            needed="one of the three forms",
            sub=BODY,
        ),
        Key(
            "kinetic, potential",
            "expressions",
            "see [energies](#b-energies)",
            needed="one of the three forms",
            default="`potential`: 0",
        ),
        Key(
            "mass_matrix, bias",
            "NQ x NQ list of lists, list of NQ",
            "see [equations](#c-equations)",
            needed="one of the three forms",
        ),
        Key(
            "forces",
            "mapping coordinate: expression",
            "the generalised force on each coordinate (N or N m): inputs, friction, motor "
            "torque; must be affine in the inputs",
            default="0 for every coordinate",
        ),
        Key(
            "extra_states",
            "mapping name: expression",
            "first-order states z (a motor current, ...): `name: rate`, the rate `dz/dt` as an "
            "expression",
            default="none",
        ),
        Key(
            "state_order",
            "list of state names",
            "the order of the state vector x; must list every state exactly once",
            default="coordinates, then velocities, then extra states, each in file order",
        ),
        Key(
            "outputs",
            "list of expressions, not empty",
            "the measured outputs y (state names or expressions of the state and inputs); each "
            "output's label is its text as written",
            default="the coordinates",
        ),
        Key(
            "equilibria",
            "mapping name: mapping",
            "operating points, see [equilibria](#equilibria)",
            needed="yes, at least one entry",
        ),
        Key(
            "control",
            "mapping",
            "sample time, limits, balance design, swing-up, switcher, estimator: see "
            "[control](#control)",
            default="none",
            sub=CONTROL,
        ),
        Key(
            "tune",
            "mapping",
            "the numbers `modelgen tune` searches and their ranges (an extension; every other "
            "command ignores it): see [tune](#tune)",
            default="none",
            sub=TUNE,
        ),
        Key(
            "travel",
            "mapping coordinate: `[lo, hi]` or number",
            "the range the mechanism lets a coordinate move in (a cart's rail, m or rad): see "
            "[travel](#travel)",
            default="none (no limit beyond the controller's default bounds)",
        ),
        Key(
            "robustness",
            "mapping",
            "the tops of the robustness sweep's friction, noise, lag and delay criteria: see "
            "[robustness](#robustness)",
            default="the [rule](robustness.md#the-ranges-from-the-model) scaled to the model",
            sub=ROBUSTNESS,
        ),
        Key(
            "draw",
            "mapping",
            "points to draw the mechanism by in the animation (an extension; the dynamics "
            "ignore it): see [draw](#draw)",
            default="none (the bodies are drawn)",
            sub=DRAW,
        ),
        Key(
            "codegen",
            "mapping",
            "how the C is generated (an extension; the dynamics and the design ignore it): see "
            "[codegen](#codegen)",
            default="every number printed into the C",
            sub=CODEGEN,
        ),
    ),
)

#: every section, by id
SECTIONS: dict[str, Section] = {
    s.id: s
    for s in (
        MODEL,
        ROBUSTNESS,
        DRAW,
        CODEGEN,
        BODY,
        ENERGIES,
        EQUATIONS,
        CONTROL,
        BALANCE,
        PID,
        ROBUST,
        SWINGUP,
        *SWINGUP_LAWS.values(),
        WEIGHTS,
        SWITCH,
        ESTIMATOR,
        ADAPT,
        GATE,
        TUNE,
        TUNE_ENTRY,
    )
}


def default_number(s: Section, name: str) -> float:
    """The default number of key ``name`` of section ``s``."""
    v = s.key(name).value
    if isinstance(v, str) or v is None:
        raise TypeError(f"{s.id}.{name} has no default number")
    return float(v)


def default_text(s: Section, name: str) -> str:
    """The default text (or choice) of key ``name`` of section ``s``."""
    v = s.key(name).value
    if not isinstance(v, str):
        raise TypeError(f"{s.id}.{name} has no default text")
    return v


def section(sid: str) -> Section:
    """The section called ``sid`` (``"control.balance"``)."""
    return SECTIONS[sid]


# -- the docs' tables ------------------------------------------------------------------------
MARKER = re.compile(
    r"(?P<open><!-- keys: (?P<id>[A-Za-z0-9_.]+) -->\n)(?P<body>.*?)(?P<close><!-- end keys -->)",
    re.S,
)


def _cell(text: str) -> str:
    return " ".join(text.split()).replace("|", "\\|")


def render_table(s: Section) -> str:
    """The markdown table of section ``s``: a row per key, inline subsections after theirs."""
    head = [s.headers.get(c, c) for c in s.columns]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for shown, k in s.rows():
        cells = {
            "key": shown,
            "type": k.type_text(),
            "required": "yes" if k.required else (k.needed or "no"),
            "default": k.default_text(),
            "meaning": k.meaning,
        }
        lines.append("| " + " | ".join(_cell(cells[c]) for c in s.columns) + " |")
    return "\n".join(lines) + "\n"


def render_docs(text: str) -> str:
    """``text`` with every marked key table rendered from the schema."""

    def one(m: re.Match[str]) -> str:
        sid = m["id"]
        if sid not in SECTIONS:
            raise KeyError(f"no section {sid!r} in modelgen/model/schema.py")
        return m["open"] + "\n" + render_table(SECTIONS[sid]) + "\n" + m["close"]

    return MARKER.sub(one, text)


def marked(text: str) -> list[str]:
    """The ids of the sections ``text`` has a marked table of, in order."""
    return [m["id"] for m in MARKER.finditer(text)]


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m modelgen.model.schema --docs FILE``: render the marked key tables of the
    markdown FILE from the schema, in place; exit 1 when FILE changed (it was stale)."""
    p = argparse.ArgumentParser(prog="python -m modelgen.model.schema", description=main.__doc__)
    p.add_argument("--docs", required=True, type=Path, help="the markdown file to render")
    args = p.parse_args(argv)
    text = args.docs.read_text(encoding="utf-8")
    new = render_docs(text)
    if new == text:
        print(f"{args.docs}: key tables up to date")
        return 0
    args.docs.write_text(new, encoding="utf-8")
    print(f"{args.docs}: key tables rendered from modelgen/model/schema.py")
    return 1


if __name__ == "__main__":
    sys.exit(main())
