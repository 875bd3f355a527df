"""What ``modelgen tune`` writes: the best candidate as a model file, a table, a JSON summary
and a PNG of the search."""

from __future__ import annotations

import json
from pathlib import Path

from ..files import save_figure, write_file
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


def plot(trials: list[Trial], path: Path) -> None:
    """Score per trial with the best so far; per-criterion scores of the best."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    best = best_trial(trials)
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4))
    xs = [t.number for t in trials]
    a.plot(xs, [t.score for t in trials], "o", ms=4, label="trial")
    running, top = [], 0.0
    for t in trials:
        top = max(top, t.score)
        running.append(top)
    a.step(xs, running, where="post", label="best so far")
    a.set_xlabel("trial")
    a.set_ylabel("score")
    a.set_ylim(0, 1.02)
    a.legend()
    configs = list(best.criteria)
    names = list(best.criteria[configs[0]]) if configs else []
    width = 0.8 / max(1, len(configs))
    for i, c in enumerate(configs):
        b.barh(
            [j + i * width for j in range(len(names))],
            [best.criteria[c][n] for n in names],
            height=width,
            label=c,
        )
    b.set_yticks([j + width * (len(configs) - 1) / 2 for j in range(len(names))], names)
    b.set_xlim(0, 1)
    b.set_title(f"trial {best.number}: score {best.score:.3f}")
    if configs:
        b.legend()
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def write(trials: list[Trial], text: str, name: str, command: str, out: Path) -> list[Path]:
    """Every output into ``out``; returns the paths written."""
    best = best_trial(trials)
    paths = [out / f"{name}_tuned.yaml", out / "tune.md", out / "tune.json", out / "tune.png"]
    write_file(paths[0], best_model_text(text, best, command))
    write_file(paths[1], to_markdown(trials, command))
    write_file(paths[2], json.dumps(to_json(trials, command), indent=2) + "\n")
    plot(trials, paths[3])
    return paths
