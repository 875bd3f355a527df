"""Write the model files of the importers: a small YAML emitter for the model-file shape.

Keys and names are identifiers; expressions are written plain when that is unambiguous YAML,
else double-quoted (a quoted scalar is still expression text to the model reader). Free text
taken from a source file (a robot's, link's or file's name) is escaped to printable ASCII before
it enters a comment or a quoted scalar, so that no name can end a line and start a key.
Numbers are printed as their shortest decimal (:func:`number`). The control section the
importers share (sample time, limits, balance, swing-up) is :func:`control_section`.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Iterable, Sequence

import sympy as sp
from sympy.printing.str import StrPrinter

from ..errors import ModelError
from ..model.names import C_KEYWORDS, model_name_problem, reserved_problem

_PLAIN = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.+\-*/() ]*\Z")
_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
#: names a model file may not declare (docs/model-format.md, Names) or that would mislead
RESERVED = C_KEYWORDS | frozenset(
    "and or not t pi E E_target T V cost sin cos tan asin acos atan sinh cosh tanh exp log sqrt "
    "abs sign atan2 min max wrap sat step".split()
)


#: the largest magnitude of a source's number, in any unit (beyond it, no robot's value: its
#: square or product overflows the derivation's arithmetic)
MAX_MAGNITUDE = 1e9
#: the smallest magnitude of a source's nonzero number (below it, rounding noise that only
#: overflows a reciprocal: a limit's weight (6 / limit)^2, an inverse mass matrix)
MIN_MAGNITUDE = 1e-30
#: what :func:`number_problem` asks of a number's sign
SIGNS = ("any", "nonnegative", "positive")


def number_problem(value: float, sign: str = "any") -> str | None:
    """What is wrong with a source's number: not finite, beyond :data:`MAX_MAGNITUDE`, nonzero
    below :data:`MIN_MAGNITUDE`, or of the wrong ``sign`` (one of :data:`SIGNS`); None when
    nothing is.

    Parameters
    ----------
    value : float
        The number as read.
    sign : str
        ``any``, ``nonnegative`` (a mass, a damping, a limit) or ``positive``.

    Returns
    -------
    str or None
        The problem, in words.
    """
    if not math.isfinite(value):
        return "not a finite number"
    if abs(value) > MAX_MAGNITUDE:
        return f"beyond {number(MAX_MAGNITUDE)} in magnitude: not a physical value"
    if 0 < abs(value) < MIN_MAGNITUDE:
        return f"below {number(MIN_MAGNITUDE)} in magnitude: not a physical value (0 is)"
    if sign == "nonnegative" and value < 0:
        return "must not be negative"
    if sign == "positive" and value <= 0:
        return "must be positive"
    return None


def model_name(name: str, file: str) -> str:
    """``name`` if it can be a model's name (an identifier, not reserved), else refused.

    Raises
    ------
    ModelError
        Naming ``file`` (where the name came from) and ``name`` escaped.
    """
    if not _IDENT.match(name) or name in RESERVED:
        raise ModelError(
            file, 0, "name", f'"{escaped(name)}": not an identifier a model can be named'
        )
    problem = model_name_problem(name)
    if problem is not None:
        raise ModelError(file, 0, "name", f"{problem}: give another name")
    return name


#: a computed value this many units in the last place from a short decimal is printed as it
SNAP_ULPS = 4
#: the most significant digits of a decimal a value is snapped to
SNAP_DIGITS = 12


def number(value: float) -> str:
    """A float as the shortest text that reads back to the same double, or, when the double lies
    within :data:`SNAP_ULPS` units in the last place of a decimal of at most
    :data:`SNAP_DIGITS` significant digits, that decimal: arithmetic noise such as
    ``0.17499999999999996`` (a sum of offsets, a merged centre of mass) prints as ``0.175``.

    Parameters
    ----------
    value : float
        The number (finite).

    Returns
    -------
    str
        Its text: an integer without a point, else the shortest decimal.
    """
    value = float(value)
    if value == 0.0:
        return "0"
    tolerance = SNAP_ULPS * math.ulp(value)
    text = repr(value)
    for digits in range(1, SNAP_DIGITS + 1):
        short = f"{value:.{digits}g}"
        if abs(float(short) - value) <= tolerance:
            text = short if len(short) < len(text) else text
            break
    snapped = float(text)
    if snapped == int(snapped) and abs(snapped) < 1e15:
        return str(int(snapped))
    return text


def expr(e: sp.Basic | float) -> str:
    """A sympy expression (or number) as model-file expression text, numbers in full precision."""
    if isinstance(e, (int, float)):
        return number(e)
    e = sp.sympify(e)
    e = e.xreplace({f: sp.Integer(int(f)) for f in e.atoms(sp.Float) if float(f) == int(f)})
    return _Printer().doprint(e)


class _Printer(StrPrinter):
    """sympy's str printer, but every Float as the shortest text of its double (repr)."""

    def _print_Float(self, e: sp.Float) -> str:  # noqa: N802 - sympy's printer protocol
        return number(float(e))


def scalar(text: str) -> str:
    """``text`` as a YAML scalar that reads back as the same string (or number)."""
    if _PLAIN.match(text) and not text.strip().startswith("-") and ": " not in text:
        return text
    return json.dumps(text)


def flow(items: Iterable[object]) -> str:
    return "[" + ", ".join(scalar(str(i)) for i in items) + "]"


def identifier(raw: str, taken: set[str], prefix: str = "") -> str:
    """A C identifier from a URDF name (non-identifier characters become ``_``), unique in
    ``taken`` (which it joins) even when upper-cased into a macro, never a reserved word or
    identifier (:func:`modelgen.model.names.reserved_problem`)."""
    name = prefix + re.sub(r"[^A-Za-z0-9_]", "_", raw)
    if not _IDENT.match(name) or name in RESERVED or reserved_problem(name) is not None:
        name = "n_" + name
    base, i = name, 2
    upper = {t.upper() for t in taken}
    while name.upper() in upper or name.endswith("_dot") and name[:-4].upper() in upper:
        name = f"{base}_{i}"
        i += 1
    taken.add(name)
    return name


def escaped(text: str) -> str:
    """``text`` with every character outside printable ASCII (line breaks of every kind
    included), the backslash and the double quote written as YAML double-quoted escapes: safe in
    a comment and between double quotes.

    Parameters
    ----------
    text : str
        Free text from a source file (a name, a file name).

    Returns
    -------
    str
        One line of printable ASCII.
    """
    out = []
    for ch in text:
        code = ord(ch)
        if ch in '"\\':
            out.append("\\" + ch)
        elif 0x20 <= code < 0x7F:
            out.append(ch)
        elif code <= 0xFFFF:
            out.append(f"\\u{code:04x}")
        else:
            out.append(f"\\U{code:08x}")
    return "".join(out)


def quoted(text: str) -> str:
    """``text`` as a YAML double-quoted scalar that reads back as ``text`` (see :func:`escaped`)."""
    return f'"{escaped(text)}"'


def comment_block(lines: Sequence[str]) -> str:
    """Comment lines, each line's text escaped (:func:`escaped`): nothing in them is YAML."""
    return "".join(f"# {escaped(line)}".rstrip() + "\n" for line in lines)


def parameter_lines(values: dict[str, str], notes: dict[str, str]) -> str:
    """The ``parameters:`` entries, ``name: value    # note``, the notes escaped."""
    return "".join(f"  {k}: {v}    # {escaped(notes[k])}\n" for k, v in values.items())


#: the ``--control`` choices: what of ``control`` an importer writes
CONTROLS = ("trajectory", "balance", "none")
#: the default sample time of an imported model (s): RealAIGym's leaderboard step
SAMPLE_TIME = 0.002
#: how the swing-up line ``--control trajectory`` adds begins: the last line of the file
SWINGUP_START = "  swingup: {law: trajectory"


#: the balance weights: Q per coordinate and per velocity; R at an input limit of LIMIT_REF
Q_COORDINATE, Q_VELOCITY = 10, 1
#: the limit (N m or N) at which an input's R is 1; R scales as (LIMIT_REF / limit)^2
LIMIT_REF = 6


def balance_design(coordinates: int, limits: Sequence[float | None]) -> dict[str, object]:
    """The balance design an importer writes: a discrete LQR at ``upright`` with
    Q = diag(:data:`Q_COORDINATE` per coordinate, :data:`Q_VELOCITY` per velocity) in the
    default state order and R_j = (:data:`LIMIT_REF` / limit_j)^2 (1 without a limit): the
    RealAIGym importer's design at 6 N m, each input weighed by its own range.

    Parameters
    ----------
    coordinates : int
        The number of coordinates (no extra states).
    limits : sequence of float or None
        Each input's limit, in input order.

    Returns
    -------
    dict
        ``equilibrium``, ``method``, ``Q``, ``R`` (a number for one input, else a list).
    """
    r = [1.0 if lim is None else (LIMIT_REF / lim) ** 2 for lim in limits]
    return {
        "equilibrium": "upright",
        "method": "dlqr",
        "Q": [Q_COORDINATE] * coordinates + [Q_VELOCITY] * coordinates,
        "R": r[0] if len(r) == 1 else r,
    }


#: the comment above ``balance:``, per ``control``
BALANCE_COMMENT = {
    "balance": (
        "Balance: a discrete LQR at the sample time, on the ZOH model at upright (add a",
        "swing-up law and switch to start from hanging: docs/model-format.md).",
    ),
    "trajectory": (
        "Balance: a discrete LQR at the sample time, on the ZOH model at upright; the",
        "swing-up from down is planned by derive, then tracked (docs/trajopt.md).",
    ),
}


def swingup_line() -> str:
    """The planned swing-up, ``{law: trajectory}``: the planner keeps a coordinate within its
    ``travel`` (:func:`travel_section`)."""
    return f"{SWINGUP_START}}}    # planned by derive (docs/trajopt.md)\n"


def travel_section(rails: dict[str, tuple[float, float]]) -> str:
    """The ``travel:`` line of the positions whose range the source gives (a cart's rail), or
    "" when it gives none."""
    if not rails:
        return ""
    items = ", ".join(f"{k}: [{number(lo)}, {number(hi)}]" for k, (lo, hi) in rails.items())
    return f"travel: {{{items}}}    # m, the joints' <limit lower upper>\n"


def without_swingup(text: str) -> str:
    """The model text without the swing-up line (to derive its balance alone)."""
    return "".join(
        line for line in text.splitlines(keepends=True) if not line.startswith(SWINGUP_START)
    )


def control_section(
    control: str,
    limits: dict[str, float | None],
    balance: dict[str, object] | None,
    sample_note: str = "s, the importers' default",
) -> str:
    """The ``control:`` section of an imported model.

    Parameters
    ----------
    control : str
        One of :data:`CONTROLS`: ``none`` writes the limits only; ``balance`` adds
        ``sample_time`` and the balance design; ``trajectory`` adds the planned swing-up.
    limits : dict
        Input name -> its limit (a positive number), or None where the source gives none.
    balance : dict or None
        The balance design's keys (``equilibrium``, ``method``, ``Q``, ``R``), or None when the
        model cannot have one (no input, no upright equilibrium).
    sample_note : str
        The comment beside ``sample_time``.

    Returns
    -------
    str
        The section's text, or "" when it would be empty. What ``control`` asks for and the
        model cannot have is said in ``# note:`` lines (:func:`notes`).
    """
    known = {u: lim for u, lim in limits.items() if lim is not None}
    out = []
    if control != "none" and balance is not None:
        out.append(f"  sample_time: {number(SAMPLE_TIME)}    # {escaped(sample_note)}\n")
    if known:
        out.append("  limits: {" + ", ".join(f"{u}: {number(v)}" for u, v in known.items()) + "}\n")
    if control != "none" and balance is not None:
        out += [f"  # {line}\n" for line in BALANCE_COMMENT[control]]
        out.append("  balance:\n")
        out += [f"    {k}: {_value(v)}\n" for k, v in balance.items()]
    if control == "trajectory" and balance is not None and len(known) == len(limits):
        out.append(swingup_line())
    said = [f"# note: {escaped(n)}\n" for n in notes(control, limits, balance)]
    if not out:
        return "".join(said)
    return "control:\n" + "".join(out) + "".join("  " + line for line in said)


def notes(control: str, limits: dict[str, float | None], balance: object) -> list[str]:
    """Why ``control`` cannot be written in full: no balance design, or an input's missing
    limit (``law: trajectory`` needs both). Empty when nothing is left out."""
    if control == "none":
        return []
    if balance is None:
        return ["no balance design or swing-up: the model has no input or no upright equilibrium"]
    missing = [u for u, lim in limits.items() if lim is None]
    if control == "trajectory" and missing:
        return [
            f"no swing-up: law trajectory needs a limit on {', '.join(missing)} (give one on "
            "import, or add it to control.limits and the swing-up line by hand)"
        ]
    return []


def _value(v: object) -> str:
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return number(v)
    return str(v)


def note_lines(text: str) -> list[str]:
    """The ``note: ...`` lines for the user of an imported model's ``# note: ...`` comments."""
    marker = "# note: "
    return [
        "note: " + line.lstrip()[len(marker) :]
        for line in text.splitlines()
        if line.lstrip().startswith(marker)
    ]
