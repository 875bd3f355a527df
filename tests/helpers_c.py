"""Shared helpers of the generated-C tests (hygiene, equivalence, golden) and the benchmark.

Every model file of ``models/`` and ``tests/models/`` is built once per process
(``functools.cache``): the symbolic pipeline, the generated text per scalar type and the
cffi module per scalar type.
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import os
import re
import shutil
import subprocess
from collections.abc import Sequence
from pathlib import Path
from types import ModuleType
from typing import NoReturn

ROOT = Path(__file__).resolve().parent.parent
SEED_MODELS = sorted((ROOT / "models").glob("*.yaml"))
TEST_MODELS = sorted((ROOT / "tests" / "models").glob("*.yaml"))
ALL_MODELS = SEED_MODELS + TEST_MODELS
SCALARS = ("double", "float")
#: seconds: the timeout of the few tests that take minutes (``pytest.mark.timeout``; the default
#: of every other test is ``timeout`` in pyproject.toml)
LONG_TIMEOUT = 1800

# The hygiene flags: what a careful firmware build turns on.
STRICT_CFLAGS = (
    "-std=c99",
    "-Wall",
    "-Wextra",
    "-Wpedantic",
    "-Werror",
    "-Wconversion",
    "-Wdouble-promotion",
    "-Wfloat-equal",
    "-Wshadow",
    "-Wcast-qual",
    "-Wstrict-prototypes",
    "-Wmissing-prototypes",
)

# Timestamp-like text: generated files carry a content hash, never a date.
DATE_PATTERNS = [
    re.compile(r"\b\d{4}-\d{1,2}-\d{1,2}\b"),  # 2024-05-17
    re.compile(r"\b\d{1,2}[/.]\d{1,2}[/.]\d{2,4}\b"),  # 17/05/2024, 17.05.24
    re.compile(r"\b\d{1,2}:\d{2}(:\d{2})?\b"),  # 12:34(:56)
    re.compile(r"\b(Jan|Feb|Mar|Apr|May|Jun|Jul|Aug|Sep|Oct|Nov|Dec)[a-z]*\.?\s+\d{1,2}\b"),
    re.compile(r"\b\d{1,2}\s+(Jan|Feb|Mar|Apr|May|Jun|Jul|Aug|Sep|Oct|Nov|Dec)[a-z]*\b"),
    re.compile(r"__(DATE|TIME|TIMESTAMP)__"),
]


def model_id(path: Path) -> str:
    """``models/pendubot.yaml`` -> ``pendubot``; ``tests/models/x.yaml`` -> ``tests/x``."""
    return path.stem if path.parent == ROOT / "models" else f"tests/{path.stem}"


def _digest(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def built(path: Path):
    """``modelgen.pipeline.build(path)``, once per process and content of the file (the
    provenance hash in the generated text is read from the file, so a model edited during a
    session must be rebuilt, not served stale)."""
    return _built(path, _digest(path))


@functools.cache
def _built(path: Path, digest: str):
    from modelgen.control.trajectory_law import stored_plan
    from modelgen.pipeline import build

    # a trajectory law's plan as derive wrote it beside the committed C (reused while its
    # problem is unchanged, else planned anew): the tests see the tables generated/ holds
    return build(
        path,
        lambda name, key: stored_plan(ROOT / "generated" / name / f"{name}_trajectory.json", key),
    )


def generated(path: Path, scalar: str) -> dict[str, str]:
    """``modelgen.codegen.render.generate`` of the model in ``path``: file name -> text."""
    return _generated(path, _digest(path), scalar)


@functools.cache
def _generated(path: Path, digest: str, scalar: str) -> dict[str, str]:
    from modelgen.codegen.render import generate

    return generate(_built(path, digest), scalar=scalar)


def closed_loop_files(path: Path, scalar: str) -> dict[str, str]:
    """``modelgen.sim.closedloop.generate_closed_loop`` of the model (its C and the
    closed-loop harness's), or {} for a model without a controller."""
    return _closed_loop_files(path, _digest(path), scalar)


@functools.cache
def _closed_loop_files(path: Path, digest: str, scalar: str) -> dict[str, str]:
    from modelgen.sim.closedloop import generate_closed_loop

    b = _built(path, digest)
    return {} if b.design is None else generate_closed_loop(b, scalar)


def c_model(path: Path, scalar: str):
    """The cffi wrapper (``modelgen.codegen.build.build_c``) of the model in ``path``."""
    return _c_model(path, _digest(path), scalar)


@functools.cache
def _c_model(path: Path, digest: str, scalar: str):
    from modelgen.codegen.build import build_c

    return build_c(_built(path, digest), scalar=scalar)


def in_ci() -> bool:
    """Whether this runs in CI: ``CI`` set in the environment, to anything but ``""``, ``0``,
    ``false`` or ``no``."""
    return os.environ.get("CI", "").strip().lower() not in ("", "0", "false", "no")


def missing(why: str) -> NoReturn:
    """The one way a test meets a missing tool or package: skip it with ``why`` (what is
    missing and how to install it), or in CI (`in_ci`) fail it, so that a missing tool can
    never pass as a skip there."""
    import pytest

    if in_ci():
        pytest.fail(f"{why} (CI must have it)")
    pytest.skip(why)


def need(tool: str) -> str:
    """Path of the program ``tool``; else `missing`."""
    found = shutil.which(tool)
    if found is None:
        missing(f"needs {tool}, which is not on PATH")
    return found


def need_module(name: str, install: str = "pip install '.[test]'") -> ModuleType:
    """The Python module ``name``, imported; else `missing`, naming ``install``."""
    try:
        return importlib.import_module(name)
    except ImportError:
        missing(f"needs the Python module {name}; install it with: {install}")


def require_arm() -> None:
    """The Cortex-M4F tools, else `missing` with the reason ``modelgen firmware --target
    cortex-m4f`` gives (``toolchain.target_problem``)."""
    _require_target("cortex-m4f")


def require_gcc() -> None:
    """A host gcc, else `missing` (like `require_arm`)."""
    _require_target("host")


def _require_target(target: str) -> None:
    from modelgen.firmware import toolchain as tc

    why = tc.target_problem(target)
    if why is not None:
        missing(why)


def write_files(directory: Path, files: dict[str, str]) -> Path:
    """Write ``files`` into ``directory`` (created); returns it."""
    directory.mkdir(parents=True, exist_ok=True)
    for name, text in files.items():
        (directory / name).write_text(text)
    return directory


def run(
    cmd: Sequence[str | Path], cwd: Path | None = None, timeout: float = 120
) -> subprocess.CompletedProcess:
    """Run ``cmd``; on a non-zero exit raise AssertionError with the command and its output."""
    proc = subprocess.run(
        [str(c) for c in cmd], cwd=cwd, capture_output=True, text=True, timeout=timeout
    )
    if proc.returncode != 0:
        raise AssertionError(
            f"command failed ({proc.returncode}): {' '.join(map(str, cmd))}\n"
            f"{proc.stdout}{proc.stderr}"
        )
    return proc


# a C floating literal (not part of a name, an integer or a hexadecimal constant)
C_FLOAT_LITERAL = re.compile(
    r"(?<![\w.])((?:\d+\.\d*|\.\d+)(?:[eE][-+]?\d+)?|\d+[eE][-+]?\d+)([fF]?)(?![\w.])"
)
_C_COMMENT = re.compile(r"/\*.*?\*/|//[^\n]*", re.S)


def literal_problem(text: str, suffix: str) -> str | None:
    """Why the C floating literal ``text`` (without its suffix) is not the shortest that reads
    back as the number it stands for in its own type (``f``: float, else double), or None.

    A literal stands for the number its digits round to in that type; it is the shortest when
    no literal of fewer significant digits rounds to the same number."""
    import numpy as np

    kind = np.float32 if suffix in ("f", "F") else np.float64
    value = kind(text)
    if not np.isfinite(value):
        return f"{text}{suffix} is not finite in its type"
    head = text.lower().split("e")[0]
    if "." in head and head.endswith("0") and not head.endswith(".0"):
        return f"{text}{suffix} has trailing zeros"
    mantissa = head.replace(".", "").lstrip("0")
    digits = len(mantissa.rstrip("0")) or 1
    if digits > 1 and kind(f"{float(value):.{digits - 2}e}") == value:
        return (
            f"{text}{suffix}: {float(value):.{digits - 2}e} is shorter and the same {kind.__name__}"
        )
    return None


def literal_problems(source: str) -> list[str]:
    """The floating literals of a C file (its comments left out) that fail
    :func:`literal_problem`, with their line numbers."""
    out = []
    code = _C_COMMENT.sub(lambda m: re.sub(r"[^\n]", " ", m.group(0)), source)
    for lineno, line in enumerate(code.splitlines(), 1):
        for m in C_FLOAT_LITERAL.finditer(line):
            if why := literal_problem(m.group(1), m.group(2)):
                out.append(f"line {lineno}: {why}")
    return out
