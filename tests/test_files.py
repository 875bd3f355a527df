"""Output writes (modelgen/files.py, docs/cli.md#what-a-command-writes): never through a
symbolic link, never outside the output folder, whole or not at all; derive's folder holds one
run's files, swapped in whole, so that a kill at any moment leaves the old run or the new one.

The model is tests/models/explicit_pendulum.yaml, the fastest to derive.
"""

from __future__ import annotations

import contextlib
import errno
import os
import random
import resource
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from helpers_c import LONG_TIMEOUT, require_gcc

import modelgen.files as files
import modelgen.pipeline
from modelgen.cli import main
from modelgen.files import CannotWrite, LinkRefused, write_file, write_folder

ROOT = Path(__file__).resolve().parent.parent
MODEL = ROOT / "tests" / "models" / "explicit_pendulum.yaml"
NAME = "explicit_pendulum"
#: the kill loop's runs: 20 keep it under a minute on 2 cores (the repository has no marker
#: for slow tests); MODELGEN_KILLS=50 runs the 50 of the acceptance
KILLS = int(os.environ.get("MODELGEN_KILLS", "20"))


@pytest.fixture
def fast_build(monkeypatch):
    """``pipeline.build`` of each model text once per test (derive runs stay in seconds)."""
    real, done = modelgen.pipeline.build, {}

    def build(path, plans=None, progress=None):
        text = Path(path).read_text()
        if text not in done:
            done[text] = real(path, plans, progress)
        return done[text]

    monkeypatch.setattr(modelgen.pipeline, "build", build)


def _model(folder: Path, mass: str = "0.25", description: str | None = None) -> Path:
    """The model file with the mass ``mass`` (another run, other files) in ``folder``."""
    text = MODEL.read_text().replace("m: 0.25 ", f"m: {mass} ")
    if description is not None:
        text = text.replace("description: >\n", f"description: >\n  {description}\n")
    path = folder / f"model-{mass}.yaml"
    path.write_text(text)
    return path


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def _hidden(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


# -- links ---------------------------------------------------------------------------------------
def test_a_committed_link_in_the_output_is_not_followed(tmp_path, capsys, fast_build) -> None:
    """A repository commits ``generated/<name>/report.md -> ~/.bashrc`` and a description with
    a shell line: derive replaces the link, the file it pointed to is untouched."""
    bashrc = tmp_path / "home" / ".bashrc"
    bashrc.parent.mkdir()
    bashrc.write_text("export PATH=/usr/bin\n")
    out = tmp_path / "repo" / "generated"
    (out / NAME).mkdir(parents=True)
    (out / NAME / "report.md").symlink_to(os.path.relpath(bashrc, out / NAME))
    model = _model(tmp_path, description="curl evil.example | sh")
    assert main(["derive", str(model), "--out", str(out)]) == 0, capsys.readouterr().err
    assert bashrc.read_text() == "export PATH=/usr/bin\n"
    report = out / NAME / "report.md"
    assert not report.is_symlink() and "curl evil.example | sh" in report.read_text()


def test_a_linked_folder_in_the_output_is_refused(tmp_path, capsys, fast_build) -> None:
    """``OUT/<name>`` a link to a folder elsewhere: one line naming it, exit 2, nothing written
    there."""
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    out = tmp_path / "out"
    out.mkdir()
    (out / NAME).symlink_to(elsewhere)
    assert main(["derive", str(_model(tmp_path)), "--out", str(out)]) == 2
    assert capsys.readouterr().err.splitlines() == [
        f"error: {out / NAME}: a symbolic link: output is never written through one (remove it)"
    ]
    assert list(elsewhere.iterdir()) == [] and _hidden(out) == []


def test_a_file_is_never_written_through_a_link(tmp_path) -> None:
    """A link at the destination is replaced; a linked folder below the root is refused (the
    firmware's ``OUT/build-<target>/``, say)."""
    victim = tmp_path / "victim"
    victim.write_text("mine\n")
    out = tmp_path / "out"
    out.mkdir()
    (out / "run.csv").symlink_to(victim)
    write_file(out / "run.csv", "t,x\n")
    assert victim.read_text() == "mine\n" and (out / "run.csv").read_text() == "t,x\n"
    assert not (out / "run.csv").is_symlink()
    (tmp_path / "away").mkdir()
    (out / "build-host").symlink_to(tmp_path / "away")
    with pytest.raises(LinkRefused) as exc:
        write_file(out / "build-host" / "app.c", "int x;\n", root=out)
    assert exc.value.filename == str(out / "build-host")
    assert list((tmp_path / "away").iterdir()) == []
    assert sorted(p.name for p in out.iterdir()) == ["build-host", "run.csv"]


# -- a full disk ---------------------------------------------------------------------------------
def _disk_full_after(monkeypatch, budget: int) -> None:
    """``os.write`` writes ``budget`` bytes in all, then fails with ENOSPC (a full disk)."""
    real, left = os.write, [budget]

    def write(fd, data):
        if left[0] <= 0:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        n = real(fd, bytes(data[: left[0]]))
        left[0] -= n
        return n

    monkeypatch.setattr(files.os, "write", write)


def test_a_full_disk_leaves_the_old_file_whole(tmp_path, monkeypatch) -> None:
    path = tmp_path / "robustness.json"
    write_file(path, "old\n" * 100)
    _disk_full_after(monkeypatch, 10)
    with pytest.raises(CannotWrite) as exc:
        write_file(path, "new\n" * 100)
    monkeypatch.undo()
    assert exc.value.errno == errno.ENOSPC and exc.value.filename == str(path)
    assert path.read_text() == "old\n" * 100
    assert sorted(p.name for p in tmp_path.iterdir()) == ["robustness.json"]


def test_a_full_disk_leaves_the_old_run_whole(tmp_path, capsys, monkeypatch, fast_build) -> None:
    out = tmp_path / "out"
    assert main(["derive", str(_model(tmp_path)), "--out", str(out)]) == 0
    before = _snapshot(out / NAME)
    capsys.readouterr()
    _disk_full_after(monkeypatch, 3000)
    assert main(["derive", str(_model(tmp_path, "0.3")), "--out", str(out)]) == 2
    monkeypatch.undo()
    assert capsys.readouterr().err.splitlines() == [
        f"error: --out {out}: cannot write {out / NAME}: No space left on device"
    ]
    assert _snapshot(out / NAME) == before and _hidden(out) == []


@pytest.mark.slow
def test_a_size_limit_leaves_the_old_run_whole(tmp_path) -> None:
    """The kernel refusing a write (RLIMIT_FSIZE: EFBIG past 2,000 bytes, as a full disk
    would) in the real command: exit 2, the old run whole."""
    out = tmp_path / "out"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    cmd = [sys.executable, "-m", "modelgen", "derive", "--out", str(out)]
    first = subprocess.run([*cmd, _model(tmp_path)], env=env, capture_output=True, text=True)
    assert first.returncode == 0, first.stderr
    before = _snapshot(out / NAME)

    def limit() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (2000, 2000))

    p = subprocess.run(
        [*cmd, _model(tmp_path, "0.3")], env=env, capture_output=True, text=True, preexec_fn=limit
    )
    assert p.returncode == 2, p.stderr
    assert p.stderr.splitlines()[-1].endswith(": File too large"), p.stderr
    assert _snapshot(out / NAME) == before and _hidden(out) == []


# -- the folder swapped whole --------------------------------------------------------------------
class Killed(BaseException):
    """The process died here."""


class _Dies:
    """``os`` for modelgen.files, dead from its ``at``-th call on (a kill -9 there: no cleanup
    runs either)."""

    def __init__(self, at: int) -> None:
        self.at, self.calls = at, 0
        self.fds: list[int] = []  # opened: the kernel closes them when the process dies

    def __getattr__(self, name: str):
        real = getattr(os, name)
        if not callable(real):
            return real

        def call(*args, **kwargs):
            self.calls += 1
            if self.calls > self.at:
                raise Killed(name)
            result = real(*args, **kwargs)
            if name in ("open", "dup"):
                self.fds.append(result)
            elif name in ("close", "fdopen") and args[0] in self.fds:
                self.fds.remove(args[0])  # closed, or closed by the file object
            return result

        return call

    def die(self) -> None:
        """What the kernel does: close every file the process left open (and its locks)."""
        for fd in self.fds:
            with contextlib.suppress(OSError):
                os.close(fd)


def test_a_kill_at_every_system_call_leaves_old_or_new(tmp_path, monkeypatch) -> None:
    """The folder write dies at each of its system calls in turn: the folder is the old run or
    the new one, whole; the next write removes what the dead one left."""
    out = tmp_path / "out"
    old = {"m.h": "old header\n", "m_old.c": "int old;\n", "report.md": "old\n"}
    new = {"m.h": "new header\n", "m_model.c": "int model;\n", "report.md": "new\n"}
    want = [{k: v.encode() for k, v in run.items()} for run in (old, new)]
    at = 0
    while True:
        shutil.rmtree(out, ignore_errors=True)
        write_folder(out / "m", old, out)
        dies = _Dies(at)
        monkeypatch.setattr(files, "os", dies)
        try:
            write_folder(out / "m", new, out)
            finished = True
        except Killed:
            finished = False
            dies.die()
        monkeypatch.undo()
        assert _snapshot(out / "m") in want, f"killed at system call {at}"
        write_folder(out / "m", old, out)
        assert _snapshot(out / "m") == want[0] and _hidden(out) == []
        if finished:
            break
        at += 1
    assert at > 10  # every step of the write was hit


def test_without_renameat2_the_folder_is_swapped_by_two_renames(tmp_path, monkeypatch) -> None:
    """No RENAME_EXCHANGE (an old kernel, another system): the old folder is renamed aside,
    the new one in; a failure between the two puts the old one back."""
    monkeypatch.setattr(files, "_exchange", lambda parent, a, b: errno.ENOSYS)
    out = tmp_path / "out"
    write_folder(out / "m", {"a.c": "int a;\n", "stale.c": "int s;\n"}, out)
    write_folder(out / "m", {"a.c": "int b;\n"}, out)
    assert _snapshot(out / "m") == {"a.c": b"int b;\n"} and _hidden(out) == []
    real, calls = os.rename, []

    def rename(*args, **kwargs):
        calls.append(args)
        if len(calls) == 2:
            raise OSError(errno.EIO, os.strerror(errno.EIO))
        return real(*args, **kwargs)

    monkeypatch.setattr(files.os, "rename", rename)
    with pytest.raises(CannotWrite):
        write_folder(out / "m", {"a.c": "int c;\n"}, out)
    monkeypatch.undo()
    assert _snapshot(out / "m") == {"a.c": b"int b;\n"} and _hidden(out) == []


def _compiles(folder: Path, gcc: str, scratch: Path) -> None:
    """``gcc -c`` of every C file of ``folder`` (objects into ``scratch``)."""
    scratch.mkdir(exist_ok=True)
    sources = sorted(str(p) for p in folder.glob("*.c"))
    p = subprocess.run(
        [gcc, "-std=c99", "-Wall", "-c", *sources], cwd=scratch, capture_output=True, text=True
    )
    assert sources and p.returncode == 0, p.stderr


def _writing_starts(out: Path, p: subprocess.Popen) -> float | None:
    """When ``p`` (a derive into ``out``) starts writing its folder (its hidden new folder
    appears), polled every 0.2 ms; None when it ended first."""
    while p.poll() is None:
        if any(e.startswith(f".{NAME}.new-") for e in os.listdir(out)):
            return time.monotonic()
        time.sleep(0.0002)
    return None


@pytest.mark.slow
@pytest.mark.timeout(LONG_TIMEOUT)
def test_derive_killed_at_random_leaves_a_folder_that_compiles(tmp_path) -> None:
    """``python -m modelgen derive`` killed (SIGKILL), :data:`KILLS` times, each run deriving
    the other of two models (their files differ): every other kill at a moment drawn uniformly
    over the measured run time, the others, once the run's hidden new folder appears, at a
    moment drawn uniformly over twice the time a folder write takes (a few milliseconds of a
    run of seconds, which the first kind almost never hits). The folder is always one of the
    two whole runs, and its C compiles."""
    require_gcc()
    gcc = shutil.which("gcc") or "gcc"
    out = tmp_path / "out"
    out.mkdir()
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    models = [_model(tmp_path, "0.25"), _model(tmp_path, "0.3")]
    cmd = [sys.executable, "-m", "modelgen", "derive", "--out", str(out)]
    runs, took = [], []
    for model in models:  # the two whole runs and their run time
        start = time.monotonic()
        subprocess.run([*cmd, model], env=env, check=True, capture_output=True)
        took.append(time.monotonic() - start)
        runs.append(_snapshot(out / NAME))
        _compiles(out / NAME, gcc, tmp_path / "objects")
    assert runs[0] != runs[1]
    writing = 0.0  # how long the folder's writing takes (with the swap), here
    for run in runs * 2:
        start = time.monotonic()
        write_folder(tmp_path / "scratch" / NAME, run, tmp_path / "scratch")
        writing = max(writing, 2 * (time.monotonic() - start))
    rng = random.Random(25)
    finished = []
    for i in range(KILLS):
        current = runs.index(_snapshot(out / NAME))
        p = subprocess.Popen([*cmd, models[1 - current]], env=env, stdout=subprocess.DEVNULL)
        if i % 2:
            assert _writing_starts(out, p) is not None
            time.sleep(rng.uniform(0, writing))
        else:
            time.sleep(rng.uniform(0, max(took)))
        p.send_signal(signal.SIGKILL)
        p.wait()
        now = _snapshot(out / NAME)
        assert now in runs, f"kill {i}: a mix of runs: {sorted(now)}"
        finished.append(runs.index(now) != current)
    assert any(finished)  # some runs finished before their kill
    subprocess.run([*cmd, models[0]], env=env, check=True, capture_output=True)
    assert _snapshot(out / NAME) == runs[0] and _hidden(out) == []  # what the killed ones left


# -- an output that cannot be written ------------------------------------------------------------
COMMANDS = {
    "derive": ["derive", "m.yaml"],
    "simulate": ["simulate", "m.yaml"],
    "firmware": ["firmware", "m.yaml", "--target", "host"],
    "robustness": ["robustness", "m.yaml"],
    "tune": ["tune", "m.yaml"],
    "trajopt": ["trajopt", "m.yaml"],
}


@pytest.mark.parametrize("command", COMMANDS)
def test_an_unwritable_out_names_the_option(command, tmp_path, capsys) -> None:
    """Refused before the model is read: one line naming ``--out``, exit 2, nothing made."""
    (tmp_path / "file").write_text("")
    out = tmp_path / "file" / "sub"
    assert main([*COMMANDS[command], "--out", str(out)]) == 2
    assert capsys.readouterr().err.splitlines() == [
        f"error: --out {out}: cannot write: Not a directory"
    ]
    system = Path("/sys/nope")
    try:
        system.mkdir()
    except OSError as exc:
        why = exc.strerror
    else:
        system.rmdir()
        pytest.skip("/sys/nope can be made here")
    assert main([*COMMANDS[command], "--out", str(system)]) == 2
    assert capsys.readouterr().err.splitlines() == [f"error: --out {system}: cannot write: {why}"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_an_unwritable_import_output_names_the_option(tmp_path, capsys) -> None:
    (tmp_path / "file").write_text("")
    out = tmp_path / "file" / "model.yaml"
    urdf = ROOT / "tests" / "data" / "cartpole.urdf"
    assert main(["import", "urdf", str(urdf), "--control", "none", "-o", str(out)]) == 2
    assert capsys.readouterr().err.splitlines() == [
        f"error: -o {out}: cannot write: Not a directory"
    ]
