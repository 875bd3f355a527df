"""The package's layout is its data flow: each stage imports only from the stages before it.

``modelgen/`` holds one subpackage per stage, in this order::

    model -> dynamics -> control -> pipeline -> codegen -> sim -> tune -> firmware -> cli

with ``errors``, ``extras``, ``resources`` and ``files`` (every output write) below them all. A
module may import from its own stage and the ones before it, never after (so there is no cycle
between stages and no step reaches back); it imports no private name (``_x``) from another
module; and only ``cli`` knows the command line (no other module names an option such as
``--duration``).
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest
from helpers_c import ROOT

PACKAGE = ROOT / "modelgen"
#: the stages, first to last; a module's stage is its subpackage or its top-level module name
STAGES = (
    "__init__",
    "errors",
    "extras",
    "resources",
    "files",
    "model",
    "importers",
    "dynamics",
    "control",
    "pipeline",
    "codegen",
    "sim",
    "tune",
    "firmware",
    "cli",
    "__main__",
)
MODULES = sorted(PACKAGE.rglob("*.py"))


def _name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _stage(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def _imports(path: Path) -> list[tuple[str, list[str], int]]:
    """(imported module, names taken from it, line) for every modelgen import of ``path``."""
    here = _name(path)
    package = here if path.name == "__init__.py" else here.rpartition(".")[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] != "modelgen":
                continue
            names = [a.name for a in node.names]
            for n in names:  # `from . import x` imports the module modelgen.<pkg>.x
                if (PACKAGE.parent / (target + "." + n).replace(".", "/")).with_suffix(
                    ".py"
                ).exists() or (PACKAGE.parent / (target + "." + n).replace(".", "/")).is_dir():
                    out.append((f"{target}.{n}", [], node.lineno))
            out.append((target, names, node.lineno))
        elif isinstance(node, ast.Import):
            out += [
                (a.name, [], node.lineno) for a in node.names if a.name.split(".")[0] == "modelgen"
            ]
    return out


def test_every_module_has_a_stage() -> None:
    unknown = sorted({_stage(_name(p)) for p in MODULES} - set(STAGES))
    assert not unknown, f"modules outside the stages {STAGES}: {unknown}"


@pytest.mark.parametrize("path", MODULES, ids=lambda p: _name(p))
def test_imports_only_from_earlier_stages(path: Path) -> None:
    here = _name(path)
    mine = STAGES.index(_stage(here))
    for target, _, line in _imports(path):
        if target == "modelgen":
            continue
        theirs = STAGES.index(_stage(target))
        assert theirs <= mine, (
            f"{path.relative_to(ROOT)}:{line}: the {_stage(here)} stage "
            f"imports {target}, a later stage ({_stage(target)})"
        )


@pytest.mark.parametrize("path", MODULES, ids=lambda p: _name(p))
def test_no_private_names_across_modules(path: Path) -> None:
    for target, names, line in _imports(path):
        private = [n for n in names if n.startswith("_") and not n.startswith("__")]
        assert not private, (
            f"{path.relative_to(ROOT)}:{line}: imports private {private} from "
            f"{target}; make it public or move it"
        )


def _options() -> set[str]:
    """Every option string of every ``modelgen`` command."""
    import argparse

    from modelgen.cli import make_parser

    found: set[str] = set()
    todo = [make_parser()]
    while todo:
        parser = todo.pop()
        for action in parser._actions:
            found.update(o for o in action.option_strings if o.startswith("--"))
            if isinstance(action, argparse._SubParsersAction):
                todo.extend(action.choices.values())
    return found - {"--help"}


def _docstrings(tree: ast.AST) -> set[int]:
    nodes = [
        tree,
        *(
            n
            for n in ast.walk(tree)
            if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef)
        ),
    ]
    return {
        id(n.body[0].value)
        for n in nodes
        if n.body and isinstance(n.body[0], ast.Expr) and isinstance(n.body[0].value, ast.Constant)
    }


@pytest.mark.parametrize("path", [p for p in MODULES if p.name != "cli.py"], ids=lambda p: _name(p))
def test_only_the_cli_knows_options(path: Path) -> None:
    options = _options()
    tree = ast.parse(path.read_text())
    docs = _docstrings(tree)
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docs:
            named = sorted(
                o for o in options if re.search(rf"(?<![\w-]){re.escape(o)}(?![\w-])", node.value)
            )
            assert not named, (
                f"{path.relative_to(ROOT)}:{node.lineno}: names the option "
                f"{named[0]}; command-line checks and messages belong in cli.py"
            )


def test_no_cycles_between_modules() -> None:
    graph = {_name(p): {t for t, _, _ in _imports(p) if t != "modelgen"} for p in MODULES}
    state: dict[str, int] = {}

    def visit(node: str, trail: list[str]) -> None:
        state[node] = 1
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                cycle = trail[trail.index(nxt) :] + [nxt] if nxt in trail else [node, nxt]
                pytest.fail("import cycle: " + " -> ".join(cycle))
            if nxt in graph and not state.get(nxt):
                visit(nxt, trail + [nxt])
        state[node] = 2

    for node in sorted(graph):
        if not state.get(node):
            visit(node, [node])
