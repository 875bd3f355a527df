"""Random search of balance weights, swing-up gains and switch thresholds for robustness.

Run: python3 benchmarks/robustness_tune.py MODEL [N] [SEED]   (e.g. ``pendubot 40 1``)

MODEL is ``pendubot`` (swing-up gains and switch only: its Q and R are REFERENCE.md's design),
``pendubot-lqr`` (the pendubot with Q and R free too), ``cartpole`` or ``furuta`` (Q, R, the
swing-up gains and the switch threshold).

Each candidate is the model file with its ``control`` numbers replaced (LQR ``Q``/``R``, the
swing-up gains, the switch threshold), built and swept by ``modelgen.robustness.sweep`` over
all 21 steps of every criterion -- with noise seeds (1000, 1001, ...) that differ from the ones
of the reported ``modelgen robustness`` run (1, 2, ...), so that the choice is validated on
noise it was not picked on. Objective: the mean criterion score, minus the shortfall of every
criterion below 0.5. Candidate 0 is the model file as it stands. Prints the ranking and writes
``benchmarks/results/robustness_tune_<MODEL>.json``.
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
from modelgen.robustness import sweep  # noqa: E402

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
    c = {"Q": [20, 30, 5, 1], "R": 3.0, "kp": 75.0, "kd": 14.5, "off": 0.11, "bal": 33.5,
         "ratio": 67.5 / 33.5}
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
    c = {"Q": [20, 30, 5, 1], "R": 3.0, "kp": 75.0, "kd": 14.5, "off": 0.11, "bal": 33.5,
         "ratio": 67.5 / 33.5}
    if not base:
        c["Q"] = [v * 10 ** rng.uniform(-0.5, 0.5) for v in c["Q"]]
        c["R"] = 3.0 * 10 ** rng.uniform(-0.5, 1.5)
        c["kp"] *= 10 ** rng.uniform(-0.05, 0.05)
        c["kd"] *= 10 ** rng.uniform(-0.05, 0.05)
        c["off"] += rng.uniform(-0.02, 0.02)
        c["bal"] = 33.5 * 10 ** rng.uniform(-0.5, 0.7)
        c["ratio"] = rng.uniform(1.3, 3.0)
    return c, apply_pendubot(text, c)


def apply_pendubot(text: str, c: dict) -> str:
    text = _q(text, c["Q"], c["R"])
    text = _sub(text, r"^(\s+)target: .*$", r"\1target: pi/2 - " + _num(c["off"]))
    text = _sub(text, r"^(\s+)kp: .*$", r"\1kp: " + _num(c["kp"]))
    text = _sub(text, r"^(\s+)kd: .*$", r"\1kd: " + _num(c["kd"]))
    text = _sub(text, r"^(\s+)balance_when: .*$", r"\1balance_when: cost < " + _num(c["bal"]))
    text = _sub(text, r"^(\s+)coast_when: .*$",
                r"\1coast_when: cost < " + _num(c["bal"] * c["ratio"]))
    return text


def cartpole(rng, text: str, base: bool):
    c = {"Q": [20, 0, 9, 0], "R": 1.0, "kE": 5.0, "kx": 15.5, "kv": 0.6, "th": 0.5}
    if not base:
        c["Q"] = [20 * 10 ** rng.uniform(-1, 1), 10 ** rng.uniform(-2, 1),
                  9 * 10 ** rng.uniform(-1, 1), 10 ** rng.uniform(-2, 1)]
        c["R"] = 10 ** rng.uniform(-1, 1)
        for k in ("kE", "kx", "kv"):
            c[k] *= 10 ** rng.uniform(-0.1, 0.1)
        c["th"] = rng.uniform(0.3, 0.7)
    return c, apply_cartpole(text, c)


def apply_cartpole(text: str, c: dict) -> str:
    text = _q(text, c["Q"], c["R"])
    text = _sub(text, r"^(\s+)gains: \{kE: .*\}$",
                rf"\1gains: {{kE: {_num(c['kE'])}, kB: 85000, kx: {_num(c['kx'])}, "
                rf"kv: {_num(c['kv'])}}}")
    text = _sub(text, r"^(\s+)balance_when: .*$",
                r"\1balance_when: abs(wrap(theta)) < " + _num(c["th"]))
    return text


def furuta(rng, text: str, base: bool):
    c = {"Q": [5, 50, 0.5, 1, 0], "R": 1.0, "kE": 11.0, "kp": 0.08, "kd": 0.005, "th": 0.4}
    if not base:
        c["Q"] = [5 * 10 ** rng.uniform(-1, 1), 50 * 10 ** rng.uniform(-1, 1),
                  0.5 * 10 ** rng.uniform(-1, 1), 10 ** rng.uniform(-1, 1), 0]
        c["R"] = 10 ** rng.uniform(-1, 1)
        for k in ("kE", "kp", "kd"):
            c[k] *= 10 ** rng.uniform(-0.1, 0.1)
        c["th"] = rng.uniform(0.25, 0.6)
    return c, apply_furuta(text, c)


def apply_furuta(text: str, c: dict) -> str:
    text = _q(text, c["Q"], c["R"])
    text = _sub(text, r"^(\s+)gains: \{kE: .*\}$",
                rf"\1gains: {{kE: {_num(c['kE'])}, kp: {_num(c['kp'])}, "
                rf"kd: {_num(c['kd'])}, th: {_num(c['th'])}}}")
    return text


CANDIDATES = {"pendubot": pendubot, "pendubot-lqr": pendubot_lqr, "cartpole": cartpole,
              "furuta": furuta}


def objective(scores: np.ndarray) -> float:
    return float(scores.mean() - np.clip(0.5 - scores, 0, None).sum())


def main() -> None:
    name = sys.argv[1]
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
            except ModelError as exc:
                print(f"{i:3d} rejected: {exc.format()}", flush=True)
                continue
            sc = res.scores
            rows.append({"i": i, "objective": objective(sc), "mean": float(sc.mean()),
                         "min": float(sc.min()), "candidate": cand,
                         "scores": {c.name: float(s) for c, s in zip(res.crits, sc, strict=True)}})
            print(f"{i:3d} obj {rows[-1]['objective']:.3f} mean {sc.mean():.3f} "
                  f"min {sc.min():.2f} ({time.time() - t0:.1f} s) {cand}", flush=True)
    rows.sort(key=lambda r: -r["objective"])
    out = ROOT / "benchmarks" / "results" / f"robustness_tune_{name}.json"
    out.write_text(json.dumps({"command": "python3 benchmarks/robustness_tune.py "
                               + " ".join(sys.argv[1:]), "noise_seed": TUNE_SEED,
                               "top": rows[:10]}, indent=1) + "\n")
    for r in rows[:5]:
        print(json.dumps(r))


if __name__ == "__main__":
    main()
