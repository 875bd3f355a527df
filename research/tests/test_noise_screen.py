"""``research/noise_screen.py``: its Monte Carlo hold probability and its steady-state Kalman
gain against closed forms, and its prediction against the committed sweep.

A check of a research script, not part of the product's test suite: run it with
``python3 -m pytest research/tests``."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import norm

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "research"))

import noise_screen as ns  # noqa: E402

from modelgen.pipeline import build as built  # noqa: E402

DT = 0.01


def _deadbeat_loop() -> ns.LinearLoop:
    """A unit mass sampled at DT whose input moves the velocity by exactly itself per tick,
    and no position tolerance: with ``u = -v`` each sample's velocity is that tick's noise."""
    return ns.LinearLoop(
        "deadbeat",
        np.array([[1.0, DT], [0.0, 1.0]]),
        np.array([[0.0], [1.0]]),
        DT,
        np.array([[1.0, 0.0]]),
        np.array([0]),
        np.array([1]),
        np.array([math.inf]),
        np.array([1e9]),
        np.array([1.0]),
    )


@pytest.mark.parametrize("target", [0.5, 0.9])
def test_hold_probability_of_a_deadbeat_loop_is_the_closed_form(target):
    """Velocity n_k ~ N(0, s^2) at each of the N = 3 s / DT held samples: all below 0.1 with
    probability (2 Phi(0.1 / s) - 1)^N; s is chosen to make that ``target``."""
    loop = _deadbeat_loop()
    n = int(round(3.0 / DT))
    s = 0.1 / norm.ppf((1 + target ** (1 / n)) / 2)
    p = ns.hold_probability(
        loop, np.array([[0.0, 1.0]]), None, np.array([[s]]), np.zeros(1), trials=4000, seed=3
    )
    assert abs(p[0] - target) < 0.03  # 4000 draws: standard error <= 0.008


def test_hold_probability_sees_a_loop_that_does_not_cancel():
    """The same noise with a gain that only halves the velocity: the velocity's variance grows
    to s^2 / (1 - 0.25), and the hold probability falls well below the deadbeat's 0.5."""
    loop = _deadbeat_loop()
    n = int(round(3.0 / DT))
    s = 0.1 / norm.ppf((1 + 0.5 ** (1 / n)) / 2)
    p = ns.hold_probability(
        loop, np.array([[0.0, 0.5]]), None, np.array([[s]]), np.zeros(1), trials=2000, seed=4
    )
    assert p[0] < 0.3


def test_kalman_gain_of_a_scalar_random_walk():
    """x+ = x + w (var q), y = x + e (var r): the predicted variance solves P^2 - q P - q r = 0,
    the gain is P / (P + r)."""
    q, r = 0.3, 2.0
    P = (q + math.sqrt(q * q + 4 * q * r)) / 2
    L = ns.kalman_gain(np.array([[1.0]]), np.array([[1.0]]), np.array([[q]]), np.array([[r]]))
    assert L[0, 0] == pytest.approx(P / (P + r), rel=1e-12)


def test_screen_predicts_the_committed_cartpole_sweep():
    """The screen's noise scores of models/cartpole.yaml, both configurations (the estimator's
    measurement-noise tuning included), within 0.1 of those the full sweep measured
    (docs/robustness/cartpole/robustness.json)."""
    path = ROOT / "models" / "cartpole.yaml"
    b = built(path)
    loop = ns.LinearLoop.of(b)
    K = b.design.balance.K
    data = json.loads((ROOT / "docs" / "robustness" / "cartpole" / "robustness.json").read_text())
    for block, L in ((data, None), (data["with_estimator"], ns.model_filter(b, loop))):
        got = {c["name"]: c["score"] for c in block["criteria"]}
        inp, meas = ns.scores(loop, K, L, trials=100)
        assert abs(inp - got["input noise"]) < 0.1
        assert abs(meas - got["measurement noise"]) < 0.1


def test_adaptive_filter_without_adaptation_is_the_steady_filter():
    """With a tuning rate of 0 the time-varying filter starts at, and stays on, the Riccati
    fixed point: fed the same outputs and inputs, its estimates are the steady-state gain's."""
    b = built(ROOT / "models" / "cartpole.yaml")
    loop = ns.LinearLoop.of(b)
    ed = b.estimator
    steady = ns.SteadyFilter(loop, ns.filter_gain(b, loop))
    frozen = ns.AdaptiveFilter(loop, ed.Qd, ed.r, 0.02, ed.r * 1e8, gain=0.0)
    rng = np.random.default_rng(9)
    steady.reset(5)
    frozen.reset(5)
    for _ in range(300):
        y = 1e-3 * rng.standard_normal((5, 2))
        u = rng.standard_normal((5, 1))
        a, f = steady.step(y, u), frozen.step(y, u)
        np.testing.assert_allclose(f, a, rtol=1e-7, atol=1e-9)
    assert np.max(np.abs(a)) > 1e-3  # the estimates did move
