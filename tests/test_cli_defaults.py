"""Every default the command line shows is its stage's constant, defined once.

The help text of an option reads its default from the stage it belongs to (``modelgen.sim``,
``modelgen.firmware``, ...), and the library's own defaults are the same constants: a changed
constant changes the help and the library together, and a help text that wrote the number
out would fail here.
"""

from __future__ import annotations

import argparse
import inspect
import re
from types import ModuleType

import pytest

from modelgen import codegen, firmware, sim, tune
from modelgen.cli import make_parser

#: (command, option) -> (module, constant) whose value its help shows as its default
SHOWN: dict[tuple[str, str], tuple[ModuleType, str]] = {
    ("derive", "--scalar"): (codegen, "SCALAR"),
    ("simulate", "--duration"): (sim, "SIMULATE_DURATION"),
    ("firmware", "--duration"): (firmware, "FIRMWARE_DURATION"),
    ("firmware", "--noise-counts"): (firmware, "NOISE_COUNTS"),
    ("firmware", "--delay-ticks"): (firmware, "DELAY_TICKS"),
    ("robustness", "--steps"): (sim, "DEFAULT_STEPS"),
    ("robustness", "--monte-carlo"): (sim, "MONTE_CARLO_PLANTS"),
    ("robustness", "--monte-carlo-span"): (sim, "MONTE_CARLO_SPAN"),
    ("robustness", "--protocol"): (sim, "PROTOCOL"),
    ("tune", "--trials"): (tune, "TUNING_TRIALS"),
    ("tune", "--steps"): (sim, "DEFAULT_STEPS"),
    ("tune", "--task-timeout"): (sim, "TASK_TIMEOUT"),
    ("tune", "--seed"): (tune, "TUNING_SEED"),
    ("tune", "--protocol"): (sim, "PROTOCOL"),
}
#: the command line's own defaults (where a command writes, what an import writes): defined
#: once, in the parser, and shown by argparse's ``%(default)s``
CLI_OWN = {
    *((c, "--out") for c in ("derive", "simulate", "firmware", "robustness", "tune", "trajopt")),
    *((c, "--plans") for c in ("derive", "simulate", "firmware", "robustness", "tune")),
    ("import urdf", "--control"),
    ("import realaigym", "--control"),
}
#: (command, option, module, constant, words): a stage constant the help says in its text
SAID = [
    ("firmware", "--duration", sim, "HOLD_TIME", "hold the {:g} s the summary's settled flag"),
    ("tune", "--seed", sim, "SWEEP_SEED", "the reported sweeps use {}"),
    ("tune", "--task-timeout", sim, "RUNS_PER_TASK", "a Dask task of {} runs"),
    ("tune", "--task-timeout", sim, "TASK_RETRIES", "{} times at most"),
    ("robustness", "--monte-carlo-span", sim, "MONTE_CARLO_SPAN", "{:g} draws within"),
]


def _parsers() -> dict[str, argparse.ArgumentParser]:
    """Every command's parser by its name (``import urdf`` for a subcommand's)."""
    todo: list[tuple[str, argparse.ArgumentParser]] = [("", make_parser())]
    found = {}
    while todo:
        name, parser = todo.pop()
        found[name or "modelgen"] = parser
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                todo += [(f"{name} {k}".strip(), p) for k, p in action.choices.items()]
    return found


def _help(command: str, option: str) -> str:
    """The help of ``command``'s ``option`` as ``--help`` shows it (on one line)."""
    parser = _parsers()[command]
    action = next(a for a in parser._actions if option in a.option_strings)
    return " ".join(parser._get_formatter()._expand_help(action).split())


def _shown(command: str, option: str) -> str:
    """The default the help of ``command``'s ``option`` ends with (before any ``;`` note)."""
    match = re.search(r"\(default: ([^();]+)(?:;[^()]*)?\)$", _help(command, option))
    assert match, f"{command} {option}: no default in {_help(command, option)!r}"
    return match.group(1).strip()


def _equal(shown: str, value: object) -> bool:
    if isinstance(value, str):
        return shown == value
    assert isinstance(value, int | float)
    return float(shown) == float(value)


def _changed(value: object) -> object:
    """A value of the constant's type that no default of the command line has."""
    if isinstance(value, str):
        return value + "-changed"
    if isinstance(value, int):
        return 10 * value + 37
    assert isinstance(value, float)
    return 10 * value + 0.5


@pytest.mark.parametrize("key", sorted(SHOWN), ids=" ".join)
def test_the_help_shows_the_stage_constant(key: tuple[str, str]) -> None:
    module, name = SHOWN[key]
    shown = _shown(*key)
    assert _equal(shown, getattr(module, name)), f"{' '.join(key)}: shows {shown}"


@pytest.mark.parametrize("key", sorted(SHOWN), ids=" ".join)
def test_a_changed_constant_changes_the_help(
    key: tuple[str, str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """The help reads the constant when the parser is made: it cannot go stale."""
    module, name = SHOWN[key]
    new = _changed(getattr(module, name))
    monkeypatch.setattr(module, name, new)
    assert _equal(_shown(*key), new), f"{' '.join(key)}: {_help(*key)!r}"


@pytest.mark.parametrize("key", sorted(SHOWN), ids=" ".join)
def test_the_parsed_default_is_the_stage_constant(key: tuple[str, str]) -> None:
    """Not given, the option's value is the constant (or None: the command takes it then)."""
    command, option = key
    module, name = SHOWN[key]
    parser = _parsers()[command]
    action = next(a for a in parser._actions if option in a.option_strings)
    assert action.default is None or action.default == getattr(module, name)


@pytest.mark.parametrize(
    "command,option,module,name,words", SAID, ids=[f"{c} {o} {n}" for c, o, _, n, _ in SAID]
)
def test_the_help_says_the_stage_constant(
    command: str,
    option: str,
    module: ModuleType,
    name: str,
    words: str,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    assert words.format(getattr(module, name)) in _help(command, option)
    new = _changed(getattr(module, name))
    monkeypatch.setattr(module, name, new)
    assert words.format(new) in _help(command, option)


def test_every_value_default_is_a_stage_constant_or_the_commands_own() -> None:
    """An option whose help shows a value (a number, or the value it takes) is in
    :data:`SHOWN` or :data:`CLI_OWN`: a new default is declared with its stage's constant."""
    unknown = []
    for command, parser in _parsers().items():
        for action in parser._actions:
            if not action.option_strings or action.help in (None, argparse.SUPPRESS):
                continue
            option = next(o for o in action.option_strings if o.startswith("--"))
            match = re.search(
                r"\(default: ([^();]+)(?:;[^()]*)?\)$", _help(command, action.option_strings[0])
            )
            if not match:
                continue
            shown = match.group(1).strip()
            number = re.fullmatch(r"[-+]?[\d.]+(e[-+]?\d+)?", shown) is not None
            value = action.default not in (None, False, [], argparse.SUPPRESS) and shown == str(
                action.default
            )
            if (number or value) and (command, option) not in SHOWN.keys() | CLI_OWN:
                unknown.append(f"{command} {option} (default: {shown})")
    assert not unknown, f"defaults not declared as a stage constant: {unknown}"


def test_the_library_defaults_are_the_same_constants() -> None:
    """The functions behind the commands default to the constants the help shows."""
    from modelgen.codegen.derive import derive_files
    from modelgen.codegen.render import generate
    from modelgen.firmware.run import TARGETS, glue_header, run_firmware
    from modelgen.sim import criteria, realaigym, robustness
    from modelgen.tune.search import TuneSettings

    def default(function: object, parameter: str) -> object:
        assert callable(function)
        return inspect.signature(function).parameters[parameter].default

    assert default(generate, "scalar") == default(derive_files, "scalar") == codegen.SCALAR
    assert codegen.SCALAR in codegen.SCALARS
    assert default(run_firmware, "duration") == firmware.FIRMWARE_DURATION
    assert default(glue_header, "noise_counts") == firmware.NOISE_COUNTS
    assert default(glue_header, "delay_ticks") == firmware.DELAY_TICKS
    assert firmware.DELAY_TICKS in firmware.DELAY_TICKS_CHOICES and TARGETS is firmware.TARGETS
    assert default(robustness.sweep, "steps") == default(robustness.report, "steps")
    assert default(robustness.sweep, "steps") == sim.DEFAULT_STEPS
    assert default(robustness.sweep, "seed") == default(criteria.criteria, "seed")
    assert default(robustness.sweep, "seed") == sim.SWEEP_SEED
    assert default(realaigym.run_protocol, "steps") == realaigym.STEPS == sim.REALAIGYM_STEPS
    assert criteria.MonteCarlo() == criteria.MonteCarlo(
        sim.MONTE_CARLO_PLANTS, sim.MONTE_CARLO_SPAN
    )
    assert TuneSettings() == TuneSettings(
        trials=tune.TUNING_TRIALS,
        steps=sim.DEFAULT_STEPS,
        seed=tune.TUNING_SEED,
        protocol=sim.PROTOCOL,
    )
    assert sim.PROTOCOL in sim.PROTOCOLS
