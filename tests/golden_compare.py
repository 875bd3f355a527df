"""Compare a committed generated file with a regenerated one: exact in structure, tolerant in
the numbers that come out of numerical design.

The designed numbers (gains, Riccati solutions, discretised matrices, eigenvalues) move in their
last digits with every build of LAPACK, numpy, scipy and python-control. Everything else (names,
code, comments, the order of statements, integers, the count of numbers) must match exactly.

* ``.json`` files are parsed and compared as trees: same keys, same lengths, same strings; each
  number within :data:`RTOL` of the largest magnitude in its innermost list (a matrix row, an
  eigenvalue's ``[re, im]`` pair), so that a part that is rounding noise beside a large one may
  move.
* Other files are compared line by line: the text between the numbers exactly, each number within
  :data:`RTOL` of the largest magnitude on its line.

In both, two numbers within :data:`ATOL` of each other agree (rounding noise about zero).
"""

from __future__ import annotations

import json
import re

#: relative precision at which designed numbers must agree
RTOL = 1e-6
#: below this magnitude a difference is rounding noise whatever the scale (a replay's residual
#: cost of 1e-15 moves in its sixth digit with the order of a sum)
ATOL = 1e-12

# a numeric literal (C's float suffix or an imaginary unit allowed) that is not part of a name
# (``q1``, ``PENDUBOT_NX``) or of a hash
NUMBER = re.compile(r"(?<![\w.])[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?[fj]?(?![\w.])")


def _close(a: float, b: float, scale: float) -> bool:
    return abs(a - b) <= max(RTOL * max(scale, abs(a), abs(b)), ATOL)


def _split(line: str) -> tuple[list[str], list[str]]:
    """A line's text between numbers, and its numbers as written."""
    return NUMBER.split(line), NUMBER.findall(line)


def _numbers_match(old: list[str], new: list[str]) -> str | None:
    """None, or what differs, between two lists of numbers printed on one line or in one list."""
    a, b = [float(v.rstrip("fj")) for v in old], [float(v.rstrip("fj")) for v in new]
    scale = max((abs(v) for v in a + b), default=0.0)
    for x, y, sx, sy in zip(a, b, old, new, strict=True):
        is_int = not any(c in s for s in (sx, sy) for c in ".eE")
        if (x != y) if is_int else not _close(x, y, scale):
            return f"{sx} != {sy} (relative to {scale:.3g}, tolerance {RTOL:g})"
    return None


def compare_text(old: str, new: str) -> str | None:
    """None when ``new`` matches ``old``; else the first difference, located by line."""
    a, b = old.split("\n"), new.split("\n")
    for i, (la, lb) in enumerate(zip(a, b, strict=False), start=1):
        if la == lb:
            continue
        (ta, na), (tb, nb) = _split(la), _split(lb)
        if ta != tb or len(na) != len(nb):
            return f"line {i} differs in text:\n- {la}\n+ {lb}"
        if why := _numbers_match(na, nb):
            return f"line {i}: {why}:\n- {la}\n+ {lb}"
    if len(a) != len(b):
        return f"{len(a)} lines committed, {len(b)} regenerated"
    return None


def _compare_tree(old, new, where: str) -> str | None:
    if isinstance(old, dict) and isinstance(new, dict):
        if list(old) != list(new):
            return f"{where}: keys {list(old)} != {list(new)}"
        for k in old:
            if why := _compare_tree(old[k], new[k], f"{where}.{k}"):
                return why
        return None
    if isinstance(old, list) and isinstance(new, list):
        if len(old) != len(new):
            return f"{where}: {len(old)} entries committed, {len(new)} regenerated"
        nums = [isinstance(v, float | int) and not isinstance(v, bool) for v in old + new]
        if nums and all(nums):
            why = _numbers_match([repr(v) for v in old], [repr(v) for v in new])
            return f"{where}: {why}" if why else None
        for i, (x, y) in enumerate(zip(old, new, strict=True)):
            if why := _compare_tree(x, y, f"{where}[{i}]"):
                return why
        return None
    if (
        isinstance(old, float | int)
        and isinstance(new, float | int)
        and not isinstance(old, bool)
        and not isinstance(new, bool)
    ):
        why = _numbers_match([repr(old)], [repr(new)])
        return f"{where}: {why}" if why else None
    if type(old) is not type(new) or old != new:
        return f"{where}: {old!r} != {new!r}"
    return None


def compare_file(name: str, old: str, new: str) -> str | None:
    """None when the regenerated ``new`` matches the committed ``old`` of file ``name``."""
    if name.endswith(".json"):
        return _compare_tree(json.loads(old), json.loads(new), name)
    return compare_text(old, new)
