"""``modelgen import realaigym``: a RealAIGym double-pendulum ``model_parameters.yml`` into a
model file, in that project's own conventions (docs/importers.md):

* q1 absolute angle of link 1 from the downward vertical, q2 of link 2 relative to link 1;
  q = 0 hangs down, q1 = pi is upright; state (q1, q2, q1_dot, q2_dot) as theirs;
* I1, I2 are inertias about the joint axes (not the centres of mass); r1, r2 the distances from
  the joints to the centres of mass; their mass matrix ("UnderactuatedLecture" formulas)

      M11 = I1 + I2 + m2 l1^2 + 2 m2 l1 r2 cos q2 + gr^2 Ir + Ir
      M12 = I2 + m2 l1 r2 cos q2 - gr Ir
      M22 = I2 + gr^2 Ir

  i.e. a rotor of inertia Ir behind a gear gr on each joint (the shoulder rotor on the base,
  turning at gr q1_dot; the elbow rotor on link 1, turning at q1_dot - gr q2_dot), whichever
  joint is actuated;
* friction b_i q_i_dot + cf_i atan(100 q_i_dot) on each joint (their smoothed Coulomb term);
* the pendubot actuates joint 1, the acrobot joint 2; the torque limit is tl1 or tl2 of the
  file, or ``torque_limit``.

The file is read as YAML data (numbers only); nothing is evaluated as Python.
"""

from __future__ import annotations

import math
from pathlib import Path

from ..errors import ModelError
from ..model.yamlsrc import read_yaml
from .writer import (
    balance_design,
    comment_block,
    control_section,
    model_name,
    number,
    number_problem,
    parameter_lines,
)

KEYS = (
    "m1",
    "m2",
    "l1",
    "l2",
    "r1",
    "r2",
    "I1",
    "I2",
    "Ir",
    "gr",
    "b1",
    "b2",
    "cf1",
    "cf2",
    "g",
    "tl1",
    "tl2",
)
NOTES = {
    "m1": "kg, link 1",
    "m2": "kg, link 2",
    "l1": "m, link 1 length (joint 1 to joint 2)",
    "l2": "m, link 2 length",
    "r1": "m, joint 1 to the centre of mass of link 1",
    "r2": "m, joint 2 to the centre of mass of link 2",
    "I1": "kg m^2, link 1 about the joint-1 axis (not its centre of mass)",
    "I2": "kg m^2, link 2 about the joint-2 axis (not its centre of mass)",
    "Ir": "kg m^2, motor rotor inertia",
    "gr": "gear ratio",
    "b1": "N m s, viscous friction, joint 1",
    "b2": "N m s, viscous friction, joint 2",
    "cf1": "N m, Coulomb friction, joint 1",
    "cf2": "N m, Coulomb friction, joint 2",
    "g": "m/s^2",
}
ROBOTS = ("pendubot", "acrobot")
#: the file a folder given to the importer holds
PARAMETER_FILE = "model_parameters.yml"


#: what the generated file's header says of the conventions
HEADER = (
    "Their conventions: q1 from the downward vertical, q2 relative to link 1; q = 0 hangs",
    "down, q1 = pi is upright. I1, I2 are inertias ABOUT THE JOINT AXES; their mass matrix",
    "  M11 = I1 + I2 + m2 l1^2 + 2 m2 l1 r2 cos q2 + gr^2 Ir + Ir",
    "  M12 = I2 + m2 l1 r2 cos q2 - gr Ir,  M22 = I2 + gr^2 Ir",
    "(a rotor Ir behind gear gr on each joint, as their plant has, whichever is actuated).",
    "Friction b_i*q_i_dot + cf_i*atan(100*q_i_dot) (their smoothed Coulomb term).",
)


def parameter_file(path: str) -> str:
    """``path``, or the :data:`PARAMETER_FILE` in it when it is a folder."""
    return str(Path(path) / PARAMETER_FILE) if Path(path).is_dir() else path


#: the keys that must be positive; the others of :data:`KEYS` but r1, r2 must not be negative
POSITIVE = ("m1", "m2", "l1", "I1", "I2", "g", "tl1", "tl2")
#: the keys of any sign (a centre of mass may lie behind its joint)
SIGNED = ("r1", "r2")


def _read(path: str) -> dict[str, float]:
    """The parameters of the file (read as the model files are: no tag, anchor or duplicate
    key), each checked for :func:`modelgen.importers.writer.number_problem`."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ModelError(path, 0, "model_parameters", f"cannot read the file: {exc}") from None
    data, lines = read_yaml(text, path) if text.strip() else (None, {})
    if not isinstance(data, dict):
        raise ModelError(path, 1, "model_parameters", "expected a mapping of parameters")
    values: dict[str, float] = {}
    for key, x in data.items():
        if key not in KEYS:
            continue  # their files may carry more; only these make the plant
        line = lines.get(key, 0)
        if isinstance(x, bool) or not isinstance(x, (int, float)):
            raise ModelError(path, line, key, f"expected a number, got {x!r}")
        sign = "positive" if key in POSITIVE else "any" if key in SIGNED else "nonnegative"
        value = float(x) if isinstance(x, float) or abs(x) <= 2**1023 else math.inf
        problem = number_problem(value, sign)
        if problem:
            raise ModelError(path, line, key, f"{str(x)[:40]}: {problem}")
        values[key] = value
    missing = [k for k in KEYS if k not in values and k not in ("tl1", "tl2")]
    if missing:
        raise ModelError(path, 0, missing[0], f"missing (needs {', '.join(missing)})")
    return values


#: the joints and the tip, for the animation (the energies form has no geometry of its own)
DRAW = (
    "draw:                            # the joints and the tip, for the animation\n"
    "  points:\n"
    "    joint1: [0, 0]\n"
    "    joint2: [l1*sin(q1), -l1*cos(q1)]\n"
    "    tip: [l1*sin(q1) + l2*sin(q1 + q2), -l1*cos(q1) - l2*cos(q1 + q2)]\n"
)


def import_realaigym(
    path: str,
    robot: str,
    torque_limit: float | None = None,
    name: str | None = None,
    command: str | None = None,
    control: str = "balance",
) -> str:
    """The text of a model file for the RealAIGym parameters.

    Parameters
    ----------
    path : str
        Their ``model_parameters.yml``, or a folder holding it.
    robot : str
        ``pendubot`` (motor at joint 1) or ``acrobot`` (joint 2).
    torque_limit : float, optional
        N m on the actuated joint; default the file's ``tl1`` or ``tl2``.
    name : str, optional
        The model's name; default ``realaigym_<robot>``.
    command : str, optional
        The command line that made it, for the header.
    control : str
        What of ``control`` to write (:data:`modelgen.importers.writer.CONTROLS`).

    Returns
    -------
    str
        The model file's text.

    Raises
    ------
    ModelError
        A file that is not a parameter file of numbers, a missing key, a bad limit.
    """
    if robot not in ROBOTS:
        raise ModelError("<command line>", 0, "robot", f"{robot!r}: expected pendubot or acrobot")
    path = parameter_file(path)
    p = _read(path)
    joint = 1 if robot == "pendubot" else 2
    limit = torque_limit if torque_limit is not None else p.get(f"tl{joint}")
    if limit is not None and not (limit > 0 and math.isfinite(limit)):
        raise ModelError(
            "<command line>" if torque_limit is not None else path,
            0,
            "torque_limit" if torque_limit is not None else f"tl{joint}",
            f"{limit}: must be a positive number of N m",
        )
    name = model_name(name, "<command line>") if name else f"realaigym_{robot}"
    article = "an" if robot == "acrobot" else "a"
    out = [
        comment_block(
            [
                f"RealAIGym double pendulum as {article} {robot}, imported by modelgen's "
                "RealAIGym importer",
                f"from {Path(path).parent.name}/{Path(path).name} (docs/importers.md)."
                if command is None
                else f"Made by: {command}",
                *HEADER,
                f"The {robot} actuates joint {joint} (q{joint}); torque limit "
                + (f"{number(limit)} N m" if limit is not None else "none")
                + (" (given on import)" if torque_limit is not None else f" (tl{joint})")
                + ".",
            ]
        )
    ]
    out.append(f"name: {name}\n")
    out.append(
        "description: >\n  RealAIGym double pendulum (dfki-ric-underactuated-lab) as "
        f"{article} {robot}: motor at joint {joint}. q1 is the angle of link 1 from the downward "
        "vertical, q2 the angle of link 2 relative to link 1; q = 0 hangs down.\n"
    )
    out.append("coordinates: [q1, q2]\ninputs: [tau]\nparameters:\n")
    out.append(parameter_lines({k: number(p[k]) for k in NOTES}, NOTES))
    out.append(
        "kinetic: >-\n"
        "  0.5*(I1 + I2 + m2*l1**2 + 2*m2*l1*r2*cos(q2) + gr**2*Ir + Ir)*q1_dot**2\n"
        "  + (I2 + m2*l1*r2*cos(q2) - gr*Ir)*q1_dot*q2_dot\n"
        "  + 0.5*(I2 + gr**2*Ir)*q2_dot**2\n"
        "potential: -m1*g*r1*cos(q1) - m2*g*(l1*cos(q1) + r2*cos(q1 + q2))\n"
        "forces:\n"
    )
    f1 = "-b1*q1_dot - cf1*atan(100*q1_dot)"
    f2 = "-b2*q2_dot - cf2*atan(100*q2_dot)"
    if joint == 1:
        f1 = "tau " + f1.replace("-", "- ", 1)
    else:
        f2 = "tau " + f2.replace("-", "- ", 1)
    out.append(f'  q1: "{f1}"\n  q2: "{f2}"\n')
    out.append(DRAW)
    out.append("equilibria:\n  down: {}\n  upright: {q1: pi}\n")
    out.append(
        control_section(
            control,
            {"tau": limit},
            balance_design(2, [limit]),
            sample_note="s, their leaderboards' dt",
        )
    )
    return "".join(out)
