"""What the command line prints: JSON on stdout only with ``--json`` (the rest on stderr then),
numbers given as expressions, times as the decimal they stand for, help without markup, and the
warnings of a balance controller started where it cannot balance."""

from __future__ import annotations

import argparse
import json
import math
import re
from pathlib import Path

import pytest

from modelgen.cli import main, make_parser

ROOT = Path(__file__).resolve().parent.parent
CARTPOLE = str(ROOT / "models" / "cartpole.yaml")
STEPS = str(ROOT / "models" / "cartpole_steps.yaml")  # balance only: no swing-up


@pytest.fixture
def cached_build(monkeypatch):
    """The command line's ``pipeline.build`` served from ``helpers_c.built``'s cache."""
    import helpers_c

    import modelgen.pipeline

    real = modelgen.pipeline.build

    def cached(path, plans=None, progress=None):
        with monkeypatch.context() as m:  # helpers_c builds through the real one
            m.setattr(modelgen.pipeline, "build", real)
            return helpers_c.built(Path(path))

    monkeypatch.setattr(modelgen.pipeline, "build", cached)


def _parsers(parser: argparse.ArgumentParser, name: str = "modelgen"):
    """Every parser of the command line by its command (``modelgen import urdf`` too)."""
    yield name, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub, p in action.choices.items():
                yield from _parsers(p, f"{name} {sub}")


def test_help_shows_no_markup():
    """No reStructuredText in any help: no ``double backticks``, no :role:`x`, no `x`."""
    helps = dict((n, p.format_help()) for n, p in _parsers(make_parser()))
    assert {"modelgen", "modelgen simulate", "modelgen import urdf"} <= set(helps)
    for name, text in helps.items():
        assert not re.search(r"``|:[a-z]+:`|`[^`\s]", text), f"{name}: {text}"


#: the commands that write a JSON document, and that document
JSON_COMMANDS = ("derive", "simulate", "firmware", "robustness", "tune", "trajopt")


def test_every_command_with_a_json_document_takes_json():
    parsers = dict(_parsers(make_parser()))
    for command in JSON_COMMANDS:
        options = {o for a in parsers[f"modelgen {command}"]._actions for o in a.option_strings}
        assert "--json" in options, command


def _simulate(capsys, *argv: str) -> tuple[int, str, str]:
    rc = main(["simulate", *argv])
    out, err = capsys.readouterr()
    return rc, out, err


def test_simulate_json_is_stdout_alone(tmp_path, capsys, cached_build):
    """``--json``: stdout is the summary, read whole by json.loads, the same as the file; the
    report for a person and ``wrote`` go to stderr."""
    argv = [CARTPOLE, "--duration", "0.5", "--x0", "theta=pi/2", "--out", str(tmp_path)]
    rc, out, err = _simulate(capsys, *argv, "--json")
    assert rc == 0, err
    summary = json.loads(out)
    assert summary == json.loads((tmp_path / "cartpole_simulation.json").read_text())
    assert summary["x0"]["theta"] == math.pi / 2
    assert f"wrote {tmp_path}/cartpole_simulation.{{csv,json,png}}" in err.splitlines()
    assert err.splitlines()[0].startswith("cartpole: ")


def test_simulate_without_json_prints_no_json(tmp_path, capsys, cached_build):
    rc, out, err = _simulate(capsys, CARTPOLE, "--duration", "0.5", "--out", str(tmp_path))
    assert rc == 0, err
    assert not out.lstrip().startswith("{") and out.splitlines()[0].startswith("cartpole: ")
    with pytest.raises(json.JSONDecodeError):
        json.loads(out)
    assert out.splitlines()[-1] == f"wrote {tmp_path}/cartpole_simulation.{{csv,json,png}}"


@pytest.mark.parametrize(
    "text,value",
    [("pi/2", math.pi / 2), ("2*pi/3", 2 * math.pi / 3), ("-pi", -math.pi), ("1e-3", 1e-3)],
)
def test_number_options_take_expressions(text, value):
    args = make_parser().parse_args(["simulate", "m.yaml", f"--duration={text}"])
    assert args.duration == pytest.approx(value, rel=1e-15, abs=0)
    args = make_parser().parse_args(["trajopt", "m.yaml", f"--horizon={text}"])
    assert args.horizon == pytest.approx(value, rel=1e-15, abs=0)


@pytest.mark.parametrize(
    "argv,key",
    [
        (["simulate", "m.yaml", "--duration", "pi/x"], "--duration"),
        (["simulate", "m.yaml", "--duration", "__import__('os')"], "--duration"),
        (["simulate", "m.yaml", "--duration", "1/0"], "--duration"),
        (["firmware", "m.yaml", "--target", "host", "--noise-counts", "2**"], "--noise-counts"),
        (["simulate", "m.yaml", "--duration=-pi"], "--duration"),  # an expression, bounded
        (["trajopt", "m.yaml", "--horizon", "100*pi"], "--horizon"),
    ],
)
def test_bad_expressions_are_one_line(tmp_path, capsys, monkeypatch, argv, key):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith(f"error: <command line>:0: {key}: "), err
    assert list(tmp_path.iterdir()) == []


def test_whole_number_options_take_whole_expressions(capsys):
    args = make_parser().parse_args(["robustness", "m.yaml", "--steps", "2*3", "--jobs", "1e1"])
    assert (args.steps, args.jobs) == (6, 10) and isinstance(args.jobs, int)
    for text in ("2.5", "pi", "1/3"):
        assert main(["robustness", "m.yaml", "--steps", text]) == 2
        assert capsys.readouterr().err.splitlines() == [
            f"error: <command line>:0: --steps: {text!r} is not a whole number"
        ]


def test_x0_expression_refused_in_one_line(tmp_path, capsys, cached_build):
    rc, out, err = _simulate(capsys, CARTPOLE, "--x0", "theta=pi/x", "--out", str(tmp_path))
    assert rc == 2 and out == ""
    assert err.splitlines() == ["error: <command line>:0: --x0: undeclared name 'x'"]
    assert list(tmp_path.iterdir()) == []


def test_times_print_as_the_decimal_they_stand_for(tmp_path, capsys, cached_build, built):
    """A run's times are ticks ``k * dt``: printed as ``4.79``, never as a product such as
    ``4.7860000000000005``, in the JSON and in the report for a person."""
    dt = built("cartpole").spec.control.sample_time
    k = next(k for k in range(460, 2000) if len(repr(k * dt)) > 12)  # a product's long repr
    duration = f"{k * dt:.12g}"
    argv = [CARTPOLE, "--x0", "theta=0.1", "--duration", duration, "--out", str(tmp_path)]
    rc, out, err = _simulate(capsys, *argv, "--json")
    assert rc == 0, err
    summary = json.loads(out)
    assert repr(summary["duration"]) == duration
    assert summary["settled"], summary
    assert repr(summary["settle_time"]) == f"{summary['settle_time']:.12g}"
    assert f"settled at {summary['settle_time']!r} s in {duration} s" in err


def test_balance_only_from_down_warns(tmp_path, capsys, cached_build):
    """A model without a swing-up started from down (the default): one warning that says so,
    with the --x0 that starts it upright."""
    rc, out, err = _simulate(capsys, STEPS, "--duration", "0.5", "--out", str(tmp_path))
    assert rc == 0, err
    (warning,) = [ln for ln in err.splitlines() if ln.startswith("warning: ")]
    assert warning.startswith("warning: cartpole_steps: no swing-up")
    assert "outside its balance region" in warning and warning.endswith("--x0 theta=0")


def test_leaving_the_travel_warns(tmp_path, capsys, cached_build):
    """A cart beyond its rail (the model's travel): one warning naming the farthest value."""
    argv = [STEPS, "--x0", "theta=0", "x=0.7", "--duration", "0.5", "--out", str(tmp_path)]
    rc, out, err = _simulate(capsys, *argv, "--json")
    assert rc == 0, err
    peak = json.loads(out)["peak_travel"]["x"]
    assert [ln for ln in err.splitlines() if ln.startswith("warning: ")] == [
        f"warning: cartpole_steps: x reached {peak:.4g}, beyond its travel [-0.5, 0.5] "
        "(the simulated plant has no end stops)"
    ]


def test_balance_only_near_upright_is_silent(tmp_path, capsys, cached_build):
    argv = [STEPS, "--x0", "theta=0.2", "--duration", "1", "--out", str(tmp_path)]
    rc, out, err = _simulate(capsys, *argv)
    assert rc == 0, err
    assert "warning" not in err


def test_a_swing_up_from_down_is_silent(tmp_path, capsys, cached_build):
    rc, out, err = _simulate(capsys, CARTPOLE, "--duration", "0.5", "--out", str(tmp_path))
    assert rc == 0, err
    assert "warning" not in err


def test_simulate_with_the_estimator(tmp_path, capsys, cached_build, monkeypatch):
    """``--estimator``: the estimate is plotted beside the true state, written as ``_hat``
    columns, and its largest error is in the summary (the encoders quantise: close, not equal)."""
    import numpy as np

    import modelgen.sim.plotting as plotting

    traces = []
    real = plotting.plot_run
    monkeypatch.setattr(
        plotting, "plot_run", lambda b, tr, *a: traces.append(tr) or real(b, tr, *a)
    )
    argv = [
        CARTPOLE,
        "--estimator",
        "--x0",
        "theta=0.1",
        "--duration",
        "0.5",
        "--out",
        str(tmp_path),
    ]
    rc, out, err = _simulate(capsys, *argv, "--json")
    assert rc == 0, err
    summary = json.loads(out)
    names = list(summary["x0"])
    assert summary["estimator"] is True and set(summary["max_estimate_error"]) == set(names)
    header = (tmp_path / "cartpole_simulation.csv").read_text().splitlines()[0].split(",")
    assert header[1 : 1 + 2 * len(names)] == names + [f"{n}_hat" for n in names]
    data = np.loadtxt(tmp_path / "cartpole_simulation.csv", delimiter=",", skiprows=1)
    x, xhat = data[:, 1 : 1 + len(names)], data[:, 1 + len(names) : 1 + 2 * len(names)]
    error = np.max(np.abs(xhat - x), axis=0)
    assert error.tolist() == pytest.approx([summary["max_estimate_error"][n] for n in names])
    assert 0 < error[names.index("theta")] < 0.01
    (trace,) = traces
    assert trace.xhat is not None and np.array_equal(trace.xhat, xhat)


def test_simulate_without_the_estimator_has_none(tmp_path, capsys, cached_build):
    rc, out, err = _simulate(
        capsys, CARTPOLE, "--duration", "0.2", "--out", str(tmp_path), "--json"
    )
    assert rc == 0, err
    summary = json.loads(out)
    assert summary["estimator"] is False and "max_estimate_error" not in summary
    assert "_hat" not in (tmp_path / "cartpole_simulation.csv").read_text().splitlines()[0]


def test_estimator_refusals(tmp_path, capsys, cached_build):
    """Not with --open-loop (an argument error), not for a model without an estimator."""
    rc, out, err = _simulate(capsys, CARTPOLE, "--estimator", "--open-loop", "--out", str(tmp_path))
    assert rc == 2 and err.splitlines() == [
        "error: <command line>:0: --estimator: the estimator feeds the controller: not with "
        "--open-loop"
    ]
    model = str(ROOT / "tests" / "models" / "reaction_wheel.yaml")  # no control.sample_time
    rc, out, err = _simulate(capsys, model, "--estimator", "--out", str(tmp_path))
    assert rc == 2 and len(err.splitlines()) == 1, err
    assert err.startswith("error: ") and ": control: simulate --estimator needs an estimator" in err
    assert list(tmp_path.iterdir()) == []


def test_derive_json_is_the_analysis(tmp_path, capsys, cached_build):
    model = str(ROOT / "tests" / "models" / "reaction_wheel.yaml")
    assert main(["derive", model, "--out", str(tmp_path), "--json"]) == 0
    out, err = capsys.readouterr()
    assert out == (tmp_path / "reaction_wheel" / "analysis.json").read_text()
    assert json.loads(out)["name"] == "reaction_wheel"
    assert err.splitlines()[-1].startswith(f"wrote {tmp_path}/reaction_wheel/ (")


def test_robustness_json_is_the_report(tmp_path, capsys, cached_build):
    argv = [CARTPOLE, "--monte-carlo-only", "--monte-carlo", "2", "--quiet", "--jobs", "1"]
    assert main(["robustness", *argv, "--out", str(tmp_path), "--json"]) == 0
    out, err = capsys.readouterr()
    assert out == (tmp_path / "robustness.json").read_text()
    assert json.loads(out)["command"].startswith("modelgen robustness ")
    assert err.splitlines()[-1] == f"wrote {tmp_path}/robustness.{{json,md}}"


@pytest.mark.slow
def test_trajopt_json_is_the_plan(tmp_path, capsys):
    """The planner's attempts and summary go to stderr with --json; stdout is the plan file."""
    model = str(ROOT / "models" / "pendulum_weak.yaml")
    assert main(["trajopt", model, "--knots", "30", "--out", str(tmp_path), "--json"]) == 0
    out, err = capsys.readouterr()
    assert out == (tmp_path / "pendulum_weak_trajectory.json").read_text()
    assert json.loads(out)["refused"] is None
    assert any(ln.startswith("planning: attempt") for ln in err.splitlines())
    assert err.splitlines()[-1].startswith("  wrote ")
