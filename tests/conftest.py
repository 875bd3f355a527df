"""Shared fixtures: the example models built once per session, and the real command line."""

from __future__ import annotations

import functools
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
MODELS = ROOT / "models"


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
