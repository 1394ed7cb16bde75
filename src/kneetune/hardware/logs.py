"""Gait logs: one Parquet file per gait cycle, written by the tuner process (never the control loop).

Each file ``cycles/cycle_NNNNNN.parquet`` holds the control ticks of one
complete cycle (heel strike to heel strike, both included), one column per
ring column (:data:`kneetune.hardware.shm.COLUMNS`: t, tick, late_ms, phase,
angle, velocity, loads, K/B/theta_e targeted, commanded and rendered,
torque, current, temperatures, supervisor state, ...).  The schema carries
the metadata a dataset needs to be reused (the offline-data schema of the
PICE issue, where it applies): ``kneetune.units`` (JSON: unit of every
column), ``kneetune.subject`` (JSON: name, body mass, height if known),
``kneetune.behavior`` (the tuner), ``kneetune.seed``, ``kneetune.source``
(``virtual`` or ``osl``), ``kneetune.cmd_id`` and ``kneetune.fell``.  The ticks
after the last complete cycle (up to a trip's safe state and the stop) are
``cycles/tail_NNNNNN.parquet`` (``kneetune.partial``, ``kneetune.stop``).  The
per-update transitions (x, u, cost, x', impedance before and after) are in
the trial's own record (:mod:`kneetune.experiment.results`).  Files are written
atomically; writing one cycle (about 330 rows, zstd) takes about a
millisecond, far inside the two cycles between updates.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from kneetune.hardware.shm import COL, COLUMNS, UNITS, Array
from kneetune.hardware.walker import CycleRows
from kneetune.report.atomic import write_atomic

_INT_COLUMNS = {"tick", "phase", "supervisor", "limits_active", "cmd_id", "heel_strikes", "plant_resets",
                "tuner_misses"}


class CycleLogger:
    """A :data:`~kneetune.hardware.walker.CycleSink` writing one Parquet file per cycle."""

    def __init__(self, out_dir: str | Path, metadata: dict[str, Any]) -> None:
        self.dir = Path(out_dir) / "cycles"
        self.dir.mkdir(parents=True, exist_ok=True)
        self._meta = {f"kneetune.{k}": (v if isinstance(v, str) else json.dumps(v)) for k, v in metadata.items()}
        self._meta["kneetune.units"] = json.dumps(UNITS)
        self.written = 0
        self.last_tick = -1  #: last tick of the last complete cycle written (-1: none)
        self.after_cycle: Callable[[], None] | None = None  #: called after each cycle (the event log's sync)

    def __call__(self, cycle: CycleRows) -> None:
        self._write(self.dir / f"cycle_{cycle.index:06d}.parquet", cycle.rows, cycle.cmd_id, cycle.fell, {})
        self.last_tick = int(cycle.rows[COL["tick"], -1])
        if self.after_cycle is not None:
            self.after_cycle()

    def write_tail(self, rows: Array, *, stop: str) -> Path | None:
        """The ticks after the last complete cycle up to the control process' stop (a trip, a
        watchdog action, a signal or the end of the trial), as ``cycles/tail_NNNNNN.parquet``
        (NNNNNN: its first tick), with ``kneetune.partial = true`` and ``kneetune.stop``."""
        if rows.shape[1] == 0:
            return None
        first = int(rows[COL["tick"], 0])
        resets = rows[COL["plant_resets"]]
        path = self.dir / f"tail_{first:06d}.parquet"
        self._write(path, rows, int(rows[COL["cmd_id"], 0]), bool(resets[-1] != resets[0]),
                    {"kneetune.partial": "true", "kneetune.stop": stop})
        return path

    def _write(self, path: Path, rows: Array, cmd_id: int, fell: bool, extra: dict[str, str]) -> None:
        cols = {}
        for i, name in enumerate(COLUMNS):
            v = rows[i]
            cols[name] = pa.array(v.astype("int64") if name in _INT_COLUMNS else v)
        meta = dict(self._meta)
        meta["kneetune.cmd_id"] = str(cmd_id)
        meta["kneetune.fell"] = json.dumps(fell)
        meta.update(extra)
        table = pa.table(cols).replace_schema_metadata(meta)
        write_atomic(path, lambda p: pq.write_table(table, p, compression="zstd"))
        self.written += 1
