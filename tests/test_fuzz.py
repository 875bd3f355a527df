"""Fuzz tests of the model loader and of ``modelgen derive`` on random and mutated model files.

A model file may come from a stranger. Whatever it holds, the loader either accepts it or refuses
it with one located line (``error: FILE:LINE: KEY: ...``); it never raises anything else, never
hangs, and ``modelgen derive`` never writes outside ``--out`` nor exits 1 on a bad model.

The examples are derandomised (the same in every run, so CI is reproducible); run with
``--hypothesis-seed=random`` style settings locally (``FUZZ_RANDOM=1``) to explore new ones.
"""

from __future__ import annotations

import contextlib
import io
import os
import signal
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from modelgen.cli import main
from modelgen.errors import ModelError
from modelgen.model.load import load_text

ROOT = Path(__file__).resolve().parent.parent
BASES = {p.name: p.read_text() for p in sorted((ROOT / "models").glob("*.yaml"))}
BASES.update(
    {f"tests/{p.name}": p.read_text() for p in sorted((ROOT / "tests" / "models").glob("*.yaml"))}
)

#: fragments a hostile or careless author might put anywhere
FRAGMENTS = [
    "",
    " ",
    ":",
    "- ",
    "[",
    "]",
    "{",
    "}",
    ",",
    "&a ",
    "*a",
    "!!python/object:os.system ",
    "!!binary ",
    "? ",
    "|",
    ">",
    "#",
    "'",
    '"',
    "\t",
    "\\",
    "%",
    "@",
    "`",
    "~",
    "null",
    "yes",
    "1e309",
    "-1e309",
    "nan",
    ".inf",
    "-.inf",
    "0",
    "-0",
    "1e-320",
    "10**400",
    "2**64**64",
    "9" * 400,
    "__import__('os')",
    "x.__class__",
    "lambda: 0",
    "sin",
    "sin(",
    "t",
    "pi",
    "int",
    "double",
    "lambda",
    "None",
    "E",
    "I",
    "x_dot_dot",
    "theta1_ddot",
    "wrap(",
    "sat(1)",
    "step",
    "(" * 120,
    ")" * 120,
    "[" * 80,
    "a" * 300,
    "\u00e9",
    "\u0274kw_lambda",
    "\x00",
]
NUMBERS = ["0", "-1", "1e309", "nan", "1e-300", "1e300", "2", "-0.0", "1/0", "0**0", "(-8)**(1/3)"]

FUZZ = settings(
    max_examples=int(os.environ.get("FUZZ_EXAMPLES", "250")),
    derandomize=not os.environ.get("FUZZ_RANDOM"),
    database=None,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)


@st.composite
def mutated(draw) -> tuple[str, str]:
    """(base file name, text): a model file with 1 to 4 random edits."""
    name = draw(st.sampled_from(sorted(BASES)))
    lines = BASES[name].split("\n")
    for _ in range(draw(st.integers(1, 4))):
        i = draw(st.integers(0, len(lines) - 1))
        op = draw(
            st.sampled_from(
                ["replace_value", "delete", "duplicate", "insert", "number", "splice", "indent"]
            )
        )
        line = lines[i]
        if op == "replace_value" and ":" in line:
            head = line.split(":", 1)[0]
            lines[i] = f"{head}: {draw(st.sampled_from(FRAGMENTS))}"
        elif op == "delete" and len(lines) > 1:
            del lines[i]
        elif op == "duplicate":
            lines.insert(i, line)
        elif op == "insert":
            j = draw(st.integers(0, len(line)))
            frag = draw(st.one_of(st.sampled_from(FRAGMENTS), st.text(max_size=6)))
            lines[i] = line[:j] + frag + line[j:]
        elif op == "number":
            digits = [k for k, c in enumerate(line) if c.isdigit()]
            if digits:
                k = draw(st.sampled_from(digits))
                lines[i] = line[:k] + draw(st.sampled_from(NUMBERS)) + line[k + 1 :]
        elif op == "splice":
            other = BASES[draw(st.sampled_from(sorted(BASES)))].split("\n")
            lines[i] = draw(st.sampled_from(other))
        elif op == "indent":
            lines[i] = draw(st.sampled_from(["", " ", "  ", "    "])) + line.lstrip()
    return name, "\n".join(lines)


def _one_located_line(exc: ModelError, file: str) -> None:
    text = exc.format()
    assert text.startswith(f"error: {file}:"), text
    assert "\n" not in text, text
    assert "Traceback" not in text


@contextlib.contextmanager
def _time_limit(seconds: int):
    """Fail instead of hanging (SIGALRM: main thread, POSIX)."""

    def on_alarm(signum, frame):
        raise TimeoutError(f"no answer within {seconds} s")

    old = signal.signal(signal.SIGALRM, on_alarm)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


@FUZZ
@given(mutated())
def test_loader_accepts_or_refuses_with_one_line(case):
    name, text = case
    start = time.process_time()
    with _time_limit(20):
        try:
            load_text(text, file="fuzz.yaml")
        except ModelError as exc:
            _one_located_line(exc, "fuzz.yaml")
    assert time.process_time() - start < 10.0


@FUZZ
@given(st.text(max_size=400))
def test_loader_on_random_text(text):
    with _time_limit(20):
        try:
            load_text(text, file="noise.yaml")
        except ModelError as exc:
            _one_located_line(exc, "noise.yaml")


def _tree(root: Path) -> set[Path]:
    return {p.relative_to(root) for p in root.rglob("*")}


@settings(FUZZ, max_examples=int(os.environ.get("FUZZ_DERIVE_EXAMPLES", "25")))
@given(mutated())
def test_derive_never_crashes_nor_writes_outside_out(tmp_path_factory, case):
    """The whole pipeline on loader-valid mutations too: exit 0 or 2, writes under --out only."""
    _, text = case
    work = tmp_path_factory.mktemp("fuzz")
    model = work / "model.yaml"
    model.write_text(text)
    before = _tree(work)
    err = io.StringIO()
    old = Path.cwd()
    os.chdir(work)
    try:
        with (
            _time_limit(120),
            contextlib.redirect_stderr(err),
            contextlib.redirect_stdout(io.StringIO()),
        ):
            rc = main(["derive", "model.yaml", "--out", "out"])
    finally:
        os.chdir(old)
    stderr = err.getvalue()
    assert rc in (0, 2), stderr
    outside = {p for p in _tree(work) - before if p.parts[0] != "out"}
    assert not outside, f"wrote outside --out: {sorted(map(str, outside))}"
    if rc == 2:
        lines = stderr.strip().split("\n")
        assert len(lines) == 1 and lines[0].startswith("error: model.yaml:"), stderr
        assert not (work / "out").exists(), "a refused model must write nothing"


@pytest.mark.parametrize("name", sorted(BASES))
def test_unmutated_bases_load(name):
    """The fuzz bases themselves are valid: the mutations start from accepted files."""
    load_text(BASES[name], file=name)
