"""``kneetune leg run --virtual``: one tuning trial on the virtual leg's processes, and its JSON.

The JSON object: ``{virtual, subject, tuner, success, tuning_cycles,
rate_hz (the leg's control rate), rate_hz_mean, period_p99_ms, period_max_ms,
watchdog_deadline_ms, late_ticks, watchdog_trips: [{t_s, reason,
safe_within_ticks}], rendered_impedance_error_max}`` plus ``leg_cycles``
(gait cycles walked: two per update, see :mod:`kneetune.hardware.control`),
``falls`` (restarts of the virtual walker after a fall, counted by the control
loop), ``fsm``, ``paced``, ``fault``, ``stopped`` (why the leg stopped before
the trial ended), ``rendered_impedance_error`` (largest |rendered - requested|
per parameter in SI units), ``exit_code`` (:data:`EXIT_CODES`), ``logs`` (the
directory of the per-cycle Parquet files) and ``events`` (the run's
``events.jsonl``, :mod:`kneetune.hardware.events`).

``tuning_cycles`` counts the protocol's measured cycles, as ``kneetune tune``
does; ``rendered_impedance_error_max`` is the largest difference between the
stiffness or damping the tuner requested and the device rendered, in device
units (at most 0.5 by the nearest-unit commands; the theta_e difference,
which also holds the limiter's ramp, is in ``rendered_impedance_error``).
"""

from __future__ import annotations

import os
import signal
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from types import FrameType
from typing import Any

import numpy as np

from kneetune.experiment.config import ExperimentConfig
from kneetune.hardware.dephy import DephyUnits
from kneetune.hardware.direct import LegSettings, leg_rate_hz
from kneetune.hardware.events import EventLog
from kneetune.hardware.logs import CycleLogger
from kneetune.hardware.plant import Fault, FaultSpec
from kneetune.hardware.rundir import prepare_leg_dir
from kneetune.hardware.session import Session, sigint_line, start_virtual, state_name, timing, trips
from kneetune.hardware.shm import COL, S_RT, S_SIGINT_TICK, S_SIGINT_WALL, S_STOP_TICK, S_STOPPED_WALL, Status
from kneetune.hardware.trial import prepare_trial, run_leg_trial
from kneetune.hardware.walker import LegWalker, RenderedRecord
from kneetune.runlock import RunDirLocked, run_dir_lock

#: ``leg run``'s exit codes after an incident (docs/hardware.md); 0: the trial ran to its end
EXIT_TRIP = 3
EXIT_WATCHDOG = 4
EXIT_TUNER_STALL = 5
EXIT_CODES = {EXIT_TRIP: "supervisor trip", EXIT_WATCHDOG: "watchdog took over",
              EXIT_TUNER_STALL: "tuner stalled (initial impedance restored)"}


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM during a run; carries the session's one-line report and the exit code."""

    def __init__(self, line: str, code: int = 130) -> None:
        super().__init__(line)
        self.line = line
        self.code = code


class _Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread like SIGINT's KeyboardInterrupt."""


@contextmanager
def _sigterm_raises() -> Iterator[None]:
    """SIGTERM raises :class:`_Terminated` for the block (main thread only), so the leg stops as on Ctrl-C."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def raise_terminated(signum: int, frame: FrameType | None) -> None:
        del signum, frame
        raise _Terminated

    previous = signal.signal(signal.SIGTERM, raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@dataclass(frozen=True)
class RunOptions:
    paced: bool = True
    fault: FaultSpec | None = None
    out_dir: Path | None = None
    trial: int = 0


def rendered_errors(records: list[RenderedRecord], units: DephyUnits) -> tuple[float | None, dict[str, float]]:
    if not records:
        return None, {}
    err = np.max([r.error() for r in records], axis=0)  # (4, 3)
    k, b, th = float(err[:, 0].max()), float(err[:, 1].max()), float(err[:, 2].max())
    in_units = max(k / units.stiffness_quantum_nm_per_rad, b / units.damping_quantum_nms_per_rad)
    return in_units, {"K_nm_per_rad": k, "B_nms_per_rad": b, "theta_e_rad": th}


def run_identity(cfg: ExperimentConfig, settings: LegSettings, opts: RunOptions) -> dict[str, Any]:
    """What defines a leg run (``leg_run.json``): a rerun with the same identity resumes its directory."""
    from kneetune.experiment.tune import build_subject

    f = opts.fault
    return {"tuner": cfg.tuner, "subject": cfg.subject, "mass_kg": cfg.mass_kg, "height_m": cfg.height_m,
            "walker": cfg.walker(), "seed": cfg.seed, "trial": opts.trial,
            "max_cycles": cfg.protocol.max_cycles, "fsm": settings.fsm,
            "rate_hz": leg_rate_hz(build_subject(cfg), settings),
            "watchdog_floor_ms": settings.watchdog_floor_ms,
            "paced": opts.paced, "fault": None if f is None else f"{f.fault.value}@{f.at_s:g}"}


def exit_code(trips: list[dict[str, Any]]) -> int:
    """The exit code of a finished run: watchdog > supervisor trip > tuner stall > 0."""
    sources = {t["source"] for t in trips}
    if "watchdog" in sources:
        return EXIT_WATCHDOG
    if "supervisor" in sources:
        return EXIT_TRIP
    if "control" in sources:
        return EXIT_TUNER_STALL
    return 0


def run_virtual_leg(cfg: ExperimentConfig, settings: LegSettings, opts: RunOptions) -> dict[str, Any]:
    """One trial of ``cfg`` on the virtual leg (processes); Interrupted on SIGINT or SIGTERM."""
    with _sigterm_raises():
        try:
            if opts.out_dir is None:
                return _run(cfg, settings, opts, None)
            with run_dir_lock(opts.out_dir, "leg run"):
                attempt = prepare_leg_dir(opts.out_dir, run_identity(cfg, settings, opts))
                return _run(cfg, settings, opts, attempt)
        except RunDirLocked as exc:
            raise ValueError(str(exc)) from None
        except Interrupted:
            raise
        except KeyboardInterrupt as exc:  # before the leg started: nothing was commanded
            code = 143 if isinstance(exc, _Terminated) else 130
            raise Interrupted(f"kneetune: leg: {_signal_name(code)} before the leg started: nothing was "
                              "commanded", code) from None


def _signal_name(code: int) -> str:
    return "terminated (SIGTERM)" if code == 143 else "interrupted (SIGINT)"


def _run(cfg: ExperimentConfig, settings: LegSettings, opts: RunOptions, attempt: int | None) -> dict[str, Any]:
    setup = prepare_trial(cfg, opts.trial, settings)
    subject = setup.subject
    fault = opts.fault
    session: Session = start_virtual(cfg.subject, setup.initial, settings, paced=opts.paced, fault=fault,
                                     mass_kg=cfg.mass_kg, height_m=cfg.height_m, events_dir=opts.out_dir)
    status = session.source.status
    logger = events = None
    if opts.out_dir is not None:
        logger = CycleLogger(opts.out_dir, {
            "subject": {"name": subject.name, "body_mass_kg": subject.body_mass_kg, "mass_kg": cfg.mass_kg,
                        "height_m": cfg.height_m},
            "behavior": cfg.tuner, "seed": setup.seed, "source": "virtual", "fsm": settings.fsm,
        })
        events = EventLog(opts.out_dir, session.rate_hz)
        events.write({"event": "started", "tick": 0, "t_s": 0.0, "attempt": attempt, "pid": os.getpid(),
                      "control_pid": session.control.pid, "watchdog_pid": session.watchdog.pid,
                      **run_identity(cfg, settings, opts)})
        ev = events

        def sync() -> None:
            ev.sync(status)

        logger.after_cycle = sync
    stall = fault.at_s if fault is not None and fault.fault is Fault.TUNER_STALL else None
    walker = LegWalker(subject, session.source, backend="osl-virtual", sink=logger, stall_at_s=stall)
    ticks0, wall0 = int(status.a[0]), time.monotonic()
    try:
        outcome = run_leg_trial(cfg, setup, walker)
        if fault is not None and fault.fault in (Fault.NAN_ENCODER, Fault.FROZEN_ENCODER, Fault.SDK_ERROR,
                                                 Fault.CONTROL_STALL) and outcome.stopped is None:
            outcome.stopped = "trial ended before the injected fault"
    except KeyboardInterrupt as exc:
        code = 143 if isinstance(exc, _Terminated) else 130
        signal_wall = time.monotonic()
        with _signals_held():
            session.stop()
            line = _stop_line(status, session.rate_hz, code, signal_wall)
            if logger is not None and events is not None:
                _finish_logs(session, logger, events, "signal")
                events.write({"event": "signal", "tick": int(status.a[S_STOP_TICK]), "signal": code - 128,
                              "seen_tick": int(status.a[S_SIGINT_TICK]), "detail": line})
                events.write({"event": "stopped", "tick": int(status.a[S_STOP_TICK]), "exit_code": code,
                              "reason": _signal_name(code), "falls": _falls(session)})
            session.close()
        raise Interrupted(line, code) from None
    wall = time.monotonic() - wall0
    ticks = int(status.a[0])
    control_exit = session.stop()
    tm = timing(session.path, session.rate_hz, ticks, wall, ticks0) if opts.paced else {
        "rate_hz_mean": None, "period_p99_ms": None, "period_max_ms": None, "late_ticks": 0, "ticks": ticks}
    err_units, err = rendered_errors(walker.rendered, DephyUnits(settings.gear_ratio))
    trip_rows = trips(status)
    code = exit_code(trip_rows)
    falls = _falls(session)
    if logger is not None and events is not None:
        _finish_logs(session, logger, events, outcome.stopped or "trial ended")
        events.write({"event": "stopped", "tick": int(status.a[0]), "t_s": int(status.a[0]) / session.rate_hz,
                      "exit_code": code, "reason": EXIT_CODES.get(code, "trial ended"), "falls": falls,
                      "control_exit": control_exit})
    out = {
        "virtual": True,
        "subject": subject.name,
        "tuner": cfg.tuner,
        "success": bool(outcome.summary["success"]),
        "tuning_cycles": outcome.summary["tuning_cycles"],
        "rate_hz": session.rate_hz,
        "rate_hz_mean": tm["rate_hz_mean"],
        "period_p99_ms": tm["period_p99_ms"],
        "period_max_ms": tm["period_max_ms"],
        "watchdog_deadline_ms": session.deadline_s * 1e3,
        "late_ticks": tm["late_ticks"],
        "watchdog_trips": trip_rows,
        "rendered_impedance_error_max": err_units,
        "rendered_impedance_error": err,
        "leg_cycles": walker.cycles_walked,
        "ticks": ticks,
        "falls": falls,
        "fsm": settings.fsm,
        "paced": opts.paced,
        "fault": None if fault is None else {"fault": fault.fault.value, "at_s": fault.at_s},
        "stopped": outcome.stopped,
        "control_state": state_name(status),
        "control_exit": control_exit,
        "exit_code": code,
        "realtime_priority": int(status.a[S_RT]),
        "tuner_stalled": walker.stalled,
        "seed": setup.seed,
        "logs": str(logger.dir) if logger is not None else None,
        "events": str(events.path) if events is not None else None,
        "wall_s": wall,
    }
    session.close()
    return out


@contextmanager
def _signals_held() -> Iterator[None]:
    """While the leg is being stopped and its logs finished, a second Ctrl-C or SIGTERM waits."""
    got: list[int] = []
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    prev = {s: signal.signal(s, lambda signum, frame: got.append(signum)) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in prev.items():
            signal.signal(s, h)


def _falls(session: Session) -> int:
    """Falls of the virtual walker over the run: its restarts, counted by the control loop every tick."""
    ring = session.source.ring
    n = ring.count
    if n == 0:
        return 0
    return int(ring.cols[COL["plant_resets"]][(n - 1) % ring.capacity])


def _finish_logs(session: Session, logger: CycleLogger, events: EventLog, stop: str) -> None:
    """After the control process stopped: the last events and the ticks after the last complete cycle."""
    ring = session.source.ring
    n = ring.count
    start = max(logger.last_tick if logger.last_tick >= 0 else 0, n - ring.capacity)
    if n > start:
        logger.write_tail(ring.rows(start, n), stop=stop)
    events.sync(session.source.status)


def _stop_line(status: Status, rate_hz: float, code: int, signal_wall: float) -> str:
    """One line: which signal, and how long after it the actuator was stopped."""
    if code == 130 and status.a[S_SIGINT_WALL]:
        return sigint_line(status, rate_hz)
    stopped = float(status.a[S_STOPPED_WALL])
    if stopped:
        seen = float(status.a[S_SIGINT_WALL])  # the control process got the signal itself (its process group)
        first = min(signal_wall, seen) if seen else signal_wall
        ms = max(0.0, (stopped - first) * 1e3)
        return (f"kneetune: leg: {_signal_name(code)}: safe impedance commanded and actuator stopped "
                f"{ms:.1f} ms after the signal; the leg run is not resumable mid-walk: rerun the same command "
                "to walk the trial again")
    return f"kneetune: leg: {_signal_name(code)}: control process stopped"
