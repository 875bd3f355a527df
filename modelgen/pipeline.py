"""The whole flow in one place: file -> spec -> equations -> analysis -> design -> laws and
estimator.

Each step is one call; :class:`Built` carries the results forward so that code generation,
simulate, firmware and robustness consume a built model and never re-derive it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from .control.design import Design, design
from .control.estimator import EstimatorDesign, estimator_design
from .control.laws import ControlLaws, control_laws
from .dynamics.analysis import Analysis, analyse
from .dynamics.mechanics import DerivedModel, derive
from .dynamics.numeric import NumericModel
from .model.load import load_text, read_model_text
from .model.spec import ModelSpec


@dataclass(frozen=True)
class Built:
    """Everything known of one model file, stage by stage.

    ``design`` and ``laws`` are None without ``control.balance``; ``estimator`` is None without
    ``control.sample_time``.
    """

    path: str
    spec: ModelSpec
    derived: DerivedModel
    numeric: NumericModel
    analysis: Analysis
    design: Design | None
    laws: ControlLaws | None
    estimator: EstimatorDesign | None
    text: str = ""  # the model file's text, for processes that rebuild it (distributed runs)


def build(path: str | Path) -> Built:
    """Load, derive, analyse and design the model in ``path`` (raises ModelError)."""
    return build_text(read_model_text(path), str(path))


def build_text(text: str, file: str = "<model>") -> Built:
    """:func:`build` on model text; ``file`` names it in messages and provenance."""
    spec = load_text(text, file)
    dm = derive(spec)
    num = NumericModel(dm)
    an = analyse(spec, dm, num)
    de = design(spec, an)
    laws = control_laws(spec, dm, de) if de is not None else None
    return Built(file, spec, dm, num, an, de, laws, estimator_design(spec, dm, an), text)
