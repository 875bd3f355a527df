"""The report of the RealAIGym v2 protocol (:mod:`modelgen.sim.realaigym`): our criteria and
score beside their published leaderboard rows, what maps to what, every level's verdicts and the
nominal run's performance metrics, as JSON and Markdown."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from ..files import write_file
from .realaigym import (
    CRITERIA,
    DELAY_MAX,
    EPS,
    MEAS_NOISE_MAX,
    PERTURBATION_AMPLITUDE,
    PERTURBATION_MIN_T_DIST,
    PERTURBATION_SIGMA,
    PERTURBATIONS_PER_JOINT,
    REPETITIONS,
    STEPS,
    T_FINAL,
    U_NOISE_MAX,
    U_RESPONSE,
    Report,
    joint_inputs,
)

#: their published leaderboard rows, with the source in its header
LEADERBOARD = Path(__file__).with_name("data") / "realaigym_leaderboard_v2.csv"


def leaderboard(robot: str | None = None) -> list[dict]:
    """Their published rows (the data file), of ``robot`` or all."""
    with LEADERBOARD.open() as f:
        rows = list(csv.DictReader(line for line in f if not line.startswith("#")))
    out = []
    for r in rows:
        if robot is None or r["robot"] == robot:
            out.append({k: (v if k in ("robot", "controller") else float(v)) for k, v in r.items()})
    return out


def leaderboard_source() -> str:
    with LEADERBOARD.open() as f:
        return " ".join(line[1:].strip() for line in f if line.startswith("#"))


def to_json(rep: Report, command: str) -> dict:
    fr = rep.fractions()
    crit = {}
    for c, title in CRITERIA:
        idx = [i for i, r in enumerate(rep.runs) if r.criterion == c]
        crit[c] = {
            "title": title,
            "fraction": fr[c],
            "runs": [
                {
                    "label": rep.runs[i].label,
                    "value": rep.runs[i].value,
                    "step": rep.runs[i].step,
                    "rep": rep.runs[i].rep,
                    "success": bool(rep.ok[i]),
                    "diverged": bool(rep.diverged[i]),
                    "final_state": list(map(float, rep.final[i])),
                }
                for i in idx
            ],
        }
    ctrl_dt = float(rep.built.spec.control.sample_time or 0.01)
    return {
        "command": command,
        "protocol": "RealAIGym v2 simulation robustness",
        "model": rep.built.spec.name,
        "settings": {
            "plant_step": ctrl_dt / rep.substeps,
            "controller_period": ctrl_dt,
            "substeps": rep.substeps,
            "t_final": T_FINAL,
            "steps": rep.steps,
            "eps": list(EPS),
            "repetitions": REPETITIONS,
            "velocity_noise": [0.0, MEAS_NOISE_MAX],
            "torque_noise": [0.0, U_NOISE_MAX],
            "torque_response": list(U_RESPONSE),
            "delay": [0.0, DELAY_MAX],
            "perturbations": {
                "per_joint": PERTURBATIONS_PER_JOINT,
                "min_t_dist": PERTURBATION_MIN_T_DIST,
                "sigma": list(PERTURBATION_SIGMA),
                "amplitude": list(PERTURBATION_AMPLITUDE),
            },
            "torque_limits": {k: list(v) for k, v in rep.built.spec.control.limits.items()},
            "pulse_joints": {
                str(i + 1): rep.built.spec.inputs[j] for i, j in joint_inputs(rep.built).items()
            },
        },
        "mapping": [{"variation": m.key, "target": m.target, "how": m.how} for m in rep.mapping],
        "criteria": crit,
        "score": rep.score,
        "performance": rep.metrics,
        "leaderboard": {"source": leaderboard_source(), "rows": leaderboard()},
    }


def _pct(x: float) -> str:
    return "n/a" if x != x else f"{100 * x:.1f}"


def to_markdown(rep: Report, command: str) -> str:
    js = to_json(rep, command)
    s = js["settings"]
    fr = rep.fractions()
    lines = [
        f"# RealAIGym v2 robustness: {rep.built.spec.name}",
        "",
        f"`{command}`",
        "",
        f"Plant RK4 step {s['plant_step'] * 1e3:g} ms ({rep.substeps} per controller period of "
        f"{s['controller_period'] * 1e3:g} ms), {T_FINAL:g} s from down, success: the final "
        f"state within {list(EPS)} of upright (angles wrapped). {rep.steps} steps per criterion"
        + ("" if rep.steps == STEPS else f" (the protocol has {STEPS})")
        + ".",
        "",
        "## Scores beside the published leaderboard (criteria in %)",
        "",
        "| controller | " + " | ".join(t for _, t in CRITERIA) + " | score |",
        "|---" * (len(CRITERIA) + 2) + "|",
        f"| **this controller ({rep.built.spec.name})** | "
        + " | ".join(_pct(fr[c]) for c, _ in CRITERIA)
        + f" | **{rep.score:.3f}** |",
    ]
    for r in js["leaderboard"]["rows"]:
        lines.append(
            f"| {r['controller']} ({r['robot']}) | "
            + " | ".join(
                f"{r[k]:g}"
                for k in (
                    "model",
                    "velocity_noise",
                    "torque_noise",
                    "torque_response",
                    "delay",
                    "perturbations",
                )
            )
            + f" | {r['score']:.3f} |"
        )
    lines += [
        "",
        f"Leaderboard source: {js['leaderboard']['source']}",
        "",
        "## Model parameters: what maps to what",
        "",
        "| their variation | here | runs passed |",
        "|---|---|---|",
    ]
    for m in rep.mapping:
        idx = [i for i, r in enumerate(rep.runs) if r.criterion == "model" and r.label == m.key]
        passed = f"{int(np.sum(rep.ok[idx]))}/{len(idx)}" if idx else "-"
        lines.append(f"| {m.key} | {m.how} | {passed} |")
    unm = [m.key for m in rep.mapping if m.target is None]
    if unm:
        lines += [
            "",
            f"Not varied (the model has no such parameter): {', '.join(unm)}; the "
            "model score is over the mapped variations only.",
        ]
    pm = rep.metrics
    lines += [
        "",
        "## Performance of the nominal run (their leaderboard metrics)",
        "",
        "| metric | value |",
        "|---|---|",
    ]
    for k in (
        "swingup_time",
        "energy",
        "max_tau",
        "integ_tau",
        "tau_cost",
        "tau_smoothness",
        "velocity_cost",
        "realai_score",
        "success",
    ):
        v = pm.get(k)
        lines.append(f"| {k} | {v if not isinstance(v, float) else f'{v:.4g}'} |")
    if "swingup_note" in pm:
        lines += ["", f"Swing-up time: {pm['swingup_note']}."]
    lines += ["", "## Per level", ""]
    for c, title in CRITERIA:
        cr = js["criteria"][c]
        by: dict[int, list] = {}
        for r in cr["runs"]:
            by.setdefault(r["step"], []).append(r)
        cells = []
        for _k, rs in sorted(by.items()):
            n = sum(r["success"] for r in rs)
            cells.append(f"{rs[0]['label']}={rs[0]['value']:.4g}: {n}/{len(rs)}")
        lines.append(f"- **{title}** ({_pct(fr[c])} %): " + "; ".join(cells))
    return "\n".join(lines) + "\n"


def write_report(rep: Report, command: str, out: Path) -> None:
    """``realaigym.json`` and ``realaigym.md`` into ``out``."""
    write_file(out / "realaigym.json", json.dumps(to_json(rep, command), indent=2) + "\n")
    write_file(out / "realaigym.md", to_markdown(rep, command))


def table(rep: Report) -> str:
    fr = rep.fractions()
    return "\n".join(
        [f"RealAIGym v2 robustness of {rep.built.spec.name}"]
        + [f"{t:>22s}  {_pct(fr[c]):>5s} %" for c, t in CRITERIA]
        + [f"{'score':>22s}  {rep.score:.3f}"]
    )
