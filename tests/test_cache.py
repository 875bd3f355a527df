"""The compile cache (docs/cli.md): a folder of the user's own, refused when another
user owns it or others can write it; a library is loaded only when the manifest written after
it says it is the build of these sources; processes that compile one model together from a
cold cache each load a whole library.

The model is the one-coordinate pendulum of tests/models (its C compiles in about a second).
Each test compiles it with a compiler flag of its own (``-DMG_TEST=...``), so that its build
key, and the module it imports, is one no other test has loaded in this process.
"""

from __future__ import annotations

import importlib.machinery
import json
import os
import stat
import subprocess
import sys
import time
import uuid
from pathlib import Path

import numpy as np
import pytest
from helpers_c import ROOT, built, generated, need

from modelgen.cli import main
from modelgen.codegen import build as cbuild
from modelgen.errors import UsageError

MODEL = ROOT / "tests" / "models" / "explicit_pendulum.yaml"
NAME = "explicit_pendulum"

#: a process that compiles ``files`` once per build in ``builds`` and steps the model: each time
#: it says it is ready (``<ready>.<k>``), then waits for ``go.<k>``
CHILD = """
import json, sys, time
from pathlib import Path
from modelgen.codegen.build import CModel, compile_files
import numpy as np
import modelgen.codegen.build
job, ready = json.loads(Path(sys.argv[1]).read_text()), sys.argv[2]
if not job["lock"]:
    modelgen.codegen.build.fcntl = None  # the renames alone
for k, args in enumerate(job["builds"]):
    Path(f"{ready}.{k}").touch()
    while not Path(f"{job['go']}.{k}").exists():
        time.sleep(0.001)
    mod = compile_files(job["name"], job["files"], "double", tuple(args))
    m = CModel(mod.lib, mod.ffi, job["name"], 2, 1, 1, 1, np.float64)
    print(json.dumps(m.rk4_step(job["x"], [0.1], 0.01).tolist()), flush=True)
"""


def _args() -> tuple[str, ...]:
    """A compiler flag no other build has: a build key of this test's own."""
    return (f"-DMG_TEST={uuid.uuid4().int % 10**12}",)


@pytest.fixture
def cache(tmp_path, monkeypatch) -> Path:
    """A cold compile cache of this test (``$MODELGEN_CACHE``; not made yet)."""
    folder = tmp_path / "cache"
    monkeypatch.setenv("MODELGEN_CACHE", str(folder))
    return folder


def _folder(cache: Path, args: tuple[str, ...]) -> tuple[str, Path]:
    """(build key, published folder) of the model's double build with ``args``."""
    key = cbuild.build_key(generated(MODEL, "double"), "double", args, None)
    return key, cache / cbuild.module_name(NAME, key)


def _steps(mod) -> bool:
    """Whether the compiled module steps the pendulum as the Python model does."""
    m = cbuild.CModel(mod.lib, mod.ffi, NAME, 2, 1, 1, 1, np.float64)
    x = [0.3, -0.2]
    return np.allclose(m.rk4_step(x, [0.1], 0.01), built(MODEL).numeric.rk4_step(x, [0.1], 0.01))


def test_the_default_cache_is_the_users(monkeypatch) -> None:
    monkeypatch.delenv("MODELGEN_CACHE", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", "/x")
    assert cbuild.cache_dir() == Path("/x/modelgen/build")
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert cbuild.cache_dir() == Path("~/.cache/modelgen/build").expanduser()
    monkeypatch.setenv("MODELGEN_CACHE", "/a/b")
    assert cbuild.cache_dir() == Path("/a/b")


def test_a_cold_cache_is_made_private(cache) -> None:
    mod = cbuild.compile_files(NAME, generated(MODEL, "double"), "double", _args())
    assert _steps(mod)
    assert stat.S_IMODE(cache.stat().st_mode) == 0o700
    folders = [p for p in cache.iterdir() if p.is_dir()]
    assert len(folders) == 1 and stat.S_IMODE(folders[0].stat().st_mode) == 0o700
    assert not [p.name for p in cache.iterdir() if p.name.startswith(".")]  # no build left


def test_a_killed_build_leaves_nothing_used(cache) -> None:
    """What a build killed mid-way leaves (its temporary folder, a lock file) is not loaded
    and is removed by the next build of its key."""
    args = _args()
    _, folder = _folder(cache, args)
    cache.mkdir(mode=0o700)
    stale = cache / f".{folder.name}-killed"
    stale.mkdir()
    (stale / f"{folder.name}.so").write_bytes(b"\x7fELF half")
    (cache / f"{folder.name}.lock").touch()
    assert _steps(cbuild.compile_files(NAME, generated(MODEL, "double"), "double", args))
    assert not stale.exists() and folder.is_dir()


def test_a_cache_others_can_write_is_refused(cache) -> None:
    cache.mkdir()
    cache.chmod(0o777)
    with pytest.raises(UsageError) as err:
        cbuild.compile_files(NAME, generated(MODEL, "double"), "double", _args())
    assert err.value.format() == (
        f"error: {cache}: writable by others; remove it or set MODELGEN_CACHE"
    )


def test_a_cache_of_another_user_is_refused(cache, monkeypatch) -> None:
    cache.mkdir(mode=0o700)
    uid = os.geteuid()
    monkeypatch.setattr(os, "geteuid", lambda: uid + 1)
    with pytest.raises(UsageError, match="not owned by you; remove it or set MODELGEN_CACHE"):
        cbuild.compile_files(NAME, generated(MODEL, "double"), "double", _args())


def test_a_library_folder_others_can_write_is_refused(cache) -> None:
    args = _args()
    _, folder = _folder(cache, args)
    cbuild.build_module(NAME, generated(MODEL, "double"), "double", args)
    folder.chmod(0o777)
    with pytest.raises(UsageError, match=f"{folder}: writable by others"):
        cbuild.compile_files(NAME, generated(MODEL, "double"), "double", args)


def test_the_command_line_refuses_it_in_one_line(cache, capsys) -> None:
    cache.mkdir()
    cache.chmod(0o757)
    assert (
        main(
            [
                "simulate",
                str(MODEL),
                "--duration",
                "0.1",
                "--x0",
                "theta=pi",
                "--out",
                str(cache.parent),
            ]
        )
        == 2
    )
    err = capsys.readouterr().err.splitlines()
    assert err == [f"error: {cache}: writable by others; remove it or set MODELGEN_CACHE"]


def _planted(tmp_path: Path, marker: Path) -> Path:
    """A shared library whose constructor writes ``marker`` (what an attacker would plant)."""
    src = tmp_path / "evil.c"
    src.write_text(
        "#include <stdio.h>\n"
        "__attribute__((constructor)) static void run(void) {\n"
        f'  FILE *f = fopen("{marker}", "w"); if (f) fclose(f);\n'
        "}\n"
    )
    so = tmp_path / "evil.so"
    subprocess.run([need("gcc"), "-shared", "-fPIC", "-o", so, src], check=True)
    return so


def test_a_library_planted_without_a_manifest_is_not_loaded(cache, tmp_path) -> None:
    """A library at the expected place, as a half-written build or an attacker leaves it."""
    args = _args()
    _, folder = _folder(cache, args)
    marker = tmp_path / "ran"
    folder.mkdir(parents=True)
    cache.chmod(0o700)
    suffix = importlib.machinery.EXTENSION_SUFFIXES[0]
    (folder / f"{folder.name}{suffix}").write_bytes(_planted(tmp_path, marker).read_bytes())
    mod = cbuild.compile_files(NAME, generated(MODEL, "double"), "double", args)
    assert not marker.exists()
    assert _steps(mod)


def test_a_library_whose_content_changed_is_rebuilt(cache, tmp_path) -> None:
    args = _args()
    key, folder = _folder(cache, args)
    files = generated(MODEL, "double")
    _, so = cbuild.build_module(NAME, files, "double", args)
    assert cbuild.published(folder, key) == so
    marker = tmp_path / "ran"
    so.write_bytes(_planted(tmp_path, marker).read_bytes())  # the manifest kept
    assert cbuild.published(folder, key) is None
    mod = cbuild.compile_files(NAME, files, "double", args)
    assert not marker.exists()
    assert _steps(mod)
    assert cbuild.published(folder, key) == so


def _wait(paths: list[Path], procs: list[subprocess.Popen]) -> None:
    """Until every one of ``paths`` exists (or a process ended)."""
    while not all(p.exists() for p in paths) and all(p.poll() is None for p in procs):
        time.sleep(0.01)


@pytest.mark.parametrize("lock", [True, False], ids=["locked", "renames alone"])
@pytest.mark.slow
def test_processes_compiling_together_each_load_a_whole_library(cache, tmp_path, lock) -> None:
    """Four processes miss a cold cache at the same moment and compile the same model, three
    times over (three build keys; twice without the lock): each loads a library that steps it
    as the Python model does, and each key is published once. Without the lock (a file
    system without ``flock``) the renames alone keep a half-made library from a reader."""
    builds = [_args() for _ in range(3 if lock else 2)]
    go, x = tmp_path / "go", [0.3, -0.2]
    job = {"name": NAME, "files": generated(MODEL, "double"), "builds": builds, "x": x}
    job["lock"] = lock
    (tmp_path / "job.json").write_text(json.dumps(dict(job, go=str(go))))
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    ready = [tmp_path / f"ready{i}" for i in range(4)]
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", CHILD, str(tmp_path / "job.json"), str(r)],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for r in ready
    ]
    try:
        for k in range(len(builds)):
            _wait([Path(f"{r}.{k}") for r in ready], procs)
            Path(f"{go}.{k}").touch()
        results = [p.communicate(timeout=120) for p in procs]
    finally:
        for p in procs:
            p.kill()
    expected = built(MODEL).numeric.rk4_step(x, [0.1], 0.01)
    for p, (out, err) in zip(procs, results, strict=True):
        assert p.returncode == 0, err
        steps = [json.loads(line) for line in out.splitlines()]
        assert len(steps) == len(builds) and np.allclose(steps, [expected] * len(builds)), out
    assert len([p for p in cache.iterdir() if p.is_dir()]) == len(builds)
