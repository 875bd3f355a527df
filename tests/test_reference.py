"""The documents' numbers (REFERENCE.md, **verified** ones) and analytic anchors.

Every printed number is compared to the digits it is printed with: ``|value - printed| <= half a
unit of the last printed digit``. The seed models are built once per session (``built`` fixture);
cart-pole and pendubot numbers are also read back from ``analysis.json`` written by the real
``modelgen derive`` (``derive_runs`` fixture), which also gives the byte-identity check.
"""

from __future__ import annotations

import json
import math
import re
import textwrap
from pathlib import Path

import numpy as np
import pytest

from modelgen.codegen.report import analysis_dict
from modelgen.pipeline import build

MODELS_DIR = Path(__file__).resolve().parent.parent / "models"

# --------------------------------------------------------------------------- helpers


def _rows(text: str) -> list[list[float]]:
    return [[float(v) for v in row.split()] for row in text.split(";")]


def assert_printed(actual, printed: str, decimals: int, what: str) -> None:
    """``actual`` (matrix or vector) equals ``printed`` ("a b; c d") to ``decimals`` places."""
    want = np.array(_rows(printed), dtype=float)
    got = np.asarray(actual, dtype=float).reshape(want.shape)
    tol = 0.5 * 10.0**-decimals + 1e-12
    bad = [
        (i, j, got[i, j], want[i, j])
        for i in range(want.shape[0])
        for j in range(want.shape[1])
        if abs(got[i, j] - want[i, j]) > tol
    ]
    assert not bad, (
        f"{what}: entries off the printed digits (row, col, got, printed): {bad}\n"
        f"got\n{np.array2string(got, precision=decimals + 3)}"
    )


def assert_eigenvalues(eigs, printed: list[str], decimals: int, what: str) -> None:
    """``eigs`` ([[re, im], ...]) are real and, as a set, equal ``printed`` to the digits."""
    eigs = np.asarray(eigs, dtype=float)
    assert np.all(np.abs(eigs[:, 1]) < 1e-9), f"{what}: expected real eigenvalues, got {eigs}"
    got = sorted(eigs[:, 0])
    want = sorted(float(p) for p in printed)
    tol = 0.5 * 10.0**-decimals + 1e-12
    ok = len(got) == len(want) and all(abs(a - b) <= tol for a, b in zip(got, want, strict=True))
    assert ok, f"{what}: eigenvalues {got} are not {want} to {decimals} decimals"


def write_model(tmp_path, name: str, text: str):
    path = tmp_path / f"{name}.yaml"
    path.write_text(textwrap.dedent(text))
    return path


def cli_analysis(derive_runs, label: str) -> dict:
    rc, stdout, stderr, folder = derive_runs[label]
    assert rc == 0, f"modelgen derive failed ({rc}): {stderr}"
    return json.loads((folder / "analysis.json").read_text())


@pytest.fixture(scope="module")
def analysis(built):
    """``analysis(name)``: analysis_dict of models/<name>.yaml, through JSON like the file."""
    return lambda name: json.loads(json.dumps(analysis_dict(built(name))))


# --------------------------------------------------------------------------- 1. Pendubot


def test_pendubot_report_appendix_model(analysis):
    """The appendix M taken literally reproduces the report's A, B and K."""
    d = analysis("pendubot_report")
    lin = d["linearization"]
    assert lin["equilibrium"] == "upright"
    assert d["states"] == ["theta1", "theta2", "theta1_dot", "theta2_dot"]
    A = np.array(lin["A"])
    assert_printed(A[:2], "0 0 1 0; 0 0 0 1", 9, "pendubot_report A rows 1-2")
    assert_printed(A[2:], "39.107 -24.354 0 0; -7.717 159.355 0 0", 3, "pendubot_report A rows 3-4")
    assert_printed(np.array(lin["B"]).T, "0 0 522.69 -1376.07", 2, "pendubot_report B")
    assert d["balance"]["method"] == "lqr"
    assert_printed(d["balance"]["K"], "-30.417 -26.454 -5.203 -2.748", 3, "pendubot_report K")


@pytest.mark.parametrize("source", ["python", "cli"])
def test_pendubot_physical_model(analysis, derive_runs, source):
    """The pendubot derived from its bodies (no spurious m2 L2^2): A, B and K."""
    d = analysis("pendubot") if source == "python" else cli_analysis(derive_runs, "pendubot")
    lin = d["linearization"]
    A = np.array(lin["A"])
    assert_printed(A[:2], "0 0 1 0; 0 0 0 1", 9, "pendubot A rows 1-2")
    assert_printed(A[2:], "68.152 -42.441 0 0; -84.184 206.974 0 0", 3, "pendubot A rows 3-4")
    assert_printed(np.array(lin["B"]).T, "0 0 910.90 -2398.10", 2, "pendubot B")


def _with_balance(text: str, doc: str) -> str:
    """A model file's text with its balance section replaced by ``doc``."""
    m = re.search(r"^  balance:\n(?:    .*\n)+", text, flags=re.M)
    assert m, "no balance section in the model file"
    return text[: m.start()] + doc + text[m.end() :]


def _with_document_balance(text: str) -> str:
    """models/pendubot.yaml with its balance section replaced by the document's design: a
    continuous LQR, Q = diag(20, 30, 5, 1), R = 3 (the shipped model runs a discrete LQR at its
    1 ms sample time instead; see its comments)."""
    return _with_balance(
        text,
        "  balance:\n    equilibrium: upright\n    method: lqr\n    Q: [20, 30, 5, 1]\n    R: 3\n",
    )


def test_pendubot_physical_model_document_K(tmp_path):
    """REFERENCE.md's K for the document's weights on the physical model, computed by the
    product's own design (load -> derive -> analysis -> design) from the shipped model's bodies
    and parameters, with only the balance section set to the document's."""
    path = tmp_path / "pendubot.yaml"
    path.write_text(_with_document_balance((MODELS_DIR / "pendubot.yaml").read_text()))
    b = build(path)
    d = json.loads(json.dumps(analysis_dict(b)))
    assert d["balance"]["method"] == "lqr"
    assert d["balance"]["Q"] == np.diag([20.0, 30, 5, 1]).tolist()
    assert d["balance"]["R"] == [[3.0]]
    assert_printed(d["balance"]["K"], "-30.310 -26.347 -5.190 -2.737", 3, "pendubot K")
    # the same plant as the shipped model (its A, B are checked above)
    shipped = build(MODELS_DIR / "pendubot.yaml")
    np.testing.assert_array_equal(
        b.analysis.linearizations["upright"].A, shipped.analysis.linearizations["upright"].A
    )
    np.testing.assert_array_equal(
        b.analysis.linearizations["upright"].B, shipped.analysis.linearizations["upright"].B
    )


# --------------------------------------------------------------------------- 2. Cart-pole


@pytest.mark.parametrize("source", ["python", "cli"])
def test_cartpole(analysis, derive_runs, source):
    d = analysis("cartpole") if source == "python" else cli_analysis(derive_runs, "cartpole_1")
    assert d["states"] == ["x", "x_dot", "theta", "theta_dot"]
    lin = d["linearization"]
    assert_printed(
        lin["A"],
        "0 1.0000 0 0; 0 -0.1695 -1.8102 0; 0 0 0 1.0000;0 0.4739 32.4946 0",
        4,
        "cart-pole A",
    )
    assert_printed(lin["B"], "0; 1.6946; 0; -4.7388", 4, "cart-pole B")
    assert_eigenvalues(
        lin["eigenvalues"], ["0", "5.6875", "-5.7140", "-0.1430"], 4, "cart-pole open-loop poles"
    )
    # sec. 2.6 of the thesis, printed for T = 10 ms (its text says 100 ms: a slip)
    disc = d["discrete"]
    assert disc["dt"] == 0.01
    assert_printed(
        disc["Ad"],
        "1.0000 0.0100 -0.0001 0; 0 0.9983 -0.0181 -0.0001;"
        "0 0 1.0016 0.0100; 0 0.0047 0.3251 1.0016",
        4,
        "cart-pole Phi",
    )
    assert_printed(disc["Bd"], "0.0001; 0.0169; -0.0002; -0.0474", 4, "cart-pole Gamma")
    assert (disc["controllability_rank"], disc["observability_rank"]) == (4, 4)
    assert d["balance"]["method"] == "dlqr"  # the thesis's K: test_cartpole_thesis_K
    pp = d["pole_placement"]
    assert_printed(pp["K"], "-13.4523 -10.6600 -42.3008 -7.8775", 4, "cart-pole Ackermann K*")
    assert pp["poles"] == [[0.95, 0.0]] * 4


def test_cartpole_thesis_K(tmp_path):
    """The thesis's discrete LQR, Q = diag(20, 0, 9, 0), R = 1 at T = 10 ms, by the product's own
    design on the shipped model's bodies and parameters, with only the balance weights set to
    the thesis's (models/cartpole.yaml weights the velocities for robustness; see its
    comments)."""
    path = tmp_path / "cartpole.yaml"
    path.write_text(
        _with_balance(
            (MODELS_DIR / "cartpole.yaml").read_text(),
            "  balance:\n    equilibrium: upright\n    method: dlqr\n"
            "    Q: [20, 0, 9, 0]\n    R: 1\n"
            "    poles: [0.95, 0.95, 0.95, 0.95]\n",
        )
    )
    d = json.loads(json.dumps(analysis_dict(build(path))))
    assert d["balance"]["method"] == "dlqr" and d["discrete"]["dt"] == 0.01
    assert_printed(
        d["balance"]["K"], "-4.1495 -3.9784 -24.6329 -4.4688", 4, "cart-pole discrete LQR K"
    )


def test_cartpole_phi_is_not_for_100ms(built):
    """The printed Phi is for 10 ms; at the 100 ms the text names, Phi(1,2) would be ~0.1."""
    import control

    lin = built("cartpole").analysis.linearization
    Ad = np.asarray(control.c2d(control.ss(lin.A, lin.B, lin.C, lin.D), 0.1).A)
    assert abs(Ad[0, 1] - 0.0100) > 0.05


# --------------------------------------------------------------------------- 3. Furuta


def test_furuta(analysis):
    d = analysis("furuta")
    assert d["states"] == ["theta1", "theta2", "theta1_dot", "theta2_dot", "i"]
    assert d["outputs"] == ["theta1", "theta2"]
    lin = d["linearization"]
    assert lin["equilibrium"] == "upright"
    assert_eigenvalues(
        lin["eigenvalues"],
        ["0", "-938.6037", "8.1438", "-8.4871", "-0.4125"],
        4,
        "Furuta eigenvalues at upright",
    )
    assert lin["controllability_rank"] == 5
    assert lin["observability_rank"] == 5
    disc = d["discrete"]
    assert disc["dt"] == pytest.approx(1 / 150, rel=1e-15)
    assert disc["controllability_rank"] == 5
    assert disc["observability_rank"] == 5
    assert lin["C"] == [[1.0, 0, 0, 0, 0], [0, 1.0, 0, 0, 0]]


# --------------------------------------------------------------------------- analytic anchors

PENDULUM_FORMS = {
    # theta = 0 hanging down; a point mass (or a rigid body with inertia I about its COM)
    "point_mass": """\
        bodies:
          bob:
            mass: m
            com: [l*sin(theta), -l*cos(theta)]
        """,
    "rigid_body": """\
        bodies:
          rod:
            mass: m
            com: [l*sin(theta), -l*cos(theta)]
            inertia: I
            angle: theta
        """,
    "energies": """\
        kinetic: 0.5*m*l**2*theta_dot**2
        potential: -m*g*l*cos(theta)
        """,
    "equations": """\
        mass_matrix: [[m*l**2]]
        bias: [m*g*l*sin(theta)]
        """,
}


@pytest.mark.parametrize("form", PENDULUM_FORMS)
def test_single_pendulum_eigenvalues(tmp_path, form):
    """+-sqrt(g/l_eff) upright, +-j sqrt(g/l_eff) hanging, l_eff = (I + m l^2)/(m l)."""
    m, length, inertia_com, g = 0.3, 0.4, 0.002, 9.81
    text = textwrap.dedent(f"""\
        name: pendulum
        coordinates: [theta]
        inputs: [u]
        parameters: {{m: {m}, l: {length}, I: {inertia_com}, g: {g}}}
        gravity: [0, -g]
        forces: {{theta: u}}
        equilibria:
          down: {{theta: 0}}
          upright: {{theta: pi}}
        """) + textwrap.dedent(PENDULUM_FORMS[form])
    b = build(write_model(tmp_path, "pendulum", text))
    inertia = m * length**2 + (inertia_com if form == "rigid_body" else 0.0)
    w = math.sqrt(m * g * length / inertia)
    lins = b.analysis.linearizations
    up = np.sort_complex(lins["upright"].eigenvalues)
    down = sorted(lins["down"].eigenvalues, key=lambda z: z.imag)
    np.testing.assert_allclose(up, [-w, w], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(down, [-1j * w, 1j * w], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(lins["upright"].A, [[0, 1], [w**2, 0]], rtol=1e-12)
    np.testing.assert_allclose(lins["upright"].B, [[0], [1 / inertia]], rtol=1e-12)


@pytest.mark.parametrize("q1, q2, r", [(1.0, 0.0, 1.0), (4.0, 1.0, 0.25), (10.0, 3.0, 2.0)])
def test_double_integrator_lqr(tmp_path, q1, q2, r):
    """x'' = u (m = 1): K = [sqrt(q1/r), sqrt(q2/r + 2 sqrt(q1/r))] for Q = diag(q1, q2), R = r."""
    text = f"""\
        name: double_integrator
        coordinates: [x]
        inputs: [u]
        parameters: {{m: 1}}
        gravity: [0, -9.81]
        bodies:
          cart: {{mass: m, com: [x, 0]}}
        forces: {{x: u}}
        equilibria:
          origin: {{x: 0}}
        control:
          balance: {{equilibrium: origin, method: lqr, Q: [{q1}, {q2}], R: {r}}}
        """
    b = build(write_model(tmp_path, "double_integrator", text))
    K = b.design.balance.K
    k1 = math.sqrt(q1 / r)
    k2 = math.sqrt(q2 / r + 2 * math.sqrt(q1 / r))
    np.testing.assert_allclose(K, [[k1, k2]], rtol=1e-9)
    # closed loop: s^2 + k2 s + k1
    np.testing.assert_allclose(
        np.sort_complex(b.design.balance.closed_loop_eigenvalues),
        np.sort_complex(np.roots([1, k2, k1])),
        rtol=1e-9,
        atol=1e-12,
    )


DOUBLE_INTEGRATOR = """\
    name: double_integrator
    coordinates: [x]
    inputs: [u]
    parameters: {m: 1}
    gravity: [0, -9.81]
    bodies:
      cart: {mass: m, com: [x, 0]}
    forces: {x: u}
    equilibria:
      origin: {x: 0}
    control:
"""


@pytest.mark.parametrize("q1, q2, r", [(1.0, 0.0, 1.0), (4.0, 1.0, 0.25), (10.0, 3.0, 2.0)])
def test_placed_gain_cost_to_go_is_the_riccati_solution(tmp_path, q1, q2, r):
    """Poles placed where the LQR puts them, with the LQR's Q and R: the placed gain's
    cost-to-go (a Lyapunov solution) is the closed-form Riccati S of x'' = u,
    S = [[b c / r, b], [b, c]] with b = sqrt(q1 r), c = sqrt(r (q2 + 2 b))."""
    b_, c_ = math.sqrt(q1 * r), 0.0
    c_ = math.sqrt(r * (q2 + 2 * b_))
    k1, k2 = b_ / r, c_ / r
    poles = np.roots([1, k2, k1])
    written = ", ".join(f"[{float(p.real)!r}, {float(p.imag)!r}]" for p in poles)
    text = DOUBLE_INTEGRATOR + (
        f"      balance: {{equilibrium: origin, method: place, "
        f"poles: [{written}], Q: [{q1}, {q2}], R: {r}}}\n"
    )
    g = build(write_model(tmp_path, "double_integrator", text)).design.balance
    np.testing.assert_allclose(g.K, [[k1, k2]], rtol=1e-9)
    np.testing.assert_allclose(g.S, [[b_ * c_ / r, b_], [b_, c_]], rtol=1e-9)


def test_unstable_placed_gain_has_no_cost_to_go(tmp_path):
    """Poles placed in the right half-plane with Q and R: refused at the poles (no finite
    cost-to-go), not a cost-to-go that is not one."""
    from modelgen.errors import ModelError

    text = DOUBLE_INTEGRATOR + (
        "      balance: {equilibrium: origin, method: place, poles: [1, -2], Q: [1, 1], R: 1}\n"
    )
    with pytest.raises(ModelError) as exc:
        build(write_model(tmp_path, "double_integrator", text))
    assert ": control.balance.poles: the placed loop is not stable" in str(exc.value)


def test_cost_without_a_cost_to_go_is_refused(tmp_path):
    """``cost`` in a switch of a placed gain without Q and R: one located error, not a cost
    read as 0 (which made ``cost < c`` always true)."""
    from modelgen.errors import ModelError

    text = (
        DOUBLE_INTEGRATOR
        + """\
      balance: {equilibrium: origin, method: place, poles: [-1, -2]}
      swingup: {law: expression, expression: {u: -x}}
      switch: {balance_when: cost < 1}
    """
    )
    with pytest.raises(ModelError) as exc:
        build(write_model(tmp_path, "double_integrator", text))
    assert "control.switch.balance_when" in exc.value.format()
    assert "cost" in exc.value.format()


def test_double_pendulum_conserves_energy(tmp_path):
    """Unforced double pendulum of rigid links, RK4 at 1e-4 s for 1 s: E constant to 1e-8."""
    p = dict(m1=1.0, m2=0.7, L1=0.5, l1=0.25, l2=0.3, I1=0.02, I2=0.01, g=9.81)
    text = """\
        name: double_pendulum
        coordinates: [a, b]
        inputs: [tau]
        parameters: {m1: 1.0, m2: 0.7, L1: 0.5, l1: 0.25, l2: 0.3, I1: 0.02, I2: 0.01, g: 9.81}
        gravity: [0, -g]
        bodies:
          link1:
            mass: m1
            com: [l1*sin(a), -l1*cos(a)]
            inertia: I1
            angle: a
          link2:
            mass: m2
            com: [L1*sin(a) + l2*sin(a + b), -L1*cos(a) - l2*cos(a + b)]
            inertia: I2
            angle: a + b
        forces: {a: tau}
        equilibria:
          down: {a: 0, b: 0}
        """
    num = build(write_model(tmp_path, "double_pendulum", text)).numeric
    x = np.array([1.2, -0.5, 0.0, 0.0])
    u = np.zeros(1)
    E0 = num.energy(x)
    # at rest the energy is the potential, by hand
    V0 = -p["g"] * (
        p["m1"] * p["l1"] * math.cos(1.2)
        + p["m2"] * (p["L1"] * math.cos(1.2) + p["l2"] * math.cos(0.7))
    )
    assert E0 == pytest.approx(V0, rel=1e-12)
    drift = 0.0
    for k in range(10_000):
        x = num.rk4_step(x, u, 1e-4)
        if k % 50 == 49:
            drift = max(drift, abs(num.energy(x) - E0))
    assert drift <= 1e-8 * abs(E0), f"energy drift {drift:.3g} (E0 = {E0:.6g})"
    assert np.max(np.abs(x[2:])) > 1.0, "the pendulum hardly moved: the test proves nothing"


def test_model_without_inputs_builds(tmp_path):
    """``inputs`` is optional; an unforced model derives (B has no columns)."""
    text = """\
        name: free_pendulum
        coordinates: [theta]
        parameters: {m: 1, l: 1, g: 9.81}
        gravity: [0, -g]
        bodies:
          bob: {mass: m, com: [l*sin(theta), -l*cos(theta)]}
        equilibria:
          down: {theta: 0}
        """
    b = build(write_model(tmp_path, "free_pendulum", text))
    assert b.analysis.linearization.B.shape == (2, 0)


def _finite_difference_jacobian(num, x, u, eps=1e-6):
    cols = [
        (num.dynamics(x + eps * e, u) - num.dynamics(x - eps * e, u)) / (2 * eps)
        for e in np.eye(len(x))
    ]
    return np.column_stack(cols)


@pytest.mark.parametrize("name", ["pendubot", "pendubot_report", "cartpole", "furuta"])
def test_jacobian_matches_finite_differences(built, name):
    """The exact Jacobian away from any equilibrium, against central differences."""
    num = built(name).numeric
    rng = np.random.default_rng(7)
    x = rng.uniform(-1, 1, num.nx)
    u = rng.uniform(-0.5, 0.5, num.nu)
    A, _ = num.jacobian(x, u)
    np.testing.assert_allclose(A, _finite_difference_jacobian(num, x, u), rtol=1e-6, atol=1e-5)


def test_parameter_named_like_an_acceleration(tmp_path):
    """A parameter ``theta_ddot`` is either refused or harmless; it must not change A."""
    from modelgen.errors import ModelError

    text = (MODELS_DIR / "cartpole.yaml").read_text()
    text = text.replace("  g: 9.81\n", "  g: 9.81\n  theta_ddot: 5\n", 1)
    try:
        num = build(write_model(tmp_path, "cartpole", text)).numeric
    except ModelError as exc:
        assert exc.key == "parameters.theta_ddot"
        return
    x, u = np.array([0.1, 0.3, 0.7, -1.2]), np.array([0.5])
    A, _ = num.jacobian(x, u)
    np.testing.assert_allclose(A, _finite_difference_jacobian(num, x, u), rtol=1e-6, atol=1e-5)


# --------------------------------------------------------------------------- analysis.json


def _is_matrix(v, rows: int, cols: int) -> bool:
    return (
        isinstance(v, list)
        and len(v) == rows
        and all(isinstance(r, list) and len(r) == cols for r in v)
        and all(isinstance(x, float | int) and not isinstance(x, bool) for r in v for x in r)
    )


def _is_eigenvalues(v, n: int) -> bool:
    return _is_matrix(v, n, 2)


def test_analysis_json_keys(derive_runs):
    """Every key INTERFACES.md promises, with the promised shapes (cart-pole has them all)."""
    d = cli_analysis(derive_runs, "cartpole_1")
    nx, nu, ny = 4, 1, 2
    for key in (
        "name",
        "states",
        "inputs",
        "outputs",
        "parameters",
        "equilibria",
        "linearization",
        "discrete",
        "balance",
        "pole_placement",
    ):
        assert key in d, f"analysis.json lacks {key!r}"
    assert d["name"] == "cartpole"
    assert d["states"] == ["x", "x_dot", "theta", "theta_dot"]
    assert d["inputs"] == ["f"]
    assert d["outputs"] == ["x", "theta"]
    assert d["parameters"] == {"M": 0.463, "m": 0.236, "l": 0.165, "I": 0.0075, "b": 0.1, "g": 9.81}
    assert d["equilibria"]["upright"] == {"x": 0.0, "x_dot": 0.0, "theta": 0.0, "theta_dot": 0.0}
    assert d["equilibria"]["down"]["theta"] == pytest.approx(math.pi, rel=1e-15)

    lin = d["linearization"]
    assert set(lin) >= {
        "equilibrium",
        "A",
        "B",
        "C",
        "D",
        "eigenvalues",
        "controllability_rank",
        "observability_rank",
    }
    assert lin["equilibrium"] == "upright"
    assert _is_matrix(lin["A"], nx, nx) and _is_matrix(lin["B"], nx, nu)
    assert _is_matrix(lin["C"], ny, nx) and _is_matrix(lin["D"], ny, nu)
    assert _is_eigenvalues(lin["eigenvalues"], nx)
    assert lin["C"] == [[1, 0, 0, 0], [0, 0, 1, 0]] and lin["D"] == [[0], [0]]
    assert isinstance(lin["controllability_rank"], int)
    assert isinstance(lin["observability_rank"], int)

    disc = d["discrete"]
    assert set(disc) >= {"dt", "Ad", "Bd", "controllability_rank", "observability_rank"}
    assert _is_matrix(disc["Ad"], nx, nx) and _is_matrix(disc["Bd"], nx, nu)

    bal = d["balance"]
    assert set(bal) >= {"method", "K", "Q", "R", "closed_loop_eigenvalues"}
    assert _is_matrix(bal["K"], nu, nx)
    assert bal["Q"] == np.diag([20.0, 30, 9, 3]).tolist() and bal["R"] == [[0.5]]  # the file's
    assert _is_eigenvalues(bal["closed_loop_eigenvalues"], nx)
    # u = -K (x - x_eq): the closed loop of the discrete design is Ad - Bd K
    cl = np.linalg.eigvals(np.array(disc["Ad"]) - np.array(disc["Bd"]) @ np.array(bal["K"]))
    want = np.array(bal["closed_loop_eigenvalues"])
    np.testing.assert_allclose(
        np.sort_complex(cl), np.sort_complex(want[:, 0] + 1j * want[:, 1]), atol=1e-9
    )
    assert np.all(np.abs(cl) < 1)

    pp = d["pole_placement"]
    assert set(pp) >= {"poles", "K"}
    assert _is_matrix(pp["K"], nu, nx) and _is_eigenvalues(pp["poles"], nx)


def test_derive_twice_is_byte_identical(derive_runs, built):
    """Two runs of ``modelgen derive`` (fresh processes, fresh folders) write the same bytes."""
    first, second = derive_runs["cartpole_1"][3], derive_runs["cartpole_2"][3]
    for run in ("cartpole_1", "cartpole_2"):
        assert derive_runs[run][0] == 0, derive_runs[run][2]
    files = sorted(p.name for p in first.iterdir())
    assert "analysis.json" in files and "report.md" in files
    assert sorted(p.name for p in second.iterdir()) == files
    for name in files:
        assert (first / name).read_bytes() == (second / name).read_bytes(), f"{name} differs"
    # and the file is the analysis of the same model built in this process
    assert json.loads((first / "analysis.json").read_text()) == json.loads(
        json.dumps(analysis_dict(built("cartpole")))
    )
