"""The ``modelgen`` command line on a good model (bad ones: test_bad_input.py)."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from modelgen.cli import main

ROOT = Path(__file__).resolve().parent.parent

NUMBER = re.compile(r"[-+]?\d+(?:\.\d*)?(?:e[-+]?\d+)?")


def test_derive_pendubot(derive_runs):
    """``modelgen derive models/pendubot.yaml --out DIR``: exit 0, summary, analysis and report."""
    rc, stdout, stderr, folder = derive_runs["pendubot"]
    assert rc == 0, stderr
    assert "Traceback" not in stdout + stderr
    assert (folder / "analysis.json").is_file() and (folder / "report.md").is_file()
    d = json.loads((folder / "analysis.json").read_text())
    assert d["name"] == "pendubot"

    # the summary names the states, the eigenvalues, the ranks and K
    for state in d["states"]:
        assert state in stdout, f"summary does not name state {state}"
    assert "eigenvalues" in stdout
    eig_line = next(ln for ln in stdout.splitlines() if "upright" in ln and "eigenvalues" in ln)
    shown = sorted(
        float(v) for v in NUMBER.findall(eig_line.split("eigenvalues", 1)[1].split(";")[0])
    )
    want = sorted(re_ for re_, _ in d["linearization"]["eigenvalues"])
    assert len(shown) == len(want) and all(
        abs(a - b) <= 1e-4 * abs(b) for a, b in zip(shown, want, strict=True)
    ), (shown, want)
    assert re.search(r"controllability rank\s*4", stdout), stdout
    assert re.search(r"observability rank\s*4", stdout), stdout
    k_line = next(ln for ln in stdout.splitlines() if "K =" in ln and "balance" in ln)
    shown_k = [float(v) for v in NUMBER.findall(k_line.split("K =", 1)[1])]
    want_k = d["balance"]["K"][0]
    assert len(shown_k) == len(want_k) and all(
        abs(a - b) <= 1e-4 * abs(b) for a, b in zip(shown_k, want_k, strict=True)
    ), (shown_k, want_k)

    # the report has the mass matrix in LaTeX
    report = (folder / "report.md").read_text()
    m_line = next(ln for ln in report.splitlines() if ln.startswith("$$M ="))
    assert r"\cos" in m_line and r"\theta" in m_line, m_line


def test_help(capsys):
    """``python -m modelgen --help`` (the real command) and ``modelgen derive --help``."""
    p = subprocess.run(
        [sys.executable, "-m", "modelgen", "--help"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert p.returncode == 0, p.stderr
    assert "usage: modelgen" in p.stdout and "derive" in p.stdout
    assert p.stderr == ""
    with pytest.raises(SystemExit) as exc:
        main(["derive", "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "usage: modelgen derive" in out and "--out" in out and "--scalar" in out
