"""View-models -> C text, through one strict Jinja2 environment.

The templates live in the top-level ``templates/`` folder, shipped inside the wheel (see
:mod:`modelgen.resources`). A user may put a folder of their own in front of them (``derive
--templates DIR``): a template found there replaces the shipped one of the same name. Templates
only loop over the view-models of :mod:`modelgen.codegen.lower`.
"""

from __future__ import annotations

import itertools
import math
import re
from pathlib import Path

import jinja2

from ..pipeline import Built
from ..resources import templates_dir
from . import SCALAR
from .lower import (
    lower_controller,
    lower_estimator,
    lower_header,
    lower_model,
    lower_trajectory,
)
from .printing import CBlock, c_literal


def _mentioning(block: CBlock, name: str) -> bool:
    """Whether any right-hand side of ``block`` reads the C variable ``name``."""
    pat = re.compile(rf"\b{re.escape(name)}\b")
    return any(pat.search(a.rhs) for a in block.temporaries + block.outputs)


def environment(templates: Path | None = None) -> jinja2.Environment:
    """The one Jinja environment: strict undefined, trimmed blocks, no autoescape.

    Parameters
    ----------
    templates : Path, optional
        A folder searched before the shipped templates (a user's customised copies).
    """
    search = ([str(templates)] if templates is not None else []) + [str(templates_dir())]
    env = jinja2.Environment(
        loader=jinja2.FileSystemLoader(search),
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
        keep_trailing_newline=True,
        autoescape=False,
    )
    env.tests["mentioning"] = _mentioning
    return env


#: longest line the generated C aims for
LINE_LENGTH = 100
_SIGNATURE = re.compile(r"[A-Za-z_][\w \*]*\b\w+\(")


def _wrap_signature(line: str) -> str:
    """A function declaration or definition longer than LINE_LENGTH, its parameters broken at
    ``, `` and aligned after the opening parenthesis (as clang-format's AlignAfterOpenBracket)."""
    m = _SIGNATURE.match(line)
    if len(line) <= LINE_LENGTH or m is None or "=" in line:
        return line
    head, params = line[: m.end()], line[m.end() :].split(", ")
    indent = " " * len(head)
    lines, cur = [], head + params[0]
    for prm in params[1:]:
        if len(cur) + 2 + len(prm) + 1 <= LINE_LENGTH:  # + 1: the comma that may follow
            cur += ", " + prm
        else:
            lines.append(cur + ",")
            cur = indent + prm
    return "\n".join(lines + [cur])


_DECLARATION = re.compile(r"(\s+)((?:const )?\w+) ([^=;(]+);\s*(/\*.*\*/)?")


def _wrap_declaration(line: str) -> str:
    """A local declaration longer than LINE_LENGTH (``T a[N], b[M]; /* c */``): its comment on
    the line above, one declarator per line."""
    m = _DECLARATION.fullmatch(line)
    if len(line) <= LINE_LENGTH or m is None or ")" in m.group(3):
        return line  # short, not a declaration, or the continuation of a prototype
    indent, ctype, decls, comment = m.groups()
    out = [indent + comment] if comment else []
    out += [f"{indent}{ctype} {d};" for d in decls.split(", ")]
    return "\n".join(out)


_STATEMENT = re.compile(r"(\s*)([^=]*\S = )(.*;)")
_BINARY = re.compile(r" (?:[+-]|&&|\|\|) ")


def _top_level_breaks(rhs: str) -> list[int]:
    """Positions in ``rhs`` of the spaces before a binary `` + ``, `` - ``, `` && `` or
    `` || `` outside any parentheses or brackets: where clang-format keeps a line break of
    ours (ColumnLimit 0 in the repository's .clang-format), so that the layout is stable."""
    depth, at, out = 0, 0, []
    for m in _BINARY.finditer(rhs):
        for ch in rhs[at : m.start()]:
            depth += (ch in "([") - (ch in ")]")
        at = m.start()
        if depth == 0:
            out.append(m.start())
    return out


def _wrap_expression(line: str) -> str:
    """An assignment longer than LINE_LENGTH, broken before its top-level `` + ``, `` - ``,
    `` && `` and `` || `` (the operator starts the continuation line), continuations aligned
    after ``= `` (clang-format's AlignOperands). Lines with a comment or a preprocessor
    directive are left as they are; a term longer than the line (a long parenthesised
    factor) stays whole."""
    m = _STATEMENT.fullmatch(line)
    if len(line) <= LINE_LENGTH or m is None or "/*" in line or line.lstrip().startswith("#"):
        return line
    indent, lhs, rhs = m.groups()
    head = indent + lhs
    cont = " " * len(head)
    cuts = [0, *_top_level_breaks(rhs), len(rhs)]
    pieces = [rhs[a:b] for a, b in itertools.pairwise(cuts)]
    lines, cur = [], head + pieces[0]
    for piece in pieces[1:]:
        if len(cur) + len(piece) <= LINE_LENGTH:
            cur += piece
        else:
            lines.append(cur)
            cur = cont + piece.lstrip()
    return "\n".join(lines + [cur])


def tidy(text: str) -> str:
    """Long signatures, declarations and printed assignments wrapped at LINE_LENGTH, no
    trailing spaces, at most one blank line in a row, one final newline."""
    text = "\n".join(
        _wrap_expression(_wrap_declaration(_wrap_signature(line))) for line in text.split("\n")
    )
    text = re.sub(r"[ \t]+\n", "\n", text)
    text = re.sub(r"\n{3,}", "\n\n", text)
    text = re.sub(r"\n\n(\s*\})", r"\n\1", text)
    return text.strip("\n") + "\n"


def parameters_mode(built: Built, parameters: str | None = None) -> str:
    """``parameters`` (``literal`` or ``runtime``), else the model's ``codegen.parameters``."""
    return built.spec.codegen.parameters if parameters is None else parameters


def generate(
    built: Built,
    scalar: str = SCALAR,
    templates: Path | None = None,
    parameters: str | None = None,
) -> dict[str, str]:
    """All C files of ``built`` and their ``CMakeLists.txt``: file name -> text.

    ``templates`` is a folder searched before the shipped templates (see :func:`environment`).
    ``parameters`` overrides the model's ``codegen.parameters``: ``runtime`` adds
    ``<name>_params.c``, the designed values of the ``<name>_params`` struct the functions read.

    Raises
    ------
    UnprintableNumber
        When a constant of the model cannot be printed in ``scalar`` (beyond float's range, or
        not finite once derived).
    """
    env = environment(templates)
    p = built.spec.name
    mode = parameters_mode(built, parameters)
    header = lower_header(built, scalar, mode)
    est = lower_estimator(built, scalar, mode)
    files = {
        f"{p}.h": env.get_template("model.h.j2").render(h=header, est=est),
        f"{p}_internal.h": env.get_template("internal.h.j2").render(
            c=header.c,
            h=header,
            pi=c_literal(math.pi, scalar),
            two_pi=c_literal(2 * math.pi, scalar),
        ),
        f"{p}_model.c": env.get_template("model.c.j2").render(v=lower_model(built, scalar, mode)),
    }
    if header.params is not None:
        files[f"{p}_params.c"] = env.get_template("params.c.j2").render(v=header.params)
    if built.design is not None:
        files[f"{p}_controller.c"] = env.get_template("controller.c.j2").render(
            v=lower_controller(built, scalar, mode)
        )
    trajectory = lower_trajectory(built, scalar)
    if trajectory is not None:
        files[f"{p}_trajectory.c"] = env.get_template("trajectory.c.j2").render(v=trajectory)
    if est is not None:
        files[f"{p}_estimator.c"] = env.get_template("estimator.c.j2").render(v=est)
    files["CMakeLists.txt"] = env.get_template("CMakeLists.txt.j2").render(
        c=header.c, sources=sorted(name for name in files if name.endswith(".c"))
    )
    return {name: tidy(text) for name, text in files.items()}
