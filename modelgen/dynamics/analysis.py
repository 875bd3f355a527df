"""DerivedModel -> Analysis: equilibria checked (M(q) positive definite at and near each, the
state derivative zero), linearised, discretised, ranks and SISO transfer functions. Numbers from
here on."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import control
import numpy as np
import numpy.typing as npt

from ..model.spec import ModelSpec
from .mechanics import DerivedModel
from .numeric import NumericModel, lambdify

#: an equilibrium whose state derivative exceeds this (relative to the model's scale) is refused
EQUILIBRIUM_TOL = 1e-9
#: M(q) is not positive definite when its smallest eigenvalue is at most this times its largest
#: (the bound of the singularity check, cond(M) > 1e12)
DEFINITE_TOL = 1e-12
#: M(q) is also checked at NEAR_STATES configurations around each equilibrium, every coordinate
#: moved by up to NEAR_STEP (rad or m), drawn from NEAR_SEED so that the verdict never varies
NEAR_STATES = 8
NEAR_STEP = 0.3
NEAR_SEED = 0
#: the key a mass-matrix error names, per mechanics form
MECHANICS_KEY = {"bodies": "bodies", "energies": "kinetic", "equations": "mass_matrix"}
#: the key a gravity warning names, per mechanics form (the bodies form's is ``gravity``)
POTENTIAL_KEY = {"bodies": "gravity", "energies": "potential", "equations": "bias"}
#: an eigenvalue is unstable when its real part exceeds this times the largest magnitude (1/s)
UNSTABLE_TOL = 1e-6
#: a direction of a Krylov sequence (A^k b, or A^T^k c^T) is taken as dependent on the ones
#: before it when what is left of it, orthogonalised, is at most this times the norm of A: a
#: transfer function's common factors are cancelled to this precision
MINIMAL_TOL = 1e-9


@dataclass(frozen=True)
class Linearization:
    """``x_dot = A dx + B du``, ``y = C dx + D du`` about one equilibrium (``x``, ``u``), with
    the names of the states, inputs and outputs (the model's order)."""

    equilibrium: str
    x: np.ndarray
    u: np.ndarray
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    eigenvalues: np.ndarray
    controllability_rank: int
    observability_rank: int
    states: tuple[str, ...] = ()
    inputs: tuple[str, ...] = ()
    outputs: tuple[str, ...] = ()


@dataclass(frozen=True)
class Discrete:
    dt: float
    Ad: np.ndarray
    Bd: np.ndarray
    controllability_rank: int
    observability_rank: int


@dataclass(frozen=True)
class TransferFunction:
    """One SISO transfer function ``output/input`` of a linearisation, minimal (no common factor
    of ``num`` and ``den``; :func:`siso_transfer_function`)."""

    input: str
    output: str
    num: list[float]
    den: list[float]


@dataclass(frozen=True)
class Analysis:
    equilibria: dict[str, np.ndarray]
    linearizations: dict[str, Linearization]
    primary: str  # which linearization docs/analysis-json.md's `linearization` reports
    discrete: Discrete | None
    transfer_functions: list[TransferFunction] = field(default_factory=list)
    #: ``warning: FILE:LINE: KEY: ...`` lines of :func:`physics_warnings` (the model derives)
    warnings: tuple[str, ...] = ()

    @property
    def linearization(self) -> Linearization:
        return self.linearizations[self.primary]


def ctrb_rank(A: np.ndarray, B: np.ndarray) -> int:
    return int(np.linalg.matrix_rank(control.ctrb(A, B))) if B.size else 0


def obsv_rank(A: np.ndarray, C: np.ndarray) -> int:
    return int(np.linalg.matrix_rank(control.obsv(A, C))) if C.size else 0


def zoh(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(Ad, Bd) of x' = A x + B u sampled at ``dt`` with the input held (python-control)."""
    sysd = control.c2d(control.ss(A, B, np.eye(A.shape[0]), 0), dt, method="zoh")
    return np.asarray(sysd.A), np.asarray(sysd.B)


def equilibrium_point(
    spec: ModelSpec, dm: DerivedModel, name: str
) -> tuple[np.ndarray, np.ndarray]:
    """The state and input vectors of equilibrium ``name`` (unnamed entries are 0)."""
    values = spec.equilibria[name]
    x = np.array([values.get(str(s), 0.0) for s in dm.states], dtype=float)
    u = np.array([values.get(str(s), 0.0) for s in dm.u], dtype=float)
    return x, u


def near_states(model: NumericModel, x: np.ndarray) -> np.ndarray:
    """NEAR_STATES states around ``x``: each coordinate moved by a uniform draw from
    [-NEAR_STEP, NEAR_STEP], velocities and extra states as in ``x`` (the same draws for every
    equilibrium and every run)."""
    rng = np.random.default_rng(NEAR_SEED)
    out = np.repeat(x[None, :], NEAR_STATES, axis=0)
    out[:, model.iq] += rng.uniform(-NEAR_STEP, NEAR_STEP, size=(NEAR_STATES, model.nq))
    return out


def smallest_eigenvalue(M: np.ndarray) -> float | None:
    """None when M is positive definite (qd' M qd > 0 for every qd != 0, to DEFINITE_TOL), else
    the smallest eigenvalue of its symmetric part (NaN when M is not finite)."""
    if not np.all(np.isfinite(M)):
        return float("nan")
    eig = np.linalg.eigvalsh((M + M.T) / 2)
    return None if eig[0] > DEFINITE_TOL * float(np.max(np.abs(eig))) else float(eig[0])


def check_mass_matrix(
    spec: ModelSpec, dm: DerivedModel, model: NumericModel, name: str, x: np.ndarray
) -> None:
    """Refuse an M(q) that is not positive definite at equilibrium ``name`` or near it.

    Raises
    ------
    ModelError
        At the mechanics key (``bodies``, ``kinetic`` or ``mass_matrix``), naming the
        equilibrium, the configuration and the smallest eigenvalue.
    """
    key = MECHANICS_KEY[spec.mechanics.kind]
    for i, xi in enumerate([x, *near_states(model, x)]):
        lam = smallest_eigenvalue(model.mass_matrix(xi))
        if lam is None:
            continue
        where = f"at equilibrium '{name}'"
        if i:
            q = ", ".join(f"{s}={xi[j]:.6g}" for s, j in zip(dm.q, model.iq, strict=True))
            where = f"near equilibrium '{name}', at {q}"
        if np.isnan(lam):
            raise spec.source.error(key, f"the mass matrix is not finite {where}")
        raise spec.source.error(
            key, f"the mass matrix is not positive definite {where} (smallest eigenvalue {lam:.6g})"
        )


def _finite(*arrays: np.ndarray) -> bool:
    return all(bool(np.all(np.isfinite(a))) for a in arrays)


def check_in_range(
    spec: ModelSpec,
    what: str,
    A: np.ndarray,
    B: np.ndarray,
    C: np.ndarray,
    D: np.ndarray,
    shown: np.ndarray | None = None,
) -> None:
    """Refuse a linearisation (``what``, for the message) that double precision cannot carry:
    not finite, or so large that its controllability or observability matrix (powers of A up
    to NX - 1) overflows. A mass or inertia near zero or a parameter near 1e300 ends so.

    Raises
    ------
    ModelError
        At the mechanics key, naming ``what`` and the largest entry of ``shown`` (default A),
        the continuous A of a sampled one.
    """
    with np.errstate(over="ignore", invalid="ignore"):
        ok = (
            _finite(A, B, C, D)
            and (not B.size or _finite(control.ctrb(A, B)))
            and (not C.size or _finite(control.obsv(A, C)))
        )
    if not ok:
        top = np.abs(A if shown is None else shown)
        raise spec.source.error(
            MECHANICS_KEY[spec.mechanics.kind],
            f"{what} is beyond double precision's range (largest entry of A: "
            f"{float(np.max(top, initial=0.0)):.6g}): is a mass or inertia near zero, or a "
            f"number near 1e300?",
        )


def analyse(spec: ModelSpec, dm: DerivedModel, model: NumericModel) -> Analysis:
    """Check every equilibrium and linearise the model there.

    Raises
    ------
    ModelError
        At ``equilibria.NAME`` when the state derivative does not vanish (with the residual),
        or at the mechanics key when the mass matrix is singular there or not positive definite
        there or near it (:func:`check_mass_matrix`).
    """
    src = spec.source
    out_C = lambdify([list(dm.states), list(dm.u)], dm.numeric(dm.outputs.jacobian(dm.states)))
    if dm.u:
        out_D = lambdify([list(dm.states), list(dm.u)], dm.numeric(dm.outputs.jacobian(dm.u)))
    else:

        def out_D(x: npt.ArrayLike, u: npt.ArrayLike) -> np.ndarray:
            return np.zeros((len(dm.outputs), 0))

    ny = len(dm.outputs)
    points, lins = {}, {}
    for name in spec.equilibria:
        x, u = equilibrium_point(spec, dm, name)
        Mx = model.mass_matrix(x)
        if (
            not np.all(np.isfinite(Mx))
            or np.max(np.abs(Mx), initial=0.0) < np.finfo(float).tiny
            or np.linalg.cond(Mx) > 1e12
        ):
            raise src.error(
                MECHANICS_KEY[spec.mechanics.kind],
                f"the mass matrix is singular at equilibrium '{name}'",
            )
        check_mass_matrix(spec, dm, model, name, x)
        r = model.dynamics(x, u)
        scale = 1.0 + float(np.max(np.abs(model.bias(np.zeros_like(x)))))
        if not np.all(np.isfinite(r)) or np.max(np.abs(r)) > EQUILIBRIUM_TOL * scale:
            res = ", ".join(
                f"{s}'={v:.6g}" for s, v in zip(dm.states, r, strict=True) if abs(v) > 0
            )
            raise src.error(f"equilibria.{name}", f"not an equilibrium: residual {res}")
        A, B = model.jacobian(x, u)
        C = np.asarray(out_C(x, u), dtype=float).reshape(ny, dm.nx)
        D = np.asarray(out_D(x, u), dtype=float).reshape(ny, dm.nu)
        check_in_range(spec, f"the linearisation at equilibrium '{name}'", A, B, C, D)
        points[name] = x
        lins[name] = Linearization(
            name,
            x,
            u,
            A,
            B,
            C,
            D,
            np.linalg.eigvals(A),
            ctrb_rank(A, B),
            obsv_rank(A, C),
            tuple(str(s) for s in dm.states),
            tuple(spec.inputs),
            tuple(spec.output_labels),
        )
    if not lins:
        raise src.error("equilibria", "at least one equilibrium is needed")
    balance = spec.control.balance
    primary = balance.equilibrium if balance else next(iter(lins))
    lin = lins[primary]
    discrete = None
    dt = spec.control.sample_time
    if dt is not None and dm.nu:
        with np.errstate(over="ignore", invalid="ignore"):
            Ad, Bd = zoh(lin.A, lin.B, dt)
        what = f"the linearisation at '{primary}' sampled at {dt:g} s"
        check_in_range(spec, what, Ad, Bd, lin.C, lin.D, shown=lin.A)
        discrete = Discrete(dt, Ad, Bd, ctrb_rank(Ad, Bd), obsv_rank(Ad, lin.C))
    tfs = [
        siso_transfer_function(lin, j, i)
        for j in range(len(spec.inputs))
        for i in range(len(spec.output_labels))
    ]
    return Analysis(points, lins, primary, discrete, tfs, physics_warnings(spec, dm, lins))


def krylov_basis(A: np.ndarray, v: np.ndarray) -> np.ndarray:
    """An orthonormal basis (columns) of ``span{v, A v, A^2 v, ...}``, by Arnoldi's iteration
    (each new direction orthogonalised twice); it ends at the first direction that is dependent
    to :data:`MINIMAL_TOL`. No columns for ``v = 0``."""
    n = A.shape[0]
    v = np.asarray(v, dtype=float).ravel()
    if not np.any(v):
        return np.zeros((n, 0))
    floor = MINIMAL_TOL * max(float(np.linalg.norm(A, 2)), np.finfo(float).tiny)
    basis = [v / np.linalg.norm(v)]
    while len(basis) < n:
        w = A @ basis[-1]
        for _ in range(2):
            Q = np.column_stack(basis)
            w = w - Q @ (Q.T @ w)
        size = float(np.linalg.norm(w))
        if size <= floor:
            break
        basis.append(w / size)
    return np.column_stack(basis)


def minimal_siso(
    A: np.ndarray, b: np.ndarray, c: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A minimal realisation ``(Am, bm, cm)`` of ``x' = A x + b u, y = c x`` (one input, one
    output): restricted to its controllable subspace, then to the observable part of that
    (each an invariant subspace, so the transfer function is unchanged)."""
    V = krylov_basis(A, b)
    A1, b1, c1 = V.T @ A @ V, V.T @ np.ravel(b), np.ravel(c) @ V
    W = krylov_basis(A1.T, c1)
    return W.T @ A1 @ W, W.T @ b1, c1 @ W


def siso_transfer_function(lin: Linearization, j: int, i: int) -> TransferFunction:
    """The transfer function from input ``j`` to output ``i`` of ``lin``, minimal: computed
    from the minimal realisation of that pair (:func:`minimal_siso`), so that a pole a zero
    cancels (a cart's position, which the pendulum's angle does not see) is not in it. The
    denominator is monic; coefficients are trimmed as docs/analysis-json.md says."""
    Am, bm, cm = minimal_siso(lin.A, lin.B[:, j], lin.C[i, :])
    d = float(lin.D[i, j])
    if not Am.size:
        return TransferFunction(lin.inputs[j], lin.outputs[i], _trim([d]), [1.0])
    tf = control.ss2tf(Am, bm[:, None], cm[None, :], [[d]])
    return TransferFunction(lin.inputs[j], lin.outputs[i], _trim(tf.num[0][0]), _trim(tf.den[0][0]))


def state_space(lin: Linearization) -> control.StateSpace:
    """``lin`` as a python-control state-space system, its states, inputs and outputs named
    as in the model and the system named after the equilibrium.

    Parameters
    ----------
    lin : Linearization
        One of ``Analysis.linearizations`` (``built.analysis.linearization`` is the balance
        equilibrium's).

    Returns
    -------
    control.StateSpace
        ``(A, B, C, D)`` of ``lin``, not reduced.
    """
    return control.ss(
        lin.A,
        lin.B,
        lin.C,
        lin.D,
        states=list(lin.states),
        inputs=list(lin.inputs),
        outputs=list(lin.outputs),
        name=lin.equilibrium,
    )


def transfer_function(lin: Linearization) -> control.TransferFunction:
    """Every SISO transfer function of ``lin`` as one python-control transfer function matrix
    (NY x NU), each entry minimal (:func:`siso_transfer_function`: common factors cancelled,
    as analysis.json and report.md give them).

    Parameters
    ----------
    lin : Linearization
        One of ``Analysis.linearizations``.

    Returns
    -------
    control.TransferFunction
        Entry ``[i, j]`` is output ``i`` over input ``j``; inputs and outputs named as in the
        model, the system named after the equilibrium.
    """
    ny, nu = lin.C.shape[0], lin.B.shape[1]
    tfs = [[siso_transfer_function(lin, j, i) for j in range(nu)] for i in range(ny)]
    return control.tf(
        [[t.num for t in row] for row in tfs],
        [[t.den for t in row] for row in tfs],
        inputs=list(lin.inputs),
        outputs=list(lin.outputs),
        name=lin.equilibrium,
    )


def physics_warnings(
    spec: ModelSpec, dm: DerivedModel, lins: dict[str, Linearization]
) -> tuple[str, ...]:
    """What derives but is likely a slip, as ``warning: FILE:LINE: KEY: ...`` lines: an
    equilibrium named ``down`` that is unstable or one named ``upright`` that is not (gravity
    pointing the wrong way), a negative parameter used as a lever arm in a body's ``com``, an
    input that appears in no force (nor in an extra state's derivative)."""
    out = [*_gravity_warnings(spec, lins), *_length_warnings(spec, dm)]
    for j, n in enumerate(spec.inputs):
        if all(e == 0 for e in dm.B[:, j]) and not any(e.has(dm.u[j]) for e in dm.zdot):
            out.append(
                spec.source.warning(
                    f"inputs.{j}", f"input {n} appears in no force (its column of B is zero)"
                )
            )
    return tuple(out)


def unstable_rate(lin: Linearization) -> float:
    """The largest real part of ``lin``'s eigenvalues when it is positive beyond rounding
    (:data:`UNSTABLE_TOL`), else 0."""
    eig = np.asarray(lin.eigenvalues)
    if not eig.size:
        return 0.0
    top = float(np.max(eig.real))
    return top if top > UNSTABLE_TOL * max(1.0, float(np.max(np.abs(eig)))) else 0.0


def _gravity_warnings(spec: ModelSpec, lins: dict[str, Linearization]) -> list[str]:
    """A ``down`` that is unstable, an ``upright`` that is not."""
    key = POTENTIAL_KEY[spec.mechanics.kind]
    out = []
    down, up = lins.get("down"), lins.get("upright")
    if down is not None and (rate := unstable_rate(down)) > 0:
        out.append(
            spec.source.warning(
                key,
                f"the 'down' equilibrium is unstable (an eigenvalue {rate:.6g} 1/s): does "
                "gravity point up, or a length the wrong way?",
            )
        )
    if up is not None and unstable_rate(up) == 0:
        out.append(
            spec.source.warning(
                key,
                "the 'upright' equilibrium is not unstable (no eigenvalue with a positive real "
                "part): does gravity point up, or a length the wrong way?",
            )
        )
    return out


def _length_warnings(spec: ModelSpec, dm: DerivedModel) -> list[str]:
    """A negative parameter that a body's ``com`` multiplies by a sine or cosine of a coordinate
    (a lever arm: a length)."""
    import sympy as sp

    coords = set(dm.q)
    out: list[str] = []
    seen: set[str] = set()
    for b in spec.mechanics.bodies:
        for i, e in enumerate(b.com):
            for s in sorted(e.free_symbols, key=str):
                name = str(s)
                if spec.parameters.get(name, 0.0) >= 0 or name in seen:
                    continue
                arm = sp.diff(e, s)
                if any(t.has(*coords) for t in arm.atoms(sp.sin, sp.cos)):
                    seen.add(name)
                    out.append(
                        spec.source.warning(
                            f"parameters.{name}",
                            f"{name} = {spec.parameters[name]:g} is negative and used as a length "
                            f"(bodies.{b.name}.com.{i})",
                        )
                    )
    return out


def _trim(p: npt.ArrayLike) -> list[float]:
    p = np.atleast_1d(np.squeeze(np.asarray(p, dtype=float)))
    scale = max(1.0, float(np.max(np.abs(p)))) if p.size else 1.0
    p = np.where(np.abs(p) < 1e-9 * scale, 0.0, p)
    nz = np.flatnonzero(p)
    return [float(v) for v in p[nz[0] :]] if nz.size else [0.0]


#: RK4 is stable for |eig(A)| h up to about 2.79 on the negative real axis; keep within this
RK4_REACH = 2.5


def rk4_substeps(analysis: Analysis, dt: float) -> int:
    """RK4 steps per tick of ``dt`` so that ``|eig(A)| h <= 2.5`` at every equilibrium's
    linearisation (the estimator's prediction and the planner's replays step so)."""
    fastest = max(
        (
            float(np.max(np.abs(np.linalg.eigvals(lin.A))))
            for lin in analysis.linearizations.values()
            if lin.A.size
        ),
        default=0.0,
    )
    return max(1, math.ceil(fastest * dt / RK4_REACH))
