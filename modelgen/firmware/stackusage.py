"""Stack use of compiled C from GCC's ``-fstack-usage`` (``.su``) and ``-fcallgraph-info=su``
(``.ci``) files: each function's own frame, and the worst case along a call tree."""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path


@dataclass
class StackBound:
    """Worst-case stack of a call tree from `worst_stack`.

    ``bytes`` is the largest sum of frames along ``path``; ``unknown`` lists callees
    without stack information (library code, ``__indirect_call``), not counted;
    ``dynamic`` lists functions whose frame is not static; ``cycle`` is a call
    cycle if one was found (the bound then ignores the back edge and is invalid).
    """

    bytes: int
    path: list[str]
    unknown: set[str] = field(default_factory=set)
    dynamic: set[str] = field(default_factory=set)
    cycle: list[str] = field(default_factory=list)


def read_su(out_dir: Path) -> dict[str, tuple[int, str]]:
    """Parse every ``*.su`` file in ``out_dir``: function -> (bytes, qualifier).

    The qualifier is GCC's ``static``, ``dynamic`` or ``dynamic,bounded``; a name
    found in several files keeps the largest frame.
    """
    frames: dict[str, tuple[int, str]] = {}
    for su in sorted(Path(out_dir).glob("*.su")):
        for line in su.read_text().splitlines():
            where, nbytes, qual = line.rsplit("\t", 2)
            func = where.rsplit(":", 1)[-1]
            if func not in frames or int(nbytes) > frames[func][0]:
                frames[func] = (int(nbytes), qual)
    return frames


def stack_usage(out_dir: Path, functions: Sequence[str] | None = None) -> dict[str, int]:
    """Own stack frame in bytes per function from the ``.su`` files (see `read_su`).

    Parameters
    ----------
    out_dir : Path
        Build directory of `build_arm` or `build_host` (with ``-fstack-usage``).
    functions : sequence of str, optional
        Restrict to these names; a missing one raises KeyError (it was inlined
        or not compiled).
    """
    frames = {f: b for f, (b, _q) in read_su(out_dir).items()}
    return frames if functions is None else {f: frames[f] for f in functions}


_CI_NODE = re.compile(r'node: \{ title: "([^"]+)" label: "([^"]*)"')
_CI_EDGE = re.compile(r'edge: \{ sourcename: "([^"]+)" targetname: "([^"]+)"')
_CI_BYTES = re.compile(r"\\n(\d+) bytes \(([^)]*)\)")


def worst_stack(out_dir: Path, root: str) -> StackBound:
    """Worst-case stack of ``root`` and its callees from GCC's ``.ci`` call graphs.

    Sums frames along the deepest call path of the graphs written by
    ``-fcallgraph-info=su`` (all ``*.ci`` files in ``out_dir``).  Callees without
    a frame size (library functions, indirect calls) count as 0 and are listed in
    ``unknown``; recursion is reported in ``cycle``.  Static functions appear
    as ``file.c:name`` in the graph; ``root`` may be given either way.
    """
    frames: dict[str, tuple[int, str]] = {}
    calls: dict[str, set[str]] = {}
    for ci in sorted(Path(out_dir).glob("*.ci")):
        text = ci.read_text()
        for title, label in _CI_NODE.findall(text):
            m = _CI_BYTES.search(label)
            if m:
                frames[title] = (int(m.group(1)), m.group(2))
        for src, dst in _CI_EDGE.findall(text):
            calls.setdefault(src, set()).add(dst)
    if root not in frames:
        root = next((t for t in frames if t.endswith(":" + root)), root)
    result = StackBound(0, [])
    memo: dict[str, tuple[int, list[str]]] = {}

    def visit(fn: str, active: list[str]) -> tuple[int, list[str]]:
        if fn in memo:
            return memo[fn]
        if fn not in frames:
            result.unknown.add(fn)
            return 0, [fn]
        own, qual = frames[fn]
        if qual != "static":
            result.dynamic.add(fn)
        best: tuple[int, list[str]] = (0, [])
        for callee in sorted(calls.get(fn, ())):
            if callee in active:
                result.cycle = result.cycle or active[active.index(callee) :] + [callee]
                continue
            best = max(best, visit(callee, active + [callee]), key=lambda t: t[0])
        memo[fn] = (own + best[0], [fn, *best[1]])
        return memo[fn]

    result.bytes, result.path = visit(root, [root])
    return result
