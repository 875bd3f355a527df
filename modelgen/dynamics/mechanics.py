"""ModelSpec -> DerivedModel: the Euler-Lagrange equations, symbolically.

``M(q) q_ddot + h(q, q_dot, z) = B(q) u`` and ``z_dot = f(q, q_dot, z, u)``, with parameters
still symbolic. No inverse of M is formed here: the forward dynamics and Jacobians are expressed
through the residual ``r = B u - h - M q_ddot`` (``q_ddot`` kept as symbols) so that consumers
solve ``M qdd = B u - h`` numerically, in Python or in C, for any number of coordinates.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import TypeAlias

import numpy as np
import sympy as sp

from ..model.spec import Body, Mechanics, ModelSpec
from ..model.sym import TIME, strip_distributions, symbol, velocity_name

Matrix: TypeAlias = sp.ImmutableMatrix


@dataclass(frozen=True)
class DerivedModel:
    """The symbolic equations of one model.

    Attributes
    ----------
    q, qd, qdd, z, u : tuple of Symbol
        Coordinates, velocities, accelerations, extra states, inputs.
    states : tuple of Symbol
        The state vector in the model's state order.
    params : dict Symbol -> float
        Parameter values (substitute with :meth:`numeric`).
    M, h, B : ImmutableMatrix
        NQ x NQ, NQ x 1, NQ x NU.
    zdot : ImmutableMatrix
        NZ x 1 rates of the extra states.
    kinetic, potential : Expr
        T and V; ``energy`` is their sum.
    outputs : ImmutableMatrix
        NY x 1 measured outputs.
    residual_jac_x : ImmutableMatrix
        d r/dx (NQ x NX) of r = B u - h - M qdd, qdd held fixed (d r/du is B).
    zdot_jac_x, zdot_jac_u : ImmutableMatrix
        d zdot/dx (NZ x NX), d zdot/du (NZ x NU).
    """

    name: str
    q: tuple[sp.Symbol, ...]
    qd: tuple[sp.Symbol, ...]
    qdd: tuple[sp.Symbol, ...]
    z: tuple[sp.Symbol, ...]
    u: tuple[sp.Symbol, ...]
    states: tuple[sp.Symbol, ...]
    params: Mapping[sp.Symbol, float]
    M: Matrix
    h: Matrix
    B: Matrix
    zdot: Matrix
    kinetic: sp.Expr
    potential: sp.Expr
    outputs: Matrix
    residual_jac_x: Matrix
    zdot_jac_x: Matrix
    zdot_jac_u: Matrix
    rotations: frozenset = frozenset()  # coordinates that turn a body (angle or rotation)

    @property
    def energy(self) -> sp.Expr:
        return self.kinetic + self.potential

    @property
    def nq(self) -> int:
        return len(self.q)

    @property
    def nx(self) -> int:
        return len(self.states)

    @property
    def nu(self) -> int:
        return len(self.u)

    def numeric(self, expr: sp.Basic) -> sp.Basic:
        """``expr`` with every parameter replaced by its value (an exact sympy Float)."""
        return expr.xreplace({s: sp.Float(v) for s, v in self.params.items()})

    def state_index(self, s: sp.Symbol | str) -> int:
        """The position of state ``s`` (its symbol or its name) in ``x``: the one state index
        map of the Python code."""
        try:
            return self._state_positions[s]
        except KeyError:
            names = ", ".join(map(str, self.states))
            raise KeyError(f"{s} is not a state; one of {names}") from None

    @cached_property
    def _state_positions(self) -> dict[sp.Symbol | str, int]:
        pos: dict[sp.Symbol | str, int] = {s: i for i, s in enumerate(self.states)}
        pos.update({str(s): i for i, s in enumerate(self.states)})
        return pos


def derive(spec: ModelSpec) -> DerivedModel:
    """Derive the equations of motion of ``spec``.

    Raises
    ------
    ModelError
        When the mechanics are not a proper Lagrangian system (T not quadratic in the
        velocities, forces not affine in the inputs, time in the mechanics).
    """
    q = tuple(symbol(n) for n in spec.coordinates)
    qd = tuple(symbol(velocity_name(n)) for n in spec.coordinates)
    # Dummies: a parameter may be called theta_ddot; the accelerations must never meet it
    qdd = tuple(sp.Dummy(n + "_ddot", real=True) for n in spec.coordinates)
    z = tuple(symbol(n) for n in spec.extra_states)
    u = tuple(symbol(n) for n in spec.inputs)
    t = symbol(TIME)
    mech = spec.mechanics
    src = spec.source

    if mech.kind == "bodies":
        M, V = _bodies_mass_and_potential(mech.bodies, spec.gravity, q)
        T = (sp.Matrix(qd).T * M * sp.Matrix(qd))[0] / 2
        h_free = _lagrange_bias(M, V, q, qd)
    elif mech.kind == "energies":
        T, V = mech.kinetic, mech.potential
        assert T is not None and V is not None  # the energies form sets both (model.load)
        if t in (T.free_symbols | V.free_symbols):
            raise src.error("kinetic", "time may not appear in the energies")
        if V.free_symbols & (set(qd) | set(u) | set(z)):
            raise src.error("potential", "V may depend on the coordinates and parameters only")
        M = sp.hessian(T, qd)
        if any(e.free_symbols & set(qd) for e in M):
            raise src.error("kinetic", "T must be quadratic in the velocities")
        M = M.applyfunc(sp.expand)
        h_free = _general_bias(T - V, q, qd)
    else:
        M = sp.Matrix(mech.mass_matrix)
        h_free = sp.Matrix(mech.bias)
        T = (sp.Matrix(qd).T * M * sp.Matrix(qd))[0] / 2
        V = _potential_from_bias(h_free, q, qd, set(z) | set(u) | {t})

    Q = sp.Matrix([spec.forces.get(n, sp.Integer(0)) for n in spec.coordinates])
    B = Q.jacobian(u) if u else sp.zeros(len(q), 0)
    for n, row in zip(spec.coordinates, B.tolist(), strict=True):
        if any(sp.diff(e, ui) != 0 for e in row for ui in u):
            raise src.error(f"forces.{n}", "forces must be affine in the inputs")
    Q0 = Q.subs({ui: 0 for ui in u})
    h = (h_free - Q0).applyfunc(strip_distributions)
    zdot = sp.Matrix([spec.extra_states[n] for n in spec.extra_states])

    names = {str(s): s for s in q + qd + z}
    states = tuple(names[n] for n in spec.state_order)
    r = sp.Matrix(B) * sp.Matrix(u) - h - M * sp.Matrix(qdd) if u else -h - M * sp.Matrix(qdd)
    jx = r.jacobian(states).applyfunc(strip_distributions)
    zjx = zdot.jacobian(states).applyfunc(strip_distributions) if z else sp.zeros(0, len(states))
    zju = zdot.jacobian(u).applyfunc(strip_distributions) if z and u else sp.zeros(len(z), len(u))

    return DerivedModel(
        name=spec.name,
        q=q,
        qd=qd,
        qdd=qdd,
        z=z,
        u=u,
        states=states,
        params={symbol(k): v for k, v in spec.parameters.items()},
        M=Matrix(M),
        h=Matrix(h),
        B=Matrix(B),
        zdot=Matrix(zdot),
        kinetic=T,
        potential=V,
        outputs=Matrix(spec.outputs),
        residual_jac_x=Matrix(jx),
        zdot_jac_x=Matrix(zjx),
        zdot_jac_u=Matrix(zju),
        rotations=frozenset(_rotation_coordinates(mech, q)),
    )


def _rotation_coordinates(mech: Mechanics, q: Sequence[sp.Symbol]) -> set[sp.Symbol]:
    """Coordinates in a body's angle or rotation: angles, whatever the equations say."""
    out: set[sp.Symbol] = set()
    for b in mech.bodies:
        exprs = [b.angle] if b.angle is not None else [a for _, a in (b.rotation or ())]
        for e in exprs:
            out |= e.free_symbols & set(q)
    return out


# -- bodies ----------------------------------------------------------------------------------
_AXES = {"x": 0, "y": 1, "z": 2}


def _rotation(axis: str, a: sp.Expr) -> sp.Matrix:
    c, s = sp.cos(a), sp.sin(a)
    return {
        "x": sp.Matrix([[1, 0, 0], [0, c, -s], [0, s, c]]),
        "y": sp.Matrix([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
        "z": sp.Matrix([[c, -s, 0], [s, c, 0], [0, 0, 1]]),
    }[axis]


def body_rotation(body: Body) -> sp.Matrix:
    """The body-to-world rotation of a spatial ``body``: its ``rotation`` applied left to right
    (the identity when it has none)."""
    R = sp.eye(3)
    for axis, a in body.rotation or ():
        R = R * _rotation(axis, a)
    return R


def angular_jacobian(body: Body, q: tuple[sp.Symbol, ...]) -> sp.Matrix:
    """J_w of ``body``: its angular velocity is ``J_w q_dot`` (in body axes for a spatial body,
    the scalar rate of its ``angle`` for a planar one)."""
    return _angular_jacobian(body, q)


def _angular_jacobian(body: Body, q: tuple[sp.Symbol, ...]) -> sp.Matrix:
    """J_w with omega (body axes for spatial, scalar for planar) = J_w q_dot."""
    if body.angle is not None:
        return sp.Matrix([body.angle]).jacobian(q)
    # omega_body = sum_i (R_{i+1} ... R_k)^T e_i  d(a_i)/dt
    J = sp.zeros(3, len(q))
    tail = sp.eye(3)
    for axis, a in reversed(body.rotation or ()):
        e = sp.zeros(3, 1)
        e[_AXES[axis]] = 1
        J += (tail.T * e) * sp.Matrix([a]).jacobian(q)
        tail = _rotation(axis, a) * tail
    return J


def _tidy(e: sp.Expr) -> sp.Expr:
    """Light, bounded simplification of one mass-matrix entry (sin^2 + cos^2, cos(a - b))."""
    e = sp.expand(e)
    if sp.count_ops(e) > 400:
        return e
    return sp.trigsimp(e)


def _bodies_mass_and_potential(
    bodies: Sequence[Body], gravity: Sequence[sp.Expr], q: tuple[sp.Symbol, ...]
) -> tuple[sp.Matrix, sp.Expr]:
    n = len(q)
    M = sp.zeros(n, n)
    V = sp.Integer(0)
    g = sp.Matrix(gravity)
    for b in bodies:
        p = sp.Matrix(b.com)
        Jv = p.jacobian(q)
        M += b.mass * Jv.T * Jv
        V -= b.mass * (g.T * p)[0]
        if b.inertia is not None:
            Jw = _angular_jacobian(b, q)
            inertia = b.inertia if isinstance(b.inertia, sp.MatrixBase) else sp.Matrix([b.inertia])
            M += Jw.T * sp.Matrix(inertia) * Jw
    return _symmetric(M, _tidy), sp.expand(V)


def _symmetric(M: sp.Matrix, f: Callable[[sp.Expr], sp.Expr]) -> sp.Matrix:
    """``f`` of each entry of the symmetric ``M``, computed on the upper triangle and mirrored
    (the lower triangle holds the same expressions: half the work)."""
    n = M.shape[0]
    out = sp.zeros(n, n)
    for i in range(n):
        for j in range(i, n):
            out[i, j] = out[j, i] = f(M[i, j])
    return out


def _lagrange_bias(
    M: sp.Matrix, V: sp.Expr, q: Sequence[sp.Symbol], qd: Sequence[sp.Symbol]
) -> sp.Matrix:
    """h = C(q, qd) qd + dV/dq from the Christoffel symbols of M."""
    n = len(q)
    dM = [M.diff(qk) for qk in q]
    h = sp.zeros(n, 1)
    for i in range(n):
        acc = sp.Integer(0)
        for j in range(n):
            for k in range(j, n):
                c = (dM[k][i, j] + dM[j][i, k] - dM[i][j, k]) / 2
                if j != k:
                    c = 2 * c
                if c != 0:
                    acc += c * qd[j] * qd[k]
        h[i] = sp.expand(acc) + sp.diff(V, q[i])
    return h


def _general_bias(L: sp.Expr, q: Sequence[sp.Symbol], qd: Sequence[sp.Symbol]) -> sp.Matrix:
    """h = d/dt(dL/dqd) - dL/dq without the M qdd term (T may have terms linear in qd)."""
    p = sp.Matrix([sp.diff(L, v) for v in qd])
    dLdq = sp.Matrix([sp.diff(L, c) for c in q])
    return (p.jacobian(q) * sp.Matrix(qd) - dLdq).applyfunc(sp.expand)


def _potential_from_bias(
    h: sp.Matrix, q: Sequence[sp.Symbol], qd: Sequence[sp.Symbol], dynamic: set[sp.Symbol]
) -> sp.Expr:
    """V(q) with dV/dq = h(q, 0), when that field is conservative; 0 otherwise.

    The equations form gives no energy; this recovers the gravity potential by a line
    integral from q = 0, after checking that the field's Jacobian is symmetric.
    """
    G = h.subs({v: 0 for v in qd})
    if any(e.free_symbols & dynamic for e in G):
        return sp.Integer(0)
    J = G.jacobian(q)
    rng = np.random.default_rng(0)
    syms = sorted(set().union(*(e.free_symbols for e in G)), key=str)
    for _ in range(3):
        vals = {s: float(rng.uniform(0.5, 1.5)) for s in syms}
        Jn = np.array(J.subs(vals).evalf(), dtype=float)
        if not np.allclose(Jn, Jn.T, atol=1e-9):
            return sp.Integer(0)
    s = sp.Dummy("s")
    integrand = sum(
        qi * gi.subs({c: s * c for c in q}, simultaneous=True) for qi, gi in zip(q, G, strict=True)
    )
    V = sp.integrate(sp.expand(integrand), (s, 0, 1), conds="none")
    if V.has(sp.Integral):
        return sp.Integer(0)
    return sp.expand(sp.cancel(sp.expand(V)))
