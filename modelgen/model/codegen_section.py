"""The top-level ``codegen`` section of a model file: how the C is generated.

``codegen.parameters`` -> :attr:`~modelgen.model.spec.CodegenOptions.parameters`: ``literal``
(the default: every number printed into the code) or ``runtime`` (a ``<name>_params`` struct
the functions read, its designed values in ``<name>_params_default``; docs/c-api.md). Read over
the model's :class:`~modelgen.model.load._Loader`; a bad value raises
:class:`~modelgen.errors.ModelError` at its key.
"""

from __future__ import annotations

from typing import Any

from .bounds import PARAMETER_MODES
from .spec import CodegenOptions

#: the keys of the ``codegen`` section
CODEGEN_KEYS = ("parameters",)


def read_codegen(ld: Any) -> CodegenOptions:
    """``codegen``: the options of the generated C (:class:`CodegenOptions`)."""
    if "codegen" not in ld.d:
        return CodegenOptions()
    raw = ld.mapping("codegen", ld.d["codegen"], CODEGEN_KEYS)
    mode = raw.get("parameters", CodegenOptions().parameters)
    if mode not in PARAMETER_MODES:
        raise ld.err(
            "codegen.parameters",
            f"expected one of {', '.join(PARAMETER_MODES)}, got {mode!r}",
        )
    return CodegenOptions(parameters=mode)
