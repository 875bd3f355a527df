"""What ``pip install .`` costs: wall time, packages and size on disk, before and after the
optional parts became extras.

Each install goes into a fresh venv in a temporary folder, from an export of the sources (the
files a wheel is built from): the ``--base`` commit (``git archive``) and this tree. Every
install has a pip cache of its own, empty for run 1; run 2 installs again into another fresh
venv with the cache run 1 filled, so that before and after are measured from the same cache
state (the page says whether pip cached anything). The packages are what ``pip list`` shows
(pip itself included); the size is ``du`` of the venv's site-packages.

Run from the repository root (it needs the network, or an index pip is configured for)::

    python benchmarks/install_size.py [--base 3f26a08] [--out benchmarks/results/install_size.md]
"""

from __future__ import annotations

import argparse
import json
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: what a wheel is built from (as tests/test_install.py copies it)
SOURCES = ("pyproject.toml", "README.md", "LICENSE", "modelgen", "templates", "firmware_sim")
#: (label, source, what is installed)
CASES = (
    ("before", "base", "."),
    ("after", "tree", "."),
    ("after", "tree", ".[all]"),
)


@dataclass
class Install:
    """One measured install."""

    label: str
    target: str
    cache: str  # "cold" or "warm"
    seconds: float
    packages: int
    megabytes: float
    downloaded: float  # MB in the pip cache after the install


def export_base(commit: str, dest: Path) -> None:
    """The ``SOURCES`` of ``commit`` into ``dest`` (``git archive``)."""
    dest.mkdir(parents=True)
    archive = subprocess.run(
        ["git", "-C", str(ROOT), "archive", "--format=tar", commit, *SOURCES],
        check=True,
        capture_output=True,
    ).stdout
    subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)


def export_tree(dest: Path) -> None:
    """The ``SOURCES`` of the working tree into ``dest`` (uncommitted changes included)."""
    dest.mkdir(parents=True)
    for name in SOURCES:
        src = ROOT / name
        if src.is_dir():
            ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info", "build")
            shutil.copytree(src, dest / name, ignore=ignore)
        else:
            shutil.copy2(src, dest / name)


def site_packages(venv: Path) -> Path:
    """The venv's site-packages folder."""
    out = subprocess.run(
        [
            str(venv / "bin" / "python"),
            "-c",
            "import sysconfig; print(sysconfig.get_paths()['purelib'])",
        ],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    return Path(out.strip())


def disk_megabytes(folder: Path) -> float:
    """``du`` of ``folder``, MB (10^6 bytes); 0 when there is no such folder."""
    if not folder.exists():
        return 0.0
    out = subprocess.run(["du", "-sk", str(folder)], capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"du {folder}: {out.stderr.strip()}")
    return int(out.stdout.split()[0]) * 1024 / 1e6


def install(src: Path, target: str, venv: Path, cache: Path) -> tuple[float, int, float]:
    """A fresh venv at ``venv``, ``pip install TARGET`` run in ``src`` with the pip cache
    ``cache``: (wall seconds of the install, packages, site-packages MB)."""
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    pip = [str(venv / "bin" / "python"), "-m", "pip"]
    start = time.perf_counter()
    subprocess.run(
        [*pip, "install", "-q", "--cache-dir", str(cache), target],
        cwd=src,
        check=True,
    )
    seconds = time.perf_counter() - start
    listed = subprocess.run(
        [*pip, "list", "--format=json"], check=True, capture_output=True, text=True
    ).stdout
    return seconds, len(json.loads(listed)), disk_megabytes(site_packages(venv))


def core_check(venv: Path, work: Path) -> list[str]:
    """The core install's ``modelgen derive`` of the Pendubot and its line for a missing extra."""
    (work / "models").mkdir(parents=True)
    shutil.copy2(ROOT / "models" / "pendubot.yaml", work / "models")
    exe = str(venv / "bin" / "modelgen")
    lines = []
    for cmd in (
        [exe, "derive", "models/pendubot.yaml", "--out", "gen"],
        [exe, "import", "urdf", "robot.urdf"],
    ):
        proc = subprocess.run(cmd, cwd=work, capture_output=True, text=True)
        last = (proc.stderr or proc.stdout).strip().splitlines()[-1:] or [""]
        shown = " ".join(["modelgen", *cmd[1:]])
        lines.append(f"`{shown}`: exit {proc.returncode}, `{last[0]}`")
    return lines


def measure(base: str, tmp: Path) -> tuple[list[Install], list[str], str]:
    """Every case of :data:`CASES`, cold then warm."""
    sources = {"base": tmp / "base", "tree": tmp / "tree"}
    export_base(base, sources["base"])
    export_tree(sources["tree"])
    results: list[Install] = []
    checks: list[str] = []
    for i, (label, source, target) in enumerate(CASES):
        cache = tmp / f"cache{i}"
        for state in ("cold", "warm"):
            venv = tmp / f"venv{i}-{state}"
            seconds, packages, mb = install(sources[source], target, venv, cache)
            fetched = disk_megabytes(cache)
            results.append(Install(label, target, state, seconds, packages, mb, fetched))
            print(f"{label} {target} {state}: {seconds:.0f} s, {packages} packages, {mb:.0f} MB")
        if label == "after" and target == ".":
            checks = core_check(tmp / f"venv{i}-warm", tmp / "work")
            checks.append("largest in site-packages: " + largest(site_packages(venv)))
    return results, checks, venv_pip(tmp / "venv0-cold")


def venv_pip(venv: Path) -> str:
    """The version of the pip a fresh venv has (the one that installs)."""
    out = subprocess.run(
        [str(venv / "bin" / "python"), "-m", "pip", "--version"], capture_output=True, text=True
    )
    return out.stdout.split()[1]


def largest(folder: Path, count: int = 5) -> str:
    """The ``count`` largest entries of ``folder`` (``du``), as ``name MB, ...``."""
    sizes = sorted(((disk_megabytes(p), p.name) for p in folder.iterdir()), reverse=True)
    return ", ".join(f"`{name}` {mb:.0f} MB" for mb, name in sizes[:count])


def table(results: list[Install]) -> list[str]:
    """The results side by side, one row per case."""
    rows = [
        "| install | packages | site-packages (MB) | pip cache after run 1 (MB) | run 1 (s) "
        "| run 2 (s) |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for label, _, target in CASES:
        cold, warm = (
            next(r for r in results if (r.label, r.target, r.cache) == (label, target, s))
            for s in ("cold", "warm")
        )
        rows.append(
            f"| {label}: `pip install '{target}'` | {warm.packages} | {warm.megabytes:.0f} "
            f"| {cold.downloaded:.0f} | {cold.seconds:.0f} | {warm.seconds:.0f} |"
        )
    return rows


def report(results: list[Install], checks: list[str], base: str, pip: str) -> str:
    """The results page."""
    cached = any(r.downloaded > 0 for r in results if r.cache == "cold")
    head = [
        "# Install size",
        "",
        f"`python benchmarks/install_size.py --base {base}`: before is commit `{base}` (every "
        "dependency in the core), after is this tree (the URDF importer and the tuning search "
        "as the `urdf` and `tune` extras). One run, each install into a fresh venv, on "
        f"{platform.machine()} Linux, Python {platform.python_version()}, pip {pip}.",
        "",
        "Cache: each install has a pip cache of its own, empty for run 1 (every wheel from the "
        "indexes of the machine's pip configuration; a local wheel index's files are read in "
        "place, never cached). Run 2 installs again into a new venv "
        "with the cache run 1 left. "
        + (
            "Run 2 is the warm cache."
            if cached
            else "Here pip stored nothing in it, so run 2 was as cold as run 1: every install "
            "ran with the same, empty cache."
        ),
        "",
        "Packages are `pip list` (pip and setuptools included), size is `du` of site-packages. "
        "The times are wall clock, one run each, on a machine whose 2 cores other jobs share.",
        "",
    ]
    tail = ["", "With the core alone (the after `pip install .` venv):", ""]
    return "\n".join(head + table(results) + tail + [f"- {c}" for c in checks]) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--base", default="3f26a08", help="the commit measured as before")
    parser.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "install_size.md"))
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="install_size-") as tmp:
        results, checks, pip = measure(args.base, Path(tmp))
    Path(args.out).write_text(report(results, checks, args.base, pip))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
