"""Independent derivations of the test models in ``tests/models/`` with sympy.physics.mechanics.

Nothing here imports modelgen: each system is rebuilt from the physics the model file
describes (reference frames, points, rigid bodies and particles; gravity and all other loads
applied as forces and torques, not as a potential), and its equations of motion are formed
with ``LagrangesMethod`` or ``KanesMethod``. Parameter values are read from the YAML file with
PyYAML, not through modelgen's loader.

Each builder returns an :class:`Independent`: with ``M qdd = forcing(q, qd, z, u)``,
``zdot`` the rates of the extra states, and the kinetic and potential energies ``T``/``V``
(datum: the world origin of the model file, potential ``-m g . r``). All expressions are in
terms of ``sympy.Symbol(name, real=True)`` for every coordinate, velocity (``q_dot``), extra
state, input and parameter, i.e. the same symbols that modelgen uses.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import sympy as sp
import yaml
from sympy.physics.mechanics import (
    KanesMethod,
    LagrangesMethod,
    Lagrangian,
    Particle,
    Point,
    ReferenceFrame,
    RigidBody,
    dynamicsymbols,
    inertia,
)

MODELS = Path(__file__).parent / "models"


def S(name: str) -> sp.Symbol:  # noqa: N802
    return sp.Symbol(name, real=True)


def yaml_parameters(model: str) -> dict[str, float]:
    data = yaml.safe_load((MODELS / f"{model}.yaml").read_text())
    return {k: float(v) for k, v in data["parameters"].items()}


@dataclass
class Independent:
    name: str
    q: tuple[str, ...]
    u: tuple[str, ...]
    M: sp.Matrix
    forcing: sp.Matrix
    T: sp.Expr
    V: sp.Expr
    z: tuple[str, ...] = ()
    zdot: sp.Matrix = field(default_factory=lambda: sp.zeros(0, 1))
    params: dict[str, float] = field(default_factory=dict)

    @property
    def qd(self) -> tuple[str, ...]:
        return tuple(n + "_dot" for n in self.q)

    def h(self) -> sp.Matrix:
        return -self.forcing.subs({S(n): 0 for n in self.u})

    def B(self) -> sp.Matrix:
        return self.forcing.jacobian([S(n) for n in self.u])


def _to_model_symbols(exprs, qs, us=()):
    """Replace dynamicsymbols q(t), q'(t) (and Kane speeds u(t)) by model symbols."""
    t = dynamicsymbols._t
    rep = {}
    for qi in qs:
        name = qi.func.__name__
        rep[qi.diff(t)] = S(name + "_dot")
    for ui, qi in us:
        rep[ui] = S(qi.func.__name__ + "_dot")
    rep2 = {qi: S(qi.func.__name__) for qi in qs}
    out = []
    for e in exprs:
        e = sp.sympify(e)
        out.append(e.subs(rep).subs(rep2))
    return out


def _lagrange(bodies, loads, qs, frame):
    """LagrangesMethod with L = T only (gravity is in ``loads``)."""
    L = Lagrangian(frame, *bodies)
    lm = LagrangesMethod(L, qs, forcelist=loads, frame=frame)
    lm.form_lagranges_equations()
    return sp.Matrix(lm.mass_matrix), sp.Matrix(lm.forcing)


def _kane(bodies, loads, qs, frame):
    """KanesMethod with generalised speeds u_i = q_i'."""
    t = dynamicsymbols._t
    us = [dynamicsymbols(f"u_{qi.func.__name__}") for qi in qs]
    kd = [qi.diff(t) - ui for qi, ui in zip(qs, us, strict=True)]
    km = KanesMethod(frame, q_ind=qs, u_ind=us, kd_eqs=kd)
    km.kanes_equations(bodies, loads)
    M = sp.Matrix(km.mass_matrix)
    F = sp.Matrix(km.forcing)
    # forcing may still contain q' through kinematics: express via u
    F = F.subs({qi.diff(t): ui for qi, ui in zip(qs, us, strict=True)})
    return M, F, list(zip(us, qs, strict=True))


def _energies(frame, origin, up, g, bodies):
    T = sum(b.kinetic_energy(frame) for b in bodies)
    V = sum(b.mass * g * b.masscenter.pos_from(origin).dot(up) for b in bodies)
    return T, V


def _finish(name, q, u, M, F, T, V, qs, us=(), z=(), zdot=None):
    (M,) = _to_model_symbols([M], qs, us)
    (F,) = _to_model_symbols([F], qs, us)
    T, V = _to_model_symbols([T, V], qs, us)
    zd = sp.zeros(0, 1) if zdot is None else sp.Matrix(_to_model_symbols(list(zdot), qs, us))
    return Independent(
        name=name,
        q=q,
        u=u,
        M=sp.Matrix(M),
        forcing=sp.Matrix(F),
        T=sp.expand(T),
        V=sp.expand(V),
        z=z,
        zdot=zd,
        params=yaml_parameters(name),
    )


# ---------------------------------------------------------------------------------------------
# 1. Acrobot: theta1 from the downward vertical (absolute), theta2 relative; elbow motor.
def acrobot() -> Independent:
    th1, th2 = dynamicsymbols("theta1 theta2")
    m1, m2, l1, l2, lc1, lc2, b1, b2, g, tau = (
        S(n) for n in "m1 m2 l1 l2 lc1 lc2 b1 b2 g tau".split()
    )
    N = ReferenceFrame("N")
    A = N.orientnew("A", "Axis", (th1, N.z))
    B = A.orientnew("B", "Axis", (th2, A.z))
    O_ = Point("O")
    O_.set_vel(N, 0)
    # links hang along -A.y / -B.y when the angles are zero
    P1 = O_.locatenew("P1", -lc1 * A.y)
    P1.v2pt_theory(O_, N, A)
    El = O_.locatenew("El", -l1 * A.y)
    El.v2pt_theory(O_, N, A)
    P2 = El.locatenew("P2", -lc2 * B.y)
    P2.v2pt_theory(El, N, B)
    link1 = RigidBody("link1", P1, A, m1, (inertia(A, 0, 0, m1 * l1**2 / 12), P1))
    link2 = RigidBody("link2", P2, B, m2, (inertia(B, 0, 0, m2 * l2**2 / 12), P2))
    w_rel = B.ang_vel_in(N) - A.ang_vel_in(N)  # = theta2' N.z
    loads = [
        (P1, -m1 * g * N.y),
        (P2, -m2 * g * N.y),
        # elbow motor: +tau on link 2, reaction -tau on link 1
        (B, tau * N.z - b2 * w_rel),
        (A, -tau * N.z + b2 * w_rel - b1 * A.ang_vel_in(N)),
    ]
    M, F = _lagrange([link1, link2], loads, [th1, th2], N)
    T, V = _energies(N, O_, N.y, g, [link1, link2])
    return _finish("acrobot", ("theta1", "theta2"), ("tau",), M, F, T, V, [th1, th2])


# ---------------------------------------------------------------------------------------------
# 2. Double inverted pendulum on a cart (Kane): angles from the upward vertical, clockwise.
def double_cartpole() -> Independent:
    x, th1, th2 = dynamicsymbols("x theta1 theta2")
    mc, m1, m2, l1, lc1, lc2, J1, J2, bc, b1, b2, g, f = (
        S(n) for n in "mc m1 m2 l1 lc1 lc2 J1 J2 bc b1 b2 g f".split()
    )
    N = ReferenceFrame("N")
    Cf = N.orientnew("Cf", "Axis", (0, N.z))
    A = N.orientnew("A", "Axis", (-th1, N.z))  # A.y = sin(th1) N.x + cos(th1) N.y
    B = N.orientnew("B", "Axis", (-th2, N.z))
    O_ = Point("O")
    O_.set_vel(N, 0)
    C = O_.locatenew("C", x * N.x)
    C.set_vel(N, x.diff() * N.x)
    P1 = C.locatenew("P1", lc1 * A.y)
    P1.v2pt_theory(C, N, A)
    Jn = C.locatenew("Jn", l1 * A.y)
    Jn.v2pt_theory(C, N, A)
    P2 = Jn.locatenew("P2", lc2 * B.y)
    P2.v2pt_theory(Jn, N, B)
    cart = Particle("cart", C, mc)
    lower = RigidBody("lower", P1, A, m1, (inertia(A, 0, 0, J1), P1))
    upper = RigidBody("upper", P2, B, m2, (inertia(B, 0, 0, J2), P2))
    bodies = [cart, lower, upper]
    wA, wB, wC = A.ang_vel_in(N), B.ang_vel_in(N), Cf.ang_vel_in(N)
    loads = [
        (C, -mc * g * N.y + (f - bc * C.vel(N).dot(N.x)) * N.x),
        (P1, -m1 * g * N.y),
        (P2, -m2 * g * N.y),
        (A, -b1 * (wA - wC) + b2 * (wB - wA)),
        (B, -b2 * (wB - wA)),
    ]
    qs = [x, th1, th2]
    M, F, us = _kane(bodies, loads, qs, N)
    T, V = _energies(N, O_, N.y, g, bodies)
    T = T.subs({qi.diff(): ui for ui, qi in us})
    return _finish("double_cartpole", ("x", "theta1", "theta2"), ("f",), M, F, T, V, qs, us)


# ---------------------------------------------------------------------------------------------
# 3. Reaction-wheel pendulum (Kane): theta from downward vertical, phi absolute wheel angle.
def reaction_wheel() -> Independent:
    th, ph = dynamicsymbols("theta phi")
    mp, lp, Jp, mw, lw, Iw, bp, bw, g, tau = (S(n) for n in "mp lp Jp mw lw Iw bp bw g tau".split())
    N = ReferenceFrame("N")
    A = N.orientnew("A", "Axis", (th, N.z))
    W = N.orientnew("W", "Axis", (ph, N.z))
    O_ = Point("O")
    O_.set_vel(N, 0)
    Pp = O_.locatenew("Pp", -lp * A.y)
    Pp.v2pt_theory(O_, N, A)
    Pw = O_.locatenew("Pw", -lw * A.y)
    Pw.v2pt_theory(O_, N, A)
    pend = RigidBody("pendulum", Pp, A, mp, (inertia(A, 0, 0, Jp), Pp))
    wheel = RigidBody("wheel", Pw, W, mw, (inertia(W, 0, 0, Iw), Pw))
    w_rel = W.ang_vel_in(N) - A.ang_vel_in(N)
    loads = [
        (Pp, -mp * g * N.y),
        (Pw, -mw * g * N.y),
        (W, tau * N.z - bw * w_rel),
        (A, -tau * N.z + bw * w_rel - bp * A.ang_vel_in(N)),
    ]
    qs = [th, ph]
    M, F, us = _kane([pend, wheel], loads, qs, N)
    T, V = _energies(N, O_, N.y, g, [pend, wheel])
    T = T.subs({qi.diff(): ui for ui, qi in us})
    return _finish("reaction_wheel", ("theta", "phi"), ("tau",), M, F, T, V, qs, us)


# ---------------------------------------------------------------------------------------------
# 4. Cart-pole with parameters I, E, N, S, beta, gamma (theta from the upward vertical).
def weird_names() -> Independent:
    x, th = dynamicsymbols("x theta")
    I_, E_, N_, S_, beta, gamma, f = (S(n) for n in "I E N S beta gamma f".split())
    W = ReferenceFrame("W")
    A = W.orientnew("A", "Axis", (-th, W.z))
    O_ = Point("O")
    O_.set_vel(W, 0)
    C = O_.locatenew("C", x * W.x)
    C.set_vel(W, x.diff() * W.x)
    P = C.locatenew("P", E_ * A.y)
    P.v2pt_theory(C, W, A)
    cart = Particle("cart", C, N_)
    pole = RigidBody("pole", P, A, S_, (inertia(A, 0, 0, I_), P))
    loads = [
        (C, -N_ * gamma * W.y + (f - beta * x.diff()) * W.x),
        (P, -S_ * gamma * W.y),
    ]
    qs = [x, th]
    M, F = _lagrange([cart, pole], loads, qs, W)
    T, V = _energies(W, O_, W.y, gamma, [cart, pole])
    return _finish("weird_names", ("x", "theta"), ("f",), M, F, T, V, qs)


# ---------------------------------------------------------------------------------------------
# 5. Damped point-mass pendulum (theta from the downward vertical).
def explicit_pendulum() -> Independent:
    th = dynamicsymbols("theta")
    m, ell, c, g, tau = (S(n) for n in "m l c g tau".split())
    N = ReferenceFrame("N")
    A = N.orientnew("A", "Axis", (th, N.z))
    O_ = Point("O")
    O_.set_vel(N, 0)
    P = O_.locatenew("P", -ell * A.y)
    P.v2pt_theory(O_, N, A)
    bob = Particle("bob", P, m)
    loads = [(P, -m * g * N.y), (A, (tau - c * th.diff()) * N.z)]
    M, F = _lagrange([bob], loads, [th], N)
    T, V = _energies(N, O_, N.y, g, [bob])
    return _finish("explicit_pendulum", ("theta",), ("tau",), M, F, T, V, [th])


# ---------------------------------------------------------------------------------------------
# 6. Pendulum driven through a gearbox by a DC motor with current state i.
def motor_pendulum() -> Independent:
    th = dynamicsymbols("theta")
    m, ell, J, mr, Jr, n, Kt, Ke, Ra, La, b, g = (
        S(k) for k in "m l J mr Jr n Kt Ke Ra La b g".split()
    )
    i, V = S("i"), S("V")
    N = ReferenceFrame("N")
    A = N.orientnew("A", "Axis", (th, N.z))
    R = N.orientnew("R", "Axis", (n * th, N.z))  # rotor, geared
    O_ = Point("O")
    O_.set_vel(N, 0)
    P = O_.locatenew("P", -ell * A.y)
    P.v2pt_theory(O_, N, A)
    pend = RigidBody("pendulum", P, A, m, (inertia(A, 0, 0, J), P))
    rotor = RigidBody("rotor", O_, R, mr, (inertia(R, 0, 0, Jr), O_))
    w_rotor = R.ang_vel_in(N).dot(N.z)
    loads = [
        (P, -m * g * N.y),
        (O_, -mr * g * N.y),
        (R, Kt * i * N.z),  # motor torque on the rotor (stator is the ground)
        (A, -b * A.ang_vel_in(N)),  # pivot friction
    ]
    M, F = _lagrange([pend, rotor], loads, [th], N)
    T, Vp = _energies(N, O_, N.y, g, [pend, rotor])
    zdot = sp.Matrix([(V - Ra * i - Ke * w_rotor) / La])
    return _finish("motor_pendulum", ("theta",), ("V",), M, F, T, Vp, [th], z=("i",), zdot=zdot)


BUILDERS = {
    "acrobot": acrobot,
    "double_cartpole": double_cartpole,
    "reaction_wheel": reaction_wheel,
    "weird_names": weird_names,
    "explicit_pendulum": explicit_pendulum,
    "motor_pendulum": motor_pendulum,
}


# ---------------------------------------------------------------------------------------------
# Numeric helpers (no modelgen)
def numeric(ind: Independent):
    """Callables of (q, qd, z, u) -> M, h, B, zdot, T + V with the YAML parameter values."""
    pv = {S(k): v for k, v in ind.params.items()}
    args = [S(n) for n in ind.q + ind.qd + ind.z + ind.u]
    f = {
        "M": ind.M.subs(pv),
        "h": ind.h().subs(pv),
        "B": ind.B().subs(pv),
        "zdot": ind.zdot.subs(pv),
        "E": (ind.T + ind.V).subs(pv),
    }
    return {k: sp.lambdify(args, v, "numpy") for k, v in f.items()}, args


def linearise(M, h, B, zdot, q, qd, z, u, at: dict, order=None):
    """A, B of x' = f(x, u) at an equilibrium, for M(q) qdd + h = B u, z' = zdot.

    Uses qdd = 0 at the equilibrium, so d qdd/dx = -M^-1 dh/dx and d qdd/du = M^-1 B.
    State order default q, qd, z. ``at`` maps every symbol to its value (parameters included).
    """
    q, qd, z, u = list(q), list(qd), list(z), list(u)
    x = list(order) if order is not None else q + qd + z
    nq = len(q)
    M0 = np.array(sp.Matrix(M).subs(at).evalf(), dtype=float)
    dh = np.array(sp.Matrix(h).jacobian(x).subs(at).evalf(), dtype=float)
    B0 = np.array(sp.Matrix(B).subs(at).evalf(), dtype=float) if u else np.zeros((nq, 0))
    dhu = (
        np.array(sp.Matrix(h).jacobian(u).subs(at).evalf(), dtype=float) if u else np.zeros((nq, 0))
    )
    Minv = np.linalg.inv(M0)
    n = len(x)
    A = np.zeros((n, n))
    Bm = np.zeros((n, len(u)))
    for k, s in enumerate(x):
        if s in q:
            A[k, x.index(qd[q.index(s)])] = 1.0
        elif s in qd:
            j = qd.index(s)
            A[k] = -(Minv @ dh)[j]
            Bm[k] = (Minv @ (B0 - dhu))[j]
        else:
            j = z.index(s)
            zr = sp.Matrix(zdot)[j, 0]
            A[k] = np.array([float(sp.diff(zr, v).subs(at)) for v in x])
            Bm[k] = np.array([float(sp.diff(zr, v).subs(at)) for v in u])
    return A, Bm
