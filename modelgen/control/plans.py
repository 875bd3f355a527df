"""Where the planned swing-ups of ``trajectory`` laws are kept between commands (docs/cli.md).

A plan is the planner's solution (:func:`modelgen.control.trajectory_law.solution_json`), found
by its problem key (:func:`~modelgen.control.trajectory_law.problem_key`): the digest of
everything the planned swing-up depends on. It is looked up, in order,

* beside the C of a ``derive`` output folder: ``FOLDER/<name>/<name>_trajectory.json``;
* in the user's plan cache, :func:`cache_folder`, one file per problem, ``<key>.json``.

A plan of another problem beside the C (that of an older model) is passed over; a file that is
unreadable, truncated, not a whole plan (:func:`load_plan`) or, in the cache, not the plan its
name says, is passed over with a warning (``warning: PATH: ignored (why)``) and the swing-up is
planned again. The cache is read only when the user owns it and no one else can write it
(:func:`modelgen.resources.private_folder`; refused otherwise). A plan
solved afresh is saved to the cache (:meth:`PlanStore.settle`) by
:func:`modelgen.files.write_file`: a reader never sees half a file and a symbolic link planted
at the destination is replaced, never followed; the folder is
made private to the user (0o700), the file too (0o600). A cache that cannot be written is a
warning, never a failure: the plan is only not kept.

Processes that run parts of a command (robustness sweeps, tune trials) never plan:
:func:`never_plan` gives them a lookup that fails rather than plans.
"""

from __future__ import annotations

import json
import math
import os
import re
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from ..files import write_file
from ..resources import private_folder, user_cache
from .laws import ControlLaws
from .trajectory import Resolution
from .trajectory_law import CACHE_FORMAT

#: the environment variable that names the plan cache folder
ENV = "MODELGEN_PLANS"
#: a problem key (a sha256 hex digest): the cache's file names
KEY = re.compile(r"[0-9a-f]{64}")

#: (model name, problem key) -> the stored plan of that problem, or None
Lookup = Callable[[str, str], dict | None]
#: receives one line to show the user
Say = Callable[[str], None]


class PlannedModel(Protocol):
    """What :func:`law_plan` and :meth:`PlanStore.settle` read of a built model
    (:class:`modelgen.pipeline.Built` is one): its control laws, None without a balance
    design."""

    @property
    def laws(self) -> ControlLaws | None:
        """The controller, whose ``trajectory`` law holds the plan it was made from."""
        ...


class PlanMissing(RuntimeError):
    """A process that must not plan found no stored plan of its problem."""


def plan_file(name: str) -> str:
    """The file name of a model's plan beside its C (``<name>_trajectory.json``)."""
    return f"{name}_trajectory.json"


def cache_folder(env: Mapping[str, str] | None = None) -> Path:
    """The plan cache: ``$MODELGEN_PLANS`` when set, else ``$XDG_CACHE_HOME/modelgen/plans``,
    else ``~/.cache/modelgen/plans``."""
    return user_cache("plans", ENV, env)


def cache_path(folder: Path, key: str) -> Path:
    """The cache file of the problem ``key`` in ``folder`` (``<key>.json``).

    Raises
    ------
    ValueError
        For a key that is not a problem key (it would name another file).
    """
    if not KEY.fullmatch(key):
        raise ValueError(f"not a problem key: {key!r}")
    return folder / f"{key}.json"


class BadPlan(ValueError):
    """A plan file that is there but not a whole plan of its problem; the message says why."""


def _array(data: Mapping[str, Any], field: str, shape: tuple[int, ...] | None = None) -> np.ndarray:
    """``data[field]``, checked to be an array of finite numbers of ``shape`` (None: one
    dimension, any length; raises :class:`BadPlan`)."""
    try:
        a = np.asarray(data[field], dtype=float)
    except (KeyError, TypeError, ValueError, OverflowError):
        raise BadPlan(f"{field}: missing or not numbers") from None
    if a.shape != shape if shape is not None else a.ndim != 1:
        raise BadPlan(f"{field}: shape {a.shape}, not {shape or '(n,)'}")
    if not np.all(np.isfinite(a)):
        raise BadPlan(f"{field}: not finite")
    return a


def _finite(value: float) -> bool:
    """Whether the number ``value`` is finite as a float (an integer too large is not)."""
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


def _names(data: Mapping[str, Any], field: str) -> int:
    """The number of names in ``data[field]``, a list of strings (raises :class:`BadPlan`)."""
    names = data.get(field)
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise BadPlan(f"{field}: not a list of names")
    return len(names)


def check_plan(data: Mapping[str, Any]) -> None:
    """Check that ``data`` is a whole plan as :func:`~.trajectory_law.solution_json` writes
    it: its format, names, and knots of consistent shapes, finite, in increasing time.

    Raises
    ------
    BadPlan
        Saying what is wrong.
    """
    if data.get("format") != CACHE_FORMAT:
        raise BadPlan(f"format {data.get('format')!r}, not {CACHE_FORMAT}")
    nx, nu = _names(data, "states"), _names(data, "inputs")
    t = _array(data, "t")
    n = len(t)
    if n < 2 or not np.all(np.diff(t) > 0):
        raise BadPlan("t: not increasing times")
    for field, shape in (
        ("x", (n, nx)),
        ("u", (n, nu)),
        ("u_mid", (n - 1, nu)),
        ("x_from", (nx,)),
        ("x_to", (nx,)),
    ):
        _array(data, field, shape)
    for field in ("cost", "duration"):
        value = data.get(field)
        if isinstance(value, bool) or not isinstance(value, int | float) or not _finite(value):
            raise BadPlan(f"{field}: not a finite number")
    attempts = data.get("attempts")
    if not isinstance(attempts, list) or not all(isinstance(a, str) for a in attempts):
        raise BadPlan("attempts: not a list of lines")
    try:
        Resolution.from_json(data["resolution"])
    except (KeyError, TypeError, ValueError, AttributeError, IndexError, OverflowError):
        raise BadPlan("resolution: not a planner's resolution") from None


def load_plan(path: Path, key: str, named: bool = False) -> dict[str, Any] | None:
    """The plan in ``path`` if it is a whole plan of the problem ``key``; None for a missing
    file or (unless ``named``: a cache file, named by its key) the plan of another problem.

    Raises
    ------
    BadPlan
        For a file that cannot be read, does not parse, is not a whole plan
        (:func:`check_plan`) or, ``named``, holds another problem's plan.
    """
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        return None
    except (OSError, UnicodeDecodeError) as exc:
        raise BadPlan(f"cannot be read: {getattr(exc, 'strerror', None) or exc}") from None
    try:
        data = json.loads(text)
    except ValueError as exc:
        raise BadPlan(f"not JSON: {exc}") from None
    if not isinstance(data, dict) or not isinstance(data.get("problem"), str):
        raise BadPlan("not a plan")
    if data["problem"] != key:
        if named:
            raise BadPlan(f"the plan of another problem, {data['problem'][:12]}")
        return None
    check_plan(data)
    return data


def read_plan(path: Path, key: str) -> dict[str, Any] | None:
    """The plan in ``path`` if it is a whole plan of the problem ``key``, else None (a missing,
    unreadable or corrupt file, another problem's plan)."""
    try:
        return load_plan(path, key)
    except BadPlan:
        return None


def law_plan(built: PlannedModel) -> dict[str, Any] | None:
    """The plan of ``built``'s ``trajectory`` law (what :func:`never_plan` is given to hand to
    the processes that rebuild it), or None for the other laws."""
    law = None if built.laws is None else built.laws.trajectory
    return None if law is None else law.plan


def save_plan(folder: Path, plan: Mapping[str, Any]) -> Path:
    """Write ``plan`` to its file in the cache ``folder`` (see the module docstring).

    Raises
    ------
    OSError
        When the folder or the file cannot be written.
    """
    path = cache_path(folder, str(plan["problem"]))
    return write_file(path, json.dumps(plan, indent=1) + "\n", private=True)


class PlanStore:
    """The lookup of a command (:data:`modelgen.pipeline.PlanLookup`), and what it says.

    Parameters
    ----------
    folders : sequence of Path
        ``derive`` output folders, searched first, in order.
    cache : Path or None
        The plan cache (:func:`cache_folder`), searched last and where fresh plans are saved;
        None: no cache.
    say : callable, optional
        Shown the lines ``plan: ...`` (where a plan was found, that one is planned, the
        planner's progress, where it was saved) and ``warning: PATH: ignored (why)`` for a
        damaged plan file; default: nothing is shown.
    """

    def __init__(self, folders: Sequence[Path], cache: Path | None, say: Say | None = None) -> None:
        self.folders = list(dict.fromkeys(Path(f) for f in folders))
        self.cache = cache
        self.say: Say = say or (lambda line: None)
        #: the last plan found: (problem key, the file)
        self.found: tuple[str, Path] | None = None
        self.started = 0.0  # when planning began (time.monotonic)
        self.pending = ""  # the line that says a plan is being made, not said yet

    def places(self, name: str, key: str) -> list[Path]:
        """Where the plan of ``name``'s problem ``key`` may be, in the order searched."""
        places = [f / name / plan_file(name) for f in self.folders]
        if self.cache is not None and KEY.fullmatch(key):
            places.append(cache_path(self.cache, key))
        return places

    def __call__(self, name: str, key: str) -> dict[str, Any] | None:
        """The stored plan of ``name``'s problem ``key``, or None (planning follows: the line
        that says so waits for :meth:`announce`); a damaged file is passed over with a warning.

        Raises
        ------
        UsageError
            For a plan cache of another user or writable by others.
        """
        if self.cache is not None:
            private_folder(self.cache, ENV, create=False)  # raises UsageError
        for path in self.places(name, key):
            cached = path.parent == self.cache
            if cached and os.path.islink(path):
                continue  # the cache holds only the files it wrote
            try:
                data = load_plan(path, key, named=cached)
            except BadPlan as exc:
                self.say(f"warning: {path}: ignored ({exc})")
                continue
            if data is not None:
                self.found = (key, path)
                return data
        where = [str(f / name / plan_file(name)) for f in self.folders]
        where += [] if self.cache is None else [f"the plan cache {self.cache}"]
        self.pending = (
            f"plan: {name}: planning the swing-up (no plan of this problem in "
            f"{' or '.join(where) or 'no store'})"
        )
        self.started = time.monotonic()
        return None

    def progress(self, line: str) -> None:
        """The planner's progress (:data:`modelgen.pipeline.Progress`), shown."""
        self.announce()
        self.say(f"plan: {line}")

    def announce(self) -> None:
        """Say that a plan is being made, with where none was found (once, with its first
        progress line or when it is done: a plan that fails leaves its error alone)."""
        if self.pending:
            self.say(self.pending)
            self.pending = ""

    def settle(self, built: PlannedModel) -> None:
        """After ``built`` was built through this store: say where its plan came from, or save
        the plan it made to the cache and say where (a warning when it cannot). Nothing for a
        plan reused from earlier in this process (an unchanged candidate of a search)."""
        law = None if built.laws is None else built.laws.trajectory
        if law is None:
            return
        key = str(law.plan.get("problem", ""))
        if law.reused:
            if self.found is not None and self.found[0] == key:
                self.say(f"plan: reused {self.found[1]}")
            self.found = None
            return
        self.announce()
        took = f"planned in {time.monotonic() - self.started:.1f} s"
        if self.cache is None:
            self.say(f"plan: {took}")
            return
        try:
            path = save_plan(self.cache, law.plan)
        except (OSError, ValueError) as exc:
            why = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
            self.say(
                f"warning: plan: {took}, not saved: cannot write the plan cache {self.cache}: "
                f"{why} (set {ENV} to a writable folder)"
            )
            return
        self.say(f"plan: {took}, saved to {path}")


def never_plan(plan: Mapping[str, Any] | None, store: Lookup | None = None) -> Lookup:
    """A lookup that returns ``plan`` for its problem, else what ``store`` finds, and raises
    :class:`PlanMissing` rather than let the caller plan (processes that rebuild a model the
    command already planned)."""

    def find(name: str, key: str) -> dict[str, Any]:
        if plan is not None and plan.get("problem") == key:
            return dict(plan)
        data = None if store is None else store(name, key)
        if data is None:
            raise PlanMissing(f"{name}: no stored plan of the problem {key[:12]}; not planned here")
        return data

    return find
