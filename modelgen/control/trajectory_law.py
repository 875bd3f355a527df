"""The ``trajectory`` swing-up law: a planned swing-up as tables, and how a controller follows it
(docs/trajopt.md).

:func:`solve` plans (or reuses) the swing-up of :mod:`modelgen.control.trajectory`;
:func:`trajectory_law` turns it into a :class:`TrajectoryLaw`: the reference states, their slopes,
the inputs and the time-varying LQR gains at evenly spaced table points, a whole number of
sample times apart, so that the generated C and the Python reference find the reference of a
tick by integer arithmetic. Between points the state is a cubic Hermite curve, the input and the
gain straight lines; the input is read at the middle of the tick it is held over.

The controller's cycle (the same in C and in :class:`~modelgen.control.reference.PyController`):

* **track** (mode SWINGUP): ``u = u_ref - K (x - x_ref)`` at the tick since the start; balance
  takes over when the balance cost-to-go falls below ``handover``. The swing-up is abandoned
  when a coordinate strays more than ``deviation`` from the reference before the end (a push),
  or when the trajectory ended ``settle`` seconds ago without a catch. The plan's clock runs
  on in balance: a fall out of balance before the end resumes the plan where the clock stands,
  after it goes back to the end (its last point, whose gain is the balance one's), held as
  long;
* **rest** (mode SWINGUP too; COAST stays undriven): an LQR of the start equilibrium brings the
  arm to rest there; once every state is within ``rest`` of it the swing-up starts again from
  tick 0.

The TVLQR gains are designed along the reference exactly as the tables give it, tick by tick
(:func:`modelgen.control.tvlqr.tvlqr_gains`), and the whole law (tracking, handover, balance) is
replayed from rest at the start through ``NumericModel.rk4_step`` with the whole controller's
Python reference before it is accepted (:func:`accept`).
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Callable, Collection
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import control
import numpy as np

from ..dynamics.numeric import wrap_angle
from ..model.spec import TrajectoryRequest
from .built import DesignedModel
from .design import Design
from .trajectory import (
    PLAN_MARGIN,
    Trajectory,
    final_weights,
    held_step,
    holding_input,
    input_limits,
    plan_refined,
    replay_substeps,
)
from .tvlqr import discretise, tvlqr_gains

#: the largest tracking error of a coordinate before the swing-up is abandoned, by kind
DEVIATION = {"angle": 1.0, "position": 0.25}  # rad, m
#: the band around the start in which the arm is at rest, by kind of state
REST_BAND = {"angle": 0.1, "position": 0.05, "velocity": 0.3}  # rad, m, rad/s or m/s
#: the replay of the whole law runs this long after the trajectory's end and settle time (s)
REPLAY_EXTRA = 1.0
#: the whole law's replay must end in balance at a cost-to-go below this fraction of the
#: handover level
REPLAY_COST = 0.01
#: default handover levels tried, each a quarter of the one before (:func:`accept`)
HANDOVER_TRIES = 6
#: the cache file's format; a file of another format is solved again
CACHE_FORMAT = 2


@dataclass(frozen=True)
class TrajectoryLaw:
    """A planned swing-up as the controller's tables (see the module docstring).

    Attributes
    ----------
    dt : float
        The sample time; table points are ``per_point`` sample times apart.
    x, slope : ndarray (P, NX)
        The reference state at each point and its change per table interval (x_dot times the
        spacing), the Hermite tangents.
    u : ndarray (P, NU)
        The reference input at each point.
    K : ndarray (P, NU, NX)
        The TVLQR gain at each point.
    x_from, u_from : ndarray
        The start equilibrium and the input that holds it; ``K_rest`` its LQR gain.
    deviation, rest : ndarray (NX,)
        Per state: the largest tracking error (infinite for velocities and extra states), and
        the at-rest band.
    periodic : ndarray of bool (NX,)
        Angles, whose errors are wrapped.
    settle_ticks : int
        Ticks after the trajectory's end during which its end is held for a catch.
    handover : float
        The balance cost-to-go below which balance takes over.
    duration : float
        The planned swing-up's length, s.
    """

    dt: float
    per_point: int
    x: np.ndarray
    slope: np.ndarray
    u: np.ndarray
    K: np.ndarray
    x_from: np.ndarray
    u_from: np.ndarray
    K_rest: np.ndarray
    deviation: np.ndarray
    rest: np.ndarray
    periodic: np.ndarray
    settle_ticks: int
    handover: float
    duration: float
    #: the whole law's replay from rest: its final cost-to-go over the handover level
    replay_cost: float = math.nan
    #: the planner's solution (:func:`solution_json`), written beside the C to be reused
    plan: dict = field(default_factory=dict)
    #: whether that solution was reused (stored, or solved earlier in this process)
    reused: bool = False
    #: per state: a free coordinate's position (:func:`modelgen.control.laws.free_coordinates`),
    #: not judged by the replay's final cost (a plan may end anywhere in it); empty: none
    free: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))

    @property
    def points(self) -> int:
        return len(self.x)

    @property
    def end_tick(self) -> int:
        """The tick of the last table point (the trajectory's end, rounded up)."""
        return (self.points - 1) * self.per_point

    def reference(self, tick: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x_ref, u_ref, K) at ``tick`` sample times since the start (the C's arithmetic)."""
        i, r = divmod(int(tick), self.per_point)
        if i >= self.points - 1:
            return self.x[-1], self.u[-1], self.K[-1]
        m = float(self.per_point)
        s = r / m
        su = (2 * r + 1) / (2 * m)
        a, b = 1.0 - s, s * s
        h00, h10 = (1.0 + 2.0 * s) * a * a, s * a * a
        h01, h11 = b * (3.0 - 2.0 * s), b * (s - 1.0)
        x = h00 * self.x[i] + h10 * self.slope[i] + h01 * self.x[i + 1] + h11 * self.slope[i + 1]
        u = self.u[i] + su * (self.u[i + 1] - self.u[i])
        K = self.K[i] + s * (self.K[i + 1] - self.K[i])
        return x, u, K

    def error(self, x: np.ndarray, ref: np.ndarray) -> np.ndarray:
        """x - ref, angle errors wrapped to (-pi, pi]."""
        dx = np.asarray(x, float) - ref
        dx[self.periodic] = wrap_angle(dx[self.periodic])
        return dx

    def track(self, tick: int, x: np.ndarray) -> np.ndarray | None:
        """The tracking input at ``tick``, or None when the swing-up is to be abandoned (off
        the reference before the end, or past the end and the settle time)."""
        if tick > self.end_tick + self.settle_ticks:
            return None
        xr, ur, K = self.reference(tick)
        dx = self.error(x, xr)
        if tick < self.end_tick and not np.all(np.abs(dx) <= self.deviation):
            return None
        return ur - K @ dx

    def at_rest(self, x: np.ndarray) -> bool:
        """Every state within its band of the start."""
        return bool(np.all(np.abs(self.error(x, self.x_from)) <= self.rest))

    def come_to_rest(self, x: np.ndarray) -> np.ndarray:
        """The start equilibrium's LQR input (before saturation)."""
        return self.u_from - self.K_rest @ self.error(x, self.x_from)


# -- planning, with the solution kept ------------------------------------------------------

_SOLVED: dict[str, dict[str, Any]] = {}
#: a controller's step, ``step(x, t) -> (u, mode)``
#: (:meth:`~modelgen.control.reference.PyController.step`)
Step = Callable[[np.ndarray, float], tuple[np.ndarray, int]]


def problem_key(built: DesignedModel, request: TrajectoryRequest) -> str:
    """A digest of what the planned swing-up depends on: the derived equations with the
    parameters in, the limits, the equilibria, the sample time, the declared free coordinates and
    travel, and the planner's options as the file gives them (not the resolution the planner
    finds; the TVLQR weights, handover, bands and settle time are not part of it)."""
    dm = built.derived
    spec = built.spec
    parts = [
        f"format {CACHE_FORMAT}",
        *(str(dm.numeric(m)) for m in (dm.M, dm.h, dm.B, dm.zdot)),
        repr(sorted(built.spec.control.limits.items())),
        repr({k: np.asarray(v).tolist() for k, v in built.analysis.equilibria.items()}),
        repr(built.spec.control.sample_time),
        repr((sorted(spec.control.free), sorted(spec.travel.items()))),
        repr(
            (
                request.start,
                request.end,
                request.horizon,
                request.knots,
                sorted(request.bounds.items()),
                request.input_weight,
                request.time_weight,
            )
        ),
    ]
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()


def stored_plan(path: Path, key: str) -> dict[str, Any] | None:
    """The solution stored in the JSON file ``path`` if it solves the problem ``key``, else
    None (also for a missing or unreadable file)."""
    try:
        stored = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return stored if isinstance(stored, dict) and stored.get("problem") == key else None


def solve(
    built: DesignedModel,
    request: TrajectoryRequest,
    lookup: Callable[[str], dict[str, Any] | None] | None = None,
    progress: Callable[[str], None] | None = None,
    check: Callable[[Trajectory], None] | None = None,
    ends: tuple[Collection[str], Collection[str]] = ((), ()),
) -> tuple[Trajectory, dict[str, Any], bool]:
    """The planned swing-up of ``built`` for ``request``, its solution as :func:`solution_json`
    gives it, and whether it was reused rather than solved: from an earlier call in this
    process, or from ``lookup(problem key)`` (a stored solution of that problem, or None),
    else solved (:func:`plan`), ``progress`` told of each attempt and ``check`` (the whole
    controller's replay) asked to accept each plan the refinement finds. A reused solution
    holds the resolution that succeeded: it is never refined again.

    Raises
    ------
    ModelError
        From :func:`modelgen.control.trajectory.plan_refined` when no swing-up is found.
    """
    key = problem_key(built, request)
    data = _SOLVED.get(key)
    if data is None and lookup is not None:
        data = lookup(key)
    reused = data is not None
    if data is None:
        data = solution_json(built, plan(built, request, progress, check, ends), key)
    _SOLVED[key] = data
    return from_solution(data), data, reused


def plan(
    built: DesignedModel,
    request: TrajectoryRequest,
    progress: Callable[[str], None] | None = None,
    check: Callable[[Trajectory], None] | None = None,
    ends: tuple[Collection[str], Collection[str]] = ((), ()),
) -> Trajectory:
    """:func:`modelgen.control.trajectory.plan_refined` with the planner's options of
    ``request`` (solved now, never cached), replayed: the knots, horizon and bounds it gives
    kept, the others refined until the replay (and ``check``) accepts the plan."""
    return plan_refined(
        built,
        knots=request.knots,
        horizon=request.horizon,
        bounds=request.bounds,
        weights=(request.input_weight, request.time_weight),
        start=request.start,
        end=request.end,
        check=check,
        progress=progress,
        ends=ends,
    )


def solution_json(built: DesignedModel, traj: Trajectory, key: str) -> dict[str, Any]:
    """The planner's solution as the cache file holds it: knots, inputs at the knots and
    midpoints, the model file's hash and the problem key."""
    return {
        "model": built.spec.name,
        "model_sha256": built.spec.source.sha256,
        "problem": key,
        "format": CACHE_FORMAT,
        "states": [str(s) for s in built.derived.states],
        "inputs": list(built.spec.inputs),
        "duration": traj.duration,
        "cost": traj.cost,
        "attempts": [a.rsplit("; ", 1)[0] for a in traj.attempts],  # not their times
        "resolution": traj.resolution,
        "x_from": traj.x_from.tolist(),
        "x_to": traj.x_to.tolist(),
        "t": traj.t.tolist(),
        "x": traj.x.tolist(),
        "u": traj.u.tolist(),
        "u_mid": traj.u_mid.tolist(),
    }


def from_solution(data: dict[str, Any]) -> Trajectory:
    """The :class:`Trajectory` of a stored solution (its knots; not replayed)."""
    return Trajectory(
        t=np.asarray(data["t"], float),
        x=np.asarray(data["x"], float),
        u=np.asarray(data["u"], float),
        u_mid=np.asarray(data["u_mid"], float),
        x_from=np.asarray(data["x_from"], float),
        x_to=np.asarray(data["x_to"], float),
        cost=float(data["cost"]),
        solve_time=0.0,
        attempts=list(data["attempts"]),
        resolution=dict(data["resolution"]),
    )


# -- the law's design ------------------------------------------------------------------------


def trajectory_law(
    built: DesignedModel,
    traj: Trajectory,
    request: TrajectoryRequest,
    periodic: tuple[bool, ...],
    solution: dict | None = None,
    free: tuple[bool, ...] = (),
) -> TrajectoryLaw:
    """The tables, gains, bands and default handover level of the ``trajectory`` law along
    ``traj`` (``solution``: its stored plan, kept on the law; ``free``: per state, a free
    coordinate's position); :func:`accept` checks it.

    Raises
    ------
    ModelError
        At ``control.balance`` without a cost-to-go (the handover needs one), at
        ``control.limits`` without a limit on every input, and at ``control.sample_time``
        without one.
    """
    spec, num, design = built.spec, built.numeric, built.design
    if design is None or design.balance.S is None:
        raise spec.source.error(
            "control.balance", "law trajectory needs an LQR balance design (Q and R)"
        )
    lo, hi = _finite_limits(built)
    dt = float(spec.control.sample_time or 0.0)
    if not dt > 0:
        raise spec.source.error("control.sample_time", "law trajectory needs a sample time")
    per = np.asarray(periodic, dtype=bool)
    knots = len(traj.t) - 1  # the plan's, as the planner found them
    m = max(1, math.ceil(traj.duration / dt / (2 * knots) - 1e-9))
    spacing = m * dt
    npts = math.ceil(traj.duration / spacing - 1e-9) + 1
    x = np.zeros((npts, num.nx))
    u = np.zeros((npts, num.nu))
    for i in range(npts - 1):
        x[i], u[i] = traj.sample(num.dynamics, i * spacing)
    x[0], x[-1] = traj.x_from, traj.x_to  # exactly (the solver meets them to its tolerance)
    # within the planner's bounds: the collocation's quadratic input overshoots them between
    # knots where the plan switches fast (bang-bang)
    u[:-1] = np.clip(u[:-1], PLAN_MARGIN * lo, PLAN_MARGIN * hi)
    u[-1] = np.clip(design.u_eq, lo, hi)
    slope = np.array([spacing * num.dynamics(xi, ui) for xi, ui in zip(x, u, strict=True)])
    slope[-1] = 0.0
    Q, R, S_N = _weights(built, request, dt)
    rest = _bands(built, per, request)
    draft = TrajectoryLaw(
        dt=dt,
        per_point=m,
        x=x,
        slope=slope,
        u=u,
        K=np.zeros((npts, num.nu, num.nx)),
        x_from=traj.x_from,
        u_from=_start_input(built, traj.x_from),
        K_rest=np.zeros((num.nu, num.nx)),
        deviation=rest[0],
        rest=rest[1],
        periodic=per,
        settle_ticks=int(round(request.settle / dt)),
        handover=math.inf,
        duration=traj.duration,
        plan=dict(solution or {}),
        free=np.asarray(free, dtype=bool),
    )
    law = _with_gains(built, draft, Q, R, S_N)
    if request.handover is not None:
        return replace(law, handover=request.handover)
    return replace(law, handover=entry_level(design, law, saturation_level(design, lo, hi)))


def accept(
    built: DesignedModel,
    law: TrajectoryLaw,
    controller: Callable[[TrajectoryLaw], Step],
    balance: int,
) -> TrajectoryLaw:
    """``law`` with its handover level and :attr:`~TrajectoryLaw.replay_cost`, once the
    controller (``controller(law)`` gives its ``step(x, t) -> (u, mode)``: the Python reference
    of the generated one) has swung the nominal model up from rest at the start and ends in its
    mode ``balance`` (:func:`replay_law`). Unless the model file gives the level, the default
    level and up to :data:`HANDOVER_TRIES` - 1 levels each a quarter of the one before are
    tried, the first that passes kept: a weak balance gain (a robust one, say) has a large
    unsaturated region from which it still cannot catch a fast swing.

    Raises
    ------
    ModelError
        At ``control.swingup`` when no level's replay ends in balance at most
        :data:`REPLAY_COST` of the handover level.
    """
    swingup = built.spec.control.swingup
    assert swingup is not None and swingup.trajectory is not None  # a trajectory law's model
    fixed = swingup.trajectory.handover is not None
    tries = 1 if fixed else HANDOVER_TRIES
    ratio = math.inf
    for i in range(tries):
        candidate = replace(law, handover=law.handover / 4.0**i)
        ratio = replay_law(built, candidate, controller(candidate), balance)
        if ratio <= REPLAY_COST:
            return replace(candidate, replay_cost=ratio)
    what = (
        f"ends at {ratio:.3g} of the handover cost (at most {REPLAY_COST:g})"
        if math.isfinite(ratio)
        else "does not end in balance"
    )
    levels = "" if fixed else f" at any of {tries} handover levels"
    raise built.spec.source.error(
        "control.swingup",
        f"the tracked swing-up, replayed from rest, {what}{levels}",
        "try control.swingup.knots (more), horizon (longer), bounds on the speeds or a "
        "handover level",
    )


def _finite_limits(built: DesignedModel) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = input_limits(built)
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise built.spec.source.error(
            "control.limits", "law trajectory needs a limit on every input"
        )
    return lo, hi


def _weights(
    built: DesignedModel, request: TrajectoryRequest, dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The TVLQR's per-step weights and final cost (:func:`final_weights`): the request's Q and
    R, read as the balance design reads its own (per step for dlqr, per second otherwise), or
    the balance design's."""
    Q = None if request.Q is None else np.asarray(request.Q, float)
    R = None if request.R is None else np.asarray(request.R, float)
    return final_weights(built, dt, Q, R)


def _start_input(built: DesignedModel, x_from: np.ndarray) -> np.ndarray:
    """The input that holds the start, an equilibrium of the model (its linearisation's)."""
    u = holding_input(built, x_from)
    assert u is not None  # the start is one of the analysed equilibria (trajectory._equilibria)
    return u


def _bands(
    built: DesignedModel, per: np.ndarray, request: TrajectoryRequest
) -> tuple[np.ndarray, np.ndarray]:
    """(deviation, rest) per state: the request's values, else the defaults by kind."""
    dm = built.derived
    names = [str(s) for s in dm.states]
    kinds = {}
    for q, qd in zip(dm.q, dm.qd, strict=True):
        kinds[str(q)] = "angle" if per[dm.state_index(q)] else "position"
        kinds[str(qd)] = "velocity"
    deviation = np.array(
        [request.deviation.get(n, DEVIATION.get(kinds.get(n, ""), math.inf)) for n in names]
    )
    rest = np.array([request.rest.get(n, REST_BAND.get(kinds.get(n, ""), math.inf)) for n in names])
    return deviation, rest


def entry_level(design: Design, law: TrajectoryLaw, cap: float) -> float:
    """The largest cost-to-go level up to ``cap`` that the planned reference, once below it,
    never leaves again: balance taking over there does not meet a reference that climbs back
    out. With ``g`` the reference's cost-to-go per tick, ``P`` its running minimum and ``M``
    its running maximum from the end, a level ``c`` first entered at tick ``k`` (``P(k) < c <=
    P(k - 1)``) is kept iff ``c > M(k)``; the answer is the largest such ``c``."""
    S = np.asarray(design.balance.S, float)
    g = np.empty(law.end_tick + 1)
    for k in range(len(g)):
        dx = law.error(law.reference(k)[0], design.x_eq)
        g[k] = dx @ S @ dx
    prefix_min = np.minimum.accumulate(g)
    suffix_max = np.maximum.accumulate(g[::-1])[::-1]
    before = np.concatenate([[math.inf], prefix_min[:-1]])
    entries = np.flatnonzero(prefix_min < before)  # ticks where the running minimum drops
    kept = [min(before[k], cap) for k in entries if suffix_max[k] < cap]
    return float(max(kept)) if kept else cap


def saturation_level(design: Design, lo: np.ndarray, hi: np.ndarray) -> float:
    """The largest cost-to-go level whose ellipsoid the balance gain crosses without
    saturating: min over inputs of margin^2 / (k S^-1 k'), margin the distance of u_eq to the
    nearer limit."""
    K = np.asarray(design.balance.K, float)
    Sinv = np.linalg.inv(np.asarray(design.balance.S, float))
    ueq = np.asarray(design.u_eq, float)
    margin = np.minimum(hi - ueq, ueq - lo)
    return float(min(margin[j] ** 2 / (K[j] @ Sinv @ K[j]) for j in range(len(K))))


def _with_gains(
    built: DesignedModel, law: TrajectoryLaw, Q: np.ndarray, R: np.ndarray, S_N: np.ndarray
) -> TrajectoryLaw:
    """``law`` with its TVLQR gains (designed tick by tick along the tables' reference, kept
    at the table points; the last point's is the final cost's) and the rest gain."""
    num = built.numeric
    ticks = law.end_tick
    xs = np.zeros((ticks, num.nx))
    us = np.zeros((ticks, num.nu))
    for k in range(ticks):
        xs[k], us[k], _ = law.reference(k)
    Kt = tvlqr_gains(num, xs, us, law.dt, Q, R, S_N)
    K = np.zeros_like(law.K)
    K[:-1] = Kt[:: law.per_point]
    Ad, Bd = discretise(num, law.x[-1], law.u[-1], law.dt)
    BtS = Bd.T @ S_N
    K[-1] = np.linalg.solve(R + BtS @ Bd, BtS @ Ad)
    Ad0, Bd0 = discretise(num, law.x_from, law.u_from, law.dt)
    try:
        K_rest = np.atleast_2d(np.asarray(control.dlqr(Ad0, Bd0, Q, R)[0], float))
    except (ValueError, np.linalg.LinAlgError, control.ControlArgument):
        K_rest = np.zeros((num.nu, num.nx))  # not stabilisable there: rest holds u_from alone
    return replace(law, K=K, K_rest=K_rest)


def replay_law(built: DesignedModel, law: TrajectoryLaw, step: Step, balance: int) -> float:
    """The controller ``step(x, t) -> (u, mode)`` run from rest at the start for the
    trajectory, its settle time and :data:`REPLAY_EXTRA`, the plant stepped as in
    :func:`replay`: the final cost-to-go over the handover level when it ends in the mode
    ``balance``, else infinite. The position of a free coordinate is not part of that cost:
    the balance law brings it back slowly, if at all, and only its speed is judged."""
    num, design = built.numeric, built.design
    assert design is not None  # a trajectory law needs a balance design (trajectory_law)
    S = np.asarray(design.balance.S, float)
    x = law.x_from.copy()
    steps = law.end_tick + law.settle_ticks + int(round(REPLAY_EXTRA / law.dt))
    n = replay_substeps(built, law.dt)
    mode = None
    for k in range(steps):
        u, mode = step(x, k * law.dt)
        x = held_step(num, x, u, law.dt, n)
        if not np.all(np.isfinite(x)):
            return math.inf
    dx = law.error(x, design.x_eq)
    if law.free.size:
        dx[law.free] = 0.0
    return float(dx @ S @ dx) / law.handover if mode == balance else math.inf
