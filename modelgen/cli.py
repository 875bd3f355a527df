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

    if Path(args.out).exists() and not Path(args.out).is_dir():
        raise ModelError("<command line>", 0, "--out", f"{args.out} is not a directory")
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


def _x0(built, items: list[str]) -> dict[str, float]:
    names = [str(s) for s in built.derived.states]
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or key not in names:
            raise ModelError("<command line>", 0, "--x0",
                             f"{item!r}: expected NAME=VALUE with NAME one of {', '.join(names)}")
        try:
            out[key] = float(value)
        except ValueError:
            raise ModelError("<command line>", 0, "--x0", f"{value!r} is not a number") from None
    return out


def cmd_simulate(args: argparse.Namespace) -> int:
    import json

    import numpy as np

    from .pipeline import build
    from .plotting import plot_run
    from .simulate import initial_state, settle_time, simulate

    if not args.duration > 0:
        raise ModelError("<command line>", 0, "--duration", "must be positive")
    built = build(args.model)
    if built.design is None and not args.open_loop:
        raise built.spec.source.error("control.balance", "simulate needs a balance design")
    x0 = initial_state(built, _x0(built, args.x0))
    run = simulate(built, x0, args.duration, open_loop=args.open_loop)
    names = [str(s) for s in built.derived.states]
    inputs = list(built.spec.inputs)
    name = built.spec.name
    settled = None if args.open_loop else settle_time(built, run, position_tol=_arm_tol(built))
    summary = {
        "model": name, "duration": float(run.t[-1]), "x0": dict(zip(names, map(float, x0))),
        "open_loop": bool(args.open_loop), "settled": settled is not None,
        "settle_time": settled,
        "peak_input": {n: float(np.max(np.abs(run.u[:, j]))) for j, n in enumerate(inputs)},
        "final_state": dict(zip(names, map(float, run.x[-1]))),
    }
    lin = [s for s in built.derived.q if s not in _periodic(built)]
    if lin:
        summary["peak_travel"] = {str(s): float(np.max(np.abs(run.x[:, names.index(str(s))])))
                                  for s in lin}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = ["t," + ",".join(names + inputs + ["mode"])]
    rows += [",".join([repr(float(t))] + [repr(float(v)) for v in x] + [repr(float(v)) for v in u]
                      + [str(int(m))]) for t, x, u, m in zip(run.t, run.x, run.u, run.mode)]
    (out / f"{name}_simulation.csv").write_text("\n".join(rows) + "\n")
    (out / f"{name}_simulation.json").write_text(json.dumps(summary, indent=2) + "\n")
    plot_run(run, names, inputs, f"{name}: " + ("open loop" if args.open_loop else
                                               f"settled at {settled:.2f} s" if settled is not None
                                               else "not settled"),
             out / f"{name}_simulation.png")
    print(json.dumps(summary, indent=2))
    return 0


def _periodic(built):
    from .laws import periodic_coordinates

    return periodic_coordinates(built.derived)


def _arm_tol(built) -> dict[int, float]:
    """Free coordinates with no restoring law (the Furuta arm) may settle within 0.3 rad."""
    from .simulate import free_coordinates

    return {i: 0.3 for i in free_coordinates(built)}


COMMANDS: dict[str, Callable[[argparse.Namespace], int]] = {
    "derive": cmd_derive, "simulate": cmd_simulate}


def make_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="modelgen", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    d = sub.add_parser("derive", help="derive, analyse, design and generate C")
    d.add_argument("model", help="the model file (YAML)")
    d.add_argument("--out", default="generated", help="output folder (default: generated)")
    d.add_argument("--scalar", choices=("double", "float"), default="double")
    s = sub.add_parser("simulate", help="closed-loop run of the generated controller")
    s.add_argument("model")
    s.add_argument("--x0", nargs="*", default=[], metavar="NAME=VALUE",
                   help="initial state entries (default: the down equilibrium)")
    s.add_argument("--duration", type=float, default=15.0)
    s.add_argument("--out", default="simulation")
    s.add_argument("--open-loop", action="store_true", help="u = 0: show the equilibria")
    try:
        from .firmware import register_cli
    except ImportError:
        pass
    else:
        COMMANDS["firmware"] = register_cli(sub)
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
