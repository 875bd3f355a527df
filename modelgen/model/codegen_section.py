"""The top-level ``codegen`` section of a model file: how the C is generated.

``codegen.parameters`` -> :attr:`~modelgen.model.spec.CodegenOptions.parameters`: ``literal``
(the default: every number printed into the code) or ``runtime`` (a ``<name>_params`` struct
the functions read, its designed values in ``<name>_params_default``; docs/c-api.md). Its keys
are declared in :data:`~modelgen.model.schema.CODEGEN`; a bad value raises
:class:`~modelgen.errors.ModelError` at its key.
"""

from __future__ import annotations

from .reader import Reader
from .schema import CODEGEN
from .spec import CodegenOptions


def read_codegen(ld: Reader) -> CodegenOptions:
    """``codegen``: the options of the generated C (:class:`CodegenOptions`)."""
    if "codegen" not in ld.d:
        return CodegenOptions()
    return CodegenOptions(**ld.plain(CODEGEN, ld.section(CODEGEN, ld.d["codegen"])))
