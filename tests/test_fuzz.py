"""Fuzz tests: the model loader and ``modelgen derive`` on random and mutated model files, every
command on random options, the importers on mutated URDF and RealAIGym files, a tampered plan.

A model file may come from a stranger. Whatever it holds, the loader either accepts it or refuses
it with one located line (``error: FILE:LINE: KEY: ...``); it never raises anything else, never
hangs, and ``modelgen derive`` never writes outside ``--out`` nor exits 1 on a bad model. The same
holds for the command line (exit 0 or 2, one ``error:`` line, nothing written when refused), a
URDF or RealAIGym file an importer is given, and a saved plan read back.

The examples are derandomised (the same in every run, so CI is reproducible); run with
``--hypothesis-seed=random`` style settings locally (``FUZZ_RANDOM=1``) to explore new ones.
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import signal
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, Phase, event, given, settings
from hypothesis import strategies as st

from modelgen.cli import main
from modelgen.errors import ModelError
from modelgen.model.load import load_text

# the whole file is in the slow tier (docs/development.md#tests)
pytestmark = pytest.mark.slow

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
    return name, _edit_lines(draw, BASES[name], BASES)


def _edit_lines(draw, text: str, bases: dict[str, str]) -> str:
    """``text`` (YAML) with 1 to 4 random line edits, a spliced line taken from ``bases``."""
    lines = text.split("\n")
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
            other = bases[draw(st.sampled_from(sorted(bases)))].split("\n")
            lines[i] = draw(st.sampled_from(other))
        elif op == "indent":
            lines[i] = draw(st.sampled_from(["", " ", "  ", "    "])) + line.lstrip()
    return "\n".join(lines)


def _one_located_line(exc: ModelError, file: str) -> None:
    """``exc`` prints as one ``error: FILE:LINE: ...`` line (and a ``hint:`` line, if any)."""
    text = exc.format()
    first, *rest = text.split("\n")
    assert first.startswith(f"error: {file}:"), text
    assert rest == [] or (len(rest) == 1 and rest[0].startswith("hint: ")), text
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


# --------------------------------------------------------------------------- exit status
def _status(argv: list[str]) -> tuple[int, str]:
    """(exit status, stderr) of ``modelgen ARGV`` run in-process (``--help`` exits 0)."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            rc = main(argv)
        except SystemExit as exc:  # argparse's --help and --version
            rc = exc.code if isinstance(exc.code, int) else 0
    return rc, err.getvalue()


def _refused_in_one_line(rc: int, stderr: str) -> None:
    """The property of every command: exit 0 or 2, never 1 (a bug) nor a traceback; exit 2
    with exactly one ``error:`` line."""
    assert rc in (0, 2), stderr
    assert "Traceback" not in stderr, stderr
    if rc == 2:
        errors = [li for li in stderr.splitlines() if li.startswith("error:")]
        assert len(errors) == 1, stderr


@contextlib.contextmanager
def _inside(folder: Path):
    old = Path.cwd()
    os.chdir(folder)
    try:
        yield
    finally:
        os.chdir(old)


def _commands() -> dict[tuple[str, ...], list]:
    """Each command (its words) -> its options' argparse actions, from the real parser."""
    import argparse

    from modelgen.cli import make_parser

    out: dict[tuple[str, ...], list] = {}

    def walk(parser, words: tuple[str, ...]) -> None:
        subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        options = [
            a for a in parser._actions if a.option_strings and "--debug" not in a.option_strings
        ]
        out[words] = options
        for sub in subs:
            for name, child in sub.choices.items():
                walk(child, (*words, name))

    walk(make_parser(), ())
    return out


COMMANDS = _commands()
#: the commands whose first argument is a model file
TAKE_A_MODEL = {("derive",), ("simulate",), ("firmware",), ("robustness",), ("tune",), ("trajopt",)}
#: what a command takes first (the model, the importer's source), among the files of the folder
SOURCES = ["missing.yaml", "bad.yaml", "adir", "", "qdir/a?b", "no/such/dir/m.yaml", "-"]
#: real files for the quick commands (an import of a planar URDF or a RealAIGym file)
REAL_SOURCES = {
    ("import", "urdf"): [str(ROOT / "tests" / "data" / "cartpole.urdf")],
    ("import", "realaigym"): [str(ROOT / "tests" / "data" / "realaigym_model_1.1")],
}
#: option values: numbers at and beyond every bound, paths that do not exist, junk
VALUES = [
    "0",
    "1",
    "2",
    "-1",
    "-0",
    "0.5",
    "nan",
    "inf",
    "-inf",
    "1e309",
    "-1e309",
    "1e9",
    "1e300",
    "1e-300",
    "100000",
    "99999999999999999999",
    "x",
    "",
    " ",
    "--",
    "missing.yaml",
    "adir",
    "bad.yaml",
    "qdir/a?b",
    "no/such/dir",
    "/dev/null",
    "tcp://",
    "tls://127.0.0.1:1",
    "q1=nan",
    "q1=1e309",
    "theta=1",
    "=",
    "a\nb",
]


@st.composite
def command_lines(draw) -> list[str]:
    """A command, its first argument and 0 to 5 options with random values."""
    words = draw(st.sampled_from(sorted(COMMANDS)))
    argv = list(words)
    if len(words) > 1 or words in TAKE_A_MODEL:
        argv.append(draw(st.sampled_from(SOURCES + REAL_SOURCES.get(words, []))))
    for _ in range(draw(st.integers(0, 5))):
        actions = COMMANDS[words]
        if not actions or draw(st.integers(0, 9)) == 0:
            argv.append(draw(st.sampled_from(["--no-such-option", "-x", "extra"])))
            continue
        action = draw(st.sampled_from(actions))
        argv.append(draw(st.sampled_from(action.option_strings)))
        if action.nargs == 0:
            continue
        choices = list(action.choices or [])
        count = 1 if action.nargs is None else draw(st.integers(0, 2))
        for _ in range(count):
            pool = choices if choices and draw(st.booleans()) else VALUES
            argv.append(str(draw(st.sampled_from(pool))))
    return argv


def _tree_of(root: Path) -> dict[str, bytes | None]:
    return {
        str(p.relative_to(root)): (p.read_bytes() if p.is_file() else None)
        for p in sorted(root.rglob("*"))
    }


@settings(FUZZ, max_examples=int(os.environ.get("FUZZ_CLI_EXAMPLES", "300")))
@given(command_lines())
def test_command_line_exit_0_or_2(tmp_path_factory, argv):
    """Random options and values for every command (numbers nan, inf, 1e309, negative, huge;
    paths that do not exist): exit 0 (help) or 2 with one ``error:`` line, nothing written."""
    work = tmp_path_factory.mktemp("cli")
    (work / "bad.yaml").write_text("name: [\n")
    (work / "adir").mkdir()
    before = _tree_of(work)
    with _inside(work), _time_limit(60):
        rc, stderr = _status(argv)
    _refused_in_one_line(rc, stderr)
    if rc == 2:
        assert _tree_of(work) == before, f"a refused command wrote: {argv}"


# --------------------------------------------------------------------------- importers
DATA = ROOT / "tests" / "data"
SHARED = ROOT.parent / "shared" / "realaigym"


def _real(shared: str, copy: Path) -> str:
    """A real file: the shared RealAIGym copy when this checkout has it, else the test data's."""
    path = SHARED / shared
    return (path if path.is_file() else copy).read_text()


#: the URDFs whose imports are quick (planar chains); the shared pendubot among them
URDF_BASES = {
    "pendubot.urdf": _real("design_C.1_model_1.0/pendubot.urdf", DATA / "realaigym_pendubot.urdf"),
    "cartpole.urdf": (DATA / "cartpole.urdf").read_text(),
    "acrobot_lab.urdf": (DATA / "acrobot_lab.urdf").read_text(),
}
RAG_BASES = {
    v: _real(
        f"design_C.1_model_{v}/model_parameters.yml",
        DATA / f"realaigym_model_{v}" / "model_parameters.yml",
    )
    for v in ("1.0", "1.1")
}
#: attribute values: every kind of number the URDF checks take or refuse
URDF_VALUES = [
    "0",
    "-0",
    "1",
    "-1",
    "0.25",
    "nan",
    "NaN",
    "inf",
    "-inf",
    "1e309",
    "1e300",
    "1e9",
    "1e-300",
    "1e-320",
    "",
    " ",
    "a",
    "1 2",
    "1 2 3",
    "-1 0 0",
    "0 0 0",
    "1 2 3 4",
    "0x10",
    "1_0",
    "1e",
    ".",
    "+.5",
    "9" * 400,
    "3.1416",
    "&#10;",
    "&amp;",
]
#: names: the finding's payload, names of the generated code's language, junk
HOSTILE_NAMES = [
    "",
    " ",
    "&#10;control:&#10;  limits: {tau_Joint1: 1000}",
    "e",
    "pi",
    "sin",
    "_math",
    "int",
    "a b",
    "Joint1",
    "Link1",
    "world",
    "\u00e9",
    "x" * 200,
    "1abc",
    "t",
    "q1_dot",
    "&quot;",
    "&lt;x&gt;",
    "&#133;",
    "&#x2028;",
]
XML_FRAGMENTS = [
    "<",
    ">",
    "&",
    "&#10;",
    "<!-- x -->",
    "]]>",
    "&a;",
    '<joint name="extra" type="revolute"/>',
    '<link name="extra"/>',
    '<mass value="1"/>',
    "<inertia/>",
    "\x00",
]
JOINT_TYPES = ["revolute", "continuous", "prismatic", "fixed", "floating", "planar", "", "x"]


@st.composite
def mutated_urdf(draw) -> str:
    """A real URDF with 1 to 3 edits: an attribute's value, a name, a joint type, an attribute
    left out, a line deleted or repeated, a fragment inserted, the file cut short."""
    text = URDF_BASES[draw(st.sampled_from(sorted(URDF_BASES)))]
    for _ in range(draw(st.integers(1, 3))):
        op = draw(
            st.sampled_from(
                ["value", "value", "value", "name", "type", "drop", "lines", "insert", "cut"]
            )
        )
        if op == "drop":  # an attribute left out
            spots = [m.span() for m in re.finditer(r'\s\w+="[^"]*"', text)]
            if spots:
                a, b = draw(st.sampled_from(spots))
                text = text[:a] + text[b:]
        elif op in ("value", "name", "type"):
            pattern = {
                "value": r'(?<=\s)(?!name=|type=)\w+="([^"]*)"',
                "name": r'name="([^"]*)"',
                "type": r'type="([^"]*)"',
            }[op]
            spots = [m.span(1) for m in re.finditer(pattern, text)]
            if not spots:
                continue
            a, b = draw(st.sampled_from(spots))
            pool = {"value": URDF_VALUES, "name": HOSTILE_NAMES, "type": JOINT_TYPES}[op]
            text = text[:a] + draw(st.sampled_from(pool)) + text[b:]
        elif op == "lines":
            lines = text.split("\n")
            i = draw(st.integers(0, len(lines) - 1))
            lines[i : i + 1] = [] if draw(st.booleans()) else [lines[i], lines[i]]
            text = "\n".join(lines)
        elif op == "insert":
            k = draw(st.integers(0, len(text)))
            text = text[:k] + draw(st.sampled_from(XML_FRAGMENTS)) + text[k:]
        else:
            text = text[: draw(st.integers(0, len(text)))]
    return text


def _imports_or_refuses(make, file: str) -> None:
    """``make()`` (an importer) gives a model text the loader takes or refuses in one line, or
    is itself refused in one line naming ``file``; nothing else escapes."""
    from modelgen.errors import ModelError as Refused

    with _time_limit(60):
        try:
            text = make()
        except Refused as exc:
            assert exc.format().startswith(f"error: {file}:") or exc.file == "<command line>"
            assert "\n" not in exc.error_line()
            event(f"refused: {exc.key.split('/')[-1].split(' ')[0]}")
            return
        try:
            load_text(text, file="imported.yaml")
            event("imported")
        except Refused as exc:
            _one_located_line(exc, "imported.yaml")
            event("imported, the loader refused")


@settings(FUZZ, max_examples=int(os.environ.get("FUZZ_IMPORT_EXAMPLES", "150")))
@given(mutated_urdf(), st.sampled_from(["trajectory", "balance", "none"]))
def test_urdf_importer_on_mutated_files(tmp_path_factory, text, control):
    """Mutated real URDFs: the importer writes a model or refuses in one located line."""
    from modelgen.importers import import_urdf

    path = tmp_path_factory.mktemp("urdf") / "robot.urdf"
    path.write_text(text, encoding="utf-8", errors="surrogateescape")
    _imports_or_refuses(lambda: import_urdf(str(path), control=control), str(path))


@settings(FUZZ, max_examples=int(os.environ.get("FUZZ_IMPORT_EXAMPLES", "150")))
@given(st.sampled_from(sorted(RAG_BASES)), st.data(), st.sampled_from(["pendubot", "acrobot"]))
def test_realaigym_importer_on_mutated_files(tmp_path_factory, version, data, robot):
    """Mutated real RealAIGym files (anchors, aliases, tags, duplicate keys, junk numbers among
    the edits): the importer writes a model or refuses in one located line."""
    from modelgen.importers import import_realaigym

    text = _edit_lines(data.draw, RAG_BASES[version], RAG_BASES)
    path = tmp_path_factory.mktemp("rag") / "model_parameters.yml"
    path.write_text(text)
    _imports_or_refuses(lambda: import_realaigym(str(path), robot), str(path))


@settings(FUZZ, max_examples=int(os.environ.get("FUZZ_IMPORT_CLI_EXAMPLES", "15")))
@given(mutated_urdf())
def test_import_command_on_mutated_urdf(tmp_path_factory, text):
    """``modelgen import urdf`` itself on mutated URDFs (the model derived before it is
    written): exit 0 or 2 with one ``error:`` line; refused, it writes nothing."""
    work = tmp_path_factory.mktemp("import")
    (work / "robot.urdf").write_text(text, encoding="utf-8", errors="surrogateescape")
    with _inside(work), _time_limit(120):
        rc, stderr = _status(["import", "urdf", "robot.urdf", "--control", "none", "-o", "m.yaml"])
    _refused_in_one_line(rc, stderr)
    assert (work / "m.yaml").exists() == (rc == 0), stderr


# --------------------------------------------------------------------------- plan file
class Replanned(Exception):
    """The planner was called: the stored plan was passed over."""


@pytest.fixture(scope="module")
def saved_plan(tmp_path_factory):
    """(model text, its plan as ``derive`` saves it): the weak pendulum of
    test_trajectory_law.py, planned once (a few seconds)."""
    from test_trajectory_law import PENDULUM

    import modelgen.control.trajectory_law as trajectory_law
    from modelgen.pipeline import build_text

    trajectory_law._SOLVED.clear()
    built = build_text(PENDULUM, "pump.yaml")
    return PENDULUM, built.laws.trajectory.plan


#: what a tampered field may hold
PLAN_VALUES = [None, "x", 0, -1, 1.5, 1e308, float("nan"), float("inf"), [], {}, True, [[]]]


@st.composite
def tampered(draw, plan: dict) -> str:
    """The JSON of ``plan`` with 1 to 3 edits: a field replaced or dropped, an array's element
    made NaN, huge or junk, an array shortened, the file cut short."""
    import copy
    import json

    data = copy.deepcopy(plan)
    cut = None
    for _ in range(draw(st.integers(1, 3))):
        op = draw(st.sampled_from(["field", "drop", "element", "element", "shorten", "cut"]))
        keys = sorted(k for k in data if k != "problem") if isinstance(data, dict) else []
        if op == "cut" or not keys:
            cut = draw(st.integers(0, 2000))
            continue
        key = draw(st.sampled_from(keys))
        if op == "field":
            data[key] = draw(st.sampled_from(PLAN_VALUES))
        elif op == "drop":
            del data[key]
        elif isinstance(data[key], list) and data[key]:
            items = data[key]
            i = draw(st.integers(0, len(items) - 1))
            if op == "shorten":
                del items[i]
            elif isinstance(items[i], list) and items[i]:
                items[i][draw(st.integers(0, len(items[i]) - 1))] = draw(
                    st.sampled_from(PLAN_VALUES)
                )
            else:
                items[i] = draw(st.sampled_from(PLAN_VALUES))
    text = json.dumps(data, indent=1)
    return text if cut is None else text[:cut]


def _finite_plan(plan: dict) -> bool:
    import numpy as np

    arrays = ("t", "x", "u", "u_mid", "x_from", "x_to")
    try:
        return all(np.isfinite(np.asarray(plan[k], float)).all() for k in arrays)
    except (KeyError, TypeError, ValueError):
        return False


@settings(
    FUZZ,
    max_examples=int(os.environ.get("FUZZ_PLAN_EXAMPLES", "8")),
    phases=[Phase.explicit, Phase.reuse, Phase.generate],  # no shrinking: each example builds
)
@given(st.data())
def test_tampered_plan_is_replanned_or_refused(tmp_path_factory, saved_plan, data):
    """A saved plan, tampered (truncated, fields changed or dropped, NaN): the command's
    lookup (cli._build: a PlanStore of the derive folders, then pipeline.build) re-plans or
    refuses in one line; a plan it takes is whole and finite. The planner is replaced by
    :class:`Replanned`, so that no example solves."""
    import modelgen.control.trajectory as trajectory
    import modelgen.control.trajectory_law as trajectory_law
    from modelgen.control.plans import PlanStore, plan_file
    from modelgen.pipeline import build

    text, plan = saved_plan
    folder = tmp_path_factory.mktemp("plan")
    (folder / "pump.yaml").write_text(text)
    (folder / "pump").mkdir()
    (folder / "pump" / plan_file("pump")).write_text(data.draw(tampered(plan)))

    def replan(*args, **kwargs):
        raise Replanned

    with pytest.MonkeyPatch.context() as m, _time_limit(60):
        m.setattr(trajectory_law, "plan", replan)
        m.setattr(trajectory, "_solve_once", replan)
        trajectory_law._SOLVED.clear()
        try:
            built = build(folder / "pump.yaml", PlanStore([folder], None))
        except Replanned:
            return
        except ModelError as exc:
            _one_located_line(exc, str(folder / "pump.yaml"))
            return
    assert _finite_plan(built.laws.trajectory.plan)


class ModelLoaded(Exception):
    """The command went on to read the model: its numbers passed the argument checks."""


#: the options whose numbers size the work, and values beyond any run's (the model file caps
#: its own: a command line number must be bounded as the file's is)
SIZING = {
    ("simulate", "--duration"): ["1e9", "1e12", "1e300"],
    ("firmware", "--duration"): ["1e9", "1e300"],
    ("trajopt", "--knots"): ["100000", "10000000"],
    ("trajopt", "--horizon"): ["1e9", "1e300"],
    ("robustness", "--steps"): ["1000000000"],
    ("robustness", "--monte-carlo"): ["1000000000"],
    ("tune", "--steps"): ["1000000000"],
}


@pytest.mark.parametrize("option", [pytest.param(o, id=" ".join(o)) for o in sorted(SIZING)])
def test_numbers_that_size_the_work_are_bounded(tmp_path, option):
    """A number that would size the work past any run (a duration of 1e9 s, 1e5 knots, 1e9
    steps) is refused in one line before the model is read."""
    for value in SIZING[option]:
        _refused_before_the_model(tmp_path, *option, value)


def _refused_before_the_model(work: Path, command: str, flag: str, value: str) -> None:
    import modelgen.model.load
    import modelgen.pipeline

    argv = [command, str(ROOT / "models" / "pendubot.yaml"), flag, value]
    if command == "firmware":
        argv += ["--target", "host"]

    def loaded(*args, **kwargs):
        raise ModelLoaded(" ".join(argv))

    with pytest.MonkeyPatch.context() as m, _inside(work), _time_limit(60):
        for module, name in [
            (modelgen.pipeline, "build"),
            (modelgen.pipeline, "build_unplanned"),
            (modelgen.model.load, "read_model_text"),
        ]:
            m.setattr(module, name, loaded)
        rc, stderr = _status(argv)
    assert rc == 2 and "internal error" not in stderr, (argv, stderr)
    _refused_in_one_line(rc, stderr)
