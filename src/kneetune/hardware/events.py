"""The incident record of a leg run: ``DIR/events.jsonl``, one JSON object per line.

Every fault, supervisor trip, safe-state entry, tuner miss, watchdog action,
signal and the parent's death is a line, with the leg's time (``t_s``, the
control tick over the rate), the control ``tick`` and the wall clock
(``wall_utc``).  Kinds (``event``):

``started``, ``fault`` (an injected fault first showed in a reading),
``trip`` (the supervisor latched), ``safe_state`` (the safe impedance was
commanded: ``source`` supervisor, watchdog or control, ``reaction_ticks``
from the fault), ``tuner_miss``, ``tuner_revert`` (the initial impedance
restored), ``watchdog`` (the control process stopped ticking: safe state
written into the actpack, control process killed), ``parent_gone`` (the
command that started the leg died), ``signal``, ``stopped``.

The control loop does no file I/O: it records events in the shared status
block (:mod:`kneetune.hardware.shm`) and the tuner process copies them here
at every gait cycle and at the end (:meth:`EventLog.sync`); when the tuner
process is gone, the watchdog writes what is left.  Each line is one
``write(2)`` on a file opened with ``O_APPEND`` and is fsync'ed, so
concurrent writers never interleave within a line and a crash loses at most
the line being written.
"""

from __future__ import annotations

import json
import math
import os
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from kneetune.hardware.shm import (
    EVENT_PARENT_GONE,
    EVENT_SAFE_STOP,
    EVENT_TRIP,
    EVENT_TUNER_MISS,
    EVENT_TUNER_REVERT,
    EVENT_WATCHDOG,
    S_EVENTS_LOGGED,
    STOP_PARENT_GONE,
    Status,
)
from kneetune.hardware.supervisor import Trip

EVENTS_NAME = "events.jsonl"


def append_line(path: Path, record: dict[str, Any]) -> None:
    """Append one JSON line atomically (one write on an O_APPEND descriptor, then fsync)."""
    data = (json.dumps(record, allow_nan=False, sort_keys=False) + "\n").encode()
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT | os.O_CLOEXEC, 0o644)
    try:
        os.write(fd, data)
        os.fsync(fd)
    finally:
        os.close(fd)


def read_events(path: str | Path) -> list[dict[str, Any]]:
    """The records of an ``events.jsonl`` (a last line cut by a crash is skipped)."""
    out = []
    for line in Path(path).read_text().splitlines():
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return out


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="milliseconds")


def status_records(event: tuple[int, float, int, int, int, float], rate_hz: float) -> list[dict[str, Any]]:
    """The ``events.jsonl`` lines of one status-block event."""
    kind, t_s, reason, fault_tick, safe_tick, wall_ms = event
    dt = 1.0 / rate_hz
    out: list[dict[str, Any]] = []
    if kind == EVENT_TRIP:
        if fault_tick >= 0:
            out.append({"event": "fault", "tick": fault_tick, "t_s": fault_tick * dt,
                        "detail": "the injected fault first showed in a reading"})
        out.append({"event": "trip", "tick": safe_tick, "t_s": t_s, "reason": Trip(reason).text,
                    "code": int(reason), "source": "supervisor"})
        out.append({"event": "safe_state", "tick": safe_tick, "t_s": t_s, "source": "supervisor",
                    "reaction_ticks": safe_tick - fault_tick if fault_tick >= 0 else None})
    elif kind == EVENT_WATCHDOG:
        out.append({"event": "fault", "tick": fault_tick, "t_s": fault_tick * dt,
                    "detail": "the control process stopped ticking after this many ticks"})
        out.append({"event": "watchdog", "tick": fault_tick, "t_s": t_s, "reason": Trip.WATCHDOG.text,
                    "action": "safe impedance written into the actpack, control process killed",
                    "wall_ms": round(wall_ms, 3) if math.isfinite(wall_ms) and wall_ms >= 0 else None})
        out.append({"event": "safe_state", "tick": safe_tick, "t_s": safe_tick * dt, "source": "watchdog",
                    "reaction_ticks": safe_tick - fault_tick})
    elif kind == EVENT_TUNER_MISS:
        out.append({"event": "tuner_miss", "tick": safe_tick, "t_s": t_s, "misses": reason,
                    "detail": "no answer from the tuner at a heel strike where one was due: the last "
                              "validated impedance is kept"})
    elif kind == EVENT_TUNER_REVERT:
        out.append({"event": "tuner_revert", "tick": safe_tick, "t_s": t_s,
                    "detail": "tuner missed its heel strikes: initial impedance restored"})
    elif kind == EVENT_SAFE_STOP:
        cause = ("the command that started the leg died" if reason == STOP_PARENT_GONE
                 else f"signal {reason}" if reason else "stop requested (end of the trial, a trip's hold, "
                 "or the tuner process stopping)")
        out.append({"event": "safe_state", "tick": safe_tick, "t_s": t_s, "source": "control",
                    "detail": f"control process stopped: safe impedance commanded, actuator stopped ({cause})"})
    elif kind == EVENT_PARENT_GONE:
        out.append({"event": "parent_gone", "tick": safe_tick, "t_s": t_s,
                    "detail": "the command that started the leg died: the control process stops"})
    return out


class EventLog:
    """``DIR/events.jsonl`` of one leg run; :meth:`sync` copies the status block's new events."""

    def __init__(self, directory: str | Path, rate_hz: float) -> None:
        self.path = Path(directory) / EVENTS_NAME
        self.rate_hz = rate_hz
        self.seen = 0  #: status-block events already copied
        self._dropped_reported = 0

    def write(self, record: dict[str, Any]) -> None:
        append_line(self.path, {**record, "wall_utc": _now()})

    def sync(self, status: Status) -> int:
        """Append the status block's events not written yet; how many lines were written."""
        n = 0
        for ev in status.events(self.seen):
            for rec in status_records(ev, self.rate_hz):
                self.write(rec)
                n += 1
            self.seen += 1
            status.a[S_EVENTS_LOGGED] = self.seen
        dropped = status.dropped()
        if dropped > self._dropped_reported:
            self.write({"event": "events_dropped", "count": dropped - self._dropped_reported,
                        "detail": "more events than the status block holds"})
            self._dropped_reported = dropped
        return n
