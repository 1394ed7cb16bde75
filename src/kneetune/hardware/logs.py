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
(``virtual`` or ``osl``), ``kneetune.cmd_id`` and ``kneetune.fell``.  The
per-update transitions (x, u, cost, x', impedance before and after) are in
the trial's own record (:mod:`kneetune.experiment.results`).  Files are written
atomically; writing one cycle (about 330 rows, zstd) takes about a
millisecond, far inside the two cycles between updates.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from kneetune.hardware.shm import COLUMNS, UNITS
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

    def __call__(self, cycle: CycleRows) -> None:
        cols = {}
        for i, name in enumerate(COLUMNS):
            v = cycle.rows[i]
            cols[name] = pa.array(v.astype("int64") if name in _INT_COLUMNS else v)
        meta = dict(self._meta)
        meta["kneetune.cmd_id"] = str(cycle.cmd_id)
        meta["kneetune.fell"] = json.dumps(cycle.fell)
        table = pa.table(cols).replace_schema_metadata(meta)
        path = self.dir / f"cycle_{cycle.index:06d}.parquet"
        write_atomic(path, lambda p: pq.write_table(table, p, compression="zstd"))
        self.written += 1
