"""What a paper table declares: how to check, count, run and write it (:mod:`kneetune.reproduce.tables` lists them)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from kneetune.experiment.config import ExperimentConfig
from kneetune.experiment.tune import ProgressReport, SimulatorFactory

OnTrial = Callable[[str, dict[str, Any]], None] | None


class RunTable(Protocol):
    def __call__(self, table: str, base: ExperimentConfig, out: Path, factory: SimulatorFactory, *, total: int,
                 on_trial: OnTrial = None, on_progress: ProgressReport | None = None,
                 tuners: tuple[str, ...] | None = None, criterion: str | None = None) -> dict[str, Any]: ...


@dataclass(frozen=True)
class TableSpec:
    """One paper table."""

    name: str
    """The table's name (``kneetune reproduce NAME``)."""
    paper: str
    """The paper it comes from (``fpi``, ``dhdp``, ``pice``)."""
    check: Callable[..., int]
    """``check(table, base, out, what, tuners[, criterion=])``, before any work: every row's directory and
    inputs (ValueError naming the bad one); the trials in all."""
    finished: Callable[..., int]
    """``finished(table, base, out, tuners[, criterion=])``: trials finished in the table's directory,
    counted on disk."""
    run: RunTable
    """Run (or resume) every row; writes ``<name>.md``, ``.json`` and ``.png``; returns the JSON document."""
    markdown: Callable[[dict[str, Any]], str]
    """The table's Markdown from its JSON document."""
    figure: Callable[[Path, dict[str, Any]], None] | None = None
    """The table's figure from its JSON document (None: the rows draw their own)."""
    by_tuner: bool = False
    """``--tuners`` selects rows (each row is one registered tuner's)."""
    criteria: bool = False
    """``--criterion`` replaces every row's success criterion (check, finished and run take ``criterion=``)."""
