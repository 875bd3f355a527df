"""Random search of balance weights, swing-up gains and switch thresholds for robustness.

Run: python3 research/robustness_tune.py MODEL [N] [SEED] [OUT.json]   (e.g. ``pendubot 40 1``)
or   python3 research/robustness_tune.py friction   (the pendubot on its friction plant, see
:func:`friction`)
or   python3 research/robustness_tune.py pv MODEL PV...   (the estimator's velocity process
noise alone, see :func:`scan_pv`)
or   python3 research/robustness_tune.py latency MODEL SECONDS...   (the latency the estimator
configuration compensates, see :func:`scan_latency`)
or   python3 research/robustness_tune.py variants MODEL NAME [--seed S] EDIT...   (hand-made
variants of the model file, see :func:`variants`)

MODEL is ``pendubot`` (swing-up gains and switch only, on REFERENCE.md's continuous LQR, as
the model file was before its discrete design), ``pendubot-lqr`` (that continuous LQR with Q
and R free too), ``pendubot-dlqr`` (a discrete LQR at the 1 ms sample time, Q, R and the
switch free), ``cartpole`` or ``furuta`` (Q, R, the
swing-up gains and the switch threshold).

Each candidate is the model file with its ``control`` numbers replaced (LQR ``Q``/``R``, the
swing-up gains, the switch threshold), built and swept by ``modelgen.sim.robustness.sweep`` over
all 21 steps of every criterion -- with noise seeds (1000, 1001, ...) that differ from the ones
of the reported ``modelgen robustness`` run (1, 2, ...), so that the choice is validated on
noise it was not picked on. Both configurations are swept, the controller alone and the
controller + generated estimator (``sweep(..., estimator=True)``); objective: the average over
the two of (the mean criterion score minus the shortfall of every criterion below 0.5). The
candidates also set the estimator's process noise on the velocities (``pv``,
``control.estimator.process_noise``: how far the EKF trusts its nominal model). Candidate 0
is the model file as it stands. Prints the ranking and writes
``research/results/robustness_tune_<MODEL>.json``.
"""

from __future__ import annotations

import json
import re
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from modelgen.errors import ModelError  # noqa: E402
from modelgen.pipeline import build  # noqa: E402
from modelgen.sim.robustness import sweep  # noqa: E402

TUNE_SEED = 1000


def _num(v: float) -> str:
    return f"{v:.4g}"


def _sub(text: str, pattern: str, repl: str) -> str:
    new, n = re.subn(pattern, repl, text, count=1, flags=re.M)
    if n != 1:
        raise ValueError(f"pattern not found: {pattern}")
    return new


def _q(text: str, q, r) -> str:
    text = _sub(text, r"^(\s+)Q: \[.*\]$", r"\1Q: [" + ", ".join(map(_num, q)) + "]")
    return _sub(text, r"^(\s+)R: .*$", r"\1R: " + _num(r))


def pendubot(rng, text: str, base: bool):
    # the continuous design models/pendubot.yaml had before it moved to a discrete LQR
    c = {"method": "lqr", "Q": [20, 30, 5, 1], "R": 3.0, "kp": 75.0, "kd": 14.5, "off": 0.11,
         "bal": 33.5, "ratio": 67.5 / 33.5}
    if not base:
        # Q and R stay the REFERENCE.md design (its verified K is held by
        # tests/test_reference.py). A wide search (kp, kd x 10^+-0.15, any threshold, and Q, R
        # x 10^+-1) first: 0 of 8 candidates swung up; hence this narrower one.
        c["kp"] *= 10 ** rng.uniform(-0.1, 0.1)
        c["kd"] *= 10 ** rng.uniform(-0.1, 0.1)
        c["off"] += rng.uniform(-0.03, 0.03)
        c["bal"] = 33.5 * 10 ** rng.uniform(-0.5, 0.7)
        c["ratio"] = rng.uniform(1.3, 3.0)
    return c, apply_pendubot(text, c)


def pendubot_lqr(rng, text: str, base: bool):
    """The pendubot with its balance weights free too (changes REFERENCE.md's design)."""
    # the continuous design models/pendubot.yaml had before it moved to a discrete LQR
    c = {"method": "lqr", "Q": [20, 30, 5, 1], "R": 3.0, "kp": 75.0, "kd": 14.5, "off": 0.11,
         "bal": 33.5, "ratio": 67.5 / 33.5}
    if not base:
        c["Q"] = [v * 10 ** rng.uniform(-0.5, 0.5) for v in c["Q"]]
        c["R"] = 3.0 * 10 ** rng.uniform(-0.5, 1.5)
        c["kp"] *= 10 ** rng.uniform(-0.05, 0.05)
        c["kd"] *= 10 ** rng.uniform(-0.05, 0.05)
        c["off"] += rng.uniform(-0.02, 0.02)
        c["bal"] = 33.5 * 10 ** rng.uniform(-0.5, 0.7)
        c["ratio"] = rng.uniform(1.3, 3.0)
    return c, apply_pendubot(text, c)


def pendubot_dlqr(rng, text: str, base: bool):
    """The pendubot with a discrete LQR at its 1 ms sample time (``method: dlqr``), Q and R
    free around the document's weights, the switch thresholds around the continuous design's
    scaled by 1000 (the discrete cost-to-go sums x'Qx per 1 ms tick: S_d ~ S_c / dt)."""
    c = {"method": "dlqr", "Q": [20, 30, 5, 1], "R": 3.0, "kp": 75.0, "kd": 14.5, "off": 0.11,
         "bal": 33500.0, "ratio": 67.5 / 33.5, "pv": 2e-3}
    if not base:
        # R up to 10^4 x the document's: a linear pre-screen (the discrete loop with a
        # measurement delay of D ticks) found the delay margin growing from 2 ms (Q, R as in
        # the document) to ~30 ms as the gains shrink towards the minimum-energy stabiliser.
        c["Q"] = [v * 10 ** rng.uniform(-2, 2) for v in c["Q"]]
        c["R"] = 3.0 * 10 ** rng.uniform(0, 4)
        # the switch threshold in units of S[0,0] (the cost of a theta1 error alone): the
        # continuous design's 33.5 is 0.156 S[0,0]
        c["bal"] = _s00(text, c) * 0.156 * 10 ** rng.uniform(-0.7, 0.7)
        c["ratio"] = rng.uniform(1.3, 3.0)
        # the estimator's velocity process noise. The recorded first run (``pendubot-dlqr 60
        # 3``, seed 3) searched 10^(-2.7..1); every other seed searches only up to 0.032,
        # because above ~0.03 the firmware loop with 8192-count encoders no longer settles
        # (see models/pendubot.yaml). Seed 3 keeps the wide range so that run reproduces.
        c["pv"] = 10 ** rng.uniform(-2.7, -1.5) if len(sys.argv) > 3 and sys.argv[3] != "3" \
            else 10 ** rng.uniform(-2.7, 1)
    return c, apply_pendubot(text, c)


def _s00(text: str, c: dict) -> float:
    """S[0,0] of the discrete LQR of candidate ``c`` (thresholds are relative to it)."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "pendubot.yaml"
        path.write_text(apply_pendubot(text, dict(c, bal=1.0, ratio=2.0)))
        return float(build(path).design.balance.S[0, 0])


def _estimator_key(text: str, key: str, value: str) -> str:
    """``control.estimator.<key>`` set to ``value`` (YAML text), replacing the key where the
    estimator section has it, else adding it to the section (made at the end of the file, where
    the seed models' control section ends, when there is none)."""
    text = re.sub(rf"^    {key}: .*\n", "", text, flags=re.M)
    block = re.search(r"^  estimator:\n(    .*\n)*", text, flags=re.M)
    if block is None:
        text = text.rstrip("\n") + "\n  estimator:\n"
        block = re.search(r"^  estimator:\n(    .*\n)*", text, flags=re.M)
    return text[:block.end()] + f"    {key}: {value}\n" + text[block.end():]


def _estimator(text: str, velocities, pv: float) -> str:
    """``control.estimator.process_noise`` of the velocities set to ``pv`` (rad/s/sqrt(s)):
    how much the EKF trusts its nominal model against the measured outputs."""
    return _estimator_key(text, "process_noise",
                          "{" + ", ".join(f"{v}: {_num(pv)}" for v in velocities) + "}")


def apply_pendubot(text: str, c: dict) -> str:
    if "pv" in c:
        text = _estimator(text, ("theta1_dot", "theta2_dot"), c["pv"])
    if "method" in c:
        text = _sub(text, r"^(\s+)method: (lqr|dlqr)$", r"\1method: " + c["method"])
    text = _q(text, c["Q"], c["R"])
    text = _sub(text, r"^(\s+)target: .*$", r"\1target: pi/2 - " + _num(c["off"]))
    text = _sub(text, r"^(\s+)kp: .*$", r"\1kp: " + _num(c["kp"]))
    text = _sub(text, r"^(\s+)kd: .*$", r"\1kd: " + _num(c["kd"]))
    text = _sub(text, r"^(\s+)balance_when: .*$", r"\1balance_when: cost < " + _num(c["bal"]))
    text = _sub(text, r"^(\s+)coast_when: .*$",
                r"\1coast_when: cost < " + _num(c["bal"] * c["ratio"]))
    return text


def cartpole(rng, text: str, base: bool):
    c = {"Q": [20, 0, 9, 0], "R": 1.0, "kE": 5.0, "kx": 15.5, "kv": 0.6, "th": 0.5, "pv": 2e-3}
    if not base:
        c["Q"] = [20 * 10 ** rng.uniform(-1, 1), 10 ** rng.uniform(-2, 1),
                  9 * 10 ** rng.uniform(-1, 1), 10 ** rng.uniform(-2, 1)]
        c["R"] = 10 ** rng.uniform(-1, 1)
        for k in ("kE", "kx", "kv"):
            c[k] *= 10 ** rng.uniform(-0.1, 0.1)
        c["th"] = rng.uniform(0.3, 0.7)
        c["pv"] = 10 ** rng.uniform(-2.7, 1)
    return c, apply_cartpole(text, c)


def apply_cartpole(text: str, c: dict) -> str:
    text = _estimator(text, ("x_dot", "theta_dot"), c.get("pv", 2e-3))
    text = _q(text, c["Q"], c["R"])
    text = _sub(text, r"^(\s+)gains: \{kE: .*\}$",
                rf"\1gains: {{kE: {_num(c['kE'])}, kT: {_num(c.get('kT', 1.0))}, "
                rf"kB: {_num(c.get('kB', 85000))}, "
                rf"kx: {_num(c['kx'])}, "
                rf"kv: {_num(c['kv'])}}}")
    if "cost" in c:  # the model file's switch on the LQR cost-to-go
        text = _sub(text, r"^(\s+)balance_when: .*$", r"\1balance_when: cost < " + _num(c["cost"]))
    else:
        text = _sub(text, r"^(\s+)balance_when: .*$",
                    r"\1balance_when: abs(wrap(theta)) < " + _num(c["th"]))
    return text


def furuta(rng, text: str, base: bool):
    c = {"Q": [5, 50, 0.5, 1, 0], "R": 1.0, "kE": 11.0, "kp": 0.08, "kd": 0.005, "th": 0.4,
         "pv": 2e-3}
    if not base:
        c["Q"] = [5 * 10 ** rng.uniform(-1, 1), 50 * 10 ** rng.uniform(-1, 1),
                  0.5 * 10 ** rng.uniform(-1, 1), 10 ** rng.uniform(-1, 1), 0]
        c["R"] = 10 ** rng.uniform(-1, 1)
        for k in ("kE", "kp", "kd"):
            c[k] *= 10 ** rng.uniform(-0.1, 0.1)
        c["th"] = rng.uniform(0.25, 0.6)
        c["pv"] = 10 ** rng.uniform(-2.7, 1)
    return c, apply_furuta(text, c)


def apply_furuta(text: str, c: dict) -> str:
    text = _estimator(text, ("theta1_dot", "theta2_dot"), c.get("pv", 2e-3))
    text = _q(text, c["Q"], c["R"])
    text = _sub(text, r"^(\s+)gains: \{kE: .*\}$",
                rf"\1gains: {{kE: {_num(c['kE'])}, kT: {_num(c.get('kT', 1.0))}, "
                rf"kp: {_num(c['kp'])}, "
                rf"kd: {_num(c['kd'])}, th: {_num(c['th'])}}}")
    return text


def _local(rng, c: dict, base: bool, span: float, gains: tuple[str, ...],
           th: tuple[float, float]) -> dict:
    """``c`` perturbed around itself: Q, R x 10^+-span, ``gains`` x 10^+-0.05 (the swing-ups
    are tuned: wider fails), the energy target factor kT in 1..1.3 (an energy overshoot that
    lets the swing reach the top against friction the law does not know), the switch angle in
    ``th`` and the estimator's velocity process noise in 10^-2.7..10^0."""
    c = dict(c)
    if not base:
        c["Q"] = [q * 10 ** rng.uniform(-span, span) for q in c["Q"]]
        c["R"] *= 10 ** rng.uniform(-span, span)
        for k in gains:
            c[k] *= 10 ** rng.uniform(-0.05, 0.05)
        c["kT"] = rng.uniform(1.0, 1.3)
        c["th"] = rng.uniform(*th)
        c["pv"] = 10 ** rng.uniform(-2.7, 0)
    return c


def cartpole_local(rng, text: str, base: bool):
    c = {"Q": [20, 0, 9, 0], "R": 1.0, "kE": 5.0, "kT": 1.0, "kx": 15.5, "kv": 0.6,
         "th": 0.5, "pv": 2e-3}  # th: drawn by _local, then replaced by the cost switch
    c = _local(rng, c, base, 0.3, ("kE", "kx", "kv"), (0.3, 0.6))
    # the velocities are not weighted in the model file: try weights from 0 (base) to ~1
    c["Q"][1], c["Q"][3] = (0, 0) if base else (10 ** rng.uniform(-3, 0), 10 ** rng.uniform(-3, 0))
    # the switch: the cost-to-go threshold of the model file, x 10^+-0.3
    c["cost"] = 500.0 * (1 if base else 10 ** rng.uniform(-0.3, 0.3))
    c.pop("th")
    return c, apply_cartpole(text, c)


def furuta_local(rng, text: str, base: bool):
    c = {"Q": [5, 50, 0.5, 1, 0], "R": 1.0, "kE": 11.0, "kT": 1.2, "kp": 0.08,
         "kd": 0.005, "th": 0.5, "pv": 0.05}
    c = _local(rng, c, base, 0.3, ("kE", "kp", "kd"), (0.3, 0.6))
    c["Q"][4] = 0
    return c, apply_furuta(text, c)


CANDIDATES = {"pendubot": pendubot, "pendubot-lqr": pendubot_lqr,
              "pendubot-dlqr": pendubot_dlqr, "cartpole": cartpole,
              "furuta": furuta, "cartpole-local": cartpole_local, "furuta-local": furuta_local}


def _by_name(res) -> dict[str, float]:
    """A sweep's score per criterion name."""
    return {c.name: float(x) for c, x in zip(res.crits, res.scores, strict=True)}


def objective(scores: np.ndarray) -> float:
    return float(scores.mean() - np.clip(0.5 - scores, 0, None).sum())


def _control_section(text: str) -> str:
    i = text.index("\ncontrol:\n")
    return text[i + 1:]


def friction() -> None:
    """``python3 research/robustness_tune.py friction``: the pendubot designed on
    models/pendubot.yaml, on the models/pendubot_friction.yaml plant (the frictionless design's
    controller, the plant's friction added at run time), against the friction-aware design (
    pendubot_friction.yaml's plant with pendubot.yaml's control section, so its LQR and the
    PFL's alpha and beta include mu1, mu2) on that same plant; both from rest at down, both
    configurations (controller alone, + generated estimator). Writes
    ``research/results/robustness_friction.json``."""
    from modelgen.sim.closedloop import Disturbances, closed_loop
    from modelgen.sim.criteria import DURATION, failure, plant_step_substeps, success
    from modelgen.sim.simulate import initial_state

    plain = build(ROOT / "models" / "pendubot.yaml")
    fr_text = (ROOT / "models" / "pendubot_friction.yaml").read_text()
    mu = [0.007, 0.002]  # models/pendubot_friction.yaml, checked just below
    fb = build(ROOT / "models" / "pendubot_friction.yaml")
    assert [fb.spec.parameters["mu1"], fb.spec.parameters["mu2"]] == mu
    out: dict = {"command": "python3 research/robustness_tune.py friction", "mu": mu}
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "pendubot_friction.yaml"
        path.write_text(fr_text[:fr_text.index("\ncontrol:\n") + 1]
                        + _control_section((ROOT / "models" / "pendubot.yaml").read_text()))
        aware = build(path)
    # the frictionless K on the friction plant, linearised and sampled at upright
    K = plain.design.balance.K
    d = fb.analysis.discrete
    out["frictionless_K_on_friction_plant_max_abs_z"] = float(
        np.abs(np.linalg.eigvals(d.Ad - d.Bd @ K)).max())
    out["friction_aware_K"] = aware.design.balance.K.tolist()
    out["frictionless_K"] = K.tolist()
    for label, b, dist in (("frictionless design", plain, Disturbances(friction=tuple(mu))),
                           ("friction-aware design", aware, Disturbances())):
        loop = closed_loop(b, substeps=plant_step_substeps(b))
        for conf, est in (("controller alone", False), ("controller + estimator", True)):
            run = loop.run(initial_state(b), DURATION,
                           Disturbances(**{**dist.__dict__, "estimator": est}))
            ok, ts = success(b, run)
            first = np.flatnonzero(run.mode == 2)
            out[f"{label}, {conf}"] = {
                "success": ok, "settle_time": ts, "failure": failure(b, run, ok),
                "first_balance": float(run.t[first[0]]) if first.size else None,
                "max_abs_u": float(np.abs(run.u).max())}
            print(label, conf, out[f"{label}, {conf}"], flush=True)
    print("frictionless K on the friction plant: max |z| =",
          out["frictionless_K_on_friction_plant_max_abs_z"])
    (ROOT / "research" / "results" / "robustness_friction.json").write_text(
        json.dumps(out, indent=1) + "\n")


def friction_search(n: int, seed: int) -> None:
    """``python3 research/robustness_tune.py friction-search N SEED``: the friction-aware
    design (pendubot_friction.yaml's plant, pendubot.yaml's control section) with its swing-up
    gains and switch thresholds searched (kp, kd x 10^+-0.15, target offset +-0.05, threshold x
    10^+-1 in units of its own S[0,0], ratio 1.3..3) for a nominal swing-up from rest at down
    on its own (friction) plant, then the full robustness sweep (both configurations, tuning
    seeds) of the passing ones. Writes ``research/results/robustness_friction_search.json``."""
    from modelgen.sim.closedloop import closed_loop
    from modelgen.sim.criteria import DURATION, success
    from modelgen.sim.simulate import initial_state

    rng = np.random.default_rng(seed)
    fr_text = (ROOT / "models" / "pendubot_friction.yaml").read_text()
    src = fr_text[:fr_text.index("\ncontrol:\n") + 1] + _control_section(
        (ROOT / "models" / "pendubot.yaml").read_text())
    c0 = {"Q": [0.6428, 4.615, 4.681, 24.99], "R": 2.178e4, "kp": 75.0, "kd": 14.5,
          "off": 0.11, "bal": 7.443e5, "ratio": 1.238e6 / 7.443e5}  # pendubot.yaml as shipped
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "pendubot_friction.yaml"
        path.write_text(src)
        s00 = float(build(path).design.balance.S[0, 0])
        for i in range(n):
            c = dict(c0)
            if i:
                c["kp"] *= 10 ** rng.uniform(-0.15, 0.15)
                c["kd"] *= 10 ** rng.uniform(-0.15, 0.15)
                c["off"] += rng.uniform(-0.05, 0.05)
                c["bal"] = s00 * 0.305 * 10 ** rng.uniform(-1, 1)
                c["ratio"] = rng.uniform(1.3, 3.0)
            path.write_text(apply_pendubot(src, c))
            b = build(path)
            run = closed_loop(b, substeps=2).run(initial_state(b), DURATION)
            ok, ts = success(b, run)
            if not ok:
                continue
            res = sweep(b, jobs=2, progress=False, seed=TUNE_SEED)
            est = sweep(b, jobs=2, progress=False, seed=TUNE_SEED, estimator=True)
            rows.append({"i": i, "candidate": c, "settle_time": ts, "mean": res.mean,
                         "mean_estimator": est.mean,
                         "objective": 0.5 * (objective(res.scores) + objective(est.scores))})
            print(json.dumps(rows[-1]), flush=True)
    rows.sort(key=lambda r: -r["objective"])
    (ROOT / "research" / "results" / "robustness_friction_search.json").write_text(
        json.dumps({"command": "python3 research/robustness_tune.py " + " ".join(sys.argv[1:]),
                    "candidates": n, "passing": len(rows), "top": rows[:10]}, indent=1) + "\n")
    print(f"{len(rows)} of {n} swing up and balance", flush=True)


VELOCITIES = {"pendubot": ("theta1_dot", "theta2_dot"), "cartpole": ("x_dot", "theta_dot"),
              "furuta": ("theta1_dot", "theta2_dot")}


def _scan(model: str, label: str, values: list[float], edit) -> None:
    """The model file as it stands with one number set to each of ``values`` by
    ``edit(text, value)``; the "controller + generated estimator" sweep on the tuning seeds for
    each. Writes ``research/results/robustness_tune_<MODEL>-<label>.json``."""
    src = (ROOT / "models" / f"{model}.yaml").read_text()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for v in values:
            path = Path(tmp) / f"{model}.yaml"
            path.write_text(edit(src, v))
            est = sweep(build(path), jobs=2, progress=False, seed=TUNE_SEED, estimator=True)
            rows.append({label: v, "mean_estimator": est.mean,
                         "objective_estimator": objective(est.scores),
                         "scores_estimator": _by_name(est)})
            print(json.dumps(rows[-1]), flush=True)
    (ROOT / "research" / "results" / f"robustness_tune_{model}-{label}.json").write_text(
        json.dumps({"command": "python3 research/robustness_tune.py " + " ".join(sys.argv[1:]),
                    "noise_seed": TUNE_SEED, "rows": rows}, indent=1) + "\n")


def scan_pv(model: str, values: list[float]) -> None:
    """``python3 research/robustness_tune.py pv MODEL PV...``: only the estimator's velocity
    process noise set to each PV (``research/results/robustness_tune_<MODEL>-pv.json``)."""
    _scan(model, "pv", values, lambda text, pv: _estimator(text, VELOCITIES[model], pv))


def _latency(text: str, seconds: float) -> str:
    """``control.estimator.latency`` set to ``seconds``."""
    return _estimator_key(text, "latency", repr(seconds))


def scan_latency(model: str, values: list[float]) -> None:
    """``python3 research/robustness_tune.py latency MODEL SECONDS...``: only the latency the
    estimator configuration compensates set to each value
    (``research/results/robustness_tune_<MODEL>-latency.json``)."""
    _scan(model, "latency", values, _latency)


def variants(model: str, label: str, edits: list[str], seed: int) -> None:
    """``variants MODEL NAME [--seed S] EDIT...``: the model file as it stands, then one variant
    per EDIT, each swept in full in both configurations on noise seeds ``S, S + 1, ...`` (1:
    the reported ones, the default; 1000: the tuning ones). An EDIT is ``PATTERN=>REPLACEMENT``
    (a regular expression, ``^`` and ``$`` at line ends, its first match replaced; a backslash
    and ``n`` in REPLACEMENT make a new line), or several joined by ``;;``. Writes
    ``research/results/robustness_variants_<MODEL>-<NAME>.json``."""
    src = (ROOT / "models" / f"{model}.yaml").read_text()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for edit in ["", *edits]:
            text = src
            for one in filter(None, edit.split(";;")):
                pattern, repl = one.split("=>", 1)
                text = _sub(text, pattern, repl.replace("\\n", "\n"))
            path = Path(tmp) / f"{model}.yaml"
            path.write_text(text)
            b = build(path)
            res = sweep(b, jobs=2, progress=False, seed=seed)
            est = sweep(b, jobs=2, progress=False, seed=seed, estimator=True)
            rows.append({"edit": edit or "(the model file)",
                         "mean": res.mean, "min": float(res.scores.min()),
                         "mean_estimator": est.mean, "min_estimator": float(est.scores.min()),
                         "scores": _by_name(res), "scores_estimator": _by_name(est)})
            low = {k: (round(v, 2), round(rows[-1]["scores_estimator"][k], 2))
                   for k, v in rows[-1]["scores"].items()
                   if min(v, rows[-1]["scores_estimator"][k]) < 1}
            print(f"{res.mean:.3f} / {est.mean:.3f}  {edit or '(the model file)'}  {low}",
                  flush=True)
    out = ROOT / "research" / "results" / f"robustness_variants_{model}-{label}.json"
    out.write_text(json.dumps({"command": "python3 research/robustness_tune.py "
                               + " ".join(sys.argv[1:]), "noise_seed": seed, "rows": rows},
                              indent=1) + "\n")
    print(f"wrote {out.relative_to(ROOT)}")


def main() -> None:
    name = sys.argv[1]
    if name == "variants":
        args = sys.argv[4:]
        seed = 1
        if args[:1] == ["--seed"]:
            seed, args = int(args[1]), args[2:]
        variants(sys.argv[2], sys.argv[3], args, seed)
        return
    if name == "friction":
        friction()
        return
    if name == "friction-search":
        friction_search(int(sys.argv[2]), int(sys.argv[3]))
        return
    if name == "pv":
        scan_pv(sys.argv[2], [float(v) for v in sys.argv[3:]])
        return
    if name == "latency":
        scan_latency(sys.argv[2], [float(v) for v in sys.argv[3:]])
        return
    n = int(sys.argv[2]) if len(sys.argv) > 2 else 40
    rng = np.random.default_rng(int(sys.argv[3]) if len(sys.argv) > 3 else 0)
    model = name.split("-")[0]
    src = (ROOT / "models" / f"{model}.yaml").read_text()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(n):
            cand, text = CANDIDATES[name](rng, src, base=(i == 0))
            path = Path(tmp) / f"{model}.yaml"
            path.write_text(text)
            t0 = time.time()
            try:
                b = build(path)
                res = sweep(b, jobs=2, progress=False, seed=TUNE_SEED)
                est = sweep(b, jobs=2, progress=False, seed=TUNE_SEED, estimator=True)
            except ModelError as exc:
                print(f"{i:3d} rejected: {exc.format()}", flush=True)
                continue
            sc, se = res.scores, est.scores
            rows.append({"i": i, "objective": 0.5 * (objective(sc) + objective(se)),
                         "mean": float(sc.mean()), "min": float(sc.min()),
                         "mean_estimator": float(se.mean()), "min_estimator": float(se.min()),
                         "candidate": cand,
                         "scores": _by_name(res), "scores_estimator": _by_name(est)})
            print(f"{i:3d} obj {rows[-1]['objective']:.3f} alone {sc.mean():.3f} "
                  f"min {sc.min():.2f} | +estimator {se.mean():.3f} min {se.min():.2f} "
                  f"({time.time() - t0:.1f} s) {cand}", flush=True)
    rows.sort(key=lambda r: -r["objective"])
    # a fourth argument names the output file (so that a second search of the same MODEL does
    # not overwrite the one a model file quotes)
    out = ROOT / "research" / "results" / (sys.argv[4] if len(sys.argv) > 4
                                             else f"robustness_tune_{name}.json")
    out.write_text(json.dumps({"command": "python3 research/robustness_tune.py "
                               + " ".join(sys.argv[1:]), "noise_seed": TUNE_SEED,
                               "top": rows[:10]}, indent=1) + "\n")
    for r in rows[:5]:
        print(json.dumps(r))


if __name__ == "__main__":
    main()
