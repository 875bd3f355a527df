"""``control.balance.robust`` (the min-max gain over a set of plants) and the margin check of
every shipped gain over the robustness sweep's plants (``modelgen.sim.margins``)."""

from __future__ import annotations

import functools
import json

import numpy as np
import pytest
import scipy.linalg
from conftest import MODELS

from modelgen.cli import main
from modelgen.codegen.report import analysis_dict, summary
from modelgen.control.reference import Mode
from modelgen.control.robust import (
    PlantSet,
    closed_loop,
    pid_controller,
    radii,
    robust_gain,
    state_feedback,
    worst,
)
from modelgen.errors import ModelError
from modelgen.model.load import load_text
from modelgen.model.spec import Robust
from modelgen.pipeline import build, build_text
from modelgen.sim import closedloop
from modelgen.sim.closedloop import Disturbances
from modelgen.sim.criteria import joint_friction_mu
from modelgen.sim.margins import margin_check

#: the pendubot's balance made robust to the specified joint friction and to 20 ms of delay
ROBUST = """\
    robust:
      friction: {theta1: 0.007, theta2: 0.002}
      delay: 0.02
"""


@functools.cache
def robust_pendubot():
    text = (MODELS / "pendubot.yaml").read_text()
    anchor = "    R: 2.178e+04\n"
    assert text.count(anchor) == 1
    return build_text(text.replace(anchor, anchor + ROBUST), "pendubot_robust.yaml")


def scalar_set(a, b, delays=(0,)) -> PlantSet:
    """Scalar plants x' = a x + b u (already discrete), one per pair."""
    a, b = np.broadcast_arrays(np.asarray(a, float), np.asarray(b, float))
    n = a.size
    return PlantSet(
        a.reshape(n, 1, 1), b.reshape(n, 1, 1), tuple(delays), tuple(map(str, range(n))), 1.0
    )


# -- the min-max, closed form ------------------------------------------------------------------
@pytest.mark.parametrize(
    ("a", "b", "k", "radius"),
    [
        # |a - b k| over a in {1.1, 1.3}: k = (1.1 + 1.3) / 2, worst 0.1
        ([1.1, 1.3], [1.0, 1.0], 1.2, 0.1),
        # over b in {0.5, 1.5} with a = 1.2: k = 2 a / (b1 + b2), worst a (b2 - b1) / (b1 + b2)
        ([1.2, 1.2], [0.5, 1.5], 1.2, 0.6),
    ],
)
def test_scalar_min_max_is_the_closed_form(a, b, k, radius):
    ps = scalar_set(a, b)
    K = robust_gain(ps, np.array([[0.4]]))
    assert K[0, 0] == pytest.approx(k, abs=1e-5)
    assert worst(ps, state_feedback(K)).radius == pytest.approx(radius, abs=1e-5)


def test_delay_loop_is_the_characteristic_polynomial():
    """u[k] = -k x[k-d] on x' = a x + b u: the roots of z^(d+1) - a z^d + b k."""
    a, b, k = 1.05, 0.8, 0.9
    for d in range(5):
        L = closed_loop(np.array([[a]]), np.array([[b]]), state_feedback(np.array([[k]])), d)
        poly = np.zeros(d + 2)
        poly[:2] = [1.0, -a]
        poly[-1] += b * k
        want = np.max(np.abs(np.roots(poly)))
        assert np.max(np.abs(np.linalg.eigvals(L))) == pytest.approx(want, rel=1e-9)


def test_double_integrator_with_delay_is_a_local_min_max():
    """A double integrator at 0.1 s whose input gain is +-20 % off, with 0 or 1 tick of delay:
    no nearby gain has a smaller worst radius than the design's, which is stable where the
    nominal deadbeat gain (|z| = 0 on the nominal plant without delay) is not."""
    dt = 0.1
    Ad = np.array([[1.0, dt], [0.0, 1.0]])
    Bd = np.array([[dt**2 / 2], [dt]])
    gains = (0.8, 1.0, 1.2)
    ps = PlantSet(
        np.stack([Ad] * 3), np.stack([g * Bd for g in gains]), (0, 1), ("-", "0", "+"), dt
    )
    deadbeat = np.array([[1 / dt**2, 1.5 / dt]])
    K = robust_gain(ps, deadbeat)
    best = radii(ps, state_feedback(K)).max()
    assert best < 1 < radii(ps, state_feedback(deadbeat)).max()
    rng = np.random.default_rng(0)
    for _ in range(200):
        near = K * (1 + 1e-3 * rng.standard_normal(K.shape))
        assert radii(ps, state_feedback(near)).max() >= best - 1e-7


# -- the plant set -----------------------------------------------------------------------------
def test_points_of_the_set():
    r = Robust({"m": 0.1, "l": 0.2}, {"x": 0.5}, 0.03)
    points = r.parameter_points()
    assert len(points) == 9 and points[0] == {"m": 0.0, "l": 0.0}
    assert {(p["m"], p["l"]) for p in points} == {
        (i * 0.1, j * 0.2) for i in (-1, 0, 1) for j in (-1, 0, 1)
    }
    vertices = Robust(dict.fromkeys("abcd", 0.1)).parameter_points()
    assert len(vertices) == 17 and vertices[0] == dict.fromkeys("abcd", 0.0)
    assert r.friction_points() == [{"x": 0.0}, {"x": 0.5}, {"x": 0.25}]
    assert r.delay_ticks(0.01) == 3 and r.loops(0.01) == 9 * 3 * 4
    bare = Robust(delay=0.02)
    assert bare.parameter_points() == bare.friction_points() == [{}]
    assert bare.loops(0.001) == 21


def test_robust_needs_a_state_feedback():
    text = (MODELS / "cartpole_pid.yaml").read_text()
    anchor = "    method: pid\n"
    assert text.count(anchor) == 1
    with pytest.raises(ModelError) as exc:
        load_text(text.replace(anchor, anchor + "    robust: {delay: 0.01}\n"), "pid.yaml")
    assert exc.value.key == "control.balance.robust"
    assert "needs a state feedback (lqr, dlqr, place, acker)" in exc.value.message


# -- the robust pendubot ---------------------------------------------------------------------
def test_robust_pendubot_stabilises_its_set(built):
    """Full joint friction and up to 20 ms of delay: the shipped dlqr gain is unstable on the
    set, the robust gain is not, and the console and analysis.json say so."""
    b = robust_pendubot()
    g = b.design.balance
    res = g.robust
    assert res.loops == 5 * 21 and res.plants == 5
    assert res.nominal_worst.radius > 1
    assert res.worst.radius < 0.9999
    np.testing.assert_allclose(res.K_nominal, built("pendubot").design.balance.K, rtol=1e-12)
    assert not np.allclose(g.K, res.K_nominal)
    # the nominal loop's eigenvalues and the cost-to-go belong to the new gain
    d = b.analysis.discrete
    np.testing.assert_allclose(
        np.sort(np.abs(g.closed_loop_eigenvalues)),
        np.sort(np.abs(np.linalg.eigvals(d.Ad - d.Bd @ g.K))),
    )
    Acl = d.Ad - d.Bd @ g.K
    np.testing.assert_allclose(Acl.T @ g.S @ Acl - g.S, -(g.Q + g.K.T @ g.R @ g.K), atol=1e-6)
    rb = analysis_dict(b)["balance"]["robust"]
    assert rb["friction"] == {"theta1": 0.007, "theta2": 0.002} and rb["delay"] == 0.02
    assert rb["worst"]["abs_z"] == res.worst.radius and rb["worst"]["margin"] > 0
    assert rb["nominal"]["abs_z"] > 1 and rb["nominal"]["K"] == res.K_nominal.tolist()
    assert "robust over 105 loops" in summary(b)


def _linear_run(Ad, Bd, K, delay, steps, x0):
    """x[k+1] = Ad x[k] - Bd K x[k-delay], the state at rest at x0 before k = 0."""
    hist = [np.array(x0, float)] * (delay + 1)
    norms = []
    for _ in range(steps):
        x = Ad @ hist[-1] - Bd @ (K @ hist[-1 - delay])
        hist = hist[1:] + [x]
        norms.append(np.linalg.norm(x))
    return np.array(norms)


def _rate(norms):
    """The per-tick growth of a run's norm: the least-squares slope of its log over the second
    half (a complex dominant pair makes the norm oscillate about that line)."""
    half = norms[len(norms) // 2 :]
    return float(np.exp(np.polyfit(np.arange(half.size), np.log(half), 1)[0]))


def _plant(b, friction):
    """ZOH at the sample time of the balance linearisation with extra viscous friction, from
    finite differences of the reference dynamics (not the Jacobians the design uses)."""
    num, x, u = b.numeric, b.design.x_eq, b.design.u_eq
    dt = b.spec.control.sample_time

    def f(xx, uu):
        xd = num.dynamics(xx, uu)
        xd[num.iqd] -= np.linalg.solve(num.mass_matrix(xx), friction * xx[num.iqd])
        return xd

    h = 1e-6
    A = np.column_stack([(f(x + h * e, u) - f(x - h * e, u)) / (2 * h) for e in np.eye(len(x))])
    B = np.column_stack([(f(x, u + h * e) - f(x, u - h * e)) / (2 * h) for e in np.eye(len(u))])
    n, m = B.shape
    E = scipy.linalg.expm(np.block([[A, B], [np.zeros((m, n + m))]]) * dt)
    return E[:n, :n], E[:n, n:]


def test_worst_robust_loop_decays_at_its_radius():
    """The robust gain on the worst plant of its set (full friction, 20 ms), simulated as a
    linear loop with its own delay line: it decays, at the reported radius per tick."""
    b = robust_pendubot()
    res = b.design.balance.robust
    assert res.worst.plant == "friction theta1 0.007, theta2 0.002"
    Ad, Bd = _plant(b, joint_friction_mu(b))
    norms = _linear_run(Ad, Bd, b.design.balance.K, 20, 40000, [0.01, -0.01, 0, 0])
    assert norms[-1] < 0.01 * norms[0]
    assert _rate(norms) == pytest.approx(res.worst.radius, abs=5e-6)


def test_generated_controller_holds_the_worst_plant(built):
    """The generated C in the closed-loop runner, nonlinear plant, from 0.02 rad off upright
    with the specified joint friction and 20 ms of measurement delay: the robust gain keeps
    balancing and closes in, the shipped one loses balance."""
    for b, holds in ((robust_pendubot(), True), (built("pendubot"), False)):
        x0 = b.design.x_eq + np.array([0.02, -0.02, 0.0, 0.0])
        d = Disturbances(friction=tuple(joint_friction_mu(b)), delay=0.02)
        run = closedloop.closed_loop(b, substeps=2).run(x0, 10.0, d)
        balanced = bool(np.all(run.mode == Mode.BALANCE))
        error = float(np.max(np.abs(run.x[-1] - b.design.x_eq)))
        assert balanced == holds and (error < 0.01) == holds, (holds, error)


# -- the margin check ------------------------------------------------------------------------
def test_margin_check_of_the_shipped_pendubot(built):
    """The shipped dlqr gain: stable at every parameter extreme, unstable with the specified
    joint friction (|z| > 1, and a linear run of that plant grows) and with 40 ms of delay."""
    b = built("pendubot")
    check = margin_check(b)
    by = {m.name: m.worst for m in check.criteria}
    assert list(by) == ["m1", "m2", "L1", "l1", "l2", "I1", "I2"] + [
        "joint friction",
        "actuator lag",
        "delay",
    ]
    g = b.design.balance
    assert check.nominal.radius == pytest.approx(np.max(np.abs(g.closed_loop_eigenvalues)))
    assert all(by[p].radius < 1 for p in ["m1", "m2", "L1", "l1", "l2", "I1", "I2"])
    assert by["joint friction"].radius > 1 and by["joint friction"].plant == "friction 1 of mu"
    assert by["delay"].radius > 1 and by["delay"].delay == pytest.approx(0.04)
    Ad, Bd = _plant(b, joint_friction_mu(b))
    norms = _linear_run(Ad, Bd, g.K, 0, 40000, [0.01, -0.01, 0, 0])
    assert norms[-1] > 1e10 * norms[0]
    assert _rate(norms) == pytest.approx(by["joint friction"].radius, abs=5e-6)
    assert check.weakest.name == "delay"
    rows = check.markdown().splitlines()
    assert any(r.startswith("| joint friction |") for r in rows)
    assert json.loads(json.dumps(check.to_json()))["criteria"][-1]["name"] == "delay"
    assert "joint friction  max |z| 1.00" in check.table()


def test_margin_check_of_the_robust_pendubot():
    """The robust gain holds the joint friction criterion the shipped one fails."""
    by = {m.name: m.worst for m in margin_check(robust_pendubot()).criteria}
    assert by["joint friction"].radius < 1


def test_margin_check_of_summed_pids(built):
    """cartpole_pid: the augmented PID loop of the analysis, without the theta integrator
    whose gain is 0 (its mode at 1 moves nothing)."""
    b = built("cartpole_pid")
    g = b.design.balance
    eig = np.abs(g.closed_loop_eigenvalues)
    assert np.max(eig) == pytest.approx(1.0)  # the idle integrator
    check = margin_check(b)
    assert check.nominal.radius == pytest.approx(np.sort(eig)[-2])
    assert all(m.worst.radius < 1 for m in check.criteria)
    d = b.analysis.discrete
    full = pid_controller(g.K, g.Ki, g.integrated, d.dt)
    assert np.max(np.abs(np.linalg.eigvals(closed_loop(d.Ad, d.Bd, full)))) == pytest.approx(1.0)


# -- refusal ---------------------------------------------------------------------------------
PENDULUM = """\
name: pend
coordinates: [theta]
inputs: [u]
parameters: {m: 0.2, l: 0.3, b: 0.01, g: 9.81}
gravity: [0, -g]
bodies:
  bob: {mass: m, com: [l*sin(theta), -l*cos(theta)]}
forces:
  theta: u - b*theta_dot
equilibria:
  upright: {theta: pi}
control:
  sample_time: 0.05
  balance:
    equilibrium: upright
    method: dlqr
    Q: [10, 1]
    R: 1
    robust:
      delay: 0.3
"""


def test_refused_when_no_gain_stabilises_the_set(tmp_path, capsys):
    """An inverted pendulum (5.7 1/s) behind 0.3 s of delay: no static gain holds it (a
    delayed PD needs a delay below sqrt(2) / 5.7 = 0.25 s); one error line at the key."""
    path = tmp_path / "pend.yaml"
    path.write_text(PENDULUM)
    with pytest.raises(ModelError) as exc:
        build(path)
    assert exc.value.key == "control.balance.robust"
    assert exc.value.line == PENDULUM.splitlines().index("    robust:") + 1
    assert "no static gain found" in str(exc.value)
    assert main(["derive", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and ": control.balance.robust: no static gain found" in err[0]
    assert not (tmp_path / "out").exists()
    # a delay it can hold is designed
    ok = build_text(PENDULUM.replace("delay: 0.3", "delay: 0.1"), "pend.yaml")
    assert ok.design.balance.robust.worst.radius < 1 < ok.design.balance.robust.nominal_worst.radius
