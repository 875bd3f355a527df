"""A firmware run's report for a person (``modelgen firmware``): what its plot draws, its title."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from ..sim.plotting import Trace

if TYPE_CHECKING:
    from .run import FirmwareResult


def firmware_title(summary: dict[str, Any]) -> str:
    """The title of a firmware run's plot, and its line for a person: model, target, scalar,
    and whether and when it settled (``summary``: the run's ``<name>_firmware.json``)."""
    settled = summary["settle_time"] if summary["settled"] else None
    how = "not settled" if settled is None else f"settled at {settled:.2f} s"
    return f"{summary['model']} firmware on {summary['target']} ({summary['scalar']}): {how}"


def firmware_trace(result: FirmwareResult) -> Trace:
    """What the plot and the animation draw of a firmware run: its log, with the estimate."""
    return Trace(result.t, result.x, result.u, result.mode, xhat=result.xhat)
