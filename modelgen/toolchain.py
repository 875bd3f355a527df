"""Build and run C code on the host and on an emulated Cortex-M4F (QEMU ``mps2-an386``).

The board support lives in ``firmware_sim/board`` (startup code, linker script,
``board.h``).  ARM programs print through newlib's semihosting (rdimon) and exit
with ``exit()``/``return`` from ``main``; QEMU then terminates with that code.

Instruction counts come from QEMU's execution log: with one guest instruction
per translation block (``-singlestep``, or ``-accel tcg,one-insn-per-tb=on`` on
QEMU >= 8.1) and ``-d exec,nochain`` every executed instruction writes one
``Trace`` line holding its PC, so counting lines between two PCs is exact.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import threading
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import cache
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


@dataclass
class StackBound:
    """Worst-case stack of a call tree from `worst_stack`.

    ``bytes`` is the largest sum of frames along ``path``; ``unknown`` lists callees
    without stack information (library code, ``__indirect_call``), not counted;
    ``dynamic`` lists functions whose frame is not static; ``cycle`` is a call
    cycle if one was found (the bound then ignores the back edge and is invalid).
    """

    bytes: int
    path: list[str]
    unknown: set[str] = field(default_factory=set)
    dynamic: set[str] = field(default_factory=set)
    cycle: list[str] = field(default_factory=list)


def missing_tools() -> list[str]:
    """Names of the ARM cross tools or QEMU that are not on ``PATH``."""
    return [exe for exe in _TOOLS.values() if shutil.which(exe) is None]


def arm_tools() -> ArmTools | None:
    """The ARM tools, or None when any is missing (`missing_tools` says which)."""
    paths = {key: shutil.which(exe) for key, exe in _TOOLS.items()}
    if any(p is None for p in paths.values()):
        return None
    return ArmTools(**paths)  # type: ignore[arg-type]


def _tools() -> ArmTools:
    tools = arm_tools()
    if tools is None:
        raise RuntimeError("ARM tools missing: " + ", ".join(missing_tools()))
    return tools


def _run(cmd: Sequence[str | os.PathLike[str]], timeout: float = 300) -> str:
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
    tools = _tools()
    out_dir.mkdir(parents=True, exist_ok=True)
    stems = [Path(s).stem for s in sources]
    if len(set(stems)) != len(stems) or "board_startup" in stems:
        raise ValueError(f"source file stems must be unique: {stems}")
    cflags = [*ARM_CFLAGS, *flags, *_cpp_flags([board_dir, *include_dirs], defines or {})]
    objects = []
    for src, stem in zip(sources, stems, strict=True):
        obj = out_dir / f"{stem}.o"
        _run([tools.gcc, *cflags, "-fstack-usage", "-fcallgraph-info=su", "-c", src, "-o", obj])
        objects.append(obj)
    startup = out_dir / "board_startup.o"
    _run([tools.gcc, *ARM_CFLAGS, "-c", board_dir / "startup.S", "-o", startup])
    elf = out_dir / f"{name}.elf"
    specs = ["--specs=nano.specs", "--specs=rdimon.specs", "-u", "_printf_float"] if nano \
        else ["--specs=rdimon.specs"]
    _run([tools.gcc, *ARM_CFLAGS, *flags, "-nostartfiles", "-T", board_dir / "mps2_an386.ld",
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
    out = _run([_tools().size, *paths])
    sizes = {}
    for line in out.splitlines()[1:]:
        text, data, bss, _dec, _hex, fname = line.split(None, 5)
        sizes[Path(fname).name] = {"text": int(text), "data": int(data), "bss": int(bss)}
    return sizes


def read_su(out_dir: Path) -> dict[str, tuple[int, str]]:
    """Parse every ``*.su`` file in ``out_dir``: function -> (bytes, qualifier).

    The qualifier is GCC's ``static``, ``dynamic`` or ``dynamic,bounded``; a name
    found in several files keeps the largest frame.
    """
    frames: dict[str, tuple[int, str]] = {}
    for su in sorted(Path(out_dir).glob("*.su")):
        for line in su.read_text().splitlines():
            where, nbytes, qual = line.rsplit("\t", 2)
            func = where.rsplit(":", 1)[-1]
            if func not in frames or int(nbytes) > frames[func][0]:
                frames[func] = (int(nbytes), qual)
    return frames


def stack_usage(out_dir: Path, functions: Sequence[str] | None = None) -> dict[str, int]:
    """Own stack frame in bytes per function from the ``.su`` files (see `read_su`).

    Parameters
    ----------
    out_dir : Path
        Build directory of `build_arm` or `build_host` (with ``-fstack-usage``).
    functions : sequence of str, optional
        Restrict to these names; a missing one raises KeyError (it was inlined
        or not compiled).
    """
    frames = {f: b for f, (b, _q) in read_su(out_dir).items()}
    return frames if functions is None else {f: frames[f] for f in functions}


_CI_NODE = re.compile(r'node: \{ title: "([^"]+)" label: "([^"]*)"')
_CI_EDGE = re.compile(r'edge: \{ sourcename: "([^"]+)" targetname: "([^"]+)"')
_CI_BYTES = re.compile(r"\\n(\d+) bytes \(([^)]*)\)")


def worst_stack(out_dir: Path, root: str) -> StackBound:
    """Worst-case stack of ``root`` and its callees from GCC's ``.ci`` call graphs.

    Sums frames along the deepest call path of the graphs written by
    ``-fcallgraph-info=su`` (all ``*.ci`` files in ``out_dir``).  Callees without
    a frame size (library functions, indirect calls) count as 0 and are listed in
    ``unknown``; recursion is reported in ``cycle``.  Static functions appear
    as ``file.c:name`` in the graph; ``root`` may be given either way.
    """
    frames: dict[str, tuple[int, str]] = {}
    calls: dict[str, set[str]] = {}
    for ci in sorted(Path(out_dir).glob("*.ci")):
        text = ci.read_text()
        for title, label in _CI_NODE.findall(text):
            m = _CI_BYTES.search(label)
            if m:
                frames[title] = (int(m.group(1)), m.group(2))
        for src, dst in _CI_EDGE.findall(text):
            calls.setdefault(src, set()).add(dst)
    if root not in frames:
        root = next((t for t in frames if t.endswith(":" + root)), root)
    result = StackBound(0, [])
    memo: dict[str, tuple[int, list[str]]] = {}

    def visit(fn: str, active: list[str]) -> tuple[int, list[str]]:
        if fn in memo:
            return memo[fn]
        if fn not in frames:
            result.unknown.add(fn)
            return 0, [fn]
        own, qual = frames[fn]
        if qual != "static":
            result.dynamic.add(fn)
        best: tuple[int, list[str]] = (0, [])
        for callee in sorted(calls.get(fn, ())):
            if callee in active:
                result.cycle = result.cycle or active[active.index(callee):] + [callee]
                continue
            best = max(best, visit(callee, active + [callee]), key=lambda t: t[0])
        memo[fn] = (own + best[0], [fn, *best[1]])
        return memo[fn]

    result.bytes, result.path = visit(root, [root])
    return result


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
    return _run_program([_tools().qemu, *QEMU_ARGS, "-kernel", str(elf)], timeout)


def build_host(sources: Sequence[Path], include_dirs: Sequence[Path], out_dir: Path, *,
               defines: Mapping[str, str] | None = None, name: str,
               flags: Sequence[str] = ()) -> Path:
    """Compile ``sources`` with the host ``gcc`` (`HOST_CFLAGS`, ``-lm``) into ``out_dir/name``.

    The board directory is on the include path, so ``board.h`` (whose markers
    are empty on the host) is found.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    exe = out_dir / name
    _run(["gcc", *HOST_CFLAGS, *flags, *_cpp_flags([BOARD_DIR, *include_dirs], defines or {}),
          *sources, "-o", exe, "-lm"])
    return exe


def run_host(exe: Path, timeout: float = 60) -> RunResult:
    """Run a host executable; it is killed and TimeoutError raised after ``timeout`` s."""
    return _run_program([str(exe)], timeout)


def symbol_address(elf: Path, symbol: str) -> int:
    """Address of ``symbol`` in ``elf`` (Thumb bit cleared), from ``arm-none-eabi-nm``."""
    for line in _run([_tools().nm, elf]).splitlines():
        parts = line.split()
        if len(parts) == 3 and parts[2] == symbol:
            return int(parts[0], 16) & ~1
    raise KeyError(f"{symbol} not in {elf}")


@cache
def _call_length(objdump: str, elf: str, addr: int) -> int:
    """Byte length of the call instruction at ``addr``; ValueError if it is no bl/blx."""
    out = _run([objdump, "-d", f"--start-address={addr}", f"--stop-address={addr + 4}", elf])
    m = re.search(rf"^\s*{addr:x}:\s+((?:[0-9a-f]{{4}} )+)\s*(\S+)", out, re.M)
    if not m or m.group(2) not in ("bl", "blx"):
        raise ValueError(f"instruction at {addr:#x} is not a bl/blx call (tail call?)")
    return 2 * len(m.group(1).split())


@cache
def _one_insn_flag(qemu: str) -> tuple[str, ...]:
    helptext = _run([qemu, "-help"])
    return ("-singlestep",) if "-singlestep" in helptext else (
        "-accel", "tcg,one-insn-per-tb=on")


@contextmanager
def _trace(elf: Path, timeout: float) -> Iterator[Iterator[int]]:
    """Yield the PCs of all executed instructions while the program runs."""
    tools = _tools()
    cmd = [tools.qemu, *QEMU_ARGS, *_one_insn_flag(tools.qemu), "-d", "exec,nochain",
           "-kernel", str(elf)]
    proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, bufsize=1 << 20)
    fired = threading.Event()

    def kill() -> None:
        fired.set()
        proc.kill()

    timer = threading.Timer(timeout, kill)
    timer.start()
    assert proc.stderr is not None

    def pcs() -> Iterator[int]:
        for line in proc.stderr:  # "Trace 0: 0xHOST [cs_base/PC/flags/cflags] func"
            if line.startswith("Trace"):
                yield int(line.split("[", 1)[1].split("/", 2)[1], 16)

    try:
        yield pcs()
    finally:
        timer.cancel()
        proc.kill()
        proc.wait()
    if fired.is_set():
        raise TimeoutError(f"QEMU trace of {elf} did not finish within {timeout} s")


def count_instructions(elf: Path, start_symbol: str = "board_mark_begin",
                       end_symbol: str = "board_mark_end", *, regions: int = 1,
                       timeout: float = 120) -> list[int]:
    """Instructions executed between a call of ``start_symbol`` and the next ``end_symbol``.

    Counts the guest instructions executed after ``start_symbol`` returns and
    before the call instruction of ``end_symbol``; so ``board_mark_begin();
    board_mark_end();`` counts 0 and ``begin(); f(x); end();`` counts the
    argument set-up, the call and all of ``f`` with its callees.  Interrupt
    handlers that run inside the region are counted too.  Method: see the
    module docstring; QEMU is stopped once ``regions`` regions were seen.

    Returns
    -------
    list of int
        One count per region, in execution order (fewer if the program ended).
    """
    objdump = _tools().objdump
    start, end = symbol_address(elf, start_symbol), symbol_address(elf, end_symbol)
    counts: list[int] = []
    with _trace(elf, timeout) as pcs:
        prev, ret, n = -1, -1, -1
        for pc in pcs:
            if pc == start and n < 0:
                ret = prev + _call_length(objdump, str(elf), prev)
            elif pc == ret and n < 0:
                n = 0
            elif pc == end and n >= 0:
                counts.append(n - 1)  # the bl to end_symbol is not counted
                n, ret = -1, -1
                if len(counts) == regions:
                    break
            if n >= 0:
                n += 1
            prev = pc
    if not counts:
        raise RuntimeError(f"no {start_symbol}..{end_symbol} region executed in {elf}")
    return counts


def count_calls(elf: Path, function: str, *, calls: int = 1, timeout: float = 120) -> list[int]:
    """Instructions executed per call of ``function``, its callees included.

    Counts from the function's first instruction up to and including the
    instruction that returns to the caller (the address after the caller's
    ``bl``/``blx``).  Assumes no recursion into ``function``; raises ValueError
    if it is entered other than by a call (e.g. a tail call).
    """
    objdump = _tools().objdump
    entry = symbol_address(elf, function)
    counts: list[int] = []
    with _trace(elf, timeout) as pcs:
        prev, ret, n = -1, -1, 0
        for pc in pcs:
            if ret < 0 and pc == entry:
                ret = prev + _call_length(objdump, str(elf), prev)
            elif pc == ret:
                counts.append(n)
                ret, n = -1, 0
                if len(counts) == calls:
                    break
            if ret >= 0:
                n += 1
            prev = pc
    if not counts:
        raise RuntimeError(f"{function} was not called (to completion) in {elf}")
    return counts
