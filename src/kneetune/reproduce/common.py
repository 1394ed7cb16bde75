"""What every paper table shares: per-row trial callbacks, progress over several experiments, rates as text."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from kneetune.experiment.tune import ProgressReport


def offset_progress(report: ProgressReport | None, offset: int, total: int) -> ProgressReport | None:
    """``report`` for one experiment among several: ``offset`` trials finished before it, ``total`` in all."""
    if report is None:
        return None
    call = report

    def update(finished: int, of: int) -> None:
        del of
        call(offset + finished, total)

    return update


def tag_trials(cb: Callable[[str, dict[str, Any]], None] | None, tag: str
               ) -> Callable[[dict[str, Any]], None] | None:
    """``cb(tag, summary)`` as a per-trial callback of one row (None stays None)."""
    if cb is None:
        return None
    call = cb

    def tagged(summary: dict[str, Any]) -> None:
        call(tag, summary)

    return tagged


def pct(v: float) -> str:
    """A rate as a whole percentage."""
    return f"{100 * v:.0f} %"
