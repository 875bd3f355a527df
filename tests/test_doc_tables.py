"""The benchmark tables of README.md and docs/ agree with their results files.

A table copied from ``benchmarks/results/`` stands between ``<!-- table: PATH#N ... -->`` and
``<!-- end table -->`` (``benchmarks/doc_tables.py``); each is rendered again from its results
file and compared line for line. ``python3 benchmarks/regenerate.py tables`` rewrites them.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from helpers_c import ROOT

sys.path.insert(0, str(ROOT / "benchmarks"))

import doc_tables  # noqa: E402

RESULTS = """# A benchmark

| model | time (s) | note |
|---|---:|---|
| a | 1.5 | fast |
| b | 2.5 | \\|z\\| |

| other | n |
|---|---|
| x | 1 |
"""


@pytest.mark.parametrize("path", doc_tables.DOCUMENTS, ids=lambda p: p.name)
def test_marked_tables_match_their_results_files(path: Path) -> None:
    why = doc_tables.stale(path)
    assert not why, "\n".join(why) + f"\nrun `{doc_tables.COMMAND}` and commit the result"


def test_the_benchmark_page_marks_its_tables() -> None:
    """docs/benchmarks.md copies a table of every results file it quotes, each one marked."""
    lines = (ROOT / "docs" / "benchmarks.md").read_text().splitlines()
    sources = {b.spec.source for b in doc_tables.blocks(lines, "docs/benchmarks.md")}
    expected = {
        f"benchmarks/results/{name}.md"
        for name in (
            "codegen",
            "derive_time",
            "throughput",
            "firmware_cost",
            "distribution",
            "monte_carlo",
            "plan_once",
            "trajectory",
        )
    }
    assert expected <= sources, f"unmarked: {sorted(expected - sources)}"


def _repo(tmp_path: Path, doc: str) -> Path:
    (tmp_path / "results").mkdir()
    (tmp_path / "results" / "bench.md").write_text(RESULTS)
    (tmp_path / "doc.md").write_text(doc)
    return tmp_path / "doc.md"


def test_a_changed_figure_is_found_and_rewritten(tmp_path: Path) -> None:
    doc = (
        "Intro.\n\n<!-- table: results/bench.md#1 | model | note | time (s) -->\n"
        "| model | note | time (s) |\n|---|---|---:|\n| a | fast | 1.5 |\n| b | \\|z\\| | 2.5 |\n"
        "<!-- end table -->\n\nAfter.\n"
    )
    path = _repo(tmp_path, doc)
    assert doc_tables.stale(path, tmp_path) == []
    path.write_text(doc.replace("2.5", "2.4"))
    assert doc_tables.stale(path, tmp_path) == [
        "doc.md:3: the table differs from results/bench.md#1"
    ]
    assert doc_tables.write((path,), tmp_path) == [path]
    assert path.read_text() == doc


def test_a_whole_table_is_copied_as_it_is(tmp_path: Path) -> None:
    path = _repo(tmp_path, "<!-- table: results/bench.md#2 -->\n<!-- end table -->\n")
    doc_tables.write((path,), tmp_path)
    assert path.read_text().splitlines()[1:-1] == ["| other | n |", "|---|---|", "| x | 1 |"]


@pytest.mark.parametrize(
    ("doc", "message"),
    [
        ("<!-- table: results/bench.md#3 -->\n<!-- end table -->\n", "the file has 2 tables"),
        ("<!-- table: results/bench.md -->\n<!-- end table -->\n", "expected PATH#N"),
        ("<!-- table: results/nope.md#1 -->\n<!-- end table -->\n", "no such results file"),
        ("<!-- table: results/bench.md#1 | speed -->\n<!-- end table -->\n", "no column"),
        ("<!-- table: results/bench.md#1 -->\n", "without <!-- end table -->"),
        ("<!-- end table -->\n", "without its opening marker"),
    ],
)
def test_bad_markers_are_refused(tmp_path: Path, doc: str, message: str) -> None:
    path = _repo(tmp_path, doc)
    with pytest.raises(doc_tables.TableError, match=message):
        doc_tables.stale(path, tmp_path)
