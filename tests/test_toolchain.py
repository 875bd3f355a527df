"""Host and Cortex-M4F (QEMU mps2-an386) builds of the firmware_sim demo agree.

Tests needing arm-none-eabi-gcc / qemu-system-arm skip without them (with the reason
``modelgen firmware --target cortex-m4f`` gives), except in CI (``CI`` set), where a missing tool
is a failure (``helpers_c.require_arm``).
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
from helpers_c import need, need_module, require_arm, require_gcc

from modelgen.errors import UsageError
from modelgen.firmware import icount, stackusage
from modelgen.firmware import toolchain as tc

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "firmware_sim" / "demo" / "demo.c"
DEMO_FUNCS = ["pendulum_deriv", "pendulum_rk4_step", "main"]

CALIB_C = r"""
#include "board.h"
volatile int v;
__attribute__((noinline)) int add3(int a) { return a + 3; }
int main(void)
{
    board_mark_begin();
    board_mark_end();
    v = add3(v);
    board_mark_begin();
    v = add3(v);
    board_mark_end();
    return v == 6 ? 0 : 1;
}
"""
RECURSIVE_C = r"""
#include <stdio.h>
int fib(int n) { return n < 2 ? n : fib(n - 1) + fib(n - 2); }
int main(void) { printf("%d\n", fib(10)); return 0; }
"""
FOREVER_C = "int main(void) { for (volatile int i = 0;; ++i) {} }\n"
TRAP_C = "int main(void) { __builtin_trap(); }\n"


@pytest.fixture(scope="module")
def demo_arm(tmp_path_factory: pytest.TempPathFactory) -> tuple[tc.ArmImage, Path]:
    require_arm()
    out = tmp_path_factory.mktemp("arm")
    return tc.build_arm([DEMO], [], out, name="demo"), out


@pytest.fixture(scope="module")
def demo_host(tmp_path_factory: pytest.TempPathFactory) -> Path:
    require_gcc()
    return tc.build_host([DEMO], [], tmp_path_factory.mktemp("host"), name="demo")


def _table(stdout: str) -> list[list[float]]:
    return [[float(v) for v in line.split()] for line in stdout.splitlines()]


def _c_file(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / f"{name}.c"
    path.write_text(text)
    return path


def test_demo_host_and_arm_agree(demo_arm: tuple[tc.ArmImage, Path], demo_host: Path) -> None:
    host, arm = tc.run_host(demo_host), tc.run_qemu(demo_arm[0].elf)
    assert host.returncode == 0 and arm.returncode == 0, arm.stderr
    h, a = _table(host.stdout), _table(arm.stdout)
    assert len(h) == len(a) == 1000
    assert [r[0] for r in h] == [r[0] for r in a]
    # Relative to each column's magnitude: a value crossing zero has no usable
    # relative error of its own (libm sinf/cosf and rounding differ by ulps).
    scale = [max(abs(r[i]) for r in h) for i in range(1, 4)]
    for hr, ar in zip(h, a, strict=True):
        for i in range(1, 4):
            tol = 1e-5 * max(abs(hr[i]), abs(ar[i]), scale[i - 1])
            assert abs(hr[i] - ar[i]) <= tol, (hr, ar)


def test_demo_runs_on_host(demo_host: Path) -> None:
    res = tc.run_host(demo_host)
    rows = _table(res.stdout)
    assert res.returncode == 0 and len(rows) == 1000
    assert rows[-1][3] < 0.01 * rows[0][3]  # damping drains the energy


def test_exit_code_comes_back(tmp_path: Path) -> None:
    require_arm()
    img = tc.build_arm(
        [DEMO], [], tmp_path, name="demo3", defines={"DEMO_EXIT_CODE": "3", "DEMO_STEPS": "2"}
    )
    res = tc.run_qemu(img.elf)
    assert res.returncode == 3
    assert len(res.stdout.splitlines()) == 2


def test_sizes_parsed(demo_arm: tuple[tc.ArmImage, Path]) -> None:
    img, _out = demo_arm
    assert img.sizes["demo.o"]["text"] > 0
    assert img.sizes["demo.elf"]["text"] > img.sizes["demo.o"]["text"]
    assert tc.section_sizes([img.objects[0]]) == {"demo.o": img.sizes["demo.o"]}


def test_stack_usage_parsed(demo_arm: tuple[tc.ArmImage, Path]) -> None:
    _img, out = demo_arm
    frames = stackusage.stack_usage(out, DEMO_FUNCS)
    assert all(frames[f] > 0 for f in DEMO_FUNCS), frames
    assert {q for _b, q in stackusage.read_su(out).values()} == {"static"}
    bound = stackusage.worst_stack(out, "main")
    assert bound.path == ["main", "pendulum_rk4_step", "pendulum_deriv"]
    assert bound.bytes == sum(frames.values())
    assert "sinf" in bound.unknown and not bound.cycle and not bound.dynamic


def test_recursion_reported(tmp_path: Path) -> None:
    require_arm()
    img = tc.build_arm([_c_file(tmp_path, "rec", RECURSIVE_C)], [], tmp_path, name="rec")
    assert tc.run_qemu(img.elf).stdout.strip() == "55"
    assert stackusage.worst_stack(tmp_path, "fib").cycle == ["fib", "fib"]


def test_demo_object_has_no_heap_calls(demo_arm: tuple[tc.ArmImage, Path]) -> None:
    img, _out = demo_arm
    tools = tc.arm_tools()
    assert tools is not None
    undefined = subprocess.run(
        [tools.nm, "-u", str(img.objects[0])], capture_output=True, text=True, check=True
    ).stdout.split()
    assert "sinf" in undefined
    assert not {"malloc", "free", "calloc", "realloc"} & set(undefined)


def test_instruction_counting_calibrated(tmp_path: Path) -> None:
    require_arm()
    img = tc.build_arm([_c_file(tmp_path, "calib", CALIB_C)], [], tmp_path, name="calib")
    assert tc.run_qemu(img.elf).returncode == 0
    empty, call = icount.count_instructions(img.elf, regions=2)
    assert empty == 0
    assert icount.count_calls(img.elf, "add3", calls=2) == [2, 2]  # adds r0, #3; bx lr
    assert 2 < call < 12  # load v, bl, add3's 2, store v


def test_demo_rk4_step_instructions(demo_arm: tuple[tc.ArmImage, Path]) -> None:
    img, _out = demo_arm
    (region,) = icount.count_instructions(img.elf)
    per_call = icount.count_calls(img.elf, "pendulum_rk4_step", calls=3)
    deriv = icount.count_calls(img.elf, "pendulum_deriv", calls=4)
    assert len(set(per_call)) == 1 and 0 < per_call[0] < region < per_call[0] + 16
    assert per_call[0] > sum(deriv)


def test_qemu_timeout_kills(tmp_path: Path) -> None:
    """A TimeoutError still, and a one-line UsageError for the command line."""
    require_arm()
    img = tc.build_arm([_c_file(tmp_path, "forever", FOREVER_C)], [], tmp_path, name="forever")
    with pytest.raises(TimeoutError) as exc:
        tc.run_qemu(img.elf, timeout=2)
    assert isinstance(exc.value, UsageError) and isinstance(exc.value, tc.ToolTimeout)
    assert exc.value.format() == (
        f"error: qemu-system-arm running {img.elf} did not finish within 2 s (killed)"
    )


def test_host_timeout_kills(tmp_path: Path) -> None:
    require_gcc()
    exe = tc.build_host([_c_file(tmp_path, "forever", FOREVER_C)], [], tmp_path, name="forever")
    with pytest.raises(tc.ToolTimeout) as exc:
        tc.run_host(exe, timeout=0.5)
    assert exc.value.format() == f"error: {exe} did not finish within 0.5 s (killed)"


def test_compile_error_is_one_line_with_the_log(tmp_path: Path) -> None:
    """A failing compile: one line naming the tool and the first error (file and line), the
    whole output in ``<name>.log``; still a RuntimeError for callers of the module."""
    require_gcc()
    src = _c_file(tmp_path, "broken", "int main(void) { return nope; }\n")
    with pytest.raises(RuntimeError) as exc:
        tc.build_host([src], [], tmp_path / "out", name="broken")
    assert isinstance(exc.value, tc.ToolError)
    line = exc.value.format()
    assert "\n" not in line
    assert line.startswith(f"error: gcc failed (exit status 1): {src}:1:")
    assert "nope" in line
    log = tmp_path / "out" / "broken.log"
    assert line.endswith(f"(the command and its whole output: {log})")
    assert log.read_text().startswith("$ gcc ") and "nope" in log.read_text()


def test_first_diagnostic() -> None:
    out = (
        "x.o: in function `main':\nx.c:(.text+0x4): undefined reference to `f'\n"
        "collect2: error: ld returned 1 exit status\n"
    )
    assert tc.first_diagnostic(out) == "x.c:(.text+0x4): undefined reference to `f'"
    assert tc.first_diagnostic("\n  just this\n") == "just this"
    assert tc.first_diagnostic("") == "no output"


def _fake_tools(folder: Path, newlib: bool) -> None:
    """Stand-ins for the ARM tools; the gcc answers ``-print-file-name`` as gcc does."""
    folder.mkdir()
    for exe in (
        "arm-none-eabi-gcc",
        "arm-none-eabi-size",
        "arm-none-eabi-nm",
        "arm-none-eabi-objdump",
        "qemu-system-arm",
    ):
        answer = "/opt/arm/lib/librdimon.a" if newlib else "librdimon.a"
        (folder / exe).write_text(f"#!/bin/sh\necho {answer}\n")
        (folder / exe).chmod(0o755)


def test_missing_tools_and_their_message(tmp_path: Path, monkeypatch) -> None:
    """What is missing, and one line naming it and the Debian packages to install."""
    install = (
        "install them with: apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi "
        "qemu-system-arm"
    )
    monkeypatch.setenv("PATH", str(tmp_path / "nothing"))
    assert tc.missing_tools() == [
        "arm-none-eabi-gcc",
        "arm-none-eabi-size",
        "arm-none-eabi-nm",
        "arm-none-eabi-objdump",
        "qemu-system-arm",
    ]
    msg = tc.missing_tools_message()
    assert msg.startswith(
        "needs arm-none-eabi-gcc and qemu-system-arm (missing: arm-none-eabi-gcc, "
    ) and msg.endswith("; " + install)
    assert tc.target_problem("cortex-m4f") == msg
    assert tc.target_problem("host") == "needs gcc; install it with: apt-get install gcc"
    with pytest.raises(tc.ToolError) as exc:
        tc.require_arm_tools()
    assert exc.value.format() == "error: " + msg
    with pytest.raises(tc.ToolError):
        tc.build_host([DEMO], [], tmp_path / "out", name="demo")
    # the tools there, but gcc finds no newlib: the package to install is named all the same
    _fake_tools(tmp_path / "no_newlib", newlib=False)
    monkeypatch.setenv("PATH", str(tmp_path / "no_newlib"))
    assert tc.missing_tools() == [tc.NEWLIB]
    assert tc.missing_tools_message().endswith(f"(missing: {tc.NEWLIB}); {install}")
    _fake_tools(tmp_path / "all", newlib=True)
    monkeypatch.setenv("PATH", str(tmp_path / "all"))
    assert tc.missing_tools() == [] and tc.target_problem("cortex-m4f") is None


def test_missing_tools_skip_here_and_fail_in_ci(tmp_path: Path, monkeypatch) -> None:
    """``require_arm`` skips with the command line's reason, but fails when ``CI`` is set: CI
    cannot pass with the firmware tests skipped."""
    monkeypatch.setenv("PATH", str(tmp_path))
    msg = tc.missing_tools_message()
    monkeypatch.delenv("CI", raising=False)
    with pytest.raises(pytest.skip.Exception) as skipped:
        require_arm()
    assert str(skipped.value.msg) == msg
    monkeypatch.setenv("CI", "true")
    with pytest.raises(pytest.fail.Exception) as failed:
        require_arm()
    assert str(failed.value.msg) == msg + " (CI must have it)"
    with pytest.raises(pytest.fail.Exception):
        require_gcc()
    with pytest.raises(pytest.fail.Exception, match="needs nm, which is not on PATH"):
        need("nm")
    with pytest.raises(pytest.fail.Exception, match="needs the Python module no_such_module_x"):
        need_module("no_such_module_x")
    monkeypatch.setenv("CI", "false")
    with pytest.raises(pytest.skip.Exception):
        need("nm")


def test_fault_exits_with_message(tmp_path: Path) -> None:
    require_arm()
    img = tc.build_arm([_c_file(tmp_path, "trap", TRAP_C)], [], tmp_path, name="trap")
    res = tc.run_qemu(img.elf, timeout=10)
    assert res.returncode == 1 and "board: fault" in res.stderr
