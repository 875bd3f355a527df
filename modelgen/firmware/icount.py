"""Exact instruction counts of ARM code under QEMU.

QEMU's execution log, with one guest instruction per translation block (``-singlestep``, or
``-accel tcg,one-insn-per-tb=on`` on QEMU >= 8.1) and ``-d exec,nochain``, writes one ``Trace``
line per executed instruction holding its PC, so counting lines between two PCs is exact.
"""

from __future__ import annotations

import re
import subprocess
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from functools import cache
from pathlib import Path

from .toolchain import QEMU_ARGS, require_arm_tools, run_tool


def symbol_address(elf: Path, symbol: str) -> int:
    """Address of ``symbol`` in ``elf`` (Thumb bit cleared), from ``arm-none-eabi-nm``."""
    for line in run_tool([require_arm_tools().nm, elf]).splitlines():
        parts = line.split()
        if len(parts) == 3 and parts[2] == symbol:
            return int(parts[0], 16) & ~1
    raise KeyError(f"{symbol} not in {elf}")


@cache
def _call_length(objdump: str, elf: str, addr: int) -> int:
    """Byte length of the call instruction at ``addr``; ValueError if it is no bl/blx."""
    out = run_tool([objdump, "-d", f"--start-address={addr}", f"--stop-address={addr + 4}", elf])
    m = re.search(rf"^\s*{addr:x}:\s+((?:[0-9a-f]{{4}} )+)\s*(\S+)", out, re.M)
    if not m or m.group(2) not in ("bl", "blx"):
        raise ValueError(f"instruction at {addr:#x} is not a bl/blx call (tail call?)")
    return 2 * len(m.group(1).split())


@cache
def _one_insn_flag(qemu: str) -> tuple[str, ...]:
    helptext = run_tool([qemu, "-help"])
    return ("-singlestep",) if "-singlestep" in helptext else ("-accel", "tcg,one-insn-per-tb=on")


@contextmanager
def _trace(elf: Path, timeout: float) -> Iterator[Iterator[int]]:
    """Yield the PCs of all executed instructions while the program runs."""
    tools = require_arm_tools()
    cmd = [
        tools.qemu,
        *QEMU_ARGS,
        *_one_insn_flag(tools.qemu),
        "-d",
        "exec,nochain",
        "-kernel",
        str(elf),
    ]
    proc = subprocess.Popen(
        cmd,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        bufsize=1 << 20,
    )
    fired = threading.Event()

    def kill() -> None:
        fired.set()
        proc.kill()

    timer = threading.Timer(timeout, kill)
    timer.start()
    trace = proc.stderr
    assert trace is not None  # stderr=subprocess.PIPE

    def pcs() -> Iterator[int]:
        for line in trace:  # "Trace 0: 0xHOST [cs_base/PC/flags/cflags] func"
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


def count_instructions(
    elf: Path,
    start_symbol: str = "board_mark_begin",
    end_symbol: str = "board_mark_end",
    *,
    regions: int = 1,
    timeout: float = 120,
) -> list[int]:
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
    objdump = require_arm_tools().objdump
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
    objdump = require_arm_tools().objdump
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
