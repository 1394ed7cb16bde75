"""``kneetune bench leg [--faults-only]``: each injected fault's reaction in control ticks (section ``leg-faults``).

Reactions are tick counts, not wall times (the machine may be loaded):

* sensor and SDK faults on the unpaced virtual leg (processes, SDK
  interfaces), injected at ``at_s``: ticks from the first faulty reading to
  the tick that commands the safe impedance (0: the same tick);
* the frozen encoder over injection times spread over one gait cycle (every
  ``sweep_step`` ticks, the direct leg: the same control loop in one
  process): ticks from the fault, and ticks from the first tick at which
  the frozen reading is off the true angle by more than
  ``frozen_motion_rad`` (what can be detected);
* the control stall on the paced virtual leg (the only fault whose
  detection needs wall time: the watchdog's deadline), ``stall_repeats``
  times: ticks of the loop's 300 Hz grid that were due between the stall and
  the safe state, with the wall time beside them;
* the stalled tuner, which needs no safe state (the last validated
  impedance stays): heel strikes until the initial impedance is restored.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any

import numpy as np

from kneetune.experiment.config import ExperimentConfig
from kneetune.hardware.direct import DirectLeg, LegSettings, leg_rate_hz, watchdog_deadline_s
from kneetune.hardware.plant import Fault, FaultSpec
from kneetune.hardware.supervisor import SupervisorConfig, Trip

TARGET_TICKS = 3


def _cfg(subject: str, seed: int, max_cycles: int = 60) -> ExperimentConfig:
    cfg = ExperimentConfig(tuner="fpi", subject=subject, seed=seed)
    return dataclasses.replace(cfg, protocol=dataclasses.replace(cfg.protocol, max_cycles=max_cycles))


def _cycle_ticks(subject: Any, after_tick: int, settings: LegSettings) -> int:
    """Ticks of the nominal impedance's gait cycle after ``after_tick`` (direct leg, no fault)."""
    leg = DirectLeg(subject, subject.nominal_impedance, settings)
    strikes: list[int] = []
    hs = leg.loop.heel_strikes
    while len(strikes) < 2 and leg.running() and leg.tick < after_tick + 10 * int(leg.loop.config.rate_hz):
        leg.loop.tick(leg.tick, 0.0, 0.0)
        leg.tick += 1
        if leg.loop.heel_strikes != hs:
            hs = leg.loop.heel_strikes
            if leg.tick > after_tick:
                strikes.append(leg.tick)
    if len(strikes) < 2:
        raise ValueError(f"the nominal impedance of {subject.name!r} does not walk on the direct leg")
    return strikes[1] - strikes[0]


def frozen_sweep(subject_name: str, *, start_tick: int = 900, step: int = 3,
                 settings: LegSettings | None = None) -> dict[str, Any]:
    """The frozen-encoder reaction over injection times across one gait cycle of the nominal impedance."""
    from kneetune.subjects import make_subject

    s = make_subject(subject_name)
    settings = settings or LegSettings()
    rate = leg_rate_hz(s, settings)
    thr = SupervisorConfig().frozen_motion_rad
    cycle_ticks = _cycle_ticks(s, start_tick, settings)
    from_fault: list[int | None] = []
    from_wrong: list[int] = []
    for f in range(start_tick, start_tick + cycle_ticks, step):
        leg = DirectLeg(s, s.nominal_impedance, settings, fault=FaultSpec(Fault.FROZEN_ENCODER, f / rate))
        p = leg.plant
        wrong = None
        while leg.tick < f + 3 * cycle_ticks and not leg.loop.supervisor.tripped and leg.running():
            leg.loop.tick(leg.tick, 0.0, 0.0)
            leg.tick += 1
            if p.fault_first_tick >= 0 and wrong is None and abs(p.knee_rad - p.frozen_reading_rad) > thr:
                wrong = p.tick
        ev = [e for e in leg.status.events() if e[0] == 1]
        if leg.loop.supervisor.tripped is not Trip.ENCODER_FROZEN or not ev:
            from_fault.append(None)
            continue
        from_fault.append(ev[0][4] - ev[0][3])
        if wrong is not None:
            from_wrong.append(ev[0][4] - wrong)
    got = [r for r in from_fault if r is not None]
    return {"injections": len(from_fault), "detected": len(got),
            "within_target": sum(r <= TARGET_TICKS for r in got), "max_from_fault": max(got) if got else None,
            "median_from_fault": float(np.median(got)) if got else None,
            "max_from_detectable": max(from_wrong) if from_wrong else None, "step_ticks": step,
            "threshold_rad": thr}


#: the subjects whose virtual-leg figures go to the sections ``leg`` and ``leg-faults``; another subject's
#: go to ``leg-<subject>`` and ``leg-faults-<subject>`` (so that one subject's figures never replace another's)
DEFAULT_LEG_SUBJECTS: tuple[str, ...] = ("adult-compass",)


def leg_section_name(base: str, subject: str) -> str:
    """The BENCHMARKS.md section ``base`` (``leg``, ``leg-faults``) of the virtual leg on ``subject``."""
    return base if subject in DEFAULT_LEG_SUBJECTS else f"{base}-{subject}"


def run_faults(subject: str = "adult-compass", *, at_s: float = 3.0, seed: int = 0, stall_repeats: int = 5,
               sweep_step: int = 3, settings: LegSettings | None = None) -> dict[str, Any]:
    from kneetune.hardware.run import RunOptions, run_virtual_leg

    settings = settings or LegSettings()

    load0 = os.getloadavg()[0]
    rows: list[dict[str, Any]] = []
    for fault in (Fault.NAN_ENCODER, Fault.SDK_ERROR, Fault.FROZEN_ENCODER, Fault.TUNER_STALL):
        out = run_virtual_leg(_cfg(subject, seed), settings, RunOptions(paced=False, fault=FaultSpec(fault, at_s)))
        rows.append({"fault": fault.value, "paced": False, "trips": out["watchdog_trips"],
                     "exit_code": out["exit_code"], "stopped": out["stopped"]})
    stall = []
    for _ in range(stall_repeats):
        out = run_virtual_leg(_cfg(subject, seed, 40), settings,
                              RunOptions(paced=True, fault=FaultSpec(Fault.CONTROL_STALL, 1.0)))
        wd = [t for t in out["watchdog_trips"] if t["source"] == "watchdog"]
        stall.append({"ticks": wd[0]["safe_within_ticks"] if wd else None,
                      "wall_ms": wd[0].get("wall_ms") if wd else None, "exit_code": out["exit_code"],
                      "realtime_priority": out["realtime_priority"]})
    sweep = frozen_sweep(subject, step=sweep_step, settings=settings)
    from kneetune.subjects import make_subject

    rate = leg_rate_hz(make_subject(subject), settings)
    return {"subject": subject, "at_s": at_s, "faults": rows, "control_stall": stall, "frozen_sweep": sweep,
            "load": (load0, os.getloadavg()[0]), "rate_hz": rate,
            "watchdog_deadline_ms": 1e3 * watchdog_deadline_s(rate, settings)}


def _span(values: list[int]) -> str:
    return str(values[0]) if min(values) == max(values) else f"{min(values)}-{max(values)}"


def faults_section(res: dict[str, Any], command: str) -> str:
    from kneetune.report.benchmarks_md import section_preamble

    rate = float(res.get("rate_hz", 300.0))
    title = "## Hardware path: fault reactions in control ticks"
    if res["subject"] not in DEFAULT_LEG_SUBJECTS:
        title += f": {res['subject']}"
    lines = [title, "", section_preamble(command),
             f"- load average (1 min) at start / end: {res['load'][0]:.1f} / {res['load'][1]:.1f} (tick counts "
             "do not depend on it, except the control stall's, which is measured on the wall clock)", "",
             f"Target: the safe impedance within {TARGET_TICKS} control ticks ({1e3 * TARGET_TICKS / rate:.1f} ms "
             f"at {rate:g} Hz) of the fault. "
             "Reaction: ticks from the first faulty reading to the tick that commands the safe impedance "
             "(0: the same tick). Sensor faults at "
             f"{res['at_s']:g} s on the unpaced virtual leg (the subject {res['subject']}, FPI trial 0):", "",
             "| fault | reaction [ticks] | exit code | how it is detected |", "|---|---:|---:|---|"]
    how = {"nan-encoder": "supervisor: reading not finite, same tick",
           "sdk-error": "supervisor: the SDK raised while reading, same tick",
           "frozen-encoder": "supervisor: joint reading unchanged while the motor side moved it > 4 encoder counts",
           "tuner-stall": "control: 3 heel strikes without an answer; no safe state needed (the last validated "
                          "impedance stays), then the initial impedance"}
    for r in res["faults"]:
        trips = [t for t in r["trips"] if t["source"] in ("supervisor", "watchdog")]
        tick = str(trips[0]["safe_within_ticks"]) if trips else "-"
        if r["fault"] == Fault.TUNER_STALL.value:
            tick = "no safe state"
        lines.append(f"| {r['fault']} | {tick} | {r['exit_code']} | {how[r['fault']]} |")
    st = [s for s in res["control_stall"] if s["ticks"] is not None]
    ticks = [s["ticks"] for s in st]
    walls = [s["wall_ms"] for s in st if s["wall_ms"] is not None]
    if st:
        lines.append(f"| control-stall (paced, {len(res['control_stall'])} runs, SCHED_FIFO "
                     f"{st[0]['realtime_priority']}) | {_span(ticks)} | {st[0]['exit_code']} | watchdog: "
                     f"no tick for {res.get('watchdog_deadline_ms', 2.5e3 / rate):.1f} ms (2.5 periods, at least "
                     f"the floor); {min(walls):.1f}-{max(walls):.1f} ms from the "
                     "last tick to the safe state |")
    sw = res["frozen_sweep"]
    lines += ["", f"Frozen encoder over {sw['injections']} injection times, one every {sw['step_ticks']} ticks across "
              f"one gait cycle (the direct leg, nominal impedance): detected {sw['detected']}, within "
              f"{TARGET_TICKS} ticks of the fault {sw['within_target']}, median {sw['median_from_fault']:g} and at "
              f"most {sw['max_from_fault']} ticks from the fault; at most {sw['max_from_detectable']} ticks from the "
              f"first tick at which the frozen reading is off the true angle by more than "
              f"{sw['threshold_rad']:g} rad (4 counts of the 14-bit joint encoder). Where the knee is nearly still "
              "(turning points, the stance plateau) a frozen reading is still right to 4 counts and cannot be told "
              "from a still knee: it is detected when the knee moves."]
    return "\n".join(lines)


def run_fault_benchmark(out: str | Path, *, subject: str = "adult-compass",
                        command: str = "kneetune bench leg --faults-only",
                        stall_repeats: int = 5, sweep_step: int = 3,
                        settings: LegSettings | None = None) -> dict[str, Any]:
    from kneetune.report.benchmarks_md import update_section

    res = run_faults(subject, stall_repeats=stall_repeats, sweep_step=sweep_step, settings=settings)
    update_section(out, leg_section_name("leg-faults", subject), faults_section(res, command))
    return res
