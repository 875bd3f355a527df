"""Tracking errors of a closed-loop run against the model's ``control.balance.reference``."""

from __future__ import annotations

import numpy as np

from ..control.laws import TIME_SYMBOL, ControlLaws
from ..dynamics.numeric import lambdify, wrap_angle
from ..pipeline import Built
from .simulate import Run


def reference_traces(
    built: Built, run: Run, laws: ControlLaws | None = None
) -> dict[str, np.ndarray]:
    """x_ref(t) at each tick of ``run`` for each state the model's reference names
    (``laws``: the model's control laws, when the caller has them)."""
    bal = built.spec.control.balance
    if bal is None or built.design is None:
        return {}
    dm = built.derived
    laws = laws or built.laws
    if laws is None or laws.reference is None:
        return {}
    ref = lambdify([list(dm.states), TIME_SYMBOL], [laws.numeric(e) for e in laws.reference])
    xr = np.array([np.asarray(ref(x, t), dtype=float) for x, t in zip(run.x, run.t, strict=True)])
    return {str(s): xr[:, dm.state_index(s)] for s in dm.states if str(s) in bal.reference}


def tracking_errors(built: Built, run: Run) -> dict[str, dict[str, float]]:
    """Per referenced state: RMS and peak of x - x_ref(t) over the run (angles wrapped).

    Parameters
    ----------
    built : Built
    run : modelgen.sim.simulate.Run

    Returns
    -------
    dict
        ``{state: {"rms": ..., "max": ...}}`` for each state the reference names; empty
        without a reference.
    """
    if built.design is None:
        return {}
    laws = built.laws
    traces = reference_traces(built, run, laws)
    if laws is None or not traces:
        return {}
    out = {}
    for n, xr in traces.items():
        i = built.derived.state_index(n)
        e = run.x[:, i] - xr
        if laws.periodic[i]:
            e = wrap_angle(e)
        out[n] = {"rms": float(np.sqrt(np.mean(e**2))), "max": float(np.max(np.abs(e)))}
    return out
