"""The paper tables: a registry of :class:`~kneetune.reproduce.spec.TableSpec` by name, one module per paper.

``kneetune reproduce TABLE`` and the benchmarks look tables up here and never
switch on their names.  A new table is a :class:`TableSpec` in its paper's
module and its name in that module's ``SPECS``; a new paper is one module and
one line in :data:`_PAPERS`.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from kneetune.experiment.config import ExperimentConfig
from kneetune.experiment.tune import ProgressReport, SimulatorFactory
from kneetune.report.atomic import check_output_dir
from kneetune.reproduce import dhdp, fpi, pice
from kneetune.reproduce.spec import TableSpec

_PAPERS = (fpi, dhdp, pice)
REGISTRY: dict[str, TableSpec] = {spec.name: spec for paper in _PAPERS for spec in paper.SPECS}
TABLES: tuple[str, ...] = tuple(REGISTRY)
"""Every table's name, in the order ``kneetune reproduce --help`` lists them."""


def get(table: str) -> TableSpec:
    """The spec of ``table``; ValueError naming the tables otherwise."""
    if table not in REGISTRY:
        raise ValueError(f"table {table!r} is not one of {', '.join(TABLES)}")
    return REGISTRY[table]


def _criterion(criterion: str | None) -> dict[str, str]:
    """The keyword that passes ``--criterion`` to a table that takes it (none for the table's own)."""
    return {} if criterion is None else {"criterion": criterion}


def check_table(table: str, base: ExperimentConfig, out_dir: str | Path, what: str = "output directory",
                tuners: tuple[str, ...] | None = None, criterion: str | None = None) -> int:
    """Before any work: the table's files and every row's run directory and inputs; returns the
    number of trials the table holds in all (``tuners``: only their rows, for by-tuner tables;
    ``criterion``: every row's success criterion instead of the table's own, for tables that take one)."""
    spec = get(table)
    if tuners is not None and not spec.by_tuner:
        by_tuner = sorted({s.paper.upper() for s in REGISTRY.values() if s.by_tuner})
        raise ValueError(f"--tuners applies to the {', '.join(by_tuner)} tables, not to {table!r}")
    if criterion is not None and not spec.criteria:
        takes = sorted({s.paper.upper() for s in REGISTRY.values() if s.criteria})
        raise ValueError(f"--criterion applies to the {', '.join(takes)} tables, not to {table!r} "
                         "(its paper's own protocol)")
    out = Path(out_dir)
    check_output_dir(out, what, files=tuple(f"{table}.{ext}" for ext in ("md", "json", "png")))
    return spec.check(table, base, out, what, tuners, **_criterion(criterion))


def table_finished(table: str, base: ExperimentConfig, out_dir: str | Path,
                   tuners: tuple[str, ...] | None = None, criterion: str | None = None) -> int:
    """Trials of ``table`` finished in ``out_dir`` (every row, counted on disk)."""
    return get(table).finished(table, base, Path(out_dir), tuners, **_criterion(criterion))


def run_table(
    table: str,
    base: ExperimentConfig,
    out_dir: str | Path,
    factory: SimulatorFactory,
    *,
    on_trial: Callable[[str, dict[str, Any]], None] | None = None,
    on_progress: ProgressReport | None = None,
    tuners: tuple[str, ...] | None = None,
    criterion: str | None = None,
) -> dict[str, Any]:
    """Run (or resume) every row of ``table`` and write ``table.md``, ``table.json`` and ``table.png``.

    Every row's directory and input is checked before the first trial
    (:func:`check_table`); ``on_progress(finished, total)`` counts the table's
    trials.  Ctrl-C raises ``RunInterrupted`` with the trials kept.
    ``tuners``: only these tuners' rows (by-tuner tables; None: every row).
    """
    out = Path(out_dir)
    total = check_table(table, base, out, tuners=tuners, criterion=criterion)
    return get(table).run(table, base, out, factory, total=total, on_trial=on_trial, on_progress=on_progress,
                          tuners=tuners, **_criterion(criterion))


def markdown(doc: dict[str, Any]) -> str:
    """A table's Markdown from its JSON document (``doc["table"]`` names the table)."""
    return get(str(doc["table"])).markdown(doc)
