"""The ``CMakeLists.txt`` of a generated folder, built by CMake (the ``cmake`` and ``ninja``
packages of the test extra, not a system CMake).

A small firmware project in a temporary folder adds a folder that ``modelgen derive`` has just
written with ``add_subdirectory``, links its library target into the firmware loop
(``firmware_sim/app``) and runs it, on the host and on the emulated Cortex-M4F (cross-compiled
by CMake with the flags of ``modelgen firmware``): it prints what ``run_firmware`` on that
target prints.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import cmake
import ninja
import pytest
from helpers_c import ROOT, built, generated, require_arm, require_gcc

from modelgen.cli import main
from modelgen.firmware import toolchain as tc
from modelgen.firmware.run import APP_DIR, run_firmware

pytestmark = pytest.mark.slow

CMAKE = Path(cmake.CMAKE_BIN_DIR) / "cmake"
NINJA = Path(ninja.BIN_DIR) / "ninja"
#: seconds of firmware loop: 501 ticks of the pendubot (1 kHz), a few seconds to build and run
DURATION = 0.5

FIRMWARE = """\
cmake_minimum_required(VERSION 3.13)
project(firmware LANGUAGES C {languages})

add_subdirectory({model_dir} {name})
add_executable(firmware {app}/app.c {app}/hal_sim.c)
target_include_directories(firmware PRIVATE ${{CMAKE_CURRENT_SOURCE_DIR}} {app} {board})
target_compile_definitions(firmware PRIVATE "MODEL_HEADER=\\"{name}.h\\"")
target_link_libraries(firmware PRIVATE {name})
{board_support}"""
#: what the Cortex-M4F image adds (modelgen.firmware.toolchain.build_arm's link)
ARM_BOARD = """\
target_sources(firmware PRIVATE {board}/startup.S)
set_target_properties(firmware PROPERTIES SUFFIX .elf)
target_link_options(firmware PRIVATE -nostartfiles -T {board}/mps2_an386.ld --specs=rdimon.specs)
target_link_libraries(firmware PRIVATE {libs})
"""


def cmake_build(source: Path, build: Path, *options: str) -> None:
    """Configure ``source`` into ``build`` with Ninja, then build it."""
    configure = [
        CMAKE,
        "-S",
        source,
        "-B",
        build,
        "-G",
        "Ninja",
        f"-DCMAKE_MAKE_PROGRAM={NINJA}",
        "--warn-uninitialized",
        "-Werror=dev",
        *options,
    ]
    for cmd in (configure, [CMAKE, "--build", build]):
        proc = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, f"{' '.join(map(str, cmd))}:\n{proc.stdout}{proc.stderr}"


def compiler(target: str) -> list[str]:
    """The CMake options that compile for ``target`` with the flags ``modelgen firmware`` uses
    (no build type: the flags hold the optimisation)."""
    if target == "host":
        return ["-DCMAKE_C_COMPILER=gcc", f"-DCMAKE_C_FLAGS={' '.join(tc.HOST_CFLAGS)}"]
    gcc, flags = tc.require_arm_tools().gcc, " ".join(tc.ARM_CFLAGS)
    return [
        "-DCMAKE_SYSTEM_NAME=Generic",
        "-DCMAKE_TRY_COMPILE_TARGET_TYPE=STATIC_LIBRARY",
        f"-DCMAKE_C_COMPILER={gcc}",
        f"-DCMAKE_ASM_COMPILER={gcc}",
        f"-DCMAKE_C_FLAGS={flags}",
        f"-DCMAKE_ASM_FLAGS={flags}",
    ]


@pytest.fixture(scope="module")
def derived(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``modelgen derive models/pendubot.yaml --scalar float`` (the firmware's type) into a
    temporary folder; the folder of the model."""
    out = tmp_path_factory.mktemp("derived")
    assert main(["derive", str(ROOT / "models" / "pendubot.yaml"), "--out", str(out),
                 "--scalar", "float"]) == 0  # fmt: skip
    return out / "pendubot"


@pytest.mark.parametrize("target", ["host", "cortex-m4f"])
def test_firmware_loop_builds_with_cmake(derived: Path, tmp_path: Path, target: str) -> None:
    """The firmware loop built by CMake from the derived folder's library prints, line for
    line, what ``run_firmware`` on the same target prints."""
    (require_gcc if target == "host" else require_arm)()
    reference = run_firmware(built(ROOT / "models" / "pendubot.yaml"), target, DURATION, tmp_path)
    project = tmp_path / "project"
    project.mkdir()
    # the glue of the reference run: the same initial state, ticks and encoder scales
    (project / "fw_glue.h").write_text((reference.build_dir / "fw_glue.h").read_text())
    board = tc.BOARD_DIR.as_posix()
    arm = target != "host"
    (project / "CMakeLists.txt").write_text(
        FIRMWARE.format(
            languages="ASM" if arm else "",
            model_dir=derived.as_posix(),
            name="pendubot",
            app=APP_DIR.as_posix(),
            board=board,
            board_support=ARM_BOARD.format(board=board, libs=" ".join(tc.ARM_LIBS)) if arm else "",
        )
    )
    build = tmp_path / "build"
    cmake_build(project, build, *compiler(target))
    assert (build / "pendubot" / "libpendubot.a").is_file()
    res = (
        tc.run_qemu(build / "firmware.elf", timeout=120) if arm else tc.run_host(build / "firmware")
    )
    assert res.returncode == 0, res.stderr
    assert len(res.stdout.splitlines()) == len(reference.t) + 1  # the header, one line a tick
    assert res.stdout == reference.csv.read_text()


def test_library_builds_alone_in_both_types(tmp_path: Path) -> None:
    """The folder is a CMake project of its own too (``cmake -S generated/<name>``), for each
    scalar type, with every ``.c`` file of the folder in the library."""
    require_gcc()
    path = ROOT / "models" / "pendubot_trajectory.yaml"
    for scalar in ("double", "float"):
        folder = tmp_path / scalar
        folder.mkdir()
        for name, text in generated(path, scalar).items():
            (folder / name).write_text(text)
        cmake_build(folder, tmp_path / f"build-{scalar}", *compiler("host"))
        members = subprocess.run(
            ["ar", "t", str(tmp_path / f"build-{scalar}" / "libpendubot_trajectory.a")],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.split()
        sources = sorted(f.name for f in folder.glob("*.c"))
        assert sorted(Path(m).stem for m in members) == sorted(Path(s).name for s in sources)
