"""What the control stage reads of a built model.

The built model (:class:`modelgen.pipeline.Built`) is put together after this stage, from what
the stages up to it give; the swing-up planner and the ``trajectory`` law's design
(:mod:`modelgen.control.trajectory`, :mod:`modelgen.control.trajectory_law`) take it as
:class:`DesignedModel`: the model, its equations, their analysis and the balance design, read
only. Any object with these attributes will do (a test's own, say).
"""

from __future__ import annotations

from typing import Protocol

from ..dynamics.analysis import Analysis
from ..dynamics.mechanics import DerivedModel
from ..dynamics.numeric import NumericModel
from ..model.spec import ModelSpec
from .design import Design


class DesignedModel(Protocol):
    """A model loaded, derived, analysed and designed (``design`` None without
    ``control.balance``): what the planner and the ``trajectory`` law read of it."""

    @property
    def spec(self) -> ModelSpec:
        """The model file, read."""
        ...

    @property
    def derived(self) -> DerivedModel:
        """Its equations of motion."""
        ...

    @property
    def numeric(self) -> NumericModel:
        """Those equations as numeric functions."""
        ...

    @property
    def analysis(self) -> Analysis:
        """Its equilibria, linearisations and their analysis."""
        ...

    @property
    def design(self) -> Design | None:
        """The balance design, or None without ``control.balance``."""
        ...
