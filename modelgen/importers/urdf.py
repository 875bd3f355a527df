"""``modelgen import urdf``: a serial-chain URDF into a model file in the bodies form.

The URDF is read with yourdfpy (links, joints, inertials, limits, dynamics) and lxml (the
``<transmission>`` elements, which yourdfpy does not keep, and the source lines of elements for
the messages). Nothing is evaluated as Python. The rules (docs/importers.md):

* the joints form one serial chain from the root link; fixed joints merge their child link
  into the moving body before them (mass, centre of mass and inertia combined); links before the
  first moving joint are the world and are dropped; zero-mass links add nothing;
* revolute and continuous joints give an angle, prismatic ones a position (m), both named after
  the joint; every link's mass and inertia become parameters named after the link;
* planar bodies when every revolute axis is parallel to one normal n and every prismatic axis
  is perpendicular to it (the in-plane axes e1 = e2 x n, e2 the world's z projected into the
  plane), spatial bodies otherwise; gravity is ``-g`` along the world's z;
* every nonzero component of a joint's origin and of a body's centre of mass is a length
  parameter (``l_LINK``: the next joint's origin in LINK's frame; ``lc_LINK``: its centre of
  mass), by magnitude, its sign in the expression;
* inputs: the joints of the ``<transmission>`` elements, or ``actuated``; ``<dynamics damping
  friction>`` give ``-damping*q_dot - friction*sign(q_dot)``; ``<limit effort>`` of an actuated
  joint (or ``limit``) gives ``control.limits``; the rest of ``control``:
  :func:`modelgen.importers.writer.control_section`;
* equilibria: the potential at every combination of 0 and pi of the revolute joints
  (prismatic ones at 0); ``down`` is the minimum, ``upright`` the maximum, each refined to an
  exact stationary point by Newton's method on the gradient.
"""

from __future__ import annotations

import contextlib
import itertools
import math
import warnings
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeAlias

import numpy as np
import sympy as sp

from ..errors import ModelError
from ..extras import require
from ..model.load import MAX_COORDINATES
from .urdfcheck import check_numbers, check_structure
from .writer import (
    balance_design,
    comment_block,
    control_section,
    expr,
    flow,
    identifier,
    model_name,
    number,
    parameter_lines,
    quoted,
    scalar,
    travel_section,
)

MOVING = ("revolute", "continuous", "prismatic")
#: what yourdfpy parses (its ``Robot``, ``Joint``, ``Link``; yourdfpy ships no types)
Parsed: TypeAlias = Any
#: a number below this (relative to 1) in a constant transform is rounding (cos(pi/2))
CHOP = 1e-14
#: the most revolute joints whose 0/pi combinations are tried for the equilibria
MAX_COMBINATIONS_JOINTS = 12


@dataclass
class _Joint:
    name: str  # the URDF name
    coord: str  # the coordinate's name
    kind: str  # revolute | continuous | prismatic
    origin: np.ndarray  # 4x4, parent link frame -> joint frame
    axis: np.ndarray  # unit, in the joint frame
    damping: float = 0.0
    friction: float = 0.0
    effort: float = 0.0
    line: int = 0
    travel: tuple[float, float] | None = None  # a prismatic joint's <limit lower upper>


@dataclass
class _Body:
    """A moving rigid body: the links after one moving joint, up to the next, merged."""

    name: str  # parameter stem
    joint: int  # index of the moving joint it follows
    mass: float = 0.0
    com: np.ndarray = field(default_factory=lambda: np.zeros(3))  # in the joint's child frame
    inertia: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))  # about com, same axes
    links: list[str] = field(default_factory=list)


#: what the generated file's header says of the conventions
HEADER = (
    "Coordinates are the joints (angles in rad, prismatic positions in m), named after them;",
    "masses and inertias are parameters named after the links, taken as URDF centre-of-mass",
    "values; gravity along -z of the URDF's world frame; fixed joints merged into their parent.",
    "Forces: inputs of the transmission (or the chosen actuated) joints, -damping*q_dot and",
    "-friction*sign(q_dot) from <dynamics>; limits from <limit effort>.",
    "down / upright: minimum / maximum of the potential over the revolute joints at 0 or pi,",
    "refined to the exact stationary point.",
)


def _lines(text: str) -> dict[tuple[str, str], int]:
    """(tag, name) -> source line of every named element, from lxml's parse."""
    from lxml import etree

    out: dict[tuple[str, str], int] = {}
    root = etree.fromstring(text.encode())
    for el in root.iter():
        if isinstance(el.tag, str) and el.get("name") is not None:
            out.setdefault((el.tag, el.get("name")), el.sourceline or 0)
    return out


@contextlib.contextmanager
def _quiet_yourdfpy() -> Iterator[None]:
    """yourdfpy's own FutureWarning (it truth-tests an lxml element) silenced: it says nothing
    about the file, and would break the one-line output."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", category=FutureWarning, module=r"yourdfpy\.")
        yield


def _transmission_joints(text: str) -> list[str]:
    from lxml import etree
    from yourdfpy import URDF

    root = etree.fromstring(text.encode())
    names = []
    with _quiet_yourdfpy():
        for el in root.findall("transmission"):
            tr = URDF._parse_transmission(el)
            names += [j.name for j in tr.joints]
    return names


def _rot(axis: np.ndarray, angle: sp.Expr) -> sp.Matrix:
    """Rotation about the unit ``axis`` by ``angle`` (Rodrigues), sympy."""
    x, y, z = (float(a) for a in axis)
    c, s = sp.cos(angle), sp.sin(angle)
    K = sp.Matrix([[0, -z, y], [z, 0, -x], [-y, x, 0]])
    return sp.eye(3) + s * K + (1 - c) * K * K


def _chop(a: np.ndarray) -> np.ndarray:
    a = np.array(a, float)
    a[np.abs(a) < CHOP] = 0.0
    return a


def _chopm(m: sp.Matrix) -> sp.Matrix:
    return m.applyfunc(
        lambda e: sp.sympify(e).xreplace(
            {f: (0 if abs(float(f)) < CHOP else f) for f in sp.sympify(e).atoms(sp.Float)}
        )
    )


def _simplify(e: sp.Expr | float) -> sp.Expr:
    e = sp.expand(sp.sympify(e))
    return e.xreplace({f: 0 for f in e.atoms(sp.Float) if abs(float(f)) < CHOP})


def _load(path: str) -> tuple[str, Parsed]:
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ModelError(path, 0, "urdf", f"cannot read the file: {exc}") from None
    try:
        from lxml import etree

        root = etree.fromstring(text.encode())
    except Exception as exc:  # lxml's XMLSyntaxError and friends
        line = getattr(exc, "lineno", 0) or 0
        raise ModelError(path, line, "urdf", f"not well-formed XML: {exc}") from None
    check_structure(path, root)
    check_numbers(path, root)
    try:
        import yourdfpy

        with _quiet_yourdfpy():
            urdf = yourdfpy.URDF.load(
                path,
                build_scene_graph=False,
                build_collision_scene_graph=False,
                load_meshes=False,
                load_collision_meshes=False,
            )
    except Exception as exc:  # yourdfpy raises plain exceptions on bad content
        raise ModelError(path, 0, "robot", f"not a URDF yourdfpy can read: {exc}") from None
    return text, urdf.robot


def _chain(path: str, robot: Parsed, lines: dict[tuple[str, str], int]) -> list[Parsed]:
    """The joints from the root link to the tip, in order; refuses trees and loops."""
    joints = list(robot.joints)
    by_parent: dict[str, list] = {}
    by_child: dict[str, list] = {}
    for j in joints:
        by_parent.setdefault(j.parent, []).append(j)
        by_child.setdefault(j.child, []).append(j)
    for child, js in by_child.items():
        if len(js) > 1:
            raise ModelError(
                path,
                lines.get(("joint", js[1].name), 0),
                f"joint {js[1].name}",
                f"link {child} is the child of joints {', '.join(j.name for j in js)}: a closed "
                "loop, which this importer does not take (serial chains only)",
            )
    for parent, js in by_parent.items():
        if len(js) > 1:
            raise ModelError(
                path,
                lines.get(("link", parent), 0),
                f"link {parent}",
                f"branches into joints {', '.join(j.name for j in js)}: a tree, which this "
                "importer does not take (serial chains only)",
            )
    nodes = {j.parent for j in joints} | {j.child for j in joints} | {lk.name for lk in robot.links}
    roots = sorted(n for n in nodes if n not in by_child)
    if len(roots) != 1:
        raise ModelError(
            path,
            0,
            "robot",
            f"{len(roots)} root links ({', '.join(roots) or 'none'}): expected one serial chain",
        )
    out, link, seen = [], roots[0], set()
    while link in by_parent:
        j = by_parent[link][0]
        if j.name in seen:  # pragma: no cover - a loop would have two parents
            break
        seen.add(j.name)
        out.append(j)
        link = j.child
    if len(out) != len(joints):
        rest = sorted(j.name for j in joints if j.name not in seen)
        raise ModelError(
            path,
            lines.get(("joint", rest[0]), 0),
            f"joint {rest[0]}",
            "is not on the chain from the root link (a closed loop)",
        )
    return out


def _travel(joint: Parsed) -> tuple[float, float] | None:
    """A prismatic joint's (lower, upper) from its ``<limit>``, when it gives a range."""
    lim = joint.limit
    if joint.type != "prismatic" or lim is None or lim.lower is None or lim.upper is None:
        return None
    lo, hi = float(lim.lower), float(lim.upper)
    return (lo, hi) if lo < hi else None


def _inertial(link: Parsed) -> tuple[float, np.ndarray, np.ndarray] | None:
    """(mass, com in the link frame, inertia about com in the link frame), or None."""
    ine = link.inertial
    if ine is None:
        return None
    T = np.eye(4) if ine.origin is None else np.array(ine.origin, float)
    mass = float(ine.mass or 0.0)
    inertia = np.zeros((3, 3)) if ine.inertia is None else np.array(ine.inertia, float)
    R = T[:3, :3]
    return mass, T[:3, 3].copy(), R @ inertia @ R.T


def _merge(body: _Body, mass: float, com: np.ndarray, inertia: np.ndarray) -> None:
    """Add a rigid part (com, inertia about its com, in the body's frame) to ``body``."""
    if mass <= 0.0 and not np.any(inertia):
        return
    total = body.mass + mass
    c = (body.mass * body.com + mass * com) / total if total > 0 else body.com

    def shift(m: float, r: np.ndarray) -> np.ndarray:
        return m * (float(r @ r) * np.eye(3) - np.outer(r, r))

    body.inertia = body.inertia + shift(body.mass, body.com - c) + inertia + shift(mass, com - c)
    body.mass, body.com = total, c


def import_urdf(
    path: str,
    actuated: list[str] | None = None,
    name: str | None = None,
    control: str = "balance",
    limit: float | None = None,
) -> str:
    """The text of a model file for the URDF at ``path``.

    Parameters
    ----------
    path : str
        The URDF file.
    actuated : list of str, optional
        The joints that get an input; default the joints of its ``<transmission>`` elements.
    name : str, optional
        The model's name; default the robot's, made an identifier.
    control : str
        What of ``control`` to write (:data:`modelgen.importers.writer.CONTROLS`).
    limit : float, optional
        The limit (N m or N) of every input whose joint has no ``<limit effort>``.

    Returns
    -------
    str
        The model file's text.

    Raises
    ------
    ModelError
        A URDF this importer does not take, naming the element.
    UsageError
        When the ``urdf`` extra (yourdfpy, lxml) is not installed.
    """
    require("urdf", "modelgen import urdf")
    text, robot = _load(path)
    lines = _lines(text)
    links = {lk.name: lk for lk in robot.links}
    chain = _chain(path, robot, lines)
    moving = [j for j in chain if j.type in MOVING]
    if len(moving) > MAX_COORDINATES:
        raise ModelError(
            path,
            lines.get(("joint", moving[MAX_COORDINATES].name), 0),
            f"joint {moving[MAX_COORDINATES].name}",
            f"{len(moving)} moving joints: a model has at most {MAX_COORDINATES} coordinates "
            "(docs/model-format.md, coordinates)",
        )
    taken: set[str] = set()

    # ---- joints and bodies
    joints: list[_Joint] = []
    bodies: list[_Body] = []
    fixed_T = np.eye(4)  # from the current body's frame (last moving joint's child) to here
    for j in chain:
        jline = lines.get(("joint", j.name), 0)
        if j.type not in MOVING + ("fixed",):
            raise ModelError(
                path,
                jline,
                f"joint {j.name}",
                f"type {j.type} is not supported (revolute, continuous, prismatic, fixed)",
            )
        origin = np.eye(4) if j.origin is None else np.array(j.origin, float)
        if j.type == "fixed":
            fixed_T = fixed_T @ origin
        else:
            axis = np.array([1.0, 0.0, 0.0] if j.axis is None else j.axis, float)
            if not np.linalg.norm(axis) > 0:
                raise ModelError(path, jline, f"joint {j.name}", "axis is zero")
            dyn = j.dynamics
            jt = _Joint(
                j.name,
                identifier(j.name, taken),
                j.type,
                _chop(fixed_T @ origin),
                _chop(axis / np.linalg.norm(axis)),
                damping=float(getattr(dyn, "damping", None) or 0.0) if dyn else 0.0,
                friction=float(getattr(dyn, "friction", None) or 0.0) if dyn else 0.0,
                effort=float(j.limit.effort or 0.0) if j.limit is not None else 0.0,
                line=jline,
                travel=_travel(j),
            )
            joints.append(jt)
            bodies.append(_Body(j.child, len(joints) - 1))
            fixed_T = np.eye(4)
        link = links.get(j.child)
        if not joints:
            continue  # before the first moving joint: part of the world
        part = _inertial(link) if link is not None else None
        lline = lines.get(("link", j.child), 0)
        if part is None:
            if link is not None and (link.visuals or link.collisions):
                raise ModelError(
                    path,
                    lline,
                    f"link {j.child}",
                    "has geometry but no <inertial>: its mass and inertia would need its mesh; "
                    "give it an <inertial> (mass 0 for a massless link)",
                )
            continue
        mass, link_com, inertia = part  # signs and sizes checked (urdfcheck)
        if mass == 0 and np.any(inertia):
            raise ModelError(path, lline, f"link {j.child}", "inertia without mass")
        R, p = fixed_T[:3, :3], fixed_T[:3, 3]
        body = bodies[-1]
        body.links.append(j.child)
        _merge(body, mass, R @ link_com + p, R @ inertia @ R.T)
    if not joints:
        raise ModelError(path, 0, "robot", "has no revolute, continuous or prismatic joint")

    by_name = {jt.name: jt for jt in joints}
    chosen = actuated if actuated else _transmission_joints(text)
    for a in chosen:
        if a not in by_name:
            raise ModelError(
                path,
                lines.get(("joint", a), 0),
                f"joint {a}",
                f"is actuated but not a moving joint of the chain ({', '.join(by_name)})",
            )
    chosen = [jt.name for jt in joints if jt.name in set(chosen)]

    # ---- planar or spatial, from the joint axes at q = 0 in the world
    q = [sp.Symbol(jt.coord, real=True) for jt in joints]
    orient = _orientations(joints)
    axes_world0 = [(jt.kind, _chop(R @ jt.axis)) for jt, R in zip(joints, orient, strict=True)]
    rev = [a for k, a in axes_world0 if k != "prismatic"]
    n = rev[0] if rev else None
    planar = (
        n is not None
        and all(abs(abs(float(a @ n)) - 1) < 1e-12 for a in rev)
        and all(abs(float(a @ n)) < 1e-12 for k, a in axes_world0 if k == "prismatic")
    )
    g_world = np.array([0.0, 0.0, -1.0])
    if planar:
        assert n is not None  # planar requires n is not None
        up = np.array([0.0, 0.0, 1.0]) - n * n[2]
        if np.linalg.norm(up) < 1e-9:  # the plane is horizontal
            up = np.array([0.0, 1.0, 0.0]) - n * n[1]
        e2 = up / np.linalg.norm(up)
        e1 = np.cross(e2, n)
        basis = (e1, e2)

    # ---- lengths: every offset's nonzero components, parameters named after the link
    lengths = _Lengths(taken)
    normal = n if planar else None
    offsets = []
    for index, jt in enumerate(joints):
        parent = chain[0].parent if index == 0 else bodies[index - 1].name
        frame = np.eye(3) if index == 0 else orient[index - 1]
        what = f"{jt.name}'s origin in link {parent}'s frame"
        offsets.append(lengths.vector(jt.origin[:3, 3], "l_" + parent, what, frame, normal))
    if planar:
        assert n is not None  # planar requires n is not None
        places = _planar_kinematics(joints, q, offsets, orient, n, basis)
    else:
        frames = _spatial_kinematics(joints, q, offsets)

    # ---- the model's parts
    params: dict[str, str] = {}
    param_notes: dict[str, str] = {}
    body_out: dict[str, dict] = {}
    V = sp.Integer(0)
    gsym = sp.Symbol("g", real=True)
    taken.add("g")
    used: set[sp.Symbol] = set()
    for body in bodies:
        if body.mass <= 0:
            continue
        stem = identifier(body.name, taken)
        taken.discard(stem)
        mname = identifier("m_" + stem, taken)
        params[mname] = number(body.mass)
        param_notes[mname] = f"kg, link {' + '.join(body.links)}"
        entry: dict = {"mass": mname}
        lc = lengths.vector(
            body.com,
            "lc_" + body.name,
            f"the centre of mass of {stem} in its frame",
            orient[body.joint],
            normal,
        )
        if planar:
            at, theta = places[body.joint]
            turned = _rot2(theta, _project(basis, orient[body.joint], lc))
            com = [_simplify(c) for c in _add2(at, turned)]
            down = [float(b @ g_world) for b in basis]
            V = V - body.mass * 9.81 * (down[0] * com[0] + down[1] * com[1])
            used |= set().union(*(c.free_symbols for c in com))
            entry["com"] = [expr(c) for c in com]
            Rn = orient[body.joint]
            izz = float(n @ Rn @ body.inertia @ Rn.T @ n)
            if izz > 1e-15 * max(1.0, body.mass):
                iname = identifier("I_" + stem, taken)
                params[iname] = number(izz)
                param_notes[iname] = "kg m^2, about the centre of mass, about the plane normal"
                entry["inertia"] = iname
                entry["angle"] = expr(theta)
        else:
            Rw, pw = frames[body.joint]
            com_w = (pw + Rw * lc).applyfunc(_simplify)
            V = V + body.mass * 9.81 * com_w[2]
            used |= com_w.free_symbols
            entry["com"] = [expr(c) for c in com_w]
            if np.any(np.abs(body.inertia) > 1e-15):
                rows = []
                for ia in range(3):
                    row = []
                    for ib in range(3):
                        iv = float(body.inertia[ia, ib])
                        if abs(iv) <= 1e-15:
                            row.append("0")
                            continue
                        key = "xyz"[min(ia, ib)] + "xyz"[max(ia, ib)]
                        iname = f"I_{stem}_{key}"
                        if iname not in params:
                            iname = identifier(iname, taken)
                            params[iname] = number(iv)
                            param_notes[iname] = "kg m^2, about the centre of mass, link axes"
                        row.append(iname)
                    rows.append(row)
                entry["inertia"] = rows
                entry["rotation"] = _rotation_list(joints[: body.joint + 1], q[: body.joint + 1])
        body_out[stem] = entry
    for lname, lvalue in lengths.values.items():
        if sp.Symbol(lname, real=True) in used:
            params[lname] = number(lvalue)
            param_notes[lname] = lengths.notes[lname]
    V = V.subs({sp.Symbol(lname, real=True): lv for lname, lv in lengths.values.items()})
    if not body_out:
        raise ModelError(path, 0, "robot", "no link after the first moving joint has mass")

    # ---- inputs, forces, limits
    inputs: list[tuple[str, _Joint]] = []
    forces: dict[str, str] = {}
    limits: dict[str, float | None] = {}
    for jt in joints:
        terms = []
        if jt.name in chosen:
            u = identifier(("tau_" if jt.kind != "prismatic" else "f_") + jt.coord, taken)
            inputs.append((u, jt))
            terms.append(u)
            limits[u] = jt.effort if jt.effort > 0 else limit
        if jt.damping:
            b = identifier("b_" + jt.coord, taken)
            params[b] = number(jt.damping)
            param_notes[b] = f"N {'m ' if jt.kind != 'prismatic' else ''}s, viscous damping"
            terms.append(f"-{b}*{jt.coord}_dot")
        if jt.friction:
            c = identifier("cf_" + jt.coord, taken)
            params[c] = number(jt.friction)
            param_notes[c] = f"N{' m' if jt.kind != 'prismatic' else ''}, Coulomb friction"
            terms.append(f"-{c}*sign({jt.coord}_dot)")
        if terms:
            text_f = terms[0]
            for t in terms[1:]:
                text_f += " - " + t[1:]
            forces[jt.coord] = text_f

    # ---- equilibria
    equilibria = _equilibria(path, joints, q, V, inputs)

    robot_name = (
        model_name(name, "<command line>")
        if name
        else identifier(robot.name or Path(path).stem, set())
    )
    out = []
    out.append(
        comment_block(
            [
                f"Imported from the URDF {Path(path).name} by `modelgen import urdf` "
                "(docs/importers.md).",
                *HEADER,
            ]
        )
    )
    out.append(f"name: {robot_name}\n")
    description = (
        f"{robot.name} from {Path(path).name}: "
        + ("planar" if planar else "spatial")
        + " serial chain of "
        + ", ".join(f"{jt.name} ({jt.kind})" for jt in joints)
        + "."
    )
    out.append(f"description: {quoted(description)}\n")
    out.append(f"coordinates: {flow([jt.coord for jt in joints])}\n")
    if inputs:
        out.append(f"inputs: {flow([u for u, _ in inputs])}\n")
    out.append("parameters:\n")
    out.append(parameter_lines(params, param_notes))
    out.append("  g: 9.81    # m/s^2\n")
    if planar:
        assert n is not None  # planar requires n is not None
        gv = [expr(_simplify(float(b @ g_world) * gsym)) for b in basis]
        out.append(f"gravity: {flow(gv)}\n")
        out.append(
            f"# plane: e1 = {_vec(basis[0])}, e2 = {_vec(basis[1])} of the URDF world; "
            f"angles positive about n = {_vec(n)}\n"
        )
    else:
        out.append("gravity: [0, 0, -g]\n")
    out.append("bodies:\n")
    for bname, entry in body_out.items():
        out.append(f"  {bname}:\n")
        out.append(f"    mass: {entry['mass']}\n")
        out.append(f"    com: {flow(entry['com'])}\n")
        if "inertia" in entry:
            if isinstance(entry["inertia"], list):
                out.append("    inertia: [" + ", ".join(flow(r) for r in entry["inertia"]) + "]\n")
                out.append(
                    "    rotation: ["
                    + ", ".join(f"[{a}, {scalar(ang)}]" for a, ang in entry["rotation"])
                    + "]\n"
                )
            else:
                out.append(f"    inertia: {entry['inertia']}\n")
                out.append(f"    angle: {scalar(entry['angle'])}\n")
    if forces:
        out.append("forces:\n")
        for k, v in forces.items():
            out.append(f"  {k}: {scalar(v)}\n")
    out.append("equilibria:\n")
    for ename, values in equilibria.items():
        eq_text = ", ".join(f"{k}: {scalar(v)}" for k, v in values.items())
        out.append(f"  {ename}: {{{eq_text}}}\n")
    balance = (
        balance_design(len(joints), list(limits.values()))
        if inputs and "upright" in equilibria
        else None
    )
    out.append(travel_section({jt.coord: jt.travel for jt in joints if jt.travel is not None}))
    out.append(control_section(control, limits, balance))
    return "".join(out)


@dataclass
class _Lengths:
    """The length parameters: each nonzero component of an offset, by magnitude (its sign in
    the expression), named after the link whose frame it lies in."""

    taken: set[str]
    values: dict[str, float] = field(default_factory=dict)
    notes: dict[str, str] = field(default_factory=dict)

    def vector(
        self, v: np.ndarray, stem: str, what: str, R: np.ndarray, n: np.ndarray | None
    ) -> sp.Matrix:
        """The offset ``v`` (3, numeric, in a frame of orientation ``R`` at q = 0) as a vector
        of signed parameter symbols; with a plane normal ``n``, a component along n is out of
        the plane and dropped."""
        v = _chop(v)
        if n is not None:
            v[[abs(abs(float(R[:, i] @ n)) - 1) < 1e-12 for i in range(3)]] = 0.0
        nonzero = [i for i in range(3) if v[i] != 0]
        out = [sp.Integer(0)] * 3
        for i in nonzero:
            axis = "xyz"[i]
            name = identifier(stem if len(nonzero) == 1 else f"{stem}_{axis}", self.taken)
            self.values[name] = abs(float(v[i]))
            self.notes[name] = f"m, {what}, along {'-' if v[i] < 0 else '+'}{axis}"
            sym = sp.Symbol(name, real=True)
            out[i] = sym if v[i] > 0 else -sym
        return sp.Matrix(out)


def _orientations(joints: list[_Joint]) -> list[np.ndarray]:
    """The orientation at q = 0 of every moving joint's frame (its child link's frame)."""
    R, out = np.eye(3), []
    for jt in joints:
        R = R @ jt.origin[:3, :3]
        out.append(R)
    return out


def _project(basis: Sequence[np.ndarray], R: np.ndarray, v: sp.Matrix) -> list[sp.Expr]:
    """The in-plane components (e1, e2) of ``R v``."""
    rows = _chop(np.array([b @ R for b in basis]))
    return [sum((float(r[j]) * v[j] for j in range(3) if r[j] != 0), sp.Integer(0)) for r in rows]


def _add2(a: list, b: list) -> list:
    """The sum of two in-plane vectors."""
    return [a[0] + b[0], a[1] + b[1]]


def _rot2(theta: sp.Expr, ab: list[sp.Expr]) -> list[sp.Expr]:
    """The in-plane vector ``ab`` turned by ``theta`` about the plane's normal."""
    a, b = ab
    if theta == 0:
        return [a, b]
    return [a * sp.cos(theta) - b * sp.sin(theta), a * sp.sin(theta) + b * sp.cos(theta)]


def _planar_kinematics(
    joints: list[_Joint],
    q: list[sp.Symbol],
    offsets: list[sp.Matrix],
    orient: list[np.ndarray],
    n: np.ndarray,
    basis: tuple[np.ndarray, np.ndarray],
) -> list[tuple[list[sp.Expr], sp.Expr]]:
    """Per moving joint, its child frame's origin in the plane and its angle about ``n``: the
    frame turns about n by the signed sum of the revolute joints before it (their axes are
    +-n), on top of its orientation at q = 0."""
    theta: sp.Expr = sp.Integer(0)
    origin: list = [sp.Integer(0), sp.Integer(0)]
    R = np.eye(3)
    out = []
    for jt, qk, off, Rk in zip(joints, q, offsets, orient, strict=True):
        origin = _add2(origin, _rot2(theta, _project(basis, R, off)))
        R = Rk
        if jt.kind == "prismatic":
            step = _rot2(theta, [c * qk for c in _project(basis, R, sp.Matrix(jt.axis))])
            origin = _add2(origin, step)
        else:
            theta = theta + (1 if float((R @ jt.axis) @ n) > 0 else -1) * qk
        out.append(([sp.expand(o) for o in origin], theta))
    return out


def _spatial_kinematics(
    joints: list[_Joint], q: list[sp.Symbol], offsets: list[sp.Matrix]
) -> list[tuple[sp.Matrix, sp.Matrix]]:
    """Per moving joint, its child frame's rotation and origin in the world, symbolic."""
    Rw, pw = sp.eye(3), sp.zeros(3, 1)
    frames = []
    for jt, qi, po in zip(joints, q, offsets, strict=True):
        Ro = sp.Matrix(jt.origin[:3, :3]).applyfunc(sp.Float)
        pw = pw + Rw * po
        Rw = Rw * Ro
        if jt.kind == "prismatic":
            pw = pw + Rw * sp.Matrix(jt.axis) * qi
        else:
            Rw = Rw * _rot(jt.axis, qi)
        Rw, pw = _chopm(Rw.applyfunc(sp.expand)), _chopm(pw.applyfunc(sp.expand))
        frames.append((Rw, pw))
    return frames


def _vec(v: Sequence[float] | np.ndarray) -> str:
    return "(" + ", ".join(number(round(float(x), 12) + 0.0) for x in v) + ")"


_ELEMENTARY = {"x": np.array([1.0, 0, 0]), "y": np.array([0, 1.0, 0]), "z": np.array([0, 0, 1.0])}


def _euler(R: np.ndarray) -> list[tuple[str, float]]:
    """R = Rz(a) Ry(b) Rx(c) as [[z, a], [y, b], [x, c]], zero angles dropped."""
    from scipy.spatial.transform import Rotation

    if np.allclose(R, np.eye(3), atol=1e-15):
        return []
    a, b, c = Rotation.from_matrix(R).as_euler("ZYX")
    return [(ax, float(v)) for ax, v in zip("zyx", (a, b, c), strict=True) if abs(v) > 1e-15]


def _align(axis: np.ndarray) -> np.ndarray:
    """A rotation A with A e_x = axis."""
    from scipy.spatial.transform import Rotation

    x = np.array([1.0, 0, 0])
    v = np.cross(x, axis)
    s, c = np.linalg.norm(v), float(x @ axis)
    if s < 1e-15:
        return np.eye(3) if c > 0 else np.diag([-1.0, -1.0, 1.0])
    return Rotation.from_rotvec(v / s * math.atan2(s, c)).as_matrix()


def _rotation_list(joints: list[_Joint], q: list[sp.Symbol]) -> list[tuple[str, str]]:
    """The body-to-world rotation as the model file's [axis, angle] product."""
    out: list[tuple[str, str]] = []
    pending = np.eye(3)
    for jt, qi in zip(joints, q, strict=True):
        pending = pending @ jt.origin[:3, :3]
        if jt.kind == "prismatic":
            continue
        elem = next((k for k, e in _ELEMENTARY.items() if abs(abs(e @ jt.axis) - 1) < 1e-15), None)
        if elem is not None:
            sign = 1 if _ELEMENTARY[elem] @ jt.axis > 0 else -1
            out += [(a, number(v)) for a, v in _euler(pending)]
            out.append((elem, qi.name if sign > 0 else f"-{qi.name}"))
            pending = np.eye(3)
        else:
            A = _align(jt.axis)
            out += [(a, number(v)) for a, v in _euler(pending @ A)]
            out.append(("x", qi.name))
            pending = A.T
    out += [(a, number(v)) for a, v in _euler(pending)]
    return out


def _largest(a: np.ndarray) -> float:
    """The largest magnitude in ``a``; 0 when it is empty (a chain of prismatic joints only)."""
    return float(np.max(np.abs(a))) if np.size(a) else 0.0


def _equilibria(
    path: str,
    joints: list[_Joint],
    q: list[sp.Symbol],
    V: sp.Expr,
    inputs: list[tuple[str, _Joint]],
) -> dict[str, dict[str, str]]:
    """down / upright: see the module docstring."""
    rev = [i for i, jt in enumerate(joints) if jt.kind != "prismatic"]
    grad = [sp.diff(V, qi) for qi in q]
    fV = sp.lambdify(q, V, "numpy")
    fg = sp.lambdify(q, grad, "numpy")
    fH = sp.lambdify(q, sp.hessian(V, q), "numpy")
    scale = max(
        1e-300,
        max(
            abs(float(np.max(np.abs(np.array(fg(*x), float)))))
            for x in [np.full(len(q), 0.7), np.full(len(q), -1.3)]
        ),
    )
    if len(rev) > MAX_COMBINATIONS_JOINTS:
        raise ModelError(path, 0, "robot", f"more than {MAX_COMBINATIONS_JOINTS} revolute joints")
    combos = []
    for bits in itertools.product((0.0, math.pi), repeat=len(rev)):
        x = np.zeros(len(q))
        x[rev] = bits
        combos.append((float(fV(*x)), x))
    energies = [v for v, _ in combos]
    flat = max(energies) - min(energies) <= 1e-12 * max(1.0, max(abs(v) for v in energies))
    picks = {"down": min(combos, key=lambda c: c[0])[1]}
    if not flat:
        picks["upright"] = max(combos, key=lambda c: c[0])[1]
    out: dict[str, dict[str, str]] = {}
    for name, x in picks.items():
        x = x.copy()
        for _ in range(50):
            gr = np.array(fg(*x), float)[rev]
            if _largest(gr) <= 1e-15 * scale:
                break
            H = np.array(fH(*x), float)[np.ix_(rev, rev)]
            x[rev] -= np.linalg.lstsq(H, gr, rcond=None)[0]
        gr = np.array(fg(*x), float)
        if _largest(gr[rev]) > 1e-12 * scale or _largest(x - picks[name]) > 0.5:
            raise ModelError(path, 0, "robot", f"no {name} equilibrium near the 0/pi configuration")
        values: dict[str, str] = {}
        for i in rev:
            if abs(x[i]) > 1e-15:
                v = x[i]
                values[joints[i].coord] = "pi" if v == math.pi else number(v)
        for i, jt in enumerate(joints):
            if jt.kind == "prismatic" and abs(gr[i]) > 1e-12 * scale:
                u = next((u for u, j in inputs if j is jt), None)
                if u is None:
                    raise ModelError(
                        path,
                        jt.line,
                        f"joint {jt.name}",
                        "gravity moves this prismatic joint and no input holds it: no equilibrium",
                    )
                values[u] = number(gr[i])
        out[name] = values
    return out
