"""What a model calls things changes nothing but the names: the Python reference is independent
of them, and what the generated C cannot carry is refused by the loader.

``tests/models/clash_names.yaml`` names its states, input and parameters after the Python
reference's own namespace (states ``e`` and ``sin``, whose equations hold ``sin(sin)``, the
input ``array``, parameters ``E``, ``I``, ``np``, ``math``, ``numpy``, ``x0``, ``tan``);
tests/test_equivalence.py holds its C and Python equal step for step (it runs every model of
tests/models), and here its design is that of the same model with ordinary names.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from modelgen.dynamics.numeric import lambdify
from modelgen.errors import ModelError
from modelgen.model.load import load_text
from modelgen.pipeline import build

ROOT = Path(__file__).resolve().parent.parent
CLASH = ROOT / "tests" / "models" / "clash_names.yaml"
#: clash_names's names -> ordinary ones (the states' velocities follow their coordinates)
ORDINARY = {
    "clash_names": "ordinary_names",
    "e": "xc",
    "sin": "th",
    "array": "f",
    "I": "Ip",
    "E": "lc",
    "np": "mc",
    "math": "mp",
    "numpy": "bc",
    "x0": "g",
    "tan": "kw",
}
#: names of the numpy namespace sympy's printer uses, of Python, and of lambdify's own
NAMESPACE_NAMES = ["e", "E", "I", "pi", "sin", "exp", "array", "math", "np", "numpy", "x0"]
NAMESPACE_NAMES += ["builtins", "range", "Dummy", "_Dummy_1", "select", "where", "inf", "nan"]


def renamed(text: str, names: dict[str, str]) -> str:
    """``text`` with every whole word in ``names`` (and its ``_dot``) replaced, the
    description dropped; a function's name before ``(`` is left alone."""
    text = re.sub(r"(?ms)^description: >\n(  .*?\n)+", "", text)

    def swap(m: re.Match) -> str:
        word, dot = m.group(1), m.group(2) or ""
        return names.get(word, word) + dot

    return re.sub(r"\b([A-Za-z_]\w*?)(_dot)?\b(?!\()", swap, text)


@pytest.mark.parametrize("name", NAMESPACE_NAMES)
def test_lambdify_ignores_the_names(name: str) -> None:
    """A symbol called like something of the generated function's namespace evaluates as a
    symbol called ``q``: Euler's number, pi, sin and numpy's array keep their meaning."""
    s, q = sp.Symbol(name, real=True), sp.Symbol("q", real=True)

    def expression(v: sp.Symbol) -> sp.Matrix:
        return sp.Matrix([[sp.E * v + sp.sin(v) + sp.pi, sp.exp(v) * sp.I * sp.I]])

    x = [0.7]
    got = lambdify([[s]], expression(s))(x)
    want = lambdify([[q]], expression(q))(x)
    np.testing.assert_array_equal(np.asarray(got, float), np.asarray(want, float))
    assert float(np.asarray(want).ravel()[0]) == pytest.approx(np.e * 0.7 + np.sin(0.7) + np.pi)


def test_clash_model_names_the_namespace() -> None:
    """The model really declares those names, and its equations hold Euler's number (the wall's
    expansion), which a state ``e`` used to stand for."""
    b = build(CLASH)
    assert {"e", "sin", "array", "E", "I", "np", "math", "numpy", "x0"} <= set(
        b.spec.coordinates + b.spec.inputs + tuple(b.spec.parameters)
    )
    assert b.derived.h.has(sp.E)
    assert b.derived.h.has(sp.sin(sp.Symbol("sin", real=True)))


def test_design_equals_the_ordinary_model(tmp_path: Path) -> None:
    """K, the closed-loop eigenvalues, the Riccati solution and every linearisation of
    clash_names are those of the same model with ordinary names."""
    ordinary = tmp_path / "ordinary_names.yaml"
    ordinary.write_text(renamed(CLASH.read_text(), ORDINARY))
    got, want = build(CLASH), build(ordinary)
    assert want.spec.coordinates == ("xc", "th") and "e" not in want.spec.parameters
    g, w = got.design.balance, want.design.balance
    np.testing.assert_allclose(g.K, w.K, rtol=1e-12)
    np.testing.assert_allclose(np.sort_complex(g.closed_loop_eigenvalues),
                               np.sort_complex(w.closed_loop_eigenvalues), rtol=1e-12)  # fmt: skip
    np.testing.assert_allclose(g.S, w.S, rtol=1e-12)
    for name, lin in got.analysis.linearizations.items():
        other = want.analysis.linearizations[name]
        np.testing.assert_allclose(lin.A, other.A, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(lin.B, other.B, rtol=1e-12)
        np.testing.assert_allclose(
            np.sort_complex(lin.eigenvalues), np.sort_complex(other.eigenvalues), rtol=1e-12
        )


PENDULUM = """\
name: pend
coordinates: [th]
inputs: [u]
parameters: {m: 0.2, l: 0.3, g: 9.81}
gravity: [0, -g]
bodies:
  bob: {mass: m, com: [l*sin(th), -l*cos(th)]}
forces: {th: u}
equilibria:
  down: {th: 0}
"""


@pytest.mark.parametrize(
    ("old", "new", "key", "says"),
    [
        ("name: pend", "name: _math", "name", "underscore"),
        ("name: pend", "name: _pend", "name", "_PEND_H"),
        ("name: pend", "name: m", "name", "M_PI"),
        ("name: pend", "name: Math", "name", "MATH_ERRNO"),
        ("name: pend", "name: math", "name", "math.h"),
        ("name: pend", "name: stdint", "name", "stdint.h"),
        ("name: pend", "name: hal", "name", "hal.h"),
        ("name: pend", "name: int8", "name", "INT8_MAX"),
        ("name: pend", "name: model", "name", "MODEL_NX"),
        ("name: pend", "name: fw_hal", "name", "FW_HAL_H"),
        ("name: pend", "name: double", "name", "keyword"),
        ("name: pend", "name: test", "name", "CMake reserves"),
        ("name: pend", "name: Clean", "name", "CMake reserves"),
        ("m: 0.2", "_Mass: 0.2", "parameters._Mass", "underscore"),
        ("m: 0.2", "__m: 0.2", "parameters.__m", "double underscore"),
        ("inputs: [u]", "inputs: [_U]", "inputs.0", "underscore and a capital"),
        ("coordinates: [th]", "coordinates: [th, TH]", "coordinates.1", "PEND_X_TH"),
        ("inputs: [u]", "inputs: [u, U]", "inputs.1", "PEND_U_U"),
        ("forces:", "extra_states: {TH_DOT: 0}\nforces:", "extra_states.TH_DOT", "PEND_X_TH_DOT"),
    ],
)
def test_names_the_c_cannot_carry_are_refused(old: str, new: str, key: str, says: str) -> None:
    """One located line naming the key, before any derivation."""
    assert PENDULUM.count(old) == 1
    with pytest.raises(ModelError) as err:
        load_text(PENDULUM.replace(old, new), "pend.yaml")
    line = next(
        i
        for i, t in enumerate(PENDULUM.replace(old, new).splitlines(), 1)
        if new.split("\n")[0] in t
    )
    assert err.value.key == key, str(err.value)
    assert err.value.line == line, str(err.value)
    assert says in str(err.value), str(err.value)


@pytest.mark.parametrize(
    "name", ["mpend", "math_pendulum", "Model1", "sim1", "e", "Ee", "a__b", "tests", "install1"]
)
def test_ordinary_names_still_load(name: str) -> None:
    """Names near the refused ones load: only the reserved forms and the prefixes are taken."""
    assert load_text(PENDULUM.replace("name: pend", f"name: {name}")).name == name


def test_inner_and_single_underscores_still_load() -> None:
    """C reserves only a leading double underscore or underscore and capital: ``_u``, ``m__2``."""
    text = PENDULUM.replace("inputs: [u]", "inputs: [_u]").replace("{th: u}", "{th: _u}")
    spec = load_text(text.replace("m: 0.2", "m__2: 0.2").replace("mass: m,", "mass: m__2,"))
    assert spec.inputs == ("_u",) and "m__2" in spec.parameters
