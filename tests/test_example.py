"""The README's firmware-loop example compiles and runs against the committed generated C."""

import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_example_loop_builds_and_runs(tmp_path):
    gen = ROOT / "generated" / "pendubot"
    exe = tmp_path / "loop"
    cmd = [
        "gcc",
        "-std=c99",
        "-Wall",
        "-Wextra",
        "-Wpedantic",
        "-Werror",
        f"-I{gen}",
        str(ROOT / "examples" / "firmware_loop.c"),
        str(gen / "pendubot_model.c"),
        str(gen / "pendubot_controller.c"),
        "-lm",
        "-o",
        str(exe),
    ]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    out = subprocess.run([str(exe)], check=True, capture_output=True, text=True, timeout=30)
    assert out.stdout.startswith("mode ")
