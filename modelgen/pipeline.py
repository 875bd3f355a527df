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
from .control.laws import (
    ControlLaws,
    control_laws,
    free_coordinates,
    periodic_coordinates,
    periodic_states,
)
from .control.reference import Mode, PyController
from .control.trajectory import PlanRefused, Trajectory
from .control.trajectory_law import Step, TrajectoryLaw, accept, solve, trajectory_law
from .dynamics.analysis import Analysis, analyse
from .dynamics.mechanics import DerivedModel, derive
from .dynamics.numeric import NumericModel
from .errors import ModelError
from .model.load import load_text, read_model_text
from .model.spec import ModelSpec, TrajectoryRequest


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


#: (model name, problem key) -> a stored solution of that planned swing-up
#: (:func:`modelgen.control.trajectory_law.solution_json`), or None when none is stored
PlanLookup = Callable[[str, str], dict | None]
#: receives one line of progress while a swing-up is planned
Progress = Callable[[str], None]


def build(
    path: str | Path, plans: PlanLookup | None = None, progress: Progress | None = None
) -> Built:
    """Load, derive, analyse and design the model in ``path``. Nothing is written here.

    Parameters
    ----------
    path : str or Path
        The model file (docs/model-format.md).
    plans : callable, optional
        ``plans(model name, problem key)`` finds a stored plan of a ``trajectory`` law's
        swing-up by its problem key (:func:`modelgen.control.trajectory_law.problem_key`); it
        is reused while the problem it solves is unchanged, else the swing-up is planned again.
    progress : callable, optional
        Told of each planning attempt, one line each.

    Returns
    -------
    Built
        The model, stage by stage.

    Raises
    ------
    ModelError
        The file does not load, derive or design; its text is one ``error: FILE:LINE: KEY:
        ...`` line.
    """
    return build_text(read_model_text(path), str(path), plans, progress)


def build_text(
    text: str,
    file: str = "<model>",
    plans: PlanLookup | None = None,
    progress: Progress | None = None,
) -> Built:
    """:func:`build` on model text.

    Parameters
    ----------
    text : str
        The model, as a model file holds it.
    file : str
        Names it in messages and provenance.
    plans, progress
        As :func:`build`'s.

    Returns
    -------
    Built
        The model, stage by stage.
    """
    built = build_unplanned(text, file)
    if built.design is None:
        return built
    law = plan_trajectory_law(built, plans, progress)
    return replace(built, laws=control_laws(built.spec, built.derived, built.design, law))


def build_unplanned(text: str, file: str = "<model>") -> Built:
    """The stages of :func:`build_text` before any swing-up is planned: loaded, derived,
    analysed, designed, the estimator too, but ``laws`` None (``modelgen trajopt`` plans
    itself, with its own options)."""
    spec = load_text(text, file)
    dm = derive(spec)
    num = NumericModel(dm)
    an = analyse(spec, dm, num)
    de = design(spec, an, num)
    est = estimator_design(spec, dm, an)
    return Built(file, spec, dm, num, an, de, None, est, text)


def plan_trajectory_law(
    built: Built, plans: PlanLookup | None = None, progress: Progress | None = None
) -> TrajectoryLaw | None:
    """The ``trajectory`` law's design (planned swing-up, tables, gains), accepted once the
    whole controller, replayed from rest, swings up and balances
    (:func:`~modelgen.control.trajectory_law.accept`), or None for the other laws. While the
    planner refines its resolution, each plan it finds must pass that replay too."""
    sw = built.spec.control.swingup
    if sw is None or sw.trajectory is None or built.design is None:
        return None
    request = sw.trajectory
    accepted: list[TrajectoryLaw] = []
    check = law_check(built, request, accepted)
    periodic = periodic_states(built.derived)
    lookup = None if plans is None else (lambda key: plans(built.spec.name, key))
    traj, solution, reused = solve(built, request, lookup, progress, check, plan_ends(built))
    if reused or not accepted:
        law = accept_law(
            built, trajectory_law(built, traj, request, periodic, solution, free_states(built))
        )
    else:  # the refinement's accepted design (the same tables: the same knots)
        law = replace(accepted[-1], plan=dict(solution))
    return replace(law, reused=reused)


def plan_ends(built: Built) -> tuple[set[str], set[str]]:
    """(free, angles) by name: where a plan may end anywhere (the free coordinates,
    :func:`~modelgen.control.laws.free_coordinates`) and modulo a full turn (the angles)."""
    dm = built.derived
    free = {str(q) for q in free_coordinates(dm, built.spec.control.free)}
    return free, {str(q) for q in periodic_coordinates(dm)}


def free_states(built: Built) -> tuple[bool, ...]:
    """Per state: whether it is a free coordinate's position (:func:`plan_ends`)."""
    free = plan_ends(built)[0]
    return tuple(str(s) in free for s in built.derived.states)


def law_check(
    built: Built, request: TrajectoryRequest, accepted: list[TrajectoryLaw] | None = None
) -> Callable[[Trajectory], None]:
    """The check the planner asks of each plan it finds: the ``trajectory`` law's design along
    it, accepted by :func:`accept_law` (its refusal raised as
    :class:`~modelgen.control.trajectory.PlanRefused`), appended to ``accepted``."""
    periodic = periodic_states(built.derived)

    def check(traj: Trajectory) -> None:
        law = trajectory_law(built, traj, request, periodic, None, free_states(built))
        # (a bad design is raised as it is, no refusal)
        try:
            law = accept_law(built, law)
        except ModelError as exc:
            raise PlanRefused(exc, traj) from exc
        if accepted is not None:
            accepted.append(law)

    return check


def accept_law(built: Built, law: TrajectoryLaw) -> TrajectoryLaw:
    """``law`` accepted by the replay of the whole controller (its Python reference) from rest
    (:func:`~modelgen.control.trajectory_law.accept`; raises ModelError)."""
    spec, dm, de = built.spec, built.derived, built.design
    assert de is not None  # a trajectory law needs a balance design (plan_trajectory_law)

    def controller(candidate: TrajectoryLaw) -> Step:
        return PyController(dm, control_laws(spec, dm, de, candidate)).step

    return accept(built, law, controller, Mode.BALANCE)
