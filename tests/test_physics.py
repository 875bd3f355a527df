"""The model's own physics: warnings for gravity the wrong way, a negative length and an input in
no force; the declared travel; the robustness sweep's ranges (the model's ``robustness`` section,
else the rule scaled to the model); free coordinates judged by speed alone."""

from __future__ import annotations

import re
import textwrap

import numpy as np
import pytest
from helpers_c import ROOT

from modelgen.cli import main
from modelgen.control.reference import Mode
from modelgen.dynamics.analysis import analyse
from modelgen.dynamics.mechanics import derive
from modelgen.dynamics.numeric import NumericModel
from modelgen.model.load import load_model, load_text
from modelgen.pipeline import build, build_text
from modelgen.sim import criteria as cr
from modelgen.sim.robustness import ruled_note
from modelgen.sim.simulate import (
    ANGLE_TOL,
    VELOCITY_TOL,
    Run,
    off_travel,
    position_tolerances,
    settle_time,
    velocity_tolerances,
)

WARNING = re.compile(r"^warning: (?P<file>.+):(?P<line>\d+): (?P<key>[^:]+): (?P<msg>.+)$")

PENDULUM = textwrap.dedent("""\
    name: pend
    coordinates: [theta]
    inputs: [u]
    parameters:
      m: 0.2
      l: 0.3
      b: 0.01
      g: 9.81
    gravity: [0, -g]
    bodies:
      bob:
        mass: m
        com: [l*sin(theta), -l*cos(theta)]
    forces:
      theta: u - b*theta_dot
    equilibria:
      down: {theta: 0}
      upright: {theta: pi}
    control:
      sample_time: 0.01
      limits: {u: 1}
      balance:
        equilibrium: upright
        method: lqr
        Q: [10, 1]
        R: 1
    """)


def _line(text: str, marker: str) -> int:
    return next(i for i, s in enumerate(text.splitlines(), 1) if marker in s)


def _derive(tmp_path, capsys, text: str) -> list[re.Match]:
    """``modelgen derive`` on ``text``: it must succeed; its warning lines, parsed."""
    path = tmp_path / "model.yaml"
    path.write_text(text)
    assert main(["derive", str(path), "--out", str(tmp_path / "out")]) == 0
    lines = capsys.readouterr().err.splitlines()
    found = [WARNING.match(s) for s in lines]
    assert all(found), lines
    return [m for m in found if m]


def test_gravity_up_warns_at_gravity_and_derives(tmp_path, capsys) -> None:
    text = PENDULUM.replace("gravity: [0, -g]", "gravity: [0, g]")
    found = _derive(tmp_path, capsys, text)
    assert [m["key"] for m in found] == ["gravity", "gravity"]
    assert {int(m["line"]) for m in found} == {_line(text, "gravity:")}
    assert "'down' equilibrium is unstable" in found[0]["msg"]
    assert "'upright' equilibrium is not unstable" in found[1]["msg"]
    assert (tmp_path / "out" / "pend" / "pend.h").exists()


def test_negative_length_warns_at_its_parameter(tmp_path, capsys) -> None:
    text = PENDULUM.replace("  l: 0.3", "  l: -0.3")
    found = {m["key"]: m for m in _derive(tmp_path, capsys, text)}
    assert int(found["parameters.l"]["line"]) == _line(text, "  l: -0.3")
    assert "used as a length (bodies.bob.com" in found["parameters.l"]["msg"]
    assert "gravity" in found  # the flipped bob makes down unstable too


def test_input_in_no_force_warns_at_the_input(tmp_path, capsys) -> None:
    text = PENDULUM.replace("theta: u - b*theta_dot", "theta: -b*theta_dot")
    text = text[: text.index("  balance:")]  # no balance design: it would be refused
    (m,) = _derive(tmp_path, capsys, text)
    assert m["key"] == "inputs.0" and int(m["line"]) == _line(text, "inputs:")
    assert "input u appears in no force" in m["msg"]


@pytest.mark.parametrize("name", ["pendubot", "cartpole", "furuta", "wheel_pendulum"])
def test_seed_models_have_no_physics_warning(name) -> None:
    spec = load_model(ROOT / "models" / f"{name}.yaml")
    dm = derive(spec)
    assert analyse(spec, dm, NumericModel(dm)).warnings == ()


def test_travel_forms() -> None:
    cart = (ROOT / "models" / "cartpole.yaml").read_text()
    assert load_text(cart).travel == {"x": (-0.5, 0.5)}
    spec = load_text(cart.replace("travel: {x: 0.5}", "travel: {x: [-0.2, 0.7]}"))
    assert spec.travel == {"x": (-0.2, 0.7)}


@pytest.fixture(scope="module")
def cartpole():
    return build(ROOT / "models" / "cartpole.yaml")


def test_rail_only_beyond_a_declared_travel(cartpole) -> None:
    x = np.zeros((3, cartpole.derived.nx))
    i = cartpole.derived.state_index("x")
    x[1, i] = 0.49
    assert off_travel(cartpole, x) == []
    x[2, i] = -0.51
    assert off_travel(cartpole, x) == ["x"]
    text = (ROOT / "models" / "cartpole.yaml").read_text().replace("travel: {x: 0.5}\n", "")
    x[2, i] = 10.0
    assert off_travel(build_text(text), x) == []  # no travel declared: no rail


def test_seed_ranges_are_the_files(cartpole) -> None:
    r = cr.sweep_ranges(cartpole)
    assert r.ruled == ()
    np.testing.assert_array_equal(r.friction, [0.007, 0.002])
    np.testing.assert_array_equal(r.velocity_noise, [0.5, 0.5])
    assert (r.lag, r.delay) == (0.02, 0.04)
    noise = next(c for c in cr.criteria(cartpole, steps=5) if c.kind == "measurement_noise")
    assert noise.values == tuple(map(float, np.linspace(0.0, 0.5, 5)))


def test_rule_scales_to_the_model(cartpole) -> None:
    """Without a ``robustness`` section, the tops follow the documented rule, from the model's
    own linearisation and mass matrix at the balance equilibrium; a section's entries win."""
    text = (ROOT / "models" / "cartpole.yaml").read_text()
    text = text[: text.index("robustness:")] + "robustness: {lag: 0.03}\n"
    b = build_text(text)
    lam = max(np.linalg.eigvals(b.analysis.linearizations["upright"].A).real)
    M = np.diag(b.numeric.mass_matrix(b.design.x_eq))
    r = cr.sweep_ranges(b)
    assert r.lag == 0.03 and "lag" not in r.ruled
    np.testing.assert_allclose(r.rate, lam)
    np.testing.assert_allclose(r.friction, 2 * cr.FRICTION_DAMPING * M * lam)
    np.testing.assert_allclose(r.delay, cr.DELAY_FRACTION / lam)
    # x is a position with a travel of +-0.5 m (scale 0.5 m), theta an angle (1 rad)
    np.testing.assert_allclose(r.velocity_noise, cr.NOISE_FRACTION * lam * np.array([0.5, 1.0]))
    noise = next(c for c in cr.criteria(b, steps=3) if c.kind == "measurement_noise")
    assert noise.unit == "fraction of the top std" and noise.values == (0.0, 0.5, 1.0)
    note = " ".join(ruled_note(b))  # the report says which tops the rule scaled
    assert "friction.x, friction.theta" in note and "lag" not in note.split(":")[-1]
    assert ruled_note(cartpole) == []
    top = noise.disturbances[-1].meas_std
    assert top[b.derived.state_index("x_dot")] == r.velocity_noise[0]


@pytest.fixture(scope="module")
def wheel():
    """The reaction-wheel pendulum without its planned swing-up (the balance is what counts)."""
    text = (ROOT / "models" / "wheel_pendulum.yaml").read_text()
    return build_text(text[: text.index("  swingup:")])


def test_free_coordinate_judged_by_speed_alone(wheel) -> None:
    """The reaction wheel's angle is free: any position, and a speed tolerance scaled by how much
    lighter it is than the rod; a balanced rod with a drifting wheel is settled."""
    dm = wheel.derived
    th, ph = dm.state_index("theta"), dm.state_index("phi")
    thd, phd = dm.state_index("theta_dot"), dm.state_index("phi_dot")
    assert position_tolerances(wheel) == {th: ANGLE_TOL, ph: np.inf}
    M = np.diag(wheel.numeric.mass_matrix(wheel.design.x_eq))
    speeds = velocity_tolerances(wheel)
    assert speeds[thd] == VELOCITY_TOL
    np.testing.assert_allclose(speeds[phd], VELOCITY_TOL * M[0] / M[1])
    assert speeds[phd] > 0.15
    t = np.arange(0, 5, 0.002)
    x = np.zeros((len(t), dm.nx))
    x[:, th] = np.pi + 4e-5
    x[:, phd] = 0.15
    x[:, ph] = 83.0 + 0.15 * t
    run = Run(t, x, np.zeros((len(t), 1)), np.full(len(t), int(Mode.BALANCE)))
    assert settle_time(wheel, run) == 0.0
    x[:, thd] = 0.15  # the rod is held: at 0.15 rad/s it is not settled
    assert settle_time(wheel, Run(t, x, run.u, run.mode)) is None
