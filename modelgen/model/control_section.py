"""The ``control`` section of a model file -> :class:`~modelgen.model.spec.Control`.

Read by :class:`ControlReader` over the model's :class:`~modelgen.model.load._Loader`, whose helpers
(located errors, expressions, numbers, mappings, declarations) it uses; the same rules hold:
every check raises :class:`~modelgen.errors.ModelError` at the offending key.
"""

from __future__ import annotations

import math
from typing import Any

import sympy as sp

from .bounds import MAX_HORIZON, MAX_KNOTS, MIN_KNOTS
from .spec import (
    Adapt,
    Balance,
    Control,
    Estimator,
    Gate,
    Robust,
    Swingup,
    Switch,
    TrajectoryRequest,
)
from .sym import LAW_NAMES, TIME, law_symbol, symbol, velocity_name

METHODS = ("lqr", "dlqr", "place", "acker", "pid")
#: control.estimator.latency, at most (ticks): the prediction runs this many RK4 steps
MAX_LATENCY_TICKS = 64
#: control.estimator's standard deviations, at most: their variances must print as float
MAX_STD = 1e6
#: control.estimator.adapt.max_ratio, at most: the tuned variance stays printable as float
#: (MAX_STD times it, squared, is 1e30)
MAX_ADAPT_RATIO = 1e9
#: control.estimator.encoder_counts, at most (per revolution): 32-bit position counters
MAX_ENCODER_COUNTS = 2**31
#: control.estimator.gate.probability, from and to: below, the gate would reject a good filter's
#: samples often; above, the chi-square quantile is no longer distinct from 1 in double
MIN_GATE_PROBABILITY, MAX_GATE_PROBABILITY = 0.9, 1.0 - 1e-12
#: control.estimator.gate.reset_after, at most (rejections in a row)
MAX_GATE_RESET_AFTER = 10000
#: control.estimator.gate.scale, at most: the threshold stays printable as float
MAX_GATE_SCALE = 1e6
#: control.sample_time, s: a microsecond to a minute
MIN_SAMPLE_TIME, MAX_SAMPLE_TIME = 1e-6, 60.0
PID_GAINS = ("kp", "ki", "kd")
#: control.balance.robust: the methods whose gain it may change (a static state feedback)
ROBUST_METHODS = ("lqr", "dlqr", "place", "acker")
#: control.balance.robust.parameters, at most this many (each point of the set is linearised)
MAX_ROBUST_PARAMETERS = 4
#: control.balance.robust.delay, at most (ticks): each tick is an extra state of every loop
MAX_ROBUST_DELAY_TICKS = 64
#: control.balance.robust: at most this many closed loops (parameter points x friction points x
#: delays), which bounds the design's time
MAX_ROBUST_LOOPS = 1024
SWINGUP_LAWS = {
    "collocated_pfl_pd": {"law", "coordinate", "target", "kp", "kd"},
    "expression": {"law", "expression", "gains", "kick"},
    "trajectory": {
        "law",
        "from",
        "to",
        "horizon",
        "knots",
        "bounds",
        "weights",
        "Q",
        "R",
        "handover",
        "deviation",
        "settle",
        "rest",
    },
}


class ControlReader:
    """Reads ``control``: sample time, limits, balance, swing-up, switch, estimator."""

    def __init__(self, loader) -> None:
        self.ld = loader

    def control(self, order, inputs, equilibria, coords) -> Control:
        raw = self.ld.mapping(
            "control",
            self.ld.d.get("control", {}),
            {"sample_time", "limits", "balance", "swingup", "switch", "estimator", "free"},
        )
        dt = None
        if "sample_time" in raw:
            dt = self.ld.number(raw["sample_time"], "control.sample_time")
            if not MIN_SAMPLE_TIME <= dt <= MAX_SAMPLE_TIME:
                raise self.ld.err(
                    "control.sample_time",
                    f"must be from {MIN_SAMPLE_TIME:g} to {MAX_SAMPLE_TIME:g} s",
                )
        limits = {}
        for u, v in self.ld.mapping("control.limits", raw.get("limits", {})).items():
            key = f"control.limits.{u}"
            if u not in inputs:
                raise self.ld.err(key, f"'{u}' is not an input")
            if isinstance(v, list):
                lo, hi = self.pair(v, key)
            else:
                hi = self.ld.number(v, key)
                lo = -hi
            if not lo < hi:
                raise self.ld.err(key, "the limits must satisfy lo < hi (a symmetric limit > 0)")
            limits[u] = (lo, hi)
        balance = (
            self.balance(raw["balance"], order, inputs, equilibria, dt)
            if "balance" in raw
            else None
        )
        gains: dict[str, float] = {}
        swingup = (
            self.swingup(raw["swingup"], coords, inputs, gains, order, equilibria)
            if "swingup" in raw
            else None
        )
        switch = self.switch(raw["switch"], gains) if "switch" in raw else None
        if swingup is not None and swingup.trajectory is not None:
            if balance is None:
                raise self.ld.err(
                    "control.swingup.law",
                    "law trajectory needs control.balance (its cost-to-go ends the trajectory)",
                )
            if switch is not None and switch.coast_when is not None:
                raise self.ld.err(
                    "control.switch.coast_when",
                    "law trajectory never coasts: off its plan it comes to rest and starts again",
                )
        estimator = (
            self.estimator(raw["estimator"], order, coords, dt, inputs)
            if "estimator" in raw
            else None
        )
        free = self.free(raw.get("free", []), coords)
        return Control(dt, limits, balance, swingup, switch, estimator, free)

    def free(self, raw: Any, coords) -> tuple[str, ...]:
        """``control.free``: a list of distinct coordinates."""
        if not isinstance(raw, list):
            raise self.ld.err("control.free", "must be a list of coordinates")
        out: list[str] = []
        for i, c in enumerate(raw):
            if not isinstance(c, str) or c not in coords:
                raise self.ld.err(f"control.free.{i}", f"{c!r} is not a coordinate")
            if c in out:
                raise self.ld.err(f"control.free.{i}", f"{c} is listed twice")
            out.append(c)
        return tuple(out)

    def matrix(self, v: Any, key: str, n: int) -> tuple[tuple[float, ...], ...]:
        if not isinstance(v, list):
            x = self.ld.number(v, key)
            if n != 1:
                raise self.ld.err(key, f"expected {n} diagonal entries or a {n}x{n} matrix")
            return ((x,),)
        if len(v) != n:
            raise self.ld.err(
                key, f"expected {n} diagonal entries or a {n}x{n} matrix, got {len(v)} entries"
            )
        if all(isinstance(r, list) for r in v):
            rows = [
                [
                    self.ld.number(x, f"{key}.{i}.{j}")
                    for j, x in enumerate(self.ld.seq(f"{key}.{i}", r, n))
                ]
                for i, r in enumerate(v)
            ]
        else:
            diag = [self.ld.number(x, f"{key}.{i}") for i, x in enumerate(v)]
            rows = [[diag[i] if i == j else 0.0 for j in range(n)] for i in range(n)]
        return tuple(tuple(r) for r in rows)

    def balance(self, raw, order, inputs, equilibria, dt) -> Balance:
        key = "control.balance"
        raw = self.ld.mapping(
            key, raw, {"equilibrium", "method", "Q", "R", "poles", "reference", "pid", "robust"}
        )
        eq = raw.get("equilibrium")
        if eq not in equilibria:
            raise self.ld.err(
                f"{key}.equilibrium",
                f"{eq!r} is not one of the equilibria ({', '.join(equilibria)})",
            )
        method = raw.get("method", "lqr")
        if method not in METHODS:
            raise self.ld.err(f"{key}.method", f"{method!r} is not one of {', '.join(METHODS)}")
        if method in ("dlqr", "pid") and dt is None:
            raise self.ld.err(f"{key}.method", f"{method} needs control.sample_time")
        if not inputs:
            raise self.ld.err(key, "a balance design needs at least one input")
        nx, nu = len(order), len(inputs)
        Q = R = poles = None
        if method in ("lqr", "dlqr") or "Q" in raw:
            for k in ("Q", "R"):
                if k not in raw:
                    raise self.ld.err(f"{key}.{k}", f"missing: {method} needs Q and R")
            Q = self.matrix(raw["Q"], f"{key}.Q", nx)
            R = self.matrix(raw["R"], f"{key}.R", nu)
        if method in ("place", "acker") or "poles" in raw:
            if "poles" not in raw:
                raise self.ld.err(f"{key}.poles", f"missing: {method} needs poles")
            ps = self.ld.seq(f"{key}.poles", raw["poles"], nx)
            poles = tuple(self.pole(p, f"{key}.poles.{i}") for i, p in enumerate(ps))
        ref = {}
        tnames = self.time_names()
        for s, v in self.ld.mapping(f"{key}.reference", raw.get("reference", {})).items():
            if s not in order and s not in inputs:  # an input: feedforward u_ref(t)
                raise self.ld.err(f"{key}.reference.{s}", f"'{s}' is not a state or an input")
            ref[s] = self.ld.expr(v, f"{key}.reference.{s}", tnames)
        pid = self.pid(raw, method, order, nu) if method == "pid" or "pid" in raw else {}
        robust = self.robust(raw["robust"], method, order, dt) if "robust" in raw else None
        return Balance(eq, method, Q, R, poles, ref, pid, robust)

    def robust(self, raw, method: str, order, dt: float | None) -> Robust:
        """``robust: {parameters: {NAME: span}, friction: {COORDINATE: most}, delay: s}``: the
        plants the balance gain must stabilise together (:class:`~modelgen.model.spec.Robust`)."""
        key = "control.balance.robust"
        raw = self.ld.mapping(key, raw, {"parameters", "friction", "delay"})
        if method not in ROBUST_METHODS:
            raise self.ld.err(key, f"needs a state feedback ({', '.join(ROBUST_METHODS)})")
        if dt is None:
            raise self.ld.err(key, "needs control.sample_time (the plants are discretised)")
        if not raw:
            raise self.ld.err(key, "must give at least one of parameters, friction, delay")
        params = {s.name for s in self.ld.values}
        spans = {}
        for n, v in self.ld.mapping(f"{key}.parameters", raw.get("parameters", {})).items():
            k = f"{key}.parameters.{n}"
            if n not in params:
                raise self.ld.err(k, f"{n!r} is not a parameter")
            spans[n] = self.ld.number(v, k)
            if not 0 < spans[n] < 1:
                raise self.ld.err(k, f"the relative span must be above 0 and below 1, got {v}")
        if len(spans) > MAX_ROBUST_PARAMETERS:
            raise self.ld.err(f"{key}.parameters", f"at most {MAX_ROBUST_PARAMETERS} parameters")
        friction = {}
        for q, v in self.ld.mapping(f"{key}.friction", raw.get("friction", {})).items():
            k = f"{key}.friction.{q}"
            if q not in order or velocity_name(q) not in order:
                raise self.ld.err(k, f"{q!r} is not a coordinate")
            friction[q] = self.ld.number(v, k)
            if not friction[q] > 0:
                raise self.ld.err(k, f"the most extra friction must be positive, got {v}")
        delay = self.whole_sample_times(raw.get("delay", 0), f"{key}.delay", dt)
        out = Robust(spans, friction, delay)
        loops = out.loops(dt)
        if loops > MAX_ROBUST_LOOPS:
            raise self.ld.err(
                key,
                f"{loops} closed loops (parameter points x friction points x delays), "
                f"at most {MAX_ROBUST_LOOPS}",
            )
        return out

    def whole_sample_times(self, raw, key: str, dt: float) -> float:
        """A measurement delay: 0 or a whole number of sample times, at most
        MAX_ROBUST_DELAY_TICKS."""
        delay = self.ld.number(raw, key)
        ticks = delay / dt
        if not (delay >= 0 and abs(ticks - round(ticks)) <= 1e-6 * max(1.0, ticks)):
            raise self.ld.err(key, f"must be 0 or a whole number of sample times ({dt:g} s)")
        if round(ticks) > MAX_ROBUST_DELAY_TICKS:
            raise self.ld.err(key, f"at most {MAX_ROBUST_DELAY_TICKS} sample times")
        return delay

    def pid(self, raw, method, order, nu) -> dict[str, tuple[float, float, float]]:
        """``pid: {coordinate: {kp, ki, kd}}``: one PID per coordinate, summed."""
        key = "control.balance.pid"
        if method != "pid":
            raise self.ld.err(key, f"pid gains need method: pid (the method is {method})")
        if "pid" not in raw:
            raise self.ld.err(key, "missing: method pid needs pid: {COORDINATE: {kp, ki, kd}}")
        if nu != 1:
            raise self.ld.err(key, f"the summed PIDs drive one input, the model has {nu}")
        out = {}
        for q, gains in self.ld.mapping(key, raw["pid"]).items():
            k = f"{key}.{q}"
            if q not in order or velocity_name(q) not in order:
                raise self.ld.err(k, f"{q!r} is not a coordinate")
            gains = self.ld.mapping(k, gains, PID_GAINS)
            for g in PID_GAINS:
                if g not in gains:
                    raise self.ld.err(f"{k}.{g}", f"missing: a PID needs {', '.join(PID_GAINS)}")
            out[q] = tuple(self.ld.number(gains[g], f"{k}.{g}") for g in PID_GAINS)
        if not out:
            raise self.ld.err(key, "must name at least one coordinate")
        return out

    def pair(self, v: Any, key: str) -> tuple[float, float]:
        """Two numbers written as a list: ``[lo, hi]`` limits, ``[re, im]`` poles."""
        a, b = (self.ld.number(x, f"{key}.{i}") for i, x in enumerate(self.ld.seq(key, v, 2)))
        return a, b

    def pole(self, p: Any, key: str) -> complex:
        if isinstance(p, list):
            re_, im = self.pair(p, key)
            return complex(re_, im)
        return complex(self.ld.number(p, key), 0.0)

    def swingup(self, raw, coords, inputs, gains, order=(), equilibria=()) -> Swingup:
        key = "control.swingup"
        raw = self.ld.mapping(key, raw)
        law = raw.get("law")
        if law not in SWINGUP_LAWS:
            raise self.ld.err(f"{key}.law", f"{law!r} is not one of {', '.join(SWINGUP_LAWS)}")
        self.ld.mapping(key, raw, SWINGUP_LAWS[law])
        if law == "trajectory":
            return Swingup(law, trajectory=self.trajectory(raw, coords, inputs, order, equilibria))
        if law == "collocated_pfl_pd":
            for k in ("coordinate", "target", "kp", "kd"):
                if k not in raw:
                    raise self.ld.err(f"{key}.{k}", f"missing: {law} needs {k}")
            q = raw["coordinate"]
            if q not in coords:
                raise self.ld.err(f"{key}.coordinate", f"{q!r} is not a coordinate")
            if len(inputs) != 1:
                raise self.ld.err(key, f"{law} needs exactly one input")
            return Swingup(
                law,
                coordinate=q,
                target=self.ld.expr(raw["target"], f"{key}.target"),
                kp=self.ld.number(raw["kp"], f"{key}.kp"),
                kd=self.ld.number(raw["kd"], f"{key}.kd"),
            )
        for g, v in self.ld.mapping(f"{key}.gains", raw.get("gains", {})).items():
            gains[self.ld.declare(g, f"{key}.gains.{g}")] = self.ld.number(v, f"{key}.gains.{g}")
        exprs = self.ld.mapping(f"{key}.expression", raw.get("expression"))
        out = {}
        names = self.law_names()
        for u, v in exprs.items():
            if u not in inputs:
                raise self.ld.err(f"{key}.expression.{u}", f"'{u}' is not an input")
            out[u] = self.ld.expr(v, f"{key}.expression.{u}", names)
        options = {"kick": self.ld.number(raw["kick"], f"{key}.kick")} if "kick" in raw else {}
        return Swingup(law, expression=out, gains=gains, options=options)

    def trajectory(self, raw, coords, inputs, order, equilibria) -> TrajectoryRequest:
        """``law: trajectory``'s options (:class:`~modelgen.model.spec.TrajectoryRequest`)."""
        key = "control.swingup"
        out = TrajectoryRequest()
        ends = {}
        for k in ("from", "to"):
            if k in raw:
                name = raw[k]
                if not isinstance(name, str) or name not in equilibria:
                    raise self.ld.err(
                        f"{key}.{k}",
                        f"{name!r} is not one of the equilibria ({', '.join(equilibria)})",
                    )
                ends[k] = name
        start = ends.get("from", out.start)
        if start not in equilibria:
            raise self.ld.err(f"{key}.from", f"no equilibrium {start!r} to start from: name one")
        if ends.get("to") == start:
            raise self.ld.err(f"{key}.to", "must differ from the start equilibrium")

        def within(k: str, lo: float, hi: float, what: str) -> float:
            v = self.ld.number(raw[k], f"{key}.{k}")
            if not lo < v <= hi:
                raise self.ld.err(f"{key}.{k}", what)
            return v

        horizon = out.horizon
        if "horizon" in raw:
            horizon = within(
                "horizon", 0.0, MAX_HORIZON, f"must be above 0 and at most {MAX_HORIZON:g} s"
            )
        knots = out.knots
        if "knots" in raw:
            n = raw["knots"]
            if isinstance(n, bool) or not isinstance(n, int) or not MIN_KNOTS <= n <= MAX_KNOTS:
                raise self.ld.err(
                    f"{key}.knots", f"expected an integer from {MIN_KNOTS} to {MAX_KNOTS}"
                )
            knots = n
        settle = out.settle
        if "settle" in raw:
            settle = self.ld.number(raw["settle"], f"{key}.settle")
            if not 0.0 <= settle <= MAX_HORIZON:
                raise self.ld.err(f"{key}.settle", f"must be from 0 to {MAX_HORIZON:g} s")
        handover = None
        if "handover" in raw:
            handover = within("handover", 0.0, math.inf, "must be a positive cost-to-go")
        weights = self.ld.mapping(f"{key}.weights", raw.get("weights", {}), {"input", "time"})
        w = {}
        for k, default in (("input", out.input_weight), ("time", out.time_weight)):
            w[k] = default
            if k in weights:
                w[k] = self.ld.number(weights[k], f"{key}.weights.{k}")
                if not 0.0 <= w[k] <= 1e6:
                    raise self.ld.err(f"{key}.weights.{k}", "must be from 0 to 1e6")
        if w["input"] == 0.0 and w["time"] == 0.0:
            raise self.ld.err(f"{key}.weights", "the input and time weights cannot both be 0")
        bounds = {}
        for s, v in self.ld.mapping(f"{key}.bounds", raw.get("bounds", {})).items():
            k = f"{key}.bounds.{s}"
            if s not in order:
                raise self.ld.err(k, f"'{s}' is not a state")
            lo, hi = self.pair(v, k)
            if not lo < hi:
                raise self.ld.err(k, "the bounds must satisfy lo < hi")
            bounds[s] = (lo, hi)

        def positive_per(k: str, names) -> dict[str, float]:
            res = {}
            for s, v in self.ld.mapping(f"{key}.{k}", raw.get(k, {})).items():
                if s not in names:
                    what = "a coordinate" if k == "deviation" else "a state"
                    raise self.ld.err(f"{key}.{k}.{s}", f"'{s}' is not {what}")
                res[s] = self.ld.number(v, f"{key}.{k}.{s}")
                if not res[s] > 0:
                    raise self.ld.err(f"{key}.{k}.{s}", "must be positive")
            return res

        Q = self.matrix(raw["Q"], f"{key}.Q", len(order)) if "Q" in raw else None
        R = self.matrix(raw["R"], f"{key}.R", len(inputs)) if "R" in raw else None
        return TrajectoryRequest(
            start=start,
            end=ends.get("to"),
            horizon=horizon,
            knots=knots,
            bounds=bounds,
            input_weight=w["input"],
            time_weight=w["time"],
            Q=Q,
            R=R,
            handover=handover,
            deviation=positive_per("deviation", coords),
            settle=settle,
            rest=positive_per("rest", order),
        )

    def time_names(self) -> dict[str, sp.Basic]:
        """The declared names plus time ``t``: for the control laws only (the mechanics,
        forces and outputs are time-invariant)."""
        return {**self.ld.names, TIME: symbol(TIME)}

    def law_names(self) -> dict[str, sp.Basic]:
        names = {n: law_symbol(n) for n in LAW_NAMES}
        names.update(self.time_names())  # declared names win
        return names

    def switch(self, raw, gains) -> Switch:
        key = "control.switch"
        raw = self.ld.mapping(key, raw, {"balance_when", "coast_when"})
        names = self.law_names()
        conds = {
            k: self.ld.expr(raw[k], f"{key}.{k}", names, condition=True)
            for k in ("balance_when", "coast_when")
            if k in raw
        }
        return Switch(**conds)

    def estimator(self, raw, order, coords, dt, inputs=()) -> Estimator:
        """``control.estimator``: noise levels of the generated Kalman filter (an extension of
        docs/model-format.md; defaults in :mod:`modelgen.control.estimator`)."""
        key = "control.estimator"
        raw = self.ld.mapping(
            key,
            raw if raw is not None else {},
            {
                "process_noise",
                "measurement_noise",
                "initial_std",
                "substeps",
                "input_noise",
                "latency",
                "adapt",
                "encoder_counts",
                "pulley_radius",
                "gate",
            },
        )
        if dt is None:
            raise self.ld.err(key, "an estimator needs control.sample_time")

        def positive(v: Any, k: str) -> float:
            x = self.ld.number(v, k)
            if not 0 < x <= MAX_STD:
                raise self.ld.err(
                    k, f"must be a positive standard deviation of at most {MAX_STD:g}"
                )
            return x

        def per_state(k: str) -> dict[str, float]:
            sub = f"{key}.{k}"
            v = raw.get(k, {})
            if isinstance(v, list):
                self.ld.seq(sub, v, len(order))
                return {
                    s: positive(x, f"{sub}.{i}")
                    for i, (s, x) in enumerate(zip(order, v, strict=True))
                }
            out = {}
            for s, x in self.ld.mapping(sub, v).items():
                if s not in order:
                    raise self.ld.err(f"{sub}.{s}", f"'{s}' is not a state")
                out[s] = positive(x, f"{sub}.{s}")
            return out

        ny = len(self.ld.d["outputs"]) if "outputs" in self.ld.d else len(coords)
        meas: dict[int, float] = {}
        if "measurement_noise" in raw:
            sub = f"{key}.measurement_noise"
            v = raw["measurement_noise"]
            if isinstance(v, list):
                self.ld.seq(sub, v, ny)
                meas = {i: positive(x, f"{sub}.{i}") for i, x in enumerate(v)}
            else:
                meas = {i: positive(v, sub) for i in range(ny)}
        substeps = None
        if "substeps" in raw:
            n = raw["substeps"]
            if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= 100:
                raise self.ld.err(f"{key}.substeps", "expected an integer from 1 to 100")
            substeps = n
        unoise = {}
        for u, x in self.ld.mapping(f"{key}.input_noise", raw.get("input_noise", {})).items():
            if u not in inputs:
                raise self.ld.err(f"{key}.input_noise.{u}", f"'{u}' is not an input")
            unoise[u] = positive(x, f"{key}.input_noise.{u}")
        latency = 0.0
        if "latency" in raw:
            k = f"{key}.latency"
            latency = self.ld.number(raw["latency"], k)
            ticks = latency / dt
            if not (latency >= 0 and abs(ticks - round(ticks)) <= 1e-6 * max(1.0, ticks)):
                raise self.ld.err(k, f"must be 0 or a whole number of sample times ({dt:g} s)")
            if round(ticks) > MAX_LATENCY_TICKS:
                raise self.ld.err(k, f"at most {MAX_LATENCY_TICKS} sample times")
        adapt = self.adapt(raw["adapt"], dt) if "adapt" in raw else None
        counts = None
        if "encoder_counts" in raw:
            n = raw["encoder_counts"]
            if isinstance(n, bool) or not isinstance(n, int) or not 4 <= n <= MAX_ENCODER_COUNTS:
                raise self.ld.err(
                    f"{key}.encoder_counts", f"expected an integer from 4 to {MAX_ENCODER_COUNTS}"
                )
            counts = n
        radius = None
        if "pulley_radius" in raw:
            radius = self.ld.number(raw["pulley_radius"], f"{key}.pulley_radius")
            if not 1e-4 <= radius <= 10.0:
                raise self.ld.err(f"{key}.pulley_radius", "must be from 1e-4 to 10 m")
        return Estimator(
            per_state("process_noise"),
            meas,
            per_state("initial_std"),
            substeps,
            unoise,
            latency,
            adapt,
            counts,
            radius,
            self.gate(raw["gate"]) if "gate" in raw else Gate(),
        )

    def gate(self, raw) -> Gate | None:
        """``control.estimator.gate``: ``true`` (the defaults of
        :class:`~modelgen.model.spec.Gate`), ``false`` (no gate), a probability, or a mapping
        of ``probability`` (MIN_GATE_PROBABILITY to MAX_GATE_PROBABILITY), ``scale`` (1 to
        MAX_GATE_SCALE) and ``reset_after`` (an integer from 1 to MAX_GATE_RESET_AFTER)."""
        key = "control.estimator.gate"
        if isinstance(raw, bool):
            return Gate() if raw else None
        if not isinstance(raw, dict):
            raw = {"probability": self.ld.number(raw, key)}
            sub = lambda k: key  # noqa: E731
        else:
            raw = self.ld.mapping(key, raw, {"probability", "scale", "reset_after"})
            sub = lambda k: f"{key}.{k}"  # noqa: E731
        out = Gate()
        prob, scale, after = out.probability, out.scale, out.reset_after
        if "probability" in raw:
            prob = self.ld.number(raw["probability"], sub("probability"))
            if not MIN_GATE_PROBABILITY <= prob <= MAX_GATE_PROBABILITY:
                raise self.ld.err(
                    sub("probability"),
                    f"must be a probability from {MIN_GATE_PROBABILITY:g} to "
                    f"{MAX_GATE_PROBABILITY!r}",
                )
        if "scale" in raw:
            scale = self.ld.number(raw["scale"], sub("scale"))
            if not 1.0 <= scale <= MAX_GATE_SCALE:
                raise self.ld.err(sub("scale"), f"must be from 1 to {MAX_GATE_SCALE:g}")
        if "reset_after" in raw:
            n = raw["reset_after"]
            if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= MAX_GATE_RESET_AFTER:
                raise self.ld.err(
                    sub("reset_after"), f"expected an integer from 1 to {MAX_GATE_RESET_AFTER}"
                )
            after = n
        return Gate(float(prob), float(scale), after)

    def adapt(self, raw, dt: float) -> Adapt | None:
        """``control.estimator.adapt``: ``true`` (the defaults of
        :class:`~modelgen.model.spec.Adapt`), ``false`` (none) or a mapping of ``window`` (s,
        one sample time to an hour), ``rate`` (1/s, positive, at most one unit of log-variance
        per sample time) and ``max_ratio`` (1 to MAX_ADAPT_RATIO)."""
        key = "control.estimator.adapt"
        if isinstance(raw, bool):
            return Adapt() if raw else None
        if not isinstance(raw, dict):
            raise self.ld.err(key, "expected true, false or a mapping of window, rate, max_ratio")
        raw = self.ld.mapping(key, raw, {"window", "rate", "max_ratio"})
        out = Adapt()
        window, rate, ratio = out.window, out.rate, out.max_ratio
        if "window" in raw:
            window = self.ld.number(raw["window"], f"{key}.window")
            if not dt <= window <= 3600.0:
                raise self.ld.err(
                    f"{key}.window", f"must be from the sample time ({dt:g} s) to 3600 s"
                )
        if "rate" in raw:
            rate = self.ld.number(raw["rate"], f"{key}.rate")
            if not 0 < rate <= 1.0 / dt:
                raise self.ld.err(
                    f"{key}.rate", f"must be positive and at most 1/sample_time ({1.0 / dt:g} 1/s)"
                )
        if "max_ratio" in raw:
            ratio = self.ld.number(raw["max_ratio"], f"{key}.max_ratio")
            if not 1.0 <= ratio <= MAX_ADAPT_RATIO:
                raise self.ld.err(f"{key}.max_ratio", f"must be from 1 to {MAX_ADAPT_RATIO:g}")
        return Adapt(float(window), float(rate), float(ratio))
