"""The RealAIGym v2 robustness protocol (modelgen.sim.realaigym): its published numbers, its
success test, the torque response and pulses in C against numpy, and a tiny end-to-end run."""

from __future__ import annotations

import json

import numpy as np
import pytest

from modelgen.sim import realaigym as rg
from modelgen.sim import realaigym_report
from modelgen.sim.closedloop import Disturbances, closed_loop, pulse_samples
from modelgen.sim.simulate import initial_state


def test_published_settings():
    # leaderboard/pendubot/robustness_v2/benchmark_controller.py and sim_parameters.py
    assert rg.DT == 0.002 and rg.T_FINAL == 10.0 and rg.STEPS == 21
    assert rg.EPS == (0.35, 0.35, 1.0, 1.0) and rg.REPETITIONS == 10
    assert rg.MEAS_NOISE_MAX == 0.5 and rg.U_NOISE_MAX == 1.1
    assert rg.U_RESPONSE == (0.1, 2.0) and rg.DELAY_MAX == 0.04
    assert rg.PERTURBATION_RUNS == 50 and rg.PERTURBATIONS_PER_JOINT == 3
    assert rg.PERTURBATION_MIN_T_DIST == 1.0
    assert rg.PERTURBATION_SIGMA == (0.05, 0.1) and rg.PERTURBATION_AMPLITUDE == (0.5, 5.0)
    v = {k: (how, r) for k, how, r in rg.MODEL_VARIATIONS}
    assert [k for k, _, _ in rg.MODEL_VARIATIONS] == [
        "Ir",
        "m1r1",
        "I1",
        "b1",
        "cf1",
        "m2r2",
        "m2",
        "I2",
        "b2",
        "cf2",
    ]
    assert v["Ir"] == ("abs", (0.0, 1e-4))
    assert v["b1"] == v["b2"] == ("abs", (-0.1, 0.1))
    assert v["cf1"] == v["cf2"] == ("abs", (-0.2, 0.2))
    for k in ("m1r1", "I1", "m2r2", "m2", "I2"):
        assert v[k] == ("rel", (0.75, 1.25))
    # their get_par_list: n made odd, from 0 for a zero nominal
    np.testing.assert_allclose(rg.par_list(2.0, 0.75, 1.25, 21), np.linspace(1.5, 2.5, 21))
    assert len(rg.par_list(2.0, 0.75, 1.25, 4)) == 5
    np.testing.assert_array_equal(rg.par_list(0.0, 0.75, 1.25, 3), np.zeros(3))
    # the six criteria, mean of their fractions, names as in create_leaderboard.py
    assert [c for c, _ in rg.CRITERIA] == [
        "model",
        "measurement_noise",
        "u_noise",
        "u_responsiveness",
        "delay",
        "perturbation",
    ]


def test_runs_of_the_protocol(built):
    b = built("pendubot")
    loop = closed_loop(b, substeps=rg.protocol_substeps(b))
    runs = rg.protocol_runs(b, loop, perturbation_runs=3)
    count = {c: sum(r.criterion == c for r in runs) for c, _ in rg.CRITERIA}
    mapped = [m for m in rg.model_mapping(b) if m.target is not None]
    # pendubot.yaml: I1, m2, I2 by name, b1, b2 as extra viscous friction; no r1, r2, Ir, cf
    assert sorted(m.key for m in mapped) == ["I1", "I2", "b1", "b2", "m2"]
    assert count == {
        "model": 21 * len(mapped),
        "measurement_noise": 210,
        "u_noise": 210,
        "u_responsiveness": 21,
        "delay": 21,
        "perturbation": 3,
    }
    seeds = [r.disturbances.seed for r in runs]
    assert len(set(seeds)) == len(seeds)  # seeded per run
    noise = [r for r in runs if r.criterion == "measurement_noise" and r.step == 20]
    assert noise[0].disturbances.meas_std == (0.0, 0.0, 0.5, 0.5)  # velocities only
    ks = [r.value for r in runs if r.criterion == "u_responsiveness"]
    np.testing.assert_allclose(ks, np.linspace(0.1, 2.0, 21))
    delays = [r.disturbances.delay for r in runs if r.criterion == "delay"]
    np.testing.assert_allclose(delays, np.arange(21) * 0.002)
    b1 = [r for r in runs if r.label == "b1"]
    assert b1[0].disturbances.friction == (-0.1, 0.0) and b1[0].disturbances.signed_friction
    again = rg.protocol_runs(b, loop, perturbation_runs=3)
    assert [r.disturbances for r in again if r.criterion == "perturbation"] == [
        r.disturbances for r in runs if r.criterion == "perturbation"
    ]


def test_pulse_generation():
    for seed in range(20):
        mu, sigma, amp = rg.gauss_pulses(np.random.RandomState(seed))
        t = np.sort(mu.reshape(-1))
        assert t[0] >= 1.0 and t[-1] <= 10.0 - 1.0 + 1e-9
        assert np.all(np.diff(t) >= 1.0 - 1e-12)  # at least 1 s apart
        assert np.all((sigma >= 0.05) & (sigma <= 0.1))
        assert np.all((np.abs(amp) >= 0.5) & (np.abs(amp) <= 5.0))
    a = rg.gauss_pulses(np.random.RandomState(3))
    b = rg.gauss_pulses(np.random.RandomState(3))
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    # their simulator's float-summed time picks the sample before on most steps
    idx = rg.their_step_indices(5000)
    assert idx[0] == 0 and np.all(np.abs(idx - np.arange(5000)) <= 1)
    assert np.mean(idx != np.arange(5000)) > 0.5


@pytest.mark.parametrize(
    "dx,ok",
    [
        ((0.0, 0.0, 0.0, 0.0), True),
        ((0.34, -0.34, 0.99, -0.99), True),
        ((2 * np.pi + 0.1, -2 * np.pi, 0.0, 0.0), True),  # angles wrapped
        ((0.36, 0.0, 0.0, 0.0), False),
        ((0.0, -0.36, 0.0, 0.0), False),
        ((0.0, 0.0, 1.01, 0.0), False),
        ((0.0, 0.0, 0.0, 2 * np.pi), False),  # velocities not wrapped
        ((np.pi, 0.0, 0.0, 0.0), False),  # down
    ],
)
def test_final_state_success(built, dx, ok):
    b = built("pendubot")
    x = np.asarray(b.design.x_eq, dtype=float) + np.asarray(dx)
    assert rg.final_state_within(b, x) is ok


def _rk4(f, x, u, h):
    k1 = f(x, u)
    k2 = f(x + 0.5 * h * k1, u)
    k3 = f(x + 0.5 * h * k2, u)
    k4 = f(x + h * k3, u)
    return x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


def test_torque_response_and_pulses_against_numpy(built):
    b = built("pendubot")
    loop = closed_loop(b, substeps=1)
    x0 = initial_state(b)
    lim = 0.8
    for k in (0.3, 1.7):
        run = loop.run(x0, 0.3, Disturbances(u_response=k))
        last = np.zeros(1)
        for i in range(len(run.t) - 1):
            want = np.clip(last + k * (run.u[i] - last), -lim, lim)
            np.testing.assert_allclose(run.ua[i], want, rtol=0, atol=1e-12)
            last = want
        assert not np.allclose(run.ua[:-1], np.clip(run.u[:-1], -lim, lim))
    # a 3 N m Gaussian push at 0.05 s, beyond the 0.8 N m limit, then the plant in numpy
    t = np.arange(int(round(0.3 / loop.dt)) + 1) * loop.h
    push = 3.0 * np.exp(-((t - 0.05) ** 2) / (2 * 0.01**2))
    run = loop.run(x0, 0.3, Disturbances(pulse=pulse_samples(loop, 0.3, {0: push})))
    n = len(run.t) - 1
    np.testing.assert_allclose(
        run.ua[:n, 0], np.clip(run.u[:n, 0], -lim, lim) + push[:n], atol=1e-12
    )
    assert np.max(np.abs(run.ua[:, 0])) > 2.0
    x = x0.copy()
    for i in range(n):
        x = _rk4(lambda s, u: loop.plant_dynamics(s, u), x, run.ua[i], loop.h)
        np.testing.assert_allclose(run.x[i + 1], x, rtol=1e-9, atol=1e-9)


def test_end_to_end_tiny(built, tmp_path):
    b = built("pendubot")
    rep = rg.run_protocol(b, steps=2, jobs=1, repetitions=2, perturbation_runs=2)
    fr = rep.fractions()
    assert set(fr) == {c for c, _ in rg.CRITERIA}
    assert all(0.0 <= v <= 1.0 for v in fr.values())
    assert rep.score == pytest.approx(np.mean(list(fr.values())))
    assert rep.metrics["success"]  # the nominal run swings up
    realaigym_report.write_report(rep, "modelgen robustness models/pendubot.yaml", tmp_path)
    js = json.loads((tmp_path / "realaigym.json").read_text())
    assert js["score"] == pytest.approx(rep.score)
    assert {r["controller"] for r in js["leaderboard"]["rows"]} >= {"AR-EAPO", "TVLQR"}
    assert "real_ai_gym_leaderboard" in js["leaderboard"]["source"]
    md = (tmp_path / "realaigym.md").read_text()
    assert "not mapped" in md and "AR-EAPO" in md and "tau_smoothness" in md
    # the same runs again: the same verdicts (seeded per run, any executor)
    again = rg.run_protocol(b, steps=2, jobs=2, repetitions=2, perturbation_runs=2)
    np.testing.assert_array_equal(again.ok, rep.ok)
