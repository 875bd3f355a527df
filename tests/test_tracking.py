"""Tracking and the summed PIDs on the cart-pole, on the Python reference plant.

Closed loop: the generated C controller at 100 Hz, the plant integrated by
``NumericModel.rk4_step`` (independent of the generated C) at 1 ms, from upright at rest.
Criteria: each step of the reference reached within 0.02 m in 4 s of its change,
the pole within 0.2 rad throughout; the sine tracked with the pole upright and the RMS error
reported (by ``modelgen.sim.tracking``, which the ``modelgen simulate`` summary uses).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from helpers_c import ROOT, built

from modelgen.cli import main
from modelgen.control.reference import Mode, PyController
from modelgen.sim.simulate import initial_state, simulate
from modelgen.sim.tracking import tracking_errors

# the whole file is in the slow tier (docs/development.md#tests)
pytestmark = pytest.mark.slow

MODELS = ROOT / "models"
STEPS = (0.0, 5.0, 10.0)  # the reference changes here
REACH_TIME, REACH_TOL, POLE_TOL = 4.0, 0.02, 0.2


def _run(name: str, duration: float = 15.0):
    b = built(MODELS / f"{name}.yaml")
    return b, simulate(b, initial_state(b, {"theta": 0.0}), duration, plant="python", substeps=10)


def _reference(b, run) -> np.ndarray:
    """x_ref(t) of the cart from the model's reference expression (sympy, evaluated here)."""
    import sympy as sp

    from modelgen.model.sym import symbol

    expr = b.spec.control.balance.reference["x"]
    f = sp.lambdify(
        symbol("t"), expr, modules=[{"step": lambda a: np.where(a < 0, 0.0, 1.0)}, "numpy"]
    )
    return np.broadcast_to(np.asarray(f(run.t), dtype=float), run.t.shape)


@pytest.mark.parametrize("name", ["cartpole_steps", "cartpole_pid"])
def test_steps_reached_within_4_s(name: str) -> None:
    b, run = _run(name)
    assert len(run.t) == 1501, "the run stopped early"
    xr = _reference(b, run)
    # the reference is the thesis's: 0.25, -0.25, 0.15 m
    for t0, want in zip(STEPS, (0.25, -0.25, 0.15), strict=True):
        assert xr[np.searchsorted(run.t, t0 + 1.0)] == pytest.approx(want)
    err = np.abs(run.x[:, 0] - xr)
    for t0 in STEPS:
        hold = (run.t >= t0 + REACH_TIME) & (run.t < t0 + 5.0)
        assert np.all(err[hold] <= REACH_TOL), (
            f"{name}: after the change at {t0} s the cart is {err[hold].max():.4f} m off at "
            f"{REACH_TIME} s and later"
        )
    assert np.max(np.abs(run.x[:, 2])) < POLE_TOL
    assert np.all(run.mode == Mode.BALANCE)
    assert np.max(np.abs(run.u)) <= 5.0
    assert np.max(np.abs(run.x[:, 0])) < 0.5  # the rail


def test_sine_tracked_with_the_pole_upright(capsys) -> None:
    b, run = _run("cartpole_sine")
    assert len(run.t) == 1501
    xr = 0.3 * np.sin(2.0 * run.t)
    err = run.x[:, 0] - xr
    got = tracking_errors(b, run)
    assert got["x"]["rms"] == pytest.approx(float(np.sqrt(np.mean(err**2))), rel=1e-12)
    assert got["x"]["max"] == pytest.approx(float(np.max(np.abs(err))), rel=1e-12)
    assert set(got) == {"x", "x_dot", "theta", "theta_dot"}
    assert np.max(np.abs(run.x[:, 2])) < POLE_TOL
    late = run.t >= 5.0  # after the start-up transient the cart follows the sine closely
    assert np.max(np.abs(err[late])) < 0.01
    assert got["x"]["rms"] < 0.1
    with capsys.disabled():
        print(
            f"\ncartpole_sine: RMS x error {got['x']['rms']:.4f} m over 15 s, "
            f"{np.sqrt(np.mean(err[late] ** 2)):.5f} m after 5 s"
        )


def test_simulate_summary_reports_tracking_rms(tmp_path, capsys) -> None:
    assert (
        main(
            [
                "simulate",
                str(MODELS / "cartpole_steps.yaml"),
                "--x0",
                "theta=0",
                "--duration",
                "6",
                "--out",
                str(tmp_path),
            ]
        )
        == 0
    )
    capsys.readouterr()
    summary = json.loads((tmp_path / "cartpole_steps_simulation.json").read_text())
    b, run = _run("cartpole_steps", 6.0)
    err = run.x[:, 0] - _reference(b, run)
    # the command runs the C plant, this the Python one: the same run within integration noise
    assert summary["tracking"]["x"]["rms"] == pytest.approx(np.sqrt(np.mean(err**2)), rel=1e-6)
    assert set(summary["tracking"]) == {"x"}


def test_pid_integrators_reset_and_antiwindup() -> None:
    """The integrators start at zero on entering balance, hold while the output saturates,
    and C and Python agree step for step through saturation."""
    b = built(MODELS / "cartpole_pid.yaml")
    laws = b.laws
    py = PyController(b.derived, laws)
    from helpers_c import c_model

    cc = c_model(MODELS / "cartpole_pid.yaml", "double").controller()
    saturated = held = 0
    for k in range(300):
        t = 0.01 * k
        # the cart from -0.49 m, inside its 0.5 m travel (0.74 m off the reference 0.25: kp e
        # alone is 5.9 N > 5 N) to the reference, the pole wiggling: saturated at first, then not
        xk = np.array([-0.49 + 0.74 * k / 299, 0.0, 0.02 * np.sin(0.3 * k), 0.0])
        z_before = py.z.copy()
        u_p, m_p = py.step(xk, t)
        u_c, m_c = cc.step(xk, t)
        assert m_p == m_c == Mode.BALANCE
        assert u_c == pytest.approx(u_p, rel=1e-12, abs=1e-12)
        if abs(u_p[0]) >= 5.0:
            saturated += 1
            held += bool(np.all(py.z == z_before))
    assert 0 < saturated < 300 and saturated == held  # no integration while saturated
    # re-entering balance resets: a FAULT step, then balance from zero integrators
    assert np.any(py.z != 0)
    py.step(np.full(4, np.nan), 3.0)
    cc.step(np.full(4, np.nan), 3.0)
    u_p, _ = py.step(np.array([0.25, 0, 0, 0]), 3.01)
    u_c, _ = cc.step(np.array([0.25, 0, 0, 0]), 3.01)
    assert np.all(py.z == 0) and u_p == pytest.approx(u_c, abs=1e-15)


def test_pid_design_in_analysis_json(tmp_path) -> None:
    assert main(["derive", str(MODELS / "cartpole_pid.yaml"), "--out", str(tmp_path)]) == 0
    bal = json.loads((tmp_path / "cartpole_pid" / "analysis.json").read_text())["balance"]
    assert bal["method"] == "pid"
    assert bal["pid"]["x"] == {"kp": -7.914, "ki": -4.132, "kd": -5.653}  # the file's gains
    assert bal["K"] == [[-7.914, -5.653, -28.63, -5.238]]  # kp, kd in state order
    assert bal["integrated_states"] == ["theta", "x"]
    assert bal["Ki"] == [[0.0, -4.132]]
    eig = np.array(bal["closed_loop_eigenvalues"])
    assert eig.shape == (6, 2)  # the augmented loop: 4 states + 2 integrators
    assert np.max(np.hypot(eig[:, 0], eig[:, 1])) <= 1 + 1e-9


BAD_PID = [
    (
        "method: dlqr\n    Q: [20, 0, 9, 0]\n    R: 1\n",
        "    pid: {x: {kp: 1, ki: 0, kd: 1}}\n",
        "control.balance.pid",
        "pid gains need method: pid",
    ),
    (
        "method: pid\n    pid: {theta: {kp: 1, kd: 1}}\n",
        "",
        "control.balance.pid.theta.ki",
        "missing",
    ),
    (
        "method: pid\n    pid: {theta: {kp: 1, ki: 0, kd: 1, kf: 2}}\n",
        "",
        "control.balance.pid.theta.kf",
        "unknown key",
    ),
    (
        "method: pid\n    pid: {x_dot: {kp: 1, ki: 0, kd: 1}}\n",
        "",
        "control.balance.pid.x_dot",
        "not a coordinate",
    ),
    (
        "method: pid\n    pid: {theta: {kp: one, ki: 0, kd: 1}}\n",
        "",
        "control.balance.pid.theta.kp",
        "",
    ),
    ("method: pid\n", "", "control.balance.pid", "missing"),
    ("method: pid\n    pid: {}\n", "", "control.balance.pid", "at least one"),
    (
        "method: pid\n    pid: {theta: {kp: 28.63, ki: 0, kd: 5.238}}\n",
        "",
        "control.balance.pid",
        "do not stabilise",
    ),
]


@pytest.mark.parametrize(("method", "extra", "key", "words"), BAD_PID)
def test_bad_pid_specs_are_refused(tmp_path, capsys, method, extra, key, words) -> None:
    text = (MODELS / "cartpole_steps.yaml").read_text()
    text = text.replace("method: dlqr\n    Q: [20, 0, 9, 0]\n    R: 1\n", method + extra)
    bad = tmp_path / "bad.yaml"
    bad.write_text(text)
    out = tmp_path / "out"
    assert main(["derive", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"error: {bad}:") and f": {key}: " in err and words in err, err
    assert len(err.splitlines()) == 1
    assert not out.exists()


def test_pid_needs_a_sample_time(tmp_path, capsys) -> None:
    text = (MODELS / "cartpole_pid.yaml").read_text().replace("  sample_time: 0.01\n", "")
    bad = tmp_path / "bad.yaml"
    bad.write_text(text)
    assert main(["derive", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "control.balance.method: pid needs control.sample_time" in capsys.readouterr().err
