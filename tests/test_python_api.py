"""docs/python-api.md's examples run as written: every ``pycon`` block, in order and sharing
one namespace, is a doctest whose printed values are what the code computes."""

from __future__ import annotations

import doctest
import re

from helpers_c import ROOT

PAGE = ROOT / "docs" / "python-api.md"
BLOCK = re.compile(r"^```pycon\n(.*?)^```$", re.S | re.M)


def test_python_api_page_examples_run(monkeypatch):
    blocks = BLOCK.findall(PAGE.read_text())
    assert len(blocks) >= 6, "docs/python-api.md lost its examples"
    monkeypatch.chdir(ROOT)  # the examples name the shipped models by relative path
    test = doctest.DocTestParser().get_doctest(
        "\n".join(blocks), {"__name__": "python_api"}, PAGE.name, str(PAGE), 0
    )
    flags = doctest.NORMALIZE_WHITESPACE | doctest.ELLIPSIS
    runner = doctest.DocTestRunner(optionflags=flags)
    out: list[str] = []
    result = runner.run(test, out=out.append)
    assert result.attempted >= 20
    assert result.failed == 0, "".join(out)
