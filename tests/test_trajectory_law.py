"""The ``trajectory`` swing-up law (docs/trajopt.md): the model file's options, the tables and
their interpolation, the generated C against the Python reference step for step, and what the
controller does off the trajectory, at its end without a catch, and after a fall.

A weak pendulum (torque limit a third of m g l, so the plan must pump) keeps the solves short;
the seed systems' trajectory variants are covered by the suites that run every shipped model
(equivalence in lockstep from down, firmware, golden files).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from test_trajectory import PENDULUM as WEAK_PENDULUM

import modelgen.control.trajectory as trajectory
import modelgen.control.trajectory_law as trajectory_law
from modelgen.cli import main
from modelgen.codegen.build import build_c
from modelgen.control.reference import Mode, PyController
from modelgen.errors import ModelError
from modelgen.pipeline import build_text

# the whole file is in the slow tier (docs/development.md#tests)
pytestmark = pytest.mark.slow

#: the weak pendulum of test_trajectory.py, balanced by a discrete LQR, with the trajectory law
PENDULUM = (
    WEAK_PENDULUM.replace("name: weak_pendulum", "name: pump").replace(
        "method: lqr", "method: dlqr"
    )
    + "  swingup:\n    law: trajectory\n    horizon: 4\n"
)


@pytest.fixture(scope="module")
def pump():
    return build_text(PENDULUM, "pump.yaml")


@pytest.fixture(scope="module")
def pump_c(pump):
    return {s: build_c(pump, scalar=s) for s in ("double", "float")}


def _tracking(ctrl) -> bool:
    """The trajectory law's phase after a step: tracking the plan, else coming to rest
    (``PHASE_TRACK`` is 1 in the C header)."""
    return bool(ctrl.tracking) if isinstance(ctrl, PyController) else ctrl.state.phase == 1


def _run(b, ctrl, x0, seconds, kick=None):
    """Closed loop of ``ctrl`` (C or Python: ``step(x, t) -> (u, mode)``) on the nominal
    plant; ``kick(k, x) -> x`` may disturb the state before step k. Returns states (ticks+1,
    NX), inputs, modes, and where the law was coming to rest (mode SWINGUP, phase rest)."""
    dt = b.spec.control.sample_time
    x = np.array(x0, float)
    xs, us, modes, resting = [x.copy()], [], [], []
    for k in range(round(seconds / dt)):
        if kick is not None:
            x = kick(k, x)
        u, mode = ctrl.step(x, k * dt)
        x = b.numeric.rk4_step(x, u, dt)
        xs.append(x.copy())
        us.append(np.array(u, float))
        modes.append(int(mode))
        resting.append(mode == Mode.SWINGUP and not _tracking(ctrl))
    return np.array(xs), np.array(us), np.array(modes), np.array(resting)


def _upright_at_end(b, xs) -> bool:
    err = trajectory_law.TrajectoryLaw.error(b.laws.trajectory, xs[-1], b.laws.x_eq)
    return bool(np.linalg.norm(err) < 1e-3)


# -- the law's design ------------------------------------------------------------------------


def test_tables_follow_the_plan(pump) -> None:
    law = pump.laws.trajectory
    assert law.points <= 2 * 40 + 1
    np.testing.assert_array_equal(law.x[0], law.x_from)
    np.testing.assert_allclose(law.x[-1], pump.laws.x_eq)
    # the reference input within the planner's share of the limit (the rest is the feedback's)
    assert np.all(np.abs(law.u) <= trajectory.PLAN_MARGIN * 0.5)
    # the reference is the table's point at each point's tick, and continuous between them
    for i in range(law.points):
        x, u, K = law.reference(i * law.per_point)
        np.testing.assert_array_equal(x, law.x[i])
        np.testing.assert_array_equal(K, law.K[i])
    ticks = np.arange(law.end_tick + 1)
    ref = np.array([law.reference(k)[0] for k in ticks])
    step = np.max(np.abs(np.diff(ref, axis=0)), axis=0)
    speed = np.max(np.abs(law.slope), axis=0) / law.per_point
    assert np.all(step <= 1.5 * speed + 1e-12)
    # the Hermite curve's derivative at the points is the model's x_dot there
    k = law.per_point * (law.points // 2)
    fd = (law.reference(k + 1)[0] - law.reference(k - 1)[0]) / (2 * law.dt)
    xdot = pump.numeric.dynamics(law.x[law.points // 2], law.u[law.points // 2])
    np.testing.assert_allclose(fd, xdot, rtol=2e-2, atol=2e-2 * np.abs(xdot).max())
    # the last gain is the discrete LQR gain of the balance design's weights at the target
    np.testing.assert_allclose(law.K[-1], pump.laws.K, rtol=1e-6)
    assert law.replay_cost <= trajectory_law.REPLAY_COST


def test_handover_is_where_balance_saturates(pump) -> None:
    """The default handover: the cost-to-go level whose ellipsoid just touches the limit."""
    law, laws = pump.laws.trajectory, pump.laws
    S, K = laws.S, laws.K[0]
    # the point of the ellipsoid x' S x = c where K x is largest is c S^-1 K' / sqrt(K S^-1 K' c)
    direction = np.linalg.solve(S, K)
    dx = direction * math.sqrt(law.handover / (K @ direction))
    assert float(dx @ S @ dx) == pytest.approx(law.handover)
    assert abs(float(K @ dx)) == pytest.approx(0.5)


def test_python_replay_swings_up_and_balances(pump) -> None:
    pc = PyController(pump.derived, pump.laws)
    xs, us, modes, resting = _run(pump, pc, pump.laws.trajectory.x_from, 6.0)
    assert modes[0] == Mode.SWINGUP and modes[-1] == Mode.BALANCE
    assert not np.any(resting), "the swing-up was abandoned"
    assert Mode.COAST not in modes and Mode.FAULT not in modes
    assert np.all(np.abs(us) <= 0.5)
    # it had to pump: the angle turned back at least once before the catch
    first = int(np.argmax(modes == Mode.BALANCE))
    assert np.any(np.diff(np.sign(xs[1:first, 1])) != 0)
    assert _upright_at_end(pump, xs)


# -- C against the reference -----------------------------------------------------------------


@pytest.mark.parametrize(("scalar", "tol"), [("double", 1e-12), ("float", 2e-3)])
def test_c_equals_python_in_lockstep(pump, pump_c, scalar, tol) -> None:
    """Both controllers on the same states (the C's closed loop), from rest at the start
    through the swing-up, a push, the rest, the new start and the catch."""
    cc = pump_c[scalar].controller()
    pc = PyController(pump.derived, pump.laws)

    def push(k, x):
        return x + np.array([0.0, 25.0]) if k == 300 else x

    dt = pump.spec.control.sample_time
    x = np.array(pump.laws.trajectory.x_from, float)
    phases = []
    for k in range(round(14.0 / dt)):
        x = push(k, x)
        uc, mc = cc.step(x, k * dt)
        up, mp = pc.step(x, k * dt)
        assert mc == mp, f"tick {k}: mode C {mc}, Python {mp}"
        assert _tracking(cc) == _tracking(pc), f"tick {k}: phase"
        assert cc.state.tick == pc.tick, f"tick {k}: clock C {cc.state.tick}, Python {pc.tick}"
        assert np.all(np.abs(uc - up) <= tol * (1 + np.abs(up))), f"tick {k}: {uc} vs {up}"
        phases.append("balance" if mc == Mode.BALANCE else ("track" if _tracking(cc) else "rest"))
        x = pump.numeric.rk4_step(x, uc, dt)
    assert {"track", "rest", "balance"} <= set(phases)


def test_push_off_the_trajectory_comes_to_rest_and_starts_again(pump, pump_c) -> None:
    cc = pump_c["double"].controller()
    law = pump.laws.trajectory

    def push(k, x):
        return x + np.array([0.0, 25.0]) if k == 300 else x

    xs, us, modes, resting = _run(pump, cc, law.x_from, 16.0, push)
    assert np.all(np.isfinite(us)) and np.all(np.abs(us) <= 0.5)
    assert Mode.FAULT not in modes and Mode.COAST not in modes  # COAST is never driven
    assert np.all(modes[:300] == Mode.SWINGUP) and not np.any(resting[:300])
    rest = np.flatnonzero(resting)
    assert rest.size and 300 <= rest[0] <= 300 + round(0.5 / law.dt), "not abandoned"
    # back at rest near the start, then a new swing-up from tick 0, then balance
    restart = rest[-1] + 1
    assert modes[restart] == Mode.SWINGUP and not resting[restart]
    assert law.at_rest(xs[restart])
    assert modes[-1] == Mode.BALANCE and _upright_at_end(pump, xs)


def test_end_without_a_catch_gives_up_after_the_settle_time(pump, pump_c) -> None:
    """A state that follows the reference 0.3 rad off (error inside the deviation band; at the
    end, cost above the handover): tracking holds the end for the settle time, then comes to
    rest. Fed to the C directly, no plant."""
    law = pump.laws.trajectory
    cc = pump_c["double"].controller()
    off = np.array([0.3, 0.0])
    dx = off
    assert float(dx @ pump.laws.S @ dx) > law.handover
    cc.step(law.x_from, 0.0)  # at rest: the swing-up starts (tick 0)
    modes, tracking = [], []
    for k in range(1, law.end_tick + law.settle_ticks + 5):
        x = law.reference(k)[0] + off
        u, mode = cc.step(x, k * law.dt)
        assert np.all(np.isfinite(u)) and np.all(np.abs(u) <= 0.5)
        modes.append(mode)
        tracking.append(_tracking(cc))
    tracking = np.array(tracking)
    last = law.end_tick + law.settle_ticks  # the last tick tracked; modes[j] is tick j + 1
    assert np.all(np.array(modes) == Mode.SWINGUP)
    assert np.all(tracking[:last]) and not np.any(tracking[last:])


def test_a_fall_out_of_balance_holds_the_end_then_comes_to_rest(pump, pump_c) -> None:
    """Out of the handover region: the trajectory's end is held (its gain is the balance
    one's) for the settle time, then the rest law takes over."""
    law = pump.laws.trajectory
    x_up = pump.laws.x_eq
    far = x_up + np.array([1.5, 0.0])
    cc = pump_c["double"].controller()
    assert cc.step(x_up, 0.0)[1] == Mode.BALANCE
    xr, ur, K = law.reference(law.end_tick)
    for k in range(law.settle_ticks + 1):
        u, mode = cc.step(far, 0.002 * (k + 1))
        assert mode == Mode.SWINGUP and _tracking(cc)
        np.testing.assert_allclose(u, np.clip(ur - K @ (far - xr), -0.5, 0.5), rtol=1e-12)
    u, mode = cc.step(far, 0.0)
    assert mode == Mode.SWINGUP and not _tracking(cc)
    np.testing.assert_allclose(u, np.clip(law.come_to_rest(far), -0.5, 0.5), rtol=1e-12)


def test_started_away_from_rest_it_waits(pump, pump_c) -> None:
    cc = pump_c["double"].controller()
    law = pump.laws.trajectory
    x = law.x_from + np.array([0.0, 1.0])  # swinging through the bottom
    u, mode = cc.step(x, 0.0)
    assert mode == Mode.SWINGUP and not _tracking(cc)
    np.testing.assert_allclose(u, np.clip(law.come_to_rest(x), -0.5, 0.5), rtol=1e-12)


# -- the model file, the cache, the failures -------------------------------------------------


def _derive(tmp_path: Path, text: str, name: str = "pump.yaml") -> tuple[int, Path]:
    path = tmp_path / name
    path.write_text(text)
    return main(["derive", str(path), "--out", str(tmp_path / "out")]), path


def test_derive_writes_the_plan_and_reuses_it(tmp_path, monkeypatch, capsys) -> None:
    trajectory_law._SOLVED.clear()
    rc, _ = _derive(tmp_path, PENDULUM)
    assert rc == 0, capsys.readouterr().err
    out = tmp_path / "out" / "pump"
    plan = json.loads((out / "pump_trajectory.json").read_text())
    assert plan["problem"] and len(plan["t"]) == 41
    first = {f.name: f.read_bytes() for f in out.iterdir()}
    assert "pump_trajectory.c" in first

    def no_solve(*a, **k):
        raise AssertionError("solved again")

    trajectory_law._SOLVED.clear()
    monkeypatch.setattr(trajectory_law, "plan_refined", no_solve)
    # a comment or a TVLQR weight does not change the planned problem: reused from the file
    text = PENDULUM.replace("    horizon: 4\n", "    horizon: 4  # s\n    Q: [20, 1]\n")
    rc, _ = _derive(tmp_path, text)
    assert rc == 0, capsys.readouterr().err
    assert (out / "pump_trajectory.json").read_bytes() == first["pump_trajectory.json"]
    assert (out / "pump_trajectory.c").read_bytes() != first["pump_trajectory.c"]  # new gains
    # a new limit is a new problem
    trajectory_law._SOLVED.clear()
    with pytest.raises(AssertionError, match="solved again"):
        build_text(
            PENDULUM.replace("{tau: 0.5}", "{tau: 0.45}"),
            "pump.yaml",
            lambda n, key: trajectory_law.stored_plan(out / f"{n}_trajectory.json", key),
        )


@pytest.mark.parametrize(
    ("edit", "key", "message"),
    [
        ("    horizon: 4\n", "control.swingup.horizon", "must be above 0"),
        ("    knots: 2\n", "control.swingup.knots", "expected an integer from 4 to 200"),
        ("    from: nowhere\n", "control.swingup.from", "is not one of the equilibria"),
        ("    to: down\n", "control.swingup.to", "must differ from the start"),
        ("    bounds: {x: [-1, 1]}\n", "control.swingup.bounds.x", "'x' is not a state"),
        ("    bounds: {theta: [1, -1]}\n", "control.swingup.bounds.theta", "lo < hi"),
        ("    deviation: {theta_dot: 1}\n", "control.swingup.deviation.theta_dot", "coordinate"),
        ("    rest: {theta: 0}\n", "control.swingup.rest.theta", "must be positive"),
        ("    weights: {input: 0, time: 0}\n", "control.swingup.weights", "cannot both be 0"),
        ("    settle: -1\n", "control.swingup.settle", "must be from 0"),
        ("    gains: {k: 1}\n", "control.swingup.gains", "unknown key"),
    ],
)
def test_bad_options_are_one_line(tmp_path, capsys, edit, key, message) -> None:
    text = PENDULUM.replace("    horizon: 4\n", edit if edit.startswith("    horizon") else edit)
    if edit.startswith("    horizon"):
        text = PENDULUM.replace("    horizon: 4\n", "    horizon: -1\n")
    rc, path = _derive(tmp_path, text)
    err = capsys.readouterr().err
    assert rc == 2
    assert err.count("\n") == 1 and err.startswith(f"error: {path}:"), err
    assert f": {key}" in err and message in err, err
    assert not (tmp_path / "out").exists()


def test_law_trajectory_needs_an_lqr_balance_and_limits(tmp_path, capsys) -> None:
    no_limit = PENDULUM.replace("  limits: {tau: 0.5}\n", "")
    assert _derive(tmp_path, no_limit)[0] == 2
    assert "control.limits: law trajectory needs a limit on every input" in capsys.readouterr().err
    placed = PENDULUM.replace(
        "    method: dlqr\n    Q: [10, 1]\n    R: 1\n", "    method: place\n    poles: [-3, -4]\n"
    )
    assert _derive(tmp_path, placed)[0] == 2
    assert "control.balance: law trajectory needs an LQR balance design" in capsys.readouterr().err
    coast = PENDULUM + "  switch:\n    coast_when: cost > 1\n"
    assert _derive(tmp_path, coast)[0] == 2
    assert "control.switch.coast_when: law trajectory never coasts" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_infeasible_limit_names_the_limit(tmp_path, capsys) -> None:
    text = PENDULUM.replace("{tau: 0.5}", "{tau: 0.002}").replace("horizon: 4", "horizon: 1")
    rc, path = _derive(tmp_path, text)
    lines = capsys.readouterr().err.splitlines()
    progress = [line for line in lines if line.startswith("plan: ")]  # each attempt, said
    err = [line for line in lines if not line.startswith("plan: ")]
    assert any("attempt 1," in line for line in progress), lines
    assert rc == 2 and len(err) == 2, err
    assert "control.limits: no swing-up within the limits" in err[0]
    assert "1 s" in err[0]  # the horizon the file gives is kept; the knots are refined
    assert all(f"{k} knots over 1 s" in err[0] for k, _, _ in trajectory.LADDER), err
    # the hint names what the file fixed (the horizon), the speed bounds and the limit
    assert err[1].startswith("hint: try ") and "control.swingup.horizon" in err[1], err
    assert "control.swingup.bounds" in err[1] and "control.limits" in err[1], err
    assert not (tmp_path / "out").exists()


def test_a_solver_that_does_not_converge(monkeypatch) -> None:
    import modelgen.control.trajectory as trajectory

    real = trajectory._solve_once

    def stuck(*a, **k):
        ok, status, cost, values = real(*a, **k)
        return False, "Maximum_Iterations_Exceeded in 400 it", cost, values

    trajectory_law._SOLVED.clear()
    monkeypatch.setattr(trajectory, "_solve_once", stuck)
    with pytest.raises(ModelError) as exc:
        build_text(PENDULUM, "pump.yaml")
    assert exc.value.key == "control.limits"
    assert "Maximum_Iterations_Exceeded" in str(exc.value)


def test_a_replay_that_misses_is_refused(monkeypatch, pump) -> None:
    monkeypatch.setattr(trajectory_law, "REPLAY_COST", 1e-30)
    trajectory_law._SOLVED.clear()
    stored = pump.laws.trajectory.plan
    with pytest.raises(ModelError) as exc:  # a stored plan: accepted, or not, never refined
        build_text(
            PENDULUM, "pump.yaml", lambda n, key: stored if key == stored["problem"] else None
        )
    assert exc.value.key == "control.swingup"
    assert "replayed from rest" in str(exc.value)
    assert exc.value.hint is not None and "control.swingup.knots" in exc.value.hint
    # planned afresh, the refinement (one rung here) says why it refused the best plan
    monkeypatch.setattr(trajectory, "LADDER", ((40, 4.0, False),))
    trajectory_law._SOLVED.clear()
    with pytest.raises(ModelError) as exc:
        build_text(PENDULUM, "pump.yaml")
    assert exc.value.key == "control.swingup"
    message = str(exc.value)
    assert "no planned swing-up ends in balance: the best, at 40 knots over 4 s" in message
    assert "whole controller's replay refuses it (the tracked swing-up, replayed" in message
    hint = exc.value.hint or ""
    assert "control.swingup.knots (more than 40)" in hint and "longer than 4 s" in hint


# -- the planner's own resolution, the end ------------------------------------------------------


def test_a_coarse_resolution_that_misses_is_refined(monkeypatch) -> None:
    """Nothing given: the first rung (too short to pump) fails, the next is kept, and the
    stored solution says so; reusing it solves nothing."""
    monkeypatch.setattr(trajectory, "LADDER", ((40, 0.5, False), (40, 4.0, False)))
    trajectory_law._SOLVED.clear()
    lines: list[str] = []
    text = PENDULUM.replace("    horizon: 4\n", "")
    b = build_text(text, "pump.yaml", progress=lines.append)
    plan = b.laws.trajectory.plan
    assert plan["resolution"] == {"knots": 40, "horizon": 4.0, "bounds": {}, "exact_end": False}
    assert b.laws.trajectory.duration > 0.5
    assert lines[0].startswith("planning: attempt 1, 40 knots, horizon 0.5 s")
    assert any("horizon 4 s" in ln for ln in lines) and "attempt 2," in lines[1]
    # stored: the problem is the file's, the resolution found comes with it
    trajectory_law._SOLVED.clear()

    def no_solve(*a, **k):
        raise AssertionError("solved again")

    monkeypatch.setattr(trajectory, "_solve_once", no_solve)
    again = build_text(text, "pump.yaml", lambda n, key: plan if key == plan["problem"] else None)
    assert again.laws.trajectory.reused
    np.testing.assert_array_equal(again.laws.trajectory.x, b.laws.trajectory.x)


def test_an_angle_ends_modulo_a_turn() -> None:
    """An upright written two turns further on is reached the short way."""
    trajectory_law._SOLVED.clear()
    b = build_text(PENDULUM.replace("upright: {theta: pi}", "upright: {theta: 5*pi}"), "p.yaml")
    law = b.laws.trajectory
    turns = (law.x[-1][0] - 5 * math.pi) / (2 * math.pi)
    assert turns == pytest.approx(round(turns), abs=1e-9) and round(turns) != 0
    assert abs(law.x[-1][0]) < 2 * math.pi
    assert np.max(np.abs(law.x[:, 0])) < 2 * math.pi  # no extra turns on the way
    assert law.replay_cost <= trajectory_law.REPLAY_COST
