"""Generated C -> an importable Python module through cffi, cached by content hash.

Used by the tests (C against the Python reference) and by ``simulate``/``robustness``, which
step the generated controller from Python at C speed. The cffi declarations are read from the
generated headers (:func:`header_cdef`), never restated by hand.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import importlib.util
import os
import re
import shutil
import sys
import tempfile
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import cffi
import numpy as np
import numpy.typing as npt

try:
    import fcntl
except ImportError:  # Windows: no locks, the renames alone
    fcntl = None  # type: ignore[assignment]

from ..control.reference import Mode
from ..pipeline import Built
from ..resources import check_private, private_folder, user_cache
from .lower import ParamsGroup
from .render import generate, parameters_mode

#: bump when :func:`header_cdef` changes what it makes of the same header text
_CDEF_VERSION = b"header-cdef-1"

_INT_DEFINE = re.compile(r"#\s*define\s+([A-Za-z_]\w*)\s+(-?\d+)\s*$")
_OBJ_DEFINE = re.compile(r"#\s*define\s+([A-Za-z_]\w*)\s+(\S.*?)\s*$")


def _declarations(text: str) -> tuple[list[str], dict[str, str], list[str]]:
    """The C declarations of a header (comments, preprocessor lines and the ``extern "C"``
    guard removed), its object-like macros by name (value text) and the names of those with an
    integer value, in order."""
    text = re.sub(r"/\*.*?\*/", " ", text, flags=re.S)
    text = re.sub(r"//[^\n]*", "", text)
    text = text.replace("\\\n", " ")
    body, macros, ints = [], {}, []
    skip = 0  # depth inside #ifdef __cplusplus
    depth = 0  # of conditionals inside it
    for line in text.splitlines():
        ln = line.strip()
        if not ln.startswith("#"):
            if not skip:
                body.append(line)
            continue
        word = ln[1:].split(None, 1)[0] if ln[1:].strip() else ""
        if skip:
            if word in ("if", "ifdef", "ifndef"):
                depth += 1
            elif word == "endif":
                if depth:
                    depth -= 1
                else:
                    skip = 0
            continue
        if word == "ifdef" and ln.split()[-1] == "__cplusplus":
            skip = 1
            continue
        m = _OBJ_DEFINE.match(ln)
        if m and "(" not in m.group(1):
            macros[m.group(1)] = m.group(2)
            if _INT_DEFINE.match(ln):
                ints.append(m.group(1))
    decls, cur, braces = [], [], 0
    for ch in "\n".join(body):
        cur.append(ch)
        braces += (ch == "{") - (ch == "}")
        if ch == ";" and braces == 0:
            decls.append(" ".join("".join(cur).split()))
            cur = []
    if "".join(cur).strip():
        raise ValueError(f"header: unterminated declaration {''.join(cur).strip()!r}")
    return decls, macros, ints


def _declared_name(decl: str) -> str | None:
    """The function or object a non-typedef declaration declares."""
    m = re.search(r"([A-Za-z_]\w*)\s*[\(\[]", decl)
    if m is None:  # an object, not an array: ``extern const T name;``
        m = re.search(r"^extern\b.*?([A-Za-z_]\w*)\s*;$", decl)
    return m.group(1) if m else None


def _defined(name: str, sources: list[str]) -> bool:
    """Whether one of the C ``sources`` defines function or array ``name``."""
    fn = re.compile(rf"\b{name}\s*\([^;{{}}]*\)\s*\{{")
    arr = re.compile(rf"\b{name}\s*(?:\[[^\]]*\])?\s*=")
    return any(fn.search(src) or arr.search(src) for src in sources)


def header_cdef(headers: list[str], sources: list[str], macros: dict[str, str]) -> str:
    """The ``ffi.cdef`` text of the generated ``headers``, taken from their text.

    Typedefs, structs and the prototypes of what ``sources`` define (the controller API of a
    model without a controller is declared but not defined), the integer macros as
    ``#define NAME value``; the other object-like macros (``<NAME>_REAL``) are substituted,
    ``macros`` (the compiler's ``-D``) before the header's own values.
    """
    out_decls, out_ints, values = [], [], {}
    for text in headers:
        decls, found, ints = _declarations(text)
        values.update(found)
        out_decls += decls
        out_ints += [n for n in ints if n not in out_ints]
    values.update(macros)
    subst = values  # the integer macros too: array sizes become constant expressions
    ident = re.compile(r"\b[A-Za-z_]\w*\b")

    def expand(s: str, n: int = 0) -> str:
        r = ident.sub(lambda m: subst.get(m.group(0), m.group(0)), s)
        return r if r == s or n > 8 else expand(r, n + 1)

    lines = [f"#define {n} {values[n]}" for n in out_ints]
    for d in out_decls:
        d = expand(d)
        if not d.startswith("typedef"):
            name = _declared_name(d)
            if name is None or not _defined(name, sources):
                continue
        lines.append(d)
    return "\n".join(lines) + "\n"


#: the environment variable that names the compile cache folder
ENV = "MODELGEN_CACHE"
#: the file of a built module's folder that says what it holds, written last
MANIFEST = "MANIFEST"


def cache_dir() -> Path:
    """Where built modules are kept: ``$MODELGEN_CACHE``, else
    ``$XDG_CACHE_HOME/modelgen/build``, else ``~/.cache/modelgen/build``
    (:func:`modelgen.resources.user_cache`)."""
    return user_cache("build", ENV)


def build_key(
    files: dict[str, str], scalar: str, extra_args: tuple[str, ...], header: str | None
) -> str:
    """The sha256 hex digest of what a built module depends on: the sources, the scalar type,
    the compiler's extra arguments, the header its declarations come from."""
    h = hashlib.sha256()
    for fname in sorted(files):
        h.update(fname.encode() + b"\0" + files[fname].encode() + b"\0")
    h.update(scalar.encode() + repr(extra_args).encode())
    h.update(repr(header).encode() + _CDEF_VERSION)
    return h.hexdigest()


def module_name(name: str, key: str) -> str:
    """The module (and published folder) name of model ``name``'s build ``key``."""
    return f"_mg_{name}_{key[:16]}"


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def published(folder: Path, key: str) -> Path | None:
    """The library in the published ``folder`` of the build ``key`` if its manifest names
    that key and the library's digest, else None (a folder that is missing, half made by a
    process of an older modelgen, planted or damaged).

    Raises
    ------
    UsageError
        For a folder, manifest or library of another user, writable by others, or a link.
    """
    manifest = folder / MANIFEST
    if not manifest.exists():
        return None
    for path in (folder, manifest):
        check_private(path, ENV)
    try:  # a folder being replaced (its build did not match) is gone: None
        fields = dict(line.split(" ", 1) for line in manifest.read_text().splitlines())
        so = folder / fields.get("library", "")
        if fields.get("key") != key or so.parent != folder or not so.is_file():
            return None
        check_private(so, ENV)
        return so if _digest(so) == fields.get("sha256") else None
    except (OSError, ValueError):
        return None


def _compile(
    name: str,
    modname: str,
    files: dict[str, str],
    scalar: str,
    extra_args: tuple[str, ...],
    header: str | None,
    into: Path,
) -> Path:
    """Write model ``name``'s ``files`` to the folder ``into`` and build the module
    ``modname`` there; the library's path."""
    for fname, text in files.items():
        (into / fname).write_text(text)
    ffi = cffi.FFI()
    headers = list(dict.fromkeys([f"{name}.h", header or f"{name}.h"]))
    defines = {f"{name.upper()}_REAL": scalar}
    ffi.cdef(
        header_cdef(
            [files[f] for f in headers],
            [files[f] for f in sorted(files) if f.endswith(".c")],
            defines,
        )
    )
    ffi.set_source(
        modname,
        f'#include "{headers[-1]}"',
        sources=[str(into / f) for f in sorted(files) if f.endswith(".c")],
        include_dirs=[str(into)],
        define_macros=list(defines.items()),
        extra_compile_args=["-std=c99", "-O2", *extra_args],
    )
    return Path(ffi.compile(tmpdir=str(into), verbose=False))


@contextlib.contextmanager
def _locked(path: Path) -> Iterator[bool]:
    """Hold an exclusive lock on the file ``path`` (made 0o600 if missing, never through a
    link), released on exit; whether it is held: not where there is no ``fcntl`` (Windows)
    or the file system has none (``ENOLCK``, some network file systems): the renames alone
    keep a reader from a half-made library, and processes may compile the same code."""
    fd = os.open(path, os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0), 0o600)
    try:
        held = fcntl is not None
        if fcntl is not None:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX)
            except OSError as exc:
                if exc.errno != errno.ENOLCK:
                    raise
                held = False
        yield held
    finally:
        os.close(fd)  # releases the lock


def _publish(built: Path, folder: Path, key: str) -> Path:
    """Rename the folder ``built`` (a build of ``key``) to ``folder``; the library published.
    A valid build already there (published meanwhile by a process without a lock) is kept and
    ``built`` removed; anything else there is renamed away first and removed."""
    so = published(folder, key)
    if so is not None:
        shutil.rmtree(built, ignore_errors=True)
        return so
    if folder.exists() or folder.is_symlink():
        old = Path(tempfile.mkdtemp(prefix=f".{folder.name}-old-", dir=folder.parent))
        os.replace(folder, old / "x")
        shutil.rmtree(old, ignore_errors=True)
    os.replace(built, folder)
    so = published(folder, key)
    assert so is not None  # what was just built and renamed
    return so


def build_module(
    name: str,
    files: dict[str, str],
    scalar: str,
    extra_args: tuple[str, ...] = (),
    header: str | None = None,
) -> tuple[str, Path]:
    """The module name and library of ``files``, built unless the cache holds it.

    The cache's layout and how concurrent processes share it: docs/cli.md. The
    library is built in a temporary folder of the cache, which is renamed to its published
    name, ``_mg_<name>_<key[:16]>``, once the library and then its :data:`MANIFEST` (the
    build key, the library's file and its digest) are written; a lock per key makes the
    processes that miss the cache at the same time wait for the one that builds. A folder
    whose manifest does not match (:func:`published`) is rebuilt.

    Raises
    ------
    UsageError
        For a cache of another user or writable by others (:func:`check_private`).
    """
    key = build_key(files, scalar, extra_args, header)
    modname = module_name(name, key)
    root = private_folder(cache_dir(), ENV)
    folder = root / modname
    so = published(folder, key)
    if so is not None:
        return modname, so
    with _locked(root / f"{modname}.lock") as held:
        so = published(folder, key)  # built by the process that held the lock
        if so is not None:
            return modname, so
        if held:  # no other process is building this key: what is left, a killed one left
            for stale in root.glob(f".{modname}-*"):
                shutil.rmtree(stale, ignore_errors=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{modname}-", dir=root))
        try:
            lib = _compile(name, modname, files, scalar, extra_args, header, tmp)
            manifest = f"key {key}\nlibrary {lib.name}\nsha256 {_digest(lib)}\n"
            (tmp / MANIFEST).write_text(manifest)
            return modname, _publish(tmp, folder, key)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise


def compile_files(
    name: str,
    files: dict[str, str],
    scalar: str,
    extra_args: tuple[str, ...] = (),
    *,
    header: str | None = None,
) -> ModuleType:
    """Compile the generated ``files`` of model ``name`` and import the result.

    The module name carries a hash of the sources, so identical code is built once
    (:func:`build_module`), and imported once per process. The cffi declarations are those of
    the generated headers (:func:`header_cdef`): ``<name>.h`` and ``header``, the one
    included instead of it (e.g. ``<name>_closed_loop.h`` for the closed-loop runner).

    Raises
    ------
    UsageError
        For a cache of another user or writable by others (:func:`check_private`).
    """
    modname = module_name(name, build_key(files, scalar, extra_args, header))
    loaded = _LOADED.get((str(cache_dir()), modname))
    if loaded is not None:
        return loaded
    modname, so = build_module(name, files, scalar, extra_args, header)
    spec = importlib.util.spec_from_file_location(modname, so)
    assert spec and spec.loader
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    sys.modules[modname] = module
    _LOADED[(str(cache_dir()), modname)] = module
    return module


#: the modules this process imported, by (cache folder, module name): a module is reused only
#: from the cache it was checked and loaded from (another ``MODELGEN_CACHE`` builds and checks
#: its own)
_LOADED: dict[tuple[str, str], ModuleType] = {}


@dataclass
class CModel:
    """numpy-friendly wrapper around the compiled functions of one model."""

    # the compiled module's lib and _cffi_backend.FFI instance: cffi ships no type stubs
    lib: Any
    ffi: Any
    name: str
    nx: int
    nq: int
    nu: int
    ny: int
    dtype: type
    #: runtime parameters (``codegen.parameters: runtime``): the ``<name>_params`` every call
    #: passes, a copy of ``<name>_params_default`` (change it, or :meth:`load_params`); None in
    #: a literal build
    params: Any = None

    @property
    def _prm(self) -> tuple:
        """The leading argument of a model function: ``(params,)`` or nothing."""
        return () if self.params is None else (self.params,)

    def load_params(self, groups: Iterable[ParamsGroup]) -> None:
        """Write the values of ``groups`` (:func:`modelgen.codegen.lower.params_groups` of a
        model file, the calibrated one, say) into :attr:`params`.

        Raises
        ------
        ValueError
            In a literal build (no parameters to load).
        """
        if self.params is None:
            raise ValueError(f"{self.name} was built with literal parameters")
        for g in groups:
            struct = getattr(self.params, g.name)
            for f in g.fields:
                if f.size:
                    target = getattr(struct, f.name)
                    for i, v in enumerate(f.values):
                        target[i] = float(v)
                else:
                    setattr(struct, f.name, float(f.values[0]))

    def _arr(self, a: npt.ArrayLike, n: int) -> Any:
        buf = self.ffi.new(f"{self.name}_real[{max(n, 1)}]")
        for i, v in enumerate(np.asarray(a, dtype=float).reshape(-1)[:n]):
            buf[i] = v
        return buf

    def _out(self, n: int) -> Any:
        return self.ffi.new(f"{self.name}_real[{max(n, 1)}]")

    def _np(self, buf: Any, n: int) -> np.ndarray:
        return (
            np.frombuffer(
                self.ffi.buffer(buf, n * self.ffi.sizeof(f"{self.name}_real")), dtype=self.dtype
            )
            .astype(float)
            .copy()
        )

    def _fn(self, what: str) -> Any:
        return getattr(self.lib, f"{self.name}_{what}")

    def dynamics(self, x: npt.ArrayLike, u: npt.ArrayLike) -> np.ndarray:
        out = self._out(self.nx)
        self._fn("dynamics")(*self._prm, self._arr(x, self.nx), self._arr(u, self.nu), out)
        return self._np(out, self.nx)

    def mass_matrix(self, x: npt.ArrayLike) -> np.ndarray:
        out = self._out(self.nq * self.nq)
        self._fn("mass_matrix")(*self._prm, self._arr(x, self.nx), out)
        return self._np(out, self.nq * self.nq).reshape(self.nq, self.nq)

    def bias(self, x: npt.ArrayLike) -> np.ndarray:
        out = self._out(self.nq)
        self._fn("bias")(*self._prm, self._arr(x, self.nx), out)
        return self._np(out, self.nq)

    def input_matrix(self, x: npt.ArrayLike) -> np.ndarray:
        out = self._out(self.nq * self.nu)
        self._fn("input_matrix")(*self._prm, self._arr(x, self.nx), out)
        return self._np(out, self.nq * self.nu).reshape(self.nq, self.nu)

    def jacobian(self, x: npt.ArrayLike, u: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        A, B = self._out(self.nx * self.nx), self._out(self.nx * self.nu)
        self._fn("jacobian")(*self._prm, self._arr(x, self.nx), self._arr(u, self.nu), A, B)
        return (
            self._np(A, self.nx * self.nx).reshape(self.nx, self.nx),
            self._np(B, self.nx * self.nu).reshape(self.nx, self.nu),
        )

    def rk4_step(self, x: npt.ArrayLike, u: npt.ArrayLike, dt: float) -> np.ndarray:
        buf = self._arr(x, self.nx)
        self._fn("rk4_step")(*self._prm, buf, self._arr(u, self.nu), dt)
        return self._np(buf, self.nx)

    def energy(self, x: npt.ArrayLike) -> float:
        return float(self._fn("energy")(*self._prm, self._arr(x, self.nx)))

    def outputs(self, x: npt.ArrayLike, u: npt.ArrayLike | None = None) -> np.ndarray:
        out = self._out(self.ny)
        self._fn("outputs")(
            *self._prm,
            self._arr(x, self.nx),
            self._arr(np.zeros(self.nu) if u is None else u, self.nu),
            out,
        )
        return self._np(out, self.ny)

    @property
    def K(self) -> np.ndarray:
        table = self._fn("K") if self.params is None else self.params.control.K
        return self._np(table, self.nu * self.nx).reshape(self.nu, self.nx)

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
        self.m._fn("controller_init")(self.state, *self.m._prm)

    def step(self, x: npt.ArrayLike, t: float) -> tuple[np.ndarray, int]:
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

    def init(self, x0: npt.ArrayLike) -> None:
        self.m._fn("estimator_init")(self.state, *self.m._prm, self.m._arr(x0, self.m.nx))

    def step(self, y: npt.ArrayLike, u: npt.ArrayLike) -> tuple[np.ndarray, int]:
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

    def predict(self, xhat: npt.ArrayLike, u_hist: npt.ArrayLike) -> tuple[np.ndarray, int]:
        """``<name>_estimator_predict``: ``xhat`` carried ``len(u_hist) - 1`` ticks ahead over
        the command history ``u_hist`` (rows: 1, 2, ... ticks ago); (x_ahead, status)."""
        m = self.m
        hist = np.asarray(u_hist, dtype=float).reshape(-1, m.nu)
        out = m._out(m.nx)
        status = m._fn("estimator_predict")(
            *m._prm, m._arr(xhat, m.nx), m._arr(hist.ravel(), hist.size), hist.shape[0] - 1, out
        )
        return m._np(out, m.nx), int(status)

    def push(self, u_hist: npt.ArrayLike, u: npt.ArrayLike) -> np.ndarray:
        """``<name>_command_push`` on a copy of the history ``u_hist``; returns it."""
        m = self.m
        hist = np.asarray(u_hist, dtype=float).reshape(-1, m.nu)
        buf = m._arr(hist.ravel(), hist.size)
        m._fn("command_push")(buf, hist.shape[0] - 1, m._arr(u, m.nu))
        return m._np(buf, hist.size).reshape(hist.shape)


def check_modes(lib: Any, name: str) -> None:
    """The generated header's ``<NAME>_MODE_*`` macros are :class:`Mode`'s values."""
    P = name.upper()
    header = {k[len(P) + 6 :]: getattr(lib, k) for k in dir(lib) if k.startswith(f"{P}_MODE_")}
    python = {m.name: int(m) for m in Mode}
    if header != python:
        raise RuntimeError(f"{name}.h modes {header} differ from control.reference.Mode {python}")


def build_c(
    built: Built,
    scalar: str = "double",
    extra_args: tuple[str, ...] = (),
    parameters: str | None = None,
) -> CModel:
    """Generate and compile ``built``'s C; return the wrapper. ``parameters`` overrides the
    model's ``codegen.parameters`` (``literal`` or ``runtime``)."""
    files = generate(built, scalar=scalar, parameters=parameters)
    p = built.spec.name
    mod = compile_files(p, files, scalar, extra_args)
    check_modes(mod.lib, p)
    dm = built.derived
    params = None
    if parameters_mode(built, parameters) == "runtime":
        params = mod.ffi.new(f"{p}_params *")
        params[0] = getattr(mod.lib, f"{p}_params_default")  # a const: cffi reads its value
    return CModel(
        mod.lib,
        mod.ffi,
        built.spec.name,
        dm.nx,
        dm.nq,
        dm.nu,
        len(dm.outputs),
        np.float64 if scalar == "double" else np.float32,
        params,
    )
