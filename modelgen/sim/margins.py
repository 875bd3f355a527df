"""How far the shipped balance gain is from instability over the robustness sweep's plants.

For a model with a balance design and a sample time, per criterion of
:func:`~modelgen.sim.criteria.criteria` that changes the linear loop, the worst closed-loop
``|z|`` of the generated controller's gain (the summed PIDs' augmented loop for method ``pid``)
over that criterion's plants, each linearised at the balance equilibrium and sampled at the
sample time (:mod:`modelgen.control.robust`):

* a parameter: the sweep's two extremes, -25 % and +25 %;
* the joint friction: every step of the sweep, 0 to the specified mu;
* the actuator lag: every step but 0, the first-order lag an extra state per input
  (``tau u_a' = u - u_a``);
* the delay: every whole number of sample times from 0 to the sweep's longest delay.

The margin is ``1 - max |z|``: negative where the linear loop is unstable. The noise criteria do
not change the linear loop and have none.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..control.design import Gain
from ..control.robust import (
    Controller,
    PlantSet,
    Worst,
    linearise,
    pid_controller,
    plant_set,
    state_feedback,
    with_parameters,
    worst,
)
from ..pipeline import Built
from .criteria import Criterion, criteria

#: the criteria kinds that change the linear loop, in the sweep's order
LINEAR_KINDS = ("parameter", "friction", "lag", "delay")


@dataclass(frozen=True)
class Margin:
    """One criterion's worst loop."""

    name: str
    kind: str
    detail: str
    worst: Worst


@dataclass(frozen=True)
class MarginCheck:
    """The shipped gain's worst loop per criterion, and on the nominal plant."""

    sample_time: float
    nominal: Worst
    criteria: tuple[Margin, ...]

    @property
    def weakest(self) -> Margin:
        """The criterion with the largest ``|z|``, the least margin (the first of equals)."""
        return max(self.criteria, key=lambda m: m.worst.radius)

    def table(self) -> str:
        """The terminal summary: a line per criterion."""
        lines = [
            f"stability margin of the linear loop (1 - max |z|, sampled at "
            f"{self.sample_time:g} s; nominal |z| {self.nominal.radius:.6f})"
        ]
        for m in self.criteria:
            w = m.worst
            lines.append(
                f"{m.name:>20s}  max |z| {w.radius:.6f}  margin {w.margin:+.2e}  at {w.where}"
            )
        return "\n".join(lines)

    def markdown(self) -> str:
        """A section of ``robustness.md``."""
        lines = [
            "## Stability margin of the linear loop",
            "",
            "The shipped gain's closed loop linearised at the balance equilibrium and sampled at "
            f"{self.sample_time:g} s, over each criterion's plants (parameters at -25 % and "
            "+25 %, every friction and lag step, the delay in whole sample times): the largest "
            "eigenvalue magnitude and the margin 1 - max |z| (negative: unstable). Nominal: "
            f"|z| = {self.nominal.radius:.6f} (margin {self.nominal.margin:.3g}).",
            "",
            "| criterion | plants | max abs z | margin | at |",
            "|---|---|---|---|---|",
        ]
        for m in self.criteria:
            w = m.worst
            lines.append(f"| {m.name} | {m.detail} | {w.radius:.6f} | {w.margin:.3g} | {w.where} |")
        return "\n".join(lines) + "\n"

    def to_json(self) -> dict:
        """The ``margins`` object of ``robustness.json``."""
        return {
            "sample_time": self.sample_time,
            "nominal": self.nominal.as_dict(),
            "criteria": [
                {"name": m.name, "kind": m.kind, "detail": m.detail, **m.worst.as_dict()}
                for m in self.criteria
            ],
        }


def controller(g: Gain, dt: float) -> Controller:
    """The linear part of the controller generated for gain ``g`` at sample time ``dt``. Of the
    summed PIDs, an integrator whose gain is 0 is left out: it moves nothing, its mode stays
    at 1."""
    if g.Ki is None:
        return state_feedback(g.K)
    acts = np.flatnonzero(np.any(g.Ki != 0, axis=0))
    return pid_controller(g.K, g.Ki[:, acts], [g.integrated[i] for i in acts], dt)


def lagged(A: np.ndarray, B: np.ndarray, tau: float) -> tuple[np.ndarray, np.ndarray]:
    """The plant behind a first-order actuator lag ``tau u_a' = u - u_a``, on ``[x; u_a]``."""
    n, m = B.shape
    top = np.hstack([A, B])
    bottom = np.hstack([np.zeros((m, n)), -np.eye(m) / tau])
    return np.vstack([top, bottom]), np.vstack([np.zeros((n, m)), np.eye(m) / tau])


def criterion_plants(
    built: Built, c: Criterion, x: np.ndarray, u: np.ndarray, dt: float
) -> PlantSet | None:
    """The plants of criterion ``c`` (of a kind in LINEAR_KINDS) about the balance equilibrium
    (x, u), discretised at ``dt``; None when it has none beside the nominal plant (a lag sweep
    of 0 only)."""
    num = built.numeric
    if c.kind == "parameter":
        ends = (0, len(c.values) - 1)
        plants = [linearise(with_parameters(num, c.disturbances[i].params), x, u) for i in ends]
        labels = [_parameter_label(built, c.name, c.values[i]) for i in ends]
        return plant_set(plants, labels, dt)
    if c.kind == "friction":
        plants = [linearise(num, x, u, friction=d.friction) for d in c.disturbances]
        return plant_set(plants, [f"friction {f:g} of mu" for f in c.values], dt)
    A, B = linearise(num, x, u)
    if c.kind == "lag":
        taus = [t for t in c.values if t > 0]
        labels = [f"lag {t * 1e3:g} ms" for t in taus]
        return plant_set([lagged(A, B, t) for t in taus], labels, dt) if taus else None
    ticks = int(np.floor(max(c.values) / dt + 1e-9))
    return plant_set([(A, B)], ["nominal"], dt, range(ticks + 1))


def _parameter_label(built: Built, name: str, value: float) -> str:
    nominal = built.spec.parameters[name]
    rel = f" ({100 * (value / nominal - 1):+.0f} %)" if nominal else ""
    return f"{name} = {value:.4g}{rel}"


def margin_check(built: Built) -> MarginCheck | None:
    """The shipped gain's worst loop over each linear criterion of the sweep; None without a
    balance design or a sample time."""
    dt = built.spec.control.sample_time
    if built.design is None or dt is None:
        return None
    ctl = controller(built.design.balance, dt)
    x, u = built.design.x_eq, built.design.u_eq
    nominal = worst(plant_set([linearise(built.numeric, x, u)], ["nominal"], dt), ctl)
    out = []
    for c in criteria(built):
        if c.kind not in LINEAR_KINDS:
            continue
        ps = criterion_plants(built, c, x, u, dt)
        if ps is None:
            continue
        w = worst(ps, ctl.measuring(ps.Ad.shape[-1]))
        out.append(Margin(c.name, c.kind, c.detail, w))
    return MarginCheck(float(dt), nominal, tuple(out))
