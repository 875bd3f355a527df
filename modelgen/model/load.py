"""Model file -> :class:`~modelgen.model.spec.ModelSpec`: every key of the model format validated.

Each check raises :class:`~modelgen.errors.ModelError` located at the offending key. Expressions
go through :mod:`modelgen.model.expr` (never evaluated as Python); names are checked against the C
identifier rules before anything else so that messages name the key at fault.
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path
from typing import Any

import numpy as np
import sympy as sp

from ..errors import ModelError
from .codegen_section import read_codegen
from .control_section import ControlReader
from .expr import MAX_EXPANDED_TERMS, expanded_size
from .names import macro_clash, model_name_problem
from .physical_section import read_draw, read_robustness, read_travel
from .reader import IDENT, Reader
from .schema import BODY, MAX_COORDINATES, MODEL
from .spec import (
    Body,
    Mechanics,
    ModelSpec,
    Source,
)
from .sym import symbol, velocity_name
from .tune_section import read_tune
from .yamlsrc import read_yaml

#: a spatial inertia's eigenvalue below -INERTIA_TOL times its largest is negative, not rounding
INERTIA_TOL = 1e-12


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
        For anything that does not follow docs/model-format.md, located at the key.
    """
    return load_text(read_model_text(path), str(path))


def read_model_text(path: str | Path) -> str:
    """The text of the model file ``path`` (raises ModelError when unreadable or not UTF-8)."""
    file = str(path)
    try:
        raw = Path(path).read_bytes()
    except OSError as exc:
        raise ModelError(file, 0, "file", f"cannot read: {exc.strerror}") from None
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ModelError(file, 1, "file", "not UTF-8 text") from None


def load_text(text: str, file: str = "<model>") -> ModelSpec:
    """Validate model text; ``file`` is only used in messages."""
    data, lines = read_yaml(text, file)
    digest = hashlib.sha256(text.encode("utf-8")).hexdigest()
    return _Loader(data, Source(file, lines, digest)).spec()


class _Loader(Reader):
    """One pass over the raw mapping; methods named after the keys they read."""

    def names_list(self, key: str, required: bool = True) -> tuple[str, ...]:
        if key not in self.d:
            if required:
                raise self.err(key, "missing required key")
            return ()
        items = self.seq(key, self.d[key])
        if required and not items:
            raise self.err(key, "must not be empty")
        if key == "coordinates" and len(items) > MAX_COORDINATES:
            raise self.err(
                key,
                f"{len(items)} coordinates: at most {MAX_COORDINATES} are derived (the "
                "derivation's time grows steeply with them)",
            )
        return tuple(self.declare(n, f"{key}.{i}") for i, n in enumerate(items))

    # -- the keys ----------------------------------------------------------------------------
    def spec(self) -> ModelSpec:
        d = self.section(MODEL, self.d)
        name = d["name"]
        if not isinstance(name, str) or not IDENT.match(name):
            raise self.err("name", f"{name!r} is not a C identifier")
        why = model_name_problem(name)
        if why is not None:
            raise self.err("name", why)
        description = self.get(MODEL, d, "description")

        coords = self.names_list("coordinates")
        for i, q in enumerate(coords):
            self.declare(velocity_name(q), f"coordinates.{i}")
        inputs = self.names_list("inputs", required=False)
        params = self.parameters()
        extra_names = tuple(
            self.declare(n, f"extra_states.{n}")
            for n in self.mapping("extra_states", d.get("extra_states", {}))
        )
        self.one_macro_each(name, coords, inputs, extra_names)

        gravity = self.gravity()
        mech = self.mechanics(coords, len(gravity))
        forces = self.forces(coords)
        extra = {n: self.expr(d["extra_states"][n], f"extra_states.{n}") for n in extra_names}
        states_default = coords + tuple(velocity_name(q) for q in coords) + extra_names
        order = self.state_order(states_default)
        outputs, labels = self.outputs(coords)
        equilibria = self.equilibria(coords, extra_names, inputs)
        control = ControlReader(self).control(order, inputs, equilibria, coords)
        return ModelSpec(
            name=name,
            description=description,
            coordinates=coords,
            inputs=inputs,
            parameters=params,
            gravity=gravity,
            mechanics=mech,
            forces=forces,
            extra_states=extra,
            state_order=order,
            outputs=outputs,
            output_labels=labels,
            equilibria=equilibria,
            control=control,
            source=self.src,
            tune=read_tune(d, self.src),
            travel=read_travel(self, coords, equilibria),
            robustness=read_robustness(self, coords),
            draw=read_draw(self, coords, gravity),
            codegen=read_codegen(self),
        )

    def one_macro_each(
        self, name: str, coords: tuple[str, ...], inputs: tuple[str, ...], extra: tuple[str, ...]
    ) -> None:
        """Refuse two states (or two inputs) that differ only in case: the generated header
        upper-cases them into one macro (``<NAME>_X_A`` for ``a`` and ``A``)."""
        states = [(f"coordinates.{i}", q) for i, q in enumerate(coords)]
        states += [(f"coordinates.{i}", velocity_name(q)) for i, q in enumerate(coords)]
        states += [(f"extra_states.{n}", n) for n in extra]
        ins = [(f"inputs.{i}", n) for i, n in enumerate(inputs)]
        for entries, kind in ((states, "X"), (ins, "U")):
            clash = macro_clash(entries, f"{name.upper()}_{kind}_")
            if clash is not None:
                raise self.err(*clash)

    def parameters(self) -> dict[str, float]:
        raw = self.mapping("parameters", self.d.get("parameters", {}))
        out: dict[str, float] = {}
        for n, v in raw.items():
            key = f"parameters.{n}"
            self.declare(n, key)
            if isinstance(v, bool) or not isinstance(v, (int, float, str)):
                raise self.err(key, "parameters are numbers")
            out[n] = self.number(v, key, names={})
            self.values[self.names[n]] = sp.Float(out[n])
        return out

    def constant(self, e: sp.Basic) -> complex | None:
        """The value of ``e`` with the parameters' values in, or None when it depends on more
        (coordinates, say) or does not reduce to a number."""
        e = e.xreplace(self.values)
        if e.free_symbols:
            return None
        try:
            return complex(sp.N(e))
        except (TypeError, ValueError, OverflowError):  # zoo, nan, a relation, ...
            return complex(math.nan)

    def positive(self, e: sp.Basic, key: str, what: str, strict: bool = True) -> None:
        """Refuse a constant ``e`` that is not positive (``strict``) or is negative; an ``e``
        that depends on the state is left to the mass-matrix check of the analysis."""
        v = self.constant(e)
        if v is None:
            return
        if v.imag == 0 and math.isfinite(v.real) and (v.real > 0 or (not strict and v.real == 0)):
            return
        shown = f"{v.real:.6g}" if v.imag == 0 else f"the complex value {v:.6g}"
        rule = "must be positive" if strict else "must not be negative"
        raise self.err(key, f"{what} {rule}, got {shown}{self.origin(e)}")

    def origin(self, e: sp.Basic) -> str:
        """`` (parameter m1)`` for a bare parameter, `` (from parameters l1, m1)`` for an
        expression of parameters, else nothing: where a bad value came from."""
        if e in self.values:
            return f" (parameter {e})"
        params = sorted(str(s) for s in e.free_symbols if s in self.values)
        if params:
            return f" (from parameter{'s' if len(params) > 1 else ''} {', '.join(params)})"
        return ""

    def gravity(self) -> tuple[sp.Expr, ...]:
        """The gravity vector; required by the bodies form only (the energies and equations
        forms give the potential themselves), ``()`` when omitted there."""
        if "gravity" not in self.d:
            if "bodies" in self.d:
                raise self.err("gravity", "missing required key")
            return ()
        g = self.seq("gravity", self.d["gravity"])
        if len(g) not in (2, 3):
            raise self.err("gravity", "expected 2 entries (planar) or 3 (spatial)")
        return tuple(self.expr(v, f"gravity.{i}", self.parameter_names()) for i, v in enumerate(g))

    def mechanics(self, coords: tuple[str, ...], dim: int) -> Mechanics:
        d = self.d
        forms = [k for k in ("bodies", "kinetic", "mass_matrix") if k in d]
        for k, partner in (("potential", "kinetic"), ("bias", "mass_matrix")):
            if k in d and partner not in d:
                raise self.err(k, f"'{k}' needs '{partner}'")
        if len(forms) != 1:
            what = "none" if not forms else " and ".join(forms)
            raise self.err(
                forms[1] if len(forms) > 1 else "bodies",
                f"give the mechanics in exactly one form (bodies, kinetic/potential, "
                f"or mass_matrix/bias), got {what}",
            )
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
        M = sp.ImmutableMatrix(
            [
                [
                    self.expr(v, f"mass_matrix.{i}.{j}")
                    for j, v in enumerate(self.seq(f"mass_matrix.{i}", r, n))
                ]
                for i, r in enumerate(rows)
            ]
        )
        if "bias" not in d:
            raise self.err("bias", "missing: the equations form needs mass_matrix and bias")
        bias = sp.ImmutableMatrix(
            [self.expr(v, f"bias.{i}") for i, v in enumerate(self.seq("bias", d["bias"], n))]
        )
        return Mechanics("equations", mass_matrix=M, bias=bias)

    def body(self, bname: str, b: Any, dim: int) -> Body:
        key = f"bodies.{bname}"
        b = self.mapping(key, b, set(BODY.names()) - {"rotation" if dim == 2 else "angle"})
        b = self.section(BODY, b, key)
        mass = self.expr(b["mass"], f"{key}.mass")
        self.positive(mass, f"{key}.mass", "mass")
        com = tuple(
            self.expr(v, f"{key}.com.{i}")
            for i, v in enumerate(self.seq(f"{key}.com", b["com"], dim))
        )
        if expanded_size(sp.Add(*(sp.Pow(c, 2) for c in com))) > MAX_EXPANDED_TERMS:
            raise self.err(
                f"{key}.com",
                f"the body's kinetic energy (the square of its velocity) would expand to more "
                f"than {MAX_EXPANDED_TERMS} terms",
            )
        if dim == 2:
            if ("inertia" in b) != ("angle" in b):
                raise self.err(key, "a planar rigid body needs both 'inertia' and 'angle'")
            inertia = self.expr(b["inertia"], f"{key}.inertia") if "inertia" in b else None
            if inertia is not None:
                self.positive(inertia, f"{key}.inertia", "inertia")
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
        """A spatial inertia: principal moments or a symmetric 3x3, positive semidefinite (a
        slender rod has a zero moment about its axis) and not zero (a point mass omits it)."""
        v = self.seq(key, v, 3)
        if all(not isinstance(r, list) for r in v):
            moments = [self.expr(x, f"{key}.{i}") for i, x in enumerate(v)]
            for i, m in enumerate(moments):
                self.positive(m, f"{key}.{i}", "a principal moment of inertia", strict=False)
            inertia = sp.ImmutableMatrix(sp.diag(*moments))
        else:
            inertia = sp.ImmutableMatrix(
                [
                    [
                        self.expr(x, f"{key}.{i}.{j}")
                        for j, x in enumerate(self.seq(f"{key}.{i}", r, 3))
                    ]
                    for i, r in enumerate(v)
                ]
            )
            if inertia != inertia.T:
                raise self.err(key, "the inertia matrix must be symmetric")
        self.semidefinite(inertia, key)
        return inertia

    def semidefinite(self, inertia: sp.ImmutableMatrix, key: str) -> None:
        """Refuse a constant spatial inertia that has a negative eigenvalue or is zero."""
        values = []
        for e in inertia:
            v = self.constant(e)
            if v is None:
                return
            if v.imag != 0 or not math.isfinite(v.real):
                raise self.err(key, "the inertia matrix must be real and finite")
            values.append(v.real)
        eig = np.linalg.eigvalsh(np.array(values).reshape(3, 3))
        scale = float(np.max(np.abs(eig)))
        if scale == 0:
            raise self.err(key, "the inertia is zero (a point mass omits 'inertia')")
        if eig[0] < -INERTIA_TOL * scale:
            shown = ", ".join(
                f"{e if abs(e) > INERTIA_TOL * scale else 0.0:.6g}" for e in eig[::-1]
            )
            raise self.err(
                key,
                f"the inertia matrix must be positive semidefinite, its "
                f"principal moments are {shown}",
            )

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

    def equilibria(
        self, coords: tuple[str, ...], extra: tuple[str, ...], inputs: tuple[str, ...]
    ) -> dict[str, dict[str, float]]:
        raw = self.mapping("equilibria", self.d.get("equilibria", {}))
        pnames = self.parameter_names()
        out = {}
        for ename, values in raw.items():
            key = f"equilibria.{ename}"
            if not isinstance(ename, str) or not IDENT.match(ename):
                raise self.err(key, f"{ename!r} is not a C identifier")
            values = self.mapping(
                key, values if values is not None else {}, set(coords) | set(extra) | set(inputs)
            )
            out[ename] = {n: self.number(v, f"{key}.{n}", names=pnames) for n, v in values.items()}
        return out
