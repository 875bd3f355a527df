"""Write the model files of the importers: a small YAML emitter for the model-file shape.

Keys and names are identifiers; expressions are written plain when that is unambiguous YAML,
else double-quoted (a quoted scalar is still expression text to the model reader).
"""

from __future__ import annotations

import json
import re

import sympy as sp
from sympy.printing.str import StrPrinter

_PLAIN = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.+\-*/() ]*\Z")
_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
#: names a model file may not declare (docs/model-format.md, Names) or that would mislead
RESERVED = frozenset(
    "auto break case char const continue default do double else enum extern float for goto if "
    "inline int long register restrict return short signed sizeof static struct switch typedef "
    "union unsigned void volatile while _Bool _Complex _Imaginary and or not t pi "
    "E E_target T V cost sin cos tan asin acos atan sinh cosh tanh exp log sqrt abs sign atan2 "
    "min max wrap sat step".split()
)


def number(value: float) -> str:
    """A float as the shortest text that reads back to the same double."""
    value = float(value)
    if value == 0.0:
        return "0"
    if value == int(value) and abs(value) < 1e15:
        return str(int(value))
    return repr(value)


def expr(e) -> str:
    """A sympy expression (or number) as model-file expression text, numbers in full precision."""
    if isinstance(e, (int, float)):
        return number(e)
    e = sp.sympify(e)
    e = e.xreplace({f: sp.Integer(int(f)) for f in e.atoms(sp.Float) if float(f) == int(f)})
    return _Printer().doprint(e)


class _Printer(StrPrinter):
    """sympy's str printer, but every Float as the shortest text of its double (repr)."""

    def _print_Float(self, e):  # noqa: N802 - sympy's printer protocol
        return number(float(e))


def scalar(text: str) -> str:
    """``text`` as a YAML scalar that reads back as the same string (or number)."""
    if _PLAIN.match(text) and not text.strip().startswith("-") and ": " not in text:
        return text
    return json.dumps(text)


def flow(items) -> str:
    return "[" + ", ".join(scalar(str(i)) for i in items) + "]"


def identifier(raw: str, taken: set[str], prefix: str = "") -> str:
    """A C identifier from a URDF name (non-identifier characters become ``_``), unique in
    ``taken`` (which it joins), never a reserved word."""
    name = prefix + re.sub(r"[^A-Za-z0-9_]", "_", raw)
    if not _IDENT.match(name) or name in RESERVED:
        name = "n_" + name
    base, i = name, 2
    while name in taken or name.endswith("_dot") and name[:-4] in taken:
        name = f"{base}_{i}"
        i += 1
    taken.add(name)
    return name


def comment_block(lines: list[str]) -> str:
    return "".join(f"# {line}".rstrip() + "\n" for line in lines)
