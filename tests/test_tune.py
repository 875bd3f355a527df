"""``modelgen tune``: the search space, candidates as edited text, the search and its store, the
executors (in process, local processes, a Dask cluster over TLS) and what survives a kill, a
task that never returns, a worker that returns something else, and a second search.

The model is a small torque-limited pendulum with an energy swing-up (written here), so that a
trial (build, nominal swing-up, two sweeps of 2 steps) takes about two seconds.
"""

from __future__ import annotations

import datetime
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from helpers_c import LONG_TIMEOUT, ROOT

from modelgen.cli import main
from modelgen.model.load import load_text
from modelgen.model.yamlsrc import read_yaml
from modelgen.pipeline import build, build_text
from modelgen.sim import executors
from modelgen.sim.criteria import RESULT_FIELDS, RunResult
from modelgen.sim.executors import (
    DaskCluster,
    InProcess,
    LocalProcesses,
    TaskFailed,
    plain_results,
    plain_text,
)
from modelgen.sim.robustness import sweep
from modelgen.tune.edit import literal, replace_numbers
from modelgen.tune.search import (
    TuneSettings,
    evaluate,
    rounded,
    run_search,
    search_lock,
    store_url,
)
from modelgen.tune.space import search_space

# the whole file is in the slow tier (docs/development.md#tests)
pytestmark = pytest.mark.slow

PENDULUM = """\
name: tune_pendulum
description: A point-mass pendulum on a torque motor, theta = 0 hanging.
coordinates: [theta]
inputs: [tau]
parameters:
  m: 0.2        # kg
  l: 0.3        # m
  g: 9.81       # m/s^2
gravity: [0, -g]
bodies:
  bob: {mass: m, com: [l*sin(theta), -l*cos(theta)]}
forces:
  theta: tau
equilibria:
  down: {theta: 0}
  upright: {theta: pi}
control:
  sample_time: 0.005
  limits: {tau: 0.3}
  balance:
    equilibrium: upright
    method: dlqr
    Q: [10, 1]   # angle, rate
    R: 1
  swingup:
    law: expression
    expression:
      tau: kE*(m*g*l*(1 + kT) - (0.5*m*l**2*theta_dot**2 + m*g*l*(1 - cos(theta))))
           *sign(theta_dot*cos(theta))
    gains: {kE: 2.0, kT: 1.0}
    kick: 0.1
  switch:
    balance_when: abs(wrap(theta - pi)) < 0.4
"""
STEPS = 2


@pytest.fixture()
def model(tmp_path: Path) -> Path:
    path = tmp_path / "pendulum.yaml"
    path.write_text(PENDULUM)
    return path


@pytest.fixture(scope="module")
def pendulum(tmp_path_factory):
    path = tmp_path_factory.mktemp("pendulum") / "pendulum.yaml"
    path.write_text(PENDULUM)
    return build(path)


# -- candidates as edited text ---------------------------------------------------------------
def test_replace_numbers_keeps_the_file_and_marks_changes() -> None:
    new = replace_numbers(
        PENDULUM, {"control.balance.Q.1": 2.5, "control.balance.R": 0.25}, mark=True
    )
    old_lines, new_lines = PENDULUM.split("\n"), new.split("\n")
    changed = [(a, b) for a, b in zip(old_lines, new_lines, strict=True) if a != b]
    assert changed == [
        (
            "    Q: [10, 1]   # angle, rate",
            "    Q: [10, 2.5]   # angle, rate  # tuned: control.balance.Q.1 was 1",
        ),
        ("    R: 1", "    R: 0.25  # tuned: control.balance.R was 1"),
    ]
    spec = load_text(new)
    assert spec.control.balance.Q[1][1] == 2.5 and spec.control.balance.R[0][0] == 0.25
    with pytest.raises(KeyError):
        replace_numbers(PENDULUM, {"control.balance.Q.7": 1.0})


@pytest.mark.parametrize("value", [1e5, 2.178e4, 0.1 + 0.2, -3.0, 7e-12, 123456789.0])
def test_literals_read_back_exactly(value: float) -> None:
    data, _ = read_yaml(f"x: {literal(value)}\n", "<t>")
    assert isinstance(data["x"], float | int) and data["x"] == value


def test_rounded_to_four_digits() -> None:
    assert rounded(3.14159265) == 3.142 and rounded(0.000123456) == 0.0001235
    assert rounded(0.0) == 0.0


# -- the search space -------------------------------------------------------------------------
def test_default_space_per_law() -> None:
    data, _ = read_yaml(PENDULUM, "<t>")
    space = {p.key: p for p in search_space(load_text(PENDULUM), data)}
    assert sorted(space) == [
        "control.balance.Q.0",
        "control.balance.Q.1",
        "control.balance.R",
        "control.swingup.gains.kE",
        "control.swingup.gains.kT",
    ]
    q0 = space["control.balance.Q.0"]
    assert (q0.low, q0.high, q0.log, q0.value) == (1.0, 100.0, True, 10.0)
    ke = space["control.swingup.gains.kE"]
    assert (ke.low, ke.high, ke.log) == (1.0, 3.0, False)


def test_tune_section_replaces_the_defaults() -> None:
    text = PENDULUM + "tune:\n  control.balance.R: {low: 0.1, high: 10, scale: log}\n"
    data, _ = read_yaml(text, "<t>")
    (p,) = search_space(load_text(text), data)
    assert (p.key, p.low, p.high, p.log, p.value) == ("control.balance.R", 0.1, 10.0, True, 1.0)


@pytest.mark.parametrize(
    "section, key, words",
    [
        ("  control.balance.Q.5: {low: 1, high: 2}", "tune.control.balance.Q.5", "plain number"),
        ("  control.balance.R: {low: 2, high: 1}", "tune.control.balance.R", "below"),
        ("  control.balance.R: {low: 0, high: 1, scale: log}", "tune.control.balance.R.low", "log"),
        (
            "  control.balance.R: {low: 1, high: 2, scale: cubic}",
            "tune.control.balance.R.scale",
            "linear or log",
        ),
        ("  control.balance.R: {low: 1}", "tune.control.balance.R", "expected"),
        ("  name: {low: 1, high: 2}", "tune.name", "plain number"),
    ],
)
def test_bad_tune_section_is_one_line(tmp_path, capsys, section, key, words) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(PENDULUM + "tune:\n" + section + "\n")
    assert main(["tune", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().split("\n")
    assert len(err) == 1 and f": {key}: " in err[0] and words in err[0], err
    assert not (tmp_path / "out").exists()


# -- executors give the same sweep -----------------------------------------------------------
def _same(a, b) -> None:
    assert np.array_equal(a.ok, b.ok) and np.array_equal(a.diverged, b.diverged)
    assert np.array_equal(a.settle, b.settle, equal_nan=True)
    assert a.reasons == b.reasons


def test_local_processes_equal_in_process(pendulum) -> None:
    one = sweep(pendulum, STEPS, seed=1000, executor=InProcess(), progress=False)
    two = sweep(pendulum, STEPS, seed=1000, executor=LocalProcesses(2), progress=False)
    _same(one, two)


def _certificates(folder: Path) -> dict[str, Path]:
    """A self-signed CA and one certificate it signed (for the scheduler, the workers and the
    client alike), as PEM files in ``folder``: ``ca``, ``cert``, ``key``."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import NameOID

    now = datetime.datetime.now(datetime.UTC)

    def certificate(subject: str, issuer: str, public, signer, ca: bool):
        name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, subject)])
        return (
            x509.CertificateBuilder()
            .subject_name(name)
            .issuer_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, issuer)]))
            .public_key(public)
            .serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(minutes=5))
            .not_valid_after(now + datetime.timedelta(days=1))
            .add_extension(x509.BasicConstraints(ca=ca, path_length=None), critical=True)
            .add_extension(x509.SubjectAlternativeName([x509.DNSName("localhost")]), False)
            .sign(signer, hashes.SHA256())
        )

    ca_key, key = ec.generate_private_key(ec.SECP256R1()), ec.generate_private_key(ec.SECP256R1())
    ca = certificate("modelgen test CA", "modelgen test CA", ca_key.public_key(), ca_key, True)
    cert = certificate("localhost", "modelgen test CA", key.public_key(), ca_key, False)
    pem = serialization.Encoding.PEM
    files = {"ca": folder / "ca.pem", "cert": folder / "cert.pem", "key": folder / "key.pem"}
    files["ca"].write_bytes(ca.public_bytes(pem))
    files["cert"].write_bytes(cert.public_bytes(pem))
    files["key"].write_bytes(
        key.private_bytes(pem, serialization.PrivateFormat.PKCS8, serialization.NoEncryption())
    )
    return files


@pytest.fixture(scope="module")
def certificates(tmp_path_factory) -> dict[str, Path]:
    return _certificates(tmp_path_factory.mktemp("tls"))


@pytest.fixture(scope="module")
def tls_cluster(certificates):
    """Two worker processes (with nannies) and their scheduler on the loopback, every link TLS
    with the test's own CA: what ``--scheduler tls://`` reaches."""
    import distributed

    ca, cert, key = (str(certificates[k]) for k in ("ca", "cert", "key"))
    security = distributed.Security(
        tls_ca_file=ca,
        tls_scheduler_cert=cert,
        tls_scheduler_key=key,
        tls_worker_cert=cert,
        tls_worker_key=key,
        tls_client_cert=cert,
        tls_client_key=key,
        require_encryption=True,
    )
    with distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        dashboard_address=None,
        security=security,
        protocol="tls://",
        host="127.0.0.1",
    ) as lc:
        yield lc, security


@pytest.fixture(scope="module")
def cluster(tls_cluster):
    import distributed

    lc, security = tls_cluster
    assert lc.scheduler_address.startswith("tls://127.0.0.1:")
    with distributed.Client(lc.scheduler_address, security=security) as client:
        yield client


@pytest.mark.dask
def test_dask_cluster_equals_in_process(pendulum, cluster) -> None:
    one = sweep(pendulum, STEPS, seed=1000, executor=InProcess(), progress=False, estimator=True)
    dask = sweep(
        pendulum, STEPS, seed=1000, executor=DaskCluster(cluster), progress=False, estimator=True
    )
    _same(one, dask)


class _KillAWorker(DaskCluster):
    """Kills one worker process (SIGKILL) as soon as the first result arrives."""

    killed: list[int]

    def map(self, job, built, tasks, record):
        self.killed = []

        def kill_then_record(r):
            if not self.killed:
                pids = self.client.run(os.getpid)
                victim = sorted(pids.values())[0]
                os.kill(victim, signal.SIGKILL)
                self.killed.append(victim)
            record(r)

        super().map(job, built, tasks, kill_then_record)


@pytest.mark.dask
def test_a_worker_that_dies_mid_sweep_changes_nothing(pendulum, cluster) -> None:
    one = sweep(pendulum, 3, seed=1000, executor=InProcess(), progress=False)
    ex = _KillAWorker(cluster)
    dask = sweep(pendulum, 3, seed=1000, executor=ex, progress=False)
    assert ex.killed, "no worker was killed"
    _same(one, dask)


def _tune_args(model: Path, out: Path, trials: int) -> list[str]:
    """``tune`` on the small pendulum: short sweeps, one process, no progress bar."""
    return [
        "tune",
        str(model),
        "--trials",
        str(trials),
        "--steps",
        str(STEPS),
        "--jobs",
        "1",
        "--out",
        str(out),
        "--quiet",
    ]


# -- the search and its store -------------------------------------------------------------------
@pytest.mark.timeout(LONG_TIMEOUT)
def test_search_writes_the_best_model_and_its_score_reproduces(model, tmp_path, capsys) -> None:
    out = tmp_path / "q" / "a?b"  # a '?' is part of the folder's name, not a URL's query
    assert main(_tune_args(model, out, trials=3)) == 0
    assert (out / "tune.db").is_file() and not (tmp_path / "q" / "a").exists()
    stdout = capsys.readouterr().out
    assert "wrote" in stdout and "tune_pendulum_tuned.yaml" in stdout
    summary = json.loads((out / "tune.json").read_text())
    trials = summary["trials"]
    assert [t["number"] for t in trials] == [0, 1, 2]
    first = trials[0]["values"]  # the file's own numbers are tried first
    assert first == {
        "control.balance.Q.0": 10.0,
        "control.balance.Q.1": 1.0,
        "control.balance.R": 1.0,
        "control.swingup.gains.kE": 2.0,
        "control.swingup.gains.kT": 1.0,
    }
    best = max(trials, key=lambda t: (t["score"], -t["number"]))
    assert summary["best"] == best["number"]
    tuned = (out / "tune_pendulum_tuned.yaml").read_text()
    assert "# angle, rate" in tuned  # the user's comments stay
    spec = load_text(tuned)
    assert spec.control.swingup.gains["kE"] == best["values"]["control.swingup.gains.kE"]
    again = evaluate(
        PENDULUM, "pendulum.yaml", best["values"], TuneSettings(steps=STEPS), InProcess()
    )
    assert again.score == best["score"] and again.means == best["means"]
    assert (out / "tune.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "**best**" in (out / "tune.md").read_text()
    # a second search into the same store is refused without --resume
    assert main(["tune", str(model), "--trials", "3", "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().split("\n")
    assert len(err) == 1 and "--resume" in err[0], err


def _complete(out: Path) -> list[tuple[int, dict, float]]:
    import optuna

    storage = store_url(out)
    summaries = optuna.get_all_study_summaries(storage)
    if not summaries:  # the store is there, the study not yet
        return []
    (summary,) = summaries
    study = optuna.load_study(study_name=summary.study_name, storage=storage)
    done = study.get_trials(states=(optuna.trial.TrialState.COMPLETE,))
    return sorted((t.number, t.params, t.value) for t in done)


def _count(out: Path, state: str) -> int:
    """Trials in ``state`` in the store, read without touching its schema (the search may be
    creating it right now)."""
    import sqlite3

    try:
        with sqlite3.connect(f"file:{out / 'tune.db'}?mode=ro", uri=True) as db:
            return db.execute("SELECT count(*) FROM trials WHERE state = ?", (state,)).fetchone()[0]
    except sqlite3.Error:
        return 0


def _drawn_and_running(out: Path) -> int:
    """Parameters the running trial has drawn (0 when none runs, or the store is not ready)."""
    import sqlite3

    try:
        with sqlite3.connect(f"file:{out / 'tune.db'}?mode=ro", uri=True) as db:
            return db.execute(
                "SELECT count(*) FROM trial_params JOIN trials USING (trial_id)"
                " WHERE trials.state = 'RUNNING'"
            ).fetchone()[0]
    except sqlite3.Error:
        return 0


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.timeout(LONG_TIMEOUT)
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT], ids=["kill-9", "ctrl-c"])
def test_stopped_then_resumed_loses_and_repeats_no_finished_trial(model, tmp_path, sig) -> None:
    out = tmp_path / "out"
    # 8 trials, stopped after 2: the 5 or so seconds the rest takes are the slack a loaded
    # machine needs between seeing the third trial run and the signal arriving
    trials = 8
    cmd = [sys.executable, "-m", "modelgen", *_tune_args(model, out, trials=trials)]
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    # Ctrl-C as at a terminal: a process started in the background of a shell (a CI runner's,
    # say) inherits SIGINT ignored, and Python then never raises KeyboardInterrupt
    proc = subprocess.Popen(
        cmd,
        cwd=tmp_path,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        preexec_fn=_default_sigint,
    )
    data, _ = read_yaml(PENDULUM, "pendulum.yaml")
    numbers = len(search_space(load_text(PENDULUM), data))
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            pytest.fail(f"the search ended before it was killed: {proc.stderr.read()}")
        # killed mid-trial, once the running trial has drawn its whole candidate
        if _count(out, "COMPLETE") >= 2 and _drawn_and_running(out) == numbers:
            break
    else:
        proc.kill()
        pytest.fail("no trial was seen running with its whole candidate drawn")
        time.sleep(0.2)
    os.kill(proc.pid, sig)
    proc.wait(timeout=120)
    if sig == signal.SIGINT:  # Ctrl-C: one line, the shell's status for an interrupt
        err = proc.stderr.read().decode().strip().split("\n")
        assert proc.returncode == 130 and err == ["error: interrupted"], (proc.returncode, err)
    before = _complete(out)
    assert 2 <= len(before) < trials
    resumed = subprocess.run(
        [*cmd, "--resume"], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600
    )
    assert resumed.returncode == 0, resumed.stderr
    after = _complete(out)
    assert len(after) == trials
    assert after[: len(before)] == before  # every finished trial kept, unchanged
    params = [json.dumps(p, sort_keys=True) for _, p, _ in after]
    assert len(set(params)) == len(params), "a finished trial was run again"
    import optuna

    storage = store_url(out)
    (summary,) = optuna.get_all_study_summaries(storage)
    trials = optuna.load_study(study_name=summary.study_name, storage=storage).trials
    (interrupted,) = [t for t in trials if t.state == optuna.trial.TrialState.FAIL]
    assert json.dumps(interrupted.params, sort_keys=True) in params, "not run again"


def test_only_a_trial_that_drew_its_whole_candidate_is_run_again() -> None:
    import optuna

    from modelgen.tune.search import _requeue_interrupted

    optuna.logging.set_verbosity(optuna.logging.ERROR)
    study = optuna.create_study(direction="maximize")
    dist = optuna.distributions.FloatDistribution(0.0, 1.0)
    whole = study.ask({"a": dist, "b": dist})  # stopped after drawing a and b
    part = study.ask({"a": dist})  # stopped while still drawing
    study.tell(whole, state=optuna.trial.TrialState.FAIL)
    study.tell(part, state=optuna.trial.TrialState.FAIL)
    running = study.ask({"a": dist, "b": dist})  # left running by a killed search
    _requeue_interrupted(study, {"a", "b"})
    state = optuna.trial.TrialState
    queued = [t.system_attrs["fixed_params"] for t in study.get_trials(states=(state.WAITING,))]
    assert queued == [whole.params, running.params]
    assert study.trials[running.number].state == state.FAIL
    _requeue_interrupted(study, {"a", "b"})  # queued already: not twice
    assert len(study.get_trials(states=(state.WAITING,))) == 2


def test_scheduler_address_is_checked(model, tmp_path, capsys) -> None:
    assert (
        main(["tune", str(model), "--scheduler", "localhost:1", "--out", str(tmp_path / "o")]) == 2
    )
    assert "tcp://" in capsys.readouterr().err


def test_a_candidate_the_design_refuses_scores_zero(tmp_path) -> None:
    t = evaluate(
        PENDULUM, "p.yaml", {"control.balance.R": -1.0}, TuneSettings(steps=STEPS), InProcess()
    )
    assert t.score == 0.0 and t.reason and "control.balance.R" in t.reason
    assert build_text(PENDULUM).design is not None


# -- the cluster: TLS, a task that never returns, what a worker returns -------------------------
def _tls_args(model: Path, out: Path, address: str, certificates: dict[str, Path]) -> list[str]:
    """``tune`` of one trial on the TLS cluster at ``address``, with the test's certificates."""
    args = _tune_args(model, out, trials=1)
    at = args.index("--jobs")
    args[at : at + 2] = ["--scheduler", address]
    for option, name in (("--tls-ca-file", "ca"), ("--tls-cert", "cert"), ("--tls-key", "key")):
        args += [option, str(certificates[name])]
    return args


@pytest.mark.dask
def test_tune_over_tls_with_the_users_certificates(
    model, tmp_path, certificates, tls_cluster, capsys
) -> None:
    lc, _ = tls_cluster
    out = tmp_path / "out"
    assert main(_tls_args(model, out, lc.scheduler_address, certificates)) == 0
    assert "error" not in capsys.readouterr().err
    (trial,) = json.loads((out / "tune.json").read_text())["trials"]
    again = evaluate(
        PENDULUM, "pendulum.yaml", trial["values"], TuneSettings(steps=STEPS), InProcess()
    )
    assert trial["reason"] is None and trial["score"] == again.score > 0
    assert trial["means"] == again.means


def test_tls_settings_come_from_dasks_configuration(certificates) -> None:
    import argparse

    import dask
    import distributed  # noqa: F401 - its configuration's defaults, before they are changed

    from modelgen.cli import _security

    args = argparse.Namespace(scheduler="tls://127.0.0.1:1", tls_ca_file=None, tls_cert=None)
    args.tls_key = None
    config = {
        "distributed.comm.tls.ca-file": str(certificates["ca"]),
        "distributed.comm.tls.client.cert": str(certificates["cert"]),
        "distributed.comm.tls.client.key": str(certificates["key"]),
    }
    with dask.config.set(config):
        security = _security(args)
    assert security.tls_ca_file == str(certificates["ca"]) and security.require_encryption
    assert security.tls_client_key == str(certificates["key"])


@pytest.mark.parametrize(
    "extra, key, words",
    [
        (["--scheduler", "tls://127.0.0.1:1"], "--scheduler", "needs --tls-ca-file and --tls-cert"),
        (
            ["--scheduler", "tls://127.0.0.1:1", "--tls-ca-file", "CA"],
            "--tls-ca-file",
            "no such file",
        ),
        (["--scheduler", "tcp://127.0.0.1:1", "--tls-cert", "C"], "--tls-cert", "tls://"),
        (["--tls-key", "K"], "--tls-key", "only with a tls://"),
        (
            ["--scheduler", "tls://127.0.0.1:1", "--task-timeout", "0"],
            "--task-timeout",
            "at most 86400 s",
        ),
    ],
)
def test_bad_cluster_options_are_one_line(model, tmp_path, capsys, extra, key, words) -> None:
    out = tmp_path / "o"
    with pytest.MonkeyPatch.context() as m:
        m.chdir(tmp_path)  # "CA", "C", "K": no such files here
        assert main(["tune", str(model), "--out", str(out), *extra]) == 2
    err = capsys.readouterr().err.strip().split("\n")
    assert len(err) == 1 and f": {key}: " in err[0] and words in err[0], err
    assert not out.exists()


def _first_candidate() -> str:
    """The text of trial 0: the file's own numbers, as the search writes them."""
    data, _ = read_yaml(PENDULUM, "pendulum.yaml")
    space = search_space(load_text(PENDULUM), data)
    return replace_numbers(PENDULUM, {p.key: rounded(p.value) for p in space})


@pytest.mark.dask
def test_a_task_that_never_returns_fails_its_trial_and_the_search_ends(
    model, tmp_path, cluster, monkeypatch
) -> None:
    never = _first_candidate()

    def chunk(job, tasks):  # defined here: pickled by value, the workers' own is not patched
        import time

        from modelgen.sim import executors

        while job.text == never:  # trial 0's tasks never return
            time.sleep(60)
        return executors.run_chunk(job, tasks)

    monkeypatch.setattr(executors, "run_chunk", chunk)
    # long enough for a fresh worker's first task (it imports modelgen, builds the model)
    ex = DaskCluster(cluster, timeout=10.0, retries=1)
    trials = run_search(model, tmp_path / "out", TuneSettings(trials=2, steps=STEPS), ex)
    assert [t.number for t in trials] == [0, 1]
    assert trials[0].score == 0
    assert trials[0].reason == "the cluster failed: a task ran past the 10 s timeout 2 times"
    assert trials[1].reason is None or "cluster" not in trials[1].reason, trials[1].reason


@pytest.mark.dask
def test_a_task_that_hangs_once_is_run_again(pendulum, tmp_path, cluster, monkeypatch) -> None:
    marker = str(tmp_path / "hung")

    def chunk(job, tasks):
        import os
        import time

        from modelgen.sim import executors

        try:  # the first task to start, alone, never returns
            os.close(os.open(marker, os.O_CREAT | os.O_EXCL))
        except FileExistsError:
            return executors.run_chunk(job, tasks)
        while True:
            time.sleep(60)

    monkeypatch.setattr(executors, "run_chunk", chunk)
    one = sweep(pendulum, STEPS, seed=1000, executor=InProcess(), progress=False)
    ex = DaskCluster(cluster, timeout=10.0, retries=1)
    dask = sweep(pendulum, STEPS, seed=1000, executor=ex, progress=False)
    assert Path(marker).exists()
    _same(one, dask)


def test_a_local_run_that_hangs_once_is_run_again(pendulum, tmp_path, monkeypatch) -> None:
    marker = tmp_path / "hung"
    real = executors.run_task

    def run(task):  # the forked processes inherit it
        try:  # the first run to start, alone, never returns
            os.close(os.open(marker, os.O_CREAT | os.O_EXCL))
        except FileExistsError:
            return real(task)
        while True:
            time.sleep(60)

    one = sweep(pendulum, STEPS, seed=1000, executor=InProcess(), progress=False)
    monkeypatch.setattr(executors, "run_task", run)
    local = sweep(pendulum, STEPS, seed=1000, executor=LocalProcesses(2, 2.0, 1), progress=False)
    assert marker.exists()
    _same(one, local)


def test_a_local_run_that_never_returns_is_given_up(pendulum, monkeypatch) -> None:
    real = executors.run_task

    def run(task):
        while task == (0, 1):
            time.sleep(60)
        return real(task)

    monkeypatch.setattr(executors, "run_task", run)
    with pytest.raises(TaskFailed, match="within the 1 s timeout, 2 times"):
        sweep(pendulum, STEPS, seed=1000, executor=LocalProcesses(2, 1.0, 1), progress=False)


@pytest.mark.dask
def test_a_worker_that_returns_no_plain_results_fails_the_trial(model, cluster, monkeypatch):
    def chunk(job, tasks):  # a pickled object, not the JSON text of the results
        return [(t[0], t[1], True, 1.0, False, None, True, False) for t in tasks]

    monkeypatch.setattr(executors, "run_chunk", chunk)
    values = {"control.balance.R": 1.0}
    ex = DaskCluster(cluster)
    t = evaluate(PENDULUM, "pendulum.yaml", values, TuneSettings(steps=STEPS), ex)
    assert t.score == 0 and t.reason == (
        "the cluster failed: a worker returned a list, not JSON text: refused"
    )


@pytest.mark.dask
def test_a_pickled_result_is_refused_before_it_is_unpickled(
    tmp_path, tls_cluster, pendulum, monkeypatch
) -> None:
    lc, security = tls_cluster
    marker = str(tmp_path / "unpickled")

    def chunk(job, tasks):  # an object whose unpickling would create the marker file
        class Payload:
            def __reduce__(self):
                return (open, (marker, "w"))

        return Payload()

    monkeypatch.setattr(executors, "run_chunk", chunk)
    ex = DaskCluster.connect(lc.scheduler_address, security)  # as --scheduler connects
    try:
        with pytest.raises(TaskFailed, match="not plain data: refused, not unpickled"):
            sweep(pendulum, STEPS, seed=1000, executor=ex, progress=False)
    finally:
        ex.close()
    assert not Path(marker).exists()


@pytest.mark.parametrize(
    "text, words",
    [
        ("[[0, 1, true, 2.5, false, null, true, false]]", None),
        ("[[0, 2, true, 2.5, false, null, true, false]]", "field 1 is not a task"),
        ("[[0, 1, 1, 2.5, false, null, true, false]]", "field 2 is not a bool"),
        ('[[0, 1, true, "2.5", false, null, true, false]]', "field 3 is not a number|none"),
        ("[[0, 1, true, 2.5, false, [1], true, false]]", "field 5 is not a text|none"),
        ("[[0, 1, true, 2.5, false, null, true]]", "of the wrong shape"),
        ('{"__reduce__": 1}', "no list of 1 results"),
        ("[[0, 1, true, 2.5", "not JSON"),
    ],
)
def test_results_are_plain_data_of_the_protocols_fields(text, words) -> None:
    if words is None:
        assert plain_results(text, [(0, 1)], RESULT_FIELDS) == [
            (0, 1, True, 2.5, False, None, True, False)
        ]
        return
    with pytest.raises(TaskFailed, match="refused|shape") as info:
        plain_results(text, [(0, 1)], RESULT_FIELDS)
    assert words in str(info.value)


@pytest.mark.parametrize(
    "result",
    [
        RunResult(0, 1, np.bool_(True), np.float64(2.5), False, None, True, np.bool_(False)),
        RunResult(3, 0, False, None, True, "lost balance", False, True),
    ],
    ids=["numpy scalars", "a failure"],
)
def test_a_result_comes_back_from_its_json_text_as_it_was(result) -> None:
    """What a worker sends (:func:`plain_text`), read back and checked by the protocol's fields,
    is the result it ran, field for field, in plain Python types (no numpy scalar)."""
    text = plain_text([result])
    (row,) = plain_results(text, [(result.criterion, result.step)], RESULT_FIELDS)
    assert RunResult(*row) == result
    assert all(type(v) in (int, float, bool, str, type(None)) for v in row), row


def test_a_realaigym_result_comes_back_from_its_json_text_as_it_was() -> None:
    from modelgen.sim import realaigym

    result = realaigym.RunResult(3, np.bool_(True), False, (0.5, np.float64(-1.0)))
    (row,) = plain_results(plain_text([result]), [(3, 0)], realaigym.RESULT_FIELDS)
    assert realaigym.RunResult(*row) == result


def test_realaigym_results_are_checked_too() -> None:
    from modelgen.sim import realaigym

    fields = realaigym.RESULT_FIELDS
    final = plain_results("[[3, true, false, [0.5, 1]]]", [(3, 0)], fields)
    assert final == [(3, True, False, (0.5, 1.0))]
    with pytest.raises(TaskFailed, match="field 3 is not a numbers"):
        plain_results('[[3, true, false, [0.5, "x"]]]', [(3, 0)], fields)


# -- one search per store -----------------------------------------------------------------------
def test_a_store_another_search_holds_is_refused(model, tmp_path, capsys) -> None:
    out = tmp_path / "out"
    out.mkdir()
    with search_lock(out):
        assert main(_tune_args(model, out, trials=1)) == 2
    err = capsys.readouterr().err.strip().split("\n")
    assert len(err) == 1 and "another search is running on it" in err[0], err
    assert not (out / "tune.db").exists()


@pytest.mark.timeout(LONG_TIMEOUT)
def test_two_searches_started_together_one_is_refused(model, tmp_path) -> None:
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "modelgen", *_tune_args(model, out, trials=5), "--resume"]
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    first = subprocess.Popen(cmd, cwd=tmp_path, env=env, stdout=subprocess.DEVNULL)
    deadline = time.monotonic() + 300
    while _count(out, "RUNNING") == 0 and first.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    second = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True)
    assert first.wait(timeout=300) == 0
    err = second.stderr.strip().split("\n")
    assert second.returncode == 2 and len(err) == 1, second.stderr
    assert "another search is running on it" in err[0]
    done = _complete(out)
    assert len(done) == 5 and len({json.dumps(p, sort_keys=True) for _, p, _ in done}) == 5
    # no trial failed: the second search took none of the first's for an interrupted one
    assert _count(out, "FAIL") == 0 and _count(out, "WAITING") == 0


def test_store_path_is_not_read_as_a_url(tmp_path) -> None:
    import optuna

    out = tmp_path / "q" / "a?b#c%41 d"
    out.mkdir(parents=True)
    optuna.logging.set_verbosity(optuna.logging.ERROR)
    optuna.create_study(storage=store_url(out), study_name="s")
    assert sorted(p.name for p in (tmp_path / "q").iterdir()) == [out.name]
    assert (out / "tune.db").is_file()
