"""The ``modelgen`` command line (docs/cli.md).

Exit status: 0 done; 2 the user's to fix, as one ``error: ...`` line on stderr: a bad model or
bad arguments (``error: FILE:LINE: KEY: ...``, nothing written), or a problem of the machine or
the paths (a missing tool, a build that fails or does not finish, a path that cannot be
written); 1 an internal error (a bug of modelgen), one ``error: internal error: ...`` line, with
the traceback only under ``--debug``; 130 interrupted.

The parsers are declared and the arguments checked here; the modules behind a command are
imported only when it runs, so that ``modelgen --help`` or a bad argument answers fast.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import traceback
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NoReturn

from .errors import ModelError, UsageError
from .extras import require
from .files import CannotWrite, LinkRefused, check_writable, write_file, write_folder
from .firmware import FIRMWARE_DURATION  # noqa: F401 - the firmware command's default, shown here
from .model import bounds
from .sim import MAX_TASK_TIMEOUT, TASK_RETRIES, TASK_TIMEOUT
from .tune import TUNING_SEED

#: ``modelgen derive --out``, and the derive output folder whose plans the commands reuse
DERIVE_OUT = "generated"
#: ``modelgen --help``'s description (plain text: help shows no markup)
DESCRIPTION = (
    "modelgen: from a YAML model of an underactuated pendulum to its equations, analysis, "
    "controller design and generated C, simulated and verified (docs/cli.md)."
)
#: ``modelgen simulate --duration``: seconds
SIMULATE_DURATION = 15.0


class _Parser(argparse.ArgumentParser):
    """argparse, but bad arguments give the project's one-line error and exit 2."""

    def error(self, message: str) -> NoReturn:
        raise ModelError("<command line>", 0, self.prog.split()[-1], message)


class _Version(argparse.Action):
    """``--version``: prints ``modelgen X.Y.Z`` and exits (the version looked up only then)."""

    def __init__(
        self,
        option_strings: Sequence[str],
        dest: str = argparse.SUPPRESS,
        default: str = argparse.SUPPRESS,
        help: str | None = None,
    ) -> None:
        super().__init__(option_strings, dest, nargs=0, default=default, help=help)

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        print(f"modelgen {version()}")
        parser.exit()


def version() -> str:
    """The installed distribution's version, else the package's ``__version__`` (a source
    checkout that was not installed)."""
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as dist_version

    try:
        return dist_version("modelgen")
    except PackageNotFoundError:
        from . import __version__

        return __version__


def _argument(key: str, message: str) -> ModelError:
    return ModelError("<command line>", 0, key, message)


def _check_folder(folder: str, option: str = "--out", write: bool = True) -> None:
    """``option`` names a folder: refused when a file of that name stands there, or (``write``,
    an output folder) when it cannot be written (:func:`_cannot_write`'s line)."""
    if Path(folder).exists() and not Path(folder).is_dir():
        raise _argument(option, f"{folder} is not a directory")
    if write:
        try:
            check_writable(folder)
        except CannotWrite as exc:
            raise UsageError(_cannot_write(exc, [(folder, option)])) from None


def _check_duration(duration: float) -> None:
    if not (0 < duration <= bounds.MAX_DURATION):
        raise _argument(
            "--duration", f"{duration:g}: must be above 0 and at most {bounds.MAX_DURATION:g} s"
        )


def _check_count(option: str, value: int | None, low: int, high: int) -> None:
    """``option``'s whole number (None: not given) from ``low`` to ``high``."""
    if value is not None and not low <= value <= high:
        raise _argument(option, f"{value}: must be from {low} to {high}")


def _say(line: str) -> None:
    """A line for the user beside the output: on stderr (stdout may be piped)."""
    print(line, file=sys.stderr)


def _human(args: argparse.Namespace, text: str) -> None:
    """A line (or lines) of the command's report for a person (a summary, a table, ``wrote
    ...``): on stdout, or on stderr with ``--json``, whose document is then stdout's alone."""
    stream = sys.stderr if getattr(args, "json", False) else sys.stdout
    stream.write(text if text.endswith("\n") else text + "\n")
    stream.flush()


def _json_out(args: argparse.Namespace, path: Path) -> None:
    """``--json``: the JSON file the command just wrote, on stdout, as its only output."""
    if getattr(args, "json", False):
        sys.stdout.write(path.read_text())
        sys.stdout.flush()


def _number(option: str) -> Callable[[str], float]:
    """The argparse type of ``option``'s number: a decimal, or a constant expression of the
    model language (``pi/2``, ``2*pi/3``, ``1e-3``), read by the model file's safe reader
    (never evaluated as Python); a refusal is one ``error: <command line>:0: OPTION: ...``
    line. The range is the command's to check (:mod:`modelgen.model.bounds`)."""

    def read(text: str) -> float:
        return _read_number(option, text)

    read.__name__ = "number"
    return read


def _whole(option: str) -> Callable[[str], int]:
    """The argparse type of ``option``'s whole number: digits, or a constant expression whose
    value is whole (``2*10``, ``1e3``), read as :func:`_number` reads a real."""

    def read(text: str) -> int:
        try:
            return int(text)
        except ValueError:
            pass
        value = _read_number(option, text)
        if not (math.isfinite(value) and value.is_integer()):
            raise _argument(option, f"{text!r} is not a whole number")
        return int(value)

    read.__name__ = "whole number"
    return read


def _read_number(option: str, text: str) -> float:
    try:
        return float(text)  # a decimal (nan and inf too: the command's range refuses them)
    except ValueError:
        pass
    from .model.expr import parse_number

    return parse_number(text.strip(), file="<command line>", line=0, key=option)


def _plan_store(plans: str, *folders: Path, say: Callable[[str], None] = _say):
    """Where a command finds its planned swing-up (docs/cli.md): ``derive`` output folders
    (``folders``, then ``--plans``), then the user's plan cache."""
    from .control.plans import PlanStore, cache_folder

    return PlanStore([*folders, Path(plans)], cache_folder(), say)


def _build(args: argparse.Namespace, *folders: Path):
    """``pipeline.build`` of ``args.model`` with its plan found, or planned and kept, by
    :func:`_plan_store`; each step said on stderr."""
    from .pipeline import build

    _check_folder(args.plans, "--plans", write=False)
    store = _plan_store(args.plans, *folders)
    built = build(args.model, store, store.progress)
    store.settle(built)
    return built


def cmd_derive(args: argparse.Namespace) -> int:
    import json

    from .codegen.report import analysis_json, report_markdown, summary
    from .control.plans import plan_file

    _check_folder(args.out)
    templates = _check_templates(args.templates)
    built = _build(args, Path(args.out))
    for line in built.analysis.warnings:  # the model derives; what looks like a slip
        print(line, file=sys.stderr)
    files = {"analysis.json": analysis_json(built), "report.md": report_markdown(built)}
    files.update(_generate_c(built, args.scalar, templates, args.parameters))
    if built.laws is not None and built.laws.trajectory is not None:
        files[plan_file(built.spec.name)] = json.dumps(built.laws.trajectory.plan, indent=1) + "\n"
    out = Path(args.out) / built.spec.name
    write_folder(out, files, args.out)
    _human(args, summary(built))
    _human(args, f"wrote {out}/ ({', '.join(sorted(files))})")
    _json_out(args, out / "analysis.json")
    return 0


def _check_templates(folder: str | None) -> Path | None:
    """``--templates``: a folder of ``*.j2`` files that replace the shipped ones of that name."""
    if folder is None:
        return None
    path = Path(folder)
    if not path.is_dir():
        raise _argument("--templates", f"{folder} is not a folder")
    from .resources import templates_dir

    shipped = {p.name for p in templates_dir().glob("*.j2")}
    theirs = sorted(p.name for p in path.glob("*.j2"))
    if not theirs:
        raise _argument("--templates", f"{folder} holds no *.j2 template")
    unknown = [n for n in theirs if n not in shipped]
    if unknown:
        raise _argument(
            "--templates",
            f"{', '.join(unknown)}: not a template of modelgen "
            f"(it has {', '.join(sorted(shipped))})",
        )
    return path


def _generate_c(
    built, scalar: str, templates: Path | None = None, parameters: str | None = None
) -> dict[str, str]:
    """The C files for ``built`` (an import failure is an internal error, never "no files")."""
    from .codegen.printing import UnprintableNumber
    from .codegen.render import generate

    try:
        return generate(built, scalar=scalar, templates=templates, parameters=parameters)
    except UnprintableNumber as exc:
        raise ModelError(
            built.spec.source.file, 0, "--scalar", f"cannot print the C in {scalar}: {exc}"
        ) from None


def _x0(built, items: list[str]) -> dict[str, float]:
    names = [str(s) for s in built.derived.states]
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or key not in names:
            raise ModelError(
                "<command line>",
                0,
                "--x0",
                f"{item!r}: expected NAME=VALUE with NAME one of {', '.join(names)}",
            )
        out[key] = _read_number("--x0", value)
        if not abs(out[key]) <= bounds.MAX_MAGNITUDE:
            raise _argument(
                "--x0", f"{value!r}: must be finite, at most {bounds.MAX_MAGNITUDE:g} in magnitude"
            )
    return out


def cmd_simulate(args: argparse.Namespace) -> int:
    import json

    import numpy as np

    from .sim.plotting import Trace, plot_run
    from .sim.simulate import initial_state, settle_time, simulate

    _check_duration(args.duration)
    if args.estimator and args.open_loop:
        raise _argument("--estimator", "the estimator feeds the controller: not with --open-loop")
    _check_folder(args.out)
    built = _build(args)
    if built.design is None and not args.open_loop:
        raise built.spec.source.error("control.balance", "simulate needs a balance design")
    if args.estimator and built.estimator is None:
        raise built.spec.source.error(
            "control", "simulate --estimator needs an estimator (control.sample_time)"
        )
    if args.animate:
        _check_animate(built)
    x0 = initial_state(built, _x0(built, args.x0))
    if not args.open_loop:
        _warn_outside_balance(built, x0)
    run = simulate(built, x0, args.duration, open_loop=args.open_loop, estimator=args.estimator)
    _warn_beyond_travel(built, run.x)
    names = [str(s) for s in built.derived.states]
    inputs = list(built.spec.inputs)
    name = built.spec.name
    dt = float(built.spec.control.sample_time or 0.01)  # the loop's tick (closedloop.py)
    settled = None if args.open_loop else _tick(settle_time(built, run), dt)
    summary: dict[str, Any] = {  # JSON
        "model": name,
        "duration": _tick(float(run.t[-1]), dt),
        "x0": dict(zip(names, map(float, x0), strict=True)),
        "open_loop": bool(args.open_loop),
        "settled": settled is not None,
        "settle_time": settled,
        "peak_input": {n: float(np.max(np.abs(run.u[:, j]))) for j, n in enumerate(inputs)},
        "final_state": dict(zip(names, map(float, run.x[-1]), strict=True)),
        "diverged": bool(run.diverged),
        "diverged_at": run.t_diverged,
        "estimator": run.xhat is not None,
    }
    if run.xhat is not None:
        summary["max_estimate_error"] = dict(
            zip(names, map(float, np.max(np.abs(run.xhat - run.x), axis=0)), strict=True)
        )
    if run.diverged:
        print(
            f"warning: {name}: the plant state became non-finite at t = {run.t_diverged:.6g} s;"
            " the run stops there",
            file=sys.stderr,
        )
    if not args.open_loop:
        from .sim.tracking import tracking_errors

        if tracking := tracking_errors(built, run):
            summary["tracking"] = tracking  # per referenced state: RMS and peak error
    lin = [s for s in built.derived.q if s not in _periodic(built)]
    if lin:
        summary["peak_travel"] = {
            str(s): float(np.max(np.abs(run.x[:, names.index(str(s))]))) for s in lin
        }
    out = Path(args.out)
    hats = [f"{n}_hat" for n in names] if run.xhat is not None else []
    xhat = run.xhat if run.xhat is not None else np.zeros((len(run.t), 0))
    rows = ["t," + ",".join(names + hats + inputs + ["mode"])]
    rows += [
        ",".join(
            [repr(float(t))]
            + [repr(float(v)) for v in x]
            + [repr(float(v)) for v in xh]
            + [repr(float(v)) for v in u]
            + [str(int(m))]
        )
        for t, x, xh, u, m in zip(run.t, run.x, xhat, run.u, run.mode, strict=True)
    ]
    write_file(out / f"{name}_simulation.csv", "\n".join(rows) + "\n")
    write_file(out / f"{name}_simulation.json", json.dumps(summary, indent=2) + "\n")
    png = out / f"{name}_simulation.png"
    title = f"{name}: " + (
        "open loop"
        if args.open_loop
        else f"settled at {settled:.2f} s"
        if settled is not None
        else "not settled"
    )
    if "tracking" in summary:
        title = f"{name}: tracking, RMS error " + ", ".join(
            f"{k} {v['rms']:.4g}" for k, v in summary["tracking"].items()
        )
    refs = None if args.open_loop else _references(built, run)
    trace = Trace(run.t, run.x, run.u, run.mode, xhat=run.xhat, references=refs)
    plot_run(built, trace, title, png)
    _human(args, _simulate_lines(summary, built))
    _human(args, f"wrote {out / name}_simulation.{{csv,json,png}}")
    if args.animate:
        _animate(args, built, trace, title, out / f"{name}_simulation")
    _json_out(args, out / f"{name}_simulation.json")
    return 0


def _warn_outside_balance(built, x0) -> None:
    """One ``warning:`` line when a model without a swing-up starts outside its balance region
    (an angle more than pi/2 from the balance equilibrium), with the ``--x0`` that starts it
    at the equilibrium's angles."""
    from .sim.simulate import outside_balance

    far = outside_balance(built, x0)
    if not far:
        return
    names = [str(s) for s in built.derived.states]
    eq = built.design.equilibrium
    where = ", ".join(f"{n} {d:.3g} rad" for n, d in far.items())
    near = " ".join(f"{n}={float(built.design.x_eq[names.index(n)]):g}" for n in far)
    _say(
        f"warning: {built.spec.name}: no swing-up, and the balance controller alone starts "
        f"outside its balance region ({where} from {eq}, more than pi/2): it cannot bring the "
        f"state there; start near {eq}, e.g. --x0 {near}"
    )


def _warn_beyond_travel(built, x) -> None:
    """One ``warning:`` line per coordinate the run takes beyond its declared ``travel``."""
    import numpy as np

    from .sim.simulate import off_travel

    for name in off_travel(built, x):
        lo, hi = built.spec.travel[name]
        column = np.asarray(x, dtype=float)[:, built.derived.state_index(name)]
        column = column[np.isfinite(column)]
        value = float(column[np.argmax(np.abs(column))])
        _say(
            f"warning: {built.spec.name}: {name} reached {value:.4g}, beyond its travel "
            f"[{lo:g}, {hi:g}] (the simulated plant has no end stops)"
        )


def _tick(t: float | None, dt: float) -> float | None:
    """A tick's time ``k * dt`` as the decimal it stands for: ``k`` times the sample time as
    written (its shortest decimal), rounded once, so that the summary says ``4.786`` (2393
    ticks of 0.002 s), not the ``4.7860000000000005`` of the floating-point product."""
    from fractions import Fraction

    return None if t is None else float(Fraction(repr(dt)) * round(t / dt))


def _simulate_lines(summary: dict[str, Any], built) -> str:
    """``simulate``'s report for a person: the outcome, the peak inputs, the peak travel."""
    if summary["open_loop"]:
        how = "open loop"
    elif summary["settled"]:
        how = f"settled at {summary['settle_time']:g} s"
    else:
        how = "not settled"
    if summary["diverged"]:
        how += f", diverged at {summary['diverged_at']:g} s"
    lines = [f"{summary['model']}: {how} in {summary['duration']:g} s"]
    lines.append(
        "  peak input: " + ", ".join(f"{k} {v:.4g}" for k, v in summary["peak_input"].items())
    )
    if "peak_travel" in summary:
        lines.append(
            "  peak travel: " + ", ".join(f"{k} {v:.4g}" for k, v in summary["peak_travel"].items())
        )
    for k, v in summary.get("tracking", {}).items():
        lines.append(f"  tracking {k}: RMS error {v['rms']:.4g}, peak {v['max']:.4g}")
    return "\n".join(lines)


def _check_animate(built) -> None:
    """``--animate``: refused (exit 2, before anything runs) for a model without geometry."""
    from .sim.animation import check_drawable

    try:
        check_drawable(built)
    except ModelError as exc:
        raise ModelError(exc.file, exc.line, exc.key, f"--animate: {exc.message}") from None


def _animate(args: argparse.Namespace, built, trace, title: str, stem: Path) -> None:
    """``--animate``: the GIF and the HTML player of ``trace`` beside the run's other files."""
    from .sim.animation import animate

    animate(built, trace, title, stem.with_suffix(".gif"), stem.with_suffix(".html"))
    _human(args, f"wrote {stem}.{{gif,html}}")


def _references(built, run):
    from .sim.tracking import reference_traces

    return reference_traces(built, run)


def _periodic(built):
    from .control.laws import periodic_coordinates

    return periodic_coordinates(built.derived)


def cmd_firmware(args: argparse.Namespace) -> int:
    _check_duration(args.duration)
    if not (0 <= args.noise_counts <= bounds.MAX_NOISE_COUNTS):
        raise _argument(
            "--noise-counts",
            f"{args.noise_counts:g}: must be from 0 to {bounds.MAX_NOISE_COUNTS:g}",
        )
    _check_folder(args.out)
    from .firmware.toolchain import target_problem

    if (why := target_problem(args.target)) is not None:
        raise UsageError(f"--target {args.target}: {why}")
    from .firmware.run import run_firmware

    built = _build(args)
    if args.animate:
        _check_animate(built)
    from .sim.simulate import initial_state

    _warn_outside_balance(built, initial_state(built, _x0(built, args.x0)))
    result = run_firmware(
        built,
        args.target,
        args.duration,
        args.out,
        _x0(built, args.x0),
        noise_counts=args.noise_counts,
        delay_ticks=args.delay_ticks,
    )
    from .sim.plotting import Trace, plot_run

    stem = result.csv.with_suffix("")
    _warn_beyond_travel(built, result.x)
    trace = Trace(result.t, result.x, result.u, result.mode, xhat=result.xhat)
    plot_run(built, trace, _firmware_title(result.summary), stem.with_suffix(".png"))
    _human(args, _firmware_title(result.summary))
    _human(args, f"wrote {stem}.{{csv,json,png}} (build in {result.build_dir}/)")
    if args.animate:
        _animate(args, built, trace, _firmware_title(result.summary), stem)
    _json_out(args, stem.with_suffix(".json"))
    return 0


def _firmware_title(summary: dict) -> str:
    """The title of a firmware run's plot: model, target, and whether and when it settled."""
    settled = summary["settle_time"] if summary["settled"] else None
    how = "not settled" if settled is None else f"settled at {settled:.2f} s"
    return f"{summary['model']} firmware on {summary['target']} ({summary['scalar']}): {how}"


def _check_monte_carlo(args: argparse.Namespace) -> None:
    """The Monte Carlo options: a count >= 0, a span in (0, 1), of the own protocol only, and
    ``--monte-carlo-only`` with plants and without ``--steps``."""
    given = {
        "--monte-carlo": args.monte_carlo is not None,
        "--monte-carlo-span": args.monte_carlo_span is not None,
        "--monte-carlo-only": args.monte_carlo_only,
    }
    if args.protocol == "realaigym" and any(given.values()):
        option = next(o for o, v in given.items() if v)
        raise _argument(option, "the Monte Carlo is of the own protocol, not --protocol realaigym")
    _check_count("--monte-carlo", args.monte_carlo, 0, bounds.MAX_PLANTS)
    span = args.monte_carlo_span
    if span is not None and not (0 < span < 1):
        raise _argument("--monte-carlo-span", f"{span:g}: must be above 0 and below 1")
    if args.monte_carlo_only and args.monte_carlo == 0:
        raise _argument("--monte-carlo-only", "needs plants: not with --monte-carlo 0")
    if args.monte_carlo_only and args.steps is not None:
        raise _argument("--steps", "the swept criteria do not run with --monte-carlo-only")


def cmd_robustness(args: argparse.Namespace) -> int:
    _check_count("--steps", args.steps, bounds.MIN_STEPS, bounds.MAX_STEPS)
    _check_count("--jobs", args.jobs, 1, bounds.MAX_JOBS)
    _check_monte_carlo(args)
    _check_folder(args.out)
    from .sim import criteria, margins, realaigym, realaigym_report, robustness

    theirs = args.protocol == "realaigym"
    default = realaigym.STEPS if theirs else robustness.DEFAULT_STEPS
    steps = default if args.steps is None else args.steps
    plants = criteria.MONTE_CARLO_PLANTS if args.monte_carlo is None else args.monte_carlo
    span = criteria.MONTE_CARLO_SPAN if args.monte_carlo_span is None else args.monte_carlo_span
    built = _build(args)
    if built.design is None:
        raise built.spec.source.error("control.balance", "robustness needs a balance design")
    # the command line that reproduces the report (--jobs does not change it: runs are seeded)
    command = "modelgen robustness " + " ".join(
        [str(args.model)]
        + (["--protocol", "realaigym"] if theirs else [])
        + (["--steps", str(steps)] if steps != default else [])
        + (["--monte-carlo", str(plants)] if plants != criteria.MONTE_CARLO_PLANTS else [])
        + (["--monte-carlo-span", f"{span:g}"] if span != criteria.MONTE_CARLO_SPAN else [])
        + (["--monte-carlo-only"] if args.monte_carlo_only else [])
        + ["--out", str(args.out)]
    )
    out = Path(args.out)
    if theirs:
        rep = realaigym.run_protocol(built, steps, args.jobs, progress=not args.quiet)
        realaigym_report.write_report(rep, command, out)
        _human(args, realaigym_report.table(rep))
        _human(args, f"wrote {out}/realaigym.{{json,md}}")
        _json_out(args, out / "realaigym.json")
        return 0
    mc = criteria.MonteCarlo(plants, span) if plants else None
    results = robustness.report(
        built,
        steps,
        args.jobs,
        progress=not args.quiet,
        monte_carlo=mc,
        swept=not args.monte_carlo_only,
    )
    check = margins.margin_check(built)
    robustness.write_report(results, command, out, check)
    for r in results:
        _human(args, r.table())
    if check is not None:
        _human(args, check.table())
    if args.monte_carlo_only:
        _human(args, f"wrote {out}/robustness.{{json,md}}")
    else:
        pngs = ", robustness_estimator.png" if len(results) > 1 else ""
        _human(args, f"wrote {out}/robustness.{{json,md,png}}{pngs}")
    _json_out(args, out / "robustness.json")
    return 0


# The parsers are declared here and the modules behind them imported only when their command
# runs, so that `modelgen --help` or a bad argument answers without loading numpy/scipy/control.
def _executor(args: argparse.Namespace):
    """Where the sweeps' runs go: ``--scheduler`` (a Dask cluster, over TLS for ``tls://``) or
    ``--jobs`` local processes."""
    import os

    from .sim.executors import DaskCluster, LocalProcesses

    if args.scheduler is not None:
        require("tune", f"modelgen {args.command} --scheduler", ("distributed",))
    security = _security(args)
    if args.scheduler is None:
        return LocalProcesses(args.jobs or os.cpu_count() or 1, args.task_timeout)
    try:
        return DaskCluster.connect(args.scheduler, security, task_timeout=args.task_timeout)
    except (OSError, TimeoutError) as exc:
        raise UsageError(f"--scheduler {args.scheduler}: cannot reach it: {exc}") from None


#: the TLS options: option, its attribute, the ``distributed.Security`` field it sets
_TLS = (
    ("--tls-ca-file", "tls_ca_file", "tls_ca_file"),
    ("--tls-cert", "tls_cert", "tls_client_cert"),
    ("--tls-key", "tls_key", "tls_client_key"),
)


def _security(args: argparse.Namespace):
    """The ``distributed.Security`` of a ``tls://`` ``--scheduler``: the ``--tls-*`` options,
    else Dask's own configuration (``distributed.comm.tls.*``); ``None`` for ``tcp://``."""
    given = {field: getattr(args, attr) for _, attr, field in _TLS if getattr(args, attr)}
    if args.scheduler is None or not args.scheduler.startswith("tls://"):
        for option, attr, _ in _TLS:
            if getattr(args, attr):
                raise _argument(option, "only with a tls:// --scheduler")
        return None
    for option, attr, _ in _TLS:
        if getattr(args, attr) and not Path(getattr(args, attr)).is_file():
            raise _argument(option, f"{getattr(args, attr)}: no such file")
    from distributed import Security

    security = Security(require_encryption=True, **given)
    missing = [o for o, _, f in _TLS[:2] if not getattr(security, f)]
    if missing:
        raise _argument(
            "--scheduler",
            f"{args.scheduler}: a tls:// scheduler needs " + " and ".join(missing) + " (or "
            "Dask's distributed.comm.tls.ca-file and distributed.comm.tls.client.cert)",
        )
    return security


def cmd_tune(args: argparse.Namespace) -> int:
    _check_count("--trials", args.trials, 1, bounds.MAX_TRIALS)
    _check_count("--steps", args.steps, bounds.MIN_STEPS, bounds.MAX_STEPS)
    _check_count("--jobs", args.jobs, 1, bounds.MAX_JOBS)
    _check_count("--seed", args.seed, 0, bounds.MAX_SEED)
    if args.scheduler is not None and args.jobs is not None:
        raise _argument("--jobs", "give --jobs or --scheduler, not both")
    if args.scheduler is not None and not args.scheduler.startswith(("tcp://", "tls://")):
        raise _argument(
            "--scheduler", f"{args.scheduler}: expected tcp://HOST:PORT or tls://HOST:PORT"
        )
    if not (0 < args.task_timeout <= MAX_TASK_TIMEOUT):
        raise _argument(
            "--task-timeout", f"{args.task_timeout:g}: must be within 0..{MAX_TASK_TIMEOUT:g} s"
        )
    _check_folder(args.out)
    _check_folder(args.plans, "--plans", write=False)
    from .model.load import read_model_text
    from .sim.robustness import DEFAULT_STEPS
    from .tune import report
    from .tune.search import SearchExists, SearchRunning, TuneSettings, check_installed, run_search

    check_installed()  # without the tune extra, nothing starts

    settings = TuneSettings(
        trials=args.trials,
        steps=DEFAULT_STEPS if args.steps is None else args.steps,
        seed=args.seed,
        resume=args.resume,
        protocol=args.protocol,
    )
    from .model.load import load_text

    text = read_model_text(args.model)
    name = load_text(text, str(args.model)).name  # a bad file (or tune section): nothing starts
    out = Path(args.out)
    command = " ".join(
        ["modelgen tune", str(args.model), "--trials", str(args.trials), "--out", str(args.out)]
        + (["--steps", str(settings.steps)] if settings.steps != DEFAULT_STEPS else [])
        + (["--seed", str(settings.seed)] if settings.seed != TUNING_SEED else [])
        + (["--protocol", settings.protocol] if settings.protocol != "own" else [])
    )
    from tqdm import tqdm

    plans = _plan_store(args.plans, say=lambda line: tqdm.write(line, file=sys.stderr))
    executor = _executor(args)  # a cluster that cannot be reached: nothing starts
    bar = tqdm(total=args.trials, desc="tune", unit="trial", file=sys.stderr, disable=args.quiet)

    def on_trial(trial, best) -> None:
        bar.update()
        bar.set_postfix_str(f"best {best.score:.3f} (trial {best.number})")

    try:
        trials = run_search(Path(args.model), out, settings, executor, on_trial, plans)
    except SearchExists as exc:
        raise UsageError(
            f"{exc}: already holds this search; continue it with --resume or choose another --out"
        ) from None
    except SearchRunning as exc:
        raise UsageError(
            f"{exc}: another search is running on it (one search per store at a time)"
        ) from None
    finally:
        bar.close()
        executor.close()
    paths = report.write(trials, text, name, command, out)
    best = report.best_trial(trials)
    _human(
        args,
        f"best: trial {best.number}, score {best.score:.3f} "
        + ", ".join(f"{k} {v:.3f}" for k, v in best.means.items()),
    )
    for key, value in best.values.items():
        _human(args, f"  {key} = {value:.4g}")
    _human(args, "wrote " + ", ".join(str(p) for p in paths) + f" (trials in {out}/tune.db)")
    _json_out(args, out / "tune.json")
    return 0


def cmd_import(args: argparse.Namespace) -> int:
    """``modelgen import urdf|realaigym``: another format into a model file (docs/importers.md);
    the model is read whole and its balance derived before anything is written (the planned
    swing-up is left to ``derive``)."""
    from .importers import import_realaigym, import_urdf
    from .importers.writer import without_swingup
    from .model.load import load_text
    from .pipeline import build_text

    for option, value in (
        ("--limit", getattr(args, "limit", None)),
        ("--torque-limit", getattr(args, "torque_limit", None)),
    ):
        if value is not None and not (0 < value <= bounds.MAX_MAGNITUDE):
            raise _argument(
                option, f"{value:g}: must be above 0 and at most {bounds.MAX_MAGNITUDE:g}"
            )
    if args.format == "urdf":
        text = import_urdf(
            args.source, actuated=args.actuated or None, control=args.control, limit=args.limit
        )
    else:
        command = f"modelgen import realaigym {args.source} --robot {args.robot}"
        if args.torque_limit is not None:
            command += f" --torque-limit {args.torque_limit:g}"
        if args.control != CONTROL_DEFAULT:
            command += f" --control {args.control}"
        if args.output:
            command += f" -o {args.output}"
        text = import_realaigym(
            args.source, args.robot, args.torque_limit, command=command, control=args.control
        )
    where = args.output or "<imported model>"
    load_text(text, where)
    build_text(without_swingup(text), where)
    if args.output:
        out = Path(args.output)
        if out.is_dir():
            raise _argument("-o", f"{args.output} is a directory")
        write_file(out, text)
        print(f"wrote {out}")
    else:
        sys.stdout.write(text)
    for line in text.splitlines():
        if line.lstrip().startswith("# note: "):
            print("note: " + line.lstrip()[len("# note: ") :], file=sys.stderr)
    return 0


def cmd_trajopt(args: argparse.Namespace) -> int:
    import dataclasses
    import json

    from .control.trajectory import PlanRefused, Trajectory
    from .control.trajectory_law import plan
    from .model.load import read_model_text
    from .model.spec import TrajectoryRequest
    from .pipeline import build_unplanned, law_check, plan_ends

    if args.horizon is not None and not (0 < args.horizon <= bounds.MAX_HORIZON):
        raise _argument(
            "--horizon", f"{args.horizon:g}: must be above 0 and at most {bounds.MAX_HORIZON:g} s"
        )
    _check_count("--knots", args.knots, bounds.MIN_KNOTS, bounds.MAX_KNOTS)
    _check_folder(args.out)
    built = build_unplanned(read_model_text(args.model), args.model)  # planned once, below
    sw = built.spec.control.swingup
    own = sw is not None and sw.trajectory is not None
    request = (sw.trajectory if sw is not None else None) or TrajectoryRequest()
    request = dataclasses.replace(
        request,
        horizon=request.horizon if args.horizon is None else args.horizon,
        knots=request.knots if args.knots is None else args.knots,
    )
    check = law_check(built, request) if own and built.design is not None else None
    refused: PlanRefused | None = None
    traj: Trajectory | None = None
    try:
        traj = plan(built, request, lambda line: _human(args, line), check, plan_ends(built))
    except PlanRefused as exc:
        refused, traj = exc, exc.best
    name = built.spec.name
    out = Path(args.out)
    files = _write_trajopt(out, name, built, traj, refused, json)
    if traj is not None:
        _human(args, _trajopt_lines(built, traj))
    _human(args, f"  wrote {' and '.join(str(f) for f in files)}")
    _json_out(args, files[0])
    if refused is not None:
        raise refused
    return 0


def _write_trajopt(out: Path, name: str, built, traj, refused, json) -> list[Path]:
    """``trajopt``'s JSON (the best attempt's trajectory and why it was refused, or null) and,
    when an attempt converged, its PNG; the paths written."""
    states = [str(s) for s in built.derived.states]
    inputs = list(built.spec.inputs)
    data: dict[str, Any] = {"model": name}
    if traj is not None:
        data.update(traj.to_json(states, inputs))
    data["refused"] = None if refused is None else refused.format()
    path = out / f"{name}_trajectory.json"
    write_file(path, json.dumps(data, indent=1) + "\n")
    files = [path]
    if traj is not None:
        from .sim.plotting import save, trajectory_figure

        files.append(save(trajectory_figure(built, traj), out / f"{name}_trajectory.png"))
    return files


def _trajopt_lines(built, traj) -> str:
    """``trajopt``'s summary of a trajectory: duration, attempts, peaks, replay errors."""
    import numpy as np

    states = [str(s) for s in built.derived.states]
    inputs = list(built.spec.inputs)
    name = built.spec.name
    peak = ", ".join(
        f"{n} {float(np.max(np.abs(traj.u_closed[:, j]))):.4g}" for j, n in enumerate(inputs)
    )
    res = traj.resolution
    lines = [
        f"{name}: swing-up in {traj.duration:.3f} s at {res['knots']} knots over "
        f"{res['horizon']:g} s, solved in {traj.solve_time:.2f} s",
        f"  attempts: {traj.summary()}",
        f"  peak input (closed loop): {peak}",
    ]
    speeds = ", ".join(
        f"{v} {float(np.max(np.abs(traj.x[:, states.index(v)]))):.3g}"
        for v in built.spec.velocities  # by name: state_order may place them anywhere
    )
    lines.append(f"  peak speed (planned, at the knots): {speeds}")
    lines.append(
        f"  replay error: open loop {traj.open_loop_error:.3g}, TVLQR {traj.closed_loop_error:.3g}"
        f" (tolerance {traj.tolerance:g})"
    )
    return "\n".join(lines)


COMMANDS: dict[str, Callable[[argparse.Namespace], int]] = {
    "derive": cmd_derive,
    "simulate": cmd_simulate,
    "firmware": cmd_firmware,
    "robustness": cmd_robustness,
    "tune": cmd_tune,
    "import": cmd_import,
    "trajopt": cmd_trajopt,
}


#: the robustness protocols a sweep or a search can be scored by
PROTOCOLS = ("own", "realaigym")


def _add_protocol(parser: argparse.ArgumentParser, what: str) -> None:
    parser.add_argument(
        "--protocol", choices=PROTOCOLS, default="own", help=f"{what} (default: %(default)s)"
    )


#: what of ``control`` an import writes, by default
CONTROL_DEFAULT = "trajectory"


def _add_control(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--control",
        choices=("trajectory", "balance", "none"),
        default=CONTROL_DEFAULT,
        help="trajectory: sample time, limits, balance at upright and the planned swing-up; "
        "balance: without the swing-up; none: the limits only (default: %(default)s)",
    )


def _add_plans(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--plans",
        default=DERIVE_OUT,
        metavar="DIR",
        help="a derive output folder: a law trajectory's planned swing-up is reused from "
        "DIR/<name>/<name>_trajectory.json, else from the plan cache, while it solves the "
        "same problem, else planned and saved to the cache (docs/cli.md) (default: %(default)s)",
    )


def _add_animate(parser: argparse.ArgumentParser, files: str) -> None:
    parser.add_argument(
        "--animate",
        action="store_true",
        help=f"also write {files}: the mechanism drawn from the model's bodies, as a GIF and "
        "a self-contained HTML player (default: off)",
    )


def _add_json(parser: argparse.ArgumentParser, document: str) -> None:
    parser.add_argument(
        "--json",
        action="store_true",
        help=f"print {document} on stdout, and nothing else there: the report for a person goes "
        "to stderr with the notes and the progress (default: off, the report on stdout)",
    )


def make_parser() -> argparse.ArgumentParser:
    """The ``modelgen`` parser: every option's help ends with its default."""
    debug_help = "print the traceback above the error line (default: off)"
    # --debug is also taken after the command; not given there, the global one's value stands
    debug = _Parser(add_help=False)
    debug.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help=debug_help)
    p = _Parser(prog="modelgen", description=DESCRIPTION)
    p.add_argument("--version", action=_Version, help="print modelgen's version and exit")
    p.add_argument("--debug", action="store_true", help=debug_help)
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    d = sub.add_parser("derive", help="derive, analyse, design and generate C", parents=[debug])
    d.add_argument("model", help="the model file (YAML)")
    _add_plans(d)
    d.add_argument(
        "--out",
        default=DERIVE_OUT,
        help="output folder; the files go to OUT/<name>/, the planned swing-up of a law "
        "trajectory among them, reused from there while its problem is unchanged "
        "(default: %(default)s)",
    )
    d.add_argument(
        "--scalar",
        choices=("double", "float"),
        default="double",
        help="C type of the generated code's reals (default: %(default)s)",
    )
    d.add_argument(
        "--parameters",
        choices=bounds.PARAMETER_MODES,
        default=None,
        help="literal: every number printed into the C; runtime: the physical parameters, "
        "gains, limits, law constants and noise matrices in a <name>_params struct the "
        "functions read (default: the model's codegen.parameters, else literal)",
    )
    d.add_argument(
        "--templates",
        default=None,
        metavar="DIR",
        help="a folder of customised copies of the shipped *.j2 templates, used in "
        "their place; they are Jinja2 code run with your rights: only use templates you "
        "trust (default: the shipped templates only)",
    )
    _add_json(d, "OUT/<name>/analysis.json")
    s = sub.add_parser(
        "simulate", help="closed-loop run of the generated controller", parents=[debug]
    )
    s.add_argument("model", help="the model file (YAML)")
    _add_plans(s)
    s.add_argument(
        "--x0",
        nargs="*",
        default=[],
        metavar="NAME=VALUE",
        help="initial state entries (default: the down equilibrium)",
    )
    s.add_argument(
        "--duration",
        type=_number("--duration"),
        default=SIMULATE_DURATION,
        help="seconds to run (default: %(default)s)",
    )
    s.add_argument(
        "--out",
        default="simulation",
        help="output folder of OUT/<name>_simulation.{csv,json,png} (default: %(default)s)",
    )
    s.add_argument(
        "--open-loop",
        action="store_true",
        help="u = 0: show the equilibria (default: off, the closed loop)",
    )
    s.add_argument(
        "--estimator",
        action="store_true",
        help="run the generated estimator in the loop on the model's encoders, as the firmware "
        "does: the controller gets the estimate, drawn beside the true state and written as "
        "<state>_hat columns (needs control.sample_time) (default: off, the true state)",
    )
    _add_animate(s, "OUT/<name>_simulation.{gif,html}")
    _add_json(s, "the summary JSON (OUT/<name>_simulation.json)")
    f = sub.add_parser(
        "firmware",
        help="run the generated controller in the firmware loop on "
        "the host or an emulated Cortex-M4F",
        parents=[debug],
    )
    f.add_argument("model", help="the model file (YAML)")
    _add_plans(f)
    f.add_argument(
        "--target",
        required=True,
        choices=("host", "cortex-m4f"),
        help="where the firmware runs: host (gcc) or cortex-m4f (arm-none-eabi-gcc, "
        "QEMU mps2-an386) (required, no default)",
    )
    f.add_argument(
        "--duration",
        type=_number("--duration"),
        default=FIRMWARE_DURATION,
        help="seconds to run; the default is long enough for every shipped model "
        "with a swing-up to swing up from down, settle and hold the 3 s the "
        "summary's settled flag asks (default: %(default)s)",
    )
    f.add_argument(
        "--out",
        default="firmware",
        help="output folder of OUT/<name>_firmware.{csv,json,png} and the build in "
        "OUT/build-<target>/ (default: %(default)s)",
    )
    f.add_argument(
        "--x0",
        nargs="*",
        default=[],
        metavar="NAME=VALUE",
        help="initial state entries (default: the down equilibrium)",
    )
    f.add_argument(
        "--noise-counts",
        type=_number("--noise-counts"),
        default=0.0,
        help="encoder noise of the simulated HAL, std-dev in counts, >= 0 (default: %(default)s)",
    )
    f.add_argument(
        "--delay-ticks",
        type=int,
        choices=(0, 1),
        default=0,
        help="actuator delay of the simulated HAL in ticks (the firmware "
        "compensates it) (default: %(default)s)",
    )
    _add_animate(f, "OUT/<name>_firmware.{gif,html}")
    _add_json(f, "the summary JSON (OUT/<name>_firmware.json)")
    r = sub.add_parser(
        "robustness",
        help="success of the controller under model error, noise, lag and delay",
        parents=[debug],
    )
    r.add_argument("model", help="the model file (YAML)")
    _add_plans(r)
    r.add_argument("--out", default="robustness", help="output folder (default: %(default)s)")
    r.add_argument(
        "--jobs",
        type=_whole("--jobs"),
        default=None,
        help="processes, at least 1 (default: all cores)",
    )
    r.add_argument(
        "--steps",
        type=_whole("--steps"),
        default=None,
        help="values per criterion, at least 2 (default: 21)",
    )
    r.add_argument(
        "--monte-carlo",
        type=_whole("--monte-carlo"),
        default=None,
        metavar="N",
        help="random plants of the Monte Carlo criterion, run beside the swept criteria: each "
        "plant with every swept parameter drawn at once, uniformly within +-SPAN of nominal, "
        "from a fixed seed; 0: none (default: 200)",
    )
    r.add_argument(
        "--monte-carlo-span",
        type=_number("--monte-carlo-span"),
        default=None,
        metavar="SPAN",
        help="half-width of the Monte Carlo's draw relative to nominal, above 0 and below 1: "
        "0.1 draws within +-10 %% (default: 0.1)",
    )
    r.add_argument(
        "--monte-carlo-only",
        action="store_true",
        help="run the Monte Carlo criterion alone, without the swept criteria; writes no PNG "
        "(default: off)",
    )
    r.add_argument("--quiet", action="store_true", help="no progress bar (default: off)")
    _add_protocol(
        r, "own criteria, or the RealAIGym v2 robustness protocol as published (docs/realaigym.md)"
    )
    _add_json(r, "OUT/robustness.json (OUT/realaigym.json with --protocol realaigym)")
    t = sub.add_parser(
        "tune",
        help="search the model's design numbers for the best robustness score",
        parents=[debug],
    )
    t.add_argument("model", help="the model file (YAML), with an optional tune section")
    _add_plans(t)
    t.add_argument(
        "--trials",
        type=_whole("--trials"),
        default=20,
        help="finished trials wanted in the store, at least 1 (default: %(default)s)",
    )
    t.add_argument("--out", default="tune", help="output folder (default: %(default)s)")
    t.add_argument(
        "--steps",
        type=_whole("--steps"),
        default=None,
        help="values per criterion in each sweep, at least 2 (default: 21)",
    )
    t.add_argument(
        "--jobs",
        type=_whole("--jobs"),
        default=None,
        help="local processes for the sweeps' runs, at least 1 (default: all cores)",
    )
    t.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="a Dask scheduler, tcp://HOST:PORT or tls://HOST:PORT, whose workers run the sweeps "
        "(default: none, local processes)",
    )
    for option, what in (
        ("--tls-ca-file", "the CA certificate (PEM) that signed the cluster's certificates"),
        ("--tls-cert", "this client's certificate (PEM, the key in it or in --tls-key)"),
        ("--tls-key", "this client's private key (PEM)"),
    ):
        t.add_argument(
            option,
            default=None,
            metavar="FILE",
            help=f"with a tls:// --scheduler: {what} (default: Dask's distributed.comm.tls "
            "configuration)",
        )
    t.add_argument(
        "--task-timeout",
        type=_number("--task-timeout"),
        default=TASK_TIMEOUT,
        metavar="SECONDS",
        help="seconds a Dask task of 8 runs may take before its worker is restarted (local "
        "processes: a result may take before the pool is restarted), "
        f"{TASK_RETRIES} times at most, then the trial scores 0 (default: %(default)g)",
    )
    t.add_argument(
        "--resume",
        action="store_true",
        help="continue the search stored in --out (default: off; a stored search is refused)",
    )
    t.add_argument(
        "--seed",
        type=_whole("--seed"),
        default=TUNING_SEED,
        help="first noise seed of the sweeps and the sampler's seed (default: %(default)s; the "
        "reported sweeps use 1)",
    )
    _add_protocol(
        t, "the score: the own robustness sweep (both configurations) or the RealAIGym v2 protocol"
    )
    t.add_argument("--quiet", action="store_true", help="no progress bar (default: off)")
    _add_json(t, "OUT/tune.json")
    i = sub.add_parser(
        "import",
        help="turn a URDF or a RealAIGym parameter file into a model file",
        parents=[debug],
    )
    isub = i.add_subparsers(dest="format", required=True, parser_class=_Parser)
    iu = isub.add_parser("urdf", help="a serial-chain URDF (bodies form)", parents=[debug])
    iu.add_argument("source", metavar="ROBOT.urdf", help="the URDF file")
    iu.add_argument(
        "--actuated",
        nargs="+",
        metavar="JOINT",
        help="the joints that get an input (default: the joints of its <transmission>s)",
    )
    iu.add_argument(
        "--limit",
        type=_number("--limit"),
        metavar="N",
        help="N m (N for a prismatic joint) on every actuated joint without <limit effort> "
        "(default: none)",
    )
    _add_control(iu)
    iu.add_argument("-o", "--output", metavar="MODEL.yaml", help="write here (default: stdout)")
    ir = isub.add_parser(
        "realaigym", help="a RealAIGym model_parameters.yml (their conventions)", parents=[debug]
    )
    ir.add_argument(
        "source",
        metavar="model_parameters.yml",
        help="the parameter file, or a folder holding model_parameters.yml",
    )
    ir.add_argument(
        "--robot",
        required=True,
        choices=["pendubot", "acrobot"],
        help="pendubot: motor at joint 1; acrobot: at joint 2 (required)",
    )
    ir.add_argument(
        "--torque-limit",
        type=_number("--torque-limit"),
        metavar="N",
        help="N m on the actuated joint (default: the file's tl1 or tl2)",
    )
    _add_control(ir)
    ir.add_argument("-o", "--output", metavar="MODEL.yaml", help="write here (default: stdout)")
    tj = sub.add_parser(
        "trajopt", help="plan an optimal swing-up and its TVLQR (docs/trajopt.md)", parents=[debug]
    )
    tj.add_argument("model", help="the model file (YAML)")
    tj.add_argument(
        "--horizon",
        type=_number("--horizon"),
        metavar="S",
        help="longest swing-up in seconds; the final time is free below it (default: the "
        "model's law trajectory horizon, else the planner refines it)",
    )
    tj.add_argument(
        "--knots",
        type=_whole("--knots"),
        metavar="N",
        help="Hermite-Simpson collocation intervals (default: the model's law trajectory "
        "knots, else the planner refines them)",
    )
    tj.add_argument(
        "--out",
        default="trajectory",
        metavar="DIR",
        help="output folder of DIR/<name>_trajectory.{json,png} (default: %(default)s)",
    )
    _add_json(tj, "DIR/<name>_trajectory.json")
    return p


def _os_error(exc: OSError) -> str:
    """``PATH: what`` of a failed system call (``[Errno 20] ...`` without its number)."""
    what = exc.strerror or str(exc)
    paths = [str(f) for f in (exc.filename, exc.filename2) if f is not None]
    return f"{' -> '.join(paths)}: {what}" if paths else what


#: the options that name where a command writes: (attribute, option)
OUTPUT_OPTIONS = (("out", "--out"), ("output", "-o"))


def _cannot_write(exc: CannotWrite, outputs: Sequence[tuple[str | None, str]]) -> str:
    """What failed to be written, named by the output option whose folder holds it (``outputs``:
    (value, option) pairs): ``--out OUT: cannot write[ PATH]: why``; a link on the way:
    ``PATH: why``."""
    if isinstance(exc, LinkRefused):
        return f"{exc.filename}: {exc.strerror}"
    path = Path(os.path.abspath(str(exc.filename)))
    for value, option in outputs:
        given = None if value is None else Path(os.path.abspath(value))
        if given is not None and given.is_relative_to(path):  # the output or a folder above
            return f"{option} {value}: cannot write: {exc.strerror}"
        if given is not None and path.is_relative_to(given):  # a file in it
            return f"{option} {value}: cannot write {exc.filename}: {exc.strerror}"
    return f"{exc.filename}: cannot write: {exc.strerror}"


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line ``argv`` (default: ``sys.argv[1:]``); the exit status (module
    docstring)."""
    debug = False
    args = None
    try:
        args = make_parser().parse_args(argv)
        debug = args.debug
        return COMMANDS[args.command](args)
    except (ModelError, UsageError) as exc:
        return _failed(exc.format(), 2, debug)
    except CannotWrite as exc:
        given = [(getattr(args, attr, None), option) for attr, option in OUTPUT_OPTIONS]
        return _failed(f"error: {_cannot_write(exc, given)}", 2, debug)
    except OSError as exc:
        if exc.errno is None:  # raised by code, not a failed system call
            return _internal(exc, debug)
        return _failed(f"error: {_os_error(exc)}", 2, debug)
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # noqa: BLE001 - last line of defence: one line, exit 1
        return _internal(exc, debug)


def _failed(line: str, status: int, debug: bool) -> int:
    if debug:
        traceback.print_exc()
    print(line, file=sys.stderr)
    return status


def _internal(exc: BaseException, debug: bool) -> int:
    message = " ".join(str(exc).split())
    hint = "" if debug else " (run with --debug for the traceback)"
    return _failed(f"error: internal error: {type(exc).__name__}: {message}{hint}", 1, debug)


if __name__ == "__main__":
    sys.exit(main())
