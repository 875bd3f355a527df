"""The numbers of a URDF checked before anything reads them (docs/importers.md, Refusals), and
the names and links its chain is made of.

Every numeric attribute the URDF format defines (:data:`ATTRIBUTES`) is read here from the
parsed XML, with the line of its element: it must be the count of decimal numbers its element
takes, each finite, within :data:`modelgen.importers.writer.MAX_MAGNITUDE`, and signed as the
physics says (a mass, a damping, a friction, an effort or velocity limit, a size not negative;
a ``<limit>``'s lower not above its upper); an ``<inertia>`` must be a possible rigid body's:
its principal moments not negative and each at most the sum of the other two. A refusal is
``error: FILE:LINE: ELEMENT/ATTR: what is wrong``, ELEMENT the link or joint it belongs to.
"""

from __future__ import annotations

import re
from typing import Any, TypeAlias

import numpy as np

from ..errors import ModelError
from .writer import number_problem

#: an element of lxml's parse (``lxml.etree._Element``; lxml ships no types)
Element: TypeAlias = Any

#: a decimal number as the URDF writes one (no ``nan``, ``inf``, ``1_0`` or hex)
DECIMAL = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?\Z")

#: (element tag, attribute) -> (how many numbers, their sign: any | nonnegative)
ATTRIBUTES: dict[tuple[str, str], tuple[int, str]] = {
    ("origin", "xyz"): (3, "any"),
    ("origin", "rpy"): (3, "any"),
    ("axis", "xyz"): (3, "any"),
    ("mass", "value"): (1, "nonnegative"),
    **{("inertia", k): (1, "any") for k in ("ixy", "ixz", "iyz")},
    **{("inertia", k): (1, "nonnegative") for k in ("ixx", "iyy", "izz")},
    ("limit", "lower"): (1, "any"),
    ("limit", "upper"): (1, "any"),
    ("limit", "effort"): (1, "nonnegative"),
    ("limit", "velocity"): (1, "nonnegative"),
    ("dynamics", "damping"): (1, "nonnegative"),
    ("dynamics", "friction"): (1, "nonnegative"),
    ("safety_controller", "soft_lower_limit"): (1, "any"),
    ("safety_controller", "soft_upper_limit"): (1, "any"),
    ("safety_controller", "k_position"): (1, "any"),
    ("safety_controller", "k_velocity"): (1, "nonnegative"),
    ("calibration", "rising"): (1, "any"),
    ("calibration", "falling"): (1, "any"),
    ("mimic", "multiplier"): (1, "any"),
    ("mimic", "offset"): (1, "any"),
    ("box", "size"): (3, "nonnegative"),
    ("cylinder", "radius"): (1, "nonnegative"),
    ("cylinder", "length"): (1, "nonnegative"),
    ("sphere", "radius"): (1, "nonnegative"),
    ("mesh", "scale"): (3, "any"),
    ("color", "rgba"): (4, "nonnegative"),
}
#: the components of an ``<inertia>``
INERTIA = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
#: how far (relative to the largest principal moment) rounding may take an inertia past a bound
INERTIA_TOLERANCE = 1e-9


def check_structure(path: str, root: Element) -> None:
    """Refuse a ``<link>`` or ``<joint>`` of the robot without its name, a joint without its
    type or without one ``<parent link>`` and one ``<child link>``.

    Raises
    ------
    ModelError
        At the line of the element.
    """
    for el in root.findall("link") + root.findall("joint"):
        _required(path, el, "name")
    for joint in root.findall("joint"):
        _required(path, joint, "type")
        for tag in ("parent", "child"):
            found = joint.findall(tag)
            if len(found) != 1:
                raise ModelError(
                    path,
                    joint.sourceline or 0,
                    where(joint),
                    f"needs one <{tag}>, has {len(found)}",
                )
            _required(path, found[0], "link")


def _required(path: str, el: Element, attr: str) -> None:
    if el.get(attr) is None:
        raise ModelError(path, el.sourceline or 0, where(el, attr), "missing")


def check_numbers(path: str, root: Element) -> None:
    """Refuse the first number of the URDF (lxml ``root``) that is not what its attribute takes.

    Parameters
    ----------
    path : str
        The file, for the messages.
    root : lxml.etree._Element
        The parsed ``<robot>``.

    Raises
    ------
    ModelError
        At the line of the element, naming its link or joint and the attribute.
    """
    for el in root.iter():
        if not isinstance(el.tag, str):
            continue
        values = {}
        for attr, text in el.attrib.items():
            rule = ATTRIBUTES.get((el.tag, attr))
            if rule is not None:
                values[attr] = _numbers(path, el, attr, text, *rule)
        if el.tag == "limit":
            _check_range(path, el, values)
        if el.tag == "inertia":
            _check_inertia(path, el, values)


def where(el: Element, attr: str | None = None) -> str:
    """``KIND NAME/child/.../ATTR``: the element's nearest link or joint, the path from it."""
    parts = [] if attr is None else [attr]
    node = el
    while node is not None and node.tag not in ("link", "joint", "robot", "transmission"):
        parts.append(node.tag)
        node = node.getparent()
    head = "robot" if node is None else node.tag
    if node is not None and node.get("name") is not None:
        head += " " + node.get("name")
    return "/".join([head, *reversed(parts)])


def _numbers(path: str, el: Element, attr: str, text: str, count: int, sign: str) -> list[float]:
    line = el.sourceline or 0
    key = where(el, attr)
    words = text.split()
    if len(words) != count:
        raise ModelError(path, line, key, f"{text!r}: expected {count} number{'s' * (count > 1)}")
    out = []
    for word in words:
        if not DECIMAL.match(word):
            try:
                value = float(word)
            except ValueError:
                value = None
            what = "not a finite number" if value is not None else "not a number"
            raise ModelError(path, line, key, f"{word}: {what}")
        value = float(word)
        problem = number_problem(value, sign)
        if problem:
            raise ModelError(path, line, key, f"{word}: {problem}")
        out.append(value)
    return out


def _check_range(path: str, el: Element, values: dict[str, list[float]]) -> None:
    if "lower" in values and "upper" in values and values["lower"][0] > values["upper"][0]:
        raise ModelError(
            path,
            el.sourceline or 0,
            where(el, "lower"),
            f"{el.get('lower')} is above upper {el.get('upper')}",
        )


def _check_inertia(path: str, el: Element, values: dict[str, list[float]]) -> None:
    """An inertia tensor a rigid body can have: principal moments >= 0, triangle inequality."""
    if set(values) != set(INERTIA):
        missing = [k for k in INERTIA if k not in values]
        raise ModelError(path, el.sourceline or 0, where(el), f"missing {', '.join(missing)}")
    v = {k: values[k][0] for k in INERTIA}
    tensor = np.array(
        [
            [v["ixx"], v["ixy"], v["ixz"]],
            [v["ixy"], v["iyy"], v["iyz"]],
            [v["ixz"], v["iyz"], v["izz"]],
        ]
    )
    moments = np.linalg.eigvalsh(tensor)
    slack = INERTIA_TOLERANCE * float(np.abs(moments).max())
    described = ", ".join(f"{m:.6g}" for m in moments)
    if moments[0] < -slack:
        raise ModelError(
            path,
            el.sourceline or 0,
            where(el),
            f"not positive semi-definite (principal moments {described})",
        )
    if moments[2] > moments[0] + moments[1] + slack:
        raise ModelError(
            path,
            el.sourceline or 0,
            where(el),
            f"principal moments {described}: the largest exceeds the sum of the other two, "
            "which no rigid body has (triangle inequality)",
        )
