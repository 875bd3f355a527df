"""Golden files: ``generated/<name>/`` is committed for every model of ``models/`` and must be
what the command line produces today.

Each model is regenerated the way the committed files were made, ``modelgen derive
models/<name>.yaml`` from the repository root, but with ``--out`` a temporary folder (all models
at once, in parallel processes). Every file is compared exactly in structure and text, and the
numbers of numerical design to a stated relative precision (:mod:`golden_compare`), so that a
patch release of LAPACK, numpy, scipy or python-control does not turn it red. On one environment
the output is byte for byte the same run after run (tested here too); ``constraints.txt`` names
the versions the committed files were made with. A failure names the file and the command that
updates the committed copy. A folder in ``generated/`` whose model file is gone fails too.
"""

from __future__ import annotations

import difflib
import subprocess
import sys
from pathlib import Path

import pytest
from golden_compare import RTOL, compare_file, compare_text
from helpers_c import DATE_PATTERNS, LONG_TIMEOUT, ROOT, SEED_MODELS

# the whole file is in the slow tier (docs/development.md#tests); its fixture derives every model
pytestmark = [pytest.mark.slow, pytest.mark.timeout(LONG_TIMEOUT)]

sys.path.insert(0, str(ROOT / "benchmarks"))

import regenerate  # noqa: E402

GENERATED = ROOT / "generated"


#: the ``name:`` of a model file (the folder the command line writes)
model_name = regenerate.model_name


def update_command(path: Path) -> str:
    """The command that updates the committed ``generated/<name>/`` of the model ``path``."""
    return regenerate.command("generated", path.stem)


def derive_command(path: Path) -> str:
    return f"modelgen derive {path.relative_to(ROOT).as_posix()}"


@pytest.fixture(scope="module")
def regenerated(tmp_path_factory) -> dict[Path, tuple[subprocess.CompletedProcess, Path]]:
    """``python -m modelgen derive models/<name>.yaml --out TMP`` run from the repository root
    for every model, concurrently, as the regeneration command runs it
    (``benchmarks/regenerate.py``: a committed plan of a ``law: trajectory`` swing-up is put in
    TMP/<name>/ first, so the tables are regenerated from the same solution; solving is
    tests/test_trajectory_law.py's); maps the model file to (result, output folder)."""
    return regenerate.derive(SEED_MODELS, tmp_path_factory.mktemp("golden"), len(SEED_MODELS))


def _first_difference(old: str, new: str, name: str) -> str:
    diff = list(
        difflib.unified_diff(
            old.splitlines(),
            new.splitlines(),
            f"committed/{name}",
            f"regenerated/{name}",
            n=1,
            lineterm="",
        )
    )
    return "\n".join(diff[:12] + (["..."] if len(diff) > 12 else []))


@pytest.mark.parametrize("path", SEED_MODELS, ids=lambda p: p.stem)
def test_golden_files_match(regenerated, path: Path) -> None:
    result, fresh = regenerated[path]
    cmd = update_command(path)
    assert result.returncode == 0, (
        f"`{derive_command(path)} --out TMP` failed ({result.returncode}):\n{result.stderr}"
    )
    committed = GENERATED / model_name(path)
    assert committed.is_dir(), (
        f"generated/{model_name(path)}/ is missing: run `{cmd}` from "
        "the repository root and commit it"
    )
    new = {f.name for f in fresh.iterdir()}
    old = {f.name for f in committed.iterdir()}
    assert not new - old, (
        f"generated/{model_name(path)}/ lacks {sorted(new - old)}: run `{cmd}` and commit"
    )
    assert not old - new, (
        f"generated/{model_name(path)}/ has {sorted(old - new)}, which "
        f"`{derive_command(path)}` no longer writes: run `{cmd}` (it removes them)"
    )
    for name in sorted(new):
        a, b = (committed / name).read_text(), (fresh / name).read_text()
        if why := compare_file(name, a, b):
            pytest.fail(
                f"generated/{model_name(path)}/{name} differs from what "
                f"`{derive_command(path)}` writes "
                f"now (beyond a relative {RTOL:g} in designed numbers): {why}\n"
                f"run `{cmd}` from the repository root and commit the result\n"
                + _first_difference(a, b, name)
            )


def test_regeneration_is_byte_identical(regenerated, tmp_path: Path) -> None:
    """On one environment, a second run writes exactly the same bytes (no dates, no hash-order
    or set-order dependence, no stale state)."""
    path = ROOT / "models" / "pendubot.yaml"
    first = regenerated[path][1]
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "modelgen",
            "derive",
            path.relative_to(ROOT).as_posix(),
            "--out",
            str(tmp_path),
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    second = tmp_path / model_name(path)
    assert sorted(f.name for f in first.iterdir()) == sorted(f.name for f in second.iterdir())
    for f in sorted(first.iterdir()):
        assert f.read_bytes() == (second / f.name).read_bytes(), f"{f.name} differs run to run"


# -- the comparison itself ---------------------------------------------------------------
def test_comparison_tolerates_designed_digits_only() -> None:
    c = "static const double K[4] = {-1.071973089837928, 2.5};\n"
    assert compare_text(c, c.replace("-1.071973089837928", "-1.0719730900186948")) is None
    assert compare_text(c, c.replace("-1.071973089837928", "-1.0719")) is not None
    assert compare_text(c, c.replace("K[4]", "K[5]")) is not None  # an integer: exact
    assert compare_text(c, c.replace("const double", "double")) is not None
    assert compare_text(c, c + "/* more */\n") is not None
    assert compare_text("u = q1 + 2.0;", "u = q2 + 2.0;") is not None  # a name, not a number
    assert compare_text("x = 1.5f;", "x = 1.5000000001f;") is None
    # a residual at rounding level agrees with another; a small but real number does not
    assert compare_text("r = 1.860445e-15;", "r = 1.860451e-15;") is None
    assert compare_text("r = 1.86e-9;", "r = 1.87e-9;") is not None


def test_comparison_of_json_trees() -> None:
    old = '{"eigenvalues": [[-8.88e-16, -12.68], [0.5, 0.0]], "rank": 4, "name": "p"}'
    assert compare_file("a.json", old, old.replace("-8.88e-16", "1.1e-16")) is None  # noise
    assert compare_file("a.json", old, old.replace("0.5", "0.6")) is not None
    assert compare_file("a.json", old, old.replace('"rank": 4', '"rank": 3')) is not None
    assert compare_file("a.json", old, old.replace('"p"', '"q"')) is not None
    assert compare_file("a.json", old, old.replace("[0.5, 0.0]", "[0.5]")) is not None


def test_no_golden_folder_without_a_model() -> None:
    assert GENERATED.is_dir(), f"generated/ is missing: run `{regenerate.command('generated')}`"
    names = {model_name(p): p for p in SEED_MODELS}
    stale = sorted(d.name for d in GENERATED.iterdir() if d.is_dir() and d.name not in names)
    assert not stale, (
        f"generated/ has folders for models that no longer exist in models/: "
        f"{stale}; `{regenerate.command('generated')}` removes them"
    )
    strays = sorted(f.name for f in GENERATED.iterdir() if not f.is_dir())
    assert not strays, f"generated/ holds files outside any model folder: {strays}"


@pytest.mark.parametrize("path", SEED_MODELS, ids=lambda p: p.stem)
def test_golden_files_have_no_timestamps(path: Path) -> None:
    folder = GENERATED / model_name(path)
    if not folder.is_dir():
        pytest.skip("no committed folder (test_golden_files_match reports it)")
    for f in sorted(folder.iterdir()):
        text = f.read_text()
        for pat in DATE_PATTERNS:
            m = pat.search(text)
            assert m is None, f"generated/{folder.name}/{f.name}: timestamp-like {m.group(0)!r}"
        assert str(ROOT) not in text, f"generated/{folder.name}/{f.name} holds {ROOT}"
