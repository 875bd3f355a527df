"""Robustness of the swing-up laws side by side: each seed system with its hand-made law and with
``law: trajectory``, and the new systems that have only the trajectory law.

Runs ``modelgen robustness MODEL --out TMP`` (the swept criteria in both configurations, the
controller alone and with the generated estimator, plus the 200-plant Monte Carlo) for every
model below in turn, and tabulates per criterion the score of each law, the mean and the Monte
Carlo's success fraction. Pairs are measured in the same run of this script, on the same
machine, with the same seeds.

Then the variants of :data:`VARIANTS`: a shipped model with one edit of its file (its plan's
speed bounds taken out, a robust balance gain put in), each beside the model as shipped, by
the same criteria (or by the RealAIGym v2 protocol for the RealAIGym arm), so that what each
option of the shipped files buys is measured rather than told.

Usage: ``python3 benchmarks/swingup_laws.py [--jobs N]``; writes
``benchmarks/results/swingup_laws.md``.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: (system, the hand-made law's model, the trajectory law's model); None: no such model
PAIRS = (
    ("pendubot", "pendubot", "pendubot_trajectory"),
    ("cart-pole", "cartpole", "cartpole_trajectory"),
    ("Furuta", "furuta", "furuta_trajectory"),
    ("acrobot (Spong)", None, "spong_acrobot"),
    ("reaction wheel", None, "wheel_pendulum"),
    ("weak pendulum", None, "pendulum_weak"),
)
CONFIGS = (("alone", None), ("with estimator", "with_estimator"))

PENDUBOT_BOUNDS = "    bounds: {theta1_dot: [-12, 12], theta2_dot: [-15, 15]}\n"
#: (model, what the variant changes, the text replaced in its file, the replacement, protocol)
VARIANTS = (
    ("pendubot_trajectory", "plan speeds unbounded", PENDUBOT_BOUNDS, "", "own"),
    (
        "pendubot_trajectory",
        "balance gain robust over the swept friction and 12 ms of delay",
        "    R: 2.178e+04\n",
        "    R: 2.178e+04\n    robust: {friction: {theta1: 0.007, theta2: 0.002}, delay: 0.012}\n",
        "own",
    ),
    (
        "spong_acrobot",
        "plan speeds unbounded",
        "    bounds: {theta1_dot: [-6, 6], theta2_dot: [-12, 12]}\n",
        "",
        "own",
    ),
    (
        "realaigym_pendubot_trajectory",
        "plan speeds unbounded",
        "    bounds: {q1_dot: [-6, 6], q2_dot: [-10, 10]}\n",
        "",
        "realaigym",
    ),
)


def robustness(model: str | Path, jobs: list[str], protocol: str = "own") -> dict:
    """``modelgen robustness`` on ``models/<model>.yaml`` (or on the file ``model``): its JSON."""
    path = model if isinstance(model, Path) else ROOT / "models" / f"{model}.yaml"
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "modelgen", "robustness", str(path)]
        cmd += ["--out", tmp, "--quiet", "--protocol", protocol, *jobs]
        subprocess.run(cmd, cwd=ROOT, check=True, stdout=subprocess.DEVNULL)
        name = "realaigym.json" if protocol == "realaigym" else "robustness.json"
        return json.loads((Path(tmp) / name).read_text())


def variant_text(model: str, old: str, new: str) -> str:
    """``models/<model>.yaml`` with ``old`` replaced by ``new``."""
    text = (ROOT / "models" / f"{model}.yaml").read_text()
    if text.count(old) != 1:
        raise SystemExit(f"models/{model}.yaml: the variant's text is not there once: {old!r}")
    return text.replace(old, new)


def variant(text: str, model: str, protocol: str, jobs: list[str]) -> dict:
    """The robustness of the model file ``text`` (planned anew: a copy in a temporary folder
    has no plan beside it)."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"{model}.yaml"
        path.write_text(text)
        return robustness(path, jobs, protocol)


def plan_cell(text: str, model: str) -> str:
    """The planned swing-up of the model file ``text``: its duration and each velocity's peak."""
    sys.path.insert(0, str(ROOT))
    from modelgen.pipeline import build_text

    built = build_text(text, f"{model}.yaml")  # plans in memory
    law = built.laws.trajectory
    names = [str(s) for s in built.derived.states]
    peaks = [
        f"{n} {max(abs(r[i]) for r in law.x):.1f}"
        for i, n in enumerate(names)
        if n.endswith("_dot")
    ]
    return f"{law.duration:.2f} s; peak " + ", ".join(peaks)


def summary(d: dict, protocol: str) -> str:
    """A variant's cells: the means, joint friction, delay and Monte Carlo alone / with the
    estimator, or the RealAIGym score."""
    if protocol == "realaigym":
        return f"RealAIGym v2 score {d['score']:.3f} | - | - | -"
    a, e = scores(d, None), scores(d, "with_estimator")
    keys = ("mean", "joint friction", "delay", "Monte Carlo (200 plants, +-10 %)")
    return " | ".join(f"{a[k]:.2f} / {e[k]:.2f}" for k in keys)


def variants_table(results: dict[str, dict], jobs: list[str]) -> str:
    lines = [
        "### Variants of the shipped files",
        "",
        "Each cell *alone / with estimator*; the RealAIGym arm by its v2 protocol.",
        "",
        "| model | file | plan | mean | joint friction | delay | Monte Carlo |",
        "|---|---|---|---|---|---|---|",
    ]
    shipped: set[str] = set()
    for model, what, old, new, protocol in VARIANTS:
        if model not in shipped:
            base = results.get(model) if protocol == "own" else None
            base = base or robustness(model, jobs, protocol)
            plan = plan_cell((ROOT / "models" / f"{model}.yaml").read_text(), model)
            lines.append(f"| `{model}` | as shipped | {plan} | {summary(base, protocol)} |")
            shipped.add(model)
        text = variant_text(model, old, new)
        cells = summary(variant(text, model, protocol, jobs), protocol)
        lines.append(f"| `{model}` | {what} | {plan_cell(text, model)} | {cells} |")
    return "\n".join(lines) + "\n"


def scores(d: dict, key: str | None) -> dict[str, float]:
    part = d if key is None else d[key]
    out = {c["name"]: c["score"] for c in part["criteria"]}
    out["mean"] = part["mean_score"]
    out["Monte Carlo (200 plants, +-10 %)"] = part["monte_carlo"]["success_fraction"]
    return out


def table(results: dict[str, dict]) -> str:
    lines = []
    for system, hand, planned in PAIRS:
        for label, key in CONFIGS:
            cols = [(m, scores(results[m], key)) for m in (hand, planned) if m is not None]
            names = list(cols[-1][1])
            lines += [f"### {system}, {label}", ""]
            lines.append("| criterion | " + " | ".join(f"`{m}`" for m, _ in cols) + " |")
            lines.append("|---|" + "---|" * len(cols))
            for n in names:
                cells = " | ".join(f"{s.get(n, float('nan')):.2f}" for _, s in cols)
                lines.append(f"| {n} | {cells} |")
            lines.append("")
    return "\n".join(lines)


def main(argv: list[str]) -> None:
    models = [m for _, hand, planned in PAIRS for m in (hand, planned) if m is not None]
    results = {m: robustness(m, argv) for m in models}
    text = table(results) + "\n" + variants_table(results, argv)
    print(text)
    res = ROOT / "benchmarks" / "results" / "swingup_laws.md"
    res.write_text(
        "# Swing-up laws side by side\n\n"
        "Made by `"
        + " ".join(["python3 benchmarks/swingup_laws.py", *argv])
        + "`: `modelgen robustness` on each model (both configurations, the Monte Carlo), "
        "the hand-made law's model beside the trajectory law's.\n\n" + text
    )
    print(f"written {res.relative_to(ROOT)}")


if __name__ == "__main__":
    main(sys.argv[1:])
