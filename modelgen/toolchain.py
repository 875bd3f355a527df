"""Build and run C code on the host and on an emulated Cortex-M4F (QEMU ``mps2-an386``).

The board support lives in ``firmware_sim/board`` (startup code, linker script,
``board.h``).  ARM programs print through newlib's semihosting (rdimon) and exit
with ``exit()``/``return`` from ``main``; QEMU then terminates with that code.

Stack bounds are in :mod:`modelgen.stackusage`, instruction counts in :mod:`modelgen.icount`.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

BOARD_DIR = Path(__file__).resolve().parents[1] / "firmware_sim" / "board"
ARM_CFLAGS = (
    "-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard",
    "-O2", "-ffunction-sections", "-fdata-sections", "-std=c99", "-Wall",
)
ARM_LIBS = ("-Wl,--gc-sections", "-lc", "-lrdimon", "-lm")
HOST_CFLAGS = ("-std=c99", "-O2", "-Wall")
QEMU_ARGS = (
    "-M", "mps2-an386", "-cpu", "cortex-m4", "-nographic", "-monitor", "none",
    "-serial", "none", "-semihosting-config", "enable=on,target=native",
)
_TOOLS = {"gcc": "arm-none-eabi-gcc", "size": "arm-none-eabi-size",
          "nm": "arm-none-eabi-nm", "objdump": "arm-none-eabi-objdump",
          "qemu": "qemu-system-arm"}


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
    """Names of the ARM cross tools or QEMU that are not on ``PATH``."""
    return [exe for exe in _TOOLS.values() if shutil.which(exe) is None]


def arm_tools() -> ArmTools | None:
    """The ARM tools, or None when any is missing (`missing_tools` says which)."""
    paths = {key: shutil.which(exe) for key, exe in _TOOLS.items()}
    if any(p is None for p in paths.values()):
        return None
    return ArmTools(**paths)  # type: ignore[arg-type]


def require_arm_tools() -> ArmTools:
    """The ARM tools; RuntimeError naming the missing ones."""
    tools = arm_tools()
    if tools is None:
        raise RuntimeError("ARM tools missing: " + ", ".join(missing_tools()))
    return tools


def run_tool(cmd: Sequence[str | os.PathLike[str]], timeout: float = 300) -> str:
    """Run a build tool; its stdout, or RuntimeError with the command and its output."""
    proc = subprocess.run([str(c) for c in cmd], capture_output=True, text=True,
                          timeout=timeout, stdin=subprocess.DEVNULL)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(map(str, cmd))} failed:\n{proc.stdout}{proc.stderr}")
    return proc.stdout


def _cpp_flags(include_dirs: Sequence[Path], defines: Mapping[str, str]) -> list[str]:
    return [f"-I{d}" for d in include_dirs] + [f"-D{k}={v}" for k, v in defines.items()]


def build_arm(sources: Sequence[Path], include_dirs: Sequence[Path], out_dir: Path, *,
              defines: Mapping[str, str] | None = None, name: str,
              flags: Sequence[str] = (), nano: bool = False,
              board_dir: Path = BOARD_DIR) -> ArmImage:
    """Compile ``sources`` for the Cortex-M4F and link them with the board support.

    Each source becomes ``out_dir/<stem>.o`` together with ``<stem>.su`` and
    ``<stem>.ci`` (``-fstack-usage -fcallgraph-info=su``); the program is
    ``out_dir/<name>.elf`` with a map file ``<name>.map``.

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
    stems = [Path(s).stem for s in sources]
    if len(set(stems)) != len(stems) or "board_startup" in stems:
        raise ValueError(f"source file stems must be unique: {stems}")
    cflags = [*ARM_CFLAGS, *flags, *_cpp_flags([board_dir, *include_dirs], defines or {})]
    objects = []
    for src, stem in zip(sources, stems, strict=True):
        obj = out_dir / f"{stem}.o"
        run_tool([tools.gcc, *cflags, "-fstack-usage", "-fcallgraph-info=su", "-c", src,
                  "-o", obj])
        objects.append(obj)
    startup = out_dir / "board_startup.o"
    run_tool([tools.gcc, *ARM_CFLAGS, "-c", board_dir / "startup.S", "-o", startup])
    elf = out_dir / f"{name}.elf"
    specs = ["--specs=nano.specs", "--specs=rdimon.specs", "-u", "_printf_float"] if nano \
        else ["--specs=rdimon.specs"]
    run_tool([tools.gcc, *ARM_CFLAGS, *flags, "-nostartfiles", "-T",
              board_dir / "mps2_an386.ld",
          *specs, *objects, startup, f"-Wl,-Map={out_dir / (name + '.map')}", *ARM_LIBS,
          "-o", elf])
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
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout,
                              stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired as exc:
        raise TimeoutError(f"{cmd[-1]} did not finish within {timeout} s (killed)") from exc
    return RunResult(proc.stdout, proc.returncode, proc.stderr)


def run_qemu(elf: Path, *, timeout: float = 60) -> RunResult:
    """Run an ARM ELF on QEMU ``mps2-an386``; its semihosting output is ``stdout``.

    Command: ``qemu-system-arm`` + `QEMU_ARGS` + ``-kernel ELF``; the return code
    is the program's exit code.  QEMU is killed and TimeoutError raised after
    ``timeout`` seconds.
    """
    return _run_program([require_arm_tools().qemu, *QEMU_ARGS, "-kernel", str(elf)], timeout)


def build_host(sources: Sequence[Path], include_dirs: Sequence[Path], out_dir: Path, *,
               defines: Mapping[str, str] | None = None, name: str,
               flags: Sequence[str] = ()) -> Path:
    """Compile ``sources`` with the host ``gcc`` (`HOST_CFLAGS`, ``-lm``) into ``out_dir/name``.

    The board directory is on the include path, so ``board.h`` (whose markers
    are empty on the host) is found.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    exe = out_dir / name
    run_tool(["gcc", *HOST_CFLAGS, *flags,
              *_cpp_flags([BOARD_DIR, *include_dirs], defines or {}),
          *sources, "-o", exe, "-lm"])
    return exe


def run_host(exe: Path, timeout: float = 60) -> RunResult:
    """Run a host executable; it is killed and TimeoutError raised after ``timeout`` s."""
    return _run_program([str(exe)], timeout)
