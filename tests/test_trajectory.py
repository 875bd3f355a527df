"""The optimal swing-up (docs/trajopt.md): sympy -> CasADi, collocation, TVLQR replay, CLI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from modelgen.cli import main
from modelgen.control.trajectory import casadi_dynamics, plan_swingup
from modelgen.errors import ModelError
from modelgen.pipeline import build, build_text

ROOT = Path(__file__).resolve().parent.parent
PENDUBOT = ROOT / "models" / "pendubot.yaml"

#: a point-mass pendulum whose torque limit (0.5 N m) is a third of m g l = 1.47 N m: it has
#: to pump; a continuous LQR balance, so the TVLQR's final cost is converted to discrete time
PENDULUM = """\
name: weak_pendulum
description: point mass on a light rod, theta from the downward vertical
coordinates: [theta]
inputs: [tau]
parameters:
  m: 0.5
  l: 0.3
  g: 9.81
gravity: [0, -g]
bodies:
  bob:
    mass: m
    com: [l*sin(theta), -l*cos(theta)]
forces:
  theta: tau
equilibria:
  down: {theta: 0}
  upright: {theta: pi}
control:
  sample_time: 0.002
  limits: {tau: 0.5}
  balance:
    equilibrium: upright
    method: lqr
    Q: [10, 1]
    R: 1
"""


@pytest.fixture(scope="module")
def pendubot():
    return build(PENDUBOT)


@pytest.mark.parametrize("source", ["pendubot", "pendulum"])
def test_casadi_equals_numeric(source, pendubot) -> None:
    b = pendubot if source == "pendubot" else build_text(PENDULUM)
    f = casadi_dynamics(b.derived)
    rng = np.random.default_rng(1)
    for _ in range(20):
        x = rng.uniform(-4, 4, b.numeric.nx)
        u = rng.uniform(-1, 1, b.numeric.nu)
        want = b.numeric.dynamics(x, u)
        got = np.asarray(f(x, u)).reshape(-1)
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12 * max(1.0, np.abs(want).max()))


def _check(b, traj, limit: float) -> None:
    assert np.all(np.abs(traj.u) <= limit + 1e-9)
    assert np.all(np.abs(traj.u_closed) <= limit + 1e-12)
    assert traj.closed_loop_error <= traj.tolerance
    np.testing.assert_allclose(traj.x_closed[-1], traj.x_to, atol=traj.tolerance)
    np.testing.assert_allclose(traj.x[0], traj.x_from, atol=1e-9)
    assert traj.K.shape == (len(traj.us), b.numeric.nu, b.numeric.nx)
    assert 0 < traj.duration <= 4.0 + 1e-9


def test_pendubot_swingup(pendubot) -> None:
    traj = plan_swingup(pendubot, horizon=4.0, knots=30)
    _check(pendubot, traj, 0.8)
    np.testing.assert_allclose(traj.x_to, pendubot.analysis.equilibria["upright"])


def test_weak_pendulum_pumps() -> None:
    b = build_text(PENDULUM, "weak_pendulum.yaml")
    traj = plan_swingup(b, horizon=4.0, knots=40)
    _check(b, traj, 0.5)
    # it cannot go straight up: the angle changes direction at least once on the way
    assert np.any(np.diff(np.sign(traj.x[1:-1, 1])) != 0)


def test_impossible_limit_is_an_error_and_a_hint(tmp_path, capsys) -> None:
    """The error line names the limit, the hint line the keys to try; trajopt still writes
    why (nothing converged: no trajectory, no PNG)."""
    text = PENDULUM.replace("limits: {tau: 0.5}", "limits: {tau: 1.0e-4}")
    path = tmp_path / "weak.yaml"
    path.write_text(text)
    with pytest.raises(ModelError) as exc:
        plan_swingup(build(path), knots=20)
    assert exc.value.key == "control.limits" and exc.value.hint
    out = tmp_path / "out"
    rc = main(["trajopt", str(path), "--knots", "20", "--horizon", "2", "--out", str(out)])
    err = capsys.readouterr().err.splitlines()
    assert rc == 2
    line = text.splitlines().index("  limits: {tau: 1.0e-4}") + 1
    assert len(err) == 2, err
    assert f"weak.yaml:{line}: control.limits: no swing-up within the limits" in err[0]
    assert "20 knots over 2 s" in err[0]  # the command line's resolution, the only one
    assert err[1].startswith("hint: try ") and "control.limits" in err[1]
    data = json.loads((out / "weak_pendulum_trajectory.json").read_text())
    assert data["refused"] == "\n".join(err)
    assert "knots" not in data and not (out / "weak_pendulum_trajectory.png").exists()


def test_trajopt_writes_the_best_attempt_when_refused(tmp_path, capsys, monkeypatch) -> None:
    """A replay that misses (a tolerance no plan meets): the best attempt is written, with why;
    the options override the file, which is planned once, at them."""
    import modelgen.control.trajectory as trajectory

    monkeypatch.setattr(trajectory, "REPLAY_TOLERANCE", 1e-12)
    path = tmp_path / "pump.yaml"
    path.write_text(PENDULUM + "  swingup:\n    law: trajectory\n    knots: 200\n")
    rc = main(["trajopt", str(path), "--knots", "30", "--horizon", "4", "--out", str(tmp_path)])
    captured = capsys.readouterr()
    assert rc == 2
    err = captured.err.splitlines()
    assert "control.swingup: no planned swing-up ends in balance" in err[0], err
    assert "30 knots over 4 s" in err[0] and "200 knots" not in captured.out + err[0]
    data = json.loads((tmp_path / "weak_pendulum_trajectory.json").read_text())
    assert data["refused"] == "\n".join(err)
    assert data["resolution"]["knots"] == 30 and len(data["knots"]["t"]) == 31
    assert data["closed_loop_error"] > 1e-12
    assert (tmp_path / "weak_pendulum_trajectory.png").read_bytes()[:4] == b"\x89PNG"
    lines = [ln for ln in captured.out.splitlines() if ln.startswith("planning: attempt")]
    assert lines and all("30 knots, horizon 4 s" in ln for ln in lines)


def test_cli_writes_json_and_png(tmp_path, capsys) -> None:
    rc = main(["trajopt", str(PENDUBOT), "--knots", "30", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert rc == 0
    assert "solved in" in out and "replay error" in out and "peak input" in out
    d = json.loads((tmp_path / "pendubot_trajectory.json").read_text())
    (speeds,) = [ln for ln in out.splitlines() if "peak speed" in ln]
    for i, v in ((2, "theta1_dot"), (3, "theta2_dot")):  # as the JSON's knots give them
        assert f"{v} {max(abs(x[i]) for x in d['knots']['x']):.3g}" in speeds, speeds
    assert d["states"] == ["theta1", "theta2", "theta1_dot", "theta2_dot"]
    assert len(d["times"]) == len(d["x"]) == len(d["u"]) + 1 == len(d["gains"]) + 1
    assert d["closed_loop_error"] <= d["tolerance"]
    png = tmp_path / "pendubot_trajectory.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_checks_arguments(capsys) -> None:
    assert main(["trajopt", str(PENDUBOT), "--horizon", "-1"]) == 2
    assert "--horizon" in capsys.readouterr().err
    assert main(["trajopt", str(PENDUBOT), "--knots", "2"]) == 2
    assert "--knots" in capsys.readouterr().err


def test_a_free_coordinate_ends_where_the_plan_leaves_it() -> None:
    """A reaction wheel's angle (nothing depends on it) is not wound back: its end is free, its
    speed ends at 0, and the whole chain (tables, TVLQR, handover) accepts that end."""
    text = (ROOT / "tests" / "models" / "reaction_wheel.yaml").read_text()
    text = text.replace("control:\n", "control:\n  sample_time: 0.005\n").replace(
        "{tau: 0.5}", "{tau: 1.0}"
    )
    # the balance weighs the wheel's angle lightly, as models/wheel_pendulum.yaml: it catches a
    # swing that ends anywhere in it (weighed heavily, the refinement ends it exactly instead)
    text = text.replace("Q: [100, 0.1, 1, 0.05]", "Q: [100, 0.001, 1, 0.05]")
    b = build_text(text + "  swingup:\n    law: trajectory\n    knots: 30\n", "wheel.yaml")
    law = b.laws.trajectory
    names = [str(s) for s in b.derived.states]
    phi, phi_dot = names.index("phi"), names.index("phi_dot")
    assert not law.plan["resolution"]["exact_end"]
    assert abs(law.x[-1][phi]) > 1e-3  # not the equilibrium's phi = 0
    assert law.x[-1][phi_dot] == 0.0
    assert law.replay_cost <= 0.01
    # against the same plan ending exactly at phi = 0: a relaxation costs no more
    exact = plan_swingup(b, knots=30, horizon=law.plan["resolution"]["horizon"])
    free = plan_swingup(b, knots=30, horizon=law.plan["resolution"]["horizon"], ends=({"phi"}, ()))
    assert exact.x_to[phi] == 0.0 and free.x_to[phi] == pytest.approx(law.x[-1][phi])
    assert free.cost <= exact.cost * (1 + 1e-6)


def test_declared_travel_and_speed_bounds_of_the_rungs() -> None:
    """What the file leaves to the planner: a declared travel bounds every rung (within
    TRAVEL_MARGIN of it), the last rung bounds the speeds too; a file's bounds win and are
    kept fixed, and so are its knots and horizon."""
    import dataclasses

    import modelgen.control.trajectory as trajectory

    b = build_text(PENDULUM)
    b = dataclasses.replace(b, spec=dataclasses.replace(b.spec, travel={"theta": (-1.0, 3.0)}))
    problem = trajectory._problem(b, None, None, (1.0, 0.01), None, None, 0.05)
    rungs = trajectory.resolutions(b, problem, None, None, None)
    half = trajectory.TRAVEL_MARGIN * 2.0
    assert [(r.knots, r.horizon) for r in rungs] == [(k, h) for k, h, _ in trajectory.LADDER]
    assert all(r.bounds["theta"] == pytest.approx((1.0 - half, 1.0 + half)) for r in rungs)
    speeds = [("theta_dot" in r.bounds) for r in rungs]
    assert speeds == [s for _, _, s in trajectory.LADDER]
    # the speed bound: theta_dot alone carries the energy the swing-up adds (m g 2 l here)
    lo, hi = rungs[-1].bounds["theta_dot"]
    assert 0.5 * 0.5 * 0.3**2 * hi**2 == pytest.approx(0.5 * 9.81 * 2 * 0.3) and lo == -hi
    fixed = trajectory.resolutions(b, problem, 30, 2.0, {"theta": (-5.0, 5.0)})
    assert fixed == [trajectory.Resolution(30, 2.0, {"theta": (-5.0, 5.0)})]
