"""The generated controller is safe for any input.

Random, huge, tiny, subnormal, NaN and infinite states (and times) go into the generated C
controller (through cffi, double and float) and into ``PyController``: the output is always
finite and within the limits; a state that is not finite or beyond its bound gives FAULT with
u = 0 saturated; the modes agree. Two models made here carry state-dependent denominators (the
seed laws have none): a collocated PFL on the 3-coordinate double cart-pole (1 / det M_rr and
the PFL's beta, found in the sympy expressions) and an expression law dividing by cos(theta),
which vanishes at theta = pi/2 and must give FAULT there, not a division by zero; the latter
declares an asymmetric travel of its cart, which bounds x (and only x) instead of the default.
"""

from __future__ import annotations

import functools
import zlib
from pathlib import Path

import numpy as np
import pytest
from helpers_c import ROOT, SEED_MODELS, built, c_model, model_id

from modelgen.control.reference import Mode, PyController

# the whole file is in the slow tier (docs/development.md#tests)
pytestmark = pytest.mark.slow

N_RANDOM = 150


def _write(tmp: Path, name: str, text: str) -> Path:
    p = tmp / f"{name}.yaml"
    p.write_text(text)
    return p


@functools.cache
def guarded_models() -> tuple[Path, ...]:
    """Models whose laws divide by the state (written once per process)."""
    import tempfile

    tmp = Path(tempfile.mkdtemp(prefix="mg_safety_"))
    dcp = (ROOT / "tests" / "models" / "double_cartpole.yaml").read_text()
    dcp = (
        dcp.replace("name: double_cartpole", "name: dcp_pfl")
        + """  swingup:
    law: collocated_pfl_pd
    coordinate: x
    target: 0
    kp: 10
    kd: 5
  switch:
    balance_when: abs(wrap(theta1)) + abs(wrap(theta2)) < 0.3
"""
    )
    cp = (ROOT / "models" / "cartpole.yaml").read_text().replace("name: cartpole", "name: cp_div")
    cp = (
        cp[: cp.index("  swingup:")]
        + """  swingup:
    law: expression
    expression: {f: 0.1*sin(theta)/cos(theta) - 2*x}
  switch:
    balance_when: abs(wrap(theta)) < 0.5
travel: {x: [-0.4, 0.6]}
"""
    )
    return (_write(tmp, "dcp_pfl", dcp), _write(tmp, "cp_div", cp))


def _models():
    return [pytest.param(p, id=model_id(p)) for p in SEED_MODELS] + [
        pytest.param("dcp_pfl", id="dcp_pfl"),
        pytest.param("cp_div", id="cp_div"),
    ]


def _path(p) -> Path:
    if isinstance(p, Path):
        return p
    return {q.stem: q for q in guarded_models()}[p]


def _laws(path: Path):
    b = built(path)
    return b.laws


def hostile_states(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(states, times): random near the box of the motion, then huge, tiny, NaN and inf."""
    b = built(path)
    nx = b.derived.nx
    laws = _laws(path)
    rng = np.random.default_rng(zlib.crc32(path.stem.encode()))
    rows = [rng.uniform(-4, 4, size=(N_RANDOM, nx))]
    scale = 10.0 ** rng.uniform(-320, 308, size=(N_RANDOM, nx))
    rows.append(rng.choice([-1.0, 1.0], size=(N_RANDOM, nx)) * scale)  # any magnitude
    rows.append(rng.uniform(laws.x_min, laws.x_max, size=(N_RANDOM, nx)))  # within bounds
    specials = np.array(
        [np.nan, np.inf, -np.inf, 0.0, -0.0, 5e-324, -1e-310, 1e-30, 1e300, -1e300, 3.4e38, 1e-45]
    )
    mixed = rng.uniform(-3, 3, size=(N_RANDOM, nx))
    pos = rng.integers(0, nx, size=N_RANDOM)
    mixed[np.arange(N_RANDOM), pos] = rng.choice(specials, size=N_RANDOM)
    rows.append(mixed)
    edge = np.tile(np.zeros(nx), (4 * nx, 1))  # just inside and just beyond each bound
    for i in range(nx):
        edge[4 * i, i] = laws.x_max[i]
        edge[4 * i + 1, i] = np.nextafter(laws.x_max[i], np.inf)
        edge[4 * i + 2, i] = laws.x_min[i]
        edge[4 * i + 3, i] = np.nextafter(laws.x_min[i], -np.inf)
    rows.append(edge)
    x = np.vstack(rows)
    t = rng.choice([0.0, 0.37, 4.99, 5.0, 12.5, 1e9, np.nan, np.inf, -np.inf], size=len(x))
    return x, t


def _check_output(u, lo, hi, what):
    assert np.all(np.isfinite(u)), f"{what}: non-finite output {u}"
    assert np.all(u >= lo) and np.all(u <= hi), f"{what}: {u} outside [{lo}, {hi}]"


def test_travel_bounds_the_coordinate_in_c_and_python() -> None:
    """cp_div declares ``travel: {x: [-0.4, 0.6]}``: the controller accepts x within it and
    faults beyond either end, in the generated C and the Python reference alike."""
    path = _path("cp_div")
    b, laws = built(path), _laws(path)
    i = b.derived.state_index("x")
    assert (laws.x_min[i], laws.x_max[i]) == (-0.4, 0.6)
    others = [j for j in range(b.derived.nx) if j != i]
    assert np.all(laws.x_max[others] >= 1e3) and np.all(laws.x_min[others] <= -1e3)
    py, cc = PyController(b.derived, laws), c_model(path, "double").controller()
    for x, fault in ((0.59, False), (0.61, True), (-0.39, False), (-0.41, True)):
        state = np.zeros(b.derived.nx)
        state[i] = x
        for ctl in (py, cc):
            ctl.reset()
            assert (ctl.step(state, 0.0)[1] == Mode.FAULT) == fault, (ctl, x)


def _zero_saturated(lo, hi):
    return np.clip(np.zeros_like(lo), lo, hi)


@pytest.mark.parametrize("model", _models())
def test_double_agrees_with_python_and_is_safe(model) -> None:
    path = _path(model)
    b = built(path)
    laws = _laws(path)
    py = PyController(b.derived, laws)
    cc = c_model(path, "double").controller()
    lo, hi = laws.u_min, laws.u_max
    xs, ts = hostile_states(path)
    seen = set()
    for k, (x, t) in enumerate(zip(xs, ts, strict=True)):
        py.reset()
        cc.reset()
        u_p, m_p = py.step(x, t)
        u_c, m_c = cc.step(x, t)
        what = f"{model_id(path)} sample {k}: x = {x.tolist()}, t = {t}"
        assert m_c == m_p, f"{what}: mode C {m_c}, Python {m_p}"
        _check_output(u_c, lo, hi, what + " (C)")
        _check_output(u_p, lo, hi, what + " (Python)")
        np.testing.assert_allclose(
            u_c, u_p, rtol=1e-9, atol=1e-9 * (1 + np.abs(u_p).max()), err_msg=what
        )
        if not laws.state_within(x):
            assert m_c == Mode.FAULT, what
        if m_c == Mode.FAULT:
            assert np.array_equal(u_c, _zero_saturated(lo, hi)), what
        seen.add(m_c)
    assert Mode.FAULT in seen and len(seen) >= 2, f"only modes {seen}: the samples miss the laws"


@pytest.mark.parametrize("model", _models())
def test_float_is_safe_and_faults_where_python_does(model) -> None:
    path = _path(model)
    b = built(path)
    laws = _laws(path)
    py = PyController(b.derived, laws)
    cc = c_model(path, "float").controller()
    lo, hi = (
        laws.u_min.astype(np.float32).astype(float),  # the float build's limits
        laws.u_max.astype(np.float32).astype(float),
    )
    x_min, x_max = (  # the float build's state bounds (a travel of 0.6 m is not a float)
        laws.x_min.astype(np.float32).astype(float),
        laws.x_max.astype(np.float32).astype(float),
    )
    xs, ts = hostile_states(path)
    with np.errstate(over="ignore"):
        xs = xs.astype(np.float32).astype(float)  # what the float build sees, exactly
        ts = ts.astype(np.float32).astype(float)
    agree = 0
    for k, (x, t) in enumerate(zip(xs, ts, strict=True)):
        py.reset()
        cc.reset()
        u_c, m_c = cc.step(x, t)
        u_p, m_p = py.step(x, t)
        what = f"{model_id(path)} float sample {k}: x = {x.tolist()}, t = {t}"
        _check_output(u_c, lo, hi, what)
        if not np.all((x >= x_min) & (x <= x_max)):  # the state check is exact in float too
            assert m_c == Mode.FAULT, what
        if not laws.state_within(x):
            assert m_p == Mode.FAULT, what
        if m_c == Mode.FAULT:
            assert np.array_equal(u_c, _zero_saturated(lo, hi)), what
        agree += m_c == m_p
    # elsewhere float rounding may flip a switch condition or overflow a law (-> FAULT) that
    # double does not: count, and demand near-total agreement
    assert agree >= 0.99 * len(xs), f"{model_id(path)}: float modes agree on {agree}/{len(xs)}"


@pytest.mark.parametrize("model", _models())
def test_stateful_run_through_garbage(model) -> None:
    """One controller instance through all the hostile samples in a row (integrators and the
    last mode carried along), C double against Python, step for step."""
    path = _path(model)
    b = built(path)
    laws = _laws(path)
    py = PyController(b.derived, laws)
    cc = c_model(path, "double").controller()
    xs, ts = hostile_states(path)
    for k, (x, t) in enumerate(zip(xs, ts, strict=True)):
        u_p, m_p = py.step(x, t)
        u_c, m_c = cc.step(x, t)
        assert m_c == m_p, f"step {k}"
        np.testing.assert_allclose(u_c, u_p, rtol=1e-9, atol=1e-9 * (1 + np.abs(u_p).max()))
        _check_output(u_c, laws.u_min, laws.u_max, f"step {k}")
    if laws.Ki is not None:
        assert np.all(np.isfinite(py.z))


def test_guards_are_found_in_the_laws() -> None:
    dcp, cp = guarded_models()
    g = _laws(dcp).guards["swingup"]
    assert any(x.positive for x in g), "the PFL's beta is guarded"
    assert any(not x.positive for x in g), "1/det(M_rr) of the 3-coordinate PFL is guarded"
    (d,) = _laws(cp).guards["swingup"]
    import sympy as sp

    from modelgen.model.sym import symbol

    assert sp.simplify(d.expr - sp.cos(symbol("theta"))) == 0 and not d.positive
    assert d.eps == pytest.approx(1e-6)  # 1e-6 of |cos(0)|, its value at upright
    # the seed models' beta: the pendubot's PFL
    pb = _laws(ROOT / "models" / "pendubot.yaml").guards["swingup"]
    assert len(pb) == 1 and pb[0].positive


@pytest.mark.parametrize("scalar", ["double", "float"])
def test_vanishing_denominator_faults(scalar) -> None:
    """cos(theta) = 0 at theta = pi/2: FAULT with u = 0, in C and Python; just beside it the
    law runs (swing-up mode) and its output saturates."""
    _, cp = guarded_models()
    b = built(cp)
    laws = _laws(cp)
    py = PyController(b.derived, laws)
    cc = c_model(cp, scalar).controller()
    half_pi = np.float32(np.pi / 2) if scalar == "float" else np.pi / 2
    for theta, want in (
        (float(half_pi), Mode.FAULT),
        (1.3, Mode.SWINGUP),
        (float(half_pi) + 0.01, Mode.SWINGUP),
    ):
        x = np.array([0.0, 0.0, theta, 0.0])
        u_c, m_c = cc.step(x, 0.0)
        u_p, m_p = py.step(x, 0.0)
        assert m_c == m_p == want, (theta, m_c, m_p)
        if want == Mode.FAULT:
            assert u_c[0] == 0.0 and u_p[0] == 0.0
        else:
            assert np.isfinite(u_c[0]) and abs(u_c[0]) <= 5.0
    x = np.array([0.0, 0.0, 0.0, 0.0])
    assert cc.step(x, 0.0)[1] == Mode.BALANCE


def test_fault_gives_the_limit_nearest_zero_when_zero_is_outside(tmp_path) -> None:
    text = (
        (ROOT / "models" / "cartpole.yaml").read_text().replace("name: cartpole", "name: cp_offset")
    )
    text = text.replace("limits: {f: 5}", "limits: {f: [0.5, 5]}")
    path = _write(tmp_path, "cp_offset", text)
    cc = c_model(path, "double").controller()
    py = PyController(built(path).derived, _laws(path))
    for x in (np.full(4, np.nan), np.array([1e9, 0, 0, 0])):
        assert cc.step(x, 0.0) == (pytest.approx([0.5]), Mode.FAULT)
        u, m = py.step(x, 0.0)
        assert m == Mode.FAULT and u[0] == 0.5
