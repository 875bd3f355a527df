"""The estimator's innovation gate and restart on every shipped model, in C and in Python.

Each model balances at its upright equilibrium (or rests, without a balance design) in a closed
loop of the generated C plant, controller and estimator (exact outputs: with encoder
quantisation the closed loop's limit cycle drifts in phase after any perturbation, and two runs
are no longer comparable sample by sample). Into the outputs go, in turn: a single +1000 rad (m)
glitch, a single +10, a NaN, and a burst of four (+1000 on every output, -10, NaN, +1000). The
estimate must be back within ``TOL`` of the clean run's within ``RECOVERY`` samples of each,
the controller must never return FAULT, and the rejection counter must count each glitch. The
numpy reference, fed the same measurements, must equal the C filter step for step (estimate,
status, counters). Without the gate a +1000 rad glitch on the pendubot drives the estimate to
1e27 and the controller to FAULT; +10 rad costs 290 samples.
"""

from __future__ import annotations

import math
from pathlib import Path

import helpers_c
import numpy as np
import pytest
from scipy.stats import chi2

from modelgen.codegen.build import build_c
from modelgen.codegen.render import generate
from modelgen.control.estimator import (
    STATUS_REJECTED,
    STATUS_RESET,
    PyEstimator,
)
from modelgen.control.reference import Mode
from modelgen.errors import ModelError
from modelgen.model.load import load_text
from modelgen.model.spec import Gate

# the whole file is in the slow tier (docs/development.md#tests)
pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = [p for p in helpers_c.SEED_MODELS if "sample_time" in p.read_text()]
#: samples after a glitch (after the last of a burst) within which the estimate is back
RECOVERY = 50
#: |glitched - clean| per state, relative to max(1, |clean|), once recovered
TOL = 1e-3
#: where each event starts, and the glitches (output index -> value added; NaN replaces)
EVENTS = (
    (100, [{0: 1000.0}]),
    (200, [{0: 10.0}]),
    (300, [{0: math.nan}]),
    (400, [{"all": 1000.0}, {-1: -10.0}, {0: math.nan}, {0: 1000.0}]),
)
TICKS = 500


def start(b) -> np.ndarray:
    """Near the balance equilibrium (each coordinate 0.01 off), else at the first
    equilibrium at rest."""
    x_eq = b.design.x_eq if b.design is not None else next(iter(b.analysis.equilibria.values()))
    x0 = np.array(x_eq, dtype=float)
    x0[b.numeric.iq] += 0.01
    return x0


def glitched(y: np.ndarray, k: int) -> np.ndarray:
    """The measurement of tick ``k`` with that tick's glitch, if any."""
    y = y.copy()
    for at, burst in EVENTS:
        if at <= k < at + len(burst):
            for i, v in burst[k - at].items():
                idx = range(len(y)) if i == "all" else [i]
                for j in idx:
                    y[j] = v if math.isnan(v) else y[j] + v
    return y


def n_glitches() -> int:
    return sum(len(burst) for _, burst in EVENTS)


def loop(b, scalar: str, glitch: bool):
    """The closed loop for ``TICKS`` ticks: per tick the measurement fed to the estimator,
    the command it was given (the last tick's), its estimate, status, the counters and the
    controller's mode; and the estimator."""
    cm = build_c(b, scalar)
    est = cm.estimator()
    ctl = cm.controller() if b.design is not None else None
    dt = b.spec.control.sample_time
    x = start(b)
    est.init(x)
    u = np.zeros(cm.nu)
    log: dict[str, list] = {k: [] for k in ("y", "u", "xhat", "status", "rejected", "mode")}
    for k in range(TICKS):
        y = cm.outputs(x, u)
        if glitch:
            y = glitched(y, k)
        xh, status = est.step(y, u)
        for key, v in (("y", y), ("u", u), ("xhat", xh), ("status", status)):
            log[key].append(v)
        log["rejected"].append(int(est.state.rejected))
        if ctl is not None:
            u, mode = ctl.step(xh, k * dt)
            log["mode"].append(mode)
        for _ in range(4):
            x = cm.rk4_step(x, u, dt / 4)
    return {k: np.array(v) for k, v in log.items()}, est


_RUNS: dict = {}


def runs(path: Path, scalar: str = "double"):
    """(clean, glitched) loops of the model, once per process."""
    key = (path, scalar)
    if key not in _RUNS:
        b = helpers_c.built(path)
        _RUNS[key] = (loop(b, scalar, False)[0], loop(b, scalar, True))
    return _RUNS[key]


@pytest.mark.parametrize("path", SHIPPED, ids=helpers_c.model_id)
def test_glitches_cost_a_short_excursion(path: Path) -> None:
    """Each glitch, NaN and burst: the estimate back within TOL of the clean run's within
    RECOVERY samples, never FAULT, every glitch counted (and nothing else)."""
    b = helpers_c.built(path)
    clean, (bad, est) = runs(path)
    assert not np.any(clean["status"]), "the clean run rejected a sample"
    if b.design is not None:
        assert Mode.FAULT not in set(bad["mode"]), f"FAULT at {np.flatnonzero(bad['mode'] == 3)}"
    err = np.abs(bad["xhat"] - clean["xhat"]) / np.maximum(1.0, np.abs(clean["xhat"]))
    for at, burst in EVENTS:
        end = at + len(burst)
        after = err[end + RECOVERY : end + RECOVERY + 50]
        assert np.all(after <= TOL), (at, after.max(), np.argmax(after.max(axis=1)))
    assert bad["rejected"][-1] == est.state.rejected == n_glitches()
    assert np.all(bad["status"][[at for at, _ in EVENTS]] & STATUS_REJECTED)
    assert not np.any(bad["status"] & STATUS_RESET)


@pytest.mark.parametrize("path", SHIPPED, ids=helpers_c.model_id)
def test_reference_equals_the_generated_filter_through_glitches(path: Path) -> None:
    """The numpy reference on the glitched run's measurements: estimate (1e-9 relative),
    status and rejection count equal to the C filter's at every step."""
    b = helpers_c.built(path)
    _, (bad, _) = runs(path)
    pe = PyEstimator(b.numeric, b.estimator)
    pe.init(start(b))
    for k in range(TICKS):
        xp, sp = pe.step(bad["y"][k], bad["u"][k])
        assert sp == bad["status"][k], (k, sp, bad["status"][k])
        assert pe.rejected == bad["rejected"][k], k
        np.testing.assert_allclose(xp, bad["xhat"][k], rtol=1e-9, atol=1e-9, err_msg=f"step {k}")


def test_float_filter_rides_out_the_glitches() -> None:
    """The pendubot's float build (the firmware's type) through the same glitches."""
    path = ROOT / "models" / "pendubot.yaml"
    clean, (bad, est) = runs(path, "float")
    assert Mode.FAULT not in set(bad["mode"])
    err = np.abs(bad["xhat"] - clean["xhat"]) / np.maximum(1.0, np.abs(clean["xhat"]))
    for at, burst in EVENTS:
        end = at + len(burst)
        assert np.all(err[end + RECOVERY : end + RECOVERY + 50] <= TOL), at
    assert est.state.rejected == n_glitches()


def _jump(b, ticks: int, offset: float, scalar: str = "double"):
    """The filter at rest fed the rest's outputs, then from tick 10 on outputs moved by
    ``offset`` for good (an encoder re-zeroed): per tick (estimate, status, misses)."""
    est = build_c(b, scalar).estimator()
    x0 = start(b)
    est.init(x0)
    u = np.zeros(b.derived.nu)
    y0 = b.numeric.outputs(x0, u)
    out = []
    for k in range(ticks):
        y = y0 + (offset if k >= 10 else 0.0)
        xh, status = est.step(y, u)
        out.append((xh, status, int(est.state.misses), y))
    return out, est


@pytest.mark.parametrize("model", ["pendubot", "cartpole", "furuta"])
def test_rejections_in_a_row_restart_from_the_measurement(model: str) -> None:
    """A jump of the outputs that persists: rejected reset_after times in a row, then the
    filter restarts from the measurement (REJECTED | RESET, coordinates on y, P0), and the
    reference does the same."""
    b = helpers_c.built(ROOT / "models" / f"{model}.yaml")
    d = b.estimator
    K = d.reset_after
    out, est = _jump(b, 10 + K + 20, 5.0)
    status = [s for _, s, _, _ in out]
    assert status[:10] == [0] * 10
    assert status[10 : 9 + K] == [STATUS_REJECTED] * (K - 1)
    assert status[9 + K] == STATUS_REJECTED | STATUS_RESET
    assert all(s == 0 for s in status[10 + K :])
    assert [m for _, _, m, _ in out][9 + K : 11 + K] == [0, 0]
    xh, _, _, y = out[9 + K]
    for i, j in enumerate(d.y_coordinate):
        if j >= 0:
            assert xh[j] == y[i]
    assert est.state.rejected == K
    pe = PyEstimator(b.numeric, d)
    pe.init(start(b))
    for xc, sc, _, y in out:
        xp, sp = pe.step(y, np.zeros(b.derived.nu))
        assert sp == sc
        np.testing.assert_allclose(xp, xc, rtol=1e-9, atol=1e-9)
    assert pe.rejected == K and pe.misses == 0
    np.testing.assert_allclose(np.diag(pe.P), np.diag(est.P), rtol=1e-6)


def test_defaults_and_the_printed_threshold() -> None:
    """The default gate: probability 1 - 1e-9, scale 100, threshold scale^2 chi2.ppf for the
    outputs, printed in the header as <NAME>_EST_GATE; reset_after the samples of 20 ms, at
    least 5; the struct carries the counters."""
    for name, ny, after in (("pendubot", 2, 20), ("cartpole", 2, 5), ("furuta", 2, 5)):
        b = helpers_c.built(ROOT / "models" / f"{name}.yaml")
        d = b.estimator
        assert d.gate == Gate(0.999999999, 100.0, None)
        want = 100.0**2 * chi2.ppf(0.999999999, ny)
        assert want == pytest.approx(100.0**2 * chi2.isf(1e-9, ny), rel=1e-6)
        assert d.gate_threshold == pytest.approx(want, rel=1e-12)
        assert d.reset_after == after
        header = generate(b, "double")[f"{name}.h"]
        P = name.upper()
        line = next(x for x in header.splitlines() if x.startswith(f"#define {P}_EST_GATE "))
        assert float(line.split()[2]) == pytest.approx(want, rel=1e-12)
        assert f"#define {P}_EST_RESET_AFTER {after} " in header
        assert "unsigned long rejected;" in header and "int misses;" in header


BASE = """name: gated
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


def test_gate_key() -> None:
    est = lambda tail: load_text(BASE + "  estimator:\n" + tail, "m.yaml").control.estimator  # noqa: E731
    assert est("    substeps: 2\n").gate == Gate()
    assert est("    gate: true\n").gate == Gate()
    assert est("    gate: false\n").gate is None
    assert est("    gate: 0.9999\n").gate == Gate(probability=0.9999)
    got = est("    gate: {probability: 0.99, scale: 3, reset_after: 7}\n").gate
    assert got == Gate(0.99, 3.0, 7)
    assert load_text(BASE, "m.yaml").control.estimator is None  # the design's default: on


@pytest.mark.parametrize(
    "tail, key",
    [
        ("gate: 0.5", "control.estimator.gate"),
        ("gate: 1", "control.estimator.gate"),
        ("gate: null", "control.estimator.gate"),
        ("gate: [0.99]", "control.estimator.gate"),
        ("gate: {probability: 0.8}", "control.estimator.gate.probability"),
        ("gate: {scale: 0.5}", "control.estimator.gate.scale"),
        ("gate: {scale: 1e7}", "control.estimator.gate.scale"),
        ("gate: {reset_after: 0}", "control.estimator.gate.reset_after"),
        ("gate: {reset_after: 2.5}", "control.estimator.gate.reset_after"),
        ("gate: {reset_after: 10001}", "control.estimator.gate.reset_after"),
        ("gate: {limit: 3}", "control.estimator.gate.limit"),
    ],
)
def test_bad_gate_key(tail: str, key: str) -> None:
    with pytest.raises(ModelError) as exc:
        load_text(BASE + "  estimator:\n    " + tail + "\n", "m.yaml")
    assert f": {key}: " in str(exc.value)


def test_without_a_gate_only_non_finite_samples_are_rejected(tmp_path: Path) -> None:
    """``gate: false``: the +1000 glitch goes in (as before the gate), a NaN is still
    rejected and counted; C and the reference agree."""
    text = (ROOT / "models" / "pendubot.yaml").read_text()
    old = "    process_noise: {theta1_dot: 0.02, theta2_dot: 0.02}\n"
    assert old in text
    path = tmp_path / "pendubot.yaml"
    path.write_text(text.replace(old, old + "    gate: false\n"))
    b = helpers_c.built(path)
    assert b.estimator.gate is None and b.estimator.gate_threshold == math.inf
    assert "_EST_GATE" not in generate(b, "double")["pendubot.h"]
    ce, pe = build_c(b).estimator(), PyEstimator(b.numeric, b.estimator)
    x0 = start(b)
    ce.init(x0)
    pe.init(x0)
    y0 = b.numeric.outputs(x0)
    u = np.zeros(1)
    for y in (y0, y0 + [1000.0, 0.0]):
        xc, sc = ce.step(y, u)
        xp, sp = pe.step(y, u)
        assert sc == sp == 0
        np.testing.assert_allclose(xc, xp, rtol=1e-9)
    assert np.max(np.abs(xc)) > 100  # the glitch went in
    nan = np.array([math.nan, y0[1]])
    assert ce.step(nan, u)[1] == pe.step(nan, u)[1] == STATUS_REJECTED
    assert ce.state.rejected == pe.rejected == 1


def test_a_rejected_sample_does_not_enter_the_noise_tuning() -> None:
    """``adapt`` (the cart-pole's): a glitch the gate rejects leaves R and the innovation
    averages exactly as a NaN sample does (neither is used); an accepted sample moves them."""
    b = helpers_c.built(ROOT / "models" / "cartpole.yaml")
    assert b.estimator.adapt is not None
    x0 = start(b)
    u = np.zeros(b.derived.nu)
    y0 = b.numeric.outputs(x0, u)
    ends = []
    for odd in (y0 + 1000.0, np.full_like(y0, math.nan), y0 + 1e-4):
        ce = build_c(b).estimator()
        ce.init(x0)
        for y in (y0, y0, odd):
            _, status = ce.step(y, u)
        ends.append((status, ce.R.copy(), np.array(list(ce.state.nu_sq))))
    (s_glitch, r_glitch, sq_glitch), (s_nan, r_nan, sq_nan), (s_ok, r_ok, sq_ok) = ends
    assert s_glitch == s_nan == STATUS_REJECTED and s_ok == 0
    np.testing.assert_array_equal(r_glitch, r_nan)
    np.testing.assert_array_equal(sq_glitch, sq_nan)
    assert not np.array_equal(sq_ok, sq_nan)
