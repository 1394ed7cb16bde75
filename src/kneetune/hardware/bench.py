"""``kneetune bench leg``: the hardware path's targets, measured on the virtual leg.

* **loop timing**: the paced control process (300 Hz, the virtual leg behind
  the SDK's interfaces) for ``seconds`` while an FPI trial runs in the tuner
  process, and, as the baseline measured in the same run, the same loop with
  the tuner process idle: mean rate, p99 and largest period, late ticks
  (period > 2 dt);
* **faults**: each injectable fault at ``fault_at_s`` on the unpaced
  virtual leg: the reaction in control ticks from the first faulty reading to
  the safe impedance, and for the stalled tuner whether any impedance outside
  the admissible range reached the leg;
* **tuning**: the same ``trials`` FPI trials (same seeds, so the same initial
  impedances) on the episodic direct simulation (``kneetune tune``), on the
  direct leg (the leg's loop in one process) and on the virtual leg's
  processes; success rates with Wilson 95 % intervals.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from kneetune.experiment.config import ExperimentConfig
from kneetune.hardware.direct import LegSettings
from kneetune.hardware.fault_bench import DEFAULT_LEG_SUBJECTS, leg_section_name
from kneetune.hardware.plant import physics_ticks_per_tick
from kneetune.hardware.run import RunOptions, run_virtual_leg
from kneetune.hardware.session import periods_over, start_virtual, timing, trips
from kneetune.hardware.shm import COL
from kneetune.hardware.trial import prepare_trial, run_direct_leg_trial
from kneetune.hardware.watchdog import PACED_DEADLINE_PERIODS
from kneetune.report.benchmarks_md import section_preamble, update_section

#: the rates whose watchdog deadline (2.5 periods) the timing rows count periods over
DEADLINE_RATES_HZ = (900.0, 300.0)


def pauses_over(rows: np.ndarray, limits_ms: list[float]) -> list[tuple[float, int]]:
    """Host pauses of the control process longer than each limit [ms]: per tick, its end (lateness plus
    compute) less the previous tick's end, from the ring's ``late_ms`` and ``compute_us`` columns."""
    end = rows[COL["late_ms"]] + rows[COL["compute_us"]] * 1e-3
    grow = np.diff(end)
    return [(float(m), int(np.count_nonzero(grow > m))) for m in limits_ms]


def _uptime() -> str:
    try:
        return Path("/proc/loadavg").read_text().strip()
    except OSError:
        return ""


def wilson(k: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """Wilson score 95 % interval of a proportion k / n."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (max(0.0, c - h), min(1.0, c + h))


def loop_timing(subject: str, seconds: float, *, with_tuner: bool, seed: int = 0,
                settings: LegSettings | None = None, watchdog_deadline_s: float | None = None) -> dict[str, Any]:
    """The paced virtual leg for ``seconds``; with an FPI trial in the tuner process or idle.

    Besides the rate and periods: the watchdog's trips, the leg time the loop ran (a trip ends it), the
    tick periods over the watchdog's deadline, and the host's **pauses**: the growth of a tick's end
    (lateness plus compute) over the previous tick's, i.e. the heartbeat gap the watchdog sees less one
    period.  A pause during the sleep makes a tick late, one during the tick's compute (the process
    descheduled or its virtual CPU stolen) makes it long; the watchdog of a loop at rate R takes over at a
    pause of 1.5 periods (its deadline, 2.5 periods, less the period).  Counted against each of
    :data:`DEADLINE_RATES_HZ` (1.67 ms at 900 Hz, 5 ms at 300 Hz): how often the same host would have
    stopped a loop at those rates."""
    cfg = ExperimentConfig(tuner="fpi", subject=subject, seed=seed)
    cfg = dataclasses.replace(cfg, protocol=dataclasses.replace(cfg.protocol, max_cycles=500))
    settings = settings or LegSettings()
    setup = prepare_trial(cfg, 0, settings)
    ses = start_virtual(subject, setup.initial, settings, paced=True, watchdog_deadline_s=watchdog_deadline_s)
    ticks0, wall0 = int(ses.source.status.a[0]), time.monotonic()
    try:
        if with_tuner:
            from kneetune.hardware.trial import run_leg_trial
            from kneetune.hardware.walker import LegWalker

            class _Timed(LegWalker):
                def walk(self, *a: Any, **k: Any) -> Any:
                    if time.monotonic() - wall0 > seconds:
                        self.source.request_stop()
                    return super().walk(*a, **k)

            walker = _Timed(setup.subject, ses.source, backend="osl-virtual")
            run_leg_trial(cfg, setup, walker)
        else:
            time.sleep(seconds)
    finally:
        wall = time.monotonic() - wall0
        ticks = int(ses.source.status.a[0])
        ses.stop()
    out = timing(ses.path, ses.rate_hz, ticks, wall, ticks0)
    out["periods_over_ms"] = periods_over(ses.path, [ses.deadline_s * 1e3])
    out["watchdog_deadline_ms"] = ses.deadline_s * 1e3
    out["watchdog_trips"] = [t for t in trips(ses.source.status) if t["source"] == "watchdog"]
    out["ran_s"] = ticks / ses.rate_hz
    out["physics_ticks_per_tick"] = physics_ticks_per_tick(setup.subject, ses.rate_hz)
    out["uptime"] = _uptime()
    ring = ses.source.ring
    rows = ring.rows(max(0, ring.count - ring.capacity + 1), ring.count)
    out["compute_us_p99"] = float(np.percentile(rows[COL["compute_us"]], 99))
    out["compute_us_mean"] = float(np.mean(rows[COL["compute_us"]]))
    out["pauses_over_ms"] = pauses_over(rows, [(PACED_DEADLINE_PERIODS - 1.0) * 1e3 / r for r in DEADLINE_RATES_HZ])
    out["with_tuner"] = with_tuner
    out["rate_target_hz"] = ses.rate_hz
    out["load_1min"] = os.getloadavg()[0]
    ses.close()
    return out


def tuning_comparison(subject: str, trials: int, *, max_cycles: int = 500, seed: int = 0,
                      processes: bool = True, tuner: str = "fpi",
                      settings: LegSettings | None = None) -> dict[str, Any]:
    """Success of ``tuner`` on the episodic simulation, the direct leg and the virtual leg, same trials."""
    from kneetune.experiment.tune import build_problem, build_subject, draw_initial_table, run_one
    from kneetune.sim.registry import make_simulator

    cfg = ExperimentConfig(tuner=tuner, subject=subject, seed=seed, trials=trials)
    cfg = dataclasses.replace(cfg, protocol=dataclasses.replace(cfg.protocol, max_cycles=max_cycles))
    settings = settings or LegSettings()
    sim = make_simulator("mujoco", build_subject(cfg), measure_intact=False)
    problem = build_problem(cfg, sim)
    draws = draw_initial_table(cfg, sim, problem, list(range(trials)))
    res: dict[str, list[Any]] = {"episodic": [], "direct_leg": [], "virtual_leg": []}
    same = 0
    for i in range(trials):
        ep = run_one(cfg, i, sim, problem, draws[i]).summary
        res["episodic"].append((ep["success"], ep["tuning_cycles"]))
        d = run_direct_leg_trial(cfg, i, settings)
        res["direct_leg"].append((d.summary["success"], d.summary["tuning_cycles"]))
        if processes:
            v = run_virtual_leg(cfg, settings, RunOptions(paced=False, trial=i))
            res["virtual_leg"].append((v["success"], v["tuning_cycles"]))
            same += int((v["success"], v["tuning_cycles"]) == (d.summary["success"], d.summary["tuning_cycles"]))
    out: dict[str, Any] = {"tuner": tuner, "subject": subject, "trials": trials, "max_cycles": max_cycles,
                           "identical_direct_vs_virtual": same if processes else None}
    for key, rows in res.items():
        if not rows:
            continue
        n_ok = sum(1 for ok, _ in rows if ok)
        cyc = [float(c) for ok, c in rows if ok]
        out[key] = {"success": n_ok, "rate": n_ok / len(rows), "ci95": wilson(n_ok, len(rows)),
                  "tuning_cycles_mean": float(np.mean(cyc)) if cyc else None}
    return out


def leg_section(timing_rows: list[dict[str, Any]], faults: list[dict[str, Any]], tuning: list[dict[str, Any]],
                command: str, subject: str = "adult-compass") -> str:
    rate = float(timing_rows[0].get("rate_target_hz", 300.0)) if timing_rows else 300.0
    title = "## Hardware path: the virtual leg (targets of the hardware path)"
    if subject not in DEFAULT_LEG_SUBJECTS:
        title += f": {subject}"
    lines = [title, "", section_preamble(command)]
    loads = [r["load_1min"] for r in timing_rows if r.get("load_1min") is not None]
    if loads:
        lines += [f"- load average (1 min) at the end of each timing row: {', '.join(f'{v:.1f}' for v in loads)}", ""]
    ticks_per = timing_rows[0].get("physics_ticks_per_tick", 1) if timing_rows else 1
    deadline = float(timing_rows[0].get("watchdog_deadline_ms", 2.5e3 / rate)) if timing_rows else 2.5e3 / rate
    over = [f"{lim:.2f}" for lim, _ in timing_rows[0].get("pauses_over_ms", [])] if timing_rows else []
    lines += [f"Paced control process at {rate:g} Hz (the leg's control rate, `--rate-hz`; the walker takes "
              f"{ticks_per} physics tick(s) of its own per control tick; deadline loop, sleeps to each "
              "absolute deadline), the virtual "
              "leg behind the SDK's ActuatorBase/EncoderBase/LoadcellBase; the tuner (FPI) in a separate "
              f"process, the watchdog (deadline {deadline:.2f} ms) in a third. Baseline: the same loop with the "
              "tuner process idle, same run. A watchdog trip ends the row early (the safe state, as designed). "
              "'Periods over the deadline' counts the tick periods longer than the watchdog's deadline; 'pauses "
              f"over {' / '.join(over)} ms' the host's pauses of the control process (the growth of a tick's "
              "lateness plus compute over the previous tick's: in its sleep or in its compute) longer than the "
              f"margin a loop at {' / '.join(f'{r:g}' for r in DEADLINE_RATES_HZ)} Hz has before its watchdog "
              "takes over (1.5 periods); the pause that trips the watchdog ends the row and is in no row.",
              "", "| tuner process | ran [s] | ticks | mean rate [Hz] | p99 period [ms] | max period [ms] | late ticks "
              "(> 2 dt) | watchdog trips | periods over the deadline | pauses over "
              + " / ".join(f"{v} ms" for v in over)
              + " | loop compute mean / p99 [us] | target |", "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|"]
    for r in timing_rows:
        ok = r["rate_hz_mean"] is not None and abs(r["rate_hz_mean"] - rate) <= 0.01 * rate \
            and r["period_p99_ms"] <= 4.0 and not r.get("watchdog_trips")
        counts = (f"{sum(n for _, n in r.get('periods_over_ms', []))} | "
                  + " / ".join(str(n) for _, n in r.get("pauses_over_ms", [])))
        lines.append(f"| {'FPI trial running' if r['with_tuner'] else 'idle (baseline)'} | "
                     f"{r.get('ran_s', math.nan):.1f} | {r['ticks']} | "
                     f"{r['rate_hz_mean']:.2f} | {r['period_p99_ms']:.2f} | {r['period_max_ms']:.2f} | "
                     f"{r['late_ticks']} | {len(r.get('watchdog_trips') or [])} | {counts} | "
                     f"{r['compute_us_mean']:.0f} / {r['compute_us_p99']:.0f} | "
                     f"{rate:g} Hz +-1 %, p99 <= 4 ms, no trip: {'met' if ok else 'MISSED'} |")
    ups = [r["uptime"] for r in timing_rows if r.get("uptime")]
    if ups:
        lines += ["", "`/proc/loadavg` at the end of each timing row: " + "; ".join(f"`{u}`" for u in ups)]
    del faults  # their own section: kneetune bench leg-faults (written by this benchmark too)
    lines += ["", f"Fault reactions: section `{leg_section_name('leg-faults', subject)}` (control ticks per fault)."]
    lines += ["", "Tuners (noise-free) on the same trials (same seeds and initial impedances): the episodic "
              "direct simulation (`kneetune tune`), the direct leg (the leg's control loop in one process, "
              "continuous walking, limiter and Dephy quantisation) and the virtual leg's processes. "
              "Success rate with Wilson 95 % interval:", "",
              "| tuner | subject | trials | episodic | direct leg | virtual leg | virtual = direct trial by trial |",
              "|---|---|---:|---|---|---|---:|"]

    def fmt(d: dict[str, Any] | None) -> str:
        if not d:
            return "-"
        lo, hi = d["ci95"]
        return f"{d['success']} ({100 * d['rate']:.0f} %, {100 * lo:.0f}-{100 * hi:.0f} %)"

    for t in tuning:
        lines.append(f"| {t.get('tuner', 'fpi')} | {t['subject']} | {t['trials']} | {fmt(t.get('episodic'))} | "
                     f"{fmt(t.get('direct_leg'))} | "
                     f"{fmt(t.get('virtual_leg'))} | {t['identical_direct_vs_virtual']} |")
    return "\n".join(lines)


def run_leg_benchmark(out: str | Path, *, subject: str = "adult-compass", seconds: float = 60.0, trials: int = 30,
                      max_cycles: int = 500, command: str = "kneetune bench leg",
                      tuners: tuple[str, ...] = ("fpi",), settings: LegSettings | None = None) -> dict[str, Any]:
    settings = settings or LegSettings()
    rows = [loop_timing(subject, seconds, with_tuner=True, settings=settings),
            loop_timing(subject, seconds, with_tuner=False, settings=settings)]
    from kneetune.hardware.fault_bench import run_fault_benchmark

    faults = run_fault_benchmark(out, subject=subject, command=command, settings=settings)
    tuning = [tuning_comparison(subject, trials, max_cycles=max_cycles, tuner=t, settings=settings)
              for t in tuners] if trials > 0 else []
    update_section(out, leg_section_name("leg", subject), leg_section(rows, [], tuning, command, subject))
    return {"timing": rows, "faults": faults, "tuning": tuning}
