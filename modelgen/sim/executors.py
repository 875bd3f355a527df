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
or :mod:`modelgen.sim.realaigym` (the RealAIGym protocol).
"""

from __future__ import annotations

import hashlib
import importlib
import json
import multiprocessing as mp
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from ..control.plans import PlanStore, cache_folder, law_plan, never_plan
from ..pipeline import Built, build_text
from .criteria import RunResult, Task

#: runs per Dask task: large enough that scheduling costs little beside the runs, small
#: enough that a lost worker costs little and that both workers stay busy
RUNS_PER_TASK = 8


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


def run_chunk(job: SweepJob, tasks: Sequence[Task]) -> list[Any]:
    """Run ``tasks`` of ``job`` in this process (the function a Dask worker executes)."""
    _prepare(job)
    return [run_task(t) for t in tasks]


class Executor:
    """Runs the tasks of a sweep and hands each result to ``record`` as it arrives."""

    def map(
        self,
        job: SweepJob,
        built: Built,
        tasks: Sequence[Task],
        record: Callable[[RunResult], None],
    ) -> None:
        raise NotImplementedError


class InProcess(Executor):
    """Every run in this process, in order."""

    def map(self, job, built, tasks, record) -> None:
        _prepare(job, built)
        for t in tasks:
            record(run_task(t))


class LocalProcesses(Executor):
    """A pool of ``jobs`` local processes (forked where the platform allows, so that the model
    built here is shared instead of rebuilt)."""

    def __init__(self, jobs: int) -> None:
        if jobs < 1:
            raise ValueError(f"jobs must be at least 1, got {jobs}")
        self.jobs = jobs

    def map(self, job, built, tasks, record) -> None:
        if self.jobs == 1:
            InProcess().map(job, built, tasks, record)
            return
        fork = "fork" in mp.get_all_start_methods()
        ctx = mp.get_context("fork" if fork else "spawn")
        # forked workers share the model built here; spawned ones rebuild it from the text
        args = (job, built) if fork else (job,)
        chunk = max(1, len(tasks) // (8 * self.jobs))
        with ctx.Pool(self.jobs, initializer=_prepare, initargs=args) as pool:
            for r in pool.imap_unordered(run_task, tasks, chunksize=chunk):
                record(r)


class DaskCluster(Executor):
    """The workers of a Dask cluster, reached through ``client`` (a ``distributed.Client``)."""

    def __init__(self, client: Any) -> None:
        self.client = client

    @classmethod
    def connect(cls, address: str, timeout: float = 30.0) -> DaskCluster:
        """Connect to the scheduler at ``address`` (``tcp://HOST:PORT``)."""
        from distributed import Client

        return cls(Client(address, timeout=timeout))

    def map(self, job, built, tasks, record) -> None:
        from distributed import as_completed

        chunks = [list(tasks[i : i + RUNS_PER_TASK]) for i in range(0, len(tasks), RUNS_PER_TASK)]
        # a key per sweep and chunk: named for the dashboard, never shared with another sweep
        sweep_id = uuid.uuid4().hex[:8]
        keys = [f"modelgen-sweep-{job.key}-{sweep_id}-{i}" for i in range(len(chunks))]
        futures = [
            self.client.submit(run_chunk, job, c, key=k, pure=False)
            for c, k in zip(chunks, keys, strict=True)
        ]
        for fut in as_completed(futures):
            for r in fut.result():
                record(r)
