"""The leg's control rate against the walker's own: the nominal gait and what a stalled loop can do.

For a subject (default ``adult``, the footed walker at 900 Hz) and leg control rates (default 900 and
300 Hz), the nominal impedance's continuous gait on the direct leg (the leg's control loop in one
process, prosthesis-only FSM) against ``kneetune walk --mode continuous`` (the 900-Hz simulation), read as
a leg reads it.  Two leg settings per rate: ``exact`` (no theta_e ramp, no torque blend, exact gains:
the rate alone) and ``default`` (the leg's limiter and Dephy quantisation, as the leg runs).  Per
setting: the four phases' peaks [deg] and durations [ms] (mean over the measured cycles), the largest
difference from the simulation's, and the largest cycle-to-cycle sd of a peak.  The two-foot FSM
is the simulation's rule, so it is the one compared (``--fsm``).

Then the safety figure: the largest knee motion [deg] of the simulated gait within a window of each
watchdog deadline (2.5 periods at each rate) and of that deadline plus 2 periods (the watchdog's
measured reaction: the safe state 2 ticks after the stall): what the knee can do under the last
command while the loop is stalled and before the safe state.

    PYTHONPATH=src .venv/bin/python scripts/leg_rate_gait.py [--subject adult] [--rates 900,300]
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from kneetune.features import heel_strike_indices, knee_cycle_features
from kneetune.hardware.direct import LegSettings, direct_walker, subject_limits
from kneetune.hardware.walker import leg_signals
from kneetune.sim.registry import make_simulator
from kneetune.sim.results import EvaluationMode
from kneetune.subjects import make_subject


def simulated(subject_name: str, cycles: int, skip: int) -> tuple[np.ndarray, np.ndarray, object]:
    s = make_subject(subject_name)
    ref = make_simulator("mujoco", s).walk(s.nominal_impedance, cycles=cycles, mode=EvaluationMode.CONTINUOUS,
                                           keep_traces=True)
    tr = ref.traces[0]
    hs = heel_strike_indices(tr.phase[:, 0])
    peaks, durs = [], []
    for k in range(skip, len(hs) - 1):
        a, b = int(hs[k]), int(hs[k + 1]) + 1
        sig = leg_signals(tr.t_s[a:b], tr.knee_rad[a:b, 0], tr.knee_vel_rad_per_s[a:b, 0], tr.phase[a:b, 0],
                          tr.foot_force_n[a:b, 0], tr.foot_force_n[a:b, 1])
        f = knee_cycle_features(sig, 0, b - a - 1, s.fsm)
        peaks.append(np.degrees(f.peaks_rad()))
        durs.append(1e3 * np.asarray(f.durations_s()))
    return np.array(peaks), np.array(durs), tr


def on_leg(subject_name: str, rate: float, exact: bool, fsm: str, walks: int, skip: int) -> tuple[np.ndarray, ...]:
    s = make_subject(subject_name)
    settings = LegSettings(fsm=fsm, rate_hz=rate)
    if exact:
        settings = LegSettings(fsm=fsm, rate_hz=rate, quantise=False, limits=subject_limits(
            s, settings, equilibrium_rate_rad_per_s=math.inf, blend_at_switch=False))
    w = direct_walker(s, s.nominal_impedance, settings)
    peaks, durs = [], []
    for i in range(walks):
        res = w.walk(s.nominal_impedance)
        if res.fell:
            raise SystemExit(f"{subject_name} fell on the leg at {rate:g} Hz ({'exact' if exact else 'default'})")
        if i >= skip:
            f = res.cycles[0].prosthetic
            peaks.append(np.degrees(f.peaks_rad()))
            durs.append(1e3 * np.asarray(f.durations_s()))
    return np.array(peaks), np.array(durs), np.array([w.source.plant.falls])


def window_motion_deg(t_s: np.ndarray, theta: np.ndarray, window_s: float) -> float:
    """Largest |theta(t2) - theta(t1)| over t2 - t1 <= window_s [deg] (trace samples)."""
    dt = float(np.median(np.diff(t_s)))
    n = max(1, int(round(window_s / dt)))
    best = 0.0
    for k in range(1, n + 1):
        best = max(best, float(np.max(np.abs(theta[k:] - theta[:-k]))))
    return math.degrees(best)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--subject", default="adult")
    ap.add_argument("--rates", default="900,300")
    ap.add_argument("--fsm", default="two-foot")
    ap.add_argument("--walks", type=int, default=14, help="leg walks (each measures one cycle, every other)")
    ap.add_argument("--skip", type=int, default=4, help="first walks / cycles left out (transient)")
    a = ap.parse_args()
    rates = [float(r) for r in a.rates.split(",")]
    sp, sd, tr = simulated(a.subject, 2 * a.walks + 2, 2 * a.skip)
    names = ("STF", "STE", "SWF", "SWE")
    print(f"subject {a.subject}, FSM {a.fsm}; simulation ({len(sp)} cycles): peaks "
          + ", ".join(f"{n} {v:.2f}" for n, v in zip(names, sp.mean(0), strict=True)) + " deg; durations "
          + ", ".join(f"{n} {v:.1f}" for n, v in zip(names, sd.mean(0), strict=True)) + " ms")
    print("| rate [Hz] | physics ticks per tick | leg settings | peaks STF/STE/SWF/SWE [deg] | durations [ms] "
          "| max peak diff [deg] | max duration diff [% of cycle] | max peak sd [deg] |")
    print("|---:|---:|---|---|---|---:|---:|---:|")
    cycle_ms = float(sd.mean(0).sum())
    for rate in rates:
        for exact in (True, False):
            lp, ld, _ = on_leg(a.subject, rate, exact, a.fsm, a.walks, a.skip)
            dp = float(np.max(np.abs(lp.mean(0) - sp.mean(0))))
            dd = float(np.max(np.abs(ld.mean(0) - sd.mean(0)))) / cycle_ms * 100
            print(f"| {rate:g} | {round(900.0 / rate) if a.subject == 'adult' else '-'} | "
                  f"{'exact gains, no ramp' if exact else 'default limiter + quantisation'} | "
                  + "/".join(f"{v:.2f}" for v in lp.mean(0)) + " | " + "/".join(f"{v:.1f}" for v in ld.mean(0))
                  + f" | {dp:.2f} | {dd:.2f} | {float(lp.std(0).max()):.3f} |")
    theta = np.asarray(tr.knee_rad[:, 0])
    t = np.asarray(tr.t_s)
    vmax = float(np.max(np.abs(tr.knee_vel_rad_per_s[:, 0])))
    print(f"\nknee speed of the simulated gait: at most {vmax:.2f} rad/s ({math.degrees(vmax):.0f} deg/s)")
    print("| leg rate [Hz] | watchdog deadline [ms] | knee motion within it [deg] | deadline + 2 periods [ms] "
          "| knee motion within it [deg] |")
    print("|---:|---:|---:|---:|---:|")
    for rate in sorted(set(rates) | {900.0, 300.0}, reverse=True):
        d = 2.5 / rate
        d2 = d + 2.0 / rate
        print(f"| {rate:g} | {1e3 * d:.2f} | {window_motion_deg(t, theta, d):.2f} | {1e3 * d2:.2f} | "
              f"{window_motion_deg(t, theta, d2):.2f} |")


if __name__ == "__main__":
    main()
