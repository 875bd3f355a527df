"""The sources pass the project's linter, formatter and type checker (ruff and mypy, configured in
pyproject.toml).

Update with ``ruff format modelgen tests`` and ``ruff check --fix modelgen tests benchmarks
research``.
"""

from __future__ import annotations

import shutil
import subprocess
import sys

import pytest
from helpers_c import ROOT


def _ruff(*args: str) -> subprocess.CompletedProcess:
    exe = shutil.which("ruff")
    cmd = [exe] if exe else [sys.executable, "-m", "ruff"]
    return subprocess.run([*cmd, *args], cwd=ROOT, capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize(
    "args",
    [
        ("check", "modelgen", "tests", "benchmarks", "research"),
        ("format", "--check", "modelgen", "tests"),
    ],
    ids=["check", "format"],
)
def test_ruff(args: tuple[str, ...]) -> None:
    proc = _ruff(*args)
    assert proc.returncode == 0, f"`ruff {' '.join(args)}` failed:\n{proc.stdout}{proc.stderr}"


def test_mypy() -> None:
    """``mypy`` (configured by [tool.mypy] in pyproject.toml) finds no errors in modelgen."""
    proc = subprocess.run(
        [sys.executable, "-m", "mypy"], cwd=ROOT, capture_output=True, text=True, timeout=600
    )
    assert proc.returncode == 0, f"`mypy` failed:\n{proc.stdout}{proc.stderr}"
