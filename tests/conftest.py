"""Shared fixtures: the example models built once per session, and the real command line."""

from __future__ import annotations

import functools
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
MODELS = ROOT / "models"

# the commands save the plans they make to the user's plan cache: the tests' go elsewhere (the
# session's commands), and each test starts with an empty one (plans_cache)
os.environ["MODELGEN_PLANS"] = tempfile.mkdtemp(prefix="modelgen-plans-")


@pytest.fixture(autouse=True)
def plans_cache(tmp_path_factory, monkeypatch) -> Path:
    """An empty plan cache of this test (``$MODELGEN_PLANS``), inherited by its commands."""
    folder = tmp_path_factory.mktemp("plans")
    monkeypatch.setenv("MODELGEN_PLANS", str(folder))
    return folder


@functools.cache
def _built(name: str):
    from modelgen.pipeline import build

    return build(MODELS / f"{name}.yaml")


@pytest.fixture(scope="session")
def built():
    """``built(name)``: ``modelgen.pipeline.build`` of ``models/<name>.yaml``, cached."""
    return _built


def modelgen_cli(*args: object, cwd: Path | None = None) -> subprocess.Popen:
    """Start ``python -m modelgen ARGS`` (the real command line) without waiting for it."""
    return subprocess.Popen(
        [sys.executable, "-m", "modelgen", *map(str, args)],
        cwd=cwd or ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


@pytest.fixture(scope="session")
def derive_runs(tmp_path_factory):
    """``modelgen derive`` run for real, concurrently: cartpole twice (two fresh output folders,
    for the byte-identity check) and pendubot once. Maps a label to (returncode, stdout, stderr,
    output folder of the model)."""
    jobs = {
        "cartpole_1": "cartpole",
        "cartpole_2": "cartpole",
        "pendubot": "pendubot",
    }
    procs = {}
    for label, model in jobs.items():
        out = tmp_path_factory.mktemp(label)
        procs[label] = (modelgen_cli("derive", f"models/{model}.yaml", "--out", out), out / model)
    results = {}
    for label, (p, folder) in procs.items():
        stdout, stderr = p.communicate(timeout=180)
        results[label] = (p.returncode, stdout, stderr, folder)
    return results
