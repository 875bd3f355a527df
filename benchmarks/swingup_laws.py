"""Robustness of the swing-up laws side by side: each seed system with its hand-made law and with
``law: trajectory``, and the new systems that have only the trajectory law.

Runs ``modelgen robustness MODEL --out TMP`` (the swept criteria in both configurations, the
controller alone and with the generated estimator, plus the 200-plant Monte Carlo) for every
model below in turn, and tabulates per criterion the score of each law, the mean and the Monte
Carlo's success fraction. Pairs are measured in the same run of this script, on the same
machine, with the same seeds.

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


def robustness(model: str, jobs: list[str]) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "modelgen", "robustness", f"models/{model}.yaml"]
        cmd += ["--out", tmp, "--quiet", *jobs]
        subprocess.run(cmd, cwd=ROOT, check=True, stdout=subprocess.DEVNULL)
        return json.loads((Path(tmp) / "robustness.json").read_text())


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
    text = table(results)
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
