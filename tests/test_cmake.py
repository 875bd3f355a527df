"""The ``CMakeLists.txt`` of a generated folder, built by CMake (the ``cmake`` and ``ninja``
packages of the test extra, not a system CMake).

A small firmware project in a temporary folder adds a folder that ``modelgen derive`` has just
written with ``add_subdirectory``, links its library target into the host firmware loop
(``firmware_sim/app``) and runs it: it prints what ``run_firmware`` on the host prints.
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import cmake
import ninja
import pytest
from helpers_c import ROOT, built, generated, require_gcc

from modelgen.cli import main
from modelgen.firmware import toolchain as tc
from modelgen.firmware.run import APP_DIR, run_firmware

CMAKE = Path(cmake.CMAKE_BIN_DIR) / "cmake"
NINJA = Path(ninja.BIN_DIR) / "ninja"
#: seconds of firmware loop: enough ticks to leave the swing-up's first phase
DURATION = 0.5

FIRMWARE = """\
cmake_minimum_required(VERSION 3.13)
project(firmware LANGUAGES C)

add_subdirectory({model_dir} {name})
add_executable(firmware {app}/app.c {app}/hal_sim.c)
target_include_directories(firmware PRIVATE ${{CMAKE_CURRENT_SOURCE_DIR}} {app} {board})
target_compile_definitions(firmware PRIVATE "MODEL_HEADER=\\"{name}.h\\"")
target_link_libraries(firmware PRIVATE {name})
"""


def cmake_build(source: Path, build: Path, *options: str) -> None:
    """Configure ``source`` into ``build`` with Ninja and the host gcc, then build it."""
    configure = [
        CMAKE,
        "-S",
        source,
        "-B",
        build,
        "-G",
        "Ninja",
        f"-DCMAKE_MAKE_PROGRAM={NINJA}",
        "-DCMAKE_C_COMPILER=gcc",
        "-DCMAKE_BUILD_TYPE=Release",
        "--warn-uninitialized",
        "-Werror=dev",
        *options,
    ]
    env = {**os.environ, "CMAKE_GENERATOR": ""}
    for cmd in (configure, [CMAKE, "--build", build]):
        proc = subprocess.run(
            [str(c) for c in cmd], capture_output=True, text=True, timeout=300, env=env
        )
        assert proc.returncode == 0, f"{' '.join(map(str, cmd))}:\n{proc.stdout}{proc.stderr}"


@pytest.fixture(scope="module")
def derived(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``modelgen derive models/pendubot.yaml --scalar float`` (the firmware's type) into a
    temporary folder; the folder of the model."""
    out = tmp_path_factory.mktemp("derived")
    assert main(["derive", str(ROOT / "models" / "pendubot.yaml"), "--out", str(out),
                 "--scalar", "float"]) == 0  # fmt: skip
    return out / "pendubot"


def test_host_firmware_loop_builds_with_cmake(derived: Path, tmp_path: Path) -> None:
    require_gcc()
    reference = run_firmware(built(ROOT / "models" / "pendubot.yaml"), "host", DURATION, tmp_path)
    project = tmp_path / "project"
    project.mkdir()
    # the glue of the reference run: the same initial state, ticks and encoder scales
    (project / "fw_glue.h").write_text((reference.build_dir / "fw_glue.h").read_text())
    (project / "CMakeLists.txt").write_text(
        FIRMWARE.format(
            model_dir=derived.as_posix(),
            name="pendubot",
            app=APP_DIR.as_posix(),
            board=tc.BOARD_DIR.as_posix(),
        )
    )
    cmake_build(project, tmp_path / "build")
    assert (tmp_path / "build" / "pendubot" / "libpendubot.a").is_file()
    res = tc.run_host(tmp_path / "build" / "firmware")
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
        cmake_build(folder, tmp_path / f"build-{scalar}")
        members = subprocess.run(
            ["ar", "t", str(tmp_path / f"build-{scalar}" / "libpendubot_trajectory.a")],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.split()
        sources = sorted(f.name for f in folder.glob("*.c"))
        assert sorted(Path(m).stem for m in members) == sorted(Path(s).name for s in sources)
