"""``research/swingup_feasibility.py``: the Furuta swing-up it optimises is a trajectory of the
model, and the friction it adds is the robustness sweep's.

A check of a research script, not part of the product's test suite: run it with
``python3 -m pytest research/tests``."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "research"))

import swingup_feasibility as sf  # noqa: E402

from modelgen.pipeline import build as built  # noqa: E402
from modelgen.sim.criteria import joint_friction_mu  # noqa: E402


def test_radau_differentiates_cubics_exactly():
    """The collocation's derivative matrix is exact on polynomials of its degree."""
    tau, C = sf.radau_coefficients(3)
    for coeffs in ([1.0, 0, 0, 0], [0.5, -2.0, 1.0, 3.0]):
        poly = np.poly1d(coeffs)
        values = np.array([poly(t) for t in tau])
        slopes = np.array([np.polyder(poly)(t) for t in tau])
        np.testing.assert_allclose(values @ C, slopes, atol=1e-12)


def test_frictionless_swingup_replays_on_the_models_own_equations():
    """Solved without friction (3 s, |V| <= 10), its input sequence, integrated independently
    through modelgen's NumericModel, ends upright at rest; with the sweep's full friction added
    the same sequence falls far short, so the replay does see the friction."""
    b = built(ROOT / "models" / "furuta.yaml")
    r = sf.solve(dict(b.spec.parameters), 10.0, 3.0, -1.0)
    assert r["solved"] and r["max_abs_V"] <= 10.0 + 1e-6
    x = sf.replay(b, 0.0, r["V"], 3.0)
    vel = [b.derived.states.index(v) for v in b.derived.qd]
    assert abs(x[1] + np.pi) < 0.01 and np.max(np.abs(x[vel])) < 0.05
    rubbed = sf.replay(b, 1.0, r["V"], 3.0)
    assert abs(rubbed[1] + np.pi) > 0.5
    assert joint_friction_mu(b) == pytest.approx((0.007, 0.002))
