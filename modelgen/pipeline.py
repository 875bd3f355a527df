"""The whole flow in one place: file -> spec -> equations -> analysis -> design.

Each step is one call; :class:`Built` carries the results forward so that simulate, firmware
and robustness consume a built model and never re-derive it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from .analysis import Analysis, analyse
from .design import Design, design
from .load import load_model
from .mechanics import DerivedModel, derive
from .numeric import NumericModel
from .spec import ModelSpec


@dataclass(frozen=True)
class Built:
    path: str
    spec: ModelSpec
    derived: DerivedModel
    numeric: NumericModel
    analysis: Analysis
    design: Design | None


def build(path: str | Path) -> Built:
    """Load, derive, analyse and design the model in ``path`` (raises ModelError)."""
    spec = load_model(path)
    dm = derive(spec)
    num = NumericModel(dm)
    an = analyse(spec, dm, num)
    return Built(str(path), spec, dm, num, an, design(spec, an))
