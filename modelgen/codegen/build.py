"""Generated C -> an importable Python module through cffi, cached by content hash.

Used by the tests (C against the Python reference) and by ``simulate``/``robustness``, which
step the generated controller from Python at C speed.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

import cffi
import numpy as np

from ..pipeline import Built
from .render import generate

_CDEF = """
typedef {scalar} {p}_real;
typedef struct {{ ...; }} {p}_controller;  /* layout from the header */
void {p}_dynamics(const {p}_real x[], const {p}_real u[], {p}_real xdot[]);
void {p}_mass_matrix(const {p}_real x[], {p}_real M[]);
void {p}_bias(const {p}_real x[], {p}_real h[]);
void {p}_input_matrix(const {p}_real x[], {p}_real B[]);
void {p}_jacobian(const {p}_real x[], const {p}_real u[], {p}_real A[], {p}_real B[]);
void {p}_rk4_step({p}_real x[], const {p}_real u[], {p}_real dt);
{p}_real {p}_energy(const {p}_real x[]);
void {p}_outputs(const {p}_real x[], const {p}_real u[], {p}_real y[]);
"""
_CDEF_CONTROLLER = """
extern const {p}_real {p}_K[];
void {p}_controller_init({p}_controller *c);
int {p}_controller_step({p}_controller *c, const {p}_real x[], {p}_real t, {p}_real u[]);
"""

_CDEF_ESTIMATOR = """
typedef struct {{ {p}_real x[...]; {p}_real P[...]; {p}_real R[...]; int started; int status;
                 ...; }} {p}_estimator;
void {p}_estimator_init({p}_estimator *e, const {p}_real x0[]);
int {p}_estimator_step({p}_estimator *e, const {p}_real y[], const {p}_real u[], {p}_real xhat[]);
int {p}_estimator_predict(const {p}_real xhat[], const {p}_real u_hist[], int ticks,
                          {p}_real x_ahead[]);
void {p}_command_push({p}_real u_hist[], int ticks, const {p}_real u[]);
"""


def cache_dir() -> Path:
    """Where built modules are kept (``$MODELGEN_CACHE`` or a folder in the temp dir)."""
    return Path(os.environ.get("MODELGEN_CACHE", Path(tempfile.gettempdir()) / "modelgen-cache"))


def compile_files(
    name: str,
    files: dict[str, str],
    scalar: str,
    extra_args: tuple[str, ...] = (),
    *,
    cdef: str | None = None,
    header: str | None = None,
) -> ModuleType:
    """Compile the generated ``files`` of model ``name`` and import the result.

    The module name carries a hash of the sources, so identical code is built once. ``cdef``
    and ``header`` replace the default declarations (the model and controller API) and the
    included header (``<name>.h``), e.g. for the closed-loop runner.
    """
    h = hashlib.sha256()
    for fname in sorted(files):
        h.update(fname.encode() + b"\0" + files[fname].encode() + b"\0")
    h.update(scalar.encode() + repr(extra_args).encode())
    if cdef is not None or header is not None:
        h.update(repr((cdef, header)).encode())
    modname = f"_mg_{name}_{h.hexdigest()[:16]}"
    root = cache_dir() / modname
    so = next(root.glob(f"{modname}*.so"), None) if root.exists() else None
    if so is None:
        root.mkdir(parents=True, exist_ok=True)
        for fname, text in files.items():
            (root / fname).write_text(text)
        ffi = cffi.FFI()
        if cdef is None:
            cdef = _CDEF.format(p=name, scalar=scalar)
            if f"{name}_controller.c" in files:
                cdef += _CDEF_CONTROLLER.format(p=name)
        if f"{name}_estimator.c" in files:
            cdef += _CDEF_ESTIMATOR.format(p=name)
        ffi.cdef(cdef)
        ffi.set_source(
            modname,
            f'#include "{header or name + ".h"}"',
            sources=[str(root / f) for f in sorted(files) if f.endswith(".c")],
            include_dirs=[str(root)],
            define_macros=[(f"{name.upper()}_REAL", scalar)],
            extra_compile_args=["-std=c99", "-O2", *extra_args],
        )
        so = Path(ffi.compile(tmpdir=str(root), verbose=False))
    spec = importlib.util.spec_from_file_location(modname, so)
    assert spec and spec.loader
    module = importlib.util.module_from_spec(spec)
    sys.modules[modname] = module
    spec.loader.exec_module(module)
    return module


@dataclass
class CModel:
    """numpy-friendly wrapper around the compiled functions of one model."""

    lib: object
    ffi: object
    name: str
    nx: int
    nq: int
    nu: int
    ny: int
    dtype: type

    def _arr(self, a, n):
        buf = self.ffi.new(f"{self.name}_real[{max(n, 1)}]")
        for i, v in enumerate(np.asarray(a, dtype=float).reshape(-1)[:n]):
            buf[i] = v
        return buf

    def _out(self, n):
        return self.ffi.new(f"{self.name}_real[{max(n, 1)}]")

    def _np(self, buf, n):
        return (
            np.frombuffer(
                self.ffi.buffer(buf, n * self.ffi.sizeof(f"{self.name}_real")), dtype=self.dtype
            )
            .astype(float)
            .copy()
        )

    def _fn(self, what):
        return getattr(self.lib, f"{self.name}_{what}")

    def dynamics(self, x, u):
        out = self._out(self.nx)
        self._fn("dynamics")(self._arr(x, self.nx), self._arr(u, self.nu), out)
        return self._np(out, self.nx)

    def mass_matrix(self, x):
        out = self._out(self.nq * self.nq)
        self._fn("mass_matrix")(self._arr(x, self.nx), out)
        return self._np(out, self.nq * self.nq).reshape(self.nq, self.nq)

    def bias(self, x):
        out = self._out(self.nq)
        self._fn("bias")(self._arr(x, self.nx), out)
        return self._np(out, self.nq)

    def input_matrix(self, x):
        out = self._out(self.nq * self.nu)
        self._fn("input_matrix")(self._arr(x, self.nx), out)
        return self._np(out, self.nq * self.nu).reshape(self.nq, self.nu)

    def jacobian(self, x, u):
        A, B = self._out(self.nx * self.nx), self._out(self.nx * self.nu)
        self._fn("jacobian")(self._arr(x, self.nx), self._arr(u, self.nu), A, B)
        return (
            self._np(A, self.nx * self.nx).reshape(self.nx, self.nx),
            self._np(B, self.nx * self.nu).reshape(self.nx, self.nu),
        )

    def rk4_step(self, x, u, dt):
        buf = self._arr(x, self.nx)
        self._fn("rk4_step")(buf, self._arr(u, self.nu), dt)
        return self._np(buf, self.nx)

    def energy(self, x):
        return float(self._fn("energy")(self._arr(x, self.nx)))

    def outputs(self, x, u=None):
        out = self._out(self.ny)
        self._fn("outputs")(
            self._arr(x, self.nx), self._arr(np.zeros(self.nu) if u is None else u, self.nu), out
        )
        return self._np(out, self.ny)

    @property
    def K(self):
        return self._np(self._fn("K"), self.nu * self.nx).reshape(self.nu, self.nx)

    def controller(self) -> CController:
        return CController(self)

    def estimator(self) -> CEstimator:
        return CEstimator(self)


class CController:
    """One ``<name>_controller`` instance: ``step(x, t) -> (u, mode)``."""

    def __init__(self, model: CModel) -> None:
        self.m = model
        self.state = model.ffi.new(f"{model.name}_controller *")
        self.u = model._out(model.nu)
        self.xbuf = model._out(model.nx)
        self.reset()

    def reset(self) -> None:
        self.m._fn("controller_init")(self.state)

    def step(self, x, t: float):
        for i, v in enumerate(np.asarray(x, dtype=float)):
            self.xbuf[i] = v
        mode = self.m._fn("controller_step")(self.state, self.xbuf, t, self.u)
        return self.m._np(self.u, self.m.nu), int(mode)


class CEstimator:
    """One ``<name>_estimator`` instance: ``init(x0)``, ``step(y, u) -> (xhat, status)``,
    ``P`` its covariance (NX x NX)."""

    def __init__(self, model: CModel) -> None:
        self.m = model
        self.state = model.ffi.new(f"{model.name}_estimator *")
        self.xhat = model._out(model.nx)

    def init(self, x0) -> None:
        self.m._fn("estimator_init")(self.state, self.m._arr(x0, self.m.nx))

    def step(self, y, u):
        status = self.m._fn("estimator_step")(
            self.state, self.m._arr(y, self.m.ny), self.m._arr(u, self.m.nu), self.xhat
        )
        return self.m._np(self.xhat, self.m.nx), int(status)

    @property
    def P(self) -> np.ndarray:
        n = self.m.nx
        return self.m._np(self.state.P, n * n).reshape(n, n)

    @property
    def R(self) -> np.ndarray:
        """The measurement-noise variances in use (diagonal of R)."""
        return self.m._np(self.state.R, self.m.ny)

    def predict(self, xhat, u_hist) -> tuple[np.ndarray, int]:
        """``<name>_estimator_predict``: ``xhat`` carried ``len(u_hist) - 1`` ticks ahead over
        the command history ``u_hist`` (rows: 1, 2, ... ticks ago); (x_ahead, status)."""
        m = self.m
        hist = np.asarray(u_hist, dtype=float).reshape(-1, m.nu)
        out = m._out(m.nx)
        status = m._fn("estimator_predict")(
            m._arr(xhat, m.nx), m._arr(hist.ravel(), hist.size), hist.shape[0] - 1, out
        )
        return m._np(out, m.nx), int(status)

    def push(self, u_hist, u) -> np.ndarray:
        """``<name>_command_push`` on a copy of the history ``u_hist``; returns it."""
        m = self.m
        hist = np.asarray(u_hist, dtype=float).reshape(-1, m.nu)
        buf = m._arr(hist.ravel(), hist.size)
        m._fn("command_push")(buf, hist.shape[0] - 1, m._arr(u, m.nu))
        return m._np(buf, hist.size).reshape(hist.shape)


def build_c(built: Built, scalar: str = "double", extra_args: tuple[str, ...] = ()) -> CModel:
    """Generate and compile ``built``'s C; return the wrapper."""
    files = generate(built, scalar=scalar)
    mod = compile_files(built.spec.name, files, scalar, extra_args)
    dm = built.derived
    return CModel(
        mod.lib,
        mod.ffi,
        built.spec.name,
        dm.nx,
        dm.nq,
        dm.nu,
        len(dm.outputs),
        np.float64 if scalar == "double" else np.float32,
    )
