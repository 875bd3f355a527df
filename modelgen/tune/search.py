"""``modelgen tune``: a search of the model's design numbers, scored by the robustness sweep.

Each trial is a candidate model file: the user's text with the searched numbers replaced
(:mod:`modelgen.tune.edit`), read by the ordinary loader. Its score is the robustness sweep's
mean score, averaged over both configurations (controller alone, and with the generated
estimator when the model has one), on noise seeds other than the reported ones; a candidate
whose nominal swing-up does not settle, or that the loader or the design refuses, scores 0 and
says why.

The search is Optuna's (TPE sampler, seeded), its trials kept in an SQLite store in the output
folder: a trial is stored the moment it finishes, so a search killed at any point and run
again with ``resume`` keeps every finished trial and runs the interrupted one again. The runs
of each sweep go to an :class:`~modelgen.sim.executors.Executor`: local processes, or the
workers of a Dask cluster. One search runs on a store at a time (:func:`search_lock`).
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..control.plans import PlanStore
from ..errors import ModelError
from ..extras import require
from ..files import make_folder
from ..model.spec import TuneParam
from ..model.yamlsrc import read_yaml
from ..pipeline import Built, build_text
from ..sim import PROTOCOL
from ..sim.criteria import nominal_success
from ..sim.executors import Executor, TaskFailed
from ..sim.robustness import DEFAULT_STEPS, sweep
from . import TUNING_SEED, TUNING_TRIALS
from .edit import replace_numbers
from .space import search_space

#: significant digits a searched number is rounded to before it is tried (and written)
DIGITS = 4
STORE = "tune.db"
#: the lock file beside the store, held by the search that runs on it
LOCK = STORE + ".lock"


class SearchExists(Exception):
    """The store already holds a search of this model (resume it, or use another store)."""


class SearchRunning(Exception):
    """Another search holds the store's lock (it is running now)."""


def store_url(out: Path) -> str:
    """The SQLAlchemy URL of the store in ``out``, the path quoted (a ``?``, ``#`` or ``%`` in
    a folder name is part of the name, not of the URL)."""
    from sqlalchemy.engine import URL

    return URL.create("sqlite", database=str(out / STORE)).render_as_string(hide_password=False)


@contextlib.contextmanager
def search_lock(out: Path) -> Iterator[None]:
    """Hold the lock of the store in ``out`` while the block runs (released on any exit, and
    by the system when the process dies).

    Raises
    ------
    SearchRunning
        When another process holds it.
    """
    with open(out / LOCK, "a+b") as lock:
        try:
            fcntl.flock(lock.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise SearchRunning(out / STORE) from None
        try:
            yield
        finally:
            fcntl.flock(lock.fileno(), fcntl.LOCK_UN)


@dataclass(frozen=True)
class TuneSettings:
    """How a search runs."""

    trials: int = TUNING_TRIALS  # finished trials wanted in the store
    steps: int = DEFAULT_STEPS  # values per criterion in each sweep
    seed: int = TUNING_SEED  # first noise seed of the sweeps; also the sampler's seed
    resume: bool = False
    protocol: str = PROTOCOL  # the score: "own" (the robustness sweep) or "realaigym"


@dataclass
class Trial:
    """One finished candidate."""

    number: int
    score: float
    values: dict[str, float]
    means: dict[str, float] = field(default_factory=dict)  # per configuration
    criteria: dict[str, dict[str, float]] = field(default_factory=dict)  # config -> name -> score
    reason: str | None = None  # why a candidate scored 0


def rounded(x: float, digits: int = DIGITS) -> float:
    """``x`` to ``digits`` significant digits."""
    return float(f"{x:.{digits - 1}e}") if x != 0 and math.isfinite(x) else x


def study_name(text: str) -> str:
    """The store's name for a search of this model text (its search space included)."""
    return "modelgen-" + hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


def evaluate(
    text: str,
    file: str,
    values: dict[str, float],
    settings: TuneSettings,
    executor: Executor,
    plans: PlanStore | None = None,
) -> Trial:
    """Score the candidate ``text`` with ``values`` substituted (see the module docstring).

    ``plans``: where its planned swing-up is looked up and a fresh one saved; a candidate that
    leaves the planned problem unchanged (a TVLQR weight, the handover) reuses the plan of the
    candidates before it, one that changes it (a parameter, a limit) is planned once."""
    candidate = replace_numbers(text, values)
    trial = Trial(-1, 0.0, dict(values))
    try:
        built = _built(candidate, file, plans)
    except ModelError as exc:
        trial.reason = f"refused: {exc.key}: {exc.message}"
        return trial
    try:
        return _scored(built, trial, settings, executor)
    except TaskFailed as exc:  # scores 0, like a refusal; the search goes on
        return Trial(-1, 0.0, dict(values), reason=f"the cluster failed: {exc}")


def _scored(built: Built, trial: Trial, settings: TuneSettings, executor: Executor) -> Trial:
    """``trial`` of the candidate ``built`` scored by the protocol of ``settings``."""
    if settings.protocol == "realaigym":
        return _realaigym_trial(built, trial, settings, executor)
    if not nominal_success(built):
        trial.reason = "the nominal swing-up does not settle"
        return trial
    results = [sweep(built, settings.steps, seed=settings.seed, executor=executor, progress=False)]
    if built.estimator is not None:
        results.append(
            sweep(
                built,
                settings.steps,
                seed=settings.seed,
                executor=executor,
                progress=False,
                estimator=True,
            )
        )
    for r in results:
        config = "estimator" if r.estimator else "alone"
        trial.means[config] = r.mean
        trial.criteria[config] = {c.name: float(s) for c, s in zip(r.crits, r.scores, strict=True)}
    trial.score = sum(trial.means.values()) / len(trial.means)
    return trial


def _built(text: str, file: str, plans: PlanStore | None) -> Built:
    """The model ``text`` built with its plan from ``plans`` (a fresh one saved there)."""
    if plans is None:
        return build_text(text, file)
    built = build_text(text, file, plans, plans.progress)
    plans.settle(built)
    return built


def _realaigym_trial(
    built: Built, trial: Trial, settings: TuneSettings, executor: Executor
) -> Trial:
    """The score of the RealAIGym v2 protocol (:mod:`modelgen.sim.realaigym`), its nominal run
    required to pass its own final-state test."""
    from ..sim import realaigym

    if not realaigym.nominal_success(built):
        trial.reason = "the nominal swing-up does not reach the goal"
        return trial
    rep = realaigym.run_protocol(built, settings.steps, seed=settings.seed, executor=executor)
    trial.means["realaigym"] = rep.score
    trial.criteria["realaigym"] = rep.fractions()
    trial.score = rep.score
    return trial


def check_installed() -> None:
    """Refuse to search without the ``tune`` extra (Optuna and the SQLAlchemy of its store).

    Raises
    ------
    UsageError
        Its one line, with the command that installs the extra.
    """
    require("tune", "modelgen tune", ("optuna", "sqlalchemy"))


def run_search(
    path: Path,
    out: Path,
    settings: TuneSettings,
    executor: Executor,
    on_trial: Callable[[Trial, Trial], None] | None = None,
    plans: PlanStore | None = None,
) -> list[Trial]:
    """Search until ``settings.trials`` trials are finished in ``out``'s store.

    ``on_trial(trial, best)`` is called after each finished trial; ``plans`` finds and keeps
    the planned swing-ups (:func:`evaluate`). Returns every finished trial, in the order they
    were started.

    Raises
    ------
    SearchExists
        When the store already holds this search and ``resume`` is not set.
    SearchRunning
        When another search runs on the store (:func:`search_lock`).
    UsageError
        When the ``tune`` extra (Optuna and its SQLAlchemy store) is not installed.
    """
    check_installed()
    text = path.read_text(encoding="utf-8")
    data, _ = read_yaml(text, str(path))
    base = _built(text, str(path), plans)  # validates the file (and its tune section)
    spec = base.spec
    if base.design is None:
        raise spec.source.error("control.balance", "tune needs a balance design")
    space = search_space(spec, data)
    if not space:
        raise spec.source.error(
            "tune",
            "nothing to tune: no tune section and no default parameters for this model's laws",
        )
    make_folder(out)
    with search_lock(out):
        return _search(text, path, out, space, settings, executor, on_trial, plans)


def _search(
    text: str,
    path: Path,
    out: Path,
    space: tuple[TuneParam, ...],
    settings: TuneSettings,
    executor: Executor,
    on_trial: Callable[[Trial, Trial], None] | None,
    plans: PlanStore | None,
) -> list[Trial]:
    """:func:`run_search` on its checked ``space``, the store's lock held."""
    import optuna

    storage = store_url(out)
    name = study_name(text)
    # its own messages would break the one-line errors (an interrupted trial logs a traceback)
    optuna.logging.set_verbosity(optuna.logging.ERROR)
    existing = {s.study_name for s in optuna.get_all_study_summaries(storage)}
    if name in existing and not settings.resume:
        raise SearchExists(out / STORE)
    # seeded by the trials already stored, so that a resumed search does not draw the same
    # candidates again, and a fresh one is the same every time
    started = (
        len(optuna.load_study(study_name=name, storage=storage).trials) if (name in existing) else 0
    )
    study = optuna.create_study(
        study_name=name,
        storage=storage,
        direction="maximize",
        sampler=optuna.samplers.TPESampler(seed=settings.seed + started),
        load_if_exists=True,
    )
    _requeue_interrupted(study, {p.key for p in space})
    if not study.trials:  # the file's own numbers are the first candidate
        study.enqueue_trial({p.key: rounded(p.value) for p in space})

    def objective(ot: optuna.trial.Trial) -> float:
        values = {p.key: rounded(ot.suggest_float(p.key, p.low, p.high, log=p.log)) for p in space}
        t = evaluate(text, str(path), values, settings, executor, plans)
        ot.set_user_attr("values", t.values)
        ot.set_user_attr("means", t.means)
        ot.set_user_attr("criteria", t.criteria)
        ot.set_user_attr("reason", t.reason)
        return t.score

    def callback(study: optuna.Study, frozen: optuna.trial.FrozenTrial) -> None:
        if on_trial is not None and frozen.state == optuna.trial.TrialState.COMPLETE:
            on_trial(_trial(frozen), best_trial(finished(study)))

    remaining = settings.trials - len(finished(study))
    if remaining > 0:
        study.optimize(objective, n_trials=remaining, callbacks=[callback])
    return finished(study)


def _requeue_interrupted(study: Any, keys: set[str]) -> None:
    """Trials a search did not finish are run again, exactly: those left RUNNING by a killed
    search are marked failed, and every failed trial (killed, interrupted with Ctrl-C) that had
    drawn its whole candidate (every key in ``keys``) and whose parameters no finished or queued
    trial holds is queued again. The caller holds the store's lock (:func:`search_lock`), so no
    RUNNING trial is another search's. A trial stopped while it was still drawing never ran its
    candidate; the search draws a new one in its place."""
    import optuna

    state = optuna.trial.TrialState
    for t in study.get_trials(deepcopy=False, states=(state.RUNNING,)):
        study._storage.set_trial_state_values(t._trial_id, state.FAIL)
    trials = study.get_trials(deepcopy=False)
    held = {_key(t.params) for t in trials if t.state == state.COMPLETE}
    # a queued trial keeps its numbers aside until it starts
    held |= {
        _key(t.system_attrs.get("fixed_params", {})) for t in trials if t.state == state.WAITING
    }
    for t in trials:
        if t.state == state.FAIL and set(t.params) == keys and _key(t.params) not in held:
            study.enqueue_trial(t.params, skip_if_exists=False)
            held.add(_key(t.params))


def _key(params: dict) -> tuple:
    return tuple(sorted(params.items()))


def finished(study: Any) -> list[Trial]:
    """The study's finished trials, as :class:`Trial`, by trial number."""
    import optuna

    done = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
    return [_trial(t) for t in sorted(done, key=lambda t: t.number)]


def _trial(t: Any) -> Trial:
    a = t.user_attrs
    return Trial(
        t.number,
        float(t.value),
        dict(a.get("values", {})),
        dict(a.get("means", {})),
        dict(a.get("criteria", {})),
        a.get("reason"),
    )


def best_trial(trials: list[Trial]) -> Trial:
    """The highest score; the earliest among equals."""
    return max(trials, key=lambda t: (t.score, -t.number))
