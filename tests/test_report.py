"""report.md and the transfer functions: minimal (common factors cancelled), the same in
analysis.json, report.md, the terminal summary and the python-control export; the report's
matrices labelled by name; names in LaTeX with their derivative marks."""

from __future__ import annotations

import numpy as np
import pytest

from modelgen.codegen.report import analysis_dict, latex_name, report_markdown, summary
from modelgen.dynamics.analysis import (
    Linearization,
    siso_transfer_function,
    state_space,
    transfer_function,
)

#: complex frequencies at which a transfer function is compared with its state-space model
POINTS = (0.3 + 1j, -2.0 + 0.5j, 5j, 11.0)


def _lin(A, B, C, D=None) -> Linearization:
    A, B, C = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (A, B, C))
    D = np.zeros((C.shape[0], B.shape[1])) if D is None else np.atleast_2d(D)
    n = A.shape[0]
    names = tuple(f"x{i}" for i in range(n))
    inputs = tuple(f"u{j}" for j in range(B.shape[1]))
    outputs = tuple(f"y{i}" for i in range(C.shape[0]))
    return Linearization(
        "eq", np.zeros(n), np.zeros(B.shape[1]), A, B, C, D, np.linalg.eigvals(A), 0, 0,
        names, inputs, outputs,
    )  # fmt: skip


def _response(num, den, s) -> complex:
    return complex(np.polyval(num, s) / np.polyval(den, s))


def _ss_response(lin: Linearization, j: int, i: int, s) -> complex:
    n = lin.A.shape[0]
    g = lin.C[i] @ np.linalg.solve(s * np.eye(n) - lin.A, lin.B[:, j]) + lin.D[i, j]
    return complex(g)


def test_a_hidden_mode_is_cancelled():
    """x1 does not reach y: (s + 2) cancels from 1/(s + 1), whichever way it is hidden."""
    A = np.diag([-1.0, -2.0])
    unobservable = siso_transfer_function(_lin(A, [[1], [1]], [[1, 0]]), 0, 0)
    uncontrollable = siso_transfer_function(_lin(A, [[1], [0]], [[1, 1]]), 0, 0)
    for tf in (unobservable, uncontrollable):
        assert tf.den == pytest.approx([1.0, 1.0]) and tf.num == pytest.approx([1.0])
    both = siso_transfer_function(_lin(A, [[1], [0]], [[0, 1]], [[0.5]]), 0, 0)
    assert both.num == [0.5] and both.den == [1.0]  # nothing of the state reaches y
    nothing = siso_transfer_function(_lin(A, [[0], [0]], [[1, 1]]), 0, 0)
    assert nothing.num == [0.0] and nothing.den == [1.0]


@pytest.mark.parametrize("name", ["cartpole", "pendubot", "furuta"])
def test_transfer_functions_are_minimal_and_exact(built, name):
    """Every SISO transfer function of every linearisation has the state-space model's
    frequency response, and no root of its numerator is a root of its denominator."""
    b = built(name)
    for lin in b.analysis.linearizations.values():
        for j in range(len(lin.inputs)):
            for i in range(len(lin.outputs)):
                tf = siso_transfer_function(lin, j, i)
                for s in POINTS:
                    want = _ss_response(lin, j, i, s)
                    assert abs(_response(tf.num, tf.den, s) - want) <= 1e-7 * (1 + abs(want))
                zeros, poles = np.roots(tf.num), np.roots(tf.den)
                scale = 1 + max(np.abs(poles), default=0.0)
                for z in zeros:
                    assert np.min(np.abs(poles - z), initial=np.inf) > 1e-6 * scale, (tf, z)


def test_cartpole_angle_does_not_see_the_cart(built):
    """theta/f of the cart-pole loses the cart's pole at 0 and the zero at 0 that cancels it;
    x/f keeps all four poles."""
    tfs = {t.output: t for t in built("cartpole").analysis.transfer_functions}
    assert len(tfs["theta"].den) == 4 and len(tfs["theta"].num) == 2 and tfs["theta"].num[1] == 0
    assert len(tfs["x"].den) == 5


def test_python_control_export(built):
    """state_space and transfer_function: the model's names, the same numbers as the
    analysis and as analysis.json's transfer functions."""
    b = built("cartpole")
    lin = b.analysis.linearization
    sys, G = state_space(lin), transfer_function(lin)
    assert sys.state_labels == ["x", "x_dot", "theta", "theta_dot"]
    assert (sys.input_labels, sys.output_labels) == (["f"], ["x", "theta"])
    assert np.array_equal(sys.A, lin.A) and np.array_equal(sys.B, lin.B)
    for s in POINTS:
        assert np.allclose(G(s), sys(s), rtol=1e-9, atol=1e-12)
    js = {(t["output"], t["input"]): t for t in analysis_dict(b)["transfer_functions"]}
    assert np.array_equal(G.num[1][0], js["theta", "f"]["num"])
    assert np.array_equal(G.den[1][0], js["theta", "f"]["den"])


@pytest.mark.parametrize(
    "name, want",
    [
        ("theta1_dot", r"\dot{\theta}_{1}"),
        ("x_dot", r"\dot{x}"),
        ("theta_ddot", r"\ddot{\theta}"),
        ("phi2_dot", r"\dot{\phi}_{2}"),
        ("l_cart", r"l_{cart}"),
        ("theta1", r"\theta_{1}"),
        ("m", "m"),
    ],
)
def test_latex_names(name, want):
    assert latex_name(name) == want


def test_report_tables_are_labelled(built):
    """report.md's A and B tables: a row per state, named; a column per state (A) or input
    (B), named; no index row. Velocities are dotted, the minimal transfer functions shown as
    the summary shows them."""
    b = built("cartpole")
    text = report_markdown(b)
    lines = text.splitlines()
    for name, columns in (("A", "`x` | `x_dot` | `theta` | `theta_dot`"), ("B", "`f`")):
        at = lines.index(f"| {name} | {columns} |")
        rows = lines[at + 2 : at + 2 + 4]
        assert [r.split(" | ")[0] for r in rows] == ["| `x`", "| `x_dot`", "| `theta`",
                                                       "| `theta_dot`"]  # fmt: skip
        assert not lines[at + 6].startswith("| ")  # B has NX rows, no more
    assert not any(ln.startswith("| 0 |") for ln in lines)  # no index header or index rows
    assert r"\theta_{dot}" not in text and r"x_{dot}" not in text
    assert r"\dot{\theta}" in text and r"\dot{x}" in text
    row = next(ln for ln in lines if ln.startswith("| theta/f |"))
    assert row == "| theta/f | -4.73877 s | s^3 + 0.16946 s^2 - 32.4946 s - 4.64873 |"
    assert "theta/f(s) = (-4.73877 s) / (s^3 + 0.16946 s^2 - 32.4946 s - 4.64873)" in summary(b)
    assert "| -0 |" not in report_markdown(built("pendubot"))  # its A has a -0.0 entry
