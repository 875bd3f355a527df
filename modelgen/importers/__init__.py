"""Importers: other formats (URDF, RealAIGym parameter files) into modelgen model files.

Each importer reads its source and returns the text of a model file (docs/model-format.md);
nothing is evaluated as Python. Unsupported content raises :class:`modelgen.errors.ModelError`
naming the element. See docs/importers.md.
"""

from __future__ import annotations

from .realaigym import import_realaigym
from .urdf import import_urdf

__all__ = ["import_realaigym", "import_urdf"]
