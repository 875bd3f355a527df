"""Model file -> :class:`~modelgen.spec.ModelSpec`: every key of MODEL_FORMAT.md validated.

Each check raises :class:`~modelgen.errors.ModelError` located at the offending key. Expressions
go through :mod:`modelgen.expr` (never evaluated as Python); names are checked against the C
identifier rules before anything else so that messages name the key at fault.
"""

from __future__ import annotations

import hashlib
import math
import re
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import sympy as sp

from .errors import ModelError
from .expr import OPERATOR_WORDS, parse_expression, parse_number
from .spec import (
    Balance,
    Body,
    Control,
    Estimator,
    Mechanics,
    ModelSpec,
    Source,
    Swingup,
    Switch,
)
from .sym import LAW_NAMES, TIME, law_symbol, symbol, velocity_name
from .yamlsrc import read_yaml

C_KEYWORDS = frozenset(
    "auto break case char const continue default do double else enum extern float for goto if "
    "inline int long register restrict return short signed sizeof static struct switch typedef "
    "union unsigned void volatile while _Bool _Complex _Imaginary".split()
)
_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
MAX_NAMES = 500
TOP_KEYS = {
    "name", "description", "coordinates", "inputs", "parameters", "gravity", "bodies",
    "kinetic", "potential", "mass_matrix", "bias", "forces", "extra_states", "state_order",
    "outputs", "equilibria", "control",
}
METHODS = ("lqr", "dlqr", "place", "acker", "pid")
PID_GAINS = ("kp", "ki", "kd")
SWINGUP_LAWS = {
    "collocated_pfl_pd": {"law", "coordinate", "target", "kp", "kd"},
    "expression": {"law", "expression", "gains", "kick"},
}


def load_model(path: str | Path) -> ModelSpec:
    """Read and validate a model file.

    Parameters
    ----------
    path : str or Path
        The YAML model file.

    Returns
    -------
    ModelSpec

    Raises
    ------
    ModelError
        For anything that does not follow MODEL_FORMAT.md, located at the key.
    """
    file = str(path)
    try:
        raw = Path(path).read_bytes()
    except OSError as exc:
        raise ModelError(file, 0, "file", f"cannot read: {exc.strerror}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ModelError(file, 1, "file", "not UTF-8 text") from None
    return load_text(text, file)


def load_text(text: str, file: str = "<model>") -> ModelSpec:
    """Validate model text; ``file`` is only used in messages."""
    data, lines = read_yaml(text, file)
    digest = hashlib.sha256(text.encode("utf-8")).hexdigest()
    return _Loader(data, Source(file, lines, digest)).spec()


class _Loader:
    """One pass over the raw mapping; methods named after the keys they read."""

    def __init__(self, data: Any, source: Source) -> None:
        self.src = source
        if not isinstance(data, dict):
            raise source.error("file", "the model file must be a mapping of keys")
        self.d = data
        self.declared: dict[str, str] = {}  # name -> key where it was declared
        self.names: dict[str, sp.Basic] = {}

    # -- helpers -----------------------------------------------------------------------------
    def err(self, key: str, msg: str) -> ModelError:
        return self.src.error(key, msg)

    def expr(self, value: Any, key: str, names: Mapping[str, sp.Basic] | None = None,
             condition: bool = False) -> sp.Basic:
        if isinstance(value, bool) or not isinstance(value, (str, int, float)):
            raise self.err(key, "expected an expression")
        return parse_expression(value, self.names if names is None else names,
                                file=self.src.file, line=self.src.line(key), key=key,
                                condition=condition)

    def number(self, value: Any, key: str, names: Mapping[str, sp.Basic] | None = None) -> float:
        if isinstance(value, bool) or not isinstance(value, (str, int, float)):
            raise self.err(key, "expected a number")
        v = parse_number(value, file=self.src.file, line=self.src.line(key), key=key,
                         names=names)
        if not math.isfinite(v):
            raise self.err(key, f"not a finite number: {value!r}")
        return v

    def mapping(self, key: str, value: Any, allowed: Iterable[str] | None = None) -> dict:
        if not isinstance(value, dict):
            raise self.err(key, "expected a mapping")
        if allowed is not None:
            allowed = set(allowed)
            for k in value:
                if k not in allowed:
                    raise self.err(f"{key}.{k}" if key else k,
                                   f"unknown key '{k}' (expected one of: "
                                   f"{', '.join(sorted(allowed))})")
        return value

    def seq(self, key: str, value: Any, length: int | None = None) -> list:
        if not isinstance(value, list):
            raise self.err(key, "expected a list")
        if length is not None and len(value) != length:
            raise self.err(key, f"expected {length} entries, got {len(value)}")
        return value

    def declare(self, name: Any, key: str) -> str:
        if not isinstance(name, str) or not _IDENT.match(name):
            raise self.err(key, f"{name!r} is not a C identifier")
        if name in C_KEYWORDS or name in OPERATOR_WORDS:
            raise self.err(key, f"'{name}' is a reserved word")
        if name in (TIME, "pi"):
            raise self.err(key, f"'{name}' is reserved (time and pi)")
        if name in self.declared:
            raise self.err(key, f"'{name}' is already declared at {self.declared[name]}")
        if len(self.declared) >= MAX_NAMES:
            raise self.err(key, f"more than {MAX_NAMES} names")
        self.declared[name] = key
        self.names[name] = symbol(name)
        return name

    def names_list(self, key: str, required: bool = True) -> tuple[str, ...]:
        if key not in self.d:
            if required:
                raise self.err(key, "missing required key")
            return ()
        items = self.seq(key, self.d[key])
        if required and not items:
            raise self.err(key, "must not be empty")
        return tuple(self.declare(n, f"{key}.{i}") for i, n in enumerate(items))

    # -- the keys ----------------------------------------------------------------------------
    def spec(self) -> ModelSpec:
        d = self.d
        self.mapping("", d, TOP_KEYS)
        name = d.get("name")
        if "name" not in d:
            raise self.err("name", "missing required key")
        if not isinstance(name, str) or not _IDENT.match(name) or name in C_KEYWORDS:
            raise self.err("name", f"{name!r} is not a C identifier")
        description = d.get("description", "")
        if not isinstance(description, str):
            raise self.err("description", "expected text")

        coords = self.names_list("coordinates")
        for i, q in enumerate(coords):
            self.declare(velocity_name(q), f"coordinates.{i}")
        inputs = self.names_list("inputs", required=False)
        params = self.parameters()
        extra_names = tuple(
            self.declare(n, f"extra_states.{n}")
            for n in self.mapping("extra_states", d.get("extra_states", {}))
        )

        gravity = self.gravity()
        mech = self.mechanics(coords, len(gravity))
        forces = self.forces(coords)
        extra = {n: self.expr(d["extra_states"][n], f"extra_states.{n}") for n in extra_names}
        states_default = coords + tuple(velocity_name(q) for q in coords) + extra_names
        order = self.state_order(states_default)
        outputs, labels = self.outputs(coords)
        equilibria = self.equilibria(coords, extra_names, inputs)
        control = self.control(order, inputs, equilibria, coords)
        return ModelSpec(
            name=name, description=description, coordinates=coords, inputs=inputs,
            parameters=params, gravity=gravity, mechanics=mech, forces=forces,
            extra_states=extra, state_order=order, outputs=outputs, output_labels=labels,
            equilibria=equilibria, control=control, source=self.src,
        )

    def parameters(self) -> dict[str, float]:
        raw = self.mapping("parameters", self.d.get("parameters", {}))
        out: dict[str, float] = {}
        for n, v in raw.items():
            key = f"parameters.{n}"
            self.declare(n, key)
            if isinstance(v, bool) or not isinstance(v, (int, float, str)):
                raise self.err(key, "parameters are numbers")
            out[n] = self.number(v, key, names={})
        return out

    def gravity(self) -> tuple[sp.Expr, ...]:
        if "gravity" not in self.d:
            raise self.err("gravity", "missing required key")
        g = self.seq("gravity", self.d["gravity"])
        if len(g) not in (2, 3):
            raise self.err("gravity", "expected 2 entries (planar) or 3 (spatial)")
        pnames = {n: self.names[n] for n in self.declared if self.declared[n].startswith("param")}
        return tuple(self.expr(v, f"gravity.{i}", pnames) for i, v in enumerate(g))

    def mechanics(self, coords: tuple[str, ...], dim: int) -> Mechanics:
        d = self.d
        forms = [k for k in ("bodies", "kinetic", "mass_matrix") if k in d]
        for k, partner in (("potential", "kinetic"), ("bias", "mass_matrix")):
            if k in d and partner not in d:
                raise self.err(k, f"'{k}' needs '{partner}'")
        if len(forms) != 1:
            what = "none" if not forms else " and ".join(forms)
            raise self.err(forms[1] if len(forms) > 1 else "bodies",
                           f"give the mechanics in exactly one form (bodies, kinetic/potential, "
                           f"or mass_matrix/bias), got {what}")
        form = forms[0]
        if form == "bodies":
            raw = self.mapping("bodies", d["bodies"])
            if not raw:
                raise self.err("bodies", "must not be empty")
            bodies = []
            for bname, b in raw.items():
                self.declare(bname, f"bodies.{bname}")
                bodies.append(self.body(bname, b, dim))
            return Mechanics("bodies", bodies=tuple(bodies))
        if form == "kinetic":
            kin = self.expr(d["kinetic"], "kinetic")
            pot = self.expr(d.get("potential", 0), "potential")
            return Mechanics("energies", kinetic=kin, potential=pot)
        n = len(coords)
        rows = self.seq("mass_matrix", d["mass_matrix"], n)
        M = sp.ImmutableMatrix([
            [self.expr(v, f"mass_matrix.{i}.{j}") for j, v in
             enumerate(self.seq(f"mass_matrix.{i}", r, n))]
            for i, r in enumerate(rows)
        ])
        if "bias" not in d:
            raise self.err("bias", "missing: the equations form needs mass_matrix and bias")
        bias = sp.ImmutableMatrix([self.expr(v, f"bias.{i}") for i, v in
                                   enumerate(self.seq("bias", d["bias"], n))])
        return Mechanics("equations", mass_matrix=M, bias=bias)

    def body(self, bname: str, b: Any, dim: int) -> Body:
        key = f"bodies.{bname}"
        allowed = {"mass", "com", "inertia"} | ({"angle"} if dim == 2 else {"rotation"})
        b = self.mapping(key, b, allowed)
        if "mass" not in b or "com" not in b:
            raise self.err(key, "a body needs 'mass' and 'com'")
        mass = self.expr(b["mass"], f"{key}.mass")
        com = tuple(self.expr(v, f"{key}.com.{i}")
                    for i, v in enumerate(self.seq(f"{key}.com", b["com"], dim)))
        if dim == 2:
            if ("inertia" in b) != ("angle" in b):
                raise self.err(key, "a planar rigid body needs both 'inertia' and 'angle'")
            inertia = self.expr(b["inertia"], f"{key}.inertia") if "inertia" in b else None
            angle = self.expr(b["angle"], f"{key}.angle") if "angle" in b else None
            return Body(bname, mass, com, inertia, angle=angle)
        rotation = None
        if "rotation" in b:
            rot = []
            for i, r in enumerate(self.seq(f"{key}.rotation", b["rotation"])):
                r = self.seq(f"{key}.rotation.{i}", r, 2)
                if r[0] not in ("x", "y", "z"):
                    raise self.err(f"{key}.rotation.{i}", "axis must be x, y or z")
                rot.append((r[0], self.expr(r[1], f"{key}.rotation.{i}")))
            rotation = tuple(rot)
        inertia = None
        if "inertia" in b:
            inertia = self.inertia3(b["inertia"], f"{key}.inertia")
            if rotation is None:
                raise self.err(key, "a spatial rigid body needs 'rotation' with its 'inertia'")
        return Body(bname, mass, com, inertia, rotation=rotation)

    def inertia3(self, v: Any, key: str) -> sp.ImmutableMatrix:
        v = self.seq(key, v, 3)
        if all(not isinstance(r, list) for r in v):
            return sp.ImmutableMatrix(sp.diag(*[self.expr(x, f"{key}.{i}") for i, x in
                                                enumerate(v)]))
        m = sp.ImmutableMatrix([[self.expr(x, f"{key}.{i}.{j}") for j, x in
                                 enumerate(self.seq(f"{key}.{i}", r, 3))] for i, r in enumerate(v)])
        if m != m.T:
            raise self.err(key, "the inertia matrix must be symmetric")
        return m

    def forces(self, coords: tuple[str, ...]) -> dict[str, sp.Expr]:
        raw = self.mapping("forces", self.d.get("forces", {}))
        out = {}
        for q, v in raw.items():
            if q not in coords:
                raise self.err(f"forces.{q}", f"'{q}' is not a coordinate")
            out[q] = self.expr(v, f"forces.{q}")
        return out

    def state_order(self, default: tuple[str, ...]) -> tuple[str, ...]:
        if "state_order" not in self.d:
            return default
        order = self.seq("state_order", self.d["state_order"])
        for i, n in enumerate(order):
            if n not in default:
                raise self.err(f"state_order.{i}", f"'{n}' is not a state")
        if sorted(order) != sorted(default) or len(set(order)) != len(order):
            missing = sorted(set(default) - set(order))
            raise self.err("state_order", f"must list every state once (missing: {missing})")
        return tuple(order)

    def outputs(self, coords: tuple[str, ...]) -> tuple[tuple[sp.Expr, ...], tuple[str, ...]]:
        if "outputs" not in self.d:
            return tuple(symbol(q) for q in coords), coords
        outs = self.seq("outputs", self.d["outputs"])
        if not outs:
            raise self.err("outputs", "must not be empty")
        exprs = tuple(self.expr(v, f"outputs.{i}") for i, v in enumerate(outs))
        return exprs, tuple(str(v) for v in outs)

    def equilibria(self, coords, extra, inputs) -> dict[str, dict[str, float]]:
        raw = self.mapping("equilibria", self.d.get("equilibria", {}))
        pnames = {n: self.names[n] for n, k in self.declared.items() if k.startswith("param")}
        out = {}
        for ename, values in raw.items():
            key = f"equilibria.{ename}"
            if not isinstance(ename, str) or not _IDENT.match(ename):
                raise self.err(key, f"{ename!r} is not a C identifier")
            values = self.mapping(key, values if values is not None else {},
                                  set(coords) | set(extra) | set(inputs))
            out[ename] = {n: self.number(v, f"{key}.{n}", names=pnames) for n, v in values.items()}
        return out

    def control(self, order, inputs, equilibria, coords) -> Control:
        raw = self.mapping("control", self.d.get("control", {}),
                           {"sample_time", "limits", "balance", "swingup", "switch",
                            "estimator"})
        dt = None
        if "sample_time" in raw:
            dt = self.number(raw["sample_time"], "control.sample_time")
            if dt <= 0:
                raise self.err("control.sample_time", "must be positive")
        limits = {}
        for u, v in self.mapping("control.limits", raw.get("limits", {})).items():
            key = f"control.limits.{u}"
            if u not in inputs:
                raise self.err(key, f"'{u}' is not an input")
            if isinstance(v, list):
                lo, hi = (self.number(x, f"{key}.{i}") for i, x in enumerate(self.seq(key, v, 2)))
            else:
                hi = self.number(v, key)
                lo = -hi
            if not lo < hi:
                raise self.err(key, "the limits must satisfy lo < hi (a symmetric limit > 0)")
            limits[u] = (lo, hi)
        balance = self.balance(raw["balance"], order, inputs, equilibria, dt) \
            if "balance" in raw else None
        gains: dict[str, float] = {}
        swingup = self.swingup(raw["swingup"], coords, inputs, gains) if "swingup" in raw else None
        switch = self.switch(raw["switch"], gains) if "switch" in raw else None
        estimator = self.estimator(raw["estimator"], order, coords, dt) \
            if "estimator" in raw else None
        return Control(dt, limits, balance, swingup, switch, estimator)

    def matrix(self, v: Any, key: str, n: int) -> tuple[tuple[float, ...], ...]:
        if not isinstance(v, list):
            x = self.number(v, key)
            if n != 1:
                raise self.err(key, f"expected {n} diagonal entries or a {n}x{n} matrix")
            return ((x,),)
        if len(v) != n:
            raise self.err(key, f"expected {n} diagonal entries or a {n}x{n} matrix, "
                                f"got {len(v)} entries")
        if all(isinstance(r, list) for r in v):
            rows = [[self.number(x, f"{key}.{i}.{j}") for j, x in
                     enumerate(self.seq(f"{key}.{i}", r, n))] for i, r in enumerate(v)]
        else:
            diag = [self.number(x, f"{key}.{i}") for i, x in enumerate(v)]
            rows = [[diag[i] if i == j else 0.0 for j in range(n)] for i in range(n)]
        return tuple(tuple(r) for r in rows)

    def balance(self, raw, order, inputs, equilibria, dt) -> Balance:
        key = "control.balance"
        raw = self.mapping(key, raw,
                           {"equilibrium", "method", "Q", "R", "poles", "reference", "pid"})
        eq = raw.get("equilibrium")
        if eq not in equilibria:
            raise self.err(f"{key}.equilibrium",
                           f"{eq!r} is not one of the equilibria ({', '.join(equilibria)})")
        method = raw.get("method", "lqr")
        if method not in METHODS:
            raise self.err(f"{key}.method", f"{method!r} is not one of {', '.join(METHODS)}")
        if method in ("dlqr", "pid") and dt is None:
            raise self.err(f"{key}.method", f"{method} needs control.sample_time")
        if not inputs:
            raise self.err(key, "a balance design needs at least one input")
        nx, nu = len(order), len(inputs)
        Q = R = poles = None
        if method in ("lqr", "dlqr") or "Q" in raw:
            for k in ("Q", "R"):
                if k not in raw:
                    raise self.err(f"{key}.{k}", f"missing: {method} needs Q and R")
            Q = self.matrix(raw["Q"], f"{key}.Q", nx)
            R = self.matrix(raw["R"], f"{key}.R", nu)
        if method in ("place", "acker") or "poles" in raw:
            if "poles" not in raw:
                raise self.err(f"{key}.poles", f"missing: {method} needs poles")
            ps = self.seq(f"{key}.poles", raw["poles"], nx)
            poles = tuple(self.pole(p, f"{key}.poles.{i}") for i, p in enumerate(ps))
        ref = {}
        tnames = self.time_names()
        for s, v in self.mapping(f"{key}.reference", raw.get("reference", {})).items():
            if s not in order and s not in inputs:  # an input: feedforward u_ref(t)
                raise self.err(f"{key}.reference.{s}", f"'{s}' is not a state or an input")
            ref[s] = self.expr(v, f"{key}.reference.{s}", tnames)
        pid = self.pid(raw, method, order, nu) if method == "pid" or "pid" in raw else {}
        return Balance(eq, method, Q, R, poles, ref, pid)

    def pid(self, raw, method, order, nu) -> dict[str, tuple[float, float, float]]:
        """``pid: {coordinate: {kp, ki, kd}}``: one PID per coordinate, summed."""
        key = "control.balance.pid"
        if method != "pid":
            raise self.err(key, f"pid gains need method: pid (the method is {method})")
        if "pid" not in raw:
            raise self.err(key, "missing: method pid needs pid: {COORDINATE: {kp, ki, kd}}")
        if nu != 1:
            raise self.err(key, f"the summed PIDs drive one input, the model has {nu}")
        out = {}
        for q, gains in self.mapping(key, raw["pid"]).items():
            k = f"{key}.{q}"
            if q not in order or velocity_name(q) not in order:
                raise self.err(k, f"{q!r} is not a coordinate")
            gains = self.mapping(k, gains, PID_GAINS)
            for g in PID_GAINS:
                if g not in gains:
                    raise self.err(f"{k}.{g}", f"missing: a PID needs {', '.join(PID_GAINS)}")
            out[q] = tuple(self.number(gains[g], f"{k}.{g}") for g in PID_GAINS)
        if not out:
            raise self.err(key, "must name at least one coordinate")
        return out

    def pole(self, p: Any, key: str) -> complex:
        if isinstance(p, list):
            re_, im = (self.number(x, f"{key}.{i}") for i, x in enumerate(self.seq(key, p, 2)))
            return complex(re_, im)
        return complex(self.number(p, key), 0.0)

    def swingup(self, raw, coords, inputs, gains) -> Swingup:
        key = "control.swingup"
        raw = self.mapping(key, raw)
        law = raw.get("law")
        if law not in SWINGUP_LAWS:
            raise self.err(f"{key}.law", f"{law!r} is not one of {', '.join(SWINGUP_LAWS)}")
        self.mapping(key, raw, SWINGUP_LAWS[law])
        if law == "collocated_pfl_pd":
            for k in ("coordinate", "target", "kp", "kd"):
                if k not in raw:
                    raise self.err(f"{key}.{k}", f"missing: {law} needs {k}")
            q = raw["coordinate"]
            if q not in coords:
                raise self.err(f"{key}.coordinate", f"{q!r} is not a coordinate")
            if len(inputs) != 1:
                raise self.err(key, f"{law} needs exactly one input")
            return Swingup(law, coordinate=q, target=self.expr(raw["target"], f"{key}.target"),
                           kp=self.number(raw["kp"], f"{key}.kp"),
                           kd=self.number(raw["kd"], f"{key}.kd"))
        for g, v in self.mapping(f"{key}.gains", raw.get("gains", {})).items():
            gains[self.declare(g, f"{key}.gains.{g}")] = self.number(v, f"{key}.gains.{g}")
        exprs = self.mapping(f"{key}.expression", raw.get("expression"))
        out = {}
        names = self.law_names()
        for u, v in exprs.items():
            if u not in inputs:
                raise self.err(f"{key}.expression.{u}", f"'{u}' is not an input")
            out[u] = self.expr(v, f"{key}.expression.{u}", names)
        options = {"kick": self.number(raw["kick"], f"{key}.kick")} if "kick" in raw else {}
        return Swingup(law, expression=out, gains=gains, options=options)

    def time_names(self) -> dict[str, sp.Basic]:
        """The declared names plus time ``t``: for the control laws only (the mechanics,
        forces and outputs are time-invariant)."""
        return {**self.names, TIME: symbol(TIME)}

    def law_names(self) -> dict[str, sp.Basic]:
        names = {n: law_symbol(n) for n in LAW_NAMES}
        names.update(self.time_names())  # declared names win
        return names

    def switch(self, raw, gains) -> Switch:
        key = "control.switch"
        raw = self.mapping(key, raw, {"balance_when", "coast_when"})
        names = self.law_names()
        conds = {k: self.expr(raw[k], f"{key}.{k}", names, condition=True)
                 for k in ("balance_when", "coast_when") if k in raw}
        return Switch(**conds)

    def estimator(self, raw, order, coords, dt) -> Estimator:
        """``control.estimator``: noise levels of the generated Kalman filter (an extension of
        MODEL_FORMAT.md; defaults in :mod:`modelgen.estimator`)."""
        key = "control.estimator"
        raw = self.mapping(key, raw if raw is not None else {},
                           {"process_noise", "measurement_noise", "initial_std", "substeps"})
        if dt is None:
            raise self.err(key, "an estimator needs control.sample_time")

        def positive(v: Any, k: str) -> float:
            x = self.number(v, k)
            if not x > 0:
                raise self.err(k, "must be a positive standard deviation")
            return x

        def per_state(k: str) -> dict[str, float]:
            sub = f"{key}.{k}"
            v = raw.get(k, {})
            if isinstance(v, list):
                self.seq(sub, v, len(order))
                return {s: positive(x, f"{sub}.{i}")
                        for i, (s, x) in enumerate(zip(order, v, strict=True))}
            out = {}
            for s, x in self.mapping(sub, v).items():
                if s not in order:
                    raise self.err(f"{sub}.{s}", f"'{s}' is not a state")
                out[s] = positive(x, f"{sub}.{s}")
            return out

        ny = len(self.d["outputs"]) if "outputs" in self.d else len(coords)
        meas: dict[int, float] = {}
        if "measurement_noise" in raw:
            sub = f"{key}.measurement_noise"
            v = raw["measurement_noise"]
            if isinstance(v, list):
                self.seq(sub, v, ny)
                meas = {i: positive(x, f"{sub}.{i}") for i, x in enumerate(v)}
            else:
                meas = {i: positive(v, sub) for i in range(ny)}
        substeps = None
        if "substeps" in raw:
            n = raw["substeps"]
            if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= 100:
                raise self.err(f"{key}.substeps", "expected an integer from 1 to 100")
            substeps = n
        return Estimator(per_state("process_noise"), meas, per_state("initial_std"), substeps)
