"""Host and Cortex-M4F (QEMU mps2-an386) builds of the firmware_sim demo agree.

Tests needing arm-none-eabi-gcc / qemu-system-arm skip without them, except in
CI (``CI`` set), where a missing tool is a failure.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest

from modelgen import icount, stackusage
from modelgen import toolchain as tc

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


def require_arm() -> None:
    """Skip (locally) or fail (in CI) when an ARM tool is missing."""
    missing = tc.missing_tools()
    if missing:
        msg = "missing ARM tools: " + ", ".join(missing)
        if os.environ.get("CI"):
            pytest.fail(msg + " (CI must have them)")
        pytest.skip(msg)


@pytest.fixture(scope="module")
def demo_arm(tmp_path_factory: pytest.TempPathFactory) -> tuple[tc.ArmImage, Path]:
    require_arm()
    out = tmp_path_factory.mktemp("arm")
    return tc.build_arm([DEMO], [], out, name="demo"), out


@pytest.fixture(scope="module")
def demo_host(tmp_path_factory: pytest.TempPathFactory) -> Path:
    if shutil.which("gcc") is None:
        pytest.skip("no host gcc")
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
    img = tc.build_arm([DEMO], [], tmp_path, name="demo3",
                       defines={"DEMO_EXIT_CODE": "3", "DEMO_STEPS": "2"})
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
    undefined = subprocess.run([tools.nm, "-u", str(img.objects[0])], capture_output=True,
                               text=True, check=True).stdout.split()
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
    require_arm()
    img = tc.build_arm([_c_file(tmp_path, "forever", FOREVER_C)], [], tmp_path, name="forever")
    with pytest.raises(TimeoutError):
        tc.run_qemu(img.elf, timeout=2)


def test_fault_exits_with_message(tmp_path: Path) -> None:
    require_arm()
    img = tc.build_arm([_c_file(tmp_path, "trap", TRAP_C)], [], tmp_path, name="trap")
    res = tc.run_qemu(img.elf, timeout=10)
    assert res.returncode == 1 and "board: fault" in res.stderr
