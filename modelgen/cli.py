"""The ``modelgen`` command line (docs/cli.md).

Exit status: 0 done; 2 the user's to fix, as one ``error: ...`` line on stderr: a bad model or
bad arguments (``error: FILE:LINE: KEY: ...``, nothing written), or a problem of the machine or
the paths (a missing tool, a build that fails or does not finish, a path that cannot be
written); 1 an internal error (a bug of modelgen), one ``error: internal error: ...`` line, with
the traceback only under ``--debug``; 130 interrupted.

Only the arguments and their checks live here: each command reads its options, checks them
(a number's range once for every command, by its type: :func:`_number`, :func:`_whole`,
:func:`_check_ranges`; the options that go together by the command) and calls the steps of the
stage the work belongs to. Every default
an option shows is a constant of that stage (``modelgen.sim.DEFAULT_STEPS``, ...), which its
help text reads. The modules behind a command are imported only when it runs, so that
``modelgen --help`` or a bad argument answers fast.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import traceback
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn

from . import codegen, firmware, sim, tune
from .errors import ModelError, UsageError
from .extras import require
from .files import CannotWrite, LinkRefused, check_writable, write_file, write_folder
from .model import bounds

if TYPE_CHECKING:
    import numpy as np
    from distributed import Security

    from .control.plans import PlanStore
    from .pipeline import Built
    from .sim.executors import Executor
    from .sim.plotting import Trace

#: ``modelgen derive --out``, and the derive output folder whose plans the commands reuse
DERIVE_OUT = "generated"
#: ``modelgen --help``'s description (plain text: help shows no markup)
DESCRIPTION = (
    "modelgen: from a YAML model of an underactuated pendulum to its equations, analysis, "
    "controller design and generated C, simulated and verified (docs/cli.md)."
)
#: what of ``control`` an import writes, by default (the importers' own default is a balance)
CONTROL_DEFAULT = "trajectory"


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

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: str | Sequence[Any] | None,
        option_string: str | None = None,
    ) -> None:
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


class _Ranged:
    """The argparse type of a number option and its range, checked once the command line is
    read (:func:`_check_ranges`): the parser reads the number, the range is the command's.

    ``low`` to ``high``, ``above``: strictly above ``low``, ``below``: strictly below
    ``high``; a refusal is one ``error: <command line>:0: OPTION: ...`` line naming the range
    (NaN is never within). The bounds are :mod:`modelgen.model.bounds`'."""

    def __init__(
        self,
        option: str,
        read: Callable[[str, str], float],
        low: float,
        high: float,
        *,
        above: bool = False,
        below: bool = False,
        unit: str = "",
    ) -> None:
        self.option, self.read, self.low, self.high = option, read, low, high
        self.above, self.below, self.unit = above, below, unit
        self.__name__ = "whole number" if read is _read_whole else "number"

    def __call__(self, text: str) -> float:
        return self.read(self.option, text)

    def check(self, value: float) -> None:
        """Refuse ``value`` outside the range."""
        low, high = self.low, self.high
        if (low < value if self.above else low <= value) and (
            value < high if self.below else value <= high
        ):
            return
        if isinstance(value, int):  # a whole number, both ends taken
            raise _argument(self.option, f"{value}: must be from {low} to {high}")
        if not (self.above or self.below):
            raise _argument(self.option, f"{value:g}: must be from {low:g} to {high:g}{self.unit}")
        lower = f"above {low:g}" if self.above else f"from {low:g}"
        upper = f"below {high:g}" if self.below else f"at most {high:g}"
        raise _argument(self.option, f"{value:g}: must be {lower} and {upper}{self.unit}")


def _number(
    option: str,
    low: float,
    high: float,
    *,
    above: bool = False,
    below: bool = False,
    unit: str = "",
) -> _Ranged:
    """The type of ``option``'s number from ``low`` to ``high`` (:class:`_Ranged`): a decimal,
    or a constant expression of the model language (``pi/2``, ``2*pi/3``, ``1e-3``), read by
    the model file's safe reader (never evaluated as Python)."""
    return _Ranged(option, _read_number, low, high, above=above, below=below, unit=unit)


def _whole(option: str, low: int, high: int) -> _Ranged:
    """The type of ``option``'s whole number from ``low`` to ``high``: digits, or a constant
    expression whose value is whole (``2*10``, ``1e3``), read as :func:`_number` reads a real."""
    return _Ranged(option, _read_whole, low, high)


def _check_ranges(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """Every number option of the command that runs within its range: the one check of them
    all, before the command starts."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            _check_ranges(action.choices[getattr(args, action.dest)], args)
        elif isinstance(action.type, _Ranged) and getattr(args, action.dest, None) is not None:
            action.type.check(getattr(args, action.dest))


def _read_whole(option: str, text: str) -> int:
    try:
        return int(text)
    except ValueError:
        pass
    value = _read_number(option, text)
    if not (math.isfinite(value) and value.is_integer()):
        raise _argument(option, f"{text!r} is not a whole number")
    return int(value)


def _read_number(option: str, text: str) -> float:
    try:
        return float(text)  # a decimal (nan and inf too: the range refuses them)
    except ValueError:
        pass
    from .model.expr import parse_number

    return parse_number(text.strip(), file="<command line>", line=0, key=option)


#: an option a reproducing command line gives whatever its value (:func:`_command_line`)
ALWAYS = object()


def _command_line(words: Sequence[object], options: Sequence[tuple[str, object, object]]) -> str:
    """The command line that reproduces a report (written into it): ``modelgen`` and
    ``words``, then each ``(option, value, default)`` whose value is not its default
    (``ALWAYS``: given whatever it is); a flag by its name alone, a real in its short form."""
    line = ["modelgen", *map(str, words)]
    for option, value, default in options:
        if default is not ALWAYS and value == default:
            continue
        if value is True:
            line.append(option)
        else:
            line += [option, f"{value:g}" if isinstance(value, float) else str(value)]
    return " ".join(line)


def _plan_store(plans: str, *folders: Path, say: Callable[[str], None] = _say) -> PlanStore:
    """Where a command finds its planned swing-up (docs/cli.md): ``derive`` output folders
    (``folders``, then ``--plans``), then the user's plan cache."""
    from .control.plans import PlanStore, cache_folder

    return PlanStore([*folders, Path(plans)], cache_folder(), say)


def _build(args: argparse.Namespace, *folders: Path) -> Built:
    """``pipeline.build`` of ``args.model`` with its plan found, or planned and kept, by
    :func:`_plan_store`; each step said on stderr."""
    from .pipeline import build

    _check_folder(args.plans, "--plans", write=False)
    store = _plan_store(args.plans, *folders)
    built = build(args.model, store, store.progress)
    store.settle(built)
    return built


def cmd_derive(args: argparse.Namespace) -> int:
    """``modelgen derive``: the model's analysis, report, C and plan into ``OUT/<name>/``."""
    from .codegen.report import summary

    _check_folder(args.out)
    templates = _check_templates(args.templates)
    built = _build(args, Path(args.out))
    for line in built.analysis.warnings:  # the model derives; what looks like a slip
        print(line, file=sys.stderr)
    files = _derive_files(built, args.scalar, templates, args.parameters)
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


def _derive_files(
    built: Built, scalar: str, templates: Path | None, parameters: str | None
) -> dict[str, str]:
    """:func:`~modelgen.codegen.derive.derive_files`, a number without a C literal in
    ``scalar`` refused as ``--scalar``'s (an import failure is an internal error, never "no
    files")."""
    from .codegen.derive import derive_files
    from .codegen.printing import UnprintableNumber

    try:
        return derive_files(built, scalar, templates, parameters)
    except UnprintableNumber as exc:
        raise ModelError(
            built.spec.source.file, 0, "--scalar", f"cannot print the C in {scalar}: {exc}"
        ) from None


def _x0(built: Built, items: list[str]) -> dict[str, float]:
    """``--x0 NAME=VALUE ...``: the initial state's entries by state name."""
    names = [str(s) for s in built.derived.states]
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or key not in names:
            raise _argument(
                "--x0", f"{item!r}: expected NAME=VALUE with NAME one of {', '.join(names)}"
            )
        out[key] = _read_number("--x0", value)
        if not abs(out[key]) <= bounds.MAX_MAGNITUDE:
            raise _argument(
                "--x0", f"{value!r}: must be finite, at most {bounds.MAX_MAGNITUDE:g} in magnitude"
            )
    return out


def cmd_simulate(args: argparse.Namespace) -> int:
    """``modelgen simulate``: a closed-loop (or open-loop) run, its CSV, summary and plot."""
    from .sim.plotting import plot_run
    from .sim.run_report import (
        diverged_warning,
        run_lines,
        run_summary,
        run_title,
        run_trace,
        travel_warnings,
        write_run,
    )
    from .sim.simulate import initial_state, simulate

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
    for line in travel_warnings(built, run.x):
        _say(line)
    if (diverged := diverged_warning(built, run)) is not None:
        _say(diverged)
    summary = run_summary(built, run, x0, args.open_loop)
    stem = Path(args.out) / f"{built.spec.name}_simulation"
    path = write_run(built, run, summary, Path(args.out))
    title = run_title(summary)
    trace = run_trace(built, run, args.open_loop)
    plot_run(built, trace, title, stem.with_suffix(".png"))
    _human(args, run_lines(summary))
    _human(args, f"wrote {stem}.{{csv,json,png}}")
    if args.animate:
        _animate(args, built, trace, title, stem)
    _json_out(args, path)
    return 0


def _warn_outside_balance(built: Built, x0: np.ndarray) -> None:
    """One ``warning:`` line when a model without a swing-up starts outside its balance region
    (an angle more than pi/2 from the balance equilibrium), with the ``--x0`` that starts it
    at the equilibrium's angles."""
    from .sim.simulate import outside_balance

    far = outside_balance(built, x0)
    if not far or built.design is None:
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


def _check_animate(built: Built) -> None:
    """``--animate``: refused (exit 2, before anything runs) for a model without geometry."""
    from .sim.animation import check_drawable

    try:
        check_drawable(built)
    except ModelError as exc:
        raise ModelError(exc.file, exc.line, exc.key, f"--animate: {exc.message}") from None


def _animate(args: argparse.Namespace, built: Built, trace: Trace, title: str, stem: Path) -> None:
    """``--animate``: the GIF and the HTML player of ``trace`` beside the run's other files."""
    from .sim.animation import animate

    animate(built, trace, title, stem.with_suffix(".gif"), stem.with_suffix(".html"))
    _human(args, f"wrote {stem}.{{gif,html}}")


def cmd_firmware(args: argparse.Namespace) -> int:
    """``modelgen firmware``: the generated controller in the firmware loop on ``--target``."""
    _check_folder(args.out)
    templates = _check_templates(args.templates)
    from .firmware.toolchain import target_problem

    if (why := target_problem(args.target)) is not None:
        raise UsageError(f"--target {args.target}: {why}")
    from .firmware.run import run_firmware
    from .firmware.summary import firmware_title, firmware_trace
    from .sim.plotting import plot_run
    from .sim.run_report import travel_warnings
    from .sim.simulate import initial_state

    built = _build(args)
    if args.animate:
        _check_animate(built)
    x0 = _x0(built, args.x0)
    _warn_outside_balance(built, initial_state(built, x0))
    result = run_firmware(
        built,
        args.target,
        args.duration,
        args.out,
        x0,
        noise_counts=args.noise_counts,
        delay_ticks=args.delay_ticks,
        templates=templates,
    )
    stem = result.csv.with_suffix("")
    for line in travel_warnings(built, result.x):
        _say(line)
    trace = firmware_trace(result)
    title = firmware_title(result.summary)
    plot_run(built, trace, title, stem.with_suffix(".png"))
    _human(args, title)
    _human(args, f"wrote {stem}.{{csv,json,png}} (build in {result.build_dir}/)")
    if args.animate:
        _animate(args, built, trace, title, stem)
    _json_out(args, stem.with_suffix(".json"))
    return 0


def _check_monte_carlo(args: argparse.Namespace) -> None:
    """The Monte Carlo options together: of the own protocol only, and ``--monte-carlo-only``
    with plants and without ``--steps`` (each number's range is its type's)."""
    given = {
        "--monte-carlo": args.monte_carlo is not None,
        "--monte-carlo-span": args.monte_carlo_span is not None,
        "--monte-carlo-only": args.monte_carlo_only,
    }
    if args.protocol == "realaigym" and any(given.values()):
        option = next(o for o, v in given.items() if v)
        raise _argument(option, "the Monte Carlo is of the own protocol, not --protocol realaigym")
    if args.monte_carlo_only and args.monte_carlo == 0:
        raise _argument("--monte-carlo-only", "needs plants: not with --monte-carlo 0")
    if args.monte_carlo_only and args.steps is not None:
        raise _argument("--steps", "the swept criteria do not run with --monte-carlo-only")


def cmd_robustness(args: argparse.Namespace) -> int:
    """``modelgen robustness``: the sweep (or the RealAIGym protocol) and its report."""
    _check_monte_carlo(args)
    _check_folder(args.out)
    from .sim import criteria, margins, realaigym, realaigym_report, robustness

    theirs = args.protocol == "realaigym"
    default = sim.REALAIGYM_STEPS if theirs else sim.DEFAULT_STEPS
    steps = default if args.steps is None else args.steps
    plants = sim.MONTE_CARLO_PLANTS if args.monte_carlo is None else args.monte_carlo
    span = sim.MONTE_CARLO_SPAN if args.monte_carlo_span is None else args.monte_carlo_span
    built = _build(args)
    if built.design is None:
        raise built.spec.source.error("control.balance", "robustness needs a balance design")
    # the command line that reproduces the report (--jobs does not change it: runs are seeded)
    command = _command_line(
        ["robustness", args.model],
        [
            ("--protocol", args.protocol, sim.PROTOCOL),
            ("--steps", steps, default),
            ("--monte-carlo", plants, sim.MONTE_CARLO_PLANTS),
            ("--monte-carlo-span", span, sim.MONTE_CARLO_SPAN),
            ("--monte-carlo-only", args.monte_carlo_only, False),
            ("--out", args.out, ALWAYS),
        ],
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


def _executor(args: argparse.Namespace) -> Executor:
    """Where the sweeps' runs go: ``--scheduler`` (a Dask cluster, over TLS for ``tls://``) or
    ``--jobs`` local processes."""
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


def _security(args: argparse.Namespace) -> Security | None:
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


def _check_scheduler(args: argparse.Namespace) -> None:
    """``--scheduler``: a Dask address, instead of ``--jobs``."""
    if args.scheduler is not None and args.jobs is not None:
        raise _argument("--jobs", "give --jobs or --scheduler, not both")
    if args.scheduler is not None and not args.scheduler.startswith(("tcp://", "tls://")):
        raise _argument(
            "--scheduler", f"{args.scheduler}: expected tcp://HOST:PORT or tls://HOST:PORT"
        )


def cmd_tune(args: argparse.Namespace) -> int:
    """``modelgen tune``: the search of the model's design numbers, and its report."""
    _check_scheduler(args)
    _check_folder(args.out)
    _check_folder(args.plans, "--plans", write=False)
    from .model.load import load_text, read_model_text
    from .tune import report
    from .tune.search import SearchExists, SearchRunning, TuneSettings, check_installed, run_search

    check_installed()  # without the tune extra, nothing starts

    settings = TuneSettings(
        trials=args.trials,
        steps=sim.DEFAULT_STEPS if args.steps is None else args.steps,
        seed=args.seed,
        resume=args.resume,
        protocol=args.protocol,
    )
    text = read_model_text(args.model)
    name = load_text(text, str(args.model)).name  # a bad file (or tune section): nothing starts
    out = Path(args.out)
    command = _command_line(
        ["tune", args.model],
        [
            ("--trials", args.trials, ALWAYS),
            ("--out", args.out, ALWAYS),
            ("--steps", settings.steps, sim.DEFAULT_STEPS),
            ("--seed", settings.seed, tune.TUNING_SEED),
            ("--protocol", settings.protocol, sim.PROTOCOL),
        ],
    )
    from tqdm import tqdm

    plans = _plan_store(args.plans, say=lambda line: tqdm.write(line, file=sys.stderr))
    executor = _executor(args)  # a cluster that cannot be reached: nothing starts
    bar = tqdm(total=args.trials, desc="tune", unit="trial", file=sys.stderr, disable=args.quiet)

    def on_trial(trial: object, best: Any) -> None:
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
    _human(args, report.best_lines(report.best_trial(trials)))
    _human(args, "wrote " + ", ".join(str(p) for p in paths) + f" (trials in {out}/tune.db)")
    _json_out(args, out / "tune.json")
    return 0


def cmd_import(args: argparse.Namespace) -> int:
    """``modelgen import urdf|realaigym``: another format into a model file (docs/importers.md);
    the model is read whole and its balance derived before anything is written (the planned
    swing-up is left to ``derive``)."""
    from .importers import import_realaigym, import_urdf
    from .importers.writer import note_lines, without_swingup
    from .model.load import load_text
    from .pipeline import build_text

    if args.format == "urdf":
        text = import_urdf(
            args.source, actuated=args.actuated or None, control=args.control, limit=args.limit
        )
    else:
        command = _command_line(
            ["import", "realaigym", args.source],
            [
                ("--robot", args.robot, ALWAYS),
                ("--torque-limit", args.torque_limit, None),
                ("--control", args.control, CONTROL_DEFAULT),
                ("-o", args.output or None, None),
            ],
        )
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
    for line in note_lines(text):
        print(line, file=sys.stderr)
    return 0


def cmd_trajopt(args: argparse.Namespace) -> int:
    """``modelgen trajopt``: a swing-up planned now, its JSON, PNG and summary."""
    from .model.load import read_model_text
    from .pipeline import build_unplanned
    from .sim.trajopt import plan_swingup, trajopt_lines, write_trajopt

    _check_folder(args.out)
    built = build_unplanned(read_model_text(args.model), args.model)  # planned once, below
    traj, refused = plan_swingup(built, args.horizon, args.knots, lambda line: _human(args, line))
    files = write_trajopt(Path(args.out), built, traj, refused)
    if traj is not None:
        _human(args, trajopt_lines(built, traj))
    _human(args, f"  wrote {' and '.join(str(f) for f in files)}")
    _json_out(args, files[0])
    if refused is not None:
        raise refused
    return 0


COMMANDS: dict[str, Callable[[argparse.Namespace], int]] = {
    "derive": cmd_derive,
    "simulate": cmd_simulate,
    "firmware": cmd_firmware,
    "robustness": cmd_robustness,
    "tune": cmd_tune,
    "import": cmd_import,
    "trajopt": cmd_trajopt,
}


def _add_protocol(parser: argparse.ArgumentParser, what: str) -> None:
    parser.add_argument(
        "--protocol",
        choices=sim.PROTOCOLS,
        default=sim.PROTOCOL,
        help=f"{what} (default: %(default)s)",
    )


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


def _add_templates(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--templates",
        default=None,
        metavar="DIR",
        help="a folder of customised copies of the shipped *.j2 templates, used in "
        "their place; they are Jinja2 code run with your rights: only use templates you "
        "trust (default: the shipped templates only)",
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


def _add_x0(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--x0",
        nargs="*",
        default=[],
        metavar="NAME=VALUE",
        help="initial state entries (default: the down equilibrium)",
    )


def _add_duration(parser: argparse.ArgumentParser, default: float, why: str = "") -> None:
    parser.add_argument(
        "--duration",
        type=_number("--duration", 0, bounds.MAX_DURATION, above=True, unit=" s"),
        default=default,
        help=f"seconds to run{why} (default: %(default)s)",
    )


def _add_steps(parser: argparse.ArgumentParser, what: str) -> None:
    """``--steps``: its default is the stage's (the RealAIGym protocol's own said when it
    differs)."""
    default = f"{sim.DEFAULT_STEPS}"
    if sim.REALAIGYM_STEPS != sim.DEFAULT_STEPS:
        default += f"; {sim.REALAIGYM_STEPS} with --protocol realaigym"
    parser.add_argument(
        "--steps",
        type=_whole("--steps", bounds.MIN_STEPS, bounds.MAX_STEPS),
        default=None,
        help=f"{what}, at least {bounds.MIN_STEPS} (default: {default})",
    )


def _add_jobs(parser: argparse.ArgumentParser, what: str) -> None:
    parser.add_argument(
        "--jobs",
        type=_whole("--jobs", 1, bounds.MAX_JOBS),
        default=None,
        help=f"{what}, at least 1 (default: all cores)",
    )


def _add_limit(parser: argparse.ArgumentParser, option: str, help: str) -> None:
    parser.add_argument(
        option,
        type=_number(option, 0, bounds.MAX_MAGNITUDE, above=True),
        metavar="N",
        help=help,
    )


def _add_output(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("-o", "--output", metavar="MODEL.yaml", help="write here (default: stdout)")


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
    _add_derive(
        sub.add_parser("derive", help="derive, analyse, design and generate C", parents=[debug])
    )
    _add_simulate(
        sub.add_parser(
            "simulate", help="closed-loop run of the generated controller", parents=[debug]
        )
    )
    _add_firmware(
        sub.add_parser(
            "firmware",
            help="run the generated controller in the firmware loop on "
            "the host or an emulated Cortex-M4F",
            parents=[debug],
        )
    )
    _add_robustness(
        sub.add_parser(
            "robustness",
            help="success of the controller under model error, noise, lag and delay",
            parents=[debug],
        )
    )
    _add_tune(
        sub.add_parser(
            "tune",
            help="search the model's design numbers for the best robustness score",
            parents=[debug],
        )
    )
    i = sub.add_parser(
        "import",
        help="turn a URDF or a RealAIGym parameter file into a model file",
        parents=[debug],
    )
    isub = i.add_subparsers(dest="format", required=True, parser_class=_Parser)
    _add_import_urdf(
        isub.add_parser("urdf", help="a serial-chain URDF (bodies form)", parents=[debug])
    )
    _add_import_realaigym(
        isub.add_parser(
            "realaigym",
            help="a RealAIGym model_parameters.yml (their conventions)",
            parents=[debug],
        )
    )
    _add_trajopt(
        sub.add_parser(
            "trajopt",
            help="plan an optimal swing-up and its TVLQR (docs/trajopt.md)",
            parents=[debug],
        )
    )
    return p


def _add_derive(d: argparse.ArgumentParser) -> None:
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
        choices=codegen.SCALARS,
        default=codegen.SCALAR,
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
    _add_templates(d)
    _add_json(d, "OUT/<name>/analysis.json")


def _add_simulate(s: argparse.ArgumentParser) -> None:
    s.add_argument("model", help="the model file (YAML)")
    _add_plans(s)
    _add_x0(s)
    _add_duration(s, sim.SIMULATE_DURATION)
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


def _add_firmware(f: argparse.ArgumentParser) -> None:
    f.add_argument("model", help="the model file (YAML)")
    _add_plans(f)
    f.add_argument(
        "--target",
        required=True,
        choices=firmware.TARGETS,
        help="where the firmware runs: host (gcc) or cortex-m4f (arm-none-eabi-gcc, "
        "QEMU mps2-an386) (required, no default)",
    )
    _add_duration(
        f,
        firmware.FIRMWARE_DURATION,
        "; the default is long enough for every shipped model with a swing-up to swing up "
        f"from down, settle and hold the {sim.HOLD_TIME:g} s the summary's settled flag asks",
    )
    f.add_argument(
        "--out",
        default="firmware",
        help="output folder of OUT/<name>_firmware.{csv,json,png} and the build in "
        "OUT/build-<target>/ (default: %(default)s)",
    )
    _add_x0(f)
    f.add_argument(
        "--noise-counts",
        type=_number("--noise-counts", 0, bounds.MAX_NOISE_COUNTS),
        default=firmware.NOISE_COUNTS,
        help="encoder noise of the simulated HAL, std-dev in counts, >= 0 (default: %(default)s)",
    )
    f.add_argument(
        "--delay-ticks",
        type=int,
        choices=firmware.DELAY_TICKS_CHOICES,
        default=firmware.DELAY_TICKS,
        help="actuator delay of the simulated HAL in ticks (the firmware "
        "compensates it) (default: %(default)s)",
    )
    _add_templates(f)
    _add_animate(f, "OUT/<name>_firmware.{gif,html}")
    _add_json(f, "the summary JSON (OUT/<name>_firmware.json)")


def _add_robustness(r: argparse.ArgumentParser) -> None:
    r.add_argument("model", help="the model file (YAML)")
    _add_plans(r)
    r.add_argument("--out", default="robustness", help="output folder (default: %(default)s)")
    _add_jobs(r, "processes")
    _add_steps(r, "values per criterion")
    r.add_argument(
        "--monte-carlo",
        type=_whole("--monte-carlo", 0, bounds.MAX_PLANTS),
        default=None,
        metavar="N",
        help="random plants of the Monte Carlo criterion, run beside the swept criteria: each "
        "plant with every swept parameter drawn at once, uniformly within +-SPAN of nominal, "
        f"from a fixed seed; 0: none (default: {sim.MONTE_CARLO_PLANTS})",
    )
    span = sim.MONTE_CARLO_SPAN
    r.add_argument(
        "--monte-carlo-span",
        type=_number("--monte-carlo-span", 0, 1, above=True, below=True),
        default=None,
        metavar="SPAN",
        help="half-width of the Monte Carlo's draw relative to nominal, above 0 and below 1: "
        f"{span:g} draws within +-{100 * span:g} %% (default: {span:g})",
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


def _add_tune(t: argparse.ArgumentParser) -> None:
    t.add_argument("model", help="the model file (YAML), with an optional tune section")
    _add_plans(t)
    t.add_argument(
        "--trials",
        type=_whole("--trials", 1, bounds.MAX_TRIALS),
        default=tune.TUNING_TRIALS,
        help="finished trials wanted in the store, at least 1 (default: %(default)s)",
    )
    t.add_argument("--out", default="tune", help="output folder (default: %(default)s)")
    _add_steps(t, "values per criterion in each sweep")
    _add_jobs(t, "local processes for the sweeps' runs")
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
        type=_number("--task-timeout", 0, sim.MAX_TASK_TIMEOUT, above=True, unit=" s"),
        default=sim.TASK_TIMEOUT,
        metavar="SECONDS",
        help=f"seconds a Dask task of {sim.RUNS_PER_TASK} runs may take before its worker is "
        "restarted (local processes: a result may take before the pool is restarted), "
        f"{sim.TASK_RETRIES} times at most, then the trial scores 0 (default: %(default)g)",
    )
    t.add_argument(
        "--resume",
        action="store_true",
        help="continue the search stored in --out (default: off; a stored search is refused)",
    )
    t.add_argument(
        "--seed",
        type=_whole("--seed", 0, bounds.MAX_SEED),
        default=tune.TUNING_SEED,
        help="first noise seed of the sweeps and the sampler's seed (default: %(default)s; the "
        f"reported sweeps use {sim.SWEEP_SEED})",
    )
    _add_protocol(
        t, "the score: the own robustness sweep (both configurations) or the RealAIGym v2 protocol"
    )
    t.add_argument("--quiet", action="store_true", help="no progress bar (default: off)")
    _add_json(t, "OUT/tune.json")


def _add_import_urdf(iu: argparse.ArgumentParser) -> None:
    iu.add_argument("source", metavar="ROBOT.urdf", help="the URDF file")
    iu.add_argument(
        "--actuated",
        nargs="+",
        metavar="JOINT",
        help="the joints that get an input (default: the joints of its <transmission>s)",
    )
    _add_limit(
        iu,
        "--limit",
        "N m (N for a prismatic joint) on every actuated joint without <limit effort> "
        "(default: none)",
    )
    _add_control(iu)
    _add_output(iu)


def _add_import_realaigym(ir: argparse.ArgumentParser) -> None:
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
    _add_limit(ir, "--torque-limit", "N m on the actuated joint (default: the file's tl1 or tl2)")
    _add_control(ir)
    _add_output(ir)


def _add_trajopt(tj: argparse.ArgumentParser) -> None:
    tj.add_argument("model", help="the model file (YAML)")
    tj.add_argument(
        "--horizon",
        type=_number("--horizon", 0, bounds.MAX_HORIZON, above=True, unit=" s"),
        metavar="S",
        help="longest swing-up in seconds; the final time is free below it (default: the "
        "model's law trajectory horizon, else the planner refines it)",
    )
    tj.add_argument(
        "--knots",
        type=_whole("--knots", bounds.MIN_KNOTS, bounds.MAX_KNOTS),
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
        parser = make_parser()
        args = parser.parse_args(argv)
        debug = args.debug
        _check_ranges(parser, args)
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
