"""Build and run C code on the host and on an emulated Cortex-M4F (QEMU ``mps2-an386``).

The board support lives in ``firmware_sim/board`` (startup code, linker script,
``board.h``).  ARM programs print through newlib's semihosting (rdimon) and exit
with ``exit()``/``return`` from ``main``; QEMU then terminates with that code.

A tool that is missing, fails or does not finish raises `ToolError` (`ToolTimeout`): a
:class:`~modelgen.errors.UsageError` that the command line prints as one ``error:`` line (exit
status 2), and still a RuntimeError (a TimeoutError) for callers of this module.

Stack bounds are in :mod:`modelgen.firmware.stackusage`, instruction counts in
:mod:`modelgen.firmware.icount`.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from ..errors import UsageError
from ..files import write_file
from ..resources import firmware_dir

BOARD_DIR = firmware_dir("board")
ARM_CFLAGS = (
    "-mcpu=cortex-m4",
    "-mthumb",
    "-mfpu=fpv4-sp-d16",
    "-mfloat-abi=hard",
    "-O2",
    "-ffunction-sections",
    "-fdata-sections",
    "-std=c99",
    "-Wall",
)
ARM_LIBS = ("-Wl,--gc-sections", "-lc", "-lrdimon", "-lm")
HOST_CFLAGS = ("-std=c99", "-O2", "-Wall")
QEMU_ARGS = (
    "-M",
    "mps2-an386",
    "-cpu",
    "cortex-m4",
    "-nographic",
    "-monitor",
    "none",
    "-serial",
    "none",
    "-semihosting-config",
    "enable=on,target=native",
)
_TOOLS = {
    "gcc": "arm-none-eabi-gcc",
    "size": "arm-none-eabi-size",
    "nm": "arm-none-eabi-nm",
    "objdump": "arm-none-eabi-objdump",
    "qemu": "qemu-system-arm",
}
#: the Debian packages that provide `_TOOLS` and the newlib the ARM programs link
ARM_PACKAGES = ("gcc-arm-none-eabi", "libnewlib-arm-none-eabi", "qemu-system-arm")
#: what `missing_tools` names when arm-none-eabi-gcc is there but its newlib (semihosting) is not
NEWLIB = "newlib for arm-none-eabi (librdimon.a)"


class ToolError(UsageError, RuntimeError):
    """A build tool or a built program that is missing or failed; one line (see the module)."""


class ToolTimeout(ToolError, TimeoutError):
    """A build tool or a built program that did not finish in time (it was killed)."""


@dataclass(frozen=True)
class ArmTools:
    """Absolute paths of the cross tools and the emulator."""

    gcc: str
    size: str
    nm: str
    objdump: str
    qemu: str


@dataclass(frozen=True)
class ArmImage:
    """A linked ARM program: ``elf``, its ``objects`` and ``sizes`` (see `section_sizes`)."""

    elf: Path
    objects: list[Path]
    sizes: dict[str, dict[str, int]]


@dataclass(frozen=True)
class RunResult:
    """Output of a finished program: ``stdout`` text, ``returncode`` and ``stderr``."""

    stdout: str
    returncode: int
    stderr: str = ""


QemuResult = RunResult


def missing_tools() -> list[str]:
    """Names of the ARM cross tools or QEMU that are not on ``PATH``, and `NEWLIB` when
    arm-none-eabi-gcc is there but finds no semihosting newlib for the Cortex-M4F."""
    missing = [exe for exe in _TOOLS.values() if shutil.which(exe) is None]
    if _TOOLS["gcc"] not in missing and not _has_newlib(shutil.which(_TOOLS["gcc"])):
        missing.append(NEWLIB)
    return missing


def _has_newlib(gcc: str | None) -> bool:
    try:
        proc = subprocess.run(
            [str(gcc), *ARM_CFLAGS[:4], "-print-file-name=librdimon.a"],
            capture_output=True,
            text=True,
            timeout=30,
            stdin=subprocess.DEVNULL,
        )
    except (OSError, subprocess.SubprocessError):
        return False
    return Path(proc.stdout.strip()).is_absolute()  # else gcc echoes the bare name


def missing_tools_message(missing: Sequence[str] | None = None) -> str:
    """What the Cortex-M4F target needs and how to install it, in one line.

    The command line's error for ``--target cortex-m4f`` and the skip reason of the tests that
    need the tools.

    Parameters
    ----------
    missing : sequence of str, optional
        What is missing (default: `missing_tools`).
    """
    missing = missing_tools() if missing is None else missing
    found = f" (missing: {', '.join(missing)})" if missing else ""
    return (
        f"needs arm-none-eabi-gcc and qemu-system-arm{found}; install them with: "
        f"apt-get install {' '.join(ARM_PACKAGES)}"
    )


def arm_tools() -> ArmTools | None:
    """The ARM tools, or None when any is missing (`missing_tools` says which)."""
    paths = {key: shutil.which(exe) for key, exe in _TOOLS.items()}
    if any(p is None for p in paths.values()):
        return None
    return ArmTools(**paths)  # type: ignore[arg-type]


def target_problem(target: str) -> str | None:
    """Why ``target`` (``"host"`` or ``"cortex-m4f"``) cannot be built for and run on this
    machine, in one line with the install command, or None when it can."""
    if target == "host":
        return None if shutil.which("gcc") else "needs gcc; install it with: apt-get install gcc"
    if target == "cortex-m4f":
        return missing_tools_message(missing) if (missing := missing_tools()) else None
    raise ValueError(f"unknown target {target!r}; expected host or cortex-m4f")


def require_arm_tools() -> ArmTools:
    """The ARM tools; `ToolError` with `missing_tools_message` when any is missing."""
    tools = arm_tools()
    if tools is None:
        raise ToolError(missing_tools_message())
    return tools


def run_tool(
    cmd: Sequence[str | os.PathLike[str]], timeout: float = 300, log: Path | None = None
) -> str:
    """Run a build tool; its stdout.

    Raises
    ------
    ToolError
        When it exits non-zero: one line naming the tool and its first error message (with the
        file and line it names); the command and its whole output are written to ``log`` when
        given (the message names it).
    ToolTimeout
        When it does not finish within ``timeout`` s.
    """
    args = [str(c) for c in cmd]
    try:
        proc = subprocess.run(
            args, capture_output=True, text=True, timeout=timeout, stdin=subprocess.DEVNULL
        )
    except subprocess.TimeoutExpired as exc:
        raise ToolTimeout(
            f"{Path(args[0]).name} did not finish within {timeout} s (killed)"
        ) from exc
    if proc.returncode != 0:
        output = proc.stdout + proc.stderr
        where = ""
        if log is not None:
            write_file(log, f"$ {' '.join(args)}\n{output}")
            where = f" (the command and its whole output: {log})"
        raise ToolError(
            f"{Path(args[0]).name} failed (exit status {proc.returncode}): "
            f"{first_diagnostic(output)}{where}"
        )
    return proc.stdout


def first_diagnostic(output: str) -> str:
    """The first line of a tool's ``output`` that reports an error (else its first line)."""
    lines = [ln.strip() for ln in output.splitlines() if ln.strip()]
    for ln in lines:
        if _DIAGNOSTIC.search(ln) and not ln.startswith("collect2:"):
            return ln
    return lines[0] if lines else "no output"


#: gcc's and ld's error lines, the board's fault report (not a path that holds "error")
_DIAGNOSTIC = re.compile(r"(?:^|\s)error:|undefined reference|cannot find|\bfault\b", re.IGNORECASE)


def _cpp_flags(include_dirs: Sequence[Path], defines: Mapping[str, str]) -> list[str]:
    return [f"-I{d}" for d in include_dirs] + [f"-D{k}={v}" for k, v in defines.items()]


def build_arm(
    sources: Sequence[Path],
    include_dirs: Sequence[Path],
    out_dir: Path,
    *,
    defines: Mapping[str, str] | None = None,
    name: str,
    flags: Sequence[str] = (),
    nano: bool = False,
    board_dir: Path = BOARD_DIR,
) -> ArmImage:
    """Compile ``sources`` for the Cortex-M4F and link them with the board support.

    Each source becomes ``out_dir/<stem>.o`` together with ``<stem>.su`` and
    ``<stem>.ci`` (``-fstack-usage -fcallgraph-info=su``); the program is
    ``out_dir/<name>.elf`` with a map file ``<name>.map``. A failing compile or link raises
    `ToolError` and writes its command and output to ``out_dir/<name>.log``.

    Parameters
    ----------
    sources, include_dirs : sequence of Path
        C files (stems must be unique) and extra include directories; the
        board directory (``board.h``) is always on the include path.
    out_dir : Path
        Build directory (created).
    defines : mapping, optional
        ``-DKEY=VALUE`` macros.
    name : str
        Base name of the ELF file.
    flags : sequence of str
        Extra compiler flags, appended after `ARM_CFLAGS`.
    nano : bool
        Link newlib-nano (smaller; float printf kept with ``-u _printf_float``).
    board_dir : Path
        Directory with ``startup.S`` and ``mps2_an386.ld``.

    Returns
    -------
    ArmImage
    """
    tools = require_arm_tools()
    out_dir.mkdir(parents=True, exist_ok=True)
    log = out_dir / f"{name}.log"
    stems = [Path(s).stem for s in sources]
    if len(set(stems)) != len(stems) or "board_startup" in stems:
        raise ValueError(f"source file stems must be unique: {stems}")
    cflags = [*ARM_CFLAGS, *flags, *_cpp_flags([board_dir, *include_dirs], defines or {})]
    objects = []
    for src, stem in zip(sources, stems, strict=True):
        obj = out_dir / f"{stem}.o"
        run_tool(
            [tools.gcc, *cflags, "-fstack-usage", "-fcallgraph-info=su", "-c", src, "-o", obj],
            log=log,
        )
        objects.append(obj)
    startup = out_dir / "board_startup.o"
    run_tool([tools.gcc, *ARM_CFLAGS, "-c", board_dir / "startup.S", "-o", startup], log=log)
    elf = out_dir / f"{name}.elf"
    specs = (
        ["--specs=nano.specs", "--specs=rdimon.specs", "-u", "_printf_float"]
        if nano
        else ["--specs=rdimon.specs"]
    )
    run_tool(
        [
            tools.gcc,
            *ARM_CFLAGS,
            *flags,
            "-nostartfiles",
            "-T",
            board_dir / "mps2_an386.ld",
            *specs,
            *objects,
            startup,
            f"-Wl,-Map={out_dir / (name + '.map')}",
            *ARM_LIBS,
            "-o",
            elf,
        ],
        log=log,
    )
    return ArmImage(elf=elf, objects=objects, sizes=section_sizes([*objects, elf]))


def section_sizes(paths: Sequence[Path]) -> dict[str, dict[str, int]]:
    """``text``, ``data`` and ``bss`` bytes of objects or ELF files (``arm-none-eabi-size``).

    Returns
    -------
    dict
        File name (``Path.name``) -> ``{"text": .., "data": .., "bss": ..}``.
    """
    out = run_tool([require_arm_tools().size, *paths])
    sizes = {}
    for line in out.splitlines()[1:]:
        text, data, bss, _dec, _hex, fname = line.split(None, 5)
        sizes[Path(fname).name] = {"text": int(text), "data": int(data), "bss": int(bss)}
    return sizes


def _run_program(cmd: list[str], timeout: float) -> RunResult:
    try:
        proc = subprocess.run(
            cmd, capture_output=True, text=True, timeout=timeout, stdin=subprocess.DEVNULL
        )
    except subprocess.TimeoutExpired as exc:
        what = cmd[0] if len(cmd) == 1 else f"{Path(cmd[0]).name} running {cmd[-1]}"
        raise ToolTimeout(f"{what} did not finish within {timeout} s (killed)") from exc
    return RunResult(proc.stdout, proc.returncode, proc.stderr)


def run_qemu(elf: Path, *, timeout: float = 60) -> RunResult:
    """Run an ARM ELF on QEMU ``mps2-an386``; its semihosting output is ``stdout``.

    Command: ``qemu-system-arm`` + `QEMU_ARGS` + ``-kernel ELF``; the return code
    is the program's exit code.  QEMU is killed and `ToolTimeout` (a TimeoutError) raised
    after ``timeout`` seconds.
    """
    return _run_program([require_arm_tools().qemu, *QEMU_ARGS, "-kernel", str(elf)], timeout)


def build_host(
    sources: Sequence[Path],
    include_dirs: Sequence[Path],
    out_dir: Path,
    *,
    defines: Mapping[str, str] | None = None,
    name: str,
    flags: Sequence[str] = (),
) -> Path:
    """Compile ``sources`` with the host ``gcc`` (`HOST_CFLAGS`, ``-lm``) into ``out_dir/name``.

    The board directory is on the include path, so ``board.h`` (whose markers
    are empty on the host) is found. No gcc, or a failing compile, raises `ToolError` (the
    latter writes the command and its output to ``out_dir/<name>.log``).
    """
    if (why := target_problem("host")) is not None:
        raise ToolError(why)
    out_dir.mkdir(parents=True, exist_ok=True)
    exe = out_dir / name
    run_tool(
        [
            "gcc",
            *HOST_CFLAGS,
            *flags,
            *_cpp_flags([BOARD_DIR, *include_dirs], defines or {}),
            *sources,
            "-o",
            exe,
            "-lm",
        ],
        log=out_dir / f"{name}.log",
    )
    return exe


def run_host(exe: Path, timeout: float = 60) -> RunResult:
    """Run a host executable; it is killed and `ToolTimeout` (a TimeoutError) raised after
    ``timeout`` s."""
    return _run_program([str(exe)], timeout)
