"""How long `modelgen derive` takes (no C), side by side with sympy.physics.mechanics.

Run: python3 benchmarks/derive_time.py   (writes benchmarks/results/derive_time.md)

For each seed model: modelgen's load + derive + analyse + design, and the equivalent
LagrangesMethod derivation of M and the forcing with sympy.physics.mechanics (symbolic, same
bodies). Then an n-link planar pendulum on a cart, n = 1..4, both ways.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import sympy as sp
import sympy.physics.mechanics as me

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from timing import best_of  # noqa: E402

from modelgen.pipeline import build  # noqa: E402


def n_link_cart_yaml(n: int) -> str:
    """A cart with an n-link planar pendulum (absolute angles from upright), bodies form."""
    coords = ["x"] + [f"th{i}" for i in range(1, n + 1)]
    params = {"M": 0.5, "g": 9.81}
    lines = [f"name: cart{n}", f"coordinates: [{', '.join(coords)}]", "inputs: [f]",
             "parameters:"]
    for i in range(1, n + 1):
        params.update({f"m{i}": 0.2, f"l{i}": 0.15, f"L{i}": 0.3, f"J{i}": 0.0015})
    lines += [f"  {k}: {v}" for k, v in params.items()]
    lines += ["gravity: [0, -g]", "bodies:", "  cart:", "    mass: M", "    com: [x, 0]"]
    px, py = "x", "0"
    for i in range(1, n + 1):
        cx = f"{px} + l{i}*sin(th{i})"
        cy = f"{py} + l{i}*cos(th{i})"
        lines += [f"  link{i}:", f"    mass: m{i}", f"    com: [{cx}, {cy}]",
                  f"    inertia: J{i}", f"    angle: -th{i}"]
        px, py = f"{px} + L{i}*sin(th{i})", f"{py} + L{i}*cos(th{i})"
    up = ", ".join(f"th{i}: 0" for i in range(1, n + 1))
    lines += ["forces:", "  x: f", "equilibria:", f"  upright: {{x: 0, {up}}}",
              "control:", "  balance:", "    equilibrium: upright", "    method: lqr",
              f"    Q: [{', '.join(['1'] * (2 * n + 2))}]", "    R: 1"]
    return "\n".join(lines) + "\n"


def mechanics_n_link_cart(n: int) -> None:
    """The same n-link cart with LagrangesMethod."""
    t = me.dynamicsymbols._t
    q = me.dynamicsymbols(f"x th1:{n + 1}")
    f = sp.Symbol("f")
    Mc, g = sp.symbols("M g")
    N = me.ReferenceFrame("N")
    O = me.Point("O")
    O.set_vel(N, 0)
    cart = O.locatenew("C", q[0] * N.x)
    cart.set_vel(N, q[0].diff(t) * N.x)
    parts = [me.Particle("cart", cart, Mc)]
    loads = [(cart, f * N.x - Mc * g * N.y)]
    joint = cart
    for i in range(1, n + 1):
        m, l, L, J = sp.symbols(f"m{i} l{i} L{i} J{i}")
        frame = N.orientnew(f"B{i}", "Axis", (-q[i], N.z))
        frame.set_ang_vel(N, -q[i].diff(t) * N.z)
        com = joint.locatenew(f"G{i}", l * frame.y)
        com.v2pt_theory(joint, N, frame)
        parts.append(me.RigidBody(f"b{i}", com, frame, m, (me.inertia(frame, 0, 0, J), com)))
        loads.append((com, -m * g * N.y))
        nxt = joint.locatenew(f"P{i}", L * frame.y)
        nxt.v2pt_theory(joint, N, frame)
        joint = nxt
    lm = me.LagrangesMethod(me.Lagrangian(N, *parts), q, forcelist=loads, frame=N)
    lm.form_lagranges_equations()
    lm.mass_matrix, lm.forcing  # noqa: B018 - force evaluation


def mechanics_seed(name: str) -> None:
    """Seed models with mechanics: the pendubot (planar) and cart-pole."""
    t = me.dynamicsymbols._t
    N = me.ReferenceFrame("N")
    O = me.Point("O")
    O.set_vel(N, 0)
    if name == "cartpole":
        x, th = me.dynamicsymbols("x theta")
        Mc, m, l, J, b, g, f = sp.symbols("M m l I b g f")
        C = O.locatenew("C", x * N.x)
        C.set_vel(N, x.diff(t) * N.x)
        P = N.orientnew("P", "Axis", (-th, N.z))
        G = C.locatenew("G", l * P.y)
        G.v2pt_theory(C, N, P)
        parts = [me.Particle("c", C, Mc), me.RigidBody("p", G, P, m, (me.inertia(P, 0, 0, J), G))]
        loads = [(C, (f - b * x.diff(t)) * N.x - Mc * g * N.y), (G, -m * g * N.y)]
        q = [x, th]
    elif name == "furuta":
        th1, th2 = me.dynamicsymbols("theta1 theta2")
        m1, m2, l1, l2, L1, j1, j2, g = sp.symbols("m1 m2 l1 l2 L1 j1 j2 g")
        A = N.orientnew("A", "Axis", (th1, N.z))
        Pf = A.orientnew("P", "Axis", (th2, A.x))
        G1 = O.locatenew("G1", l1 * A.x)
        G1.v2pt_theory(O, N, A)
        J = O.locatenew("J", L1 * A.x)
        J.v2pt_theory(O, N, A)
        G2 = J.locatenew("G2", -l2 * Pf.z)
        G2.v2pt_theory(J, N, Pf)
        parts = [me.RigidBody("a", G1, A, m1, (me.inertia(A, 0, j1, j1), G1)),
                 me.RigidBody("p", G2, Pf, m2, (me.inertia(Pf, j2, j2, 0), G2))]
        loads = [(G1, -m1 * g * N.z), (G2, -m2 * g * N.z)]
        q = [th1, th2]
    else:
        th1, th2 = me.dynamicsymbols("theta1 theta2")
        m1, m2, l1, l2, L1, I1, I2, g, tau = sp.symbols("m1 m2 l1 l2 L1 I1 I2 g tau")
        A = N.orientnew("A", "Axis", (th1, N.z))
        Bf = A.orientnew("B", "Axis", (th2, N.z))
        G1 = O.locatenew("G1", l1 * A.x)
        G1.v2pt_theory(O, N, A)
        E = O.locatenew("E", L1 * A.x)
        E.v2pt_theory(O, N, A)
        G2 = E.locatenew("G2", l2 * Bf.x)
        G2.v2pt_theory(E, N, Bf)
        parts = [me.RigidBody("l1", G1, A, m1, (me.inertia(A, 0, 0, I1), G1)),
                 me.RigidBody("l2", G2, Bf, m2, (me.inertia(Bf, 0, 0, I2), G2))]
        loads = [(G1, -m1 * g * N.y), (G2, -m2 * g * N.y), (A, tau * N.z)]
        q = [th1, th2]
    lm = me.LagrangesMethod(me.Lagrangian(N, *parts), q, forcelist=loads, frame=N)
    lm.form_lagranges_equations()
    lm.mass_matrix, lm.forcing  # noqa: B018


def main() -> None:
    rows = ["| model | modelgen derive (load, derive, analyse, design) [s] | "
            "sympy.physics.mechanics (M, forcing only) [s] |", "|---|---|---|"]
    for name in ("pendubot", "pendubot_report", "cartpole", "furuta"):
        tm = best_of(lambda name=name: build(ROOT / "models" / f"{name}.yaml"))
        ref = best_of(lambda name=name: mechanics_seed(name)) if name != "pendubot_report" else None
        rows.append(f"| {name} | {tm:.2f} | {'-' if ref is None else f'{ref:.2f}'} |")
        print(rows[-1], flush=True)
    rows += ["", "| n-link pendulum on a cart | modelgen [s] | sympy.physics.mechanics [s] |",
             "|---|---|---|"]
    with tempfile.TemporaryDirectory() as tmp:
        for n in range(1, 5):
            path = Path(tmp) / f"cart{n}.yaml"
            path.write_text(n_link_cart_yaml(n))
            tm = best_of(lambda path=path: build(path), repeat=1)
            ref = best_of(lambda n=n: mechanics_n_link_cart(n), repeat=1)
            rows.append(f"| n = {n} | {tm:.2f} | {ref:.2f} |")
            print(rows[-1], flush=True)
    out = ROOT / "benchmarks" / "results" / "derive_time.md"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("# derive time (best of 3 for seeds, 1 run for n-link; 2-core machine)\n\n"
                   + "\n".join(rows) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
