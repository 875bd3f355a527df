"""The whole flow in one place: file -> spec -> equations -> analysis -> design -> laws and
estimator.

Each step is one call; :class:`Built` carries the results forward so that code generation,
simulate, firmware and robustness consume a built model and never re-derive it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

from .control.design import Design, design
from .control.estimator import EstimatorDesign, estimator_design
from .control.laws import ControlLaws, control_laws, periodic_states
from .control.reference import Mode, PyController
from .control.trajectory_law import TrajectoryLaw, accept, solve, trajectory_law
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


#: model name -> the file where a planned swing-up of that model may have been written
PlanFile = Callable[[str], Path]


def build(path: str | Path, trajectory_cache: PlanFile | None = None) -> Built:
    """Load, derive, analyse and design the model in ``path`` (raises ModelError).

    ``trajectory_cache`` names the file (by model name) where ``derive`` wrote the planned
    swing-up of a ``trajectory`` law; it is reused while the problem it solves is unchanged,
    else the swing-up is planned again. Nothing is written here.
    """
    return build_text(read_model_text(path), str(path), trajectory_cache)


def build_text(text: str, file: str = "<model>", trajectory_cache: PlanFile | None = None) -> Built:
    """:func:`build` on model text; ``file`` names it in messages and provenance."""
    spec = load_text(text, file)
    dm = derive(spec)
    num = NumericModel(dm)
    an = analyse(spec, dm, num)
    de = design(spec, an, num)
    est = estimator_design(spec, dm, an)
    built = Built(file, spec, dm, num, an, de, None, est, text)
    if de is None:
        return built
    law = plan_trajectory_law(built, trajectory_cache)
    if law is not None:  # the whole controller, replayed from rest, must swing up and balance

        def controller(candidate: TrajectoryLaw):
            return PyController(dm, control_laws(spec, dm, de, candidate)).step

        law = accept(built, law, controller, Mode.BALANCE)
    return replace(built, laws=control_laws(spec, dm, de, law))


def plan_trajectory_law(built: Built, cache: PlanFile | None = None) -> TrajectoryLaw | None:
    """The ``trajectory`` law's design (planned swing-up, tables, gains), or None for the other
    laws."""
    sw = built.spec.control.swingup
    if sw is None or sw.trajectory is None:
        return None
    file = cache(built.spec.name) if cache is not None else None
    traj, solution = solve(built, sw.trajectory, file)
    return trajectory_law(built, traj, sw.trajectory, periodic_states(built.derived), solution)
