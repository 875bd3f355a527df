"""The ``modelgen`` command line (INTERFACES.md).

Exit status: 0 done; 2 a bad model or bad arguments (one ``error: FILE:LINE: KEY: ...`` line on
stderr, nothing written); 1 anything else.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from .errors import ModelError


class _Parser(argparse.ArgumentParser):
    """argparse, but bad arguments give the project's one-line error and exit 2."""

    def error(self, message: str):  # type: ignore[override]
        raise ModelError("<command line>", 0, self.prog.split()[-1], message)


def _write_files(directory: Path, files: dict[str, str]) -> None:
    directory.mkdir(parents=True, exist_ok=True)
    for name, text in sorted(files.items()):
        path = directory / name
        if path.exists() and path.read_text() == text:
            continue
        path.write_text(text)


def cmd_derive(args: argparse.Namespace) -> int:
    from .pipeline import build
    from .report import analysis_json, report_markdown, summary

    built = build(args.model)
    files = {"analysis.json": analysis_json(built), "report.md": report_markdown(built)}
    files.update(_generate_c(built, args.scalar))
    out = Path(args.out) / built.spec.name
    _write_files(out, files)
    sys.stdout.write(summary(built))
    sys.stdout.write(f"wrote {out}/ ({', '.join(sorted(files))})\n")
    return 0


def _generate_c(built, scalar: str) -> dict[str, str]:
    """The C files for ``built`` (empty until the C generator is present)."""
    try:
        from .render import generate
    except ImportError:
        return {}
    return generate(built, scalar=scalar)


COMMANDS: dict[str, Callable[[argparse.Namespace], int]] = {"derive": cmd_derive}


def make_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="modelgen", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    d = sub.add_parser("derive", help="derive, analyse, design and generate C")
    d.add_argument("model", help="the model file (YAML)")
    d.add_argument("--out", default="generated", help="output folder (default: generated)")
    d.add_argument("--scalar", choices=("double", "float"), default="double")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    try:
        args = make_parser().parse_args(argv)
        return COMMANDS[args.command](args)
    except ModelError as exc:
        print(exc.format(), file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 1
    except Exception as exc:  # noqa: BLE001 - last line of defence: one line, exit 1
        print(f"error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
