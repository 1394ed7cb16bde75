"""``kneetune leg run --virtual``: one tuning trial on the virtual leg's processes, and its JSON.

The JSON object: ``{virtual, subject, tuner, success, tuning_cycles,
rate_hz_mean, period_p99_ms, late_ticks, watchdog_trips: [{t_s, reason,
safe_within_ticks}], rendered_impedance_error_max}`` plus ``leg_cycles``
(gait cycles walked: two per update, see :mod:`kneetune.hardware.control`),
``falls``, ``fsm``, ``paced``, ``fault``, ``stopped`` (why the leg stopped
before the trial ended), ``rendered_impedance_error`` (largest
|rendered - requested| per parameter in SI units) and ``logs`` (the
directory of the per-cycle Parquet files).

``tuning_cycles`` counts the protocol's measured cycles, as ``kneetune tune``
does; ``rendered_impedance_error_max`` is the largest difference between the
stiffness or damping the tuner requested and the device rendered, in device
units (at most 0.5 by the nearest-unit commands; the theta_e difference,
which also holds the limiter's ramp, is in ``rendered_impedance_error``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from kneetune.experiment.config import ExperimentConfig
from kneetune.hardware.dephy import DephyUnits
from kneetune.hardware.direct import LegSettings
from kneetune.hardware.logs import CycleLogger
from kneetune.hardware.plant import Fault, FaultSpec
from kneetune.hardware.session import Session, start_virtual, state_name, timing, trips
from kneetune.hardware.shm import S_RT
from kneetune.hardware.trial import prepare_trial, run_leg_trial
from kneetune.hardware.walker import LegWalker, RenderedRecord


class Interrupted(KeyboardInterrupt):
    """SIGINT during a run; carries the session's one-line report."""

    def __init__(self, line: str) -> None:
        super().__init__(line)
        self.line = line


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


def run_virtual_leg(cfg: ExperimentConfig, settings: LegSettings, opts: RunOptions) -> dict[str, Any]:
    """One trial of ``cfg`` on the virtual leg (processes); Interrupted on SIGINT."""
    setup = prepare_trial(cfg, opts.trial, settings)
    subject = setup.subject
    fault = opts.fault
    session: Session = start_virtual(cfg.subject, setup.initial, settings, paced=opts.paced, fault=fault,
                                     mass_kg=cfg.mass_kg, height_m=cfg.height_m)
    logger = None
    if opts.out_dir is not None:
        logger = CycleLogger(opts.out_dir, {
            "subject": {"name": subject.name, "body_mass_kg": subject.body_mass_kg, "mass_kg": cfg.mass_kg,
                        "height_m": cfg.height_m},
            "behavior": cfg.tuner, "seed": setup.seed, "source": "virtual", "fsm": settings.fsm,
        })
    stall = fault.at_s if fault is not None and fault.fault is Fault.TUNER_STALL else None
    walker = LegWalker(subject, session.source, backend="osl-virtual", sink=logger, stall_at_s=stall)
    ticks0, wall0 = int(session.source.status.a[0]), time.monotonic()
    try:
        outcome = run_leg_trial(cfg, setup, walker)
        if fault is not None and fault.fault in (Fault.NAN_ENCODER, Fault.FROZEN_ENCODER, Fault.SDK_ERROR,
                                                 Fault.CONTROL_STALL) and outcome.stopped is None:
            outcome.stopped = "trial ended before the injected fault"
    except KeyboardInterrupt:
        session.stop()
        from kneetune.hardware.session import sigint_line

        line = sigint_line(session.source.status, session.rate_hz)
        session.close()
        raise Interrupted(line) from None
    wall = time.monotonic() - wall0
    status = session.source.status
    ticks = int(status.a[0])
    exit_code = session.stop()
    tm = timing(session.path, session.rate_hz, ticks, wall, ticks0) if opts.paced else {
        "rate_hz_mean": None, "period_p99_ms": None, "period_max_ms": None, "late_ticks": 0, "ticks": ticks}
    err_units, err = rendered_errors(walker.rendered, DephyUnits(settings.gear_ratio))
    out = {
        "virtual": True,
        "subject": subject.name,
        "tuner": cfg.tuner,
        "success": bool(outcome.summary["success"]),
        "tuning_cycles": outcome.summary["tuning_cycles"],
        "rate_hz_mean": tm["rate_hz_mean"],
        "period_p99_ms": tm["period_p99_ms"],
        "late_ticks": tm["late_ticks"],
        "watchdog_trips": trips(status),
        "rendered_impedance_error_max": err_units,
        "rendered_impedance_error": err,
        "leg_cycles": walker.cycles_walked,
        "ticks": ticks,
        "falls": None,
        "fsm": settings.fsm,
        "paced": opts.paced,
        "fault": None if fault is None else {"fault": fault.fault.value, "at_s": fault.at_s},
        "stopped": outcome.stopped,
        "control_state": state_name(status),
        "control_exit": exit_code,
        "realtime_priority": int(status.a[S_RT]),
        "tuner_stalled": walker.stalled,
        "seed": setup.seed,
        "logs": str(logger.dir) if logger is not None else None,
        "wall_s": wall,
    }
    session.close()
    return out
