"""A planned swing-up is planned once (docs/cli.md): every command reuses the plan ``derive``
wrote, or the one in the user's plan cache, while its problem is unchanged, and says so on
stderr; a changed problem is planned and saved to the cache; processes that rebuild the model
(sweep workers, tune trials) never plan.

The model is the weak pendulum of test_trajectory_law.py (a plan of a few seconds), planned
once for the module by ``derive``; every other solve is refused by :func:`no_solver`.
"""

from __future__ import annotations

import json
import math
import os
import stat
from pathlib import Path
from types import SimpleNamespace

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_trajectory_law import PENDULUM

import modelgen.control.trajectory as trajectory
import modelgen.control.trajectory_law as trajectory_law
from modelgen.cli import main
from modelgen.control.plans import (
    BadPlan,
    PlanMissing,
    PlanStore,
    cache_folder,
    cache_path,
    load_plan,
    read_plan,
    save_plan,
)
from modelgen.errors import UsageError
from modelgen.sim.executors import InProcess, SweepJob, rebuild
from modelgen.tune.search import TuneSettings, evaluate

# the whole file is in the slow tier (docs/development.md#tests)
pytestmark = pytest.mark.slow

#: the same problem: a comment and a TVLQR weight are not part of it
SAME = PENDULUM.replace("    horizon: 4\n", "    horizon: 4  # s\n    Q: [20, 1]\n")
#: another problem: a new limit
OTHER = PENDULUM.replace("{tau: 0.5}", "{tau: 0.45}")


class Solved(Exception):
    """The planner was called."""


def no_solver(monkeypatch) -> None:
    """Forget the plans solved in this process; any solve from now on raises :class:`Solved`."""
    trajectory_law._SOLVED.clear()

    def solve(*args, **kwargs):
        raise Solved

    monkeypatch.setattr(trajectory_law, "plan", solve)
    monkeypatch.setattr(trajectory, "_solve_once", solve)  # the one call into IPOPT


@pytest.fixture(scope="module")
def derived(tmp_path_factory):
    """``modelgen derive pump.yaml`` run in a fresh folder with a fresh plan cache: (the
    folder, the cache, the plan)."""
    here = tmp_path_factory.mktemp("derived")
    cache = here / "cache"
    (here / "pump.yaml").write_text(PENDULUM)
    trajectory_law._SOLVED.clear()
    with pytest.MonkeyPatch.context() as m:
        m.chdir(here)
        m.setenv("MODELGEN_PLANS", str(cache))
        assert main(["derive", "pump.yaml"]) == 0
    plan = json.loads((here / "generated" / "pump" / "pump_trajectory.json").read_text())
    return here, cache, plan


def _simulate(folder: Path, text: str, capsys, *options: str) -> tuple[int, str, str]:
    (folder / "model.yaml").write_text(text)
    argv = ["simulate", str(folder / "model.yaml"), "--duration", "0.2", "--out", str(folder)]
    rc = main([*argv, *options])
    out, err = capsys.readouterr()
    return rc, out, err


def test_derive_saves_its_plan_to_the_cache(derived) -> None:
    _, cache, plan = derived
    saved = cache_path(cache, plan["problem"])
    assert json.loads(saved.read_text()) == plan
    assert stat.S_IMODE(saved.stat().st_mode) == 0o600
    assert stat.S_IMODE(cache.stat().st_mode) == 0o700


def test_a_command_after_derive_does_not_plan(derived, tmp_path, monkeypatch, capsys) -> None:
    here, _, _ = derived
    monkeypatch.chdir(here)
    monkeypatch.setenv("MODELGEN_PLANS", str(tmp_path / "empty"))  # derive's folder alone
    no_solver(monkeypatch)
    rc, out, err = _simulate(tmp_path, SAME, capsys, "--json")
    assert rc == 0, err
    assert err.splitlines()[0] == "plan: reused generated/pump/pump_trajectory.json"
    assert json.loads(out)["model"] == "pump"  # stdout: the JSON alone, no plan line
    # --plans names another derive output folder
    monkeypatch.chdir(tmp_path)
    trajectory_law._SOLVED.clear()
    rc, _, err = _simulate(tmp_path, SAME, capsys, "--plans", str(here / "generated"))
    assert rc == 0, err
    assert err.splitlines() == [f"plan: reused {here}/generated/pump/pump_trajectory.json"]


def test_the_cache_serves_when_derive_folder_has_none(derived, tmp_path, monkeypatch, capsys):
    _, cache, plan = derived
    monkeypatch.chdir(tmp_path)  # no generated/ here
    monkeypatch.setenv("MODELGEN_PLANS", str(cache))
    no_solver(monkeypatch)
    rc, _, err = _simulate(tmp_path, SAME, capsys)
    assert rc == 0, err
    assert err.splitlines() == [f"plan: reused {cache_path(cache, plan['problem'])}"]


def test_a_changed_problem_is_planned_once(derived, tmp_path, monkeypatch, capsys) -> None:
    here, _, _ = derived
    monkeypatch.chdir(here)
    monkeypatch.setenv("MODELGEN_PLANS", str(tmp_path / "cache"))
    no_solver(monkeypatch)
    rc, _, err = _simulate(tmp_path, OTHER, capsys)  # derive's plan solves another problem
    assert rc == 1 and err.splitlines()[-1].startswith("error: internal error: Solved"), err
    monkeypatch.undo()
    monkeypatch.chdir(here)
    monkeypatch.setenv("MODELGEN_PLANS", str(tmp_path / "cache"))
    trajectory_law._SOLVED.clear()
    rc, _, err = _simulate(tmp_path, OTHER, capsys)
    assert rc == 0, err
    saved = list((tmp_path / "cache").glob("*.json"))
    lines = err.splitlines()
    assert len(saved) == 1 and lines[-1].endswith(f"saved to {saved[0]}"), lines
    assert lines[0].startswith("plan: pump: planning the swing-up (no plan of this problem in ")
    no_solver(monkeypatch)  # planned once: the next command finds it in the cache
    rc, _, err = _simulate(tmp_path, OTHER, capsys)
    assert rc == 0, err
    assert err.splitlines() == [f"plan: reused {saved[0]}"]


def test_a_corrupt_or_foreign_cache_file_is_ignored(derived, tmp_path) -> None:
    _, _, plan = derived
    key = plan["problem"]
    store = PlanStore([], tmp_path)
    path = cache_path(tmp_path, key)
    foreign = dict(plan, problem="0" * 64)
    for text in ("{not json", json.dumps(foreign), json.dumps({"problem": key}), "[1, 2]"):
        path.write_text(text)
        assert store("pump", key) is None, text
    path.write_text(json.dumps(plan))
    assert store("pump", key) == plan
    with pytest.raises(ValueError):  # a key never names a file outside the cache
        cache_path(tmp_path, "../" + key)


def test_a_link_at_the_destination_is_replaced_not_followed(derived, tmp_path) -> None:
    _, _, plan = derived
    cache = tmp_path / "cache"
    cache.mkdir()
    victim = tmp_path / "victim"
    victim.write_text("mine\n")
    path = cache_path(cache, plan["problem"])
    path.symlink_to(victim)
    assert PlanStore([], cache)("pump", plan["problem"]) is None  # not read through either
    assert save_plan(cache, plan) == path
    assert victim.read_text() == "mine\n"
    assert not path.is_symlink() and read_plan(path, plan["problem"]) == plan
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    assert sorted(p.name for p in cache.iterdir()) == [path.name]  # no temporary file left


def test_an_unwritable_cache_is_a_warning(derived, tmp_path) -> None:
    _, _, plan = derived
    (tmp_path / "file").write_text("")
    said: list[str] = []
    store = PlanStore([], tmp_path / "file" / "cache", said.append)
    law = SimpleNamespace(plan=plan, reused=False)
    store.settle(SimpleNamespace(laws=SimpleNamespace(trajectory=law)))
    assert len(said) == 1 and said[0].startswith("warning: plan: planned in ")
    assert "MODELGEN_PLANS" in said[0]


def test_the_cache_folder_follows_the_environment() -> None:
    assert cache_folder({"MODELGEN_PLANS": "/a/b"}) == Path("/a/b")
    assert cache_folder({"XDG_CACHE_HOME": "/x"}) == Path("/x/modelgen/plans")
    assert cache_folder({}) == Path(os.path.expanduser("~/.cache/modelgen/plans"))


def test_workers_never_plan(derived, tmp_path, monkeypatch) -> None:
    """A sweep's job carries the plan; a process that rebuilds the model from it (spawned, or
    a Dask worker) does not plan, and without any stored plan it refuses to."""
    _, _, plan = derived
    job = SweepJob(PENDULUM, "pump.yaml", 1, 2, 1, False, plan=plan)
    monkeypatch.setenv("MODELGEN_PLANS", str(tmp_path))  # an empty cache: the job's plan alone
    no_solver(monkeypatch)
    rebuilt = rebuild(job)
    assert rebuilt.laws.trajectory.plan == plan
    assert SweepJob.of(rebuilt, 1, 2, 1, False) == job  # the job of a built model carries it
    trajectory_law._SOLVED.clear()
    with pytest.raises(PlanMissing):
        rebuild(SweepJob(job.text, job.file, 1, 2, 1, False))


def test_tune_plans_only_candidates_that_change_the_problem(derived, monkeypatch) -> None:
    """A balance weight leaves the plan's problem as it was: no solve; a limit changes it."""
    import modelgen.tune.search as search

    _, cache, plan = derived
    monkeypatch.setattr(search, "nominal_success", lambda built: False)  # no sweep
    no_solver(monkeypatch)
    said: list[str] = []
    store = PlanStore([], cache, said.append)
    settings = TuneSettings(trials=1, steps=2)
    for q in (10.0, 40.0):
        trial = evaluate(
            PENDULUM, "pump.yaml", {"control.balance.Q.0": q}, settings, InProcess(), store
        )
        assert trial.reason == "the nominal swing-up does not settle", trial.reason
    assert said == [f"plan: reused {cache_path(cache, plan['problem'])}"]  # then from memory
    with pytest.raises(Solved):
        evaluate(PENDULUM, "pump.yaml", {"control.limits.tau": 0.45}, settings, InProcess(), store)


def test_plans_naming_a_file_is_one_line(tmp_path, capsys) -> None:
    (tmp_path / "file").write_text("")
    (tmp_path / "pump.yaml").write_text(PENDULUM)
    argv = ["simulate", str(tmp_path / "pump.yaml"), "--plans", str(tmp_path / "file")]
    assert main(argv) == 2
    assert capsys.readouterr().err.splitlines() == [
        f"error: <command line>:0: --plans: {tmp_path / 'file'} is not a directory"
    ]


def _damaged(plan: dict) -> dict[str, str]:
    """Damaged texts of the file of ``plan``, by what was done to it."""

    def edit(**fields) -> str:
        return json.dumps(dict(plan, **fields))

    n = len(plan["t"])
    return {
        "truncated": json.dumps(plan)[: len(json.dumps(plan)) // 2],
        "not a plan": "[1, 2]",
        "NaN in a knot": edit(x=[[math.nan, *r[1:]] for r in plan["x"]]),
        "a knot dropped": edit(x=plan["x"][:-1]),
        "a short end state": edit(x_from=plan["x_from"][:-1]),
        "time reversed": edit(t=plan["t"][::-1]),
        "a midpoint dropped": edit(u_mid=plan["u_mid"][: n - 2]),
        "inputs as text": edit(u="fast"),
        "no cost": json.dumps({k: v for k, v in plan.items() if k != "cost"}),
        "a cost too large": edit(cost=10**400),
        "a time too large": edit(t=[*plan["t"][:-1], 10**400]),
        "another format": edit(format=1),
        "no resolution": edit(resolution=[1, 2]),
        "another problem": edit(problem="0" * 64),
    }


def test_a_damaged_cache_file_is_a_warning(derived, tmp_path) -> None:
    """A cache file that is not a whole plan of the problem its name says is passed over with
    one line that says why; the plan is made again (None)."""
    _, _, plan = derived
    key = plan["problem"]
    path = cache_path(tmp_path, key)
    for what, text in _damaged(plan).items():
        said: list[str] = []
        path.write_text(text)
        assert PlanStore([], tmp_path, said.append)("pump", key) is None, what
        assert len(said) == 1 and said[0].startswith(f"warning: {path}: ignored ("), (what, said)
        assert said[0].endswith(")") and "\n" not in said[0], said
    path.write_text(json.dumps(plan))
    said = []
    assert PlanStore([], tmp_path, said.append)("pump", key) == plan and said == []


def test_a_damaged_plan_beside_the_c_is_a_warning(derived, tmp_path) -> None:
    """Beside the C, a plan of another problem is an older model's (no word); a damaged one is
    a warning."""
    _, _, plan = derived
    path = tmp_path / "pump" / "pump_trajectory.json"
    path.parent.mkdir()
    said: list[str] = []
    store = PlanStore([tmp_path], None, said.append)
    path.write_text(json.dumps(dict(plan, problem="0" * 64)))
    assert store("pump", plan["problem"]) is None and said == []
    path.write_text(json.dumps(plan)[:100])
    assert store("pump", plan["problem"]) is None
    assert len(said) == 1 and said[0].startswith(f"warning: {path}: ignored (not JSON: ")


def test_a_tampered_cache_file_is_planned_again(derived, tmp_path, monkeypatch, capsys) -> None:
    """The command says the file is ignored, plans the swing-up and saves it over the file."""
    _, _, plan = derived
    cache = tmp_path / "cache"
    cache.mkdir(mode=0o700)
    path = cache_path(cache, plan["problem"])
    path.write_text(_damaged(plan)["a knot dropped"])
    monkeypatch.chdir(tmp_path)  # no generated/ here
    monkeypatch.setenv("MODELGEN_PLANS", str(cache))
    trajectory_law._SOLVED.clear()
    rc, _, err = _simulate(tmp_path, SAME, capsys)
    assert rc == 0, err
    lines = err.splitlines()
    n, nx = len(plan["t"]), len(plan["states"])
    assert lines[0] == f"warning: {path}: ignored (x: shape ({n - 1}, {nx}), not ({n}, {nx}))"
    assert lines[-1].endswith(f"saved to {path}") and read_plan(path, plan["problem"])


def test_a_plan_cache_others_can_write_is_refused(derived, tmp_path, monkeypatch, capsys) -> None:
    _, _, plan = derived
    cache = tmp_path / "cache"
    cache.mkdir()
    cache_path(cache, plan["problem"]).write_text(json.dumps(plan))
    cache.chmod(0o777)
    with pytest.raises(UsageError, match="writable by others; remove it or set MODELGEN_PLANS"):
        PlanStore([], cache)("pump", plan["problem"])
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MODELGEN_PLANS", str(cache))
    no_solver(monkeypatch)
    rc, _, err = _simulate(tmp_path, SAME, capsys)
    assert rc == 2
    assert err.splitlines() == [
        f"error: {cache}: writable by others; remove it or set MODELGEN_PLANS"
    ]
    cache.chmod(0o700)
    uid = os.geteuid()
    monkeypatch.setattr(os, "geteuid", lambda: uid + 1)
    with pytest.raises(UsageError, match="not owned by you; remove it or set MODELGEN_PLANS"):
        PlanStore([], cache)("pump", plan["problem"])


#: any JSON value
JSON = st.recursive(
    st.none()
    | st.booleans()
    | st.integers()
    | st.just(10**400)
    | st.floats()
    | st.text(max_size=4),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=3), inner),
    max_leaves=8,
)


@st.composite
def _mutants(draw, plan: dict) -> str:
    """The text of ``plan``'s file with one thing changed: a field replaced or removed, one
    element of a list field replaced, or the text cut short."""
    fields = sorted(plan)
    kind = draw(st.sampled_from(["replace", "remove", "element", "cut"]))
    data = json.loads(json.dumps(plan))
    if kind == "cut":
        text = json.dumps(data)
        return text[: draw(st.integers(0, len(text) - 1))]
    field = draw(st.sampled_from(fields))
    if kind == "replace":
        data[field] = draw(JSON)
    elif kind == "remove":
        del data[field]
    else:
        lists = [f for f in fields if isinstance(data[f], list) and data[f]]
        field = draw(st.sampled_from(lists))
        data[field][draw(st.integers(0, len(data[field]) - 1))] = draw(JSON)
    return json.dumps(data)


@settings(max_examples=150, derandomize=True, deadline=None)
@given(data=st.data())
def test_any_damaged_plan_is_a_plan_or_refused(derived, data) -> None:
    """A damaged cache file is either still a whole plan (its knots of the shapes the model's
    states and inputs give) or refused with a reason; nothing else is raised."""
    here, _, plan = derived
    (here / "fuzz").mkdir(exist_ok=True)
    path = cache_path(here / "fuzz", plan["problem"])
    path.write_text(data.draw(_mutants(plan)))
    try:
        stored = load_plan(path, plan["problem"], named=True)
    except BadPlan as exc:
        assert str(exc) and "\n" not in str(exc)
        return
    assert stored is not None
    traj = trajectory_law.from_solution(stored)
    n, nx, nu = len(traj.t), len(plan["states"]), len(plan["inputs"])
    assert traj.x.shape == (n, nx) and traj.u.shape == (n, nu) and traj.u_mid.shape == (n - 1, nu)
    assert traj.x_from.shape == traj.x_to.shape == (nx,)
