"""The generated C under AddressSanitizer and UndefinedBehaviorSanitizer, fed hostile states.

``tests/c/sanitize_driver.c`` calls every public function of a generated model (dynamics, mass
matrix, bias, input matrix, Jacobian, outputs, energy, RK4 step, controller, estimator) on 4000
states: ordinary, large, huge (up to DBL_MAX), tiny and subnormal, signed zeros, NaN and +-inf,
and the estimator on hostile measurements too (its estimate must stay finite), and its latency
prediction on hostile command histories (finite from any finite start). Built with
``-fsanitize=address,undefined,float-divide-by-zero,float-cast-overflow
-fno-sanitize-recover=all``: any report aborts the run and fails the test. The controller's
output is checked on every call: finite, within the model's limits, and FAULT whenever the
state is not finite.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from helpers_c import (
    ROOT,
    SCALARS,
    SEED_MODELS,
    TEST_MODELS,
    built,
    generated,
    model_id,
    need,
    run,
    write_files,
)

from modelgen.control.reference import Mode

# the whole file is in the slow tier (docs/development.md#tests)
pytestmark = [pytest.mark.slow, pytest.mark.sanitize]

DRIVER = ROOT / "tests" / "c" / "sanitize_driver.c"
SANITIZE = (
    "-fsanitize=address,undefined,float-divide-by-zero,float-cast-overflow",
    "-fno-sanitize-recover=all",
    "-fno-omit-frame-pointer",
)
#: the driver's state kinds 4, 5, 6 (see make_state) hold a NaN or an infinity
NON_FINITE_KINDS = (4, 5, 6)
MODELS = SEED_MODELS + [p for p in TEST_MODELS if p.stem in ("acrobot", "double_cartpole")]


def _sizes(header: str, prefix: str) -> dict[str, str]:
    P = prefix.upper()
    out = {}
    for n in ("NX", "NU", "NQ", "NY"):
        m = re.search(rf"#define {P}_{n} (\d+)", header)
        assert m, f"{P}_{n} missing from the header"
        out[n] = m.group(1)
    return out


@pytest.mark.parametrize("scalar", SCALARS)
@pytest.mark.parametrize("path", MODELS, ids=model_id)
def test_generated_code_is_clean_under_sanitizers(tmp_path, path, scalar):
    gcc = need("gcc")
    b = built(path)
    name = b.spec.name
    files = generated(path, scalar)
    write_files(tmp_path, files)
    sizes = _sizes(files[f"{name}.h"], name)
    has_estimator = f"{name}_estimator.c" in files
    sources = sorted(str(tmp_path / f) for f in files if f.endswith(".c"))
    exe = tmp_path / "driver"
    run(
        [
            gcc,
            "-std=c99",
            "-O1",
            "-g",
            *SANITIZE,
            f"-I{tmp_path}",
            f'-DMG_HEADER="{name}.h"',
            f"-DMG_PREFIX={name}",
            *(f"-DMG_{k}={v}" for k, v in sizes.items()),
            *(["-DMG_HAS_ESTIMATOR=1", "-DMG_HIST=3"] if has_estimator else []),
            str(DRIVER),
            *sources,
            "-o",
            str(exe),
            "-lm",
        ]
    )
    proc = run([exe], timeout=300)
    assert "runtime error" not in proc.stderr and "Sanitizer" not in proc.stderr, proc.stderr

    rows = [line.split() for line in proc.stdout.splitlines()]
    if has_estimator:
        assert rows[-2:] == [["estimator_nonfinite", "0"], ["predict_nonfinite", "0"]], rows[-2:]
        rows = rows[:-2]
    assert len(rows) == 4000
    mode = np.array([int(r[0]) for r in rows])
    u = np.array([[float(v) for v in r[1:]] for r in rows])
    lims = [b.spec.control.limits.get(n, (-math.inf, math.inf)) for n in b.spec.inputs]
    lo = np.array([lim[0] for lim in lims])
    hi = np.array([lim[1] for lim in lims])
    assert np.all(np.isfinite(u)), "the controller output a non-finite input"
    tol = 1e-6 * np.maximum(1.0, np.abs(np.r_[lo, hi][np.isfinite(np.r_[lo, hi])])).max(initial=1.0)
    assert np.all(u >= lo - tol) and np.all(u <= hi + tol), "an input beyond its limits"
    kinds = np.arange(4000) % 8
    non_finite = np.isin(kinds, NON_FINITE_KINDS)
    assert np.all(mode[non_finite] == Mode.FAULT), "a non-finite state not in FAULT"
    assert set(np.unique(mode)) <= set(Mode)
