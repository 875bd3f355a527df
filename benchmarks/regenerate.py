"""Regenerate every committed artefact from the repository root.

Run: python3 benchmarks/regenerate.py [generated|reports|images|tables|all] [--rerun]
                                      [--only NAME ...] [--jobs J]

* ``generated``: ``generated/<name>/`` of every ``models/*.yaml``, as ``modelgen derive
  models/<name>.yaml`` writes it (each into a fresh folder holding the committed plan of a
  ``law: trajectory``, then put in place of the committed folder, so that a file derive no
  longer writes goes too; a folder whose model is gone is removed);
* ``reports``: the robustness reports of ``docs/robustness/<name>/``, each by the command its
  committed JSON records (``command``: ``modelgen robustness models/<name>.yaml [--protocol
  realaigym] --out docs/robustness/<name>``);
* ``images``: the pictures of ``docs/img/`` (:data:`IMAGES`: the command of each, as the
  documents quote it);
* ``tables``: the tables of README.md and ``docs/*.md`` marked as copies of a results file
  (``benchmarks/doc_tables.py``), rendered from the committed ``benchmarks/results/``; with
  ``--rerun`` each benchmark those tables quote runs first (by the command its results file
  records; slow, and the timings are the machine's);
* ``all`` (the default): the four, in that order.

``--only NAME`` limits ``generated`` and ``reports`` to those models. Every command runs as
``python -m modelgen`` of this checkout; the first that fails stops the script with its output
(exit 1).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shlex
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Iterable, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

import doc_tables  # noqa: E402

GENERATED = ROOT / "generated"
REPORTS = ROOT / "docs" / "robustness"
IMG = ROOT / "docs" / "img"
RESULTS = ROOT / "benchmarks" / "results"
PARTS = ("generated", "reports", "images", "tables")
#: each picture of docs/img: the modelgen command that draws it (run with ``--out`` a temporary
#: folder) and the files it writes there that docs/img keeps (under the name `RENAMED` gives)
IMAGES: tuple[tuple[tuple[str, ...], tuple[str, ...]], ...] = (
    (
        ("simulate", "models/cartpole.yaml", "--animate"),
        ("cartpole_simulation.png", "cartpole_simulation.gif"),
    ),
    (("simulate", "models/pendubot.yaml"), ("pendubot_simulation.png",)),
    (
        ("simulate", "models/furuta.yaml", "--animate"),
        ("furuta_simulation.png", "furuta_simulation.gif"),
    ),
    (("simulate", "models/acrobot_lab.yaml", "--animate"), ("acrobot_lab_simulation.gif",)),
    (
        ("simulate", "models/cartpole_steps.yaml", "--x0", "theta=0"),
        ("cartpole_steps_simulation.png",),
    ),
    (
        ("simulate", "models/cartpole_sine.yaml", "--x0", "theta=0"),
        ("cartpole_sine_simulation.png",),
    ),
    (("simulate", "models/cartpole_pid.yaml", "--x0", "theta=0"), ("cartpole_pid_simulation.png",)),
    (
        ("firmware", "models/furuta.yaml", "--target", "cortex-m4f", "--noise-counts", "1"),
        ("furuta_firmware.png",),
    ),
    (("trajopt", "models/cartpole_trajectory.yaml"), ("cartpole_trajectory_trajectory.png",)),
    (
        ("tune", "models/pendubot.yaml", "--trials", "6", "--steps", "3", "--jobs", "2"),
        ("tune.png",),
    ),
)
#: the pictures docs/img keeps under another name than the command's
RENAMED = {
    "cartpole_trajectory_trajectory.png": "cartpole_trajectory_plan.png",
    "tune.png": "pendubot_tune.png",
}
_RECORDED = re.compile(r"`python3? (benchmarks/[\w.]+\.py[^`]*)`")


def command(part: str, *names: str) -> str:
    """The command line that regenerates ``part`` (of the models ``names``), for messages."""
    only = f" --only {' '.join(names)}" if names else ""
    return f"python3 benchmarks/regenerate.py {part}{only}"


def modelgen(args: Sequence[str]) -> list[str]:
    """``python -m modelgen ARGS`` of this interpreter."""
    return [sys.executable, "-m", "modelgen", *args]


def run(cmd: Sequence[str]) -> subprocess.CompletedProcess:
    """Run ``cmd`` from the repository root, its output captured."""
    return subprocess.run(list(cmd), cwd=ROOT, capture_output=True, text=True)


def check(proc: subprocess.CompletedProcess) -> None:
    """Stop the script (exit 1) with the command and its output when it failed."""
    if proc.returncode != 0:
        sys.exit(f"failed ({proc.returncode}): {shlex.join(proc.args)}\n{proc.stdout}{proc.stderr}")
    print("ran:", shlex.join(proc.args), flush=True)


def model_name(path: Path) -> str:
    """The ``name:`` of a model file (its folder under generated/)."""
    return str(yaml.safe_load(path.read_text())["name"])


def derive(
    models: Iterable[Path], out: Path, jobs: int
) -> dict[Path, tuple[subprocess.CompletedProcess, Path]]:
    """``modelgen derive MODEL --out OUT`` of each model, ``jobs`` at a time; maps the model
    file to (result, OUT/<name>).

    The committed plan of a ``law: trajectory`` (``generated/<name>/<name>_trajectory.json``) is
    put in OUT/<name>/ first, as it stands beside the committed C: derive reuses a plan whose
    problem is unchanged, so the tables come from the same solution."""
    models = list(models)
    for path in models:
        name = model_name(path)
        for plan in (GENERATED / name).glob("*_trajectory.json"):
            (out / name).mkdir(parents=True, exist_ok=True)
            shutil.copy(plan, out / name / plan.name)

    def one(path: Path) -> tuple[subprocess.CompletedProcess, Path]:
        rel = path.relative_to(ROOT).as_posix()
        return run(modelgen(["derive", rel, "--out", str(out)])), out / model_name(path)

    with ThreadPoolExecutor(max(1, jobs)) as pool:
        return dict(zip(models, pool.map(one, models), strict=True))


def regenerate_generated(names: Sequence[str], jobs: int) -> None:
    """generated/<name>/ of every model (of ``names``) replaced by what derive writes now."""
    models = sorted((ROOT / "models").glob("*.yaml"))
    if names:
        models = [p for p in models if model_name(p) in names or p.stem in names]
    with tempfile.TemporaryDirectory(prefix="regenerate-") as tmp:
        for proc, folder in derive(models, Path(tmp), jobs).values():
            check(proc)
            shutil.rmtree(GENERATED / folder.name, ignore_errors=True)
            shutil.copytree(folder, GENERATED / folder.name)
    if not names:
        known = {model_name(p) for p in models}
        for stale in sorted(d for d in GENERATED.iterdir() if d.name not in known):
            print(f"removed generated/{stale.name}/ (its model is gone)")
            if stale.is_dir():
                shutil.rmtree(stale)
            else:
                stale.unlink()


def report_commands(names: Sequence[str]) -> list[list[str]]:
    """The recorded command of each committed robustness report (of ``names``)."""
    cmds = []
    for record in sorted(REPORTS.glob("*/*.json")):
        if names and record.parent.name not in names:
            continue
        args = shlex.split(json.loads(record.read_text())["command"])
        if args[:1] != ["modelgen"]:
            raise SystemExit(f"{record}: its command is not a modelgen command: {args}")
        cmds.append(modelgen(args[1:]))
    return cmds


def regenerate_reports(names: Sequence[str]) -> None:
    """Each docs/robustness/<name>/ report by its recorded command (one at a time: each
    command uses every core)."""
    for cmd in report_commands(names):
        check(run(cmd))


def regenerate_images() -> None:
    """Every picture of :data:`IMAGES`, drawn anew into docs/img/."""
    for args, files in IMAGES:
        with tempfile.TemporaryDirectory(prefix="regenerate-") as tmp:
            check(run(modelgen([*args, "--out", tmp])))
            for made in files:
                shutil.copy(Path(tmp) / made, IMG / RENAMED.get(made, made))


def benchmark_command(results: Path) -> list[str]:
    """The command a results file records (its first ```python3 benchmarks/X.py ...```),
    else ``benchmarks/<stem>.py``, for this interpreter."""
    m = _RECORDED.search(results.read_text())
    args = shlex.split(m[1]) if m else [f"benchmarks/{results.stem}.py"]
    return [sys.executable, *args]


def quoted_results() -> list[Path]:
    """The results files a marked table of the documents copies."""
    sources = set()
    for doc in doc_tables.DOCUMENTS:
        lines = doc.read_text().splitlines()
        sources |= {b.spec.source for b in doc_tables.blocks(lines, doc.name)}
    return sorted(ROOT / s for s in sources)


def regenerate_tables(rerun: bool) -> None:
    """The marked tables rendered from the results files (each benchmark run first with
    ``rerun``)."""
    if rerun:
        for results in quoted_results():
            check(run(benchmark_command(results)))
    for path in doc_tables.write():
        print("rewrote", path.relative_to(ROOT))


def main(argv: Sequence[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("part", nargs="?", default="all", choices=(*PARTS, "all"))
    ap.add_argument("--rerun", action="store_true", help="tables: run the benchmarks first")
    ap.add_argument("--only", nargs="+", default=[], metavar="NAME", help="generated, reports")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="derive processes")
    args = ap.parse_args(argv)
    parts = PARTS if args.part == "all" else (args.part,)
    if "generated" in parts:
        regenerate_generated(args.only, args.jobs)
    if "reports" in parts:
        regenerate_reports(args.only)
    if "images" in parts:
        regenerate_images()
    if "tables" in parts:
        regenerate_tables(args.rerun)


if __name__ == "__main__":
    main()
