"""The model schema (modelgen/model/schema.py) against the docs and the reader.

The key tables of docs/model-format.md are rendered from the schema; when this fails, update
them with ``python -m modelgen.model.schema --docs docs/model-format.md``.
"""

from __future__ import annotations

import re
import textwrap
from collections.abc import Callable

import pytest
from helpers_c import ROOT

from modelgen.errors import ModelError
from modelgen.model import schema
from modelgen.model.load import load_text

DOCS = ROOT / "docs" / "model-format.md"
UPDATE = "python -m modelgen.model.schema --docs docs/model-format.md"

PENDULUM = textwrap.dedent("""\
    name: pend
    coordinates: [theta]
    inputs: [u]
    parameters: {m: 0.2, l: 0.3, g: 9.81}
    gravity: [0, -g]
    bodies:
      bob: {mass: m, com: [l*sin(theta), -l*cos(theta)]}
    forces: {theta: u}
    equilibria:
      down: {theta: 0}
      upright: {theta: pi}
    control:
      sample_time: 0.01
      limits: {u: 1}
      balance: {equilibrium: upright, method: dlqr, Q: [10, 1], R: 1}
      estimator: {}
    """)


def test_docs_tables_are_the_schemas() -> None:
    text = DOCS.read_text(encoding="utf-8")
    assert schema.render_docs(text) == text, f"key tables out of date: run `{UPDATE}`"


def test_every_section_has_a_table_in_the_docs() -> None:
    ids = schema.marked(DOCS.read_text(encoding="utf-8"))
    assert len(ids) == len(set(ids)), "a section rendered twice"
    # every section whose keys are not shown inline in another's table has its own
    inline = {k.sub.id for s in schema.SECTIONS.values() for k in s.keys if k.sub and k.inline}
    assert set(schema.SECTIONS) - inline - set(ids) == set()


def test_the_command_renders_a_stale_table(tmp_path) -> None:
    stale = tmp_path / "stale.md"
    text = DOCS.read_text(encoding="utf-8")
    stale.write_text(text.replace("| `sample_time` |", "| `sampletime` |", 1), encoding="utf-8")
    assert schema.main(["--docs", str(stale)]) == 1  # it was stale, and is rendered
    assert stale.read_text(encoding="utf-8") == text
    assert schema.main(["--docs", str(stale)]) == 0


def _error(text: str) -> ModelError:
    with pytest.raises(ModelError) as err:
        load_text(text, "m.yaml")
    return err.value


#: (section id, the pendulum's text -> that text with an unknown key in the section)
UNKNOWN = [
    ("model", lambda t: t + "bogus: 1\n"),
    ("control", lambda t: t + "  bogus: 1\n"),
    ("control.balance", lambda t: t.replace("R: 1}", "R: 1, bogus: 1}")),
    ("control.balance.robust", lambda t: t.replace("R: 1}", "R: 1, robust: {bogus: 1}}")),
    ("control.estimator", lambda t: t.replace("estimator: {}", "estimator: {bogus: 1}")),
    ("control.estimator.adapt", lambda t: t.replace("{}", "{adapt: {bogus: 1}}")),
    ("control.estimator.gate", lambda t: t.replace("{}", "{gate: {bogus: 1}}")),
    ("control.switch", lambda t: t + "  switch: {bogus: 1}\n"),
    ("control.swingup.trajectory", lambda t: t + "  swingup: {law: trajectory, bogus: 1}\n"),
    (
        "control.swingup.weights",
        lambda t: t + "  swingup: {law: trajectory, weights: {bogus: 1}}\n",
    ),
    (
        "control.swingup.expression",
        lambda t: t + "  swingup: {law: expression, expression: {u: 0}, bogus: 1}\n",
    ),
    (
        "control.swingup.collocated_pfl_pd",
        lambda t: (
            t + "  swingup: {law: collocated_pfl_pd, "
            "coordinate: theta, target: 0, kp: 1, kd: 1, bogus: 1}\n"
        ),
    ),
    ("robustness", lambda t: t + "robustness: {bogus: 1}\n"),
    ("draw", lambda t: t + "draw: {points: {a: [0, 0]}, bogus: 1}\n"),
    ("bodies.NAME", lambda t: t.replace("com: [", "bogus: 1, com: [")),
]


@pytest.mark.parametrize(("sid", "edit"), UNKNOWN, ids=[u[0] for u in UNKNOWN])
def test_reader_refuses_a_key_the_schema_does_not_list(
    sid: str, edit: Callable[[str], str]
) -> None:
    """An unknown key is refused where it stands, naming the keys the schema lists there."""
    section = schema.section(sid)
    err = _error(edit(PENDULUM))
    assert err.key.rpartition(".")[2] == "bogus", err
    names = set(section.names()) | (
        {"law"} if sid in {s.id for s in schema.SWINGUP_LAWS.values()} else set()
    )
    if sid == "bodies.NAME":
        names -= {"rotation"}  # a planar body
    assert f"unknown key 'bogus' (expected one of: {', '.join(sorted(names))})" in str(err), err


@pytest.mark.parametrize(
    ("edit", "key", "message"),
    [
        ("sample_time: 0.01", "control.sample_time", "must be from 1e-06 to 60 s, got 0"),
        ("estimator: {}", "control.estimator.substeps", "expected an integer from 1 to 100"),
        ("estimator: {}", "control.estimator.gate.scale", "must be from 1 to 1e+06, got 0.5"),
        ("estimator: {}", "control.estimator.adapt.rate", "at most 1/sample_time (100 1/s)"),
        ("estimator: {}", "control.estimator.pulley_radius", "must be from 0.0001 to 10 m"),
    ],
)
def test_reader_checks_the_schemas_ranges(edit: str, key: str, message: str) -> None:
    """A number beyond its schema range is refused with the range in words."""
    bad = {
        "control.sample_time": "sample_time: 0",
        "control.estimator.substeps": "estimator: {substeps: 0}",
        "control.estimator.gate.scale": "estimator: {gate: {scale: 0.5}}",
        "control.estimator.adapt.rate": "estimator: {adapt: {rate: 101}}",
        "control.estimator.pulley_radius": "estimator: {pulley_radius: 100}",
    }[key]
    err = _error(PENDULUM.replace(edit, bad))
    assert err.key == key and message in str(err), err


def test_range_words_for_the_docs() -> None:
    r = schema.Range(0.0, 60.0, above=True)
    assert r.words(schema.DOCS) == "above 0, at most 60"
    assert schema.Range(0.0, 1.0, above=True, below=True).words(schema.DOCS) == (
        "above 0 and below 1"
    )
    assert schema.Range(4, 2**31).words(schema.DOCS) == "4 to 2^31"
    shown = [schema.shown_in_docs(x) for x in (1e-6, 1e6, 1e-4, 0.01, 1 - 1e-12, 1e4, 10000, 60.0)]
    assert shown == ["1e-6", "1e6", "1e-4", "0.01", "0.999999999999", "1e4", "10000", "60"]
    assert re.fullmatch(
        r"must not be negative, got -1", schema.ROBUSTNESS.key("lag").range_problem(-1)
    )


def test_the_forms_tables_are_of_top_level_keys() -> None:
    """The energies and equations tables detail keys of the top-level table."""
    for form in (schema.ENERGIES, schema.EQUATIONS):
        assert set(form.names()) < set(schema.MODEL.names()), form.id


def test_defaults_of_the_validated_model_are_the_schemas() -> None:
    """A key left out reads as the schema's default value (docs, reader and dataclass alike)."""
    text = PENDULUM.replace("estimator: {}", "estimator: {adapt: true}")
    text += "  swingup: {law: trajectory}\n"
    control = load_text(text, "m.yaml").control
    assert control.balance is not None and control.estimator is not None
    assert control.estimator.adapt is not None and control.estimator.gate is not None
    traj = control.swingup.trajectory if control.swingup is not None else None
    assert traj is not None
    got = {
        ("control.estimator.adapt", "max_ratio"): control.estimator.adapt.max_ratio,
        ("control.estimator.gate", "scale"): control.estimator.gate.scale,
        ("control.swingup.trajectory", "settle"): traj.settle,
        ("control.swingup.weights", "time"): traj.time_weight,
    }
    for (sid, name), value in got.items():
        assert value == schema.default_number(schema.section(sid), name), (sid, name)
    assert traj.start == schema.default_text(schema.TRAJECTORY, "from")


@pytest.mark.parametrize("law", ["[1]", "{q: 1}", "7", "null"])
def test_a_law_that_is_no_name_is_refused_at_the_law(law: str) -> None:
    err = _error(PENDULUM + f"  swingup: {{law: {law}}}\n")
    assert err.key == "control.swingup.law", err
    assert "is not one of collocated_pfl_pd, expression, trajectory" in err.message, err


def test_a_missing_required_key_names_the_keys_needed_there() -> None:
    err = _error(PENDULUM.replace("bob: {mass: m, ", "bob: {"))
    assert err.key == "bodies.bob.mass", err
    assert err.message == "missing required key (needed here: mass, com)", err
