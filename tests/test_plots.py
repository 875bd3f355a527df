"""The figures and the animation: panels by kind of quantity with units, wrapped angles, limits,
the estimate, the planned swing-up's upright time, the search's axes; the mechanism's geometry,
the GIF's frames and the HTML player."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from helpers_c import ROOT
from matplotlib.backends.backend_agg import FigureCanvasAgg
from PIL import Image, ImageChops, ImageSequence

from modelgen.cli import main
from modelgen.control.trajectory import plan_swingup
from modelgen.errors import ModelError
from modelgen.pipeline import build_text
from modelgen.sim import animation, plotting
from modelgen.sim.closedloop import Disturbances, closed_loop
from modelgen.sim.simulate import initial_state, simulate

# the whole file is in the slow tier (docs/development.md#tests)
pytestmark = pytest.mark.slow

#: a point mass on a massless rod (no ``angle``: it swings about the curvature's centre) whose
#: torque limit is a third of m g l, so that its plan pumps
PENDULUM = """\
name: bob
description: point mass on a light rod, theta from the downward vertical
coordinates: [theta]
inputs: [tau]
parameters: {m: 0.5, l: 0.3, g: 9.81}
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
  balance: {equilibrium: upright, method: lqr, Q: [10, 1], R: 1}
"""


def _labels(fig) -> list[str]:
    return [ax.get_ylabel() for ax in fig.axes]


def _trace(built, duration: float = 3.0, estimator: bool = False) -> plotting.Trace:
    loop = closed_loop(built)
    r = loop.run(initial_state(built), duration, Disturbances(estimator=estimator))
    return plotting.Trace(r.t, r.x, r.u, r.mode, xhat=r.xhat)


def test_kinds_and_units_follow_from_the_model(built) -> None:
    cart, pendubot, furuta = built("cartpole"), built("pendubot"), built("furuta")
    kinds = dict(zip(map(str, cart.derived.states), plotting.state_kinds(cart), strict=True))
    assert kinds == {
        "x": "position",
        "x_dot": "velocity",
        "theta": "angle",
        "theta_dot": "angular velocity",
    }
    assert plotting.input_unit(cart, 0) == "N"  # a force on the cart's position
    assert plotting.input_unit(pendubot, 0) == "N m"  # a torque on the shoulder
    # the Furuta's voltage drives the motor current (an extra state), not a coordinate
    assert plotting.input_unit(furuta, 0) == ""
    assert plotting.state_kinds(furuta)[furuta.derived.state_index("i")] == "extra state"


def test_a_run_has_one_panel_per_kind_with_units_and_saves(built, tmp_path) -> None:
    cart = built("cartpole")
    trace = _trace(cart)
    fig = plotting.run_figure(cart, trace, "cartpole")
    assert _labels(fig) == [
        "angle [rad]",
        "position [m]",
        "angular velocity [rad/s]",
        "velocity [m/s]",
        "force [N]",
    ]
    assert fig.axes[-1].get_xlabel() == "t [s]"
    # the limits and the travel are drawn as horizontal lines at their values
    force, position = fig.axes[4], fig.axes[1]
    lo, hi = cart.spec.control.limits["f"]
    assert {lo, hi} <= {line.get_ydata()[0] for line in force.lines if len(line.get_ydata()) == 2}
    lo, hi = cart.spec.travel["x"]
    assert {lo, hi} <= {
        line.get_ydata()[0] for line in position.lines if len(line.get_ydata()) == 2
    }
    # the modes shade the panels, named in the legend
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert "swingup" in legend and "balance" in legend
    png = plotting.save(fig, tmp_path / "run.png")
    with Image.open(png) as im:
        w, h = im.size
        assert 600 < w < 1500 and 400 < h < 2000
        assert np.asarray(im.convert("L")).std() > 5  # not a blank picture


def test_angles_are_drawn_within_pi_of_their_target(built) -> None:
    cart = built("cartpole")
    trace = _trace(cart)
    raw = trace.x[:, cart.derived.state_index("theta")]
    assert np.ptp(raw) > math.pi  # the swing-up turns the pole by more than half a turn
    target = plotting.target_state(cart)[cart.derived.state_index("theta")]
    fig = plotting.run_figure(cart, trace, "cartpole")
    (theta,) = [ln for ln in fig.axes[0].lines if ln.get_label() == "theta"]
    y = np.asarray(theta.get_ydata(), dtype=float)
    y = y[np.isfinite(y)]
    assert len(y) == len(raw) and np.all(np.abs(y - target) <= math.pi + 1e-12)
    # the same angle, not another: equal modulo a turn
    np.testing.assert_allclose(np.cos(y), np.cos(raw), atol=1e-9)


def test_the_estimate_is_drawn_beside_the_true_state(built) -> None:
    cart = built("cartpole")
    fig = plotting.run_figure(cart, _trace(cart, 1.0, estimator=True), "with the estimator")
    for ax, n in ((fig.axes[0], "theta"), (fig.axes[3], "x_dot")):
        labels = [ln.get_label() for ln in ax.lines]
        assert n in labels and f"{n} estimate" in labels


def test_the_extra_states_and_an_input_without_unit_get_their_panels(built) -> None:
    furuta = built("furuta")
    trace = plotting.Trace(*(np.asarray(a) for a in _short_run(furuta)))
    labels = _labels(plotting.run_figure(furuta, trace, "furuta"))
    assert labels == [
        "angle [rad]",
        "angular velocity [rad/s]",
        "extra state\n(model units)",
        "input\n(model units)",
    ]


def _short_run(built):
    r = simulate(built, initial_state(built), 0.5)
    return r.t, r.x, r.u, r.mode


def test_the_plan_says_when_it_is_upright_not_its_length(tmp_path) -> None:
    b = build_text(PENDULUM, "bob.yaml")
    traj = plan_swingup(b, horizon=4.0, knots=40)
    up = plotting.upright_time(b, traj.xs, traj.ts, traj.tolerance)
    assert 0 < up <= traj.duration
    err = np.abs(plotting.wrapped(b, traj.xs, traj.xs[-1])[:, 0] - traj.xs[-1, 0])
    before = traj.ts < up
    assert np.all(np.hypot(err, traj.xs[:, 1])[~before] <= traj.tolerance)
    assert np.hypot(err, traj.xs[:, 1])[before][-1] > traj.tolerance
    # held at the end for a second longer: the upright time does not move with the length
    n = int(round(1.0 / traj.dt))
    ts = np.concatenate([traj.ts, traj.ts[-1] + traj.dt * np.arange(1, n + 1)])
    xs = np.concatenate([traj.xs, np.repeat(traj.xs[-1:], n, axis=0)])
    assert plotting.upright_time(b, xs, ts, traj.tolerance) == pytest.approx(up)
    fig = plotting.trajectory_figure(b, traj)
    assert f"upright at {up:.2f} s" in fig._suptitle.get_text()
    assert _labels(fig) == [
        "angle [rad]",
        "angular velocity [rad/s]",
        "torque [N m]",
        "TVLQR gain\n(input per state unit)",
    ]
    labels = [ln.get_label() for ln in fig.axes[0].lines]
    assert "theta" in labels and "theta TVLQR replay" in labels
    assert plotting.save(fig, tmp_path / "plan.png").stat().st_size > 10_000


def test_the_search_plot_numbers_trials_whole_and_keeps_its_legend_off_the_bars() -> None:
    criteria = {"alone": {"mass": 0.9, "delay": 0.4}, "estimator": {"mass": 0.8, "delay": 0.7}}
    fig = plotting.search_figure([0, 1, 2], [0.2, 0.6, 0.5], 1, criteria)
    FigureCanvasAgg(fig).draw()
    trials, bars = fig.axes
    ticks = [t for t in trials.get_xticks() if trials.get_xlim()[0] <= t <= trials.get_xlim()[1]]
    assert ticks and all(float(t).is_integer() for t in ticks)
    legend = bars.get_legend().get_window_extent()
    assert legend.x0 >= bars.get_window_extent().x1  # right of the bars, not over them
    assert bars.get_title() == "trial 1: score 0.600"


def test_the_joints_come_from_the_bodies(built) -> None:
    """The cart-pole's pivot is the cart's centre; the pendubot's elbow is L1 along link 1;
    the Furuta pendulum hangs from the arm's end, L1 from the vertical axis; a point mass swings
    about its pivot."""
    cart = built("cartpole")
    box, pole = animation.parts(cart)
    assert (box.kind, pole.kind, pole.parent, box.parent) == ("box", "link", 0, None)
    q = np.array([0.2, 0.7])  # x, theta
    np.testing.assert_allclose(pole.joint(q), box.com(q), atol=1e-12)
    pendubot = built("pendubot")
    link1, link2 = animation.parts(pendubot)
    q = np.array([0.3, -1.1])
    L1 = pendubot.spec.parameters["L1"]
    np.testing.assert_allclose(link2.joint(q), [L1 * math.cos(0.3), L1 * math.sin(0.3)])
    np.testing.assert_allclose(link1.joint(q), [0, 0], atol=1e-12)
    furuta = built("furuta")
    arm, pendulum = animation.parts(furuta)
    p = pendulum.joint(np.array([0.4, 1.0]))
    assert math.hypot(p[0], p[1]) == pytest.approx(furuta.spec.parameters["L1"])
    assert p[2] == pytest.approx(0.0, abs=1e-12)
    # rod1's angle turns the other way from its com (the dynamics see only its square): the
    # pivot is still the cart's centre, and rod2's the end of rod1
    double = built("double_cartpole_lab")
    cart, rod1, rod2 = animation.parts(double)
    q = np.array([0.1, 0.5, -0.3])  # x, theta1, theta2
    np.testing.assert_allclose(rod1.joint(q), [0.1, 0.0], atol=1e-12)
    L1 = double.spec.parameters["L1"]
    np.testing.assert_allclose(rod2.joint(q), [0.1 + L1 * math.sin(0.5), L1 * math.cos(0.5)])
    (bob,) = animation.parts(build_text(PENDULUM, "bob.yaml"))
    np.testing.assert_allclose(bob.joint(np.array([0.8])), [0, 0], atol=1e-12)


def _frames(path) -> list[Image.Image]:
    with Image.open(path) as im:
        return [f.convert("RGB") for f in ImageSequence.Iterator(im)]


@pytest.mark.parametrize("name", ["pendubot", "acrobot_lab"])
def test_the_animation_of_a_seed_and_an_imported_model(built, tmp_path, name) -> None:
    b = built(name)
    r = simulate(b, initial_state(b), 1.6)
    trace = plotting.Trace(r.t, r.x, r.u, r.mode)
    gif, html = animation.animate(b, trace, name, tmp_path / "a.gif", tmp_path / "a.html")
    frames = _frames(gif)
    assert len(frames) == len(animation.frame_ticks(r.t)) == round(1.6 * animation.FPS) + 1
    assert ImageChops.difference(frames[0], frames[-1]).getbbox() is not None
    assert gif.stat().st_size < 1_000_000
    page = html.read_text()
    assert not re.search(r"https?://", page)
    assert page.count("data:image/png;base64,") == len(frames)


def test_simulate_animates_and_refuses_a_model_without_bodies(
    tmp_path, capsys, monkeypatch
) -> None:
    monkeypatch.chdir(ROOT)
    out = tmp_path / "sim"
    argv = ["simulate", "models/cartpole.yaml", "--duration", "1", "--out", str(out)]
    assert main([*argv, "--animate"]) == 0
    assert len(_frames(out / "cartpole_simulation.gif")) == animation.FPS + 1
    assert (out / "cartpole_simulation.html").stat().st_size > 0
    capsys.readouterr()
    eq = tmp_path / "eq"
    argv = ["simulate", "models/cartpole_equations.yaml", "--out", str(eq), "--animate"]
    assert main(argv) == 2
    (line,) = capsys.readouterr().err.strip().splitlines()[-1:]
    assert re.match(r"error: models/cartpole_equations.yaml:\d+: mass_matrix: --animate: ", line)
    assert not eq.exists()


def test_a_model_without_bodies_or_points_cannot_be_animated(built) -> None:
    with pytest.raises(ModelError, match="cannot animate a model in the equations form"):
        animation.check_drawable(built("cartpole_equations"))


#: the point-mass pendulum in the energies form, with the points to draw it by
ENERGIES = """\
name: bob_energies
description: the point mass in the energies form, drawn from its points
coordinates: [theta]
inputs: [tau]
parameters: {m: 0.5, l: 0.3, g: 9.81}
kinetic: 0.5*m*l**2*theta_dot**2
potential: -m*g*l*cos(theta)
forces: {theta: tau}
equilibria: {down: {theta: 0}, upright: {theta: pi}}
draw:
  points:
    pivot: [0, 0]
    bob: [l*sin(theta), -l*cos(theta)]
"""


def test_a_model_in_the_energies_form_is_drawn_from_its_points(tmp_path) -> None:
    b = build_text(ENERGIES, "bob_energies.yaml")
    pivot, bob = animation.parts(b)
    q = np.array([0.6])
    np.testing.assert_allclose(bob.com(q), [0.3 * math.sin(0.6), -0.3 * math.cos(0.6)])
    np.testing.assert_allclose(bob.joint(q), pivot.com(q))  # the line from the one before
    t = np.arange(0, 0.41, 0.01)
    x = np.column_stack([2.0 * t, np.full_like(t, 2.0)])  # turning at 2 rad/s
    trace = plotting.Trace(t, x, np.zeros((len(t), 1)))
    gif, html = animation.animate(b, trace, "bob", tmp_path / "b.gif", tmp_path / "b.html")
    frames = _frames(gif)
    assert len(frames) == round(0.4 * animation.FPS) + 1
    assert ImageChops.difference(frames[0], frames[-1]).getbbox() is not None


@pytest.mark.parametrize(
    "draw, key, words",
    [
        ("draw: {points: {a: [0, 0, 0], b: [0, 0]}}", "draw.points.b", "expected 3 expressions"),
        ("draw: {points: {a: [theta_dot, 0]}}", "draw.points.a", "not theta_dot"),
        ("draw: {points: {}}", "draw.points", "must not be empty"),
        ("draw: {lines: []}", "draw.lines", "unknown key"),
    ],
)
def test_bad_points_are_one_located_error(draw, key, words) -> None:
    text = ENERGIES[: ENERGIES.index("draw:")] + draw + "\n"
    with pytest.raises(ModelError) as exc:
        build_text(text, "bad.yaml")
    assert exc.value.key == key and words in exc.value.message
    assert exc.value.line == text.splitlines().index(draw) + 1
