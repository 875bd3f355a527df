"""PNG plots of a closed-loop run: states, input and mode over time."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from ..control.reference import MODE_NAMES  # noqa: E402
from ..files import save_figure  # noqa: E402


def plot_run(
    run, state_names, input_names, title: str, path: Path, references: dict | None = None
) -> None:
    """Write a three-panel PNG of ``run`` to ``path``; ``references`` (state name -> x_ref at
    each tick) are drawn dashed in their state's colour."""
    fig, axes = plt.subplots(
        3, 1, figsize=(9, 8), sharex=True, gridspec_kw={"height_ratios": [3, 1.5, 1]}
    )
    for i, n in enumerate(state_names):
        (line,) = axes[0].plot(run.t, run.x[:, i], label=n, lw=1)
        if references and n in references:
            axes[0].plot(
                run.t, references[n], ls="--", lw=1, color=line.get_color(), label=f"{n} reference"
            )
    axes[0].set_ylabel("state")
    axes[0].legend(loc="upper right", fontsize=8, ncol=2)
    for j, n in enumerate(input_names):
        axes[1].step(run.t, run.u[:, j], where="post", label=n, lw=1)
    axes[1].set_ylabel("input")
    axes[1].legend(loc="upper right", fontsize=8)
    axes[2].step(run.t, run.mode, where="post", color="k", lw=1)
    axes[2].set_yticks(list(MODE_NAMES), list(MODE_NAMES.values()))
    axes[2].set_xlabel("t [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    save_figure(fig, path, dpi=90, metadata={"Software": None})
    plt.close(fig)
