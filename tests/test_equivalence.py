"""The generated C against the Python reference, through cffi (``modelgen.codegen.build.build_c``).

For every model of ``models/`` and ``tests/models/``, in double and in float:

* one-step checks at 1,000 seeded random states (angles in [-pi, pi], positions in [-1, 1] m,
  velocities in [-5, 5], extra states such as currents in [-2, 2], inputs within their limits,
  t in [0, 10] s): dynamics, M, h, B, the Jacobian, one RK4 step, energy, outputs and the
  controller's input and mode, against ``NumericModel`` and ``PyController``. An element passes
  when ``|C - ref| <= tol * (1 + |ref|)``, tol = 1e-12 in double and 1e-4 in float. The samples
  are rounded to float32 first, so that both builds see exactly the reference's inputs.
* the C Jacobian also against central finite differences of ``NumericModel.dynamics``
  (tol 1e-6, same form; the difference quotient's own error is below 5e-8 on these models);
* every function at the origin and at every equilibrium: finite, and equal to the reference;
* closed-loop runs in lockstep: C controller + C plant (``rk4_step``) against Python
  controller + Python plant for 5 s at the model's sample time (1 ms without one), the input
  held over the sample, from a perturbed upright and, for models with a swing-up law, from
  ``down``: the same mode at every sample and states equal within 1e-9. The plant takes one
  RK4 step per sample unless RK4 would be unstable at that step (the Furuta's motor current,
  -938.6 1/s, at 150 Hz: |lambda dt| = 6.3 > 2.79), then the fewest equal substeps that are.

Failure messages name the model, the function, the sample (or step) and the element.
"""

from __future__ import annotations

import functools
import math
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import yaml
from helpers_c import ALL_MODELS, SCALARS, built, c_model, model_id

from modelgen.control.laws import periodic_coordinates
from modelgen.control.reference import MODE_NAMES, Mode, PyController

# the whole file is in the slow tier (docs/development.md#tests)
pytestmark = pytest.mark.slow

N_SAMPLES = 1000
TOL = {"double": 1e-12, "float": 1e-4}
FD_TOL = 1e-6
FD_STEP = 6e-6  # ~ eps**(1/3): central-difference truncation and rounding balanced
LOCKSTEP_TOL = 1e-9
DURATION = 5.0
DEFAULT_DT = 1e-3  # sample time of the lockstep runs for models without control.sample_time
OFFSET = 0.05  # initial offset of each coordinate from the balance equilibrium (rad or m)
RK4_STABLE = 2.0  # |lambda| dt below this keeps RK4 (real-axis limit 2.785) well inside

FUNCS = (
    "dynamics",
    "mass_matrix",
    "bias",
    "input_matrix",
    "jacobian_A",
    "jacobian_B",
    "rk4_step",
    "energy",
    "outputs",
    "controller_u",
    "controller_mode",
)


# -- data ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Samples:
    x: np.ndarray  # N x NX
    u: np.ndarray  # N x NU
    t: np.ndarray  # N
    dt: float  # RK4 step


def _f32(a):
    """Round to the nearest float32 (then exactly representable in both builds)."""
    return np.asarray(a, dtype=np.float32).astype(np.float64)


def sample_time(path: Path) -> float:
    return built(path).spec.control.sample_time or DEFAULT_DT


def state_box(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Sampling box per state: angles, positions, velocities, extra states."""
    dm = built(path).derived
    per = periodic_coordinates(dm)
    half = []
    for s in dm.states:
        if s in dm.q:
            half.append(math.pi if s in per else 1.0)
        elif s in dm.qd:
            half.append(5.0)
        else:
            half.append(2.0)
    half = np.array(half)
    return -half, half


def input_box(path: Path) -> tuple[np.ndarray, np.ndarray]:
    b = built(path)
    lo, hi = [], []
    for n in b.spec.inputs:
        a, c = b.spec.control.limits.get(n, (-np.inf, np.inf))
        lo.append(a if np.isfinite(a) else -1.0)
        hi.append(c if np.isfinite(c) else 1.0)
    return np.array(lo), np.array(hi)


@functools.cache
def samples(path: Path) -> Samples:
    dm = built(path).derived
    rng = np.random.default_rng(zlib.crc32(path.stem.encode()))
    xlo, xhi = state_box(path)
    ulo, uhi = input_box(path)
    x = _f32(rng.uniform(xlo, xhi, size=(N_SAMPLES, dm.nx)))
    u = _f32(rng.uniform(ulo, uhi, size=(N_SAMPLES, dm.nu)))
    t = _f32(rng.uniform(0.0, 10.0, size=N_SAMPLES))
    return Samples(x, u, t, float(_f32(sample_time(path))))


@functools.cache
def py_controller(path: Path) -> PyController | None:
    b = built(path)
    if b.design is None:
        return None
    return PyController(b.derived, b.laws)


def _evaluate(path: Path, xs, us, ts, dt, fns) -> dict[str, np.ndarray]:
    """Every function of FUNCS at each (x, u, t), through ``fns`` (reference or C)."""
    out: dict[str, list] = {f: [] for f in FUNCS}
    for x, u, t in zip(xs, us, ts, strict=True):
        out["dynamics"].append(fns.dynamics(x, u))
        out["mass_matrix"].append(fns.mass_matrix(x))
        out["bias"].append(fns.bias(x))
        out["input_matrix"].append(fns.input_matrix(x))
        A, B = fns.jacobian(x, u)
        out["jacobian_A"].append(A)
        out["jacobian_B"].append(B)
        out["rk4_step"].append(fns.rk4_step(x, u, dt))
        out["energy"].append(fns.energy(x))
        out["outputs"].append(fns.outputs(x, u))
        if fns.controller is not None:
            fns.controller.reset()
            uc, mode = fns.controller.step(x, float(t))
            out["controller_u"].append(uc)
            out["controller_mode"].append(mode)
    return {k: np.array(v, dtype=float) for k, v in out.items() if v}


class _Reference:
    """NumericModel and PyController behind the CModel method names."""

    def __init__(self, path: Path) -> None:
        num = built(path).numeric
        self.dynamics, self.mass_matrix, self.bias = num.dynamics, num.mass_matrix, num.bias
        self.input_matrix, self.jacobian, self.rk4_step = (
            num.input_matrix,
            num.jacobian,
            num.rk4_step,
        )
        self.energy, self.outputs = num.energy, num.outputs
        self.controller = py_controller(path)


class _C:
    def __init__(self, path: Path, scalar: str) -> None:
        self.m = c_model(path, scalar)
        self.controller = self.m.controller() if built(path).design is not None else None

    def __getattr__(self, name):
        return getattr(self.m, name)


@functools.cache
def reference(path: Path) -> dict[str, np.ndarray]:
    s = samples(path)
    return _evaluate(path, s.x, s.u, s.t, s.dt, _Reference(path))


@functools.cache
def c_results(path: Path, scalar: str) -> dict[str, np.ndarray]:
    s = samples(path)
    return _evaluate(path, s.x, s.u, s.t, s.dt, _C(path, scalar))


def finite_difference_jacobian(path: Path, x, u) -> tuple[np.ndarray, np.ndarray]:
    """Central differences of NumericModel.dynamics in x and in u."""
    f = built(path).numeric.dynamics
    cols = []
    for v, wrt in ((x, "x"), (u, "u")):
        J = []
        for j in range(len(v)):
            h = FD_STEP * max(1.0, abs(v[j]))
            e = np.zeros(len(v))
            e[j] = h
            plus, minus = (f(x + e, u), f(x - e, u)) if wrt == "x" else (f(x, u + e), f(x, u - e))
            J.append((plus - minus) / (2 * h))
        cols.append(np.array(J).T.reshape(len(x), len(v)))
    return cols[0], cols[1]


# -- comparison ------------------------------------------------------------------------------
def mismatches(got, want, tol: float) -> np.ndarray:
    """Boolean mask of elements failing ``|got - want| <= tol (1 + |want|)``; a NaN fails."""
    got, want = np.asarray(got, float), np.asarray(want, float)
    with np.errstate(invalid="ignore"):
        ok = np.abs(got - want) <= tol * (1.0 + np.abs(want))
    return ~ok


def assert_close(
    model: str, func: str, got, want, tol: float, what: str = "sample", detail=None
) -> None:
    """Fail with the first failing sample and element (and how many fail) when not close."""
    got, want = np.asarray(got, float), np.asarray(want, float)
    assert got.shape == want.shape, f"{model}: {func}: shape {got.shape} != {want.shape}"
    bad = mismatches(got, want, tol)
    if not bad.any():
        return
    first = np.argwhere(bad)[0]
    k, elem = int(first[0]), tuple(int(i) for i in first[1:])
    g, w = got[(k, *elem)], want[(k, *elem)]
    with np.errstate(invalid="ignore"):
        ratio = np.nanmax(np.abs(got - want) / (1.0 + np.abs(want)))
    extra = f"; {detail(k)}" if detail else ""
    n_bad = int(bad.reshape(len(bad), -1).any(axis=1).sum())
    pytest.fail(
        f"{model}: {func}: {what} {k}, element {elem if elem else '(scalar)'}: "
        f"C = {float(g)!r}, reference = {float(w)!r}, |diff| = {abs(g - w):.3e} > "
        f"{tol:g} * (1 + |ref|); {n_bad} of {len(got)} {what}s fail, worst "
        f"|diff| / (1 + |ref|) = {ratio:.3e}{extra}"
    )


def _sample_detail(path: Path):
    s = samples(path)

    def detail(k: int) -> str:
        return f"x = {s.x[k].tolist()}, u = {s.u[k].tolist()}, t = {float(s.t[k])!r}"

    return detail


# -- one-step checks -------------------------------------------------------------------------
CASES = [
    pytest.param(p, s, f, id=f"{model_id(p)}-{s}-{f}")
    for p in ALL_MODELS
    for s in SCALARS
    for f in FUNCS
]


@pytest.mark.parametrize(("path", "scalar", "func"), CASES)
def test_one_step(path: Path, scalar: str, func: str) -> None:
    if func.startswith("controller") and built(path).design is None:
        pytest.skip("model has no balance design, hence no controller")
    want = reference(path)[func]
    got = c_results(path, scalar)[func]
    if func == "controller_mode":
        bad = np.flatnonzero(got != want)
        if bad.size:
            k = int(bad[0])
            pytest.fail(
                f"{model_id(path)}: controller mode ({scalar}): sample {k}: "
                f"C {MODE_NAMES.get(int(got[k]))}, reference "
                f"{MODE_NAMES.get(int(want[k]))}; {bad.size} of {len(got)} differ; "
                f"{_sample_detail(path)(k)}"
            )
        return
    assert_close(
        model_id(path), f"{func} ({scalar})", got, want, TOL[scalar], detail=_sample_detail(path)
    )


@pytest.mark.parametrize("path", ALL_MODELS, ids=model_id)
def test_samples_cover_the_box(path: Path) -> None:
    """The sampled states span the box (guards against a degenerate sampler)."""
    s = samples(path)
    lo, hi = state_box(path)
    assert np.all(s.x.min(axis=0) < lo + 0.05 * (hi - lo))
    assert np.all(s.x.max(axis=0) > hi - 0.05 * (hi - lo))
    if py_controller(path) is not None:
        modes = set(reference(path)["controller_mode"].astype(int))
        assert modes, "no controller output"


@pytest.mark.parametrize("path", ALL_MODELS, ids=model_id)
def test_jacobian_against_finite_differences(path: Path) -> None:
    """The C Jacobian (double) against central differences of the reference dynamics."""
    s = samples(path)
    fd = [finite_difference_jacobian(path, x, u) for x, u in zip(s.x, s.u, strict=True)]
    got = c_results(path, "double")
    detail = _sample_detail(path)
    assert_close(
        model_id(path),
        "jacobian_A vs finite differences",
        got["jacobian_A"],
        np.array([a for a, _ in fd]),
        FD_TOL,
        detail=detail,
    )
    assert_close(
        model_id(path),
        "jacobian_B vs finite differences",
        got["jacobian_B"],
        np.array([b for _, b in fd]),
        FD_TOL,
        detail=detail,
    )


# -- special states --------------------------------------------------------------------------
def special_states(path: Path) -> list[tuple[str, np.ndarray]]:
    """The origin and every equilibrium of the model file (full state vectors)."""
    b = built(path)
    return [("origin", np.zeros(b.derived.nx))] + [
        (name, np.asarray(x, dtype=float)) for name, x in sorted(b.analysis.equilibria.items())
    ]


# (model file stem, function) -> reason: a known modelgen bug, xfail(strict) until fixed
SPECIAL_XFAIL: dict[tuple[str, str], str] = {}
SPECIAL_CASES = [
    pytest.param(
        p,
        f,
        id=f"{model_id(p)}-{f}",
        marks=[pytest.mark.xfail(strict=True, reason=SPECIAL_XFAIL[(p.stem, f)])]
        if (p.stem, f) in SPECIAL_XFAIL
        else [],
    )
    for p in ALL_MODELS
    for f in FUNCS
    if not f.startswith("controller")
]


@functools.cache
def special_results(path: Path) -> tuple[tuple[str, ...], np.ndarray, dict, dict]:
    """(names, states, reference, C double) at the special states, u = 0, t = 0."""
    names, xs = zip(*special_states(path), strict=True)
    xs = np.array(xs)
    us = np.zeros((len(xs), built(path).derived.nu))
    ts = np.zeros(len(xs))
    dt = sample_time(path)
    with np.errstate(all="ignore"):  # a 0/0 shows up as the NaN the test reports
        want = _evaluate(path, xs, us, ts, dt, _Reference(path))
    return names, xs, want, _evaluate(path, xs, us, ts, dt, _C(path, "double"))


@pytest.mark.parametrize(("path", "func"), SPECIAL_CASES)
def test_special_states(path: Path, func: str) -> None:
    """At the origin and at every equilibrium: finite, and C (double) equals the reference."""
    names, xs, ref, c = special_results(path)
    want, got = ref[func], c[func]
    for k, name in enumerate(names):
        for label, v in (("C", got[k]), ("reference", want[k])):
            assert np.all(np.isfinite(v)), (
                f"{model_id(path)}: {func} at {name} (x = {xs[k].tolist()}): {label} gives "
                f"non-finite {np.asarray(v).tolist()}"
            )
    assert_close(
        model_id(path),
        func,
        got,
        want,
        TOL["double"],
        what="special state",
        detail=lambda k: f"{names[k]}, x = {xs[k].tolist()}",
    )


# -- closed loop in lockstep -----------------------------------------------------------------
def plant_substeps(path: Path, dt: float) -> int:
    """RK4 steps per sample so that the fastest open-loop mode stays inside RK4's stability
    region (the Furuta's motor current, -938.6 1/s, needs 3 at 150 Hz; all others need 1)."""
    lins = built(path).analysis.linearizations.values()
    fastest = max((float(np.max(np.abs(lin.eigenvalues))) for lin in lins), default=0.0)
    return max(1, math.ceil(fastest * dt / RK4_STABLE))


def lockstep_start(path: Path, start: str) -> np.ndarray:
    """``upright``: x_eq with every coordinate offset by +-OFFSET (alternating sign), scaled
    down when the first balance command would exceed the input limits (the acrobot: |K| ~ 500
    against |tau| <= 4; a falling arm is chaotic and no lockstep tolerance would make sense), and
    for a trajectory law inside half its handover level (outside it, that law comes to rest
    first).
    ``down``: the model's ``down`` equilibrium."""
    b = built(path)
    dm = b.derived
    laws = py_controller(path).laws
    if start == "down":
        return dict(special_states(path))["down"]
    dx = np.zeros(dm.nx)
    for k, q in enumerate(dm.q):
        dx[dm.state_index(q)] = OFFSET * (1 if k % 2 == 0 else -1)
    u_first = np.abs(laws.K @ dx)
    limit = np.minimum(np.abs(laws.u_min), np.abs(laws.u_max))
    scale = float(np.min(np.where(u_first > limit, limit / np.maximum(u_first, 1e-300), 1.0)))
    if laws.trajectory is not None:  # inside the handover region, else the law comes to rest
        scale = min(scale, math.sqrt(0.5 * laws.trajectory.handover / float(dx @ laws.S @ dx)))
    return laws.x_eq + scale * dx


def _has_swingup(path: Path) -> bool:
    c = py_controller(path)
    return c is not None and (c.laws.swingup is not None or c.laws.trajectory is not None)


LOCKSTEP_CASES = [pytest.param(p, "upright", id=f"{model_id(p)}-upright") for p in ALL_MODELS]
# from down only where the model file has a swing-up law (read cheaply at collection)
LOCKSTEP_CASES += [
    pytest.param(p, "down", id=f"{model_id(p)}-down")
    for p in ALL_MODELS
    if "swingup" in (yaml.safe_load(p.read_text()).get("control") or {})
]


@pytest.mark.parametrize(("path", "start"), LOCKSTEP_CASES)
def test_closed_loop_lockstep(path: Path, start: str) -> None:
    if built(path).design is None:
        pytest.skip("model has no balance design, hence no controller")
    assert start == "upright" or _has_swingup(path)
    model = model_id(path)
    num = built(path).numeric
    cm = c_model(path, "double")
    cc, pc = cm.controller(), py_controller(path)
    pc.reset()  # a stateful controller (the PID's integrators): start both from init
    dt = sample_time(path)
    nsub = plant_substeps(path, dt)
    x_c = lockstep_start(path, start)
    x_p = x_c.copy()
    modes = []
    for k in range(round(DURATION / dt)):
        t = k * dt
        u_c, m_c = cc.step(x_c, t)
        u_p, m_p = pc.step(x_p, t)
        if m_c != m_p:
            pytest.fail(
                f"{model}: lockstep from {start}: step {k} (t = {t:.6g} s): mode C "
                f"{MODE_NAMES[m_c]}, Python {MODE_NAMES[m_p]}; x_C = {x_c.tolist()}"
            )
        modes.append(m_c)
        bad = mismatches(u_c, u_p, LOCKSTEP_TOL)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            pytest.fail(
                f"{model}: lockstep from {start}: step {k} (t = {t:.6g} s): input "
                f"{i}: C {u_c[i]!r}, Python {u_p[i]!r}"
            )
        for _ in range(nsub):
            x_c = cm.rk4_step(x_c, u_c, dt / nsub)
            x_p = num.rk4_step(x_p, u_p, dt / nsub)
        bad = mismatches(x_c, x_p, LOCKSTEP_TOL)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            pytest.fail(
                f"{model}: lockstep from {start}: step {k} (t = {t + dt:.6g} s): "
                f"state {i}: C {x_c[i]!r}, Python {x_p[i]!r}, |diff| = "
                f"{abs(x_c[i] - x_p[i]):.3e} > {LOCKSTEP_TOL:g} * (1 + |Python|)"
            )
    # the run was meaningful: finite throughout, and near upright the balance law ran
    assert np.all(np.isfinite(x_p)), f"{model}: lockstep from {start}: state left the reals"
    if start == "upright":
        assert Mode.BALANCE in modes, f"{model}: balance never ran: modes {sorted(set(modes))}"
