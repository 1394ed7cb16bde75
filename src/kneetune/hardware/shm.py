"""Shared memory between the control, tuner and watchdog processes (preallocated, fixed size).

Each block is a float64 array in a file under ``/dev/shm`` (memory-mapped by
every process; the session's directory is removed at the end).  One writer
per field:

* :class:`Ring` (control -> tuner): one row per control tick, named columns
  (:data:`COLUMNS`), a write counter; the reader copies rows out and detects
  an overrun (fell behind by more than the capacity);
* :class:`Mailbox` (tuner -> control): the next impedance, with a sequence
  number that is odd while a write is in progress and a checksum, so a torn
  or half-written command (a tuner that stalls mid-write) is never applied;
  the control process reads it only at heel strikes and never blocks;
* :class:`Status` (control -> all; a few fields from the parent and the
  watchdog): heartbeat, state, trip, events;
* the virtual actpack's device registers (:mod:`kneetune.hardware.plant`).
"""

from __future__ import annotations

import math
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from kneetune.impedance import N_IMPEDANCE, Impedance

Array = NDArray[np.float64]

COLUMNS: tuple[str, ...] = (
    "t_s", "tick", "late_ms", "period_ms", "compute_us", "phase",
    "angle_rad", "velocity_rad_per_s", "motor_angle_rad", "load_own_n", "load_other_n",
    "k_target", "b_target", "theta_e_target",
    "k_cmd", "b_cmd", "theta_e_cmd",
    "k_rendered", "b_rendered", "theta_e_rendered",
    "torque_nm", "current_a", "case_temp_c", "winding_temp_c",
    "supervisor", "limits_active", "cmd_id", "heel_strikes", "plant_resets", "tuner_misses",
)
COL = {name: i for i, name in enumerate(COLUMNS)}
#: units of the ring's columns (also the Parquet logs' field metadata)
UNITS = {
    "t_s": "s", "tick": "1", "late_ms": "ms", "period_ms": "ms", "compute_us": "us", "phase": "0=STF..3=SWE",
    "angle_rad": "rad, flexion positive", "velocity_rad_per_s": "rad/s", "motor_angle_rad": "rad (output side)",
    "load_own_n": "N (-Fz)", "load_other_n": "N (-Fz)",
    "k_target": "N m/rad", "b_target": "N m s/rad", "theta_e_target": "rad",
    "k_cmd": "N m/rad", "b_cmd": "N m s/rad", "theta_e_cmd": "rad",
    "k_rendered": "N m/rad", "b_rendered": "N m s/rad", "theta_e_rendered": "rad",
    "torque_nm": "N m, flexion positive", "current_a": "A", "case_temp_c": "degC", "winding_temp_c": "degC",
    "supervisor": "0=ok else Trip code", "limits_active": "bit mask", "cmd_id": "1",
    "heel_strikes": "1", "plant_resets": "1", "tuner_misses": "1",
}


def session_dir() -> Path:
    base = "/dev/shm" if os.path.isdir("/dev/shm") and os.access("/dev/shm", os.W_OK) else tempfile.gettempdir()
    return Path(tempfile.mkdtemp(prefix="kneetune-leg-", dir=base))


def remove_session(path: Path) -> None:
    shutil.rmtree(path, ignore_errors=True)


def block(path: Path, name: str, size: int, *, create: bool) -> Array:
    """A float64 block of ``size`` in ``path/name`` (zeroed when created)."""
    f = path / f"{name}.f64"
    if create:
        arr = np.memmap(f, dtype=np.float64, mode="w+", shape=(size,))
        arr[:] = 0.0
        return arr
    return np.memmap(f, dtype=np.float64, mode="r+", shape=(size,))


class RingOverrun(RuntimeError):
    """The reader fell behind the writer by more than the ring's capacity."""


class Ring:
    """Column-major ring of control-tick rows.  Writer: the control process only."""

    def __init__(self, header: Array, data: Array, capacity: int) -> None:
        self.capacity = capacity
        self._header = header
        self.data = data.reshape(len(COLUMNS), capacity)
        #: one array per column (the control loop writes through these, no allocation)
        self.cols = tuple(self.data[i] for i in range(len(COLUMNS)))

    @classmethod
    def local(cls, capacity: int = 1 << 16) -> Ring:
        return cls(np.zeros(2), np.zeros(len(COLUMNS) * capacity), capacity)

    @classmethod
    def shared(cls, path: Path, capacity: int = 1 << 16, *, create: bool) -> Ring:
        return cls(block(path, "ring_header", 2, create=create),
                   block(path, "ring", len(COLUMNS) * capacity, create=create), capacity)

    @property
    def count(self) -> int:
        """Rows written so far."""
        return int(self._header[0])

    def commit(self) -> None:
        """Publish the row just written (its index was :attr:`count` % capacity)."""
        self._header[0] += 1

    def rows(self, start: int, stop: int) -> Array:
        """Copy of rows ``start .. stop-1`` (columns x rows); RingOverrun if overwritten."""
        if stop - start > self.capacity or self.count - start > self.capacity:
            raise RingOverrun(f"rows {start}..{stop} were overwritten (ring of {self.capacity} rows)")
        idx = np.arange(start, stop) % self.capacity
        out = self.data[:, idx].copy()
        if self.count - start > self.capacity:
            raise RingOverrun(f"rows {start}..{stop} were overwritten while read")
        return out


# -- mailbox ------------------------------------------------------------------------
_MB_SEQ = 0
_MB_ID = 1
_MB_VALUES = 2
_MB_CYCLES = _MB_VALUES + N_IMPEDANCE
_MB_SUM = _MB_CYCLES + 1
_MB_N = _MB_SUM + 1


def _checksum(cmd_id: float, values: Array, cycles: float) -> float:
    return float(cmd_id) * 1.000001 + cycles * 0.37 + float(np.sum(values * (1.0 + np.arange(N_IMPEDANCE) / 16.0)))


class Mailbox:
    """Tuner -> control: the impedance for the next heel strike."""

    def __init__(self, arr: Array) -> None:
        self._a = arr
        self._last_seen = 0.0

    @classmethod
    def local(cls) -> Mailbox:
        return cls(np.zeros(_MB_N))

    @classmethod
    def shared(cls, path: Path, *, create: bool) -> Mailbox:
        return cls(block(path, "mailbox", _MB_N, create=create))

    def post(self, cmd_id: int, impedance: Impedance, cycles: int = 1) -> None:
        """Impedance ``cmd_id`` for the next heel strike, measured over ``cycles`` gait cycles."""
        a = self._a
        a[_MB_SEQ] += 1  # odd: writing
        vals = impedance.to_vector()
        a[_MB_ID] = cmd_id
        a[_MB_VALUES:_MB_CYCLES] = vals
        a[_MB_CYCLES] = cycles
        a[_MB_SUM] = _checksum(cmd_id, vals, cycles)
        a[_MB_SEQ] += 1  # even: complete

    def begin_torn_write(self, cmd_id: int) -> None:
        """Start a write and never finish it (the tuner-stall fault's worst case)."""
        a = self._a
        a[_MB_SEQ] += 1
        a[_MB_ID] = cmd_id
        a[_MB_VALUES] = 1e9

    def poll(self) -> tuple[int, Array, int] | None:
        """A new, complete, consistent command (id, 12 values, cycles), or None.  Never blocks."""
        a = self._a
        s1 = a[_MB_SEQ]
        if s1 == self._last_seen or int(s1) % 2 == 1:
            return None
        cmd_id = a[_MB_ID]
        vals = np.array(a[_MB_VALUES:_MB_CYCLES])
        cycles = a[_MB_CYCLES]
        check = a[_MB_SUM]
        if a[_MB_SEQ] != s1 or check != _checksum(cmd_id, vals, cycles) or not 1 <= cycles <= 1000:
            return None  # torn or corrupt: try at the next heel strike
        self._last_seen = s1
        return int(cmd_id), vals, int(cycles)


# -- status -------------------------------------------------------------------------
S_HEARTBEAT = 0  #: ticks done
S_WALL = 1  #: wall time (time.monotonic) of the last tick
S_STATE = 2
S_TRIP = 3
S_TRIP_TICK = 4
S_SAFE_THETA = 5
S_LAST_GOOD = 6
S_HEEL_STRIKES = 7
S_MISSES = 8
S_REVERTS = 9
S_STOP_REQUEST = 10  #: set by the parent: stop at the next tick
S_SIGINT_WALL = 11
S_STOPPED_WALL = 12
S_EXIT = 13
S_STOP_TICK = 14
S_SIGINT_TICK = 15
S_STARTED = 16  #: the tuner posted its first command (fast mode waits for it)
S_N_EVENTS = 17
S_READY = 18  #: the control process built its devices and waits or runs
S_RT = 19  #: real-time priority granted to the control process (0: none)
S_DUE = 20  #: wall time (time.monotonic) at which the last tick was due (paced grid)
S_STOP_CAUSE = 21  #: why the control process stopped: 0 asked / ended, else the signal number, or STOP_PARENT_GONE
S_PARENT_GONE_TICK = 22  #: tick at which the control process found its parent gone (-1: never)
S_EVENTS_LOGGED = 23  #: events copied into events.jsonl so far (the tuner process, then the watchdog)
S_EVENTS = 24
EVENT_FIELDS = 6  #: kind, t_s, reason code, fault tick, safe tick, reaction in ms of wall time (-1: not measured)
MAX_EVENTS = 64
STOP_PARENT_GONE = 1000
S_N = S_EVENTS + EVENT_FIELDS * MAX_EVENTS

STATE_STARTING = 0
STATE_RUNNING = 1
STATE_TRIPPED = 2
STATE_STOPPED = 3

EVENT_TRIP = 1
EVENT_TUNER_REVERT = 2
EVENT_WATCHDOG = 3
EVENT_TUNER_MISS = 4
EVENT_PARENT_GONE = 5
EVENT_SAFE_STOP = 6  #: the control process stopped: safe impedance, actuator stopped (reason: S_STOP_CAUSE)


class Status:
    """Control -> everyone: heartbeat, state, trips and events (one writer per field)."""

    def __init__(self, arr: Array) -> None:
        self.a = arr

    @classmethod
    def local(cls) -> Status:
        return cls(np.zeros(S_N))

    @classmethod
    def shared(cls, path: Path, *, create: bool) -> Status:
        return cls(block(path, "status", S_N, create=create))

    def add_event(self, kind: int, t_s: float, reason: int, fault_tick: int, safe_tick: int,
                  wall_ms: float = -1.0) -> None:
        """Record an event (the fields are written before the count is raised: a reader never sees
        half an event).  The block holds :data:`MAX_EVENTS`; later ones are counted in
        :meth:`dropped`, never written past the end."""
        a = self.a
        n = int(a[S_N_EVENTS])
        if n < MAX_EVENTS:
            i = S_EVENTS + EVENT_FIELDS * n
            a[i] = kind
            a[i + 1] = t_s
            a[i + 2] = reason
            a[i + 3] = fault_tick
            a[i + 4] = safe_tick
            a[i + 5] = wall_ms
        a[S_N_EVENTS] = n + 1

    def dropped(self) -> int:
        """Events that did not fit in the block."""
        return max(0, int(self.a[S_N_EVENTS]) - MAX_EVENTS)

    def events(self, start: int = 0) -> list[tuple[int, float, int, int, int, float]]:
        """Events ``start ..`` (kind, t_s, reason, fault tick, safe tick, reaction [ms] or -1)."""
        a = self.a
        out = []
        for n in range(start, min(int(a[S_N_EVENTS]), MAX_EVENTS)):
            i = S_EVENTS + EVENT_FIELDS * n
            kind, t, reason, ft, st, ms = (float(v) for v in a[i:i + EVENT_FIELDS])
            out.append((int(kind), t, int(reason), int(ft), int(st), ms))
        return out

    def get(self, field: int) -> float:
        v = float(self.a[field])
        return v if math.isfinite(v) else math.nan
