"""The closed-loop runner in C (modelgen.sim.closedloop) against the Python loop and the reference.

Zero disturbances: the same loop as ``simulate``'s Python loop over the generated C plant and
controller, step for step. Each disturbance does what it claims (delay, lag, noise, divergence)
and a perturbed plant equals the numpy reference built with the perturbed parameters.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import modelgen_cli

from modelgen.codegen.build import build_c
from modelgen.dynamics.numeric import NumericModel
from modelgen.model.sym import symbol
from modelgen.sim.closedloop import Disturbances, closed_loop
from modelgen.sim.simulate import initial_state, python_loop, simulate

# the whole file is in the slow tier (docs/development.md#tests)
pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]


def _numeric_with(built_model, params):
    dm = built_model.derived
    new = dict(dm.params)
    for k, v in params.items():
        new[symbol(k)] = v
    return NumericModel(dataclasses.replace(dm, params=new))


@pytest.mark.parametrize(
    "name,duration,substeps", [("pendubot", 3.0, 2), ("cartpole", 6.0, 10), ("furuta", 4.0, 10)]
)
def test_zero_disturbances_equal_python_loop(built, name, duration, substeps):
    b = built(name)
    x0 = initial_state(b)
    cm = build_c(b)
    ref = python_loop(b, x0, duration, cm.rk4_step, cm.controller(), substeps=substeps)
    run = closed_loop(b, substeps=substeps).run(x0, duration)
    assert not run.diverged and len(run.t) == len(ref.t)
    np.testing.assert_array_equal(run.t, ref.t)
    np.testing.assert_array_equal(run.mode, ref.mode)
    np.testing.assert_allclose(run.x, ref.x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(run.u, ref.u, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(run.xm, run.x)  # no noise, no delay: measured = true
    np.testing.assert_array_equal(run.ua, run.u)  # no lag, no noise: applied = commanded
    assert len(set(run.mode)) > 1  # it really switched (swing-up, then balance)


def test_simulate_c_uses_the_runner(built):
    b = built("cartpole")
    x0 = initial_state(b)
    run = simulate(b, x0, 2.0, plant="c", substeps=10)
    direct = closed_loop(b, substeps=10).run(x0, 2.0)
    np.testing.assert_array_equal(run.x, direct.x)
    assert run.diverged is False and run.t_diverged is None


def test_plant_dynamics_equal_perturbed_reference(built):
    b = built("furuta")
    cl = closed_loop(b, substeps=10)
    changed = {"m2": 0.03 * 1.2, "L1": 0.15 * 0.8, "b1": 3.7e-6 * 1.25, "j2": 2.081e-4 * 0.75}
    num = _numeric_with(b, changed)
    rng = np.random.default_rng(4)
    for _ in range(20):
        x = rng.uniform(-3, 3, b.derived.nx)
        u = rng.uniform(-10, 10, b.derived.nu)
        ref = num.dynamics(x, u)
        np.testing.assert_allclose(
            cl.plant_dynamics(x, u, changed), ref, rtol=1e-11, atol=1e-11 * np.max(np.abs(ref))
        )
        assert not np.allclose(cl.plant_dynamics(x, u), ref)  # the change mattered


def test_perturbed_run_equals_reference_loop(built):
    b = built("cartpole")
    changed = {"M": 0.463 * 1.2, "l": 0.165 * 0.9, "b": 0.1 * 1.25}
    num = _numeric_with(b, changed)
    x0 = initial_state(b)
    ref = python_loop(b, x0, 5.0, num.rk4_step, build_c(b).controller(), substeps=10)
    run = closed_loop(b, substeps=10).run(x0, 5.0, Disturbances(params=changed))
    np.testing.assert_array_equal(run.mode, ref.mode)
    np.testing.assert_allclose(run.x, ref.x, rtol=0, atol=1e-8)
    nominal = closed_loop(b, substeps=10).run(x0, 5.0)
    assert np.max(np.abs(nominal.x - run.x)) > 1e-3


def test_joint_friction_is_the_friction_model(built):
    """The pendubot plant with extra friction (0.007, 0.002) is models/pendubot_friction.yaml."""
    b, bf = built("pendubot"), built("pendubot_friction")
    cl = closed_loop(b, substeps=2)
    mu = (0.007, 0.002)
    rng = np.random.default_rng(5)
    for _ in range(20):
        x = rng.uniform(-5, 5, 4)
        u = rng.uniform(-0.8, 0.8, 1)
        np.testing.assert_allclose(
            cl.plant_dynamics(x, u, friction=mu), bf.numeric.dynamics(x, u), rtol=1e-11, atol=1e-11
        )
    x0 = initial_state(b)
    ref = python_loop(b, x0, 2.0, bf.numeric.rk4_step, build_c(b).controller(), substeps=2)
    run = cl.run(x0, 2.0, Disturbances(friction=mu))
    np.testing.assert_array_equal(run.mode, ref.mode)
    np.testing.assert_allclose(run.x, ref.x, rtol=0, atol=1e-8)


def test_delay_shifts_the_measurement(built):
    b = built("cartpole")
    cl = closed_loop(b, substeps=10)
    x0 = initial_state(b)
    ticks = 3
    run = cl.run(x0, 4.0, Disturbances(delay=ticks * cl.dt))
    # the controller sees the state of exactly `ticks` periods ago (x0 before the start)
    np.testing.assert_array_equal(run.xm[ticks:], run.x[:-ticks])
    np.testing.assert_array_equal(run.xm[:ticks], np.tile(x0, (ticks, 1)))
    # a delay of part of a period (7 plant steps): the state 7 steps before each tick
    sub = cl.run(x0, 1.0, Disturbances(delay=7 * cl.h))
    h = cl.h
    cm = build_c(b)
    x = np.asarray(x0, float)
    states = [x.copy()]
    for k in range(len(sub.t) - 1):
        for _ in range(cl.substeps):
            x = cm.rk4_step(x, sub.ua[k], h)
            states.append(x.copy())
    states = np.array(states)
    for k in range(1, len(sub.t)):
        np.testing.assert_allclose(sub.xm[k], states[k * cl.substeps - 7], rtol=0, atol=1e-9)
    # and the closed-loop response changes
    assert np.max(np.abs(run.x - cl.run(x0, 4.0).x)) > 1e-3


def test_lag_is_a_first_order_filter(built):
    b = built("cartpole")
    cl = closed_loop(b, substeps=10)
    tau = 0.03
    run = cl.run(initial_state(b), 3.0, Disturbances(lag=tau, actuator_limits=False))
    a = math.exp(-cl.dt / tau)
    # over one period with the command held: ua_k - u_k = (ua_{k-1} - u_k) exp(-dt/tau)
    np.testing.assert_allclose(
        run.ua[1:] - run.u[1:], (run.ua[:-1] - run.u[1:]) * a, rtol=0, atol=1e-12
    )
    np.testing.assert_allclose(run.ua[0], run.u[0] * (1 - a), rtol=0, atol=1e-12)
    assert np.max(np.abs(run.ua - run.u)) > 0.1


def test_noise_reproducible_with_set_std(built):
    b = built("cartpole")
    cl = closed_loop(b, substeps=10)
    x0 = initial_state(b)  # at rest hanging: open loop, the plant stays exactly there
    std = (0.01, 0.5, 0.02, 0.4)
    d = Disturbances(meas_std=std, u_std=(0.7,), seed=11, actuator_limits=False)
    r1 = cl.run(x0, 30.0, d, open_loop=True)
    r2 = cl.run(x0, 30.0, d, open_loop=True)
    r3 = cl.run(x0, 30.0, dataclasses.replace(d, seed=12), open_loop=True)
    np.testing.assert_array_equal(r1.xm, r2.xm)
    np.testing.assert_array_equal(r1.ua, r2.ua)
    assert not np.array_equal(r1.xm, r3.xm)
    err = r1.xm - r1.x
    n = len(err)
    np.testing.assert_allclose(err.std(axis=0), std, rtol=4 / math.sqrt(2 * n))
    assert np.all(np.abs(err.mean(axis=0)) < 4 * np.array(std) / math.sqrt(n))
    # input noise: open loop commands 0, the actuator applies the noise
    assert np.all(r1.u == 0)
    np.testing.assert_allclose(r1.ua[:, 0].std(), 0.7, rtol=4 / math.sqrt(2 * n))
    # white: no correlation between successive samples
    e = err[:, 1]
    assert abs(np.corrcoef(e[1:], e[:-1])[0, 1]) < 4 / math.sqrt(n)


def test_divergence_is_flagged(built):
    b = built("pendubot")
    cl = closed_loop(b, substeps=2)
    massless = {k: 0.0 for k in ("m1", "m2", "I1", "I2")}  # M = 0: no finite acceleration
    run = cl.run(initial_state(b), 5.0, Disturbances(params=massless))
    assert run.diverged and run.t_diverged == pytest.approx(cl.h)
    assert len(run.t) == 1
    ok = cl.run(initial_state(b), 0.5)
    assert not ok.diverged and ok.t_diverged is None


def test_python_loop_flags_divergence(built):
    b = built("cartpole")

    def blows_up(x, u, h):
        return np.full_like(x, np.nan)

    run = python_loop(b, initial_state(b), 1.0, blows_up, build_c(b).controller(), substeps=10)
    assert run.diverged and run.t_diverged == pytest.approx(b.spec.control.sample_time / 10)


def test_simulate_cli_reports_divergence_flag(tmp_path):
    p = modelgen_cli("simulate", "models/cartpole.yaml", "--duration", "1", "--out", tmp_path)
    out, err = p.communicate(timeout=120)
    assert p.returncode == 0, err
    summary = json.loads((tmp_path / "cartpole_simulation.json").read_text())
    assert summary["diverged"] is False and summary["diverged_at"] is None
    assert "warning" not in err


def test_bad_configuration_raises(built):
    b = built("cartpole")
    cl = closed_loop(b, substeps=10)
    with pytest.raises(ValueError):
        cl.run(initial_state(b), 1.0, Disturbances(delay=-1.0))
    with pytest.raises(ValueError):
        cl.run(initial_state(b), 1.0, Disturbances(meas_std=(1.0, 2.0)))
    with pytest.raises(KeyError):
        cl.run(initial_state(b), 1.0, Disturbances(params={"nope": 1.0}))


def test_simulate_cli_warns_on_divergence(tmp_path, monkeypatch, capsys):
    """A run that blew up is reported in the summary JSON and by a warning line on stderr."""
    import modelgen.sim.simulate as sim
    from modelgen.cli import main

    real = sim.simulate

    def blown(built_model, x0, duration, **kw):
        r = real(built_model, x0, 0.5, **kw)
        return sim.Run(r.t, r.x, r.u, r.mode, True, 0.5)

    monkeypatch.setattr(sim, "simulate", blown)
    assert (
        main(["simulate", "models/cartpole.yaml", "--duration", "2", "--out", str(tmp_path)]) == 0
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("warning: cartpole:") and "0.5 s" in err[0]
    summary = json.loads((tmp_path / "cartpole_simulation.json").read_text())
    assert summary["diverged"] is True and summary["diverged_at"] == 0.5


class _EstimatedController:
    """The firmware's composition, written independently of the C runner: outputs of the
    measured state -> generated estimator (with the command of ``latency + 1`` ticks ago) ->
    the estimate predicted ``latency`` ticks ahead with the commands since (RK4, ``substeps``
    per tick of ``dt``) -> generated controller at ``t + latency dt``."""

    def __init__(self, cm, x0, latency=0, substeps=1, dt=0.0, encoders=None):
        self.cm, self.est, self.ctl = cm, cm.estimator(), cm.controller()
        self.encoders = encoders  # (state index of each coordinate, counts per unit) or None
        self.est.init(x0)
        self.uh = [np.zeros(cm.nu) for _ in range(latency + 1)]  # uh[d]: d + 1 ticks ago
        self.latency, self.substeps, self.dt = latency, substeps, dt
        self.xhat = []

    def step(self, x, t):
        if self.encoders is not None:  # read as the firmware's HAL and app read encoders
            x = np.array(x, dtype=float)
            iq, cpu = self.encoders
            x[iq] = (np.floor(x[iq] * cpu) + 0.5) / cpu
        y = self.cm.outputs(x, self.uh[0])
        xh, _ = self.est.step(y, self.uh[self.latency])
        self.xhat.append(xh.copy())
        xc = xh.copy()
        for d in range(self.latency - 1, -1, -1):
            for _ in range(self.substeps):
                xc = self.cm.rk4_step(xc, self.uh[d], self.dt / self.substeps)
        u, mode = self.ctl.step(xc, t + self.latency * self.dt)
        self.uh = [u.copy()] + self.uh[:-1]
        return u, mode


@pytest.mark.parametrize(
    "name,duration,substeps", [("pendubot", 3.0, 2), ("cartpole", 6.0, 10), ("furuta", 4.0, 10)]
)
def test_estimator_loop_equals_python_composition(built, name, duration, substeps):
    b = built(name)
    x0 = initial_state(b)
    cm = build_c(b)
    comp = _EstimatedController(cm, x0)
    ref = python_loop(b, x0, duration, cm.rk4_step, comp, substeps=substeps)
    run = closed_loop(b, substeps=substeps).run(x0, duration, Disturbances(estimator=True))
    assert not run.diverged and len(run.t) == len(ref.t)
    np.testing.assert_array_equal(run.mode, ref.mode)
    np.testing.assert_allclose(run.x, ref.x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(run.u, ref.u, rtol=0, atol=1e-9)
    np.testing.assert_allclose(run.xhat, np.array(comp.xhat), rtol=0, atol=1e-9)
    assert len(set(run.mode)) > 1  # it really swung up and switched on the estimate


@pytest.mark.parametrize("name", ["cartpole", "furuta"])
def test_estimator_loop_on_encoders_equals_python_composition(built, name):
    """``counts_per_unit``: the estimator configuration reads the measured coordinates as the
    firmware's encoders do (floor of q * counts per unit, at the centre of the count), as
    the robustness sweep runs it; against the composition above, and it differs from the
    unquantised loop."""
    from modelgen.control.estimator import counts_per_unit

    b = built(name)
    x0 = initial_state(b)
    cm = build_c(b)
    cpu = counts_per_unit(b.spec, b.derived)
    loop = closed_loop(b, substeps=4)
    run = loop.run(x0, 3.0, Disturbances(estimator=True, counts_per_unit=tuple(cpu)))
    # the composition is fed the runner's own measured states: a quantiser is discontinuous,
    # so a plant integrated apart (1 ulp off at a count boundary) would read another count
    comp = _EstimatedController(cm, x0, encoders=(b.numeric.iq, cpu))
    for k, t in enumerate(run.t):
        u, mode = comp.step(run.xm[k], t)
        assert mode == run.mode[k], k
        np.testing.assert_allclose(u, run.u[k], rtol=0, atol=1e-9, err_msg=f"tick {k}")
    np.testing.assert_allclose(run.xhat, np.array(comp.xhat), rtol=0, atol=1e-9)
    assert len(set(run.mode)) > 1
    plain = loop.run(x0, 3.0, Disturbances(estimator=True))
    assert np.max(np.abs(plain.xhat - run.xhat)) > 1e-6
    with pytest.raises(ValueError, match="counts_per_unit"):
        loop.run(x0, 0.1, Disturbances(estimator=True, counts_per_unit=(0.0,) * b.derived.nq))


def test_estimator_loop_with_latency_equals_python_composition(tmp_path):
    """``control.estimator.latency``: the runner's estimator configuration predicts the estimate
    over it, as the firmware app does with FW_DELAY_TICKS; against the composition above."""
    from modelgen.pipeline import build

    text = (ROOT / "models" / "pendubot.yaml").read_text()
    old = "    process_noise: {theta1_dot: 0.02, theta2_dot: 0.02}\n"
    path = tmp_path / "pendubot.yaml"
    path.write_text(text.replace(old, old + "    latency: 0.005\n"))
    b = build(path)
    d = b.estimator
    assert d.latency == 5
    x0 = initial_state(b)
    cm = build_c(b)
    comp = _EstimatedController(cm, x0, latency=5, substeps=d.substeps, dt=d.dt)
    ref = python_loop(b, x0, 2.0, cm.rk4_step, comp, substeps=2)
    run = closed_loop(b, substeps=2).run(x0, 2.0, Disturbances(estimator=True))
    np.testing.assert_array_equal(run.mode, ref.mode)
    np.testing.assert_allclose(run.x, ref.x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(run.xhat, np.array(comp.xhat), rtol=0, atol=1e-9)
    assert len(set(run.mode)) > 1
    # and the prediction matters: without it the same loop runs differently
    nominal = build(ROOT / "models" / "pendubot.yaml")
    other = closed_loop(nominal, substeps=2).run(x0, 2.0, Disturbances(estimator=True))
    assert np.max(np.abs(other.u - run.u)) > 1e-3


def test_estimator_loop_sees_only_the_outputs(built):
    """Velocity noise alone does not reach the estimator (it gets the outputs, positions), so
    the estimator run is unchanged by it; the controller-alone run is not."""
    b = built("cartpole")
    x0 = initial_state(b)
    cl = closed_loop(b, substeps=10)
    dm = b.derived
    std = np.zeros(dm.nx)
    for v in dm.qd:
        std[dm.state_index(v)] = 0.5
    clean = cl.run(x0, 2.0, Disturbances(estimator=True))
    noisy = cl.run(x0, 2.0, Disturbances(estimator=True, meas_std=tuple(std), seed=5))
    np.testing.assert_array_equal(noisy.x, clean.x)
    alone = cl.run(x0, 2.0, Disturbances(meas_std=tuple(std), seed=5))
    assert np.max(np.abs(alone.x - cl.run(x0, 2.0).x)) > 1e-3
    # position noise does reach it
    std[dm.state_index(dm.q[1])] = 1e-3
    pos = cl.run(x0, 2.0, Disturbances(estimator=True, meas_std=tuple(std), seed=5))
    assert np.max(np.abs(pos.x - clean.x)) > 1e-6
    assert clean.xhat is not None and alone.xhat is None
