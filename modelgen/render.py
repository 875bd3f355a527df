"""View-models -> C text, through one strict Jinja2 environment.

The templates live in ``modelgen/templates`` (package data, so an installed wheel finds them as
well as an editable install). They only loop over the view-models of :mod:`modelgen.lower`.
"""

from __future__ import annotations

import math
import re

import jinja2

from .lower import lower_controller, lower_estimator, lower_header, lower_model
from .pipeline import Built
from .printing import CBlock, c_literal


def _mentioning(block: CBlock, name: str) -> bool:
    """Whether any right-hand side of ``block`` reads the C variable ``name``."""
    pat = re.compile(rf"\b{re.escape(name)}\b")
    return any(pat.search(a.rhs) for a in block.temporaries + block.outputs)


def environment() -> jinja2.Environment:
    """The one Jinja environment: strict undefined, trimmed blocks, no autoescape."""
    env = jinja2.Environment(
        loader=jinja2.PackageLoader("modelgen", "templates"),
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
        keep_trailing_newline=True,
        autoescape=False,
    )
    env.tests["mentioning"] = _mentioning
    return env


def _tidy(text: str) -> str:
    """No trailing spaces, at most one blank line in a row, one final newline."""
    text = re.sub(r"[ \t]+\n", "\n", text)
    text = re.sub(r"\n{3,}", "\n\n", text)
    text = re.sub(r"\n\n(\s*\})", r"\n\1", text)
    return text.strip("\n") + "\n"


def generate(built: Built, scalar: str = "double") -> dict[str, str]:
    """All C files of ``built``: file name -> text."""
    env = environment()
    p = built.spec.name
    header = lower_header(built, scalar)
    est = lower_estimator(built, scalar)
    files = {
        f"{p}.h": env.get_template("model.h.j2").render(h=header, est=est),
        f"{p}_internal.h": env.get_template("internal.h.j2").render(
            c=header.c, pi=c_literal(math.pi, scalar), two_pi=c_literal(2 * math.pi, scalar)),
        f"{p}_model.c": env.get_template("model.c.j2").render(v=lower_model(built, scalar)),
    }
    if built.design is not None:
        files[f"{p}_controller.c"] = env.get_template("controller.c.j2").render(
            v=lower_controller(built, scalar))
    if est is not None:
        files[f"{p}_estimator.c"] = env.get_template("estimator.c.j2").render(v=est)
    return {name: _tidy(text) for name, text in files.items()}
