"""Run-time parameters (``codegen.parameters: runtime``, ``derive --parameters runtime``).

* the runtime C with its defaults, ``<name>_params_default``, equals the literal build step for
  step: the model functions at random states, and a closed loop of plant, estimator and
  controller from rest at ``down`` (the swing-up, the switch and the balance; a balance-only
  model from near upright) with the same modes at every tick and states, estimates and inputs
  within :data:`LOCKSTEP_TOL`;
* a parameter changed in the struct gives the dynamics of the model file with that parameter:
  ``m2`` 10 % heavier in the pendubot's struct against the literal build of the edited file, and
  the whole loop once the tables modelgen computes for the edited file (gain, equilibrium,
  noise: ``params_groups``) are loaded as well;
* the runtime C compiles clean under the hygiene flags for the laws it has (PFL, energy
  expressions with the online noise tuning, summed PIDs with integrators, an extra state);
* the model file's ``codegen`` key is what ``generate`` follows, and the literal build has no
  trace of the struct (its text is unchanged: tests/test_golden.py).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from helpers_c import ROOT, STRICT_CFLAGS, built, need, require_gcc, run, write_files

import modelgen.pipeline
from modelgen.cli import main
from modelgen.codegen.build import CModel, build_c
from modelgen.codegen.lower import params_groups
from modelgen.codegen.render import generate
from modelgen.errors import ModelError
from modelgen.pipeline import build
from modelgen.sim.simulate import initial_state

pytestmark = pytest.mark.slow

PENDUBOT = ROOT / "models" / "pendubot.yaml"
#: one-step agreement, relative: the runtime build multiplies the parameters at run time where
#: the literal build folded them into one constant, a few roundings apart
ONE_STEP_TOL = 1e-12
#: closed-loop agreement over LOOP_S, relative (the swing-up amplifies those roundings)
LOCKSTEP_TOL = 1e-9
LOOP_S = 3.0
SAMPLES = 200
#: the laws the hygiene check covers: collocated PFL with an estimator (pendubot), an energy
#: expression law with the online noise tuning (cartpole), summed PIDs (cartpole_pid), a motor
#: current as an extra state (furuta)
HYGIENE_MODELS = ("pendubot", "cartpole", "cartpole_pid", "furuta")
#: the laws the step-for-step equality covers: those, and the planned swing-up (its tables
#: stay literal, its handover level is a run-time parameter); cartpole_pid balances only
EQUIVALENCE_MODELS = (*HYGIENE_MODELS, "pendubot_trajectory")


def _states(b, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    return rng.uniform(-3, 3, b.derived.nx), rng.uniform(-1, 1, b.derived.nu)


def _rel(a, b) -> float:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return float(np.max(np.abs(a - b) / (1 + np.abs(a)), initial=0.0))


def _model_functions(lit: CModel, rt: CModel, b, seed: int) -> float:
    """The largest relative difference of every model function at SAMPLES random states."""
    rng = np.random.default_rng(seed)
    worst = 0.0
    for _ in range(SAMPLES):
        x, u = _states(b, rng)
        pairs = [
            (lit.dynamics(x, u), rt.dynamics(x, u)),
            (lit.mass_matrix(x), rt.mass_matrix(x)),
            (lit.bias(x), rt.bias(x)),
            (lit.input_matrix(x), rt.input_matrix(x)),
            *zip(lit.jacobian(x, u), rt.jacobian(x, u), strict=True),
            (lit.rk4_step(x, u, 1e-3), rt.rk4_step(x, u, 1e-3)),
            (lit.energy(x), rt.energy(x)),
            (lit.outputs(x, u), rt.outputs(x, u)),
        ]
        worst = max(worst, *(_rel(a, c) for a, c in pairs))
    return worst


def _start(b) -> np.ndarray:
    """Rest at ``down`` with a swing-up law, else the balance equilibrium, each coordinate
    0.05 off (the integrators of a PID wind up)."""
    if b.spec.control.swingup is not None:
        return initial_state(b, None)
    x = np.array(b.laws.x_eq, dtype=float)
    x[[b.derived.state_index(q) for q in b.derived.q]] += 0.05
    return x


def _loop(m: CModel, b, seconds: float) -> list[tuple[np.ndarray, ...]]:
    """Plant (``rk4_step``), estimator from the outputs and controller, as the firmware: per
    tick (state, estimate, input, mode)."""
    dt, sub = b.spec.control.sample_time, b.estimator.substeps
    x = _start(b)
    ctl, est = m.controller(), m.estimator()
    est.init(x)
    u = np.zeros(m.nu)
    rows = []
    for k in range(int(round(seconds / dt))):
        xhat, _ = est.step(m.outputs(x, u), u)
        u, mode = ctl.step(xhat, k * dt)
        rows.append((x.copy(), xhat, u, np.array([mode])))
        for _ in range(sub):  # the estimator's RK4 substeps: stable at dt (Furuta's current)
            x = m.rk4_step(x, u, dt / sub)
    return rows


def _assert_lockstep(a, c, what: str, switches: bool = True) -> None:
    """The same mode at every tick, the rest within LOCKSTEP_TOL; ``switches``: the loop
    changes mode (a swing-up law hands over to balance)."""
    modes = [int(r[3][0]) for r in a]
    assert len(set(modes)) > 1 or not switches, f"{what}: the loop never left its first mode"
    assert np.ptp([r[0] for r in a], axis=0).max() > 0.01, f"{what}: the state hardly moved"
    for k, (ra, rc) in enumerate(zip(a, c, strict=True)):
        assert ra[3][0] == rc[3][0], f"{what}: mode {rc[3][0]} != {ra[3][0]} at tick {k}"
        for name, i in (("state", 0), ("estimate", 1), ("input", 2)):
            d = _rel(ra[i], rc[i])
            assert d <= LOCKSTEP_TOL, f"{what}: {name} differs by {d:.3g} at tick {k}"


@pytest.fixture(scope="module")
def pendubot():
    require_gcc()
    b = built(PENDUBOT)
    return b, build_c(b, "double"), build_c(b, "double", parameters="runtime")


@pytest.mark.parametrize("model", EQUIVALENCE_MODELS)
def test_defaults_equal_the_literal_build(model: str) -> None:
    require_gcc()
    b = built(ROOT / "models" / f"{model}.yaml")
    lit, rt = build_c(b, "double"), build_c(b, "double", parameters="runtime")
    assert rt.params is not None and lit.params is None
    assert _model_functions(lit, rt, b, seed=1) <= ONE_STEP_TOL
    assert np.array_equal(lit.K, rt.K)
    swings = b.spec.control.swingup is not None
    _assert_lockstep(_loop(lit, b, LOOP_S), _loop(rt, b, LOOP_S), f"{model} defaults", swings)


@pytest.fixture(scope="module")
def heavier(pendubot, tmp_path_factory):
    """The pendubot's model file with m2 10 % heavier, built and compiled literally."""
    b = pendubot[0]
    m2 = b.spec.parameters["m2"]
    text, n = re.subn(r"(?m)^(  m2: )\S+", rf"\g<1>{1.1 * m2!r}", PENDUBOT.read_text())
    assert n == 1
    path = tmp_path_factory.mktemp("heavier") / "pendubot.yaml"
    path.write_text(text)
    edited = build(path)
    assert edited.spec.parameters["m2"] == pytest.approx(1.1 * m2)
    return edited, build_c(edited, "double")


def test_changed_parameter_gives_the_edited_dynamics(pendubot, heavier):
    b, lit, _ = pendubot
    edited, edited_lit = heavier
    rt = build_c(b, "double", parameters="runtime")  # a wrapper of its own: params change
    assert _model_functions(edited_lit, lit, b, seed=2) > 1e-3  # m2 matters
    rt.params.model.m2 = edited.spec.parameters["m2"]
    assert _model_functions(edited_lit, rt, b, seed=2) <= ONE_STEP_TOL


def test_loaded_tables_give_the_edited_loop(pendubot, heavier):
    b, _, _ = pendubot
    edited, edited_lit = heavier
    rt = build_c(b, "double", parameters="runtime")
    assert not np.allclose(rt.K, edited_lit.K)  # the gain is a table: it does not follow m2
    rt.load_params(params_groups(edited))
    assert np.array_equal(rt.K, edited_lit.K)
    _assert_lockstep(_loop(edited_lit, b, LOOP_S), _loop(rt, b, LOOP_S), "m2 + 10 %")


def test_load_params_refuses_a_literal_build(pendubot):
    b, lit, _ = pendubot
    with pytest.raises(ValueError, match="literal parameters"):
        lit.load_params(params_groups(b))


@pytest.mark.parametrize("scalar", ["double", "float"])
@pytest.mark.parametrize("model", HYGIENE_MODELS)
def test_runtime_c_is_clean(tmp_path: Path, model: str, scalar: str) -> None:
    gcc = need("gcc")
    files = generate(built(ROOT / "models" / f"{model}.yaml"), scalar, parameters="runtime")
    assert f"{model}_params.c" in files
    folder = write_files(tmp_path, files)
    flags = (*STRICT_CFLAGS, "-Wconversion", "-Wcast-qual", "-O2")
    for name in sorted(f for f in files if f.endswith(".c")):
        run([gcc, *flags, "-c", name, "-o", f"{name}.o"], cwd=folder)
    # the defaults are read-only data (flash on a microcontroller), the one global they add
    rows = [
        r.split()
        for r in run(
            [need("nm"), "--defined-only", f"{model}_params.c.o"], cwd=folder
        ).stdout.splitlines()
    ]
    assert [r[1:] for r in rows if len(r) == 3] == [["R", f"{model}_params_default"]]


def test_model_file_key_selects_the_mode(tmp_path: Path) -> None:
    b = built(PENDUBOT)
    text = PENDUBOT.read_text().replace("control:\n", "codegen: {parameters: runtime}\ncontrol:\n")
    path = tmp_path / "pendubot.yaml"
    path.write_text(text)
    runtime = build(path)
    assert runtime.spec.codegen.parameters == "runtime"
    assert b.spec.codegen.parameters == "literal"
    files = generate(runtime)
    assert "pendubot_params.c" in files
    assert "const pendubot_params pendubot_params_default = {" in files["pendubot_params.c"]
    assert "pendubot_params" not in "".join(generate(runtime, parameters="literal").values())
    literal = generate(b)
    assert "pendubot_params" not in "".join(literal.values())


def test_firmware_app_runs_on_the_defaults(tmp_path: Path) -> None:
    """The firmware app, unchanged, over the runtime C (its glue passes the defaults): the
    pendubot swings up and settles on the host as the literal build does."""
    require_gcc()
    from modelgen.firmware.run import run_firmware

    b = built(PENDUBOT)
    runs = {
        mode: run_firmware(b, "host", 5.0, tmp_path / mode, parameters=mode)
        for mode in ("literal", "runtime")
    }
    assert runs["runtime"].summary["parameters"] == "runtime"
    assert (tmp_path / "runtime" / "build-host" / "pendubot_params.c").is_file()
    assert not (tmp_path / "literal" / "build-host" / "pendubot_params.c").exists()
    for mode, r in runs.items():
        assert r.summary["settled"], f"{mode}: did not settle"
    times = [r.summary["settle_time"] for r in runs.values()]
    assert abs(times[0] - times[1]) < 0.05, f"settle times {times}"


def test_derive_flag_writes_the_runtime_c(tmp_path: Path, monkeypatch, capsys) -> None:
    """``derive --parameters runtime`` writes ``<name>_params.c`` and the runtime header; the
    flag overrides the model file (literal here) and is refused with another value."""
    real = modelgen.pipeline.build

    def cached(path, plans=None, progress=None):
        with monkeypatch.context() as m:  # helpers_c builds through the real one
            m.setattr(modelgen.pipeline, "build", real)
            return built(Path(path))

    monkeypatch.setattr(modelgen.pipeline, "build", cached)
    assert main(["derive", str(PENDUBOT), "--out", str(tmp_path), "--parameters", "runtime"]) == 0
    folder = tmp_path / "pendubot"
    assert "pendubot_params.c" in capsys.readouterr().out
    assert (folder / "pendubot_params.c").read_text() == generate(
        built(PENDUBOT), parameters="runtime"
    )["pendubot_params.c"]
    assert "const pendubot_params *prm" in (folder / "pendubot.h").read_text()
    assert main(["derive", str(PENDUBOT), "--out", str(tmp_path), "--parameters", "fast"]) == 2
    assert "--parameters: invalid choice: 'fast'" in capsys.readouterr().err


def test_nothing_to_read_at_run_time_is_a_model_error(tmp_path: Path) -> None:
    """A model without parameters, controller or estimator has no struct to generate (C has
    no empty struct): one located error, not an internal one."""
    path = tmp_path / "bare.yaml"
    path.write_text(
        "name: bare\ncoordinates: [q]\ncodegen: {parameters: runtime}\n"
        "mass_matrix: [[1]]\nbias: [sin(q)]\nequilibria:\n  down: {q: 0}\n"
    )
    b = build(path)
    with pytest.raises(ModelError, match="codegen.parameters: runtime: the model has no"):
        generate(b)
    assert "bare_model.c" in generate(b, parameters="literal")


@pytest.mark.parametrize("scalar", ["double", "float"])
@pytest.mark.parametrize("name", ["pendubot", "furuta"])
def test_default_numbers_are_the_literal_builds(name: str, scalar: str) -> None:
    """The struct's designed values print as the literal build prints them: the model's
    decimals exact (``0.01``, never ``0.010000000000000002``), the estimator's P0, R and R_max
    the same literals."""
    from modelgen.codegen.lower import lower_estimator, lower_params

    b = built(ROOT / "models" / f"{name}.yaml")
    literals = lower_params(b, scalar).literals
    est = lower_estimator(b, scalar)
    assert est is not None
    assert literals["estimator"]["p0"] == est.p0
    assert literals["estimator"]["r"] == est.r
    assert not any(
        re.search(r"0000000000\d", t) for f in literals.values() for v in f.values() for t in v
    )
