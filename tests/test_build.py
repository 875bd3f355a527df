"""modelgen.codegen.build: the cffi declarations come from the generated headers."""

from __future__ import annotations

import dataclasses
import math

import pytest

from modelgen.codegen import build as cbuild
from modelgen.codegen.render import generate
from modelgen.control.reference import Mode


def test_cdef_is_the_header(built, tmp_path, monkeypatch):
    """The header's prototypes, structs and integer macros reach cffi, ``<name>_real`` resolved;
    the header's mode macros are Mode; the same sources are built once."""
    monkeypatch.setenv("MODELGEN_CACHE", str(tmp_path))
    b = built("furuta")
    files = generate(b, scalar="float")
    sources = [t for f, t in files.items() if f.endswith(".c")]
    cdef = cbuild.header_cdef([files["furuta.h"]], sources, {"FURUTA_REAL": "float"})
    assert "typedef float furuta_real;" in cdef
    assert "FURUTA_MODE_BALANCE = 2," in cdef and "} furuta_mode;" in cdef
    assert 'extern "C"' not in cdef and "/*" not in cdef and "#if" not in cdef
    assert "furuta_controller_step(" in cdef and "furuta_estimator_predict(" in cdef

    m = cbuild.build_c(b, scalar="float")
    assert {k: getattr(m.lib, f"FURUTA_MODE_{k}") for k in Mode.__members__} == {
        mode.name: int(mode) for mode in Mode
    }
    assert m.ffi.sizeof("furuta_real") == 4
    built_so = sorted(tmp_path.rglob("*.so"))
    assert len(built_so) == 1
    mtime = built_so[0].stat().st_mtime_ns
    cbuild.build_c(b, scalar="float")  # the cached module, not a new build
    assert sorted(tmp_path.rglob("*.so")) == built_so
    assert built_so[0].stat().st_mtime_ns == mtime


def test_no_controller_no_controller_api(built, tmp_path, monkeypatch):
    """Without a design the header still declares the controller API, but nothing defines
    it: the cdef leaves it out and the module builds."""
    monkeypatch.setenv("MODELGEN_CACHE", str(tmp_path))
    b = dataclasses.replace(built("cartpole"), design=None, laws=None, estimator=None)
    m = cbuild.build_c(b)
    assert not hasattr(m.lib, "cartpole_controller_step")
    assert math.isfinite(m.energy([0.0] * m.nx))
    assert m.lib.CARTPOLE_MODE_FAULT == Mode.FAULT


def test_mode_mismatch_is_caught():
    class Lib:
        X_MODE_SWINGUP, X_MODE_COAST, X_MODE_BALANCE, X_MODE_FAULT = 0, 2, 1, 3

    with pytest.raises(RuntimeError, match="modes"):
        cbuild.check_modes(Lib(), "x")
