"""A leg session in processes: the control process, the watchdog process, the tuner in this one.

* **control process** (``spawn``, its own main thread): builds the leg's
  devices (the virtual plant behind the SDK's interfaces, or a real OSL), the
  FSM, limiter and supervisor, and runs the deadline loop
  (:func:`~kneetune.hardware.control.run_loop`).  It writes only to the
  shared blocks; it never runs the tuner or a logger.  On SIGINT or SIGTERM
  it commands the safe impedance and stops the actuator at the next tick
  (within one period) and exits 130 or 143; when the command that started
  it is gone (:mod:`kneetune.lifeline`, checked before every tick)
  it does the same in that tick;
* **watchdog process**: :mod:`kneetune.hardware.watchdog`;
* **this process** (the tuner process): the trial protocol on a
  :class:`~kneetune.hardware.walker.LegWalker` over the shared ring and
  mailbox, the per-cycle Parquet logs, and the summary.

Clocks: the leg's time is ``tick / rate`` (the fake clock the virtual plant
steps in lockstep with).  ``paced=True`` runs the ticks on the wall clock at
the control rate (what a real leg does, and what the timing figures
measure); ``paced=False`` runs them as fast as possible, with the tuner's
answers awaited at the heel strikes where they are due (leg time stands
still meanwhile), which makes the run deterministic and equal to the direct
leg (:mod:`kneetune.hardware.direct`).
"""

from __future__ import annotations

import math
import multiprocessing as mp
import os
import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from kneetune.hardware.control import FreeRunPacer, RealtimePacer, run_loop, wait_started
from kneetune.hardware.direct import LegSettings, control_config, leg_rate_hz, make_fsm
from kneetune.hardware.direct import watchdog_deadline_s as leg_watchdog_deadline_s
from kneetune.hardware.plant import REG_N, Fault, FaultSpec, VirtualPlant
from kneetune.hardware.shm import (
    EVENT_PARENT_GONE,
    EVENT_SAFE_STOP,
    EVENT_TRIP,
    EVENT_TUNER_REVERT,
    EVENT_WATCHDOG,
    S_EXIT,
    S_PARENT_GONE_TICK,
    S_READY,
    S_RT,
    S_SIGINT_TICK,
    S_SIGINT_WALL,
    S_STATE,
    S_STOP_CAUSE,
    S_STOP_REQUEST,
    S_STOP_TICK,
    S_STOPPED_WALL,
    S_WALL,
    STATE_RUNNING,
    STATE_STARTING,
    STATE_STOPPED,
    STATE_TRIPPED,
    STOP_PARENT_GONE,
    Mailbox,
    Ring,
    Status,
    block,
    remove_session,
    session_dir,
)
from kneetune.hardware.supervisor import Trip
from kneetune.hardware.watchdog import (
    UNPACED_DEADLINE_S,
    WARMUP_S,
    WatchdogSpec,
    watchdog_main,
)
from kneetune.impedance import Impedance
from kneetune.lifeline import die_with_parent

EXIT_SIGINT = 130
HIST_BINS = 4000  #: tick period histogram, 10 us bins up to 40 ms


@dataclass(frozen=True)
class ControlSpec:
    """What the control process needs (picklable)."""

    session_dir: str
    subject: str
    mass_kg: float | None
    height_m: float | None
    initial: tuple[float, ...]
    settings: LegSettings
    fault: FaultSpec | None
    paced: bool
    rendezvous_s: float = 5.0
    realtime_priority: int = 50
    """SCHED_FIFO priority asked for the paced control process (0: normal scheduling)."""
    max_heel_strikes: int = 1_000_000
    start_timeout_s: float = 60.0
    parent_pid: int = 0
    """The command that started the control process: it stops when that one is gone (0: do not watch)."""


def _subject(spec: ControlSpec) -> Any:
    from kneetune.subjects import make_subject

    return make_subject(spec.subject, mass_kg=spec.mass_kg, height_m=spec.height_m)


def control_main(spec: ControlSpec) -> None:
    """Control process entry (virtual leg)."""
    stop_signal = {"wall": 0.0, "signum": 0}
    shared: list[Status] = []

    def on_signal(signum: int, frame: Any) -> None:
        del frame
        if not stop_signal["wall"]:
            stop_signal["wall"] = time.monotonic()
            stop_signal["signum"] = signum
        for st in shared:  # also ends a wait at a heel strike (fast mode) at once
            st.a[S_STOP_REQUEST] = 1

    # SIGTERM (a scheduler, `timeout`, or the kernel when the parent dies) is handled like SIGINT
    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    line = die_with_parent(spec.parent_pid) if spec.parent_pid else None
    from kneetune.hardware.io import SdkLegIO
    from kneetune.hardware.virtual_sdk import virtual_devices
    from kneetune.sim.registry import make_physics

    path = Path(spec.session_dir)
    subject = _subject(spec)
    s = spec.settings
    cfg = control_config(subject, s, max_heel_strikes=spec.max_heel_strikes,
                         rendezvous_s=0.0 if spec.paced else spec.rendezvous_s)
    registers = block(path, "registers", REG_N, create=False)
    plant = VirtualPlant(subject, make_physics("mujoco", subject), registers,
                         torque_limit_nm=s.torque_limit_nm or 1.2 * cfg.limits.max_torque_nm, fault=spec.fault,
                         rate_hz=cfg.rate_hz)
    act, enc, cell, other = virtual_devices(plant, other_foot=s.fsm == "two-foot")
    io = SdkLegIO(act, enc, cell, other_loadcell=other, units=plant.units, plant=plant)
    ring = Ring.shared(path, create=False)
    status = Status.shared(path, create=False)
    status.a[S_PARENT_GONE_TICK] = -1
    shared.append(status)
    if stop_signal["wall"]:
        status.a[S_STOP_REQUEST] = 1
    hist = block(path, "periods", HIST_BINS, create=False)
    initial = Impedance.from_vector(np.asarray(spec.initial))
    from kneetune.hardware.control import ControlLoop

    loop = ControlLoop(io, make_fsm(subject, s, initial, cfg.rate_hz), cfg,
                       subject.impedance_range, initial, ring, Mailbox.shared(path, create=False), status,
                       fault_tick=lambda: plant.fault_first_tick)
    pacer: RealtimePacer | FreeRunPacer = RealtimePacer(cfg.rate_hz) if spec.paced else FreeRunPacer()
    status.a[S_RT] = request_realtime(spec.realtime_priority) if spec.paced else 0

    def orphaned() -> bool:
        return line is not None and not line.parent_alive()

    status.a[S_READY] = 1
    if not spec.paced and not wait_started(status, spec.start_timeout_s, stop=orphaned):
        status.a[S_STATE] = STATE_STOPPED
        if orphaned():
            remove_session(path)
        return
    stall = spec.fault is not None and spec.fault.fault is Fault.CONTROL_STALL

    def before_tick(k: int) -> None:
        if stall and plant.control_stall_due():
            while True:  # the injected hang: the loop stops ticking, the watchdog must act
                time.sleep(1.0)

    def stop() -> bool:
        """Checked before every tick: a signal, or the parent gone (then this tick commands the safe state)."""
        st = status.a
        gone = orphaned()
        if gone:
            st[S_PARENT_GONE_TICK] = st[0]
            status.add_event(EVENT_PARENT_GONE, float(st[0]) / cfg.rate_hz, 0, -1, int(st[0]))
        if stop_signal["wall"]:
            st[S_SIGINT_WALL] = stop_signal["wall"]
            st[S_SIGINT_TICK] = st[0]
            st[S_STOP_CAUSE] = STOP_PARENT_GONE if gone and stop_signal["signum"] == signal.SIGTERM \
                else stop_signal["signum"]
            return True
        if gone:
            st[S_STOP_CAUSE] = STOP_PARENT_GONE
            return True
        return False

    ticks = run_loop(loop, pacer, stop=stop, before_tick=before_tick if stall else None,
                     hist=hist if spec.paced else None)
    loop.safe_stop()
    st = status.a
    st[S_STOPPED_WALL] = time.monotonic()
    st[S_STOP_TICK] = ticks
    signum = int(stop_signal["signum"])

    def beat() -> None:
        st[S_WALL] = time.monotonic()

    gone = line is not None and (orphaned() or (signum == signal.SIGTERM and line.parent_gone_within(0.5, beat)))
    if gone and st[S_STOP_CAUSE] != STOP_PARENT_GONE:  # the death signal came before getppid() changed
        st[S_PARENT_GONE_TICK] = ticks
        st[S_STOP_CAUSE] = STOP_PARENT_GONE
        status.add_event(EVENT_PARENT_GONE, ticks / cfg.rate_hz, 0, -1, ticks)
    status.add_event(EVENT_SAFE_STOP, ticks / cfg.rate_hz, int(st[S_STOP_CAUSE]), -1, ticks)
    code = 128 + signum if signum else (128 + signal.SIGTERM if st[S_STOP_CAUSE] == STOP_PARENT_GONE else 0)
    st[S_EXIT] = code
    st[S_STATE] = STATE_STOPPED
    if gone:
        remove_session(path)  # nobody else is left to remove it (the watchdog does too, whichever is last)
    sys.exit(code)


def request_realtime(priority: int) -> int:
    """Ask for SCHED_FIFO at ``priority`` (a sleeping loop, so it takes little CPU from others);
    the priority granted, 0 if not allowed (not root, no CAP_SYS_NICE, or not Linux)."""
    if priority <= 0 or not hasattr(os, "sched_setscheduler"):
        return 0
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (PermissionError, OSError):
        return 0
    return priority


class ProcessSource:
    """:class:`~kneetune.hardware.walker.LegSource` over the shared blocks of a running control process."""

    def __init__(self, path: Path, process: Any, paced: bool) -> None:
        self.ring = Ring.shared(path, create=False)
        self.mailbox = Mailbox.shared(path, create=False)
        self.status = Status.shared(path, create=False)
        self.process = process
        self._nap = 0.002 if paced else 0.0002

    def pump(self) -> None:
        time.sleep(self._nap)

    def running(self) -> bool:
        return bool(self.process.is_alive() and self.status.a[S_STATE] in (STATE_STARTING, STATE_RUNNING))

    def request_stop(self) -> None:
        self.status.a[S_STOP_REQUEST] = 1


@dataclass
class Session:
    """A running virtual leg: shared blocks, the control and watchdog processes."""

    path: Path
    control: Any
    watchdog: Any
    source: ProcessSource
    paced: bool
    rate_hz: float
    started_wall: float = field(default_factory=time.monotonic)
    deadline_s: float = 0.0
    """The watchdog's deadline [s] (wall time without a tick after the warm-up)."""

    def stop(self, timeout_s: float = 5.0) -> int | None:
        """Ask the control process to stop, wait for it and the watchdog; its exit code."""
        self.source.request_stop()
        self.control.join(timeout_s)
        if self.control.is_alive():
            self.control.kill()
            self.control.join(1.0)
        self.watchdog.join(timeout_s)
        if self.watchdog.is_alive():
            self.watchdog.kill()
            self.watchdog.join(1.0)
        code: int | None = self.control.exitcode
        return code

    def close(self) -> None:
        remove_session(self.path)


def start_virtual(subject_name: str, initial: Impedance, settings: LegSettings, *, paced: bool,
                  fault: FaultSpec | None = None, mass_kg: float | None = None, height_m: float | None = None,
                  watchdog_deadline_s: float | None = None, max_heel_strikes: int = 1_000_000,
                  events_dir: Path | None = None) -> Session:
    """Create the shared blocks and start the control and watchdog processes.

    Both die with this process (:mod:`kneetune.lifeline`).  The watchdog's deadline
    defaults to :data:`~kneetune.hardware.watchdog.PACED_DEADLINE_PERIODS` control periods
    (at least ``settings.watchdog_floor_ms``) paced and
    :data:`~kneetune.hardware.watchdog.UNPACED_DEADLINE_S` unpaced.  ``events_dir``: where the
    watchdog writes the events left when this process dies (its ``events.jsonl``)."""
    path = session_dir()
    Ring.shared(path, create=True)
    Mailbox.shared(path, create=True)
    Status.shared(path, create=True)
    block(path, "registers", REG_N, create=True)
    block(path, "periods", HIST_BINS, create=True)
    ctx = mp.get_context("spawn")
    spec = ControlSpec(str(path), subject_name, mass_kg, height_m, tuple(float(v) for v in initial.to_vector()),
                       settings, fault, paced, max_heel_strikes=max_heel_strikes, parent_pid=os.getpid())
    control = ctx.Process(target=control_main, args=(spec,), name="kneetune-control", daemon=True)
    control.start()
    from kneetune.subjects import make_subject

    subj = make_subject(subject_name, mass_kg=mass_kg, height_m=height_m)
    rate = leg_rate_hz(subj, settings)
    sv = settings.supervisor
    if watchdog_deadline_s is None:
        watchdog_deadline_s = leg_watchdog_deadline_s(rate, settings) if paced else UNPACED_DEADLINE_S
    wspec = WatchdogSpec(str(path), rate, watchdog_deadline_s, int(control.pid or 0),
                         sv.safe_stiffness_nm_per_rad, sv.safe_damping_nms_per_rad, settings.gear_ratio, True,
                         paced=paced, parent_pid=os.getpid(), events_dir=str(events_dir or ""),
                         warmup_ticks=int(WARMUP_S * rate) if paced else 0,
                         realtime_priority=spec.realtime_priority + 10 if paced and spec.realtime_priority else 0)
    watchdog = ctx.Process(target=watchdog_main, args=(wspec,), name="kneetune-watchdog", daemon=True)
    watchdog.start()
    source = ProcessSource(path, control, paced)
    deadline = time.monotonic() + 60.0
    while source.status.a[S_READY] == 0 and control.is_alive() and time.monotonic() < deadline:
        time.sleep(0.01)
    return Session(path, control, watchdog, source, paced, rate, deadline_s=watchdog_deadline_s)


# -- summary -------------------------------------------------------------------------
def timing(path: Path, rate_hz: float, ticks: int, wall_s: float, ticks_at_start: int) -> dict[str, Any]:
    """Loop rate and period statistics from the control process' period histogram.

    The rate is the ticks counted between the driver's two clock readings (``ticks_at_start``
    when the ``wall_s`` window opened, ``ticks`` when it closed) over ``wall_s``: the loop
    ticks before the window (from its start) and after it (until it stops), which the period
    histogram includes, so the histogram's count over ``wall_s`` overstated a short run's rate
    (a 3 s run in CI read 330 Hz)."""
    hist = np.array(block(path, "periods", HIST_BINS, create=False))
    n = int(hist.sum())
    if n == 0 or wall_s <= 0:
        return {"rate_hz_mean": None, "period_p99_ms": None, "period_max_ms": None, "late_ticks": 0, "ticks": ticks}
    edges_ms = (np.arange(HIST_BINS) + 1) * 0.01
    cdf = np.cumsum(hist) / n
    p99 = float(edges_ms[int(np.searchsorted(cdf, 0.99))])
    pmax = float(edges_ms[int(np.flatnonzero(hist)[-1])])
    late = int(hist[int(round(2.0 / rate_hz * 1e5)):].sum())
    return {"rate_hz_mean": (ticks - ticks_at_start) / wall_s, "period_p99_ms": p99, "period_max_ms": pmax,
            "late_ticks": late, "ticks": n}


def periods_over(path: Path, limits_ms: list[float]) -> list[tuple[float, int]]:
    """How many tick periods of the control process' histogram exceeded each limit [ms] (10 us bins:
    a period is counted when its bin lies wholly above the limit)."""
    hist = np.array(block(path, "periods", HIST_BINS, create=False))
    out = []
    for lim in limits_ms:
        first = int(math.ceil(lim * 100.0 - 1e-9))
        out.append((float(lim), int(hist[first:].sum()) if first < HIST_BINS else 0))
    return out


def trips(status: Status) -> list[dict[str, Any]]:
    """The run's safety events as the JSON's ``watchdog_trips`` (tuner misses and the parent's
    death are in ``events.jsonl``, not here)."""
    out = []
    for kind, t, reason, fault_tick, safe_tick, wall_ms in status.events():
        if kind == EVENT_TUNER_REVERT:
            text, within = "tuner missed its heel strikes: initial impedance restored", 0
        elif kind in (EVENT_TRIP, EVENT_WATCHDOG):
            text = Trip(reason).text
            within = max(0, safe_tick - fault_tick) if fault_tick >= 0 else 0
        else:
            continue
        source = {EVENT_TRIP: "supervisor", EVENT_TUNER_REVERT: "control", EVENT_WATCHDOG: "watchdog"}[kind]
        row: dict[str, Any] = {"t_s": t, "reason": text, "safe_within_ticks": within, "source": source}
        if kind == EVENT_WATCHDOG:
            row["wall_ms"] = wall_ms
        out.append(row)
    return out


def sigint_line(status: Status, rate_hz: float) -> str:
    a = status.a
    sig, stopped = float(a[S_SIGINT_WALL]), float(a[S_STOPPED_WALL])
    if sig and stopped:
        ms = (stopped - sig) * 1e3
        return (f"kneetune: leg: interrupted: actuator stopped {ms:.1f} ms after SIGINT "
                f"({'within' if ms <= 1e3 / rate_hz else 'NOT within'} one {1e3 / rate_hz:.2f} ms period)")
    return "kneetune: leg: interrupted: control process stopped"


def state_name(status: Status) -> str:
    return {STATE_RUNNING: "running", STATE_TRIPPED: "tripped", STATE_STOPPED: "stopped"}.get(
        int(status.a[S_STATE]), "starting")

