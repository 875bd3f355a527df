"""Where a robustness sweep's closed-loop runs execute: this process, local processes, or the
workers of a Dask cluster.

A run is a pure function of the model text, the sweep's settings and its task indices:
the noise of each run is seeded by the sweep, never by the process. So a sweep gives the same
scores on any executor, and a run lost with a dying worker is simply run again elsewhere (Dask
reschedules the tasks of a worker that dies).

:class:`SweepJob` is what a process needs to rebuild the model and the sweep on its own, since
a :class:`~modelgen.pipeline.Built` (compiled C, lambdified functions) does not travel; the plan
of a ``trajectory`` law's swing-up travels with it, so that no process plans it again
(:func:`~modelgen.control.plans.never_plan`). It names
its *protocol*: a module with ``prepare(built, job)`` (ready this process for the job's runs)
and ``run(task) -> result`` -- :mod:`modelgen.sim.criteria` (the robustness sweep, the default)
or :mod:`modelgen.sim.realaigym` (the RealAIGym protocol) --, the class of that result
(``RunResult``, a dataclass) and the kinds of its fields, in order (``RESULT_FIELDS``, see
:func:`plain_results`).

What a Dask worker returns is JSON text, taken by a client that accepts msgpack data only (a
pickled result is refused, not unpickled), read as plain data and checked field by field
against the protocol's ``RESULT_FIELDS`` before it is used; a task that runs past its timeout
gets its worker restarted (Dask runs it again elsewhere), a bounded number of times
(:class:`DaskCluster`), then :class:`TaskFailed`; local processes likewise restart their pool
(:class:`LocalProcesses`). Dask itself still pickles what travels, so
the cluster is trusted (docs/tune.md, *What the cluster is trusted with*).
"""

from __future__ import annotations

import hashlib
import importlib
import json
import math
import multiprocessing as mp
import threading
import time
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, fields, is_dataclass
from typing import Any, TypeVar

from ..control.plans import PlanStore, cache_folder, law_plan, never_plan
from ..errors import UsageError
from ..pipeline import Built, build_text
from . import RUNS_PER_TASK, TASK_RETRIES, TASK_TIMEOUT
from .criteria import Task

#: the longest text field a worker's result may hold
MAX_TEXT = 1000
#: seconds the nannies of hung workers are given to kill and restart them
RESTART_TIMEOUT = 30.0
#: a run's result: the ``RunResult`` of the job's protocol
R = TypeVar("R")


class TaskFailed(UsageError):
    """The cluster did not give a task's result: it ran past its timeout each time, the
    cluster lost it, or a worker returned something that is not a result of the protocol.
    ``tune`` scores the trial 0 and goes on; any other command stops with the one line of a
    :class:`~modelgen.errors.UsageError` (exit 2): the machine's problem, not a bug."""


@dataclass(frozen=True)
class SweepJob:
    """Everything a fresh process needs to run tasks of one sweep."""

    text: str  # the model file's text
    file: str  # its name, for messages and provenance
    substeps: int
    steps: int
    seed: int
    estimator: bool
    protocol: str = "modelgen.sim.criteria"  # the module that prepares and runs the tasks
    options: tuple[tuple[str, Any], ...] = ()  # the protocol's own settings
    #: the planned swing-up of its trajectory law (:func:`~modelgen.control.plans.law_plan`)
    plan: dict[str, Any] | None = field(default=None, hash=False)

    @classmethod
    def of(cls, built: Built, *settings: Any, **options: Any) -> SweepJob:
        """The job of ``built`` (its text, file and plan) with these settings."""
        options["plan"] = law_plan(built)
        return cls(built.text, built.path, *settings, **options)

    @property
    def key(self) -> str:
        """A digest of the job: equal jobs give equal runs."""
        h = hashlib.sha256(self.text.encode("utf-8"))
        h.update(json.dumps(self.plan, sort_keys=True).encode())
        settings = (
            self.file,
            self.substeps,
            self.steps,
            self.seed,
            self.estimator,
            self.protocol,
            self.options,
        )
        h.update(repr(settings).encode())
        return h.hexdigest()[:16]


_PREPARED: dict[str, Any] = {}


def _prepare(job: SweepJob, built: Built | None = None) -> None:
    """Make this process ready for ``job`` (once per job and process)."""
    if _PREPARED.get("key") == job.key:
        return
    protocol = importlib.import_module(job.protocol)
    protocol.prepare(built or rebuild(job), job)
    _PREPARED.update(key=job.key, run=protocol.run)


def rebuild(job: SweepJob) -> Built:
    """The model of ``job`` built again in this process, its plan the job's or the plan cache's,
    never planned (:class:`~modelgen.control.plans.PlanMissing`)."""
    return build_text(job.text, job.file, never_plan(job.plan, PlanStore([], cache_folder())))


def run_task(task: Task) -> Any:
    """One task of the job this process is prepared for."""
    return _PREPARED["run"](task)


def run_chunk(job: SweepJob, tasks: Sequence[Task]) -> str:
    """Run ``tasks`` of ``job`` in this process (the function a Dask worker executes): their
    results as JSON text, plain data only."""
    _prepare(job)
    return plain_text([run_task(t) for t in tasks])


def plain_text(results: Sequence[object]) -> str:
    """``results`` (each a dataclass of plain fields, numpy scalars taken as the numbers they
    hold) as JSON text: a list of their field lists, read by :func:`plain_results`."""
    return json.dumps(list(results), default=_plain_scalar)


def _plain_scalar(value: Any) -> Any:
    """A numpy scalar (a ``bool_``, a ``float64``) as the Python number it holds, a result (a
    dataclass) as the list of its fields."""
    if is_dataclass(value) and not isinstance(value, type):
        return [getattr(value, f.name) for f in fields(value)]
    if hasattr(value, "item") and not hasattr(value, "__len__"):
        return value.item()
    raise TypeError(f"not plain data: {type(value).__name__}")


def plain_results(text: Any, tasks: Sequence[Task], fields: Sequence[str]) -> list[tuple]:
    """The results of ``tasks`` in ``text`` (what :func:`run_chunk` returned), each checked
    against ``fields``, the protocol's ``RESULT_FIELDS``: one word per field, ``task`` (the
    task's own index at that place), ``bool``, ``number``, ``text`` or ``numbers`` (a list of
    numbers), ``|none`` allowing a null.

    Raises
    ------
    TaskFailed
        When ``text`` is not JSON text of one such result per task, in order.
    """
    if not isinstance(text, str):
        raise TaskFailed(f"a worker returned a {type(text).__name__}, not JSON text: refused")
    try:
        rows = json.loads(text)
    except ValueError as exc:
        raise TaskFailed(f"a worker returned text that is not JSON ({exc}): refused") from None
    if not isinstance(rows, list) or len(rows) != len(tasks):
        raise TaskFailed(f"a worker returned no list of {len(tasks)} results: refused")
    return [_plain_result(row, task, fields) for row, task in zip(rows, tasks, strict=True)]


def _plain_result(row: Any, task: Task, fields: Sequence[str]) -> tuple:
    """One result ``row`` of ``task`` checked against ``fields`` (:func:`plain_results`)."""
    if not isinstance(row, list) or len(row) != len(fields):
        raise TaskFailed(f"a worker returned a result of task {list(task)} of the wrong shape")
    values: list[Any] = []
    for i, (value, spec) in enumerate(zip(row, fields, strict=True)):
        kind, _, none = spec.partition("|")
        if value is None and none:
            values.append(None)
        elif kind == "task" and i < len(task) and type(value) is int and value == task[i]:
            values.append(value)
        elif kind == "bool" and type(value) is bool:
            values.append(value)
        elif kind == "number" and _number(value):
            values.append(float(value))
        elif kind == "text" and type(value) is str and len(value) <= MAX_TEXT:
            values.append(value)
        elif kind == "numbers" and type(value) is list and all(map(_number, value)):
            values.append(tuple(map(float, value)))
        else:
            raise TaskFailed(
                f"a worker returned a result of task {list(task)} whose field {i} is not "
                f"a {spec}: refused"
            )
    return tuple(values)


def _number(value: Any) -> bool:
    """Whether ``value`` is a JSON number (a bool is not one; NaN and infinities are)."""
    return type(value) in (int, float) and (type(value) is float or abs(value) < 2**63)


class Executor:
    """Runs the tasks of a sweep and hands each result to ``record`` as it arrives."""

    def map(
        self, job: SweepJob, built: Built, tasks: Sequence[Task], record: Callable[[R], None]
    ) -> None:
        """Run ``tasks`` of ``job``; ``record`` is given each result (the ``RunResult`` of the
        job's protocol) as it arrives, in any order."""
        raise NotImplementedError

    def close(self) -> None:
        """Let go of what the executor holds (a cluster's connection)."""


class InProcess(Executor):
    """Every run in this process, in order."""

    def map(
        self, job: SweepJob, built: Built, tasks: Sequence[Task], record: Callable[[R], None]
    ) -> None:
        _prepare(job, built)
        for t in tasks:
            record(run_task(t))


class LocalProcesses(Executor):
    """A pool of ``jobs`` local processes (forked where the platform allows, so that the model
    built here is shared instead of rebuilt).

    When no result arrives for ``timeout`` seconds, the pool is killed and the runs without a
    result are run again in a new one, ``retries`` times at most (then :class:`TaskFailed`).
    One process (``jobs`` 1) runs them in this process, with no timeout."""

    def __init__(
        self, jobs: int, timeout: float = TASK_TIMEOUT, retries: int = TASK_RETRIES
    ) -> None:
        if jobs < 1:
            raise ValueError(f"jobs must be at least 1, got {jobs}")
        if not (timeout > 0 and math.isfinite(timeout)) or retries < 0:
            raise ValueError(f"bad timeout {timeout} or retries {retries}")
        self.jobs = jobs
        self.timeout = timeout
        self.retries = retries

    def map(
        self, job: SweepJob, built: Built, tasks: Sequence[Task], record: Callable[[R], None]
    ) -> None:
        if self.jobs == 1:
            InProcess().map(job, built, tasks, record)
            return
        left = list(tasks)
        for _ in range(self.retries + 1):
            left = self._pool_map(job, built, left, record)
            if not left:
                return
        raise TaskFailed(
            f"no run ended within the {self.timeout:g} s timeout, {self.retries + 1} times"
        )

    def _pool_map(
        self, job: SweepJob, built: Built, tasks: Sequence[Task], record: Callable[[R], None]
    ) -> list[Task]:
        """Run ``tasks`` on a new pool: the tasks left without a result when none came for the
        timeout (the pool then killed)."""
        fork = "fork" in mp.get_all_start_methods()
        ctx = mp.get_context("fork" if fork else "spawn")
        # forked workers share the model built here; spawned ones rebuild it from the text
        args = (job, built) if fork else (job,)
        n = max(1, len(tasks) // (8 * self.jobs))
        chunks = [list(tasks[i : i + n]) for i in range(0, len(tasks), n)]
        left = {tuple(t): t for t in tasks}
        with ctx.Pool(self.jobs, initializer=_prepare, initargs=args) as pool:  # exit: killed
            results = pool.imap_unordered(_indexed, chunks)
            while left:
                try:
                    done = results.next(self.timeout)
                except mp.TimeoutError:
                    break
                for task, r in done:
                    del left[tuple(task)]
                    record(r)
        return list(left.values())


def _indexed(tasks: list[Task]) -> list[tuple[Task, Any]]:
    """Each of ``tasks`` with its result (:func:`run_task`), for a pool that tells which are
    left."""
    return [(t, run_task(t)) for t in tasks]


class DaskCluster(Executor):
    """The workers of a Dask cluster, reached through ``client`` (a ``distributed.Client``).

    A task that runs longer than ``timeout`` seconds gets its worker restarted (by the worker's
    nanny, or closed without one; Dask then runs the task again, on any worker); one that does
    so ``retries`` times more is given up (:class:`TaskFailed`). What a worker returns is
    checked before it is used (:func:`plain_results`)."""

    def __init__(
        self, client: Any, timeout: float = TASK_TIMEOUT, retries: int = TASK_RETRIES
    ) -> None:
        if not (timeout > 0 and math.isfinite(timeout)) or retries < 0:
            raise ValueError(f"bad timeout {timeout} or retries {retries}")
        self.client = client
        self.timeout = timeout
        self.retries = retries

    @classmethod
    def connect(
        cls,
        address: str,
        security: Any = None,
        timeout: float = 30.0,
        task_timeout: float = TASK_TIMEOUT,
    ) -> DaskCluster:
        """Connect to the scheduler at ``address`` (``tcp://HOST:PORT``, or ``tls://HOST:PORT``
        with ``security``, a ``distributed.Security``) within ``timeout`` seconds."""
        from distributed import Client

        # results are taken as msgpack only: a pickled one is refused before it is unpickled
        client = Client(
            address,
            timeout=timeout,
            security=security,
            set_as_default=False,
            deserializers=["msgpack"],
        )
        return cls(client, task_timeout)

    def close(self) -> None:
        self.client.close()

    def map(
        self, job: SweepJob, built: Built, tasks: Sequence[Task], record: Callable[[R], None]
    ) -> None:
        protocol = importlib.import_module(job.protocol)
        chunks = [list(tasks[i : i + RUNS_PER_TASK]) for i in range(0, len(tasks), RUNS_PER_TASK)]
        # a key per sweep and chunk: named for the dashboard, never shared with another sweep
        sweep_id = uuid.uuid4().hex[:8]
        keys = [f"modelgen-sweep-{job.key}-{sweep_id}-{i}" for i in range(len(chunks))]
        pending = {
            k: (c, self.client.submit(run_chunk, job, c, key=k, pure=False))
            for c, k in zip(chunks, keys, strict=True)
        }
        watch = _Watch(self)
        for _, fut in pending.values():
            fut.add_done_callback(watch.wake)
        try:
            while pending:
                for key in watch.done([f for _, f in pending.values()]):
                    chunk, fut = pending.pop(key)
                    for r in plain_results(_result(fut), chunk, protocol.RESULT_FIELDS):
                        record(protocol.RunResult(*r))
                watch.restart_hung(set(pending))
        finally:
            self.client.cancel([f for _, f in pending.values()])


def _result(fut: Any) -> Any:
    """What the task of ``fut`` returned (:class:`TaskFailed` when the cluster lost it, or when
    what came back is not msgpack data, on a client that takes nothing else)."""
    from distributed import KilledWorker

    try:
        return fut.result()
    except KilledWorker as exc:
        raise TaskFailed(f"the cluster lost a task with its workers: {exc}") from None
    except TypeError as exc:
        if "only able to deserialize" not in str(exc):
            raise
        raise TaskFailed(
            "a worker returned something that is not plain data: refused, not unpickled"
        ) from None


class _Watch:
    """The tasks of one :meth:`DaskCluster.map`: which are done, and which have run on one
    worker for longer than the timeout (their workers restarted, a bounded number of times)."""

    def __init__(self, cluster: DaskCluster) -> None:
        self.cluster = cluster
        self.poll = min(1.0, cluster.timeout / 4)
        self.since: dict[str, tuple[str, float]] = {}  # key -> (worker, first seen running)
        self.restarts: dict[str, int] = {}
        self.checked = time.monotonic()
        self.event = threading.Event()

    def wake(self, _: Any = None) -> None:
        """A task is done (a future's done callback, in another thread)."""
        self.event.set()

    def done(self, futures: list) -> list[str]:
        """The keys of ``futures`` that are done, waiting up to a poll for one."""
        finished = [f.key for f in futures if f.done()]
        if not finished:
            self.event.wait(self.poll)
            self.event.clear()  # a task done from here on sets it again
            finished = [f.key for f in futures if f.done()]
        return finished

    def restart_hung(self, keys: set[str]) -> None:
        """Restart the workers running any of ``keys`` for longer than the timeout.

        Raises
        ------
        TaskFailed
            When such a task's worker has been restarted for it ``retries`` times already.
        """
        now = time.monotonic()
        if now - self.checked < self.poll:
            return
        self.checked = now
        hung = self._hung(keys, now)
        if not hung:
            return
        c = self.cluster
        for key in hung:
            self.restarts[key] = self.restarts.get(key, 0) + 1
        workers = sorted(set(hung.values()))
        # not waiting for the new workers (the client's restart_workers does, up to minutes):
        # the tasks wait for them; a worker without a nanny is closed instead
        c.client.sync(
            c.client.scheduler.restart_workers,
            workers=workers,
            timeout=RESTART_TIMEOUT,
            wait_for_workers=False,
            on_error="return",
            stimulus_id=f"modelgen-task-timeout-{time.time()}",
        )
        self.since = {k: v for k, v in self.since.items() if v[0] not in workers}
        worst = max(self.restarts[k] for k in hung)
        if worst > c.retries:
            raise TaskFailed(f"a task ran past the {c.timeout:g} s timeout {worst} times")

    def _hung(self, keys: set[str], now: float) -> dict[str, str]:
        """The tasks of ``keys`` that have run on one worker for longer than the timeout, with
        that worker."""
        running = {
            k: w for w, ks in self.cluster.client.processing().items() for k in ks if k in keys
        }
        self.since = {k: v for k, v in self.since.items() if running.get(k) == v[0]}
        for k, w in running.items():
            self.since.setdefault(k, (w, now))
        return {k: w for k, (w, t0) in self.since.items() if now - t0 > self.cluster.timeout}
