"""The generated controller in the firmware loop (firmware_sim/app) on the host and on QEMU.

Swing-up from down with encoder feedback only (the generated EKF) on both targets, also with
encoder noise and a one-tick actuator delay; the Cortex-M4F run and the host build of the same
float code fed the same encoder counts agree tick by tick; size, heap and stack budgets of the
generated code; the command line. Tests needing arm-none-eabi-gcc / qemu-system-arm skip
without them (with the reason ``modelgen firmware --target cortex-m4f`` gives), except in CI
(``CI`` set), where a missing tool is a failure (``helpers_c.require_arm``).
"""

from __future__ import annotations

import inspect
import json
import subprocess
from pathlib import Path

import helpers_c
import numpy as np
import pytest
import yaml
from helpers_c import require_arm, require_gcc
from PIL import Image

from modelgen.cli import main, make_parser
from modelgen.control.reference import Mode
from modelgen.firmware import FIRMWARE_DURATION, stackusage
from modelgen.firmware import toolchain as tc
from modelgen.firmware.run import (
    csv_columns,
    generated_parts,
    glue_header,
    replay_on_host,
    run_firmware,
)
from modelgen.pipeline import build

# the whole file is in the slow tier (docs/development.md#tests)
pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
#: model -> seconds of a run from rest at the down equilibrium: the settle time (1 to 3.4 s)
#: plus the 3 s hold of the swing-up criterion, with a margin
DURATION = {
    "cartpole": 7.5,
    "furuta": 6.5,
    "pendubot": 5.0,
    # the seed systems with law trajectory (settle 1.3 to 3.3 s)
    "cartpole_trajectory": 7.5,
    "furuta_trajectory": 6.5,
    "pendubot_trajectory": 5.0,
}
HEAP = {"malloc", "free", "calloc", "realloc", "_malloc_r", "_free_r", "_sbrk"}
#: the shipped models with a swing-up: the ones a run from the default x0 (down) can settle
SWINGUP_MODELS = sorted(
    p.stem for p in helpers_c.SEED_MODELS if "swingup" in yaml.safe_load(p.read_text())["control"]
)

_RUNS: dict = {}


def built(model: str):
    """``models/<model>.yaml`` built once per process (``helpers_c.built``)."""
    return helpers_c.built(ROOT / "models" / f"{model}.yaml")


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory):
    """Swing-up runs from rest at the down equilibrium (encoder feedback only, float), built
    and run once per (model, target)."""

    def get(model: str, target: str):
        (require_gcc if target == "host" else require_arm)()
        if (model, target) not in _RUNS:
            out = tmp_path_factory.mktemp(f"{model}-{target}")
            _RUNS[model, target] = run_firmware(built(model), target, DURATION[model], out)
        return _RUNS[model, target]

    return get


def assert_swings_up_within_limits(model: str, r) -> None:
    """The settle criterion (settle_time: within 0.05 of upright, velocities below
    0.1, in BALANCE, held to the end, which is >= 3 s later), the input within its limit and,
    for the cart-pole, the cart within 0.5 m."""
    b = built(model)
    assert r.summary["settled"], r.summary
    assert r.summary["settle_time"] <= r.t[-1] - 3.0, r.summary
    assert Mode.SWINGUP in set(r.mode) and r.mode[-1] == Mode.BALANCE
    lo, hi = next(iter(b.spec.control.limits.values()))
    tol = 2e-7 * max(abs(lo), abs(hi))  # the float limit, as the firmware has it, logged %.9g
    assert np.all(r.u >= lo - tol) and np.all(r.u <= hi + tol)
    if model.startswith("cartpole"):
        assert np.max(np.abs(r.x[:, 0])) <= 0.5


@pytest.mark.parametrize("target", ["host", "cortex-m4f"])
@pytest.mark.parametrize("model", sorted(DURATION))
def test_swingup_from_down(runs, model: str, target: str) -> None:
    r = runs(model, target)
    assert_swings_up_within_limits(model, r)
    assert len(r.t) == int(round(DURATION[model] / built(model).spec.control.sample_time)) + 1
    header = r.csv.read_text().splitlines()[0].split(",")
    assert header == csv_columns(built(model))
    assert r.json.exists()
    # the estimate (from the encoders only) tracks the simulated state once settled
    late = r.t >= r.summary["settle_time"]
    assert np.max(np.abs(r.xhat[late] - r.x[late])) < 0.1


@pytest.mark.parametrize("target", ["host", "cortex-m4f"])
def test_pendubot_with_noise_and_delay(target: str, tmp_path: Path) -> None:
    """Encoder noise of 1 count (std-dev) and a one-tick actuator delay: the estimator
    predicts with the input from two ticks back (the one applied while the delayed
    measurement was taken) and the controller acts on the estimate one tick ahead."""
    model = "pendubot"
    (require_gcc if target == "host" else require_arm)()
    r = run_firmware(
        built(model), target, DURATION[model], tmp_path, noise_counts=1.0, delay_ticks=1
    )
    assert_swings_up_within_limits(model, r)


@pytest.mark.parametrize("model", ["cartpole", "furuta"])
def test_noise_and_delay_on_host(model: str, tmp_path: Path) -> None:
    require_gcc()
    r = run_firmware(
        built(model), "host", DURATION[model], tmp_path, noise_counts=1.0, delay_ticks=1
    )
    assert_swings_up_within_limits(model, r)


def test_delay_compensation_is_what_makes_the_estimate_right(tmp_path: Path) -> None:
    """Furuta with a one-tick actuator delay: the estimator told of it (predicting with the
    input from two ticks back) tracks the swing-up far better than one predicting with the
    last command (measured: velocity RMS error 0.005-0.009 against 0.2-0.36 rad/s)."""
    require_gcc()
    b = built("furuta")
    rms = {}
    for comp in (True, False):
        r = run_firmware(b, "host", 1.0, tmp_path / str(comp), delay_ticks=1, compensate_delay=comp)
        swing = r.mode == Mode.SWINGUP
        rms[comp] = np.sqrt(np.mean((r.xhat[swing] - r.x[swing]) ** 2, axis=0))
    vel = b.numeric.iqd
    assert np.all(rms[True][vel] * 5 < rms[False][vel]), rms


def _mismatch(host: np.ndarray, arm: np.ndarray, rel: float) -> np.ndarray:
    """Ticks and columns where |host - arm| > rel * max(|host|, |arm|, column scale)."""
    scale = np.max(np.abs(arm), axis=0)
    tol = rel * np.maximum(np.maximum(np.abs(host), np.abs(arm)), scale)
    return np.argwhere(np.abs(host - arm) > tol)


@pytest.mark.parametrize("model", sorted(DURATION))
def test_arm_and_host_agree_step_for_step(runs, model: str, tmp_path: Path) -> None:
    """Every tick of the Cortex-M4F run against the host build of the same float code, fed the
    same encoder counts and started from the same estimator state and held input.

    Tolerance 1e-5 * max(|a|, |b|, column scale): newlib's sinf/cosf differ from glibc's in the
    last bits (the estimator's model calls them), and a value crossing zero has no usable
    relative error of its own. The covariance is not restored: it evolves alike on both.
    """
    arm = runs(model, "cortex-m4f")
    host = replay_on_host(built(model), arm, tmp_path, stepwise=True)
    mine = np.column_stack([arm.t, arm.xhat, arm.u, arm.mode])
    assert host.shape == mine.shape
    np.testing.assert_array_equal(host[:, -1], mine[:, -1])  # the same mode every tick
    bad = _mismatch(host, mine, 1e-5)
    assert bad.size == 0, f"first mismatch at tick {bad[0][0]}, column {bad[0][1]}"


@pytest.mark.parametrize("model", sorted(DURATION))
def test_arm_and_host_agree_on_a_free_replay(runs, model: str, tmp_path: Path) -> None:
    """The host build run freely on the recorded counts: the estimator's memory accumulates the
    libm last-bit differences, but they stay bounded and the modes agree."""
    arm = runs(model, "cortex-m4f")
    host = replay_on_host(built(model), arm, tmp_path)
    mine = np.column_stack([arm.t, arm.xhat, arm.u, arm.mode])
    np.testing.assert_array_equal(host[:, -1], mine[:, -1])
    bad = _mismatch(host, mine, 1e-3)
    assert bad.size == 0, f"first mismatch at tick {bad[0][0]}, column {bad[0][1]}"


@pytest.mark.parametrize("model", sorted(DURATION))
def test_host_and_arm_closed_loops_both_settle_alike(runs, model: str) -> None:
    """The full closed loops (float plant on each target) drift apart once an encoder count
    flips, but settle alike."""
    arm, host = runs(model, "cortex-m4f"), runs(model, "host")
    assert abs(arm.summary["settle_time"] - host.summary["settle_time"]) < 0.1
    np.testing.assert_array_equal(arm.counts[:50], host.counts[:50])


@pytest.mark.parametrize("model", sorted(DURATION))
def test_generated_code_budget(runs, model: str) -> None:
    r = runs(model, "cortex-m4f")
    gen = r.summary["sizes"]["generated"]
    assert 0 < gen["text"] + gen["data"] < 16 * 1024, gen
    image = r.summary["sizes"]["image"]
    assert image["text"] > gen["text"]


@pytest.mark.parametrize("model", sorted(DURATION))
def test_no_heap_in_generated_and_app_objects(runs, model: str) -> None:
    r = runs(model, "cortex-m4f")
    tools = tc.arm_tools()
    assert tools is not None
    for obj in (*(f"{model}_{part}.o" for part in generated_parts(built(model))), "app.o"):
        undefined = subprocess.run(
            [tools.nm, "-u", str(r.build_dir / obj)], capture_output=True, text=True, check=True
        ).stdout.split()
        assert not HEAP & set(undefined), (obj, undefined)


@pytest.mark.parametrize("model", sorted(DURATION))
def test_control_step_stack(runs, model: str) -> None:
    r = runs(model, "cortex-m4f")
    bound = stackusage.worst_stack(r.build_dir, "fw_control_step")
    assert not bound.cycle and not bound.dynamic, bound
    assert 0 < bound.bytes < 1024, bound
    assert bound.bytes == r.summary["stack"]["fw_control_step"]
    assert r.summary["stack"][f"{model}_controller_step"] <= bound.bytes
    assert r.summary["stack"][f"{model}_estimator_step"] <= bound.bytes


@pytest.fixture
def cached_build(monkeypatch: pytest.MonkeyPatch) -> None:
    """The command line's ``pipeline.build`` served from ``helpers_c.built``'s cache."""
    import modelgen.pipeline

    def cached(path, plans=None, progress=None):
        with monkeypatch.context() as m:  # helpers_c builds through the real one
            m.setattr(modelgen.pipeline, "build", build)
            return helpers_c.built(Path(path))

    monkeypatch.setattr(modelgen.pipeline, "build", cached)


def test_cli_runs_on_host(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], cached_build: None
) -> None:
    require_gcc()
    rc = main(
        [
            "firmware",
            str(ROOT / "models" / "cartpole.yaml"),
            "--target",
            "host",
            "--duration",
            "0.5",
            "--out",
            str(tmp_path),
            "--x0",
            "theta=0.05",
            "--noise-counts",
            "1",
            "--delay-ticks",
            "1",
            "--json",
        ]
    )
    assert rc == 0
    assert (tmp_path / "cartpole_firmware.csv").exists()
    assert (tmp_path / "cartpole_firmware.json").exists()
    with Image.open(tmp_path / "cartpole_firmware.png") as png:  # the run, plotted beside
        assert png.size[0] > 600 and png.size[1] > 600
    out, err = capsys.readouterr()
    summary = json.loads(out)  # --json: the summary alone on stdout
    assert summary["target"] == "host" and summary["settings"]["delay_ticks"] == 1
    assert err.splitlines()[-1] == (
        f"wrote {tmp_path}/cartpole_firmware.{{csv,json,png}} (build in {tmp_path}/build-host/)"
    )


def test_default_duration() -> None:
    """The command line's and the library's default are one, and (test below) enough."""
    args = make_parser().parse_args(["firmware", "m.yaml", "--target", "host"])
    default = inspect.signature(run_firmware).parameters["duration"].default
    assert args.duration == FIRMWARE_DURATION == default
    assert SWINGUP_MODELS and "cartpole" in SWINGUP_MODELS


@pytest.mark.parametrize("model", SWINGUP_MODELS)
def test_default_duration_shows_every_swingup_settled(model: str, tmp_path: Path) -> None:
    """Each shipped model with a swing-up, from down (the default x0) at the default duration
    on the host: settled (swung up, within the tolerances from the settle time on, held for
    the criterion's 3 s to the end). Measured: cartpole 4.1 s, furuta 2.6 s, pendubot 1.5 s,
    pendubot_report 1.3 s, wheel_pendulum 3.8 s (its wheel free: judged by speed alone, the
    rod balanced within 1e-4 rad); the balance-only models (no swing-up) do not start from
    down."""
    require_gcc()
    r = run_firmware(built(model), "host", FIRMWARE_DURATION, tmp_path)
    assert r.summary["settled"], r.summary
    assert r.summary["settle_time"] <= FIRMWARE_DURATION - 3.0


def _one_error_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("error: ")
    return err[0]


@pytest.mark.parametrize(
    "args,key",
    [
        (["--target", "fpga"], "--target"),
        (["--target", "host", "--duration", "0"], "--duration"),
        (["--target", "host", "--duration", "inf"], "--duration"),
        (["--target", "host", "--duration", "nan"], "--duration"),
        (["--target", "host", "--x0", "nope=1"], "--x0"),
        (["--target", "host", "--delay-ticks", "2"], "--delay-ticks"),
        (["--target", "host", "--noise-counts", "-1"], "--noise-counts"),
        (["--target", "host", "--noise-counts", "nan"], "--noise-counts"),
        (["--target", "host", "--templates", "/nonexistent"], "--templates"),
    ],
)
def test_cli_bad_arguments(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    cached_build: None,
    args: list[str],
    key: str,
) -> None:
    rc = main(["firmware", str(ROOT / "models" / "cartpole.yaml"), "--out", str(tmp_path), *args])
    assert rc == 2
    assert key in _one_error_line(capsys)
    assert not list(tmp_path.iterdir())


def test_cli_without_arm_tools(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """``--target cortex-m4f`` without the ARM tools: one line naming them and the Debian
    packages, exit 2, before the model is even loaded; nothing written."""
    import modelgen.pipeline

    monkeypatch.setenv("PATH", str(tmp_path / "no-tools"))
    monkeypatch.setattr(modelgen.pipeline, "build", lambda path: pytest.fail("built"))
    out = tmp_path / "out"
    rc = main(
        [
            "firmware",
            str(ROOT / "models" / "cartpole.yaml"),
            "--target",
            "cortex-m4f",
            "--out",
            str(out),
        ]
    )
    assert rc == 2
    line = _one_error_line(capsys)
    assert line == f"error: --target cortex-m4f: {tc.missing_tools_message()}"
    assert line.startswith(
        "error: --target cortex-m4f: needs arm-none-eabi-gcc and "
        "qemu-system-arm (missing: arm-none-eabi-gcc, "
    )
    assert line.endswith(
        "; install them with: apt-get install gcc-arm-none-eabi "
        "libnewlib-arm-none-eabi qemu-system-arm"
    )
    assert not out.exists()


def _cartpole_on_host(out: Path) -> list[str]:
    """``modelgen firmware`` on the cart-pole, host target, into ``out``."""
    return [
        "firmware",
        str(ROOT / "models" / "cartpole.yaml"),
        "--target",
        "host",
        "--out",
        str(out),
    ]


def test_cli_compile_error_is_one_line(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    cached_build: None,
) -> None:
    """The compiler refusing the generated code: one line with its first error and where the
    whole output is, exit 2."""
    import modelgen.firmware.run

    require_gcc()
    real = modelgen.firmware.run.generate

    def broken(
        b, scalar: str = "double", templates: Path | None = None, parameters: str | None = None
    ) -> dict[str, str]:
        files = dict(real(b, scalar=scalar, templates=templates, parameters=parameters))
        files["cartpole_model.c"] += "\nnot C at all;\n"
        return files

    monkeypatch.setattr(modelgen.firmware.run, "generate", broken)
    rc = main(_cartpole_on_host(tmp_path))
    assert rc == 2
    line = _one_error_line(capsys)
    log = tmp_path / "build-host" / "cartpole_firmware.log"
    assert (
        line.startswith(
            f"error: gcc failed (exit status 1): {tmp_path}/build-host/cartpole_model.c:"
        )
        and " error: " in line
    )
    assert line.endswith(f"(the command and its whole output: {log})")
    assert "not C at all" in log.read_text()


def test_cli_timeout_is_one_line(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    cached_build: None,
) -> None:
    """The firmware not finishing in time: killed, one line, exit 2."""
    require_gcc()
    real = tc.run_host
    monkeypatch.setattr(tc, "run_host", lambda exe, timeout=60: real(exe, timeout=0.001))
    rc = main(_cartpole_on_host(tmp_path))
    assert rc == 2
    assert _one_error_line(capsys) == (
        f"error: {tmp_path}/build-host/cartpole_firmware did not finish within 0.001 s (killed)"
    )


def test_cli_firmware_failing_is_one_line(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    cached_build: None,
) -> None:
    require_gcc()
    monkeypatch.setattr(
        tc, "run_host", lambda exe, timeout=60: tc.RunResult("", 3, "board: fault\nat pc 0x0\n")
    )
    rc = main(_cartpole_on_host(tmp_path))
    assert rc == 2
    assert _one_error_line(capsys) == (
        f"error: the firmware on host ({tmp_path}/build-host/"
        "cartpole_firmware) exited with status 3: board: fault"
    )


def test_library_checks_its_own_arguments() -> None:
    """The library refuses bad settings in its own terms (ValueError), naming no option of the
    command line (cli.py checks those)."""
    b = built("pendubot")
    x0 = np.zeros(b.derived.nx)
    for call in (
        lambda: glue_header(b, x0, 10, delay_ticks=2),
        lambda: glue_header(b, x0, 10, noise_counts=-1.0),
        lambda: run_firmware(b, "fpga", 1.0),
        lambda: run_firmware(b, "host", 0.0),
    ):
        with pytest.raises(ValueError) as exc:
            call()
        assert "--" not in str(exc.value), exc.value


def test_outputs_must_be_encoder_coordinates(tmp_path: Path) -> None:
    """The firmware measures encoders: an output that is not a coordinate is refused at its
    key, before anything is built."""
    from modelgen.errors import ModelError
    from modelgen.firmware.run import glue_header

    text = (
        (ROOT / "models" / "furuta.yaml")
        .read_text()
        .replace("outputs: [theta1, theta2]", "outputs: [theta1, sin(theta2)]")
    )
    model = tmp_path / "furuta.yaml"
    model.write_text(text)
    b = build(model)
    with pytest.raises(ModelError) as exc:
        glue_header(b, np.zeros(b.derived.nx), 10)
    assert ": outputs.1: " in str(exc.value)


def test_model_latency_sets_the_compensated_delay(tmp_path: Path) -> None:
    """``control.estimator.latency``: the firmware compensates that many ticks whatever the
    simulated plant's delay (0 or 1 otherwise, when told), and with 5 ms of it on a plant
    without delay the pendubot still swings up and balances on the host."""
    from modelgen.firmware.run import glue_header

    require_gcc()
    plain = built("pendubot")
    x0 = np.zeros(plain.derived.nx)
    assert "#define FW_DELAY_TICKS 0\n" in glue_header(plain, x0, 10)
    assert "#define FW_DELAY_TICKS 1\n" in glue_header(plain, x0, 10, delay_ticks=1)
    assert "#define FW_DELAY_TICKS 0\n" in glue_header(
        plain, x0, 10, delay_ticks=1, compensate_delay=False
    )
    text = (ROOT / "models" / "pendubot.yaml").read_text()
    old = "    process_noise: {theta1_dot: 0.02, theta2_dot: 0.02}\n"
    model = tmp_path / "pendubot.yaml"
    model.write_text(text.replace(old, old + "    latency: 0.005\n"))
    b = build(model)
    assert "#define FW_DELAY_TICKS 5\n" in glue_header(b, x0, 10, delay_ticks=1)
    r = run_firmware(b, "host", DURATION["pendubot"], tmp_path / "fw")
    assert_swings_up_within_limits("pendubot", r)


def test_glue_header_from_a_users_template(tmp_path: Path) -> None:
    """``fw_glue.h`` comes from ``fw_glue.h.j2``: a copy in a folder of the user's replaces the
    shipped one, in `glue_header` and in the build of ``modelgen firmware --templates``; the
    environment is strict
    (a name the view-model does not have is an error, not an empty string)."""
    import jinja2

    from modelgen.resources import templates_dir

    require_gcc()
    b = built("pendubot")
    x0 = np.zeros(b.derived.nx)
    end = "#endif /* FW_GLUE_H */"
    mine = tmp_path / "templates"
    mine.mkdir()
    shipped = (templates_dir() / "fw_glue.h.j2").read_text()
    (mine / "fw_glue.h.j2").write_text(shipped.replace(end, "#define FW_BOARD_REV 3\n" + end))
    glue = glue_header(b, x0, 10, templates=mine)
    assert glue == glue_header(b, x0, 10).replace(end, "#define FW_BOARD_REV 3\n" + end)
    model, out = ROOT / "models" / "pendubot.yaml", tmp_path / "fw"
    argv = ["firmware", model, "--target", "host", "--duration", "0.05", "--out", out]
    assert main([*map(str, argv), "--templates", str(mine)]) == 0
    assert "#define FW_BOARD_REV 3\n" in (out / "build-host" / "fw_glue.h").read_text()
    (mine / "fw_glue.h.j2").write_text("#define X {{ g.no_such_setting }}\n")
    with pytest.raises(jinja2.UndefinedError):
        glue_header(b, x0, 10, templates=mine)
