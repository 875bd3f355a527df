"""The ``control`` section of a model file -> :class:`~modelgen.model.spec.Control`.

Read by :class:`ControlReader` over the model's :class:`~modelgen.model.load._Loader`, whose helpers
(located errors, expressions, numbers, mappings, declarations) it uses; the same rules hold:
every check raises :class:`~modelgen.errors.ModelError` at the offending key.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import sympy as sp

from .reader import Reader
from .schema import (
    ADAPT,
    BALANCE,
    CONTROL,
    ESTIMATOR,
    GATE,
    MAX_LATENCY_TICKS,
    MAX_ROBUST_DELAY_TICKS,
    MAX_ROBUST_LOOPS,
    MAX_ROBUST_PARAMETERS,
    PID,
    ROBUST,
    STD,
    SWINGUP,
    SWINGUP_LAWS,
    SWITCH,
    TRAJECTORY,
    WEIGHTS,
    Key,
    default_number,
)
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

#: control.balance.robust: the methods whose gain it may change (a static state feedback)
ROBUST_METHODS = ("lqr", "dlqr", "place", "acker")
#: the keys of the state estimator's standard deviations (bounded by STD)
STD_KEY = Key("std", "number", "a standard deviation", kind="number", range=STD)
#: a gate given as one number: its probability
PROBABILITY = GATE.key("probability")

Names = tuple[str, ...]


class ControlReader:
    """Reads ``control``: sample time, limits, balance, swing-up, switch, estimator."""

    def __init__(self, reader: Reader) -> None:
        self.ld = reader

    def control(
        self,
        order: Names,
        inputs: Names,
        equilibria: Mapping[str, Mapping[str, float]],
        coords: Names,
    ) -> Control:
        """The ``control`` section (:class:`~modelgen.model.spec.Control`)."""
        raw = self.ld.section(CONTROL, self.ld.d.get("control", {}))
        dt = self.ld.get(CONTROL, raw, "sample_time")
        limits = self.limits(raw.get("limits", {}), inputs)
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
        switch = self.switch(raw["switch"]) if "switch" in raw else None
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

    def limits(self, raw: Any, inputs: Names) -> dict[str, tuple[float, float]]:
        """``control.limits``: input -> ``[lo, hi]``, or a number ``L`` for ``[-L, L]``."""
        limits = {}
        for u, v in self.ld.mapping("control.limits", raw).items():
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
        return limits

    def free(self, raw: Any, coords: Names) -> Names:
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
        """An n x n weight: one number (n = 1), n diagonal entries or n rows of n."""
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

    def balance(
        self,
        raw: Any,
        order: Names,
        inputs: Names,
        equilibria: Mapping[str, Mapping[str, float]],
        dt: float | None,
    ) -> Balance:
        """``control.balance`` (:class:`~modelgen.model.spec.Balance`)."""
        key = BALANCE.path
        raw = self.ld.section(BALANCE, raw)
        eq = raw.get("equilibrium")
        if eq not in equilibria:
            raise self.ld.err(
                f"{key}.equilibrium",
                f"{eq!r} is not one of the equilibria ({', '.join(equilibria)})",
            )
        method = self.ld.get(BALANCE, raw, "method")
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

    def robust(self, raw: Any, method: str, order: Names, dt: float | None) -> Robust:
        """``robust: {parameters: {NAME: span}, friction: {COORDINATE: most}, delay: s}``: the
        plants the balance gain must stabilise together (:class:`~modelgen.model.spec.Robust`)."""
        key = ROBUST.path
        raw = self.ld.section(ROBUST, raw)
        if method not in ROBUST_METHODS:
            raise self.ld.err(key, f"needs a state feedback ({', '.join(ROBUST_METHODS)})")
        if dt is None:
            raise self.ld.err(key, "needs control.sample_time (the plants are discretised)")
        if not raw:
            raise self.ld.err(key, "must give at least one of parameters, friction, delay")
        params = {s.name for s in self.ld.values}
        spans = {}
        span = ROBUST.key("parameters")
        for n, v in self.ld.mapping(f"{key}.parameters", raw.get("parameters", {})).items():
            k = f"{key}.parameters.{n}"
            if n not in params:
                raise self.ld.err(k, f"{n!r} is not a parameter")
            spans[n] = self.ld.value(span, v, k)
        if len(spans) > MAX_ROBUST_PARAMETERS:
            raise self.ld.err(f"{key}.parameters", f"at most {MAX_ROBUST_PARAMETERS} parameters")
        friction = {}
        most = ROBUST.key("friction")
        for q, v in self.ld.mapping(f"{key}.friction", raw.get("friction", {})).items():
            k = f"{key}.friction.{q}"
            if q not in order or velocity_name(q) not in order:
                raise self.ld.err(k, f"{q!r} is not a coordinate")
            friction[q] = self.ld.value(most, v, k)
        delay = self.whole_sample_times(
            raw.get("delay", default_number(ROBUST, "delay")),
            f"{key}.delay",
            dt,
            MAX_ROBUST_DELAY_TICKS,
        )
        out = Robust(spans, friction, delay)
        loops = out.loops(dt)
        if loops > MAX_ROBUST_LOOPS:
            raise self.ld.err(
                key,
                f"{loops} closed loops (parameter points x friction points x delays), "
                f"at most {MAX_ROBUST_LOOPS}",
            )
        return out

    def whole_sample_times(self, raw: Any, key: str, dt: float, most: int) -> float:
        """A delay: 0 or a whole number of sample times ``dt``, at most ``most`` of them."""
        delay = self.ld.number(raw, key)
        ticks = delay / dt
        if not (delay >= 0 and abs(ticks - round(ticks)) <= 1e-6 * max(1.0, ticks)):
            raise self.ld.err(key, f"must be 0 or a whole number of sample times ({dt:g} s)")
        if round(ticks) > most:
            raise self.ld.err(key, f"at most {most} sample times")
        return delay

    def pid(
        self, raw: Mapping[str, Any], method: str, order: Names, nu: int
    ) -> dict[str, tuple[float, float, float]]:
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
            gains = self.ld.section(PID, gains, k)
            kp, ki, kd = (self.ld.get(PID, gains, g, key=k) for g in ("kp", "ki", "kd"))
            out[q] = (kp, ki, kd)
        if not out:
            raise self.ld.err(key, "must name at least one coordinate")
        return out

    def pair(self, v: Any, key: str) -> tuple[float, float]:
        """Two numbers written as a list: ``[lo, hi]`` limits, ``[re, im]`` poles."""
        a, b = (self.ld.number(x, f"{key}.{i}") for i, x in enumerate(self.ld.seq(key, v, 2)))
        return a, b

    def pole(self, p: Any, key: str) -> complex:
        """A pole: a number or ``[re, im]``."""
        if isinstance(p, list):
            re_, im = self.pair(p, key)
            return complex(re_, im)
        return complex(self.ld.number(p, key), 0.0)

    def swingup(
        self,
        raw: Any,
        coords: Names,
        inputs: Names,
        gains: dict[str, float],
        order: Names = (),
        equilibria: Mapping[str, Mapping[str, float]] | None = None,
    ) -> Swingup:
        """``control.swingup``: the law's keys (:data:`~modelgen.model.schema.SWINGUP_LAWS`);
        the gains of an expression law go into ``gains`` (the switch's names)."""
        key = SWINGUP.path
        raw = self.ld.mapping(key, raw)
        law = self.ld.value(SWINGUP.key("law"), raw.get("law"), f"{key}.law")
        raw = self.ld.section(SWINGUP_LAWS[law], raw, also=SWINGUP.names())
        if law == "trajectory":
            return Swingup(
                law, trajectory=self.trajectory(raw, coords, inputs, order, equilibria or {})
            )
        if law == "collocated_pfl_pd":
            return self.collocated(raw, coords, inputs)
        return self.expression(raw, inputs, gains)

    def collocated(self, raw: Mapping[str, Any], coords: Names, inputs: Names) -> Swingup:
        """``law: collocated_pfl_pd``: a PD on one coordinate, collocated PFL."""
        key, law = SWINGUP.path, SWINGUP_LAWS["collocated_pfl_pd"]
        q = raw["coordinate"]
        if q not in coords:
            raise self.ld.err(f"{key}.coordinate", f"{q!r} is not a coordinate")
        if len(inputs) != 1:
            raise self.ld.err(key, "collocated_pfl_pd needs exactly one input")
        return Swingup(
            "collocated_pfl_pd",
            coordinate=q,
            target=self.ld.expr(raw["target"], f"{key}.target"),
            kp=self.ld.get(law, raw, "kp"),
            kd=self.ld.get(law, raw, "kd"),
        )

    def expression(self, raw: Mapping[str, Any], inputs: Names, gains: dict[str, float]) -> Swingup:
        """``law: expression``: an expression per input, over the declared gains."""
        key, law = SWINGUP.path, SWINGUP_LAWS["expression"]
        for g, v in self.ld.mapping(f"{key}.gains", raw.get("gains", {})).items():
            gains[self.ld.declare(g, f"{key}.gains.{g}")] = self.ld.number(v, f"{key}.gains.{g}")
        exprs = self.ld.mapping(f"{key}.expression", raw["expression"])
        out = {}
        names = self.law_names()
        for u, v in exprs.items():
            if u not in inputs:
                raise self.ld.err(f"{key}.expression.{u}", f"'{u}' is not an input")
            out[u] = self.ld.expr(v, f"{key}.expression.{u}", names)
        options = {"kick": self.ld.get(law, raw, "kick")} if "kick" in raw else {}
        return Swingup("expression", expression=out, gains=gains, options=options)

    def trajectory(
        self,
        raw: Mapping[str, Any],
        coords: Names,
        inputs: Names,
        order: Names,
        equilibria: Mapping[str, Mapping[str, float]],
    ) -> TrajectoryRequest:
        """``law: trajectory``'s options (:class:`~modelgen.model.spec.TrajectoryRequest`)."""
        key = TRAJECTORY.path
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
        weights = self.ld.section(WEIGHTS, raw.get("weights", {}))
        w = {k: float(self.ld.get(WEIGHTS, weights, k)) for k in WEIGHTS.names()}
        if w["input"] == 0.0 and w["time"] == 0.0:
            raise self.ld.err(f"{key}.weights", "the input and time weights cannot both be 0")
        Q = self.matrix(raw["Q"], f"{key}.Q", len(order)) if "Q" in raw else None
        R = self.matrix(raw["R"], f"{key}.R", len(inputs)) if "R" in raw else None
        return TrajectoryRequest(
            start=start,
            end=ends.get("to"),
            horizon=self.ld.get(TRAJECTORY, raw, "horizon"),
            knots=self.ld.get(TRAJECTORY, raw, "knots"),
            bounds=self.bounds(raw.get("bounds", {}), order),
            input_weight=w["input"],
            time_weight=w["time"],
            Q=Q,
            R=R,
            handover=self.ld.get(TRAJECTORY, raw, "handover"),
            deviation=self.per_name(raw, "deviation", coords, "a coordinate"),
            settle=float(self.ld.get(TRAJECTORY, raw, "settle")),
            rest=self.per_name(raw, "rest", order, "a state"),
        )

    def bounds(self, raw: Any, order: Names) -> dict[str, tuple[float, float]]:
        """``law: trajectory``'s ``bounds``: state -> ``[lo, hi]``."""
        key = f"{TRAJECTORY.path}.bounds"
        bounds = {}
        for s, v in self.ld.mapping(key, raw).items():
            k = f"{key}.{s}"
            if s not in order:
                raise self.ld.err(k, f"'{s}' is not a state")
            lo, hi = self.pair(v, k)
            if not lo < hi:
                raise self.ld.err(k, "the bounds must satisfy lo < hi")
            bounds[s] = (lo, hi)
        return bounds

    def per_name(
        self, raw: Mapping[str, Any], name: str, names: Names, what: str
    ) -> dict[str, float]:
        """``law: trajectory``'s ``name``: one of ``names`` -> a number in the key's range."""
        key = f"{TRAJECTORY.path}.{name}"
        row = TRAJECTORY.key(name)
        res = {}
        for s, v in self.ld.mapping(key, raw.get(name, {})).items():
            if s not in names:
                raise self.ld.err(f"{key}.{s}", f"'{s}' is not {what}")
            res[s] = self.ld.value(row, v, f"{key}.{s}")
        return res

    def time_names(self) -> dict[str, sp.Basic]:
        """The declared names plus time ``t``: for the control laws only (the mechanics,
        forces and outputs are time-invariant)."""
        return {**self.ld.names, TIME: symbol(TIME)}

    def law_names(self) -> dict[str, sp.Basic]:
        """The names of the swing-up and switch expressions: the laws' own, then the declared
        ones and ``t``."""
        names = {n: law_symbol(n) for n in LAW_NAMES}
        names.update(self.time_names())  # declared names win
        return names

    def switch(self, raw: Any) -> Switch:
        """``control.switch``: the mode conditions."""
        raw = self.ld.section(SWITCH, raw)
        names = self.law_names()
        conds = {
            k: self.ld.expr(raw[k], f"{SWITCH.path}.{k}", names, condition=True)
            for k in SWITCH.names()
            if k in raw
        }
        return Switch(**conds)

    def estimator(
        self, raw: Any, order: Names, coords: Names, dt: float | None, inputs: Names = ()
    ) -> Estimator:
        """``control.estimator``: noise levels of the generated Kalman filter (an extension of
        docs/model-format.md; defaults in :mod:`modelgen.control.estimator`)."""
        key = ESTIMATOR.path
        raw = self.ld.section(ESTIMATOR, raw if raw is not None else {})
        if dt is None:
            raise self.ld.err(key, "an estimator needs control.sample_time")
        ny = len(self.ld.d["outputs"]) if "outputs" in self.ld.d else len(coords)
        unoise = {}
        for u, x in self.ld.mapping(f"{key}.input_noise", raw.get("input_noise", {})).items():
            if u not in inputs:
                raise self.ld.err(f"{key}.input_noise.{u}", f"'{u}' is not an input")
            unoise[u] = self.ld.value(STD_KEY, x, f"{key}.input_noise.{u}")
        latency = self.whole_sample_times(
            raw.get("latency", default_number(ESTIMATOR, "latency")),
            f"{key}.latency",
            dt,
            MAX_LATENCY_TICKS,
        )
        return Estimator(
            self.per_state(raw, "process_noise", order),
            self.per_output(raw, ny),
            self.per_state(raw, "initial_std", order),
            self.ld.get(ESTIMATOR, raw, "substeps"),
            unoise,
            latency,
            self.adapt(raw["adapt"], dt) if "adapt" in raw else None,
            self.ld.get(ESTIMATOR, raw, "encoder_counts"),
            self.ld.get(ESTIMATOR, raw, "pulley_radius"),
            self.gate(raw["gate"]) if "gate" in raw else Gate(),
        )

    def per_state(self, raw: Mapping[str, Any], name: str, order: Names) -> dict[str, float]:
        """A standard deviation per state: a mapping state: std, or a list in state order."""
        sub = f"{ESTIMATOR.path}.{name}"
        v = raw.get(name, {})
        if isinstance(v, list):
            self.ld.seq(sub, v, len(order))
            return {
                s: self.ld.value(STD_KEY, x, f"{sub}.{i}")
                for i, (s, x) in enumerate(zip(order, v, strict=True))
            }
        out = {}
        for s, x in self.ld.mapping(sub, v).items():
            if s not in order:
                raise self.ld.err(f"{sub}.{s}", f"'{s}' is not a state")
            out[s] = self.ld.value(STD_KEY, x, f"{sub}.{s}")
        return out

    def per_output(self, raw: Mapping[str, Any], ny: int) -> dict[int, float]:
        """``measurement_noise``: a list of ``ny`` stds, or one for every output."""
        if "measurement_noise" not in raw:
            return {}
        sub = f"{ESTIMATOR.path}.measurement_noise"
        v = raw["measurement_noise"]
        if isinstance(v, list):
            self.ld.seq(sub, v, ny)
            return {i: self.ld.value(STD_KEY, x, f"{sub}.{i}") for i, x in enumerate(v)}
        return dict.fromkeys(range(ny), self.ld.value(STD_KEY, v, sub))

    def gate(self, raw: Any) -> Gate | None:
        """``control.estimator.gate``: ``true`` (the defaults of
        :class:`~modelgen.model.spec.Gate`), ``false`` (no gate), a probability, or a mapping
        of the keys of :data:`~modelgen.model.schema.GATE`."""
        key = GATE.path
        if isinstance(raw, bool):
            return Gate() if raw else None
        if not isinstance(raw, dict):
            raw = {"probability": self.ld.value(PROBABILITY, raw, key)}
        else:
            raw = self.ld.section(GATE, raw)
        return Gate(**self.ld.plain(GATE, raw))

    def adapt(self, raw: Any, dt: float) -> Adapt | None:
        """``control.estimator.adapt``: ``true`` (the defaults of
        :class:`~modelgen.model.spec.Adapt`), ``false`` (none) or a mapping of the keys of
        :data:`~modelgen.model.schema.ADAPT` (their ranges relative to the sample time)."""
        key = ADAPT.path
        if isinstance(raw, bool):
            return Adapt() if raw else None
        if not isinstance(raw, dict):
            raise self.ld.err(key, "expected true, false or a mapping of window, rate, max_ratio")
        raw = self.ld.section(ADAPT, raw)
        at = {"sample_time": dt, "1/sample_time": 1.0 / dt}
        return Adapt(**self.ld.plain(ADAPT, raw, context=at))
