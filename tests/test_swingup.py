"""Swing-up from rest exactly at the down equilibrium, then balance, on the real physics.

Closed loop: the generated C controller at the model's sample time; the plant integrated by the
Python reference (``plant="python"``, independent of the generated C) with a step finer than the
controller period.  Criterion: within 15 s the state reaches and then holds for at
least 3 s every coordinate within 0.05 rad (m) of upright (the Furuta arm: 0.3 rad of its start)
and every velocity below 0.1, in BALANCE mode; the input always within its limit; the cart never
beyond |x| = 0.5 m.
"""

from __future__ import annotations

import numpy as np
import pytest

from modelgen.control.reference import Mode
from modelgen.sim.simulate import HOLD_TIME, free_coordinates, initial_state, settle_time, simulate

# the whole file is in the slow tier (docs/development.md#tests)
pytestmark = pytest.mark.slow

SETTLE_WITHIN = 15.0
#: model -> plant RK4 substeps per controller period (plant step)
CASES = {
    "cartpole": 10,  # 10 ms controller, 1 ms plant
    "furuta": 10,  # 6.7 ms controller, 0.67 ms plant (motor pole at -939 1/s)
    "pendubot": 2,  # 1 ms controller, 0.5 ms plant
    "pendubot_report": 2,  # the report's own model, law and switcher
}


@pytest.mark.parametrize("name", list(CASES))
def test_swings_up_and_balances(built, name):
    b = built(name)
    x0 = initial_state(b)
    lim = b.spec.control.limits
    run = simulate(b, x0, SETTLE_WITHIN + HOLD_TIME, plant="python", substeps=CASES[name])
    assert len(run.t) == int(round((SETTLE_WITHIN + HOLD_TIME) / b.spec.control.sample_time)) + 1
    ts = settle_time(b, run)
    assert ts is not None and ts <= SETTLE_WITHIN, f"{name}: not settled (t_s = {ts})"
    assert run.t[-1] - ts >= HOLD_TIME
    assert run.mode[-1] == Mode.BALANCE
    for j, u in enumerate(b.spec.inputs):
        lo, hi = lim[u]
        assert np.all(run.u[:, j] >= lo - 1e-12) and np.all(run.u[:, j] <= hi + 1e-12)
    # it really swung: the run started in swing-up, far from upright
    assert run.mode[0] != Mode.BALANCE
    if name == "cartpole":
        assert np.max(np.abs(run.x[:, 0])) <= 0.5


def test_furuta_arm_settles_near_its_start(built):
    b = built("furuta")
    run = simulate(b, initial_state(b), 8.0, plant="c", substeps=10)
    (i,) = free_coordinates(b)
    assert abs(run.x[-1, i] - run.x[0, i]) <= 0.3


def test_report_law_fails_on_physical_pendubot(built, tmp_path):
    """The document's law and theta1-only switcher do not balance the physical arm (REFERENCE.md),
    which is why models/pendubot.yaml carries a different, searched one."""
    from modelgen.pipeline import build

    src = built("pendubot").path
    text = open(src).read()
    head = text[: text.index("  swingup:")]
    (tmp_path / "pendubot_doc.yaml").write_text(
        head
        + """  swingup:
    law: collocated_pfl_pd
    coordinate: theta1
    target: pi/2
    kp: 90
    kd: 12
  switch:
    balance_when: abs(wrap(theta1 - pi/2)) < 22*pi/180
    coast_when: abs(wrap(theta1 - pi/2)) < 23*pi/180
"""
    )
    b = build(tmp_path / "pendubot_doc.yaml")
    run = simulate(b, initial_state(b), SETTLE_WITHIN + HOLD_TIME, plant="c", substeps=2)
    assert settle_time(b, run) is None
