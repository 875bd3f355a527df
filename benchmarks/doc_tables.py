"""The benchmark tables of README.md and docs/*.md, rendered from their results files.

A table copied from a results file stands between two markers::

    <!-- table: benchmarks/results/codegen.md#2 | model | modelgen all | target <= 0.7 -->
    | model | modelgen all | target <= 0.7 |
    |---|---|---|
    | pendubot | 333 | met |
    <!-- end table -->

``PATH#N`` is the N-th table (from 1) of the results file ``PATH`` (relative to the repository
root); the column headers after it, each after a ``|``, choose and order its columns (all of
them, as they are, when none is given). What stands between the markers is exactly what
`render` makes of the results file: ``python benchmarks/regenerate.py tables`` writes it,
``tests/test_doc_tables.py`` fails when a document disagrees with its results file.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: the documents whose marked tables are rendered
DOCUMENTS = (ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")))
#: the command that rewrites every marked table from its results file
COMMAND = "python3 benchmarks/regenerate.py tables"

_OPEN = re.compile(r"^<!-- table: (?P<spec>.+?) -->$")
_CLOSE = "<!-- end table -->"
_CELL_SPLIT = re.compile(r"(?<!\\)\|")


class TableError(ValueError):
    """A marker that names no table, a column the table lacks, or markers that do not pair."""


@dataclass(frozen=True)
class Spec:
    """What a marker asks for: a results file, its table number, the columns (None: all)."""

    source: str
    number: int
    columns: tuple[str, ...] | None

    @classmethod
    def parse(cls, text: str) -> Spec:
        """``PATH#N`` then optional ``| header`` items, as written in the opening marker."""
        head, *columns = (c.strip() for c in _CELL_SPLIT.split(text))
        source, sep, number = head.partition("#")
        if not sep or not number.isdigit() or int(number) < 1:
            raise TableError(f"{text!r}: expected PATH#N (the N-th table of PATH, from 1)")
        return cls(source.strip(), int(number), tuple(columns) or None)


@dataclass(frozen=True)
class Block:
    """One marked table of a document: its spec and the lines between its markers."""

    spec: Spec
    line: int  # of the opening marker, from 1
    start: int  # index of the first line after the opening marker
    end: int  # index of the closing marker


def cells(row: str) -> list[str]:
    """The cells of a table row ``| a | b |``, stripped (an escaped ``\\|`` stays in its cell)."""
    parts = _CELL_SPLIT.split(row.strip())
    return [p.strip() for p in parts[1:-1]]


def tables(text: str) -> list[list[str]]:
    """The tables of a markdown text, in order; each the list of its lines (header first)."""
    found: list[list[str]] = []
    current: list[str] = []
    for line in [*text.splitlines(), ""]:
        if line.startswith("|"):
            current.append(line)
        elif current:
            found.append(current)
            current = []
    return found


def select(lines: list[str], columns: tuple[str, ...], where: str) -> list[str]:
    """The table ``lines`` with only ``columns`` (by header, in that order)."""
    header = cells(lines[0])
    missing = [c for c in columns if c not in header]
    if missing:
        raise TableError(f"{where}: no column {missing} (its columns: {header})")
    index = [header.index(c) for c in columns]
    rows = [[cells(row)[i] for i in index] for row in lines]
    # the delimiter row as markdown writes it (|---|---:|), the others with a space each side
    return [
        "|" + "|".join(r) + "|" if n == 1 else "| " + " | ".join(r) + " |"
        for n, r in enumerate(rows)
    ]


def render(spec: Spec, root: Path = ROOT) -> list[str]:
    """The lines of the table ``spec`` asks for, from its results file under ``root``."""
    path = root / spec.source
    if not path.is_file():
        raise TableError(f"{spec.source}: no such results file")
    found = tables(path.read_text())
    if spec.number > len(found):
        raise TableError(f"{spec.source}#{spec.number}: the file has {len(found)} tables")
    lines = found[spec.number - 1]
    where = f"{spec.source}#{spec.number}"
    return lines if spec.columns is None else select(lines, spec.columns, where)


def blocks(lines: list[str], name: str) -> list[Block]:
    """The marked tables of a document's ``lines`` (``name`` for the messages)."""
    found: list[Block] = []
    opened: tuple[Spec, int] | None = None
    for i, line in enumerate(lines):
        if m := _OPEN.match(line):
            if opened is not None:
                raise TableError(f"{name}:{i + 1}: a table marker inside another")
            opened = (Spec.parse(m["spec"]), i)
        elif line == _CLOSE:
            if opened is None:
                raise TableError(f"{name}:{i + 1}: {_CLOSE} without its opening marker")
            found.append(Block(opened[0], opened[1] + 1, opened[1] + 1, i))
            opened = None
    if opened is not None:
        raise TableError(f"{name}:{opened[1] + 1}: a table marker without {_CLOSE}")
    return found


def rendered(text: str, name: str, root: Path = ROOT) -> str:
    """``text`` with every marked table rendered anew from its results file."""
    lines = text.splitlines()
    out: list[str] = []
    last = 0
    for b in blocks(lines, name):
        out += lines[last : b.start] + render(b.spec, root)
        last = b.end
    out += lines[last:]
    return "\n".join(out) + ("\n" if text.endswith("\n") else "")


def stale(path: Path, root: Path = ROOT) -> list[str]:
    """One line per marked table of ``path`` that differs from its results file."""
    name = path.relative_to(root).as_posix()
    lines = path.read_text().splitlines()
    return [
        f"{name}:{b.line}: the table differs from {b.spec.source}#{b.spec.number}"
        for b in blocks(lines, name)
        if lines[b.start : b.end] != render(b.spec, root)
    ]


def write(paths: tuple[Path, ...] = DOCUMENTS, root: Path = ROOT) -> list[Path]:
    """Render every marked table of ``paths`` in place; the documents that changed."""
    changed = []
    for path in paths:
        text = path.read_text()
        new = rendered(text, path.relative_to(root).as_posix(), root)
        if new != text:
            path.write_text(new)
            changed.append(path)
    return changed
