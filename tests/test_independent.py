"""modelgen's derivation against an independent one (sympy.physics.mechanics).

For every model file in ``tests/models/`` (written to MODEL_FORMAT.md, none a seed system):

* the independent derivation of ``tests/independent.py`` (frames, points, rigid bodies,
  particles; gravity and every other load applied as a force or torque; LagrangesMethod or
  KanesMethod) is itself checked against textbook hand formulas;
* modelgen's ``M``, ``h``, ``B``, extra-state rates and total energy are compared numerically
  with it at 20 random states (rtol = atol = 1e-10);
* the linearisation at the equilibria is checked against closed forms where they exist.

Nothing is skipped when ``modelgen.dynamics.mechanics`` is missing: those tests simply error.
"""

from __future__ import annotations

import functools
import sys
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
import yaml

sys.path.insert(0, str(Path(__file__).parent))
import independent as indep  # noqa: E402
from independent import MODELS, S  # noqa: E402

NAMES = list(indep.BUILDERS)
N_SAMPLES = 20
TOL = dict(rtol=1e-10, atol=1e-10)


# --------------------------------------------------------------------------- cached builders
@functools.cache
def independent(name):
    return indep.BUILDERS[name]()


@functools.cache
def independent_numeric(name):
    return indep.numeric(independent(name))


@functools.cache
def derived(name):
    from modelgen.dynamics.mechanics import derive
    from modelgen.model.load import load_model

    spec = load_model(MODELS / f"{name}.yaml")
    return spec, derive(spec)


def raw_yaml(name):
    return yaml.safe_load((MODELS / f"{name}.yaml").read_text())


def sample_states(name, n=N_SAMPLES, seed=1234):
    """Random (q, qd, z, u) values, as dicts name -> float."""
    ind = independent(name)
    rng = np.random.default_rng(seed + sum(map(ord, name)))
    out = []
    for _ in range(n):
        d = {}
        for q in ind.q:
            d[q] = rng.uniform(-1.0, 1.0) if q == "x" else rng.uniform(-np.pi, np.pi)
        for qd in ind.qd:
            d[qd] = rng.uniform(-6.0, 6.0)
        for z in ind.z:
            d[z] = rng.uniform(-2.0, 2.0)
        for u in ind.u:
            d[u] = rng.uniform(-3.0, 3.0)
        out.append(d)
    return out


def _by_name(f, syms):
    return lambda d: np.array(f(*[d[s_.name] for s_ in syms]), float)


def _model_callables(name):
    """modelgen's M, h, B, zdot, energy with its parameter values, as callables of a dict."""
    _, dm = derived(name)
    pv = dict(dm.params)
    syms = list(dm.q) + list(dm.qd) + list(dm.z) + list(dm.u)
    allowed = set(syms) | set(pv)
    out = {}
    for key in ("M", "h", "B", "zdot", "energy"):
        e = getattr(dm, key)
        if e is None:
            out[key] = None
            continue
        e = sp.sympify(e)
        extra = e.free_symbols - allowed
        assert not extra, f"{name}: dm.{key} has undeclared symbols {extra}"
        out[key] = _by_name(sp.lambdify(syms, e.subs(pv), "numpy"), syms)
    return out


model_callables = functools.cache(_model_callables)


def _ind_eval(name, key, d):
    fns, args = independent_numeric(name)
    return np.array(fns[key](*[d[a.name] for a in args]), float)


# --------------------------------------------------------------------------- hand formulas
def hand(name):
    """Textbook equations written out by hand: M, h, B, zdot (third derivation)."""
    s = S
    if name == "acrobot":  # Spong, angles from the downward vertical, theta2 relative
        m1, m2, l1, l2, lc1, lc2, b1, b2, g = (s(n) for n in "m1 m2 l1 l2 lc1 lc2 b1 b2 g".split())
        q1, q2, w1, w2 = s("theta1"), s("theta2"), s("theta1_dot"), s("theta2_dot")
        I1, I2 = m1 * l1**2 / 12, m2 * l2**2 / 12
        d11 = m1 * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * sp.cos(q2)) + I1 + I2
        d12 = m2 * (lc2**2 + l1 * lc2 * sp.cos(q2)) + I2
        d22 = m2 * lc2**2 + I2
        hh = m2 * l1 * lc2 * sp.sin(q2)
        ph1 = (m1 * lc1 + m2 * l1) * g * sp.sin(q1) + m2 * lc2 * g * sp.sin(q1 + q2)
        ph2 = m2 * lc2 * g * sp.sin(q1 + q2)
        M = sp.Matrix([[d11, d12], [d12, d22]])
        h = sp.Matrix([-hh * (2 * w1 * w2 + w2**2) + ph1 + b1 * w1, hh * w1**2 + ph2 + b2 * w2])
        return M, h, sp.Matrix([[0], [1]]), sp.zeros(0, 1)
    if name == "reaction_wheel":
        mp, lp, Jp, mw, lw, Iw, bp, bw, g = (s(n) for n in "mp lp Jp mw lw Iw bp bw g".split())
        th, wt, wp = s("theta"), s("theta_dot"), s("phi_dot")
        M = sp.diag(Jp + mp * lp**2 + mw * lw**2, Iw)
        h = sp.Matrix(
            [(mp * lp + mw * lw) * g * sp.sin(th) + bp * wt - bw * (wp - wt), bw * (wp - wt)]
        )
        return M, h, sp.Matrix([[-1], [1]]), sp.zeros(0, 1)
    if name == "weird_names":
        I_, E_, N_, S_, beta, gamma = (s(n) for n in "I E N S beta gamma".split())
        th, xd, wd = s("theta"), s("x_dot"), s("theta_dot")
        M = sp.Matrix([[N_ + S_, S_ * E_ * sp.cos(th)], [S_ * E_ * sp.cos(th), I_ + S_ * E_**2]])
        h = sp.Matrix([beta * xd - S_ * E_ * sp.sin(th) * wd**2, -S_ * gamma * E_ * sp.sin(th)])
        return M, h, sp.Matrix([[1], [0]]), sp.zeros(0, 1)
    if name == "explicit_pendulum":
        m, ell, c, g = (s(n) for n in "m l c g".split())
        th, wd = s("theta"), s("theta_dot")
        return (
            sp.Matrix([[m * ell**2]]),
            sp.Matrix([c * wd + m * g * ell * sp.sin(th)]),
            sp.Matrix([[1]]),
            sp.zeros(0, 1),
        )
    if name == "motor_pendulum":
        m, ell, J, mr, Jr, n, Kt, Ke, Ra, La, b, g = (
            s(k) for k in "m l J mr Jr n Kt Ke Ra La b g".split()
        )
        th, wd, i, V = s("theta"), s("theta_dot"), s("i"), s("V")
        return (
            sp.Matrix([[m * ell**2 + J + n**2 * Jr]]),
            sp.Matrix([b * wd + m * g * ell * sp.sin(th) - n * Kt * i]),
            sp.Matrix([[0]]),
            sp.Matrix([(V - Ra * i - Ke * n * wd) / La]),
        )
    if name == "double_cartpole":  # plain Euler-Lagrange from the COM positions, by hand
        mc, m1, m2, l1, lc1, lc2, J1, J2, bc, b1, b2, g = (
            s(k) for k in "mc m1 m2 l1 lc1 lc2 J1 J2 bc b1 b2 g".split()
        )
        t1, t2 = s("theta1"), s("theta2")
        xd, w1, w2 = s("x_dot"), s("theta1_dot"), s("theta2_dot")
        c1, s1, c2, s2 = sp.cos(t1), sp.sin(t1), sp.cos(t2), sp.sin(t2)
        a = m1 * lc1 + m2 * l1
        M = sp.Matrix(
            [
                [mc + m1 + m2, a * c1, m2 * lc2 * c2],
                [a * c1, J1 + m1 * lc1**2 + m2 * l1**2, m2 * l1 * lc2 * sp.cos(t1 - t2)],
                [m2 * lc2 * c2, m2 * l1 * lc2 * sp.cos(t1 - t2), J2 + m2 * lc2**2],
            ]
        )
        h = sp.Matrix(
            [
                -a * s1 * w1**2 - m2 * lc2 * s2 * w2**2 + bc * xd,
                m2 * l1 * lc2 * sp.sin(t1 - t2) * w2**2 - a * g * s1 + b1 * w1 - b2 * (w2 - w1),
                -m2 * l1 * lc2 * sp.sin(t1 - t2) * w1**2 - m2 * lc2 * g * s2 + b2 * (w2 - w1),
            ]
        )
        return M, h, sp.Matrix([[1], [0], [0]]), sp.zeros(0, 1)
    raise KeyError(name)


@pytest.mark.parametrize("name", NAMES)
def test_independent_matches_hand(name):
    """The mechanics derivation agrees with the hand formulas (symbolically)."""
    ind = independent(name)
    Mh, hh, Bh, zh = hand(name)
    # the acrobot's inertias are expressions of parameters: compare symbolically throughout
    for got, want, what in (
        (ind.M, Mh, "M"),
        (ind.h(), hh, "h"),
        (ind.B(), Bh, "B"),
        (ind.zdot, zh, "zdot"),
    ):
        assert got.shape == want.shape, (name, what)
        diff = sp.simplify(sp.expand_trig(sp.expand(got - want)))
        assert diff == sp.zeros(*want.shape), f"{name}: independent {what} vs hand: {diff}"


@pytest.mark.parametrize("name", NAMES)
def test_independent_mass_matrix_spd(name):
    for d in sample_states(name):
        M = _ind_eval(name, "M", d)
        assert np.allclose(M, M.T, **TOL)
        assert np.all(np.linalg.eigvalsh(M) > 0), (name, d)


# --------------------------------------------------------------------------- linearisation
def _eig_match(got, want, tol=1e-7):
    got, want = list(np.asarray(got, complex)), list(np.asarray(want, complex))
    assert len(got) == len(want), (got, want)
    for w in want:
        k = int(np.argmin([abs(g - w) for g in got]))
        assert abs(got[k] - w) <= tol * max(1.0, abs(w)), f"eigenvalue {w} not in {got}"
        got.pop(k)


def closed_form_eigs(name, eq):
    """Eigenvalues at an equilibrium from hand-derived characteristic polynomials."""
    p = indep.yaml_parameters(name)
    if name == "explicit_pendulum":
        z = p["c"] / (2 * p["m"] * p["l"] ** 2)
        w2 = p["g"] / p["l"]  # sqrt(g/l): natural frequency of the point-mass pendulum
        if eq == "upright":
            return [-z + np.sqrt(z**2 + w2), -z - np.sqrt(z**2 + w2)]
        return [-z + 1j * np.sqrt(w2 - z**2), -z - 1j * np.sqrt(w2 - z**2)]
    if name == "motor_pendulum":
        Jt = p["m"] * p["l"] ** 2 + p["J"] + p["n"] ** 2 * p["Jr"]
        k = p["m"] * p["g"] * p["l"] * (-1 if eq == "upright" else 1)
        # (Jt s^2 + b s + k)(La s + Ra) + n^2 Kt Ke s
        mech = np.poly1d([Jt, p["b"], k])
        elec = np.poly1d([p["La"], p["Ra"]])
        return (mech * elec + np.poly1d([p["n"] ** 2 * p["Kt"] * p["Ke"], 0])).roots
    if name == "reaction_wheel":
        Jt = p["Jp"] + p["mp"] * p["lp"] ** 2 + p["mw"] * p["lw"] ** 2
        k = (p["mp"] * p["lp"] + p["mw"] * p["lw"]) * p["g"] * (-1 if eq == "upright" else 1)
        bw, bp = p["bw"], p["bp"]
        # phi is cyclic: one eigenvalue 0; (Jt s^2 + (bp+bw) s + k)(Iw s + bw) - bw^2 s = 0
        poly = np.poly1d([Jt, bp + bw, k]) * np.poly1d([p["Iw"], bw]) - np.poly1d([bw**2, 0])
        return [0.0, *poly.roots]
    if name == "weird_names":
        N_, S_, E_, I_, beta, gamma = (p[k] for k in "N S E I beta gamma".split())
        sg = 1 if eq == "upright" else -1
        # det [[(N+S) s^2 + beta s, +-S E s^2], [+-S E s^2, (I + S E^2) s^2 - +-S gamma E]]
        cart = np.poly1d([N_ + S_, beta, 0])
        pole = np.poly1d([I_ + S_ * E_**2, 0, -sg * S_ * gamma * E_])
        poly = cart * pole - np.poly1d([(S_ * E_) ** 2, 0, 0, 0, 0])
        return poly.roots
    return None


def _ind_linear(name, eq_values):
    ind = independent(name)
    at = {S(k): v for k, v in ind.params.items()}
    for n in ind.q + ind.qd + ind.z + ind.u:
        at[S(n)] = eq_values.get(n, 0.0)
    sy = lambda names: [S(n) for n in names]  # noqa: E731
    return indep.linearise(
        ind.M, ind.h(), ind.B(), ind.zdot, sy(ind.q), sy(ind.qd), sy(ind.z), sy(ind.u), at
    )


def _dm_linear(name, eq):
    spec, dm = derived(name)
    vals = dict(spec.equilibria[eq])
    at = dict(dm.params)
    for s_ in list(dm.q) + list(dm.qd) + list(dm.z) + list(dm.u):
        at[s_] = float(vals.get(s_.name, 0.0))
    return indep.linearise(dm.M, dm.h, dm.B, dm.zdot, dm.q, dm.qd, dm.z, dm.u, at)


EXPECTED_EQUILIBRIA = {
    "acrobot": {"down": {}, "upright": {"theta1": np.pi}},
    "double_cartpole": {
        "upright": {},
        "down": {"theta1": np.pi, "theta2": np.pi},
        "folded": {"theta1": np.pi},
    },
    "reaction_wheel": {"down": {}, "upright": {"theta": np.pi}},
    "weird_names": {"upright": {}, "down": {"theta": np.pi}},
    "explicit_pendulum": {"down": {}, "upright": {"theta": np.pi}},
    "motor_pendulum": {"down": {}, "upright": {"theta": np.pi}},
}
UPRIGHT = {
    "acrobot": "upright",
    "double_cartpole": "upright",
    "reaction_wheel": "upright",
    "weird_names": "upright",
    "explicit_pendulum": "upright",
    "motor_pendulum": "upright",
}


def _check_upright_structure(name, A):
    ev = np.linalg.eigvals(A)
    cf = closed_form_eigs(name, "upright")
    # every upright equilibrium here is unstable: a real positive eigenvalue
    assert any(abs(e.imag) < 1e-9 and e.real > 1e-3 for e in ev), (name, ev)
    if cf is not None:
        _eig_match(ev, cf)
    if name in ("double_cartpole", "weird_names", "reaction_wheel"):  # a cyclic coordinate
        assert min(abs(ev)) < 1e-9, (name, ev)
    if name in ("acrobot", "double_cartpole"):  # both pendulum modes unstable upright
        assert sum(1 for e in ev if e.real > 1e-3) == 2, (name, ev)


def test_weird_names_is_the_reference_cartpole():
    """weird_names has the cart-pole parameters of REFERENCE.md sec. 2 (renamed): the
    independent linearisation reproduces its verified open-loop poles."""
    A, _ = _ind_linear("weird_names", {})
    _eig_match(np.round(np.linalg.eigvals(A), 4), [0, 5.6875, -5.7140, -0.1430], tol=1e-9)


@pytest.mark.parametrize("name", NAMES)
def test_independent_closed_form_eigenvalues(name):
    """The independent model's linearisations reproduce the hand characteristic polynomials."""
    for eq, vals in EXPECTED_EQUILIBRIA[name].items():
        A, _ = _ind_linear(name, vals)
        if eq == UPRIGHT[name]:
            _check_upright_structure(name, A)
        cf = closed_form_eigs(name, eq)
        if cf is not None:
            _eig_match(np.linalg.eigvals(A), cf)


# ------------------------------------------------------------------ modelgen vs independent
@pytest.mark.parametrize("name", NAMES)
def test_symbols_and_parameters(name):
    spec, dm = derived(name)
    ind = independent(name)
    raw = raw_yaml(name)
    assert [s_.name for s_ in dm.q] == list(ind.q)
    assert [s_.name for s_ in dm.qd] == list(ind.qd)
    assert [s_.name for s_ in dm.z] == list(ind.z)
    assert [s_.name for s_ in dm.u] == list(ind.u)
    for s_ in (*dm.q, *dm.qd, *dm.z, *dm.u):
        assert s_ == S(s_.name), f"{s_} is not Symbol({s_.name!r}, real=True)"
    order = raw.get("state_order", list(ind.q) + list(ind.qd) + list(ind.z))
    assert [s_.name for s_ in dm.states] == order
    assert {k.name: v for k, v in dm.params.items()} == pytest.approx(ind.params, rel=1e-15)
    assert set(k.name for k in dm.params) == set(ind.params)
    assert dm.M.shape == (len(ind.q),) * 2
    assert dm.h.shape == (len(ind.q), 1)
    assert dm.B.shape == (len(ind.q), len(ind.u))
    if ind.z:
        assert sp.Matrix(dm.zdot).shape == (len(ind.z), 1)
    else:  # an empty rate vector may come as 0x0 or 0x1
        assert len(sp.Matrix(dm.zdot)) == 0


@pytest.mark.parametrize("key", ["M", "h", "B"])
@pytest.mark.parametrize("name", NAMES)
def test_equations_match_independent(name, key):
    mc = model_callables(name)
    for d in sample_states(name):
        got = mc[key](d).reshape(_ind_eval(name, key, d).shape)
        want = _ind_eval(name, key, d)
        if not np.allclose(got, want, **TOL):
            raise AssertionError(
                f"{name}: {key} differs at state {d}:\nmodelgen    = {got.tolist()}\n"
                f"independent = {want.tolist()}\ndiff = {(got - want).tolist()}"
            )


@pytest.mark.parametrize("name", NAMES)
def test_full_dynamics_match_independent(name):
    """qdd from M qdd = B u - h, with random inputs, and the extra-state rates."""
    mc = model_callables(name)
    ind = independent(name)
    for d in sample_states(name):
        u = np.array([d[n] for n in ind.u])
        qdd_m = np.linalg.solve(
            mc["M"](d), mc["B"](d).reshape(len(ind.q), -1) @ u - mc["h"](d).reshape(-1)
        )
        qdd_i = np.linalg.solve(
            _ind_eval(name, "M", d),
            _ind_eval(name, "B", d) @ u - _ind_eval(name, "h", d).reshape(-1),
        )
        assert np.allclose(qdd_m, qdd_i, **TOL), (name, d, qdd_m, qdd_i)
        if ind.z:
            zm = mc["zdot"](d).reshape(-1)
            zi = _ind_eval(name, "zdot", d).reshape(-1)
            assert np.allclose(zm, zi, **TOL), (name, d, zm, zi)


@pytest.mark.parametrize("name", NAMES)
def test_energy_matches_independent(name):
    spec, _ = derived(name)
    mc = model_callables(name)
    states = sample_states(name)
    if spec.mechanics.kind == "equations":
        # The equations form gives no potential; if modelgen provides an energy anyway, it can
        # only be fixed up to a constant: compare differences to the first sample.
        if mc["energy"] is None:
            pytest.skip("equations form: modelgen provides no energy")
        ref_m, ref_i = mc["energy"](states[0]), _ind_eval(name, "E", states[0])
        for d in states[1:]:
            got, want = mc["energy"](d) - ref_m, _ind_eval(name, "E", d) - ref_i
            assert np.isclose(got, want, **TOL), (name, d, got, want)
        return
    for d in states:
        got, want = mc["energy"](d), _ind_eval(name, "E", d)
        assert np.isclose(got, want, **TOL), f"{name}: energy at {d}: modelgen {got}, indep {want}"


@pytest.mark.parametrize("name", NAMES)
def test_equilibria_values_and_residual(name):
    spec, dm = derived(name)
    mc = model_callables(name)
    ind = independent(name)
    assert set(spec.equilibria) == set(EXPECTED_EQUILIBRIA[name])
    for eq, want in EXPECTED_EQUILIBRIA[name].items():
        vals = spec.equilibria[eq]
        for q in ind.q:
            assert float(vals.get(q, 0.0)) == pytest.approx(want.get(q, 0.0), abs=1e-15), (eq, q)
        d = {n: float(vals.get(n, 0.0)) for n in ind.q + ind.qd + ind.z + ind.u}
        assert np.allclose(mc["h"](d), 0, atol=1e-12), (name, eq, mc["h"](d))
        if ind.z:
            assert np.allclose(mc["zdot"](d), 0, atol=1e-12), (name, eq)


@pytest.mark.parametrize("name", NAMES)
def test_linearisation(name):
    """modelgen's linearisation at every equilibrium equals the independent one; upright
    eigenvalue structure / closed form as expected."""
    spec, _ = derived(name)
    for eq, vals in EXPECTED_EQUILIBRIA[name].items():
        A_m, B_m = _dm_linear(name, eq)
        A_i, B_i = _ind_linear(name, vals)
        assert np.allclose(A_m, A_i, rtol=1e-9, atol=1e-9), (name, eq, A_m, A_i)
        assert np.allclose(B_m, B_i, rtol=1e-9, atol=1e-9), (name, eq, B_m, B_i)
        if eq == spec.control.balance.equilibrium:
            _check_upright_structure(name, A_m)
        cf = closed_form_eigs(name, eq)
        if cf is not None:
            _eig_match(np.linalg.eigvals(A_m), cf)


@pytest.mark.parametrize("name", NAMES)
def test_control_section(name):
    """The balance request is an LQR with a diagonal Q of the state dimension."""
    spec, dm = derived(name)
    bal = spec.control.balance
    n = len(dm.states)
    assert bal is not None and bal.method in ("lqr", "dlqr")
    Q = np.array(bal.Q, float)
    assert Q.shape == (n, n) and np.allclose(Q, np.diag(np.diag(Q)))
    assert np.array(bal.R, float).shape == (len(dm.u), len(dm.u))
    assert set(spec.control.limits) == {u.name for u in dm.u}


# ------------------------------------------------------------------ analysis and design
@functools.cache
def analysed(name):
    from modelgen.control.design import design
    from modelgen.dynamics.analysis import analyse
    from modelgen.dynamics.numeric import NumericModel

    spec, dm = derived(name)
    an = analyse(spec, dm, NumericModel(dm))
    return an, design(spec, an)


def _ind_linear_ordered(name, eq):
    ind = independent(name)
    raw = raw_yaml(name)
    order = raw.get("state_order", list(ind.q) + list(ind.qd) + list(ind.z))
    vals = EXPECTED_EQUILIBRIA[name][eq]
    at = {S(k): v for k, v in ind.params.items()}
    for n in ind.q + ind.qd + ind.z + ind.u:
        at[S(n)] = vals.get(n, 0.0)
    sy = lambda names: [S(n) for n in names]  # noqa: E731
    return indep.linearise(
        ind.M,
        ind.h(),
        ind.B(),
        ind.zdot,
        sy(ind.q),
        sy(ind.qd),
        sy(ind.z),
        sy(ind.u),
        at,
        order=sy(order),
    )


@pytest.mark.parametrize("name", NAMES)
def test_analysis_linearisations_match_independent(name):
    """modelgen.dynamics.analysis's A, B (in state order) at every equilibrium equal the
    independent ones."""
    an, _ = analysed(name)
    for eq in EXPECTED_EQUILIBRIA[name]:
        lin = an.linearizations[eq]
        A_i, B_i = _ind_linear_ordered(name, eq)
        assert np.allclose(lin.A, A_i, rtol=1e-9, atol=1e-9), (name, eq, lin.A, A_i)
        assert np.allclose(lin.B, B_i, rtol=1e-9, atol=1e-9), (name, eq, lin.B, B_i)


@pytest.mark.parametrize("name", NAMES)
def test_lqr_gain_matches_independent(name):
    """The balance LQR gain equals python-control's lqr on the independent linearisation."""
    import control

    _, des = analysed(name)
    raw = raw_yaml(name)["control"]["balance"]
    assert raw["method"] == "lqr"
    A_i, B_i = _ind_linear_ordered(name, raw["equilibrium"])
    Q = np.diag(np.array(raw["Q"], float))
    R = np.atleast_2d(np.array(raw["R"], float))
    K, _, _ = control.lqr(A_i, B_i, Q, R)
    assert np.allclose(des.balance.K, K, rtol=1e-6, atol=1e-8), (name, des.balance.K, K)
    assert np.all(np.linalg.eigvals(A_i - B_i @ des.balance.K).real < 0)
