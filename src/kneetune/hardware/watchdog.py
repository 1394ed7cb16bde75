"""The outer watchdog: a separate process that sets the safe state when the control process stops ticking.

It polls the control process' heartbeat (:mod:`kneetune.hardware.shm`
``Status``) every ``poll_s`` (0.25 ms).  When no tick arrived for
``deadline_s`` of wall time while the loop should be running (paced: 2.5
control periods, 8.3 ms at 300 Hz, after the loop's first :data:`WARMUP_S`;
1 s before it), it

1. takes the device: on the virtual leg it writes the safe impedance
   (IMPEDANCE mode, safe K and B, theta_e at the last good angle the control
   process published) into the actpack's registers and marks them owned by
   the watchdog, so the hung control process can no longer write;
2. kills the control process (SIGKILL), which on a real leg also frees the
   actpack's serial port;
3. on a real leg, :func:`dephy_safe_state` then opens the actpack and holds
   the safe impedance (not tested on hardware: see docs/hardware.md);
4. records a ``WATCHDOG`` event.  Paced, its reaction is counted in control
   ticks of the loop's grid: the ticks that were due after the last one run,
   up to the safe state (``ceil((safe - due_next) / period)``); unpaced, the
   leg's time stands still while the control process hangs (the plant
   advances only when it ticks), so the safe state is in place before the
   next leg tick, and the wall time is given in ms beside it.

The watchdog dies with the command that started it
(:mod:`kneetune.lifeline`), but never before the control process:
when the parent is gone it asks the control process to stop (the control
process does so itself in the same tick), waits for it, takes over if it
does not stop within the deadline, and removes the session's shared memory,
which nobody else is left to remove.  SIGINT and SIGTERM do not stop it
early (a terminal or ``kill`` of the process group would otherwise end the
watchdog before the control process it watches).
"""

from __future__ import annotations

import math
import os
import signal
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from kneetune.hardware.dephy import DephyUnits
from kneetune.hardware.plant import (
    MODE_IMPEDANCE,
    OWNER_WATCHDOG,
    REG_B_UNITS,
    REG_K_UNITS,
    REG_MODE,
    REG_N,
    REG_OWNER,
    REG_POS_COUNTS,
)
from kneetune.hardware.shm import (
    EVENT_PARENT_GONE,
    EVENT_WATCHDOG,
    S_DUE,
    S_EVENTS_LOGGED,
    S_HEARTBEAT,
    S_LAST_GOOD,
    S_PARENT_GONE_TICK,
    S_STATE,
    S_STOP_REQUEST,
    S_WALL,
    STATE_RUNNING,
    STATE_STOPPED,
    STATE_TRIPPED,
    Status,
    block,
    remove_session,
)
from kneetune.hardware.supervisor import Trip
from kneetune.lifeline import die_with_parent, process_alive

#: paced deadline in control periods without a tick (2.5: the safe state 2 ticks after the stall, 3 with up to
#: 3 ms of watchdog wake-up latency; a healthy tick may be up to about 5 ms late without a take-over)
PACED_DEADLINE_PERIODS = 2.5
#: unpaced (fast) virtual leg: its ticks are not periodic and its time stands still while the control process
#: hangs (the safe state is in place before the next leg tick whatever the wall time), so the deadline only has to
#: outlast a descheduled, not real-time, process on a loaded machine (100 ms did not: load 24 on 2 cores)
UNPACED_DEADLINE_S = 1.0
#: the loop's start-up, during which the paced deadline is UNPACED_DEADLINE_S: the first ticks (the first heel
#: strike, the first log block, page faults of a fresh process) were seen 20 ms late on a lightly loaded machine,
#: which the 8.3 ms deadline took for a stall; a stall in this window is caught within 1 s
WARMUP_S = 0.5
#: how long a control process whose parent is gone may take to stop by itself
ORPHAN_GRACE_S = 0.5


@dataclass(frozen=True)
class WatchdogSpec:
    session_dir: str
    rate_hz: float
    deadline_s: float
    """Wall time without a tick after which the watchdog takes over [s]."""
    control_pid: int
    safe_stiffness_nm_per_rad: float
    safe_damping_nms_per_rad: float
    gear_ratio: float
    virtual: bool
    paced: bool = True
    parent_pid: int = 0
    """The command that started the watchdog (0: do not watch it)."""
    poll_s: float = 0.00025
    realtime_priority: int = 0
    """SCHED_FIFO priority asked for (above the control process'; 0: normal scheduling)."""
    port: str = ""
    events_dir: str = ""
    """The run directory whose ``events.jsonl`` the watchdog completes when the parent is gone."""
    warmup_ticks: int = 0
    """Ticks from the start during which the deadline is at least :data:`UNPACED_DEADLINE_S` (the start-up)."""


def watchdog_main(spec: WatchdogSpec) -> None:
    """Process entry: poll until the control process stops; take over if it hangs."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the control process handles SIGINT itself
    terminated: list[int] = []
    signal.signal(signal.SIGTERM, lambda signum, frame: terminated.append(signum))  # outlive the control process
    line = die_with_parent(spec.parent_pid) if spec.parent_pid else None
    if spec.realtime_priority > 0 and hasattr(os, "sched_setscheduler"):
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(spec.realtime_priority))
        except (PermissionError, OSError):
            pass
    path = Path(spec.session_dir)
    status = Status.shared(path, create=False)
    registers = block(path, "registers", REG_N, create=False) if spec.virtual else None
    dt = 1.0 / spec.rate_hz
    orphan_since = 0.0
    try:
        while True:
            st = status.a
            state = st[S_STATE]
            if state == STATE_STOPPED:
                return
            now = time.monotonic()
            if line is not None and not orphan_since and not line.parent_alive():
                orphan_since = now
                st[S_STOP_REQUEST] = 1  # the control process stops at its next tick (it also watches)
            if orphan_since and not process_alive(spec.control_pid):
                return  # the control process died before it could say so: nothing left to watch
            last = float(st[S_WALL])
            deadline = spec.deadline_s if st[S_HEARTBEAT] >= spec.warmup_ticks else max(spec.deadline_s,
                                                                                           UNPACED_DEADLINE_S)
            hung = state in (STATE_RUNNING, STATE_TRIPPED) and last > 0 and now - last > deadline
            stuck = bool(orphan_since) and now - orphan_since > ORPHAN_GRACE_S
            if hung or stuck:
                if orphan_since and st[S_PARENT_GONE_TICK] < 0:  # the control process never noticed
                    status.add_event(EVENT_PARENT_GONE, float(st[S_HEARTBEAT]) * dt, 0, -1, int(st[S_HEARTBEAT]))
                _take_over(spec, status, registers, dt)
                return
            time.sleep(spec.poll_s)
    finally:
        if line is not None and (not line.parent_alive() or (terminated and line.parent_gone_within(0.5))):
            if spec.events_dir:
                _log_orphan_events(spec, status, orphan_since)
            remove_session(path)  # nobody else is left to remove it


def _log_orphan_events(spec: WatchdogSpec, status: Status, orphan_since: float) -> None:
    """The parent is gone: copy the events it could not (the control process' safe stop among them)."""
    from kneetune.hardware.events import EventLog

    if orphan_since:  # wait (briefly) for the control process' own record of its stop
        end = time.monotonic() + 1.0
        while status.a[S_STATE] != STATE_STOPPED and time.monotonic() < end:
            time.sleep(0.001)
    log = EventLog(spec.events_dir, spec.rate_hz)
    log.seen = int(status.a[S_EVENTS_LOGGED])
    try:
        log.sync(status)
        log.write({"event": "stopped", "tick": int(status.a[S_HEARTBEAT]),
                   "t_s": float(status.a[S_HEARTBEAT]) / spec.rate_hz, "exit_code": None,
                   "reason": "the command that started the leg died; recorded by the watchdog"})
    except OSError:
        pass


def _take_over(spec: WatchdogSpec, status: Status, registers: Any, dt: float) -> None:
    st = status.a
    theta = float(st[S_LAST_GOOD])
    if not math.isfinite(theta):
        theta = 0.0
    units = DephyUnits(spec.gear_ratio)
    if registers is not None:
        registers[REG_OWNER] = OWNER_WATCHDOG
        registers[REG_K_UNITS] = units.stiffness_units(units.nearest_stiffness(spec.safe_stiffness_nm_per_rad))
        registers[REG_B_UNITS] = units.damping_units(units.nearest_damping(spec.safe_damping_nms_per_rad))
        registers[REG_POS_COUNTS] = units.position_counts(units.nearest_position(theta))
        registers[REG_MODE] = MODE_IMPEDANCE
    safe_wall = time.monotonic()
    beat = int(st[S_HEARTBEAT])  # ticks run: the first tick not run is `beat`
    last = float(st[S_WALL])
    if spec.paced:
        due_next = float(st[S_DUE]) + dt
        reaction = max(0, int(math.ceil((safe_wall - due_next) / dt - 1e-9)))
    else:
        reaction = 0  # leg time stood still while the control process hung
    status.add_event(EVENT_WATCHDOG, beat * dt, int(Trip.WATCHDOG), beat, beat + reaction,
                     (safe_wall - last) * 1e3)
    try:
        os.kill(spec.control_pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    st[S_STATE] = STATE_STOPPED
    if not spec.virtual:
        dephy_safe_state(spec, theta)


def dephy_safe_state(spec: WatchdogSpec, theta_rad: float) -> Any:
    """Real leg: open the actpack after the control process was killed and hold the safe impedance."""
    from kneetune.hardware.sdk import require_sdk

    require_sdk(dephy=True)
    from opensourceleg.actuators.base import CONTROL_MODES
    from opensourceleg.actuators.dephy import DephyActuator

    act = DephyActuator(port=spec.port, gear_ratio=spec.gear_ratio, frequency=int(spec.rate_hz))
    act.start()
    act.set_control_mode(CONTROL_MODES.IMPEDANCE)
    act.set_output_impedance(k=spec.safe_stiffness_nm_per_rad, b=spec.safe_damping_nms_per_rad)
    act.set_output_position(value=theta_rad)
    return act
