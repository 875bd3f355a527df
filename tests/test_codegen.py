"""Hygiene of the generated C, for every model of ``models/`` and ``tests/models/``, in double
and in float (``--scalar float``).

* every ``.c`` compiles with the strict flags (``-std=c99 -Wall -Wextra -Wpedantic -Werror
  -Wshadow -Wdouble-promotion -Wstrict-prototypes -Wmissing-prototypes``) at ``-O2`` and at
  ``-O0``; the header compiles on its own as C99 and as C++ (its ``extern "C"``);
* all files of a model link into a program with only ``-lm``, and that program runs;
* ``nm -u``: only libm (and compiler-emitted ``mem*``) functions, never heap, stdio or exit;
* ``nm``: every defined global symbol starts with ``<name>_``; no writable data at all (no
  global mutable state);
* ``generate`` is deterministic, in this process and in another one with another hash seed;
* the header documents the index of every state and input and has the size macros;
* no timestamp, date or absolute path in any file.

The wheel and what an installed modelgen does are in ``test_install.py``.
"""

from __future__ import annotations

import difflib
import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from helpers_c import (
    ALL_MODELS,
    C_FLOAT_LITERAL,
    DATE_PATTERNS,
    ROOT,
    SCALARS,
    STRICT_CFLAGS,
    TEST_MODELS,
    built,
    closed_loop_files,
    generated,
    literal_problems,
    model_id,
    need,
    require_gcc,
    run,
    write_files,
)

# the whole file is in the slow tier (docs/development.md#tests)
pytestmark = pytest.mark.slow

CASES = [pytest.param(p, s, id=f"{model_id(p)}-{s}") for p in ALL_MODELS for s in SCALARS]

FORBIDDEN = {
    "malloc",
    "calloc",
    "realloc",
    "free",
    "aligned_alloc",
    "posix_memalign",
    "alloca",
    "printf",
    "fprintf",
    "sprintf",
    "snprintf",
    "puts",
    "putchar",
    "fputs",
    "fwrite",
    "exit",
    "_exit",
    "abort",
    "atexit",
    "assert",
    "__assert_fail",
    "__stack_chk_fail",
    "longjmp",
    "setjmp",
    "time",
    "clock",
    "rand",
    "getenv",
}
_LIBM = (
    "sin cos tan asin acos atan atan2 sinh cosh tanh exp log log10 floor ceil fabs sqrt "
    "pow fmod fmin fmax sincos hypot round trunc copysign"
).split()
ALLOWED_UNDEFINED = {f for n in _LIBM for f in (n, n + "f")} | {"memset", "memcpy", "memmove"}
WRITABLE_NM_TYPES = set("BbDdGgSsCVv")  # .bss, .data, small data, common, weak objects


def _compile(src: Path, obj: Path, flags: tuple[str, ...]) -> tuple[int, str]:
    proc = subprocess.run(
        ["gcc", *STRICT_CFLAGS, *flags, "-c", str(src), "-o", str(obj)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    return proc.returncode, proc.stdout + proc.stderr


@pytest.fixture(scope="module")
def other_process():
    """Started first, so that it runs while gcc does: ``generate`` of tests/models in another
    interpreter with another string-hash seed (0: none; this process is randomised unless
    PYTHONHASHSEED says otherwise), printing the sha256 of every file."""
    seed = "0" if os.environ.get("PYTHONHASHSEED", "random") != "0" else "12345"
    proc = subprocess.Popen(
        [sys.executable, "-c", _DIGEST_SCRIPT, seed, *map(str, TEST_MODELS)],
        cwd=ROOT,
        env=dict(os.environ, PYTHONHASHSEED=seed),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    yield proc
    if proc.poll() is None:
        proc.kill()
        proc.communicate()


@pytest.fixture(scope="module")
def compiled(tmp_path_factory, other_process) -> dict:
    """Every model x scalar written out and every ``.c`` compiled at -O2 and -O0, in parallel.

    Maps (path, scalar) to {"dir": folder, "O2": {file: (rc, log)}, "O0": {...}}.
    """
    need("gcc")
    root = tmp_path_factory.mktemp("codegen")
    jobs, out = [], {}
    for p in ALL_MODELS:
        for s in SCALARS:
            d = write_files(root / s / p.stem, generated(p, s))
            out[(p, s)] = {"dir": d, "O2": {}, "O0": {}}
            for c in sorted(d.glob("*.c")):
                for level in ("O2", "O0"):
                    obj = c.with_suffix(f".{level}.o")
                    jobs.append(((p, s), level, c.name, c, obj, (f"-{level}",)))
    with ThreadPoolExecutor(max_workers=os.cpu_count() or 2) as pool:
        futures = [
            (key, level, name, pool.submit(_compile, c, obj, flags))
            for key, level, name, c, obj, flags in jobs
        ]
        for key, level, name, fut in futures:
            out[key][level][name] = fut.result()
    return out


def _objects(compiled: dict, path: Path, scalar: str) -> list[Path]:
    entry = compiled[(path, scalar)]
    failed = [n for n, (rc, _) in entry["O2"].items() if rc]
    if failed:
        pytest.fail(f"{model_id(path)} ({scalar}): {', '.join(failed)} did not compile")
    return sorted(entry["dir"].glob("*.O2.o"))


def _nm(*args: str | Path) -> list[list[str]]:
    need("nm")
    return [line.split() for line in run(["nm", *args]).stdout.splitlines() if line.strip()]


# -- compiling -------------------------------------------------------------------------------
@pytest.mark.parametrize(("path", "scalar"), CASES)
@pytest.mark.parametrize("level", ["O2", "O0"])
def test_strict_compile(compiled: dict, path: Path, scalar: str, level: str) -> None:
    results = compiled[(path, scalar)][level]
    assert results, f"{model_id(path)}: no .c file generated"
    errors = [f"--- {name}:\n{log}" for name, (rc, log) in results.items() if rc or log.strip()]
    assert not errors, (
        f"{model_id(path)} ({scalar}): gcc {' '.join(STRICT_CFLAGS)} -{level} "
        "-c failed or warned:\n" + "\n".join(errors)
    )


@pytest.mark.parametrize(("path", "scalar"), CASES)
def test_header_alone_c_and_cxx(compiled: dict, path: Path, scalar: str) -> None:
    """``<name>.h`` is self-contained C99 and valid C++ (extern "C"), warning-free."""
    need("g++")
    d, name = compiled[(path, scalar)]["dir"], built(path).spec.name
    header = d / f"{name}.h"
    run(["gcc", *STRICT_CFLAGS, "-x", "c", "-fsyntax-only", header])
    run(
        [
            "g++",
            "-std=c++11",
            "-Wall",
            "-Wextra",
            "-Wpedantic",
            "-Werror",
            "-Wshadow",
            "-x",
            "c++",
            "-fsyntax-only",
            header,
        ]
    )
    text = header.read_text()
    assert 'extern "C" {' in text and "#ifdef __cplusplus" in text


def _driver(name: str, has_controller: bool) -> str:
    """A C program calling every public function once (and checking a few results)."""
    P, r = name.upper(), f"{name}_real"
    ctl = (
        f"""
    {{
        {name}_controller c;
        int mode;
        {name}_controller_init(&c);
        mode = {name}_controller_step(&c, x, ({r})0, u);
        if (mode < {P}_MODE_SWINGUP || mode > {P}_MODE_FAULT) return 3;
        if (isnan({name}_K[0])) return 4;
    }}"""
        if has_controller
        else ""
    )
    return f"""#include <math.h>
#include "{name}.h"
int main(void)
{{
    {r} x[{P}_NX] = {{0}}, u[{P}_NU] = {{0}}, xd[{P}_NX], M[{P}_NQ * {P}_NQ], h[{P}_NQ];
    {r} B[{P}_NQ * {P}_NU], A[{P}_NX * {P}_NX], Bx[{P}_NX * {P}_NU], y[{P}_NY + 1];
    int i;
    for (i = 0; i < {P}_NX; ++i) x[i] = ({r})(0.1 * (i + 1));
    {name}_dynamics(x, u, xd);
    {name}_mass_matrix(x, M);
    {name}_bias(x, h);
    {name}_input_matrix(x, B);
    {name}_jacobian(x, u, A, Bx);
    {name}_outputs(x, u, y);
    if (isnan({name}_energy(x))) return 1;
    {name}_rk4_step(x, u, ({r})0.001);
    for (i = 0; i < {P}_NX; ++i) if (!isfinite(x[i]) || !isfinite(xd[i])) return 2;{ctl}
    return 0;
}}
"""


@pytest.mark.parametrize(("path", "scalar"), CASES)
def test_links_with_only_libm_and_runs(
    compiled: dict, path: Path, scalar: str, tmp_path: Path
) -> None:
    objs = _objects(compiled, path, scalar)
    b = built(path)
    d = compiled[(path, scalar)]["dir"]
    main = tmp_path / "main.c"
    main.write_text(_driver(b.spec.name, b.design is not None))
    exe = tmp_path / "main"
    run(["gcc", *STRICT_CFLAGS, "-O2", f"-I{d}", main, *objs, "-o", exe, "-lm"])
    proc = subprocess.run([str(exe)], capture_output=True, timeout=30)
    assert proc.returncode == 0, f"{model_id(path)} ({scalar}): driver exited {proc.returncode}"


# -- symbols ---------------------------------------------------------------------------------
@pytest.mark.parametrize(("path", "scalar"), CASES)
def test_no_heap_stdio_or_exit(compiled: dict, path: Path, scalar: str) -> None:
    objs = _objects(compiled, path, scalar)
    defined = {row[-1] for o in objs for row in _nm("--defined-only", o) if len(row) >= 3}
    undefined = {row[-1] for o in objs for row in _nm("-u", o) if len(row) >= 2} - defined
    assert not undefined & FORBIDDEN, f"{model_id(path)} ({scalar}): uses {undefined & FORBIDDEN}"
    unexpected = undefined - ALLOWED_UNDEFINED
    assert not unexpected, (
        f"{model_id(path)} ({scalar}): undefined symbols beyond libm: {sorted(unexpected)}"
    )


@pytest.mark.parametrize(("path", "scalar"), CASES)
def test_symbols_prefixed_and_no_mutable_state(compiled: dict, path: Path, scalar: str) -> None:
    prefix = built(path).spec.name + "_"
    for o in _objects(compiled, path, scalar):
        rows = [r for r in _nm("--defined-only", o) if len(r) == 3]
        globals_ = [name for _, typ, name in rows if typ.isupper()]
        assert globals_, f"{o.name}: no global symbol at all"
        bad = [n for n in globals_ if not n.startswith(prefix)]
        assert not bad, f"{model_id(path)} ({scalar}): {o.name}: unprefixed globals {bad}"
        writable = [(name, typ) for _, typ, name in rows if typ in WRITABLE_NM_TYPES]
        assert not writable, (
            f"{model_id(path)} ({scalar}): {o.name}: writable data "
            f"(global mutable state) {writable}"
        )


@pytest.mark.parametrize(("path", "scalar"), CASES)
def test_public_functions_defined(compiled: dict, path: Path, scalar: str) -> None:
    """Every function of INTERFACES.md (and ``_outputs``) is defined."""
    b = built(path)
    p = b.spec.name
    want = {
        f"{p}_{f}"
        for f in (
            "dynamics",
            "mass_matrix",
            "bias",
            "input_matrix",
            "jacobian",
            "rk4_step",
            "energy",
            "outputs",
        )
    }
    if b.design is not None:
        want |= {f"{p}_K", f"{p}_controller_init", f"{p}_controller_step"}
    have = {
        r[2]
        for o in _objects(compiled, path, scalar)
        for r in _nm("--defined-only", "-g", o)
        if len(r) == 3
    }
    assert want <= have, f"{model_id(path)} ({scalar}): missing {sorted(want - have)}"


# -- text ------------------------------------------------------------------------------------
@pytest.mark.parametrize(("path", "scalar"), CASES)
def test_generate_is_deterministic_in_process(path: Path, scalar: str) -> None:
    from modelgen.codegen.render import generate

    first = generated(path, scalar)
    again = generate(built(path), scalar=scalar)
    assert sorted(again) == sorted(first)
    for name in first:
        assert again[name] == first[name], f"{model_id(path)} ({scalar}): {name} differs"


def _digests(files: dict[str, str]) -> dict[str, str]:
    return {n: hashlib.sha256(t.encode()).hexdigest() for n, t in sorted(files.items())}


_DIGEST_SCRIPT = """
import hashlib, json, sys
from modelgen.pipeline import build
from modelgen.codegen.render import generate
out = {}
for path in sys.argv[2:]:  # argv[1]: the hash seed, for the record
    b = build(path)
    for s in ("double", "float"):
        out[path + ":" + s] = {n: hashlib.sha256(t.encode()).hexdigest()
                               for n, t in sorted(generate(b, scalar=s).items())}
print(json.dumps(out))
"""


def test_generate_is_deterministic_across_processes(other_process: subprocess.Popen) -> None:
    """Another interpreter with another string-hash seed produces the same bytes (for
    tests/models; test_golden.py does the same for models/ through the command line)."""
    stdout, stderr = other_process.communicate(timeout=300)
    assert other_process.returncode == 0, stderr
    other = json.loads(stdout)
    for p in TEST_MODELS:
        for s in SCALARS:
            mine = _digests(generated(p, s))
            theirs = other[f"{p}:{s}"]
            diff = sorted(n for n in set(mine) | set(theirs) if mine.get(n) != theirs.get(n))
            assert not diff, (
                f"{model_id(p)} ({s}): {diff} differ between processes "
                f"(PYTHONHASHSEED={other_process.args[3]})"
            )


@pytest.mark.parametrize(("path", "scalar"), CASES)
def test_header_documents_states_inputs_and_sizes(path: Path, scalar: str) -> None:
    b = built(path)
    dm, p = b.derived, b.spec.name
    P = p.upper()
    text = generated(path, scalar)[f"{p}.h"]
    for i, s in enumerate(dm.states):
        assert re.search(rf"^ \*\s+x\[{i}\]\s+{re.escape(str(s))}\s", text, re.M), (
            f"{model_id(path)}: header comment does not list state x[{i}] = {s}"
        )
        assert re.search(rf"^#define {P}_X_{re.escape(str(s).upper())} {i}$", text, re.M), (
            f"{model_id(path)}: no index macro {P}_X_{str(s).upper()} {i}"
        )
    for i, n in enumerate(b.spec.inputs):
        assert re.search(rf"^ \*\s+u\[{i}\]\s+{re.escape(n)}\s", text, re.M), (
            f"{model_id(path)}: header comment does not list input u[{i}] = {n}"
        )
        assert re.search(rf"^#define {P}_U_{re.escape(n.upper())} {i}$", text, re.M)
    for macro, value in (("NX", dm.nx), ("NQ", dm.nq), ("NU", dm.nu), ("NY", len(dm.outputs))):
        assert re.search(rf"^#define {P}_{macro} {value}$", text, re.M), f"{P}_{macro}"
    assert f"typedef {P}_REAL {p}_real;" in text
    assert re.search(rf"^#define {P}_REAL {scalar}$", text, re.M)


@pytest.mark.parametrize(("path", "scalar"), CASES)
def test_no_timestamps_or_local_paths(path: Path, scalar: str) -> None:
    local = {str(ROOT), str(Path.home()), tempfile.gettempdir() + os.sep}
    for name, text in generated(path, scalar).items():
        for pat in DATE_PATTERNS:
            m = pat.search(text)
            assert m is None, (
                f"{model_id(path)} ({scalar}): {name}: timestamp-like text {m.group(0)!r}"
            )
        for loc in local:
            assert loc not in text, f"{model_id(path)} ({scalar}): {name} contains {loc!r}"


def test_date_patterns_catch_dates() -> None:
    """The patterns of the test above do find the usual date stamps."""
    for stamp in (
        "2024-05-17",
        "17/05/2024",
        "Generated at 12:34:56",
        "May 17 2024",
        "17 May 2024",
        "__DATE__",
    ):
        assert any(p.search(stamp) for p in DATE_PATTERNS), stamp
    for fine in ("0.0285376*t0", "1/150", "x[0]  theta1", "sha256 769ab96beabcd136"):
        assert not any(p.search(fine) for p in DATE_PATTERNS), fine


def test_long_assignments_are_wrapped_without_changing_a_token() -> None:
    """A printed sum longer than the line: broken before its operators, every line within
    LINE_LENGTH, the tokens unchanged; short lines, comments and directives untouched."""
    from modelgen.codegen.render import LINE_LENGTH, tidy

    terms = [f"{1000.0 + i}*x[{i % 4}]" for i in range(12)]
    line = "        const double s0 = " + " + ".join(terms) + " - 2.5*t0;"
    assert len(line) > LINE_LENGTH
    wrapped = tidy(line).rstrip("\n").split("\n")
    assert len(wrapped) > 1 and all(len(w) <= LINE_LENGTH for w in wrapped)
    assert all(w.lstrip().startswith(("+ ", "- ")) for w in wrapped[1:])
    assert " ".join(" ".join(wrapped).split()) == " ".join(line.split())
    for keep in (
        "    y = a + b;",
        "#define M_LONG " + " + ".join(terms),
        "    z = " + " + ".join(terms) + "; /* a comment */",
    ):
        assert tidy(keep) == keep + "\n"


@pytest.mark.parametrize(("path", "scalar"), CASES)
def test_controller_reads_like_hand_written_code(path: Path, scalar: str) -> None:
    """The cost-to-go is one table and one helper, not an expanded polynomial; temporaries do
    not look like the time ``t``; no ``(void)`` cast of a parameter a function could drop."""
    p = built(path).spec.name
    text = generated(path, scalar).get(f"{p}_controller.c")
    if text is None:
        return
    assert not re.search(r"\bt\d+\b", text), "CSE temporaries named like the time t"
    assert "(void)c;" not in text
    assert text.count("(void)t;") <= 1
    uses_cost = f"{p}_cost(dx_eq)" in text
    assert uses_cost == (f"static const {p}_real {p}_S[" in text)
    if uses_cost:
        assert text.count(f"static {p}_real {p}_cost(") == 1
        # the S entries (the long ones, which cannot be other constants) are only in the table
        head, rest = text.split(f"{p}_S[", 1)
        table, tail = rest.split("};", 1)
        for lit in set(re.findall(r"\d+\.\d{8,}(?:e[+-]?\d+)?", table)):
            assert lit not in head + tail, lit


def test_pendubot_switcher_calls_the_cost_helper() -> None:
    """The pendubot's switch conditions read ``cost < c`` through pendubot_cost."""
    text = generated(ROOT / "models" / "pendubot.yaml", "double")["pendubot_controller.c"]
    body = text.split("static int pendubot_select_mode(", 1)[1].split("\n}\n", 1)[0]
    assert "cost = pendubot_cost(dx_eq);" in body
    assert "if (cost < pendubot_balance_when) {" in body
    assert "if (cost < pendubot_coast_when) {" in body
    assert "flag" not in body  # a condition is an int expression in the if, not a variable
    for key, value in (("balance_when", "744300.0"), ("coast_when", "1238000.0")):
        decl = (
            f"static const pendubot_real pendubot_{key} = {value}; /* from control.switch.{key} */"
        )
        assert decl in text, f"the switch threshold {key} is not a named constant"
        assert value not in body


#: literals too common to be one constant's (a kT of 1 multiplies where 1.0 also appears)
_COMMON_LITERALS = {0.0, 1.0, -1.0, 2.0, 0.5}


def _literal_count(text: str, lit: str) -> int:
    return len(re.findall(rf"(?<![\w.]){re.escape(lit)}(?![\w.])", text))


@pytest.mark.parametrize("scalar", SCALARS)
def test_law_constants_are_named_static_consts(scalar: str) -> None:
    """The laws' named constants (swing-up gains, the PFL's kp, kd and target, the kick) are
    ``static const <p>_<name>`` at file scope, read by name in the laws: their literal is
    declared once and not folded into the laws' code (the functions; a saturation limit of
    the same value is another table's)."""
    from modelgen.codegen.printing import c_literal

    f = "f" if scalar == "float" else ""
    want = {
        "pendubot": {"target": None, "kp": "75.0", "kd": "14.5"},
        "cartpole": {"kE": "5.0", "kT": "1.0", "kB": "700000.0", "kx": "15.5", "kv": "0.6"},
        "furuta": {"kE": "11.0", "kT": "1.2", "kp": "0.08", "kd": "0.005", "th": "0.5"},
    }
    for p, consts in want.items():
        text = generated(ROOT / "models" / f"{p}.yaml", scalar)[f"{p}_controller.c"]
        for name, lit in consts.items():
            decl = re.search(
                rf"^static const {p}_real {p}_{name} = (\S+); /\* from control\.swingup\.",
                text,
                re.M,
            )
            assert decl, f"{p}: no static const {p}_{name}"
            if lit is not None:
                assert decl.group(1) == lit + f
            assert len(re.findall(rf"\b{p}_{name}\b", text)) >= 2, f"{p}_{name} is not read"
        code = text.split(f"static int {p}_state_ok(", 1)[1]  # the functions
        laws = built(ROOT / "models" / f"{p}.yaml").laws
        assert [c.name.rsplit(".", 1)[-1] for c, _ in laws.constants][: len(consts)] == list(consts)
        for _, v in laws.constants:
            if v not in _COMMON_LITERALS:
                lit = c_literal(v, scalar)
                assert _literal_count(code, lit) == 0, f"{p}: {lit} folded into the laws"
                decls = re.findall(
                    rf"^static const {p}_real {p}_\w+ = {re.escape(lit)};", text, re.M
                )
                assert len(decls) == 1, f"{p}: {lit} declared {len(decls)} times"
    pendubot = generated(ROOT / "models" / "pendubot.yaml", scalar)["pendubot_controller.c"]
    assert "109.559" not in pendubot, "kp * target folded into one literal"
    furuta = generated(ROOT / "models" / "furuta.yaml", scalar)["furuta_controller.c"]
    assert "< furuta_th) {" in furuta, "the switch reads the named threshold"
    assert f"? 1.0{f} : 0.0{f}" not in furuta, "a condition printed as a double"


def test_law_constant_names_avoid_the_generated_identifiers() -> None:
    """A gain named like a generated identifier (``K``, ``cost``) gets ``<p>_law_<name>``."""
    import sympy as sp

    from modelgen.codegen.lower import constant_names
    from modelgen.control.laws import constant_symbol

    class Laws:
        constants = tuple(
            (constant_symbol(f"control.swingup.gains.{n}"), 1.0) for n in ("K", "kE", "x_eq")
        )

    names = constant_names("cp", Laws)  # type: ignore[arg-type]
    assert list(names.values()) == ["cp_law_K", "cp_kE", "cp_law_x_eq"]
    assert all(isinstance(s, sp.Symbol) for s in names)


# -- form: literals, layout, licence, scalar type --------------------------------------------
def _all_files(path: Path, scalar: str) -> dict[str, str]:
    """Every C file derive writes for the model (and the closed-loop harness's, with a
    controller)."""
    files = closed_loop_files(path, scalar) or generated(path, scalar)
    return {name: text for name, text in files.items() if name.endswith((".c", ".h"))}


@pytest.mark.parametrize(("path", "scalar"), CASES)
def test_every_literal_is_shortest_in_its_type(path: Path, scalar: str) -> None:
    """Every floating literal of every generated file reads back as the number it stands
    for in its own type (``f``: float) with no shorter digits doing so: a float build prints
    the float's digits (``0.0285376f``), not a double's (``0.028537600000000007f``)."""
    for name, text in _all_files(path, scalar).items():
        problems = literal_problems(text)
        assert not problems, f"{model_id(path)} ({scalar}): {name}: " + "; ".join(problems[:5])
        if scalar == "float" and name.endswith(".c") and "closed_loop" not in name:
            code = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
            doubles = [m.group(0) for m in C_FLOAT_LITERAL.finditer(code) if not m.group(2)]
            assert not doubles, f"{model_id(path)}: {name}: double literals {doubles[:5]}"


def test_model_numbers_are_computed_exactly() -> None:
    """Products of the model's decimals are computed exactly and rounded once: the pendubot's
    m2 l2 lc2 terms print as 0.0285376, its estimator's 0.1^2 as 0.01, never their
    double-arithmetic noise (0.028537600000000007, 0.010000000000000002)."""
    files = generated(ROOT / "models" / "pendubot.yaml", "double")
    model, est = files["pendubot_model.c"], files["pendubot_estimator.c"]
    assert "0.0285376 * " in model and "0.0285376000" not in model
    assert "    0.01, /* theta1 */" in est and "0.010000000000000002" not in est
    noisy = re.compile(r"\d\.\d*(?:0000000|9999999)\d{1,2}(?:e[-+]\d+)?\b")
    for name in ("pendubot_model.c", "pendubot_estimator.c"):
        code = re.sub(r"/\*.*?\*/", "", files[name], flags=re.S)  # numbers in words aside
        assert not noisy.findall(code), (name, noisy.findall(code)[:5])


def _clang_format() -> str:
    """The clang-format of the PyPI wheel (the ``test`` extra pins it)."""
    try:
        import clang_format
    except ImportError:  # the test extra installs it: a missing one is a failure, not a skip
        pytest.fail("clang-format is not installed: pip install -e '.[test]'")
    exe = Path(clang_format.__file__).parent / "data" / "bin" / "clang-format"
    return str(exe if exe.is_file() else shutil.which("clang-format"))


@pytest.mark.parametrize("scalar", SCALARS)
def test_layout_is_clang_formats(scalar: str, tmp_path: Path) -> None:
    """Every generated C file of every model is unchanged by clang-format with the
    repository's .clang-format (4-space indents, the operators' spacing, braces, aligned
    continuations): the layout is checked, not assumed."""
    style = ROOT / ".clang-format"
    assert style.is_file()
    exe = _clang_format()
    written = []
    for path in ALL_MODELS:
        d = write_files(tmp_path / path.stem, _all_files(path, scalar))
        written += sorted(d.glob("*.[ch]"))
    bad = []
    for f in written:
        proc = run([exe, f"--style=file:{style}", f])
        if proc.stdout != f.read_text():
            diff = difflib.unified_diff(
                f.read_text().splitlines(),
                proc.stdout.splitlines(),
                "generated",
                "clang-format",
                n=0,
                lineterm="",
            )
            bad.append(f"{f.parent.name}/{f.name}:\n" + "\n".join(list(diff)[2:8]))
    assert not bad, (
        f"{len(bad)} files ({scalar}) are not as clang-format lays them out:\n" + "\n".join(bad[:4])
    )


def test_clang_format_check_sees_a_misindent(tmp_path: Path) -> None:
    """The layout check fails on what it is meant to catch: a statement at 8 spaces where
    4 belong (the old model.c), and an operator without its spaces."""
    exe, style = _clang_format(), ROOT / ".clang-format"
    for bad in (
        "void f(void)\n{\n    int a = 1;\n        a = a + 1;\n}\n",
        "int g(int a)\n{\n    return a*2;\n}\n",
    ):
        f = tmp_path / "x.c"
        f.write_text(bad)
        assert run([exe, f"--style=file:{style}", f]).stdout != bad


@pytest.mark.parametrize(("path", "scalar"), CASES)
def test_every_file_carries_the_licence(path: Path, scalar: str) -> None:
    """An SPDX line naming the repository's licence (LICENSE: MIT) opens every C file."""
    assert (ROOT / "LICENSE").read_text().startswith("MIT License")
    for name, text in _all_files(path, scalar).items():
        assert text.startswith("/* SPDX-License-Identifier: MIT */\n"), name
    assert generated(path, scalar)["CMakeLists.txt"].startswith("# SPDX-License-Identifier: MIT\n")


def test_report_carries_the_licence() -> None:
    """report.md opens with the SPDX line as a Markdown (HTML) comment; analysis.json, JSON,
    has no comments to carry one."""
    from modelgen.codegen.report import report_markdown

    text = report_markdown(built(ROOT / "models" / "pendubot.yaml"))
    assert text.startswith("<!-- SPDX-License-Identifier: MIT -->\n# pendubot\n")


@pytest.mark.parametrize("scalar", SCALARS)
def test_header_refuses_another_scalar_type(scalar: str, tmp_path: Path) -> None:
    """``-D<NAME>_REAL=<other type>`` stops the build with an #error (the .c files hold the
    generated type's literals and libm calls); the generated type itself, given or not,
    builds."""
    require_gcc()
    path = ROOT / "tests" / "models" / "acrobot.yaml"
    name = built(path).spec.name
    d = write_files(tmp_path, generated(path, scalar))
    other = "float" if scalar == "double" else "double"
    src = d / f"{name}_model.c"
    for given in (None, scalar):
        flags = [] if given is None else [f"-D{name.upper()}_REAL={given}"]
        run(["gcc", *STRICT_CFLAGS, *flags, "-fsyntax-only", src])
    proc = subprocess.run(
        ["gcc", *STRICT_CFLAGS, f"-D{name.upper()}_REAL={other}", "-fsyntax-only", str(src)],
        capture_output=True,
        text=True,
    )
    assert proc.returncode != 0 and f"{name.upper()}_REAL must be {scalar}" in proc.stderr


@pytest.mark.parametrize(("path", "scalar"), CASES)
def test_header_declares_enums_and_sized_arrays(path: Path, scalar: str) -> None:
    """Modes, phases and estimator status are enum constants (their values unchanged), and
    the gain table is declared with its size."""
    p = built(path).spec.name
    P = p.upper()
    header = generated(path, scalar)[f"{p}.h"]
    modes = re.search(r"typedef enum \{\n(.*?)\} " + p + r"_mode;", header, re.S)
    assert modes, "no mode enum"
    assert re.findall(r"(\w+) = (\d+)", modes.group(1)) == [
        (f"{P}_MODE_{m}", str(i)) for i, m in enumerate(("SWINGUP", "COAST", "BALANCE", "FAULT"))
    ]
    assert not re.search(rf"#define {P}_(MODE|PHASE|EST_OK|EST_REJECTED|EST_RESET)\b", header)
    assert f"extern const {p}_real {p}_K[{P}_NU * {P}_NX];" in header
    if f"{p}_estimator" in header:
        assert (
            f"{P}_EST_OK = 0,\n    {P}_EST_REJECTED = 1,\n    {P}_EST_RESET = 2\n}} {p}_est_status;"
            in header
        )
