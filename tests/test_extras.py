"""The optional parts (``pyproject.toml``'s extras, :mod:`modelgen.extras`): the core commands
run without them, and a command that needs one says how to install it, in one line, exit 2.

A missing package is simulated by ``sys.modules[name] = None`` (its import then fails)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from modelgen.cli import main
from modelgen.extras import EXTRAS, install_line

ROOT = Path(__file__).resolve().parent.parent
#: what the extras pull in besides the modules modelgen imports from them
PULLED = ("trimesh", "dask")
HIDDEN = sorted({m for modules in EXTRAS.values() for m in modules} | set(PULLED))


def _project() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]


def _names(requirements: list[str]) -> set[str]:
    """The distributions of ``requirements`` (``name[extras]>=x``), lower case."""
    return {re.match(r"[A-Za-z0-9._-]+(\[[^\]]*\])?", r).group(0).lower() for r in requirements}


def _missing_line(user: str, extra: str) -> str:
    return f"error: {user} needs the {extra} extra: {install_line(extra)}\n"


def test_each_extra_lists_the_modules_modelgen_takes_from_it() -> None:
    extras = _project()["optional-dependencies"]
    for extra, modules in EXTRAS.items():
        assert _names(extras[extra]) == set(modules), extra


def test_the_core_carries_no_extra() -> None:
    core = _names(_project()["dependencies"])
    for extra, modules in EXTRAS.items():
        assert not core & set(modules), f"{sorted(core & set(modules))} of {extra} are core"
    assert {"casadi", "tqdm"} <= core, "trajopt and the progress bars are core"


def test_all_and_test_install_every_extra() -> None:
    extras = _project()["optional-dependencies"]
    assert _names(extras["all"]) == {f"modelgen[{','.join(EXTRAS)}]"}
    assert "modelgen[all]" in _names(extras["test"])


@pytest.mark.parametrize("module", EXTRAS["urdf"])
def test_import_urdf_without_the_urdf_extra(monkeypatch, capsys, module: str) -> None:
    monkeypatch.setitem(sys.modules, module, None)
    status = main(["import", "urdf", str(ROOT / "tests" / "data" / "cartpole.urdf")])
    out, err = capsys.readouterr()
    assert (status, out, err) == (2, "", _missing_line("modelgen import urdf", "urdf"))


@pytest.mark.parametrize("module", ["optuna", "sqlalchemy"])
def test_tune_without_the_tune_extra(monkeypatch, capsys, tmp_path, module: str) -> None:
    monkeypatch.setitem(sys.modules, module, None)
    out_dir = tmp_path / "tune"
    status = main(["tune", str(ROOT / "models" / "pendubot.yaml"), "--out", str(out_dir)])
    out, err = capsys.readouterr()
    assert (status, out, err) == (2, "", _missing_line("modelgen tune", "tune"))
    assert not out_dir.exists()


def test_tune_on_a_scheduler_without_dask(monkeypatch, capsys, tmp_path) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)
    out_dir = tmp_path / "tune"
    cmd = ["tune", str(ROOT / "models" / "pendubot.yaml"), "--out", str(out_dir)]
    status = main(cmd + ["--scheduler", "tcp://127.0.0.1:1"])
    out, err = capsys.readouterr()
    assert (status, out, err) == (2, "", _missing_line("modelgen tune --scheduler", "tune"))
    assert not out_dir.exists()


def test_core_commands_run_without_the_extras(tmp_path) -> None:
    """``--help``, ``derive`` and ``simulate`` in a process where no extra can be imported."""
    script = (
        "import sys\n"
        f"sys.modules.update(dict.fromkeys({HIDDEN!r}))\n"
        "from modelgen.cli import main\n"
        "try:\n"
        "    main(['--help'])\n"
        "except SystemExit as exc:\n"
        "    assert exc.code == 0, exc.code\n"
        f"assert main(['derive', {str(ROOT / 'models' / 'cartpole.yaml')!r}, '--out', "
        f"{str(tmp_path / 'gen')!r}]) == 0\n"
        f"assert main(['simulate', {str(ROOT / 'models' / 'cartpole.yaml')!r}, '--duration', "
        f"'0.5', '--out', {str(tmp_path / 'sim')!r}]) == 0\n"
    )
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.run(
        [sys.executable, "-c", script], cwd=tmp_path, env=env, capture_output=True, text=True
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "usage: modelgen" in proc.stdout
    assert (tmp_path / "gen" / "cartpole" / "analysis.json").is_file()
    assert (tmp_path / "sim" / "cartpole_simulation.json").is_file()
