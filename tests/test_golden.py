"""Golden files: ``generated/<name>/`` is committed for every model of ``models/`` and must be
exactly what the command line produces today.

Each model is regenerated the way the committed files were made, ``modelgen derive
models/<name>.yaml`` from the repository root, but with ``--out`` a temporary folder (all models
at once, in parallel processes), and every file is compared byte for byte. A failure names the
file and the command that updates the committed copy. A folder in ``generated/`` whose model
file is gone fails too.
"""

from __future__ import annotations

import difflib
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from helpers_c import DATE_PATTERNS, ROOT, SEED_MODELS

GENERATED = ROOT / "generated"


def model_name(path: Path) -> str:
    """The ``name:`` of a model file (the folder the command line writes)."""
    return str(yaml.safe_load(path.read_text())["name"])


def update_command(path: Path) -> str:
    return f"modelgen derive {path.relative_to(ROOT).as_posix()}"


@pytest.fixture(scope="module")
def regenerated(tmp_path_factory) -> dict[Path, tuple[subprocess.CompletedProcess, Path]]:
    """``python -m modelgen derive models/<name>.yaml --out TMP`` run from the repository root
    for every model, concurrently; maps the model file to (result, output folder)."""
    out = tmp_path_factory.mktemp("golden")
    procs = {
        p: subprocess.Popen(
            [sys.executable, "-m", "modelgen", "derive", p.relative_to(ROOT).as_posix(),
             "--out", str(out)],
            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for p in SEED_MODELS
    }
    results = {}
    for p, proc in procs.items():
        stdout, stderr = proc.communicate(timeout=600)
        results[p] = (subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr),
                      out / model_name(p))
    return results


def _first_difference(old: str, new: str, name: str) -> str:
    diff = list(difflib.unified_diff(old.splitlines(), new.splitlines(),
                                     f"committed/{name}", f"regenerated/{name}", n=1,
                                     lineterm=""))
    return "\n".join(diff[:12] + (["..."] if len(diff) > 12 else []))


@pytest.mark.parametrize("path", SEED_MODELS, ids=lambda p: p.stem)
def test_golden_files_match(regenerated, path: Path) -> None:
    result, fresh = regenerated[path]
    cmd = update_command(path)
    assert result.returncode == 0, (f"`{cmd} --out TMP` failed ({result.returncode}):\n"
                                    f"{result.stderr}")
    committed = GENERATED / model_name(path)
    assert committed.is_dir(), (f"generated/{model_name(path)}/ is missing: run `{cmd}` from "
                                "the repository root and commit it")
    new = {f.name for f in fresh.iterdir()}
    old = {f.name for f in committed.iterdir()}
    assert not new - old, (f"generated/{model_name(path)}/ lacks {sorted(new - old)}: run "
                           f"`{cmd}` and commit")
    assert not old - new, (f"generated/{model_name(path)}/ has {sorted(old - new)}, which "
                           f"`{cmd}` no longer writes: delete them (or the folder) and run `{cmd}`")
    for name in sorted(new):
        a, b = (committed / name).read_bytes(), (fresh / name).read_bytes()
        if a != b:
            pytest.fail(f"generated/{model_name(path)}/{name} differs from what `{cmd}` writes "
                        f"now; run `{cmd}` from the repository root and commit the result\n"
                        + _first_difference(a.decode(errors="replace"),
                                            b.decode(errors="replace"), name))


def test_no_golden_folder_without_a_model() -> None:
    assert GENERATED.is_dir(), "generated/ is missing: run `modelgen derive models/X.yaml`"
    names = {model_name(p): p for p in SEED_MODELS}
    stale = sorted(d.name for d in GENERATED.iterdir() if d.is_dir() and d.name not in names)
    assert not stale, (f"generated/ has folders for models that no longer exist in models/: "
                       f"{stale}; delete them (git rm -r generated/<name>)")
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
