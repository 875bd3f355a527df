"""A whole closed-loop simulation in one C call: the generated controller on a parametric plant.

The generated C of the model (``render.generate``; the controller used only through its public
header API) is compiled together with

* ``<name>_plant_param.c``: the model's equations printed with the parameters as inputs
  (``prm[]``) plus extra viscous joint friction ``fr[]``, so that a perturbed plant needs no
  recompilation;
* ``<name>_closed_loop.c``: the runner. Every controller tick it measures the state (optional
  transport delay in plant substeps, optional Gaussian noise per state), calls
  ``<name>_controller_step``, adds optional Gaussian input noise, passes the command through an
  optional first-order actuator lag and the actuator limits, holds it for ``substeps`` RK4 steps,
  logs t/x/measured x/u/applied u/mode into the caller's arrays and stops, flagged, at a
  non-finite state. For the RealAIGym protocol (:mod:`modelgen.sim.realaigym`) it also has
  their torque response (``u_last + k (u - u_last)`` per tick) and additive torque pulses.
  The noise comes from a xorshift64* generator seeded per run. Optionally
  (``Disturbances.estimator``) the generated ``<name>_estimator_step`` sits between the
  measurement and the controller, as in the firmware: it gets the outputs ``y`` of the
  measured state (never its velocities) and the controller gets its estimate.

Built with cffi once per model and generated text (cached by hash, :func:`build.compile_files`;
the declarations are those of the generated headers).
This is a simulation harness, not firmware: it is never written to ``generated/``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
import sympy as sp

from ..codegen.build import check_modes, compile_files
from ..codegen.lower import Common, common_view
from ..codegen.printing import CBlock, print_block
from ..codegen.render import environment, generate
from ..pipeline import Built


@dataclass(frozen=True)
class PlantView:
    """What the closed-loop templates need: parameter order and the printed plant."""

    c: Common
    params: tuple[str, ...]  # order of prm[]
    q_index: tuple[int, ...]
    qd_index: tuple[int, ...]
    z_index: tuple[int, ...]
    forward: CBlock  # M[], rhs[] = B u - h - fr .* qd, zdot[]
    has_estimator: bool = False  # the model's generated C has <name>_estimator.c
    latency: int = 0  # ticks the estimate is predicted ahead (as the firmware app)


@dataclass(frozen=True)
class Disturbances:
    """How the simulated loop differs from the ideal one (all zero: the nominal loop).

    Attributes
    ----------
    params : mapping of str to float
        Plant parameter values by name that differ from the model file's (the controller keeps
        the nominal design).
    friction : sequence of float, optional
        Extra viscous friction per coordinate (N m s/rad or N s/m), subtracted as
        ``friction[i] * q_dot_i`` from the generalised force of coordinate ``i``.
    meas_std : sequence of float, optional
        Standard deviation of the Gaussian measurement noise per state.
    u_std : sequence of float, optional
        Standard deviation of the Gaussian noise added to the controller's output per input.
    lag : float
        Time constant of the first-order actuator lag, s (0: none).
    delay : float
        Transport delay of the measurement, s, rounded to whole plant substeps.
    seed : int
        Seed of the noise generator.
    actuator_limits : bool
        Clip the applied input to the model's limits (the actuator cannot exceed them either).
    estimator : bool
        Run the model's generated estimator in the loop, as the firmware does: each tick the
        outputs ``y`` of the measured (delayed, noisy) state -- the velocities of ``meas_std``
        never reach it -- go to ``<name>_estimator_step`` (with the controller's command of the
        last tick), whose estimate is what the controller gets. False: the controller gets the
        measured state itself.
    counts_per_unit : sequence of float, optional
        Encoder resolution per coordinate, counts per rad (m). With ``estimator``, the measured
        coordinates are read as the firmware's encoders read them (``floor(q * cpu)``, at the
        centre of the count) before the outputs are formed; None: not quantised.
    u_response : float
        Torque response ``k`` of the RealAIGym benchmark (> 0; 1: none): once per controller
        tick the command becomes ``u_last + k (u - u_last)``, ``u_last`` the input applied
        (within the limits) over the previous tick, before the input noise.
    pulse : sequence of float, optional
        Torque pulses added to the applied input after the limits (a push, not the motor),
        ``ticks * substeps * nu`` values: per plant substep, per input (flattened row-major);
        None: none. See :func:`pulse_samples`.
    signed_friction : bool
        Allow negative ``friction`` values (the RealAIGym sweep of the viscous friction
        ``b`` goes from -0.1 to 0.1, energy put in); False: ``friction`` must be >= 0.
    """

    params: Mapping[str, float] = field(default_factory=dict)
    friction: Sequence[float] | None = None
    meas_std: Sequence[float] | None = None
    u_std: Sequence[float] | None = None
    lag: float = 0.0
    delay: float = 0.0
    seed: int = 0
    actuator_limits: bool = True
    estimator: bool = False
    counts_per_unit: Sequence[float] | None = None
    u_response: float = 1.0
    pulse: Sequence[float] | None = None
    signed_friction: bool = False


@dataclass(frozen=True)
class LoopRun:
    """One run of the C runner: per tick ``t``, true state ``x``, measured state ``xm``,
    controller output ``u``, applied input at the end of the period ``ua`` and ``mode``."""

    t: np.ndarray
    x: np.ndarray
    xm: np.ndarray
    u: np.ndarray
    ua: np.ndarray
    mode: np.ndarray
    diverged: bool
    t_diverged: float | None
    xhat: np.ndarray | None = None  # the estimate per tick (estimator runs only)


def plant_symbols(built: Built) -> tuple[list[sp.Symbol], list[sp.Symbol]]:
    """The parameter symbols (model file order) and one friction symbol per coordinate."""
    dm = built.derived
    params = list(dm.params)
    taken = {s.name for s in params} | {s.name for s in dm.states} | {s.name for s in dm.u}
    fr = []
    for q in dm.q:
        name = f"_friction_{q.name}"
        while name in taken:
            name = "_" + name
        fr.append(sp.Symbol(name, real=True))
    return params, fr


def lower_plant(built: Built, scalar: str = "double") -> PlantView:
    """The view-model of ``<name>_plant_param.c`` and ``<name>_closed_loop.[ch]``."""
    c = common_view(built, scalar)
    dm = built.derived
    params, fr = plant_symbols(built)
    names = {s: f"x[{dm.state_index(s)}]" for s in dm.states}
    names.update({s: f"u[{i}]" for i, s in enumerate(dm.u)})
    names.update({s: f"prm[{i}]" for i, s in enumerate(params)})
    names.update({s: f"fr[{i}]" for i, s in enumerate(fr)})
    rhs = (dm.B * sp.Matrix(dm.u) if dm.u else sp.zeros(dm.nq, 1)) - dm.h
    rhs = sp.Matrix([r - f * v for r, f, v in zip(rhs, fr, dm.qd, strict=True)])
    outputs = (
        [(f"M[{k}]", e) for k, e in enumerate(sp.Matrix(dm.M))]
        + [(f"rhs[{k}]", e) for k, e in enumerate(rhs)]
        + [(f"zdot[{k}]", e) for k, e in enumerate(sp.Matrix(dm.zdot))]
    )
    forward = print_block(outputs, names, scalar=scalar, prefix=c.p)
    return PlantView(
        c=c,
        params=tuple(s.name for s in params),
        q_index=tuple(dm.state_index(s) for s in dm.q),
        qd_index=tuple(dm.state_index(s) for s in dm.qd),
        z_index=tuple(dm.state_index(s) for s in dm.z),
        forward=forward,
    )


def generate_closed_loop(built: Built, scalar: str = "double") -> dict[str, str]:
    """The model's generated C plus the parametric plant and the runner: file name -> text."""
    from ..codegen.render import tidy

    if built.design is None:
        raise built.spec.source.error("control.balance", "the closed loop needs a controller")
    import dataclasses

    env = environment()
    p = built.spec.name
    # the controller as the literal build (the runner calls it without run-time parameters;
    # the runtime build equals it step for step, tests/test_params.py)
    files = dict(generate(built, scalar=scalar, parameters="literal"))
    est = built.estimator if f"{p}_estimator.c" in files else None
    v = dataclasses.replace(
        lower_plant(built, scalar), has_estimator=est is not None, latency=est.latency if est else 0
    )
    files[f"{p}_closed_loop.h"] = tidy(env.get_template("closed_loop.h.j2").render(v=v))
    files[f"{p}_plant_param.c"] = tidy(env.get_template("plant_param.c.j2").render(v=v))
    files[f"{p}_closed_loop.c"] = tidy(env.get_template("closed_loop.c.j2").render(v=v))
    return files


class ClosedLoop:
    """The compiled runner of one built model: :meth:`run` one simulation per call.

    Parameters
    ----------
    built : Built
        The model (its design gives the controller; its parameters the nominal plant).
    scalar : {"double", "float"}
        C floating type of the generated code.
    substeps : int
        Plant RK4 steps per controller period.
    """

    def __init__(self, built: Built, scalar: str = "double", substeps: int = 10) -> None:
        files = generate_closed_loop(built, scalar)
        p = built.spec.name
        mod = compile_files(p, files, scalar, header=f"{p}_closed_loop.h")
        check_modes(mod.lib, p)
        self.lib, self.ffi, self.name = mod.lib, mod.ffi, p
        self.built = built
        self.dtype = np.float64 if scalar == "double" else np.float32
        dm = built.derived
        self.nx, self.nq, self.nu = dm.nx, dm.nq, dm.nu
        self.param_names = tuple(s.name for s in plant_symbols(built)[0])
        self.nominal = np.array([dm.params[s] for s in plant_symbols(built)[0]], dtype=float)
        self.dt = float(built.spec.control.sample_time or 0.01)
        if substeps < 1:
            raise ValueError("substeps must be at least 1")
        self.substeps = int(substeps)
        self.has_estimator = f"{p}_estimator.c" in files
        lim = built.spec.control.limits
        self.u_lo = np.array([lim.get(n, (-math.inf, math.inf))[0] for n in built.spec.inputs])
        self.u_hi = np.array([lim.get(n, (-math.inf, math.inf))[1] for n in built.spec.inputs])

    @property
    def h(self) -> float:
        """The plant step, s."""
        return self.dt / self.substeps

    def parameters(self, overrides: Mapping[str, float] | None = None) -> np.ndarray:
        """The plant parameter vector ``prm[]`` with ``overrides`` by name."""
        prm = self.nominal.copy()
        for k, val in (overrides or {}).items():
            if k not in self.param_names:
                raise KeyError(f"unknown parameter {k!r}; one of {', '.join(self.param_names)}")
            prm[self.param_names.index(k)] = float(val)
        return prm

    def _vec(self, values: npt.ArrayLike, n: int, what: str, signed: bool = False) -> np.ndarray:
        a: np.ndarray = np.ascontiguousarray(
            np.asarray(values, dtype=float).reshape(-1), dtype=self.dtype
        )
        if a.shape != (n,):
            raise ValueError(f"{what}: expected {n} values, got {a.size}")
        if not np.all(np.isfinite(a)) or (not signed and np.any(a < 0)):
            raise ValueError(f"{what}: must be finite" + ("" if signed else " and non-negative"))
        return a

    def run(
        self,
        x0: npt.ArrayLike,
        duration: float,
        disturbances: Disturbances | None = None,
        *,
        open_loop: bool = False,
    ) -> LoopRun:
        """Simulate ``duration`` seconds from ``x0``: ``round(duration/dt) + 1`` ticks, or fewer
        when the plant diverges (then ``diverged`` is set and ``t_diverged`` the time)."""
        d = disturbances or Disturbances()
        ffi, dt = self.ffi, self.dtype
        ticks = int(round(duration / self.dt)) + 1
        delay = int(round(d.delay / self.h))
        if d.delay < 0 or d.lag < 0 or not (math.isfinite(d.delay) and math.isfinite(d.lag)):
            raise ValueError("delay and lag must be finite and non-negative")
        keep = {
            "params": np.ascontiguousarray(self.parameters(d.params), dtype=dt),
            "history": np.zeros((delay + 1) * self.nx, dtype=dt),
            "u_lo": np.ascontiguousarray(
                self.u_lo if d.actuator_limits else np.full(self.nu, -np.inf), dtype=dt
            ),
            "u_hi": np.ascontiguousarray(
                self.u_hi if d.actuator_limits else np.full(self.nu, np.inf), dtype=dt
            ),
        }
        if d.friction is not None:
            keep["friction"] = self._vec(d.friction, self.nq, "friction", d.signed_friction)
        if d.meas_std is not None:
            keep["meas_std"] = self._vec(d.meas_std, self.nx, "meas_std")
        if d.u_std is not None:
            keep["u_std"] = self._vec(d.u_std, self.nu, "u_std")
        if d.counts_per_unit is not None:
            cpu = self._vec(d.counts_per_unit, self.nq, "counts_per_unit")
            if not np.all(cpu > 0):
                raise ValueError("counts_per_unit must be positive")
            keep["counts_per_unit"] = cpu
        if not (d.u_response > 0 and math.isfinite(d.u_response)):
            raise ValueError("u_response must be finite and positive")
        if d.pulse is not None:
            keep["pulse"] = self._vec(d.pulse, ticks * self.substeps * self.nu, "pulse", True)
        T = np.zeros(ticks, dtype=dt)
        X = np.zeros((ticks, self.nx), dtype=dt)
        XM = np.zeros((ticks, self.nx), dtype=dt)
        U = np.zeros((ticks, self.nu), dtype=dt)
        UA = np.zeros((ticks, self.nu), dtype=dt)
        MODE = np.zeros(ticks, dtype=np.intc)
        if d.estimator and not self.has_estimator:
            raise ValueError(f"{self.name} has no generated estimator (no control.sample_time)")
        XH = np.zeros((ticks, self.nx), dtype=dt) if d.estimator else None
        x0a = np.ascontiguousarray(np.asarray(x0, dtype=float).reshape(-1), dtype=dt)
        if x0a.shape != (self.nx,):
            raise ValueError(f"x0: expected {self.nx} values")
        real = f"{self.name}_real[]"
        buf = {k: ffi.from_buffer(real, v) for k, v in keep.items()}
        cfg = ffi.new(f"{self.name}_cl_config *")
        cfg.ticks, cfg.substeps, cfg.dt = ticks, self.substeps, self.dt
        cfg.open_loop = int(bool(open_loop))
        cfg.params, cfg.history = buf["params"], buf["history"]
        cfg.friction = buf.get("friction", ffi.NULL)
        cfg.meas_std = buf.get("meas_std", ffi.NULL)
        cfg.u_std = buf.get("u_std", ffi.NULL)
        cfg.u_lo, cfg.u_hi = buf["u_lo"], buf["u_hi"]
        cfg.lag_tau, cfg.delay = float(d.lag), delay
        cfg.seed = int(d.seed) % (1 << 64)
        cfg.estimate = int(bool(d.estimator))
        cfg.xhat = ffi.from_buffer(real, XH) if XH is not None else ffi.NULL
        cfg.counts_per_unit = buf.get("counts_per_unit", ffi.NULL)
        cfg.u_response = float(d.u_response)
        cfg.pulse = buf.get("pulse", ffi.NULL)
        res = ffi.new(f"{self.name}_cl_result *")
        n = getattr(self.lib, f"{self.name}_closed_loop")(
            cfg,
            ffi.from_buffer(real, x0a),
            ffi.from_buffer(real, T),
            ffi.from_buffer(real, X),
            ffi.from_buffer(real, XM),
            ffi.from_buffer(real, U),
            ffi.from_buffer(real, UA),
            ffi.from_buffer("int[]", MODE),
            res,
        )
        if n < 0:
            raise ValueError("invalid closed-loop configuration")
        f = lambda a: a[:n].astype(float)  # noqa: E731
        return LoopRun(
            f(T),
            f(X),
            f(XM),
            f(U),
            f(UA),
            MODE[:n].astype(int),
            bool(res.diverged),
            float(res.t_diverged) if res.diverged else None,
            None if XH is None else f(XH),
        )

    def plant_dynamics(
        self,
        x: npt.ArrayLike,
        u: npt.ArrayLike,
        params: Mapping[str, float] | None = None,
        friction: npt.ArrayLike | None = None,
    ) -> np.ndarray:
        """x_dot of the parametric plant (for checks against the reference)."""
        ffi, dt = self.ffi, self.dtype
        real = f"{self.name}_real[]"
        arrs = [
            np.ascontiguousarray(self.parameters(params), dtype=dt),
            np.ascontiguousarray(np.zeros(self.nq) if friction is None else friction, dtype=dt),
            np.ascontiguousarray(x, dtype=dt),
            np.ascontiguousarray(u, dtype=dt),
            np.zeros(self.nx, dtype=dt),
        ]
        getattr(self.lib, f"{self.name}_plant_dynamics")(*(ffi.from_buffer(real, a) for a in arrs))
        return arrs[-1].astype(float)


def pulse_samples(
    loop: ClosedLoop, duration: float, pulses: Mapping[int, Sequence[float]]
) -> tuple[float, ...]:
    """The ``pulse`` of :class:`Disturbances` for a run of ``duration`` s on ``loop``: per
    input ``j`` in ``pulses``, the torque at the start of each plant substep (``n h``,
    ``n = 0, 1, ...``), given as a sequence of one value per substep; other inputs 0."""
    ticks = int(round(duration / loop.dt)) + 1
    n = ticks * loop.substeps
    out = np.zeros((n, loop.nu))
    for j, vals in pulses.items():
        v = np.asarray(vals, dtype=float)[:n]
        out[: len(v), j] = v
    return tuple(map(float, out.reshape(-1)))


_CACHE: dict[tuple[int, str, int], tuple[Built, ClosedLoop]] = {}


def closed_loop(built: Built, scalar: str = "double", substeps: int = 10) -> ClosedLoop:
    """The :class:`ClosedLoop` of ``built``, built once per process and arguments."""
    key = (id(built), scalar, int(substeps))
    hit = _CACHE.get(key)
    if hit is None or hit[0] is not built:
        hit = _CACHE[key] = (built, ClosedLoop(built, scalar, substeps))
    return hit[1]
