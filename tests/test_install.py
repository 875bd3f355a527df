"""modelgen as a user installs it: a wheel built from the sources, installed into a fresh venv
outside the repository, every command run from another working directory on a model file given
by path.

The wheel is built without network access (``--no-build-isolation``, setuptools is a test
extra). The venv gets modelgen only from that wheel; its dependencies come from the interpreter
that runs the tests (a ``.pth`` file naming its site-packages, searched after the venv's own),
so nothing is downloaded and the test checks that the imported modelgen is the wheel's.

The core commands run with the extras' packages hidden (a ``.pth`` hook of the venv makes them
unimportable, ``HIDE`` in the environment naming them), as after ``pip install .`` alone; a
command that needs an extra says how to install it.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from collections.abc import Sequence
from pathlib import Path

import pytest
from helpers_c import ROOT

from modelgen.extras import EXTRAS, install_line

# the whole file is in the slow tier (docs/development.md#tests)
pytestmark = [pytest.mark.slow, pytest.mark.wheel]

#: what a wheel must carry besides the Python modules
DATA = {
    "templates": ("*.j2",),
    "firmware_sim": ("app/*.c", "app/*.h", "board/*", "demo/*.c"),
}
SOURCES = ("pyproject.toml", "README.md", "modelgen", "templates", "firmware_sim")
#: the extras' packages, and what they pull in, that a core install lacks
EXTRA_MODULES = sorted({m for modules in EXTRAS.values() for m in modules} | {"trimesh", "dask"})
#: the venv's hook: the modules named in ``$HIDE`` cannot be imported
HIDE_HOOK = (
    "import os, sys; sys.modules.update(dict.fromkeys(os.environ.get('HIDE', '').split()))\n"
)


def _run(
    cmd: list,
    cwd: Path,
    timeout: float = 600,
    pythonpath: Path | None = None,
    hide: Sequence[str] = (),
    status: int = 0,
) -> subprocess.CompletedProcess:
    """``cmd`` in ``cwd``, the modules ``hide`` unimportable in the venv; exit ``status``."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "HIDE")}
    if pythonpath is not None:
        env["PYTHONPATH"] = str(pythonpath)
    env["HIDE"] = " ".join(hide)
    proc = subprocess.run(
        [str(c) for c in cmd], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout
    )
    assert proc.returncode == status, (
        f"`{' '.join(map(str, cmd))}` exited {proc.returncode}:\n"
        f"{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}"
    )
    return proc


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """``pip wheel`` on a copy of the sources (the checkout gets no build/ or egg-info)."""
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    src.mkdir()
    for name in SOURCES:
        if (ROOT / name).is_dir():
            shutil.copytree(
                ROOT / name,
                src / name,
                ignore=shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info"),
            )
        else:
            shutil.copy2(ROOT / name, src / name)
    _run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            ".",
            "--no-deps",
            "--no-build-isolation",
            "--no-index",
            "-w",
            tmp / "dist",
            "-q",
        ],
        cwd=src,
    )
    (found,) = (tmp / "dist").glob("modelgen-*.whl")
    return found


@pytest.fixture(scope="module")
def venv(wheel: Path, tmp_path_factory) -> Path:
    """A fresh venv holding the wheel; returns its ``bin`` folder."""
    root = tmp_path_factory.mktemp("venv") / "env"
    _run([sys.executable, "-m", "venv", root], cwd=root.parent)
    bindir = root / "bin"
    purelib = Path(
        _run(
            [bindir / "python", "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
            cwd=root,
        ).stdout.strip()
    )
    # the wheel first: once the dependencies' .pth is in, pip would see the tested checkout's
    # own modelgen there as "already satisfied"
    _run(
        [bindir / "python", "-m", "pip", "install", "--no-deps", "--no-index", "-q", wheel],
        cwd=root,
    )
    ours = {sysconfig.get_paths()[k] for k in ("purelib", "platlib")}
    (purelib / "zz_test_dependencies.pth").write_text("\n".join(sorted(ours)) + "\n")
    (purelib / "zz_test_hide.pth").write_text(HIDE_HOOK)
    return bindir


@pytest.fixture(scope="module")
def workdir(tmp_path_factory) -> Path:
    """A working directory outside the repository, holding a copy of one model file."""
    work = tmp_path_factory.mktemp("user")
    (work / "models").mkdir()
    shutil.copy2(ROOT / "models" / "pendubot.yaml", work / "models" / "pendubot.yaml")
    return work


def test_wheel_carries_templates_and_firmware(wheel: Path) -> None:
    with zipfile.ZipFile(wheel) as z:
        members = set(z.namelist())
    for folder, patterns in DATA.items():
        want = {
            f"modelgen/{folder}/{p.relative_to(ROOT / folder).as_posix()}"
            for pat in patterns
            for p in (ROOT / folder).glob(pat)
            if p.is_file()
        }
        assert want, f"nothing matches {patterns} in {folder}/"
        assert want <= members, f"{wheel.name} lacks {sorted(want - members)}"


def test_installed_modelgen_is_the_wheels(venv: Path, workdir: Path) -> None:
    out = _run(
        [
            venv / "python",
            "-c",
            "import modelgen.resources as r; import modelgen; "
            "print(modelgen.__file__); print(r.templates_dir()); "
            "print(r.firmware_dir('app'))",
        ],
        cwd=workdir,
    ).stdout.split("\n")
    for line in out[:3]:
        assert Path(line).resolve().is_relative_to(venv.parent.resolve()), (
            f"{line} is not inside the venv: the test did not import the wheel"
        )
    version = _run([venv / "modelgen", "--version"], cwd=workdir).stdout
    assert version.split() == ["modelgen", "0.1.0"], version


def test_derive_from_the_wheel_writes_what_the_checkout_writes(
    venv: Path, workdir: Path, tmp_path: Path
) -> None:
    proc = _run(
        [venv / "modelgen", "derive", "models/pendubot.yaml", "--out", "gen"],
        cwd=workdir,
        hide=EXTRA_MODULES,
    )
    assert "wrote" in proc.stdout
    ours = tmp_path / "ours"
    _run(
        [sys.executable, "-m", "modelgen", "derive", "models/pendubot.yaml", "--out", ours],
        cwd=workdir,
        pythonpath=ROOT,
    )
    theirs = workdir / "gen" / "pendubot"
    names = sorted(f.name for f in (ours / "pendubot").iterdir())
    assert names == sorted(f.name for f in theirs.iterdir())
    for n in names:
        assert (theirs / n).read_bytes() == (ours / "pendubot" / n).read_bytes(), n


def test_simulate_from_the_wheel(venv: Path, workdir: Path) -> None:
    proc = _run(
        [venv / "modelgen", "simulate", "models/pendubot.yaml", "--out", "sim"],
        cwd=workdir,
        hide=EXTRA_MODULES,
    )
    for ext in ("csv", "json", "png"):
        assert (workdir / "sim" / f"pendubot_simulation.{ext}").is_file(), proc.stdout
    summary = json.loads((workdir / "sim" / "pendubot_simulation.json").read_text())
    assert summary["settled"], summary


def test_firmware_on_host_from_the_wheel(venv: Path, workdir: Path) -> None:
    proc = _run(
        [
            venv / "modelgen",
            "firmware",
            "models/pendubot.yaml",
            "--target",
            "host",
            "--duration",
            "3",
            "--out",
            "fw",
        ],
        cwd=workdir,
    )
    written = sorted(p.name for p in (workdir / "fw").rglob("*") if p.is_file())
    assert any(n.endswith(".json") for n in written), (written, proc.stdout)


def test_robustness_from_the_wheel(venv: Path, workdir: Path) -> None:
    _run(
        [
            venv / "modelgen",
            "robustness",
            "models/pendubot.yaml",
            "--steps",
            "3",
            "--jobs",
            "2",
            "--quiet",
            "--out",
            "rob",
        ],
        cwd=workdir,
    )
    report = json.loads((workdir / "rob" / "robustness.json").read_text())
    assert report["criteria"], report


def test_derive_with_customised_templates(venv: Path, workdir: Path) -> None:
    """``derive --templates DIR``: a user's copy of one shipped template replaces it; the other
    files are the shipped templates' output, unchanged."""
    ours = workdir / "my_templates"
    ours.mkdir()
    shipped = (ROOT / "templates" / "model.c.j2").read_text()
    marker = "/* Reviewed for the bench, board rev. B. */\n"
    (ours / "model.c.j2").write_text(shipped.replace("#include", marker + "#include", 1))
    _run([venv / "modelgen", "derive", "models/pendubot.yaml", "--out", "plain"], cwd=workdir)
    _run(
        [
            venv / "modelgen",
            "derive",
            "models/pendubot.yaml",
            "--out",
            "custom",
            "--templates",
            ours,
        ],
        cwd=workdir,
    )
    plain, custom = workdir / "plain" / "pendubot", workdir / "custom" / "pendubot"
    assert marker in (custom / "pendubot_model.c").read_text()
    assert marker not in (plain / "pendubot_model.c").read_text()
    for f in sorted(plain.iterdir()):
        if f.name != "pendubot_model.c":
            assert f.read_bytes() == (custom / f.name).read_bytes(), f.name


def test_templates_folder_is_checked(venv: Path, workdir: Path) -> None:
    bogus = workdir / "bogus"
    bogus.mkdir(exist_ok=True)
    (bogus / "nonsense.c.j2").write_text("x")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    proc = subprocess.run(
        [
            str(venv / "modelgen"),
            "derive",
            "models/pendubot.yaml",
            "--out",
            "never",
            "--templates",
            str(bogus),
        ],
        cwd=workdir,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and "--templates" in proc.stderr, proc.stderr
    assert "nonsense.c.j2" in proc.stderr
    assert not (workdir / "never").exists()


def _metadata(wheel: Path) -> list[tuple[str, str]]:
    """The (field, value) lines of the wheel's METADATA headers."""
    with zipfile.ZipFile(wheel) as z:
        (name,) = [n for n in z.namelist() if n.endswith(".dist-info/METADATA")]
        head = z.read(name).decode().split("\n\n", 1)[0]
    return [tuple(line.split(": ", 1)) for line in head.splitlines() if ": " in line]


def test_wheel_declares_the_extras(wheel: Path) -> None:
    meta = _metadata(wheel)
    assert {v for k, v in meta if k == "Provides-Extra"} >= {*EXTRAS, "all", "test"}
    core = [v for k, v in meta if k == "Requires-Dist" and "extra ==" not in v]
    for extra, modules in EXTRAS.items():
        wanted = [v for k, v in meta if k == "Requires-Dist" and f'extra == "{extra}"' in v]
        for module in modules:
            assert any(v.lower().startswith(module) for v in wanted), (extra, module, wanted)
            assert not any(v.lower().startswith(module) for v in core), (module, core)


def test_import_urdf_from_the_wheel_without_the_extra(venv: Path, workdir: Path) -> None:
    urdf = ROOT / "tests" / "data" / "cartpole.urdf"
    proc = _run(
        [venv / "modelgen", "import", "urdf", urdf],
        cwd=workdir,
        hide=EXTRA_MODULES,
        status=2,
    )
    assert proc.stderr == (
        f"error: modelgen import urdf needs the urdf extra: {install_line('urdf')}\n"
    )
    with_it = _run([venv / "modelgen", "import", "urdf", urdf], cwd=workdir)
    ours = _run(
        [sys.executable, "-m", "modelgen", "import", "urdf", urdf], cwd=workdir, pythonpath=ROOT
    )
    assert with_it.stdout == ours.stdout and "\nbodies:" in ours.stdout
