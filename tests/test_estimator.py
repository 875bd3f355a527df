"""The generated extended Kalman filter (``<name>_estimator.c``) against its numpy reference.

Step for step on a closed-loop swing-up with encoder-quantised measurements (double: 1e-10
relative, float: loose), convergence from a wrong start, the safety of the step for
non-finite and absurd inputs, and the ``control.estimator`` key of the model file.
"""

from __future__ import annotations

import math
from pathlib import Path

import helpers_c
import numpy as np
import pytest

from modelgen.codegen.build import build_c
from modelgen.codegen.render import generate
from modelgen.control.estimator import (
    ANGLE_STD,
    COUNTS_PER_REV,
    LINEAR_STD,
    PULLEY_RADIUS,
    STATUS_REJECTED,
    STATUS_RESET,
    PyEstimator,
)
from modelgen.control.laws import periodic_coordinates
from modelgen.errors import ModelError
from modelgen.model.load import load_text
from modelgen.model.spec import Adapt
from modelgen.sim.simulate import initial_state, simulate

# the whole file is in the slow tier (docs/development.md#tests)
pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
MODELS = ("cartpole", "furuta", "pendubot")
#: seconds of the swing-up run the filters are compared on
DURATION = {"cartpole": 2.0, "furuta": 1.5, "pendubot": 1.0}
_RUNS: dict = {}


def built(model: str):
    """``models/<model>.yaml`` built once per process (``helpers_c.built``)."""
    return helpers_c.built(ROOT / "models" / f"{model}.yaml")


def measurements(model: str):
    """A closed-loop swing-up (C plant, C controller) and its encoder readings: each output
    quantised to 8192 counts/rev (cart through a 1 cm pulley), at the centre of the count."""
    if model not in _RUNS:
        b = built(model)
        run = simulate(b, initial_state(b), DURATION[model], plant="c")
        per = periodic_coordinates(b.derived)
        step = np.array(
            [
                2 * math.pi / COUNTS_PER_REV * (1 if y in per else PULLEY_RADIUS)
                for y in b.derived.outputs
            ]
        )
        y = np.array([b.numeric.outputs(x) for x in run.x])
        y = (np.floor(y / step) + 0.5) * step
        u_prev = np.vstack([np.zeros((1, b.derived.nu)), run.u[:-1]])
        _RUNS[model] = (run, y, u_prev)
    return _RUNS[model]


def x_start(model: str) -> np.ndarray:
    """The down equilibrium with the velocities and extra states unknown (0)."""
    b = built(model)
    x0 = np.zeros(b.derived.nx)
    iq = b.numeric.iq
    x0[iq] = initial_state(b)[iq]
    return x0


def _lockstep(ce, pe, y, u_prev, rel: float):
    """Step the generated filter ``ce`` and the reference ``pe`` together over the outputs
    ``y`` (inputs ``u_prev``): both status 0 and the estimates within ``rel * max(|py|, 1)``
    at every step, which is yielded for further checks."""
    for k in range(len(y)):
        xc, sc = ce.step(y[k], u_prev[k])
        xp, sp = pe.step(y[k], u_prev[k])
        assert sc == sp == 0, (k, sc, sp)
        bad = np.abs(xc - xp) > rel * np.maximum(np.abs(xp), 1.0)
        assert not bad.any(), f"step {k}, state {np.flatnonzero(bad)[0]}: {xc} vs {xp}"
        yield k


@pytest.mark.parametrize("scalar, rel", [("double", 1e-10), ("float", 5e-3)])
@pytest.mark.parametrize("model", MODELS)
def test_generated_filter_equals_the_reference(model: str, scalar: str, rel: float) -> None:
    """Every step of a swing-up: C estimate and covariance against the numpy reference.

    Tolerance: |c - py| <= rel * max(|py|, 1) per element (state units). Observed on these
    runs: double <= 1e-13, float <= 4e-4 (single precision covariance updates).
    """
    b = built(model)
    run, y, u_prev = measurements(model)
    ce, pe = build_c(b, scalar).estimator(), PyEstimator(b.numeric, b.estimator)
    ce.init(x_start(model))
    pe.init(x_start(model))
    for k in _lockstep(ce, pe, y, u_prev, rel):
        if scalar == "double":
            Pc, Pp = ce.P, pe.P
            np.testing.assert_allclose(
                Pc,
                Pp,
                rtol=1e-8,
                atol=1e-12 * np.max(np.abs(Pp)),
                err_msg=f"covariance at step {k}",
            )


def test_input_noise_enters_the_covariance_through_bd(tmp_path: Path) -> None:
    """``control.estimator.input_noise``: Qd = diag(process^2) dt + Bd diag(sigma_u^2) Bd',
    Bd the ZOH input matrix at the balance equilibrium; the generated filter with it equals
    the reference step for step (double) on the pendubot's swing-up."""
    text = (ROOT / "models" / "pendubot.yaml").read_text()
    old = "    process_noise: {theta1_dot: 0.02, theta2_dot: 0.02}\n"
    assert old in text
    path = tmp_path / "pendubot.yaml"
    path.write_text(text.replace(old, old + "    input_noise: {tau: 0.01}\n"))
    b = helpers_c.built(path)
    d = b.estimator
    Bd = b.analysis.discrete.Bd
    np.testing.assert_allclose(
        d.Qd, np.diag(d.process**2 * d.dt) + 1e-4 * Bd @ Bd.T, rtol=1e-12, atol=1e-24
    )
    assert d.Qd[3, 3] > 10 * d.qd[3]  # the elbow velocity's kick dominates its variance
    run, y, u_prev = measurements("pendubot")
    ce, pe = build_c(b, "double").estimator(), PyEstimator(b.numeric, b.estimator)
    ce.init(x_start("pendubot"))
    pe.init(x_start("pendubot"))
    for k in range(len(run.t)):
        xc, _ = ce.step(y[k], u_prev[k])
        xp, _ = pe.step(y[k], u_prev[k])
        np.testing.assert_allclose(xc, xp, rtol=1e-10, atol=1e-10, err_msg=f"step {k}")
        np.testing.assert_allclose(ce.P, pe.P, rtol=1e-8, atol=1e-12 * np.max(np.abs(pe.P)))
    # and it changes the filter: without it the estimate differs
    plain = PyEstimator(built("pendubot").numeric, built("pendubot").estimator)
    plain.init(x_start("pendubot"))
    for k in range(len(run.t)):
        xq, _ = plain.step(y[k], u_prev[k])
    assert np.max(np.abs(xq - xp)) > 1e-6


@pytest.mark.parametrize("model", MODELS)
def test_filter_converges_on_quantised_measurements(model: str) -> None:
    """From a wrong start (velocities and extra states 0, coordinates 0.02 off), with the
    plant swinging up, the float filter's error shrinks to a few encoder counts on the
    coordinates and a small fraction of the swing's speed on the rest."""
    b = built(model)
    run, y, u_prev = measurements(model)
    ce = build_c(b, "float").estimator()
    iq = b.numeric.iq
    rest = np.setdiff1d(np.arange(b.derived.nx), iq)
    x0 = x_start(model)
    x0[iq] += 0.02
    ce.init(x0)
    xh = np.array([ce.step(y[k], u_prev[k])[0] for k in range(len(run.t))])
    err = np.abs(xh - run.x)
    late = run.t >= 0.5
    assert err[0, iq].max() < 1e-3  # the first update moves the coordinates onto y
    assert np.all(err[late][:, iq].max(axis=0) < 10 * ANGLE_STD * math.sqrt(12)), err[late].max(0)
    speed = np.abs(run.x[:, rest]).max(axis=0)
    assert np.all(err[late][:, rest].max(axis=0) < 0.05 * speed), (err[late].max(0), speed)
    P = ce.P
    assert np.allclose(P, P.T) and np.all(np.linalg.eigvalsh(P.astype(float)) > 0)


@pytest.mark.parametrize("model", MODELS)
def test_non_finite_measurement_is_rejected_not_propagated(model: str) -> None:
    b = built(model)
    for scalar in ("double", "float"):
        ce = build_c(b, scalar).estimator()
        ce.init(x_start(model))
        ny = len(b.derived.outputs)
        y0 = b.numeric.outputs(x_start(model))
        ce.step(y0, np.zeros(b.derived.nu))
        for bad in (math.nan, math.inf, -math.inf):
            y = y0.copy()
            y[ny - 1] = bad
            x, status = ce.step(y, np.zeros(b.derived.nu))
            assert status == STATUS_REJECTED and np.all(np.isfinite(x)), (scalar, bad, x)
        x, status = ce.step(y0, np.full(b.derived.nu, math.nan))  # NaN input taken as 0
        assert status == 0 and np.all(np.isfinite(x))


@pytest.mark.parametrize("model", MODELS)
def test_covariance_gone_bad_resets(model: str) -> None:
    """A corrupted covariance (NaN, or a huge estimate the model cannot integrate) gives a
    RESET: a restart at rest from the measurement (each coordinate an output measures set to
    it, the other coordinates those before the step, velocities and extra states 0), finite,
    with the initial covariance."""
    b = built(model)
    d = b.estimator
    cm = build_c(b, "float")
    ce = cm.estimator()
    ce.init(x_start(model))
    y0 = b.numeric.outputs(x_start(model))
    u0 = np.zeros(b.derived.nu)
    ce.step(y0, u0)
    before = ce.step(y0, u0)[0]
    ce.state.P[0] = math.nan
    y1 = y0 + 1e-3  # the measurement the restart takes its coordinates from
    x, status = ce.step(y1, u0)
    want = np.zeros(cm.nx)
    want[b.numeric.iq] = before[b.numeric.iq]
    for i, y in enumerate(b.derived.outputs):
        if y in b.derived.q:
            want[b.derived.state_index(y)] = y1[i]
    assert status & STATUS_RESET
    np.testing.assert_allclose(x, want, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(np.diag(ce.P), d.p0, rtol=1e-6)
    for i in range(cm.nx):  # velocities of 1e30: the prediction overflows
        ce.state.x[i] = 1e30
    x, status = ce.step(y0, u0)
    assert status & STATUS_RESET and np.all(np.isfinite(x))
    x, status = ce.step(y0, u0)  # and it goes on from there
    assert np.all(np.isfinite(x))
    pe = PyEstimator(b.numeric, b.estimator)
    pe.init(x_start(model))
    pe.step(y0, u0)
    pe.x[:] = 1e30
    assert pe.step(y0, u0)[1] & STATUS_RESET


def test_init_replaces_non_finite_entries() -> None:
    b = built("furuta")
    ce = build_c(b, "double").estimator()
    ce.init([math.nan, 1.0, math.inf, 0.0, 0.0])
    x, _ = ce.step([0.0, 1.0], [0.0])
    assert np.all(np.isfinite(x))


def test_defaults_and_files() -> None:
    """Documented defaults; emitted beside the other files with the prefix, in both types."""
    d = built("cartpole").estimator
    assert d.measurement[0] == pytest.approx(LINEAR_STD)  # x, through the pulley
    assert d.measurement[1] == pytest.approx(ANGLE_STD)  # theta
    assert ANGLE_STD == pytest.approx(2 * math.pi / 8192 / math.sqrt(12))
    assert built("furuta").estimator.substeps == 3  # motor pole -939 1/s at 150 Hz
    assert built("pendubot").estimator.substeps == 1
    for scalar in ("double", "float"):
        files = generate(built("furuta"), scalar)
        text = files["furuta_estimator.c"]
        assert "furuta_estimator_step(furuta_estimator *e" in text
        assert "furuta_estimator;" in files["furuta.h"]
        assert ("1.0f" in text) == (scalar == "float")
        assert "malloc" not in text and "static " in text


BASE = """name: mpend
coordinates: [th]
inputs: [u]
parameters: {g: 9.81, l: 1.0, m: 1.0}
gravity: [0, -g]
bodies:
  b: {mass: m, com: [l*sin(th), -l*cos(th)]}
forces: {th: u}
control:
  sample_time: 0.01
"""


def test_estimator_key_sets_the_noise_levels() -> None:
    spec = load_text(
        BASE + "  estimator:\n    process_noise: {th_dot: 0.3}\n"
        "    measurement_noise: 0.001\n    initial_std: [0.5, 2]\n    substeps: 4\n"
        "    input_noise: {u: 0.1}\n    latency: 0.02\n"
    )
    est = spec.control.estimator
    assert est.process_noise == {"th_dot": 0.3}
    assert est.measurement_noise == {0: 0.001}
    assert est.initial_std == {"th": 0.5, "th_dot": 2.0}
    assert est.substeps == 4
    assert est.input_noise == {"u": 0.1}
    assert est.latency == 0.02


@pytest.mark.parametrize(
    "tail, key",
    [
        ("  estimator:\n    process_noise: {nope: 1}\n", "control.estimator.process_noise.nope"),
        ("  estimator:\n    process_noise: {th: -1}\n", "control.estimator.process_noise.th"),
        ("  estimator:\n    measurement_noise: [1, 2]\n", "control.estimator.measurement_noise"),
        ("  estimator:\n    initial_std: [1]\n", "control.estimator.initial_std"),
        ("  estimator:\n    substeps: 0\n", "control.estimator.substeps"),
        ("  estimator:\n    gain: 3\n", "control.estimator.gain"),
        ("  estimator:\n    input_noise: {th: 1}\n", "control.estimator.input_noise.th"),
        ("  estimator:\n    input_noise: {u: 0}\n", "control.estimator.input_noise.u"),
        ("  estimator:\n    latency: 0.015\n", "control.estimator.latency"),
        ("  estimator:\n    process_noise: {th: 1e7}\n", "control.estimator.process_noise.th"),
        ("  estimator:\n    initial_std: [1, 1e300]\n", "control.estimator.initial_std.1"),
        ("  estimator:\n    latency: -0.01\n", "control.estimator.latency"),
        ("  estimator:\n    latency: 0.65\n", "control.estimator.latency"),
        ("  estimator:\n    adapt: {window: 0.001}\n", "control.estimator.adapt.window"),
        ("  estimator:\n    adapt: {window: 4000}\n", "control.estimator.adapt.window"),
        ("  estimator:\n    adapt: {rate: 0}\n", "control.estimator.adapt.rate"),
        ("  estimator:\n    adapt: {rate: 101}\n", "control.estimator.adapt.rate"),
        ("  estimator:\n    adapt: {max_ratio: 0.5}\n", "control.estimator.adapt.max_ratio"),
        ("  estimator:\n    adapt: {max_ratio: 1e10}\n", "control.estimator.adapt.max_ratio"),
        ("  estimator:\n    adapt: {speed: 1}\n", "control.estimator.adapt.speed"),
        ("  estimator:\n    adapt: 3\n", "control.estimator.adapt"),
        ("  estimator:\n    adapt: null\n", "control.estimator.adapt"),
        ("  estimator:\n    encoder_counts: 2\n", "control.estimator.encoder_counts"),
        ("  estimator:\n    encoder_counts: 4096.5\n", "control.estimator.encoder_counts"),
        ("  estimator:\n    encoder_counts: 4294967296\n", "control.estimator.encoder_counts"),
        ("  estimator:\n    pulley_radius: 0\n", "control.estimator.pulley_radius"),
        ("  estimator:\n    pulley_radius: 100\n", "control.estimator.pulley_radius"),
    ],
)
def test_bad_estimator_key(tail: str, key: str) -> None:
    with pytest.raises(ModelError) as exc:
        load_text(BASE + tail, "m.yaml")
    assert f": {key}: " in str(exc.value)


def test_input_noise_whose_variance_overflows_is_refused(tmp_path: Path) -> None:
    """An actuator noise that Bd turns into a variance beyond what float prints (a 1e-20 kg
    pendulum): one located error, not a C file with an out-of-range literal."""
    from modelgen.pipeline import build

    text = BASE.replace("m: 1.0", "m: 1e-20") + (
        "  estimator:\n    input_noise: {u: 1}\nequilibria:\n  down: {th: 0}\n"
    )
    path = tmp_path / "m.yaml"
    path.write_text(text)
    with pytest.raises(ModelError) as exc:
        build(path)
    assert ": control.estimator.input_noise: " in str(exc.value)


def test_estimator_needs_a_sample_time() -> None:
    text = BASE.replace("  sample_time: 0.01\n", "  estimator: {}\n")
    with pytest.raises(ModelError) as exc:
        load_text(text, "m.yaml")
    assert "control.estimator: an estimator needs control.sample_time" in str(exc.value)


@pytest.mark.parametrize("model", MODELS)
def test_latency_prediction_equals_the_reference(model: str) -> None:
    """``<name>_estimator_predict`` against ``PyEstimator.predict`` (and both against RK4 by
    hand for one case), over 0..4 ticks of random command history, and the history push."""
    b = built(model)
    ce, pe = build_c(b).estimator(), PyEstimator(b.numeric, b.estimator)
    d, num = pe.design, b.numeric
    rng = np.random.default_rng(3)
    x_eq = np.asarray(b.design.x_eq, dtype=float)
    lim = np.array([b.spec.control.limits.get(n, (-1.0, 1.0))[1] for n in b.spec.inputs])
    for ticks in range(5):
        for _ in range(3):
            xhat = x_eq + 0.2 * rng.standard_normal(b.derived.nx)
            hist = lim * rng.uniform(-1, 1, (ticks + 1, b.derived.nu))
            xc, sc = ce.predict(xhat, hist)
            xp, sp = pe.predict(xhat, hist)
            assert sc == sp == 0
            np.testing.assert_allclose(xc, xp, rtol=1e-12, atol=1e-12)
            if ticks == 0:
                np.testing.assert_array_equal(xc, xhat)
    # by hand: two ticks ahead is the older command first, then the newer, substeps each
    xhat = x_eq + 0.1
    hist = np.outer([0.3, -0.2, 0.9], lim)
    x = xhat.copy()
    for u in (hist[1], hist[0]):
        for _ in range(d.substeps):
            x = num.rk4_step(x, u, d.dt / d.substeps)
    np.testing.assert_allclose(ce.predict(xhat, hist)[0], x, rtol=1e-12, atol=1e-12)
    # a non-finite command in flight is taken as 0, the one of the last tick is not used
    bad = hist.copy()
    bad[1] = np.nan
    bad[2] = np.inf
    zero = hist.copy()
    zero[1] = 0.0
    np.testing.assert_allclose(ce.predict(xhat, bad)[0], ce.predict(xhat, zero)[0], rtol=0, atol=0)
    np.testing.assert_array_equal(pe.predict(xhat, bad)[0], pe.predict(xhat, zero)[0])
    # a prediction that overflows gives the estimate back, flagged
    huge = x_eq + 1e300
    for x_ahead, status in (ce.predict(huge, hist), pe.predict(huge, hist)):
        assert status == 2 and np.array_equal(x_ahead, huge)
    # push: the history one tick older, the new command first
    new = lim * 0.5
    np.testing.assert_array_equal(ce.push(hist, new), np.vstack([new, hist[:-1]]))


def _adaptive(tmp_path: Path, adapt: str = "true"):
    """models/pendubot.yaml with ``control.estimator.adapt`` set."""
    text = (ROOT / "models" / "pendubot.yaml").read_text()
    old = "    process_noise: {theta1_dot: 0.02, theta2_dot: 0.02}\n"
    assert old in text
    path = tmp_path / "pendubot.yaml"
    path.write_text(text.replace(old, old + f"    adapt: {adapt}\n"))
    return helpers_c.built(path)


@pytest.mark.parametrize("scalar, rel", [("double", 1e-10), ("float", 5e-2)])
def test_adaptive_filter_equals_the_reference(tmp_path: Path, scalar: str, rel: float) -> None:
    """``control.estimator.adapt``: over the pendubot's swing-up with white noise of 20 encoder
    quantisation steps on its outputs, the generated filter's estimate and tuned R equal the
    reference's at every step, and R has risen to several times the design's.

    Float's tolerance is the fixed filter's on these noisy outputs: it too is 1.8 % off at the
    third tick, where the gain of the initial covariance (about 1/dt on the velocities) carries
    float's rounding of y - y(x) into them."""
    b = _adaptive(tmp_path)
    d = b.estimator
    assert d.adapt is not None and d.beta == pytest.approx(0.001 / 0.5)
    run, y, u_prev = measurements("pendubot")
    y = y + 20 * ANGLE_STD * np.random.default_rng(5).standard_normal(y.shape)
    ce, pe = build_c(b, scalar).estimator(), PyEstimator(b.numeric, b.estimator)
    ce.init(x_start("pendubot"))
    pe.init(x_start("pendubot"))
    for k in _lockstep(ce, pe, y, u_prev, rel):
        np.testing.assert_allclose(ce.R, pe.R, rtol=10 * rel, err_msg=f"R at step {k}")
    assert np.all(pe.R > 3 * d.r), pe.R / d.r  # 4.6 and 7.8 times, in 1 s at 15 1/s
    assert np.all(pe.R <= d.r_max)


def test_adaptation_follows_white_noise_and_returns_when_the_filter_lags(tmp_path) -> None:
    """The two directions of the whiteness rule, on the generated double filter.

    White noise of 30 quantisation steps on the outputs of a pendulum hanging at rest: the
    innovations alternate, R rises (by more than 30^2 / 10 of the design's) and the velocity
    estimate is quieter than with the design's R. Then the swing-up's clean, quantised
    outputs, from an estimate 0.02 rad off, with R started at its largest: the filter lags,
    its innovations persist, and R comes back down to within 10 times the design's."""
    b = _adaptive(tmp_path, "{rate: 1000}")
    d = b.estimator
    fixed = build_c(built("pendubot"), "double").estimator()
    ce = build_c(b, "double").estimator()
    x0 = np.zeros(b.derived.nx)
    x0[b.numeric.iq] = initial_state(b)[b.numeric.iq]  # hanging at rest, outputs constant
    y0 = b.numeric.outputs(x0)
    rng = np.random.default_rng(7)
    ce.init(x0)
    fixed.init(x0)
    vel = [b.derived.state_index(v) for v in b.derived.qd]
    err_a, err_f = [], []
    for _ in range(3000):
        y = y0 + 30 * ANGLE_STD * rng.standard_normal(len(y0))
        err_a.append(ce.step(y, np.zeros(1))[0][vel])
        err_f.append(fixed.step(y, np.zeros(1))[0][vel])
    assert np.all(ce.R > 90 * d.r), ce.R / d.r
    rms = lambda e: float(np.sqrt(np.mean(np.square(e[-1000:]))))  # noqa: E731
    assert rms(np.array(err_a)) < 0.5 * rms(np.array(err_f))
    run, y, u_prev = measurements("pendubot")
    wrong = x_start("pendubot")
    wrong[b.numeric.iq] += 0.02
    ce.init(wrong)
    for i in range(len(d.r)):
        ce.state.R[i] = d.r_max[i]
    for k in range(len(run.t)):
        ce.step(y[k], u_prev[k])
    assert np.all(ce.R < 10 * d.r), ce.R / d.r


def test_adapt_key() -> None:
    """``adapt: true`` gives the defaults, ``false`` none, a mapping its values."""
    est = lambda tail: load_text(BASE + "  estimator:\n" + tail, "m.yaml").control.estimator  # noqa: E731
    assert est("    adapt: true\n").adapt == Adapt()
    assert est("    adapt: false\n").adapt is None
    assert est("    measurement_noise: 0.001\n").adapt is None
    got = est("    adapt: {window: 0.2, rate: 5, max_ratio: 100}\n").adapt
    assert got == Adapt(window=0.2, rate=5.0, max_ratio=100.0)


def test_encoder_keys_set_the_quantisation_everywhere(tmp_path: Path) -> None:
    """``encoder_counts`` and ``pulley_radius``: the default measurement noise is their
    quantisation, and the counts the firmware glue and the robustness sweep read are theirs."""
    from modelgen.control.estimator import counts_per_unit, encoders
    from modelgen.firmware.run import glue_header

    text = (ROOT / "models" / "cartpole.yaml").read_text()
    old = "    adapt: true\n"
    assert old in text
    path = tmp_path / "cartpole.yaml"
    path.write_text(text.replace(old, old + "    encoder_counts: 65536\n    pulley_radius: 0.02\n"))
    b, plain = helpers_c.built(path), built("cartpole")
    assert encoders(b.spec) == (65536, 0.02) and encoders(plain.spec) == (8192, 0.01)
    d, d0 = b.estimator, plain.estimator
    assert d.measurement[1] == pytest.approx(d0.measurement[1] / 8)  # theta
    assert d.measurement[0] == pytest.approx(d0.measurement[0] * 2 / 8)  # x, pulley
    np.testing.assert_allclose(
        counts_per_unit(b.spec, b.derived), counts_per_unit(plain.spec, plain.derived) * [4, 8]
    )
    glue = glue_header(b, np.zeros(b.derived.nx), 10)
    assert "65536 counts/rev" in glue and "0.02 m" in glue
