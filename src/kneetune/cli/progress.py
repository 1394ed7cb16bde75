"""A progress bar with an ETA on stderr, for long commands (walk; tune, reproduce, bench tuning).

Shown only when stderr is a terminal and the command does not print JSON,
so pipes, logs, CI and ``--json`` stay clean.  Usage::

    with progress_bar("walking", total=cycles, unit="cycles", enabled=show_progress(json_out)) as update:
        for i in range(cycles):
            ...
            update(i + 1, status=f"resets {resets}")
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
from typing import Protocol, TextIO


class ProgressUpdate(Protocol):
    """``update(completed, status="")``: the number of units done so far, and a short status text."""

    def __call__(self, completed: int, status: str = "") -> None: ...


def show_progress(json_out: bool, stream: TextIO | None = None) -> bool:
    """Whether to draw a bar: not with ``--json``, and only when ``stream`` (stderr) is a terminal."""
    out = sys.stderr if stream is None else stream
    isatty = getattr(out, "isatty", None)
    return not json_out and callable(isatty) and bool(isatty())


def _no_progress(completed: int, status: str = "") -> None:
    del completed, status


@contextmanager
def progress_bar(
    label: str,
    total: int,
    *,
    enabled: bool,
    unit: str = "",
    stream: TextIO | None = None,
    transient: bool = True,
) -> Iterator[ProgressUpdate]:
    """A rich bar (label, bar, done/total, unit, status, elapsed, ETA) on ``stream`` (stderr).

    Yields ``update(completed, status="")``; a no-op when not ``enabled``.
    ``transient`` removes the bar when done, leaving the command's own output.
    """
    if not enabled:
        yield _no_progress
        return
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    console = Console(file=sys.stderr if stream is None else stream)
    columns = [
        TextColumn(label),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn(unit),
        TextColumn("{task.fields[status]}"),
        TimeElapsedColumn(),
        TextColumn("ETA"),
        TimeRemainingColumn(),
    ]
    with Progress(*columns, console=console, transient=transient) as bar:
        task = bar.add_task(label, total=total, status="")

        def update(completed: int, status: str = "") -> None:
            bar.update(task, completed=completed, status=status)

        yield update


class CountReport(Protocol):
    """``report(finished, total)``: units finished so far, out of ``total``."""

    def __call__(self, finished: int, total: int) -> None: ...


@contextmanager
def counting_bar(label: str, *, enabled: bool, unit: str = "", stream: TextIO | None = None,
                 transient: bool = True) -> Iterator[CountReport]:
    """A :func:`progress_bar` drawn from the first ``report(finished, total)`` on, with that total.

    For commands whose total is known only once their checks are done (e.g. a
    resumed run: the trials already finished count as done), so that a
    refused command draws nothing.
    """
    with ExitStack() as stack:
        update: list[ProgressUpdate] = []

        def report(finished: int, total: int) -> None:
            if not enabled:
                return
            if not update:
                update.append(stack.enter_context(
                    progress_bar(label, total, enabled=True, unit=unit, stream=stream, transient=transient)))
            update[0](finished)

        yield report
