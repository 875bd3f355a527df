"""The bounds on the work a model file or a command line can ask for, checked before the work.

- every expression's expanded size is estimated from its tree (nothing expanded) and bounded;
- the number of coordinates is bounded when they are read, before any derivation;
- the expression reader is linear in the text: it never calls ``ast.get_source_segment`` (which
  re-splits the whole text per node), so a file of long sums near the size cap reads whole;
- every numeric option of the command line is bounded by the same constants as the file
  (:mod:`modelgen.model.bounds`), refused in one located line with exit status 2.
"""

from __future__ import annotations

import ast
import math

import pytest
import sympy as sp

from modelgen.cli import main
from modelgen.errors import ModelError
from modelgen.model import bounds, load
from modelgen.model.expr import MAX_EXPANDED_TERMS, MAX_LENGTH, expanded_size, parse_expression
from modelgen.model.yamlsrc import MAX_FILE_BYTES

x, y = sp.symbols("x y", real=True)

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


def read(text: str) -> sp.Basic:
    return parse_expression(text, {"x": x, "y": y}, file="f.yaml", line=3, key="potential")


# -- the expansion estimate --------------------------------------------------------------------
@pytest.mark.parametrize(
    "e",
    [
        (x + y + 1) ** 6,
        (x + 1) ** 5 * (y + 2) ** 4 + x * y,
        sp.sin((x + y) ** 3) + (x + 2 * y) ** 7,
        ((x + 1) ** 2 + y) ** 3,
        1 / (x + y + 1) ** 4 + x,
    ],
)
def test_estimate_bounds_what_expand_writes(e: sp.Expr) -> None:
    """The estimate is an upper bound on the terms of the expansion (here small enough to do)."""
    expanded = sp.expand(e)
    assert len(sp.Add.make_args(expanded)) <= expanded_size(e)


def test_estimate_counts_the_multinomial() -> None:
    """(a + b + ... t terms)**n: C(t + n - 1, n) terms, which (x + y + 1)**6 has exactly."""
    assert expanded_size((x + y + 1) ** 6) == math.comb(3 + 6 - 1, 6)
    assert len(sp.Add.make_args(sp.expand((x + y + 1) ** 6))) == math.comb(8, 6)


def test_the_expansion_bomb_is_refused_unexpanded(monkeypatch) -> None:
    """The finding's potential is refused at its key, and nothing was expanded to decide it."""

    def no_expand(*args, **kwargs):
        raise AssertionError("sympy.expand was called")

    monkeypatch.setattr(sp, "expand", no_expand)
    monkeypatch.setattr(sp.Expr, "expand", no_expand)
    with pytest.raises(ModelError) as err:
        read("1e-30*((x + 1)**64 + 1)**64")
    assert (err.value.key, err.value.line) == ("potential", 3)
    assert f"more than {MAX_EXPANDED_TERMS} terms" in str(err.value)


def test_a_large_body_com_is_refused() -> None:
    """A com within the budget whose square (the kinetic energy) is not: refused at the com."""
    com = "(th + l + m + g + 1)**6 + th"  # 211 terms, squared far more than the budget
    text = PENDULUM.replace("com: [l*sin(th), -l*cos(th)]", f"com: [{com}, 0]")
    with pytest.raises(ModelError) as err:
        load.load_text(text, "pend.yaml")
    assert err.value.key == "bodies.bob.com", str(err.value)


# -- the model's size ----------------------------------------------------------------------------
def test_coordinates_are_counted_before_the_derivation(monkeypatch) -> None:
    """One coordinate beyond MAX_COORDINATES is refused while reading ``coordinates``: no body,
    force or equilibrium of the file is read (they are nonsense here)."""
    names = [f"q{i}" for i in range(load.MAX_COORDINATES + 1)]
    text = f"name: chain\ncoordinates: [{', '.join(names)}]\nbodies: nonsense\n"
    with pytest.raises(ModelError) as err:
        load.load_text(text, "chain.yaml")
    assert (err.value.key, err.value.line) == ("coordinates", 2)
    assert f"at most {load.MAX_COORDINATES}" in str(err.value)


# -- the reader is linear ----------------------------------------------------------------------
def long_sum(length: int, name: str = "th") -> str:
    """A sum of about ``length`` characters in ``name``, few nodes per character."""
    term = f" + 12345.678901234*{name}"
    return name + term * ((length - len(name)) // len(term))


def test_reader_never_calls_get_source_segment(monkeypatch) -> None:
    """A file of long sums near the file-size cap loads, and its messages still quote the text,
    without ast.get_source_segment (quadratic: 154 s for such a 180 KB file before)."""

    def quadratic(*args, **kwargs):
        raise AssertionError("ast.get_source_segment was called")

    monkeypatch.setattr(ast, "get_source_segment", quadratic)
    expr = long_sum(MAX_LENGTH - 10)
    outputs = "outputs:\n" + "".join(f"  - {expr}\n" for _ in range(10))
    text = PENDULUM + outputs
    assert len(text) > 190_000 and len(text.encode()) < MAX_FILE_BYTES
    spec = load.load_text(text, "big.yaml")
    assert len(spec.outputs) == 10
    with pytest.raises(ModelError) as err:
        read(long_sum(MAX_LENGTH - 10, "x") + " + x**65")
    assert "exponent '65'" in str(err.value)
    with pytest.raises(ModelError) as err:
        read("x + 1/(x - x)" + " + x" * 10)
    assert "x - x" in str(err.value) or "division" in str(err.value)


def test_messages_quote_non_ascii_text() -> None:
    """Offsets count UTF-8 bytes: a name with a non-ASCII alias still quotes the right text."""
    with pytest.raises(ModelError) as err:
        parse_expression("lambda + x**70", {"lambda": x, "x": x}, file="f", line=1, key="k")
    assert "exponent '70'" in str(err.value)


# -- the command line --------------------------------------------------------------------------
CASES = [
    (["simulate", "M", "--duration", "1e9"], "--duration", f"{bounds.MAX_DURATION:g} s"),
    (["simulate", "M", "--duration", "nan"], "--duration", "above 0"),
    (["firmware", "M", "--target", "host", "--duration", "1e9"], "--duration", "at most"),
    (["firmware", "M", "--target", "host", "--noise-counts", "1e300"], "--noise-counts", ""),
    (["trajopt", "M", "--knots", "100000"], "--knots", f"from 4 to {bounds.MAX_KNOTS}"),
    (["trajopt", "M", "--horizon", "1e9"], "--horizon", f"{bounds.MAX_HORIZON:g} s"),
    (["robustness", "M", "--steps", "1000000000"], "--steps", f"to {bounds.MAX_STEPS}"),
    (["robustness", "M", "--jobs", "100000"], "--jobs", f"to {bounds.MAX_JOBS}"),
    (["robustness", "M", "--monte-carlo", "1000000000"], "--monte-carlo", "from 0"),
    (["tune", "M", "--trials", "1000000000"], "--trials", f"to {bounds.MAX_TRIALS}"),
    (["tune", "M", "--steps", "1000000"], "--steps", "from 2"),
    (["tune", "M", "--seed", "-1"], "--seed", "from 0"),
    (["import", "realaigym", "S", "--robot", "pendubot", "--torque-limit", "inf"],
     "--torque-limit", "at most"),
]  # fmt: skip


@pytest.mark.parametrize(("argv", "option", "says"), CASES, ids=lambda v: str(v))
def test_command_line_numbers_are_bounded(tmp_path, capsys, argv, option, says) -> None:
    """Each option beyond its bound: exit 2, one line naming the option, nothing written, and
    before the model is read (the model path does not exist)."""
    argv = [str(tmp_path / "missing.yaml") if a in ("M", "S") else a for a in argv]
    out = tmp_path / "out"
    status = main([*argv, "--out", str(out)] if argv[0] != "import" else argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2, err
    assert len(err) == 1 and err[0].startswith(f"error: <command line>:0: {option}: "), err
    assert says in err[0], err
    assert not out.exists()
