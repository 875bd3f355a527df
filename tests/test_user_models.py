"""Models a new user writes: five systems no shipped law was written for, each with the planned
swing-up at its defaults (``control.swingup: {law: trajectory}``, no knots, horizon or bounds).

Each derives, swings up and balances in ``simulate`` and in the firmware loop on the host and
the Cortex-M4F (by the project's own settle test, :func:`modelgen.sim.simulate.settle_time` with
its tolerances), stays within its declared ``travel`` and its input limits, and its robustness
criteria carry no number of another model: the nominal run of every criterion succeeds (none
fails for a rail or a friction that is not the model's) and the joint-friction sweep is not the
pendubot's. The plans are the ones derived into ``generated/`` (``helpers_c.built``), so no test
plans again; a missing or stale plan there fails :func:`test_the_committed_plan_is_current`.
"""

from __future__ import annotations

import json
from pathlib import Path

import helpers_c
import numpy as np
import pytest
from helpers_c import require_arm, require_gcc

from modelgen.control.reference import Mode
from modelgen.firmware.run import run_firmware
from modelgen.sim.closedloop import LoopRun
from modelgen.sim.criteria import criteria, failure
from modelgen.sim.robustness import report
from modelgen.sim.simulate import (
    HOLD_TIME,
    free_coordinates,
    initial_state,
    settle_time,
    simulate,
)

# the whole file is in the slow tier (docs/development.md#tests)
pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
#: the new users' models (models/<name>.yaml) and the coordinates each must find free
USER_MODELS = {
    "double_cartpole_lab": (),
    "reaction_wheel_lab": ("phi",),  # the wheel: nothing in the equations depends on its angle
    "furuta_torque": ("theta1",),  # the arm about the vertical
    "cartpole_equations": (),
    "acrobot_lab": (),
}
#: beyond the plan's end: the catch, the settle test's hold and a margin (s)
AFTER_PLAN = HOLD_TIME + 2.5
#: values per robustness criterion: the ends and the middle (the nominal plant of a parameter)
STEPS = 3


def built(name: str):
    """``models/<name>.yaml`` built once per process, its plan the one in ``generated/``."""
    return helpers_c.built(ROOT / "models" / f"{name}.yaml")


def duration(b) -> float:
    """A run from rest at ``down`` long enough for the planned swing-up, its catch and the
    settle test's hold."""
    law = b.laws.trajectory
    return law.duration + law.settle_ticks * law.dt + AFTER_PLAN


def assert_balanced(b, x, u, mode, settled: float | None) -> None:
    """Swung up (SWINGUP then BALANCE to the end), settled by the settle test, the input within
    its limits at every tick, every coordinate with a declared travel within it."""
    assert settled is not None, (
        f"not settled; final state {dict(zip(map(str, b.derived.states), x[-1], strict=True))}"
    )
    assert Mode.SWINGUP in set(mode.tolist()) and mode[-1] == Mode.BALANCE
    for j, name in enumerate(b.spec.inputs):
        lo, hi = b.spec.control.limits[name]
        tol = 2e-7 * max(abs(lo), abs(hi))  # the float limit of the firmware, logged %.9g
        assert np.all(u[:, j] >= lo - tol) and np.all(u[:, j] <= hi + tol), name
    for q, (lo, hi) in b.spec.travel.items():
        i = b.derived.state_index(q)
        assert lo <= np.min(x[:, i]) and np.max(x[:, i]) <= hi, (
            q,
            np.min(x[:, i]),
            np.max(x[:, i]),
        )


@pytest.fixture(scope="module")
def firmware_runs(tmp_path_factory: pytest.TempPathFactory):
    """``runs(name, target)``: one firmware run (float, encoders only) per model and target."""
    done: dict = {}

    def get(name: str, target: str):
        (require_gcc if target == "host" else require_arm)()
        if (name, target) not in done:
            b = built(name)
            out = tmp_path_factory.mktemp(f"{name}-{target}")
            done[name, target] = run_firmware(b, target, duration(b), out)
        return done[name, target]

    return get


@pytest.mark.parametrize("name", sorted(USER_MODELS))
def test_the_model_has_no_planner_settings(name: str) -> None:
    """Only the law: the tool chooses knots, horizon and bounds itself."""
    import yaml

    data = yaml.safe_load((ROOT / "models" / f"{name}.yaml").read_text())
    assert data["control"]["swingup"] == {"law": "trajectory"}
    assert data["description"]


@pytest.mark.parametrize("name", sorted(USER_MODELS))
def test_the_committed_plan_is_current(name: str) -> None:
    """``generated/<name>/<name>_trajectory.json`` solves the model's problem as it is now, so
    the build reused it and this suite plans nothing."""
    path = ROOT / "generated" / name / f"{name}_trajectory.json"
    assert path.exists(), f"{path} is missing: derive models/{name}.yaml into generated/"
    b = built(name)
    assert json.loads(path.read_text())["problem"] == b.laws.trajectory.plan["problem"]
    assert b.laws.trajectory.reused


@pytest.mark.parametrize("name", sorted(USER_MODELS))
def test_free_coordinates_are_found(name: str) -> None:
    b = built(name)
    found = {str(b.derived.states[i]) for i in free_coordinates(b)}
    assert found == set(USER_MODELS[name])


@pytest.mark.parametrize("name", sorted(USER_MODELS))
def test_simulate_swings_up_and_balances(name: str) -> None:
    b = built(name)
    r = simulate(b, initial_state(b), duration(b))
    assert not r.diverged
    ts = settle_time(b, r)
    assert_balanced(b, r.x, r.u, r.mode, ts)


@pytest.mark.parametrize("target", ["host", "cortex-m4f"])
@pytest.mark.parametrize("name", sorted(USER_MODELS))
def test_firmware_swings_up_and_balances(firmware_runs, name: str, target: str) -> None:
    b = built(name)
    r = firmware_runs(name, target)
    assert r.summary["settled"], r.summary
    assert_balanced(b, r.x, r.u, r.mode, r.summary["settle_time"])
    late = r.t >= r.summary["settle_time"]  # the estimate, from the encoders only, tracks
    assert np.max(np.abs(r.xhat[late] - r.x[late])) < 0.1


def friction_top(b) -> np.ndarray:
    """The top of the joint-friction criterion of ``b``, per coordinate."""
    (fric,) = [c for c in criteria(b, STEPS) if c.kind == "friction"]
    return np.asarray(fric.disturbances[-1].friction, dtype=float)


@pytest.mark.parametrize("name", sorted(USER_MODELS))
def test_the_friction_sweep_is_not_the_pendubots(name: str) -> None:
    """The joint-friction criterion's top is the model's own, not the pendubot's (its first
    value on the first coordinate, its second on every other), which these files do not
    declare."""
    b = built(name)
    assert "robustness:" not in b.text  # a declared range may be anything
    top = friction_top(b)
    first, other = friction_top(helpers_c.built(ROOT / "models" / "pendubot.yaml"))
    pendubot = np.array([first] + [other] * (b.derived.nq - 1))
    assert top.shape == pendubot.shape and np.all(top > 0)
    assert not np.allclose(top, pendubot), top


@pytest.fixture(scope="module")
def robustness():
    """``robustness(name)``: the sweeps of both configurations at ``STEPS`` values, once each."""
    done: dict = {}

    def get(name: str):
        if name not in done:
            done[name] = report(built(name), steps=STEPS, jobs=2)
        return done[name]

    return get


def nominal_steps(c) -> list[int]:
    """The steps of criterion ``c`` at which the plant is the nominal one: the middle of a
    parameter's sweep, the zero of every other sweep."""
    if c.kind == "parameter":
        return [len(c.values) // 2]
    return [i for i, v in enumerate(c.values) if v == 0]


@pytest.mark.parametrize("name", sorted(USER_MODELS))
def test_robustness_nominal_runs_succeed(robustness, name: str) -> None:
    """At every criterion's nominal point the run succeeds in both configurations: no run of
    the model itself fails for a rail, a tolerance or a range that is another model's."""
    for res in robustness(name):
        for c, ok, why in zip(res.crits, res.ok, res.reasons, strict=True):
            for i in nominal_steps(c):
                assert ok[i], (res.estimator, c.name, c.values[i], why[i])


def at_rest(b, position: dict[str, float]) -> LoopRun:
    """Two ticks at rest in BALANCE at the balance equilibrium, ``position`` overriding it."""
    x = np.array(b.design.x_eq, dtype=float)
    for q, v in position.items():
        x[b.derived.state_index(q)] = v
    xs, us = np.array([x, x]), np.zeros((2, b.derived.nu))
    mode = np.full(2, int(Mode.BALANCE))
    return LoopRun(np.array([0.0, 0.01]), xs, xs, us, us, mode, False, None)


@pytest.mark.parametrize("name", sorted(USER_MODELS))
def test_the_rail_is_the_declared_travel(robustness, name: str) -> None:
    """A robustness run fails for the rail where it leaves the model's declared travel, just
    inside it never; without a declared travel no run fails for a rail."""
    b = built(name)
    for q, (lo, hi) in b.spec.travel.items():
        for end in (lo, hi):
            assert failure(b, at_rest(b, {q: 0.99 * end}), False) != "rail", (q, end)
            assert failure(b, at_rest(b, {q: 1.01 * end}), False) == "rail", (q, end)
    if not b.spec.travel:
        for res in robustness(name):
            assert not any(w == "rail" for why in res.reasons for w in why)
