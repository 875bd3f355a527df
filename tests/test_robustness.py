"""``modelgen robustness``: the criteria, the success test and the command line."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import modelgen_cli

from modelgen.control.reference import Mode
from modelgen.sim.closedloop import Disturbances, LoopRun, closed_loop
from modelgen.sim.criteria import (
    DURATION,
    MONTE_CARLO_PLANTS,
    MONTE_CARLO_SPAN,
    MonteCarlo,
    criteria,
    failure,
    final_state_success,
    input_noise_bound,
    monte_carlo,
    monte_carlo_draws,
    parameter_roles,
    plant_step_substeps,
    success,
)
from modelgen.sim.simulate import initial_state


def test_parameter_roles_by_structure(built):
    assert parameter_roles(built("pendubot")) == {
        "m1": "mass",
        "m2": "mass",
        "L1": "length",
        "l1": "length",
        "l2": "length",
        "I1": "inertia",
        "I2": "inertia",
    }
    assert parameter_roles(built("cartpole")) == {
        "M": "mass",
        "m": "mass",
        "l": "length",
        "I": "inertia",
        "b": "friction",
    }
    roles = parameter_roles(built("furuta"))
    assert {k for k, v in roles.items() if v == "friction"} == {"b1", "b2"}
    assert not {"g", "Rm", "Km", "Lm"} & set(roles)  # gravity and the motor are not swept


def test_a_length_in_an_inertia_stays_a_length():
    """A rod whose inertia is written from its length (``m*L**2/12``): ``L`` is a length."""
    from modelgen.pipeline import build_text

    text = (
        "name: rod\ncoordinates: [th]\ninputs: [u]\nparameters: {m: 0.2, L: 0.4, g: 9.81}\n"
        "gravity: [0, -g]\nbodies:\n  rod: {mass: m, com: [L/2*sin(th), -L/2*cos(th)], "
        "inertia: m*L**2/12, angle: th}\nforces: {th: u}\nequilibria: {down: {}, "
        "upright: {th: pi}}\n"
    )
    assert parameter_roles(build_text(text, "rod.yaml")) == {"m": "mass", "L": "length"}


def test_criteria_span_their_ranges(built):
    b = built("pendubot")
    cs = {c.name: c for c in criteria(b, 21)}
    assert cs["m1"].values[0] == pytest.approx(0.0555 * 0.75)
    assert cs["m1"].values[10] == pytest.approx(0.0555)
    assert cs["m1"].values[-1] == pytest.approx(0.0555 * 1.25)
    assert cs["joint friction"].disturbances[-1].friction == pytest.approx((0.007, 0.002))
    assert cs["measurement noise"].disturbances[-1].meas_std[2:] == pytest.approx((0.5, 0.5))
    assert cs["delay"].values[-1] == pytest.approx(0.04)
    assert cs["input noise"].disturbances[-1].u_std == pytest.approx(input_noise_bound(b))
    assert all(len(c.values) == 21 == len(c.disturbances) for c in cs.values())


@pytest.mark.parametrize("name", ["pendubot", "cartpole", "furuta"])
def test_input_noise_bound_is_where_an_ideal_controller_holds_half_the_time(built, name):
    """Monte Carlo of the ideal controller the bound assumes (each sample's velocity is one
    period's noise kick Bd n alone): at the bound about half of the 3 s holds keep every
    sample of the most sensitive velocity below 0.1; at twice the bound almost none do."""
    b = built(name)
    disc, dm = b.analysis.discrete, b.derived
    sigma = input_noise_bound(b)
    assert sigma.shape == (len(b.spec.inputs),) and np.all(sigma > 0)
    kick = np.abs(disc.Bd[[dm.state_index(v) for v in dm.qd], 0]).max()
    n = int(round(3.0 / disc.dt))
    rng = np.random.default_rng(7)
    held = [
        np.mean([np.all(np.abs(kick * s * rng.standard_normal(n)) < 0.1) for _ in range(400)])
        for s in (sigma[0], 2 * sigma[0])
    ]
    assert held[0] == pytest.approx(0.5, abs=0.08)
    assert held[1] < 0.01


def test_input_noise_bound_without_a_kick_falls_back_to_the_limit(built):
    """An input that reaches no velocity within one period has no finite bound: its sweep
    goes to its limit instead (never an infinite noise)."""
    import dataclasses

    b = built("cartpole")
    disc = dataclasses.replace(b.analysis.discrete, Bd=np.zeros_like(b.analysis.discrete.Bd))
    flat = dataclasses.replace(b, analysis=dataclasses.replace(b.analysis, discrete=disc))
    assert input_noise_bound(flat) == pytest.approx([5.0])
    # without a sample time the bound is taken at the sweep's 0.01 s: cart-pole's own
    loose = dataclasses.replace(b, analysis=dataclasses.replace(b.analysis, discrete=None))
    assert input_noise_bound(loose) == pytest.approx(input_noise_bound(b), rel=1e-9)


def test_no_controller_beats_the_bound(built):
    """The generated controller, on its own plant, at twice the bound: the velocities leave
    the criterion's 0.1 (as the bound says any controller's must); at a tenth of it, it holds."""
    b = built("cartpole")
    cl = closed_loop(b, substeps=plant_step_substeps(b))
    x0 = initial_state(b)
    top = tuple(input_noise_bound(b))
    loud = cl.run(x0, DURATION, Disturbances(u_std=tuple(2 * v for v in top), seed=5))
    assert failure(b, loud, success(b, loud)[0]) == "velocity"
    quiet = cl.run(x0, DURATION, Disturbances(u_std=tuple(0.1 * v for v in top), seed=5))
    assert success(b, quiet)[0]


def test_success_criterion(built):
    b = built("cartpole")
    cl = closed_loop(b, substeps=plant_step_substeps(b))
    x0 = initial_state(b)
    ok, ts = success(b, cl.run(x0, DURATION))
    assert ok and 0 < ts <= 15
    assert failure(b, cl.run(x0, DURATION), ok) is None
    # open loop it never balances
    idle = cl.run(x0, DURATION, open_loop=True)
    assert success(b, idle) == (False, None) and failure(b, idle, False) == "no balance"
    # a plant that blows up fails
    boom = cl.run(x0, DURATION, Disturbances(params={"M": 0.0, "m": 0.0, "I": 0.0}))
    assert boom.diverged and not success(b, boom)[0] and failure(b, boom, False) == "diverged"
    # balanced, but shaken by input noise: the velocities exceed 0.1
    shaken = cl.run(x0, DURATION, Disturbances(u_std=(1.0,), seed=3))
    assert not success(b, shaken)[0] and failure(b, shaken, False) == "velocity"


def _ending_at(b, x_last, mode=Mode.COAST, u=0.0, diverged=False):
    """A two-tick run from the balance equilibrium whose last state is ``x_last``."""
    x_eq = np.asarray(b.design.x_eq, dtype=float)
    x = np.array([x_eq, x_last], dtype=float)
    nu = len(b.spec.inputs)
    return LoopRun(
        np.array([0.0, 0.01]),
        x,
        x.copy(),
        np.full((2, nu), u),
        np.zeros((2, nu)),
        np.array([Mode.BALANCE, mode]),
        diverged,
        None,
    )


def test_final_state_success_is_realaigyms_test(built):
    """RealAIGym's leaderboard test: the last state only, each coordinate within 0.35 of upright
    and each velocity within 1.0, whatever the mode; the limits still hold."""
    b = built("cartpole")  # states x, x_dot, theta, theta_dot; upright theta = 0
    assert final_state_success(b, _ending_at(b, [0.3, -0.9, 0.34, 0.99]))
    assert final_state_success(b, _ending_at(b, [0.0, 0.0, 2 * np.pi + 0.3, 0.0]))  # a turn on
    for bad in (
        [0.0, 0.0, 0.36, 0.0],
        [0.0, 1.01, 0.0, 0.0],
        [0.0, 0.0, 0.0, -1.01],
        [-0.36, 0.0, 0.0, 0.0],
        [0.0, 0.0, np.pi, 0.0],
    ):
        assert not final_state_success(b, _ending_at(b, bad)), bad
    assert not final_state_success(b, _ending_at(b, [0.0] * 4, u=5.5))  # beyond |f| <= 5
    assert not final_state_success(b, _ending_at(b, [0.0] * 4, diverged=True))
    rail = _ending_at(b, [0.0] * 4)
    rail.x[0, 0] = 0.6  # off the rail
    assert not final_state_success(b, rail)
    # the swing-up criterion asks far more: the same end, held, in BALANCE mode
    p = built("pendubot")  # upright at theta1 = pi/2, theta2 = 0
    end = np.asarray(p.design.x_eq, dtype=float) + [0.3, -0.3, 0.5, -0.5]
    assert final_state_success(p, _ending_at(p, end)) and not success(p, _ending_at(p, end))[0]


def test_free_arm_is_judged_by_speed_alone(built):
    """The Furuta arm is free (no restoring target): a balanced hold passes wherever the arm
    stands (a turn and more from its start), and fails on the arm's speed alone."""
    b = built("furuta")
    x_eq = np.asarray(b.design.x_eq, dtype=float)
    n = int(round(4.0 / 0.01))
    t = np.arange(n) * 0.01
    arm, arm_dot = (b.derived.state_index(s) for s in (b.derived.q[0], b.derived.qd[0]))

    def hold(at, speed=0.0):
        x = np.tile(x_eq, (n, 1))
        x[:, arm] = at
        x[:, arm_dot] = speed
        return LoopRun(
            t, x, x.copy(), np.zeros((n, 1)), np.zeros((n, 1)), np.full(n, 2), False, None
        )

    for at in (0.4, 2 * np.pi + 0.2, -7.0):
        assert success(b, hold(at))[0], at
    moving = hold(0.4, speed=0.2)
    assert not success(b, moving)[0] and failure(b, moving, False) == "velocity"


def test_swingup_success_implies_final_state_success(built):
    """Each run the swing-up criterion passes also passes the looser final-state test (both from
    the same sweep), and the final-state test passes runs the other fails under noise."""
    from modelgen.sim.robustness import sweep

    res = sweep(built("cartpole"), steps=3, jobs=1, progress=False)
    assert res.ok_final.shape == res.ok.shape
    assert np.all(res.ok_final[res.ok])
    noisy = [i for i, c in enumerate(res.crits) if c.kind == "input_noise"][0]
    assert res.final_scores[noisy] >= res.scores[noisy]


def test_monte_carlo_draws_are_reproducible_and_within_the_span(built):
    """Every plant draws every swept parameter at once, within the span, from the fixed seed:
    the same draws on every call, plant i's the same whatever the number of plants."""
    b = built("pendubot")
    names = list(parameter_roles(b))
    draws = monte_carlo_draws(b, MonteCarlo(6, 0.1))
    assert draws.shape == (6, len(names))
    assert np.all(np.abs(draws) <= 0.1) and np.all(draws != 0)
    assert np.ptp(draws, axis=0).min() > 0.02  # each parameter differs from plant to plant
    assert np.array_equal(draws, monte_carlo_draws(b, MonteCarlo(6, 0.1)))
    assert np.array_equal(draws[:3], monte_carlo_draws(b, MonteCarlo(3, 0.1)))
    assert not np.array_equal(draws, monte_carlo_draws(b, MonteCarlo(6, 0.1, seed=2)))
    wide = monte_carlo_draws(b, MonteCarlo(200, 0.9))
    assert np.all(np.abs(wide) <= 0.9) and wide.min() < -0.85 and wide.max() > 0.85
    crit = monte_carlo(b, MonteCarlo(6, 0.1))
    assert crit.kind == "monte_carlo" and list(crit.parameters) == names
    assert np.array_equal(crit.deviations, draws)
    nominal = b.spec.parameters
    for d, row in zip(crit.disturbances, draws, strict=True):
        assert list(d.params) == names  # every parameter at once, nothing else
        assert [d.params[n] for n in names] == pytest.approx(
            [nominal[n] * (1 + r) for n, r in zip(names, row, strict=True)], rel=1e-12
        )
    assert MonteCarlo() == MonteCarlo(MONTE_CARLO_PLANTS, MONTE_CARLO_SPAN, 1)


def test_monte_carlo_fails_plants_far_from_the_model(built):
    """+-50 % on the cart-pole: some plants fail, each listed with its draw and the label of
    the same plant run on its own; the result is the same on two processes and beside the
    swept criteria."""
    from modelgen.sim.executors import LocalProcesses
    from modelgen.sim.robustness import sweep, to_json, to_markdown

    b = built("cartpole")
    mc = MonteCarlo(5, 0.5)
    res = sweep(b, 2, jobs=1, progress=False, monte_carlo=mc, swept=False)
    assert res.crits == [] and res.ok.shape == (0, 2)
    runs = res.monte_carlo
    assert runs is not None and 0 < runs.fraction < 1
    assert runs.fraction == pytest.approx(runs.ok.mean())
    cl = closed_loop(b, substeps=plant_step_substeps(b))
    i = runs.failed[0]
    alone = cl.run(initial_state(b), DURATION, runs.crit.disturbances[i])
    assert not success(b, alone)[0] and failure(b, alone, False) == runs.reasons[i]
    data = to_json(res, "cmd")
    assert data["criteria"] == [] and data["mean_score"] is None
    js = data["monte_carlo"]
    assert js["plants"] == 5 and js["span"] == 0.5 and js["success"] == runs.ok.tolist()
    assert js["deviations"] == [list(r) for r in monte_carlo_draws(b, mc)]
    assert [f["index"] for f in js["failures"]] == runs.failed
    for f in js["failures"]:
        assert f["failure"] and not js["success"][f["index"]]
        assert list(f["deviations"].values()) == js["deviations"][f["index"]]
    md = to_markdown(res, "cmd")
    for k in runs.failed:
        row = " | ".join(f"{100 * r:+.1f} %" for r in runs.crit.deviations[k])
        assert f"| {k} | {row} | {runs.reasons[k]}" in md
    assert f"plant {i}  {runs.reasons[i]}" in res.table()
    two = sweep(b, 2, executor=LocalProcesses(2), progress=False, monte_carlo=mc)
    assert two.monte_carlo is not None and len(two.crits) == len(criteria(b, 2))
    assert np.array_equal(two.monte_carlo.ok, runs.ok) and two.monte_carlo.reasons == runs.reasons
    assert np.array_equal(two.monte_carlo.settle, runs.settle, equal_nan=True)


@pytest.mark.slow
def test_cli_writes_json_md_png(tmp_path):
    out = tmp_path / "rob"
    p = modelgen_cli(
        "robustness",
        "models/cartpole.yaml",
        "--steps",
        "3",
        "--jobs",
        "2",
        "--monte-carlo",
        "4",
        "--out",
        out,
    )
    stdout, stderr = p.communicate(timeout=300)
    assert p.returncode == 0, stderr
    data = json.loads((out / "robustness.json").read_text())
    assert data["model"] == "cartpole" and data["steps"] == 3
    names = [c["name"] for c in data["criteria"]]
    assert names[:5] == ["M", "m", "l", "I", "b"]
    assert {"joint friction", "measurement noise", "input noise", "actuator lag", "delay"} <= set(
        names
    )
    for c in data["criteria"]:
        assert len(c["values"]) == len(c["success"]) == 3
        assert c["score"] == pytest.approx(np.mean(c["success"]))
        assert c["score_final_state"] == pytest.approx(np.mean(c["success_final_state"]))
        assert all(f for s, f in zip(c["success"], c["success_final_state"], strict=True) if s)
        if c["kind"] == "parameter":
            assert c["success"][1]  # the middle step is the nominal plant, which balances
        else:
            assert c["success"][0]  # no disturbance at all
    assert data["mean_score"] == pytest.approx(np.mean([c["score"] for c in data["criteria"]]))
    assert data["final_state"]["mean_score"] == pytest.approx(
        np.mean([c["score_final_state"] for c in data["criteria"]])
    )
    assert "RealAIGym" in data["final_state"]["note"]
    noisy = next(c for c in data["criteria"] if c["name"] == "input noise")
    assert noisy["values"][-1] == 1.0 and data["input_noise_bound"]["std"]["f"] > 0
    # the console gives each criterion's failure reasons, as the report's table does
    for c in data["criteria"]:
        marks = "".join("#" if ok else "." for ok in c["success"])
        line = f"{c['name']:>20s}  {c['score']:.2f}  {marks}"
        why = [f for f in c["failure"] if f]
        counts = ", ".join(f"{r} {why.count(r)}" for r in dict.fromkeys(why))
        assert (line + (f"  {counts}" if counts else "")) in stdout.splitlines(), line
    # the second configuration: the generated estimator in the loop, reported apart
    assert data["configuration"].startswith("controller alone")
    est = data["with_estimator"]
    assert est["configuration"].startswith("controller + generated estimator")
    assert [c["name"] for c in est["criteria"]] == names
    for c in est["criteria"]:
        assert c["score"] == pytest.approx(np.mean(c["success"]))
        assert c["success"][1 if c["kind"] == "parameter" else 0]
    assert est["mean_score"] == pytest.approx(np.mean([c["score"] for c in est["criteria"]]))
    assert est["final_state"]["mean_score"] == pytest.approx(
        np.mean([c["score_final_state"] for c in est["criteria"]])
    )
    assert (out / "robustness_estimator.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "generated estimator" in (out / "robustness.md").read_text()
    assert (out / "robustness.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "| criterion |" in (out / "robustness.md").read_text()
    assert "robustness cartpole" in stderr  # the progress bar
    # the Monte Carlo beside the criteria, in both configurations, apart from the mean score
    assert "--monte-carlo 4" in data["command"]
    for mc in (data["monte_carlo"], est["monte_carlo"]):
        assert mc["plants"] == 4 and mc["span"] == 0.1 and len(mc["success"]) == 4
        assert list(mc["parameters"]) == names[:5]
        assert mc["success_fraction"] == pytest.approx(np.mean(mc["success"]))
        assert [f["index"] for f in mc["failures"]] == [
            i for i, ok in enumerate(mc["success"]) if not ok
        ]
    assert data["monte_carlo"]["deviations"] == est["monte_carlo"]["deviations"]
    assert stdout.count("monte carlo") == 2
    assert (out / "robustness.md").read_text().count("### Monte Carlo") == 2


@pytest.mark.slow
def test_cli_monte_carlo_alone(tmp_path):
    """``--monte-carlo-only``: the Monte Carlo without the swept criteria; a wide span fails
    plants, listed with their draws on the console and in the files; no PNG."""
    out = tmp_path / "mc"
    p = modelgen_cli(
        "robustness",
        "models/cartpole.yaml",
        "--monte-carlo",
        "5",
        "--monte-carlo-span",
        "0.5",
        "--monte-carlo-only",
        "--jobs",
        "2",
        "--quiet",
        "--out",
        out,
    )
    stdout, stderr = p.communicate(timeout=300)
    assert p.returncode == 0, stderr
    data = json.loads((out / "robustness.json").read_text())
    assert data["criteria"] == [] and data["mean_score"] is None
    assert data["command"].endswith(
        "--monte-carlo 5 --monte-carlo-span 0.5 --monte-carlo-only --out " + str(out)
    )
    for mc in (data["monte_carlo"], data["with_estimator"]["monte_carlo"]):
        assert mc["failures"] and mc["success_fraction"] < 1
        for f in mc["failures"]:
            assert f"plant {f['index']}  {f['failure']}" in stdout
            assert all(abs(v) <= 0.5 for v in f["deviations"].values())
    assert "| plant | M | m | l | I | b | failure |" in (out / "robustness.md").read_text()
    assert not list(out.glob("*.png")) and stdout.strip().endswith("robustness.{json,md}")


@pytest.mark.parametrize(
    "args,key",
    [
        (["--steps", "1"], "--steps"),
        (["--jobs", "0"], "--jobs"),
        (["--steps", "x"], "steps"),
        (["--monte-carlo", "-1"], "--monte-carlo"),
        (["--monte-carlo-span", "0"], "--monte-carlo-span"),
        (["--monte-carlo-span", "1"], "--monte-carlo-span"),
        (["--monte-carlo-only", "--monte-carlo", "0"], "--monte-carlo-only"),
        (["--monte-carlo-only", "--steps", "3"], "--steps"),
        (["--protocol", "realaigym", "--monte-carlo", "5"], "--monte-carlo"),
    ],
)
def test_cli_bad_arguments(tmp_path, args, key):
    out = tmp_path / "rob"
    p = modelgen_cli("robustness", "models/cartpole.yaml", "--out", out, *args)
    stdout, stderr = p.communicate(timeout=120)
    assert p.returncode == 2
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and key in lines[0]
    assert not out.exists()


@pytest.mark.slow
def test_cli_out_is_a_file_and_missing_model(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    p = modelgen_cli("robustness", "models/cartpole.yaml", "--out", f)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 2 and err.startswith("error:")
    p = modelgen_cli("robustness", tmp_path / "missing.yaml", "--out", tmp_path / "o")
    _, err = p.communicate(timeout=120)
    assert p.returncode == 2 and err.startswith("error:")
    assert not (tmp_path / "o").exists()


def test_cli_monte_carlo_help_gives_the_defaults():
    """The help's defaults of the Monte Carlo options are the criterion's constants."""
    import argparse

    from modelgen.cli import make_parser

    sub = next(a for a in make_parser()._actions if isinstance(a, argparse._SubParsersAction))
    text = " ".join(sub.choices["robustness"].format_help().split())
    assert f"0: none (default: {MONTE_CARLO_PLANTS})" in text
    assert f"within +-{100 * MONTE_CARLO_SPAN:g} % (default: {MONTE_CARLO_SPAN:g})" in text
