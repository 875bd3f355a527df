"""``modelgen derive``'s output folder: the analysis, the report, the C and the planned swing-up.

See docs/cli.md (the files) and docs/analysis-json.md (``analysis.json``).
"""

from __future__ import annotations

import json
from pathlib import Path

from ..control.plans import plan_file
from ..pipeline import Built
from . import SCALAR
from .report import analysis_json, report_markdown


def derive_files(
    built: Built,
    scalar: str = SCALAR,
    templates: Path | None = None,
    parameters: str | None = None,
) -> dict[str, str]:
    """Every file of ``built``'s derive folder: file name -> text.

    Parameters
    ----------
    built : Built
        The model, planned.
    scalar : str
        The C type of the generated code's reals (one of :data:`modelgen.codegen.SCALARS`).
    templates : Path, optional
        A folder of templates searched before the shipped ones.
    parameters : str, optional
        ``literal`` or ``runtime`` (:func:`~modelgen.codegen.render.generate`); None: the
        model's ``codegen.parameters``.

    Returns
    -------
    dict of str to str
        ``analysis.json``, ``report.md``, the C files and, for a law trajectory, its plan.

    Raises
    ------
    modelgen.codegen.printing.UnprintableNumber
        When a number of the model has no C literal in ``scalar``.
    """
    from .render import generate  # imported here: a broken install fails before any write

    files = {"analysis.json": analysis_json(built), "report.md": report_markdown(built)}
    files.update(generate(built, scalar=scalar, templates=templates, parameters=parameters))
    if built.laws is not None and built.laws.trajectory is not None:
        files[plan_file(built.spec.name)] = json.dumps(built.laws.trajectory.plan, indent=1) + "\n"
    return files
