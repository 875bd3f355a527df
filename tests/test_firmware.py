"""The generated controller in the firmware loop (firmware_sim/app) on the host and on QEMU.

Balance from near upright on both targets; the Cortex-M4F run and the host build of the same
float code fed the same encoder counts agree tick by tick; size, heap and stack budgets of the
generated code. Tests needing arm-none-eabi-gcc / qemu-system-arm skip without them, except in
CI (``CI`` set), where a missing tool is a failure.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from modelgen import toolchain as tc
from modelgen.cli import main
from modelgen.firmware import csv_columns, replay_on_host, run_firmware
from modelgen.pipeline import build

ROOT = Path(__file__).resolve().parents[1]
#: model -> (state index of the pole angle, seconds of a balance run)
BALANCE = {"cartpole": (2, 5.0), "pendubot": (1, 4.0), "furuta": (1, 5.0)}
SWINGUP_DURATION = 15.0
HEAP = {"malloc", "free", "calloc", "realloc", "_malloc_r", "_free_r", "_sbrk"}


def require_arm() -> None:
    """Skip (locally) or fail (in CI) when an ARM tool is missing."""
    missing = tc.missing_tools()
    if missing:
        msg = "missing ARM tools: " + ", ".join(missing)
        if os.environ.get("CI"):
            pytest.fail(msg + " (CI must have them)")
        pytest.skip(msg)


def require_gcc() -> None:
    if shutil.which("gcc") is None:
        if os.environ.get("CI"):
            pytest.fail("no host gcc (CI must have it)")
        pytest.skip("no host gcc")


_BUILT: dict = {}
_RUNS: dict = {}


def built(model: str):
    if model not in _BUILT:
        _BUILT[model] = build(ROOT / "models" / f"{model}.yaml")
    return _BUILT[model]


def upright_plus(model: str) -> np.ndarray:
    b = built(model)
    x0 = np.array(b.analysis.equilibria[b.design.equilibrium], dtype=float)
    x0[BALANCE[model][0]] += 0.05
    return x0


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory):
    """Balance runs, built and run once per (model, target)."""
    def get(model: str, target: str):
        (require_gcc if target == "host" else require_arm)()
        if (model, target) not in _RUNS:
            out = tmp_path_factory.mktemp(f"{model}-{target}")
            _RUNS[model, target] = run_firmware(built(model), target, BALANCE[model][1], out,
                                                upright_plus(model))
        return _RUNS[model, target]
    return get


@pytest.mark.parametrize("target", ["host", "cortex-m4f"])
@pytest.mark.parametrize("model", sorted(BALANCE))
def test_balance_settles(runs, model: str, target: str) -> None:
    r = runs(model, target)
    assert r.summary["settled"], r.summary
    assert r.summary["settle_time"] < 2.0
    assert len(r.t) == int(round(BALANCE[model][1] / built(model).spec.control.sample_time)) + 1
    assert set(r.mode) == {2}
    header = r.csv.read_text().splitlines()[0].split(",")
    assert header == csv_columns(built(model))
    assert r.json.exists()


def _mismatch(host: np.ndarray, arm: np.ndarray, rel: float) -> np.ndarray:
    """Ticks and columns where |host - arm| > rel * max(|host|, |arm|, column scale)."""
    scale = np.max(np.abs(arm), axis=0)
    tol = rel * np.maximum(np.maximum(np.abs(host), np.abs(arm)), scale)
    return np.argwhere(np.abs(host - arm) > tol)


@pytest.mark.parametrize("model", sorted(BALANCE))
def test_arm_and_host_agree_step_for_step(runs, model: str, tmp_path: Path) -> None:
    """Every tick of the Cortex-M4F run against the host build of the same float code, fed the
    same encoder counts and started from the same estimator state and held input.

    Tolerance 1e-5 * max(|a|, |b|, column scale): newlib's sinf/cosf differ from glibc's in the
    last bits (the model-based estimator calls them), and a value crossing zero has no usable
    relative error of its own. Observed: <= 2e-8.
    """
    arm = runs(model, "cortex-m4f")
    host = replay_on_host(built(model), arm, tmp_path, stepwise=True)
    mine = np.column_stack([arm.t, arm.xhat, arm.u, arm.mode])
    assert host.shape == mine.shape
    np.testing.assert_array_equal(host[:, -1], mine[:, -1])  # the same mode every tick
    bad = _mismatch(host, mine, 1e-5)
    assert bad.size == 0, f"first mismatch at tick {bad[0][0]}, column {bad[0][1]}"


@pytest.mark.parametrize("model", sorted(BALANCE))
def test_arm_and_host_agree_on_a_free_replay(runs, model: str, tmp_path: Path) -> None:
    """The host build run freely on the recorded counts: the estimator's memory accumulates the
    libm last-bit differences (pendubot at 1 kHz: up to ~8e-5 of the column scale; cartpole
    and furuta: bit-identical), but they stay bounded and the modes agree."""
    arm = runs(model, "cortex-m4f")
    host = replay_on_host(built(model), arm, tmp_path)
    mine = np.column_stack([arm.t, arm.xhat, arm.u, arm.mode])
    np.testing.assert_array_equal(host[:, -1], mine[:, -1])
    bad = _mismatch(host, mine, 1e-3)
    assert bad.size == 0, f"first mismatch at tick {bad[0][0]}, column {bad[0][1]}"


@pytest.mark.parametrize("model", sorted(BALANCE))
def test_host_and_arm_closed_loops_both_settle_alike(runs, model: str) -> None:
    """The full closed loops (float plant on each target) drift apart once an encoder count
    flips, but settle alike."""
    arm, host = runs(model, "cortex-m4f"), runs(model, "host")
    assert abs(arm.summary["settle_time"] - host.summary["settle_time"]) < 0.1
    np.testing.assert_array_equal(arm.counts[:50], host.counts[:50])


@pytest.mark.parametrize("model", sorted(BALANCE))
def test_generated_code_budget(runs, model: str) -> None:
    r = runs(model, "cortex-m4f")
    gen = r.summary["sizes"]["generated"]
    assert 0 < gen["text"] + gen["data"] < 16 * 1024, gen
    image = r.summary["sizes"]["image"]
    assert image["text"] > gen["text"]


@pytest.mark.parametrize("model", sorted(BALANCE))
def test_no_heap_in_generated_and_app_objects(runs, model: str) -> None:
    r = runs(model, "cortex-m4f")
    tools = tc.arm_tools()
    assert tools is not None
    for obj in (f"{model}_model.o", f"{model}_controller.o", "estimator.o", "app.o"):
        undefined = subprocess.run([tools.nm, "-u", str(r.build_dir / obj)], capture_output=True,
                                   text=True, check=True).stdout.split()
        assert not HEAP & set(undefined), (obj, undefined)


@pytest.mark.parametrize("model", sorted(BALANCE))
def test_control_step_stack(runs, model: str) -> None:
    r = runs(model, "cortex-m4f")
    bound = tc.worst_stack(r.build_dir, "fw_control_step")
    assert not bound.cycle and not bound.dynamic, bound
    assert 0 < bound.bytes < 1024, bound
    assert bound.bytes == r.summary["stack"]["fw_control_step"]
    assert r.summary["stack"][f"{model}_controller_step"] <= bound.bytes


@pytest.mark.parametrize("target", ["host", "cortex-m4f"])
@pytest.mark.parametrize("model", ["cartpole", "furuta", "pendubot"])
def test_swingup_from_down(model: str, target: str, tmp_path: Path) -> None:
    (require_gcc if target == "host" else require_arm)()
    b = built(model)
    if b.spec.control.swingup is None:
        pytest.skip(f"{model} has no control.swingup")
    r = run_firmware(b, target, SWINGUP_DURATION, tmp_path)  # x0: the down equilibrium
    assert r.summary["settled"], r.summary
    assert 0 in set(r.mode) and r.mode[-1] == 2


def test_cli_runs_on_host(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    require_gcc()
    rc = main(["firmware", str(ROOT / "models" / "cartpole.yaml"), "--target", "host",
               "--duration", "0.5", "--out", str(tmp_path), "--x0", "theta=0.05"])
    assert rc == 0
    assert (tmp_path / "cartpole_firmware.csv").exists()
    assert (tmp_path / "cartpole_firmware.json").exists()
    assert '"target": "host"' in capsys.readouterr().out


@pytest.mark.parametrize("args", [["--target", "fpga"], ["--target", "host", "--duration", "0"],
                                  ["--target", "host", "--x0", "nope=1"]])
def test_cli_bad_arguments(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                           args: list[str]) -> None:
    rc = main(["firmware", str(ROOT / "models" / "cartpole.yaml"), "--out", str(tmp_path), *args])
    assert rc == 2
    assert capsys.readouterr().err.startswith("error: ")
    assert not list(tmp_path.iterdir())
