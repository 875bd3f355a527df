"""What ``modelgen tune`` writes: the best candidate as a model file, a table, a JSON summary
and a PNG of the search."""

from __future__ import annotations

import json
from pathlib import Path

from ..files import write_file
from .edit import replace_numbers
from .search import Trial, best_trial


def best_model_text(text: str, best: Trial, command: str) -> str:
    """The user's model text with the best trial's numbers, each changed line marked."""
    head = (
        f"# Tuned by `{command}`: trial {best.number}, score {best.score:.3f}; "
        "lines marked 'tuned' changed.\n"
    )
    return head + replace_numbers(text, best.values, mark=True)


def to_json(trials: list[Trial], command: str) -> dict:
    best = best_trial(trials)
    return {
        "command": command,
        "best": best.number,
        "best_score": best.score,
        "trials": [
            {
                "number": t.number,
                "score": t.score,
                "values": t.values,
                "means": t.means,
                "criteria": t.criteria,
                "reason": t.reason,
            }
            for t in trials
        ],
    }


def to_markdown(trials: list[Trial], command: str) -> str:
    best = best_trial(trials)
    keys = list(best.values)
    lines = [
        f"# Tuning: `{command}`",
        "",
        f"{len(trials)} trials; best: trial {best.number}, score {best.score:.3f}.",
        "",
        "| trial | score | alone | with estimator | " + " | ".join(keys) + " | note |",
        "|---" * (len(keys) + 5) + "|",
    ]
    for t in trials:
        mark = " **best**" if t is best else ""
        cells = [
            f"{t.number}{mark}",
            f"{t.score:.3f}",
            _fmt(t.means.get("alone")),
            _fmt(t.means.get("estimator")),
            *(f"{t.values.get(k, float('nan')):.4g}" for k in keys),
            t.reason or "",
        ]
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", f"## Scores per criterion of trial {best.number}", ""]
    configs = list(best.criteria)
    if configs:
        lines.append("| criterion | " + " | ".join(configs) + " |")
        lines.append("|---" * (len(configs) + 1) + "|")
        for name in best.criteria[configs[0]]:
            lines.append(
                f"| {name} | "
                + " | ".join(_fmt(best.criteria[c].get(name)) for c in configs)
                + " |"
            )
    return "\n".join(lines) + "\n"


def _fmt(v: float | None) -> str:
    return "" if v is None else f"{v:.3f}"


def plot(trials: list[Trial], path: Path) -> Path:
    """Score per trial with the best so far; per-criterion scores of the best
    (:func:`modelgen.sim.plotting.search_figure`)."""
    from ..sim.plotting import save, search_figure

    best = best_trial(trials)
    numbers = [t.number for t in trials]
    return save(search_figure(numbers, [t.score for t in trials], best.number, best.criteria), path)


def write(trials: list[Trial], text: str, name: str, command: str, out: Path) -> list[Path]:
    """Every output into ``out``; returns the paths written."""
    best = best_trial(trials)
    paths = [out / f"{name}_tuned.yaml", out / "tune.md", out / "tune.json", out / "tune.png"]
    write_file(paths[0], best_model_text(text, best, command))
    write_file(paths[1], to_markdown(trials, command))
    write_file(paths[2], json.dumps(to_json(trials, command), indent=2) + "\n")
    plot(trials, paths[3])
    return paths


def best_lines(best: Trial) -> str:
    """The best trial for a person: its number, score and criteria means, then its values."""
    lines = [
        f"best: trial {best.number}, score {best.score:.3f} "
        + ", ".join(f"{k} {v:.3f}" for k, v in best.means.items())
    ]
    lines += [f"  {key} = {value:.4g}" for key, value in best.values.items()]
    return "\n".join(lines)
