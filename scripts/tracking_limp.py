"""The walker's limp and the tracking target: the measurements of docs/tracking.md.

    PYTHONPATH=src python scripts/tracking_limp.py variants [--subject tutorial]
    PYTHONPATH=src python scripts/tracking_limp.py newton --knee prosthetic|intact --walk continuous|episodic
    PYTHONPATH=src python scripts/tracking_limp.py flip
    PYTHONPATH=src python scripts/tracking_limp.py lookahead

* ``variants``: the tracking error of eq. (8) at the nominal impedance (both
  knees at it), mean over cycles 20-50 of a continuous walk from the
  hand-set state, for the walker as it is and with one simulation parameter
  changed (contact damping ratio, friction, hip servo, control rate).
* ``newton``: Gauss-Newton on the prosthetic (or the intact) knee's 12
  parameters against the tracking error, the Jacobian by central
  differences of one action unit (the problem's step) on ``cycles``-cycle
  walks (the error is the mean of the cycles after ``skip``), steps of at
  most ``--max-step`` units; prints the error and its cycle-to-cycle sd.
* ``flip``: the impedance that tracks the episodic problem (episodic Newton)
  walked continuously: the error over the cycles.
* ``lookahead``: how far the look-ahead's intact cycle is from the one the
  walker actually walks after a one-step change of all 12 parameters.
"""

from __future__ import annotations

import argparse
import dataclasses
from typing import Any

import numpy as np

from kneetune.features import extract_cycles
from kneetune.impedance import Impedance
from kneetune.sim.continuous import concat_traces, make_continuous_simulator
from kneetune.sim.registry import make_physics
from kneetune.sim.runner import HISTORY_TICKS, run_episode
from kneetune.subjects import Subject, make_subject
from kneetune.task.problem import ActionStep

SAFETY_PEAK = np.array([0.184, 0.131, 0.157, 0.105])
SAFETY_DURATION = 0.12


def _errors(cycles: list[Any]) -> np.ndarray:
    """(n, 8): peak errors [deg] and duration errors [ms] of eq. (8)."""
    return np.array([np.concatenate([np.degrees(c.prosthetic.peaks_rad() - c.intact.peaks_rad()),
                                     1000.0 * (c.prosthetic.durations_s() - c.intact.durations_s())])
                     for c in cycles if c.intact is not None])


def _asymmetry(s: Subject, cycles: int = 50, skip: int = 20) -> str:
    ep = run_episode(make_physics("mujoco", s), s, s.nominal_impedance, complete_cycles=cycles,
                     t_max_s=3.0 * cycles)
    if ep.fell:
        return f"fell ({ep.fall_reason}) after {len(ep.cycles)} cycles"
    e = _errors(ep.cycles[skip:])
    peaks = np.degrees([c.prosthetic.peaks_rad() for c in ep.cycles[skip:]]).mean(axis=0)
    return (f"error STF {e[:, 0].mean():+.2f} STE {e[:, 1].mean():+.2f} SWF {e[:, 2].mean():+.2f} "
            f"SWE {e[:, 3].mean():+.2f} deg, STE duration {e[:, 5].mean():+.1f} ms (sd STF {e[:, 0].std():.2f}); "
            f"prosthetic STF peak {peaks[0]:.1f} deg")


def variants(name: str) -> None:
    s0 = make_subject(name)
    c, h = s0.contact, s0.hip_servo
    runs: list[tuple[str, Subject]] = [("as is", s0)]
    for dr in (2.0, 4.0):
        runs.append((f"contact damping ratio {dr:g}", dataclasses.replace(
            s0, contact=dataclasses.replace(c, mujoco_solref=(c.mujoco_solref[0], dr)))))
    for f in (0.6, 0.4, 0.3, 0.25):
        runs.append((f"friction {f:g}", dataclasses.replace(s0, contact=dataclasses.replace(c, friction=f))))
    runs.append(("friction 0.22, damping ratio 2", dataclasses.replace(
        s0, contact=dataclasses.replace(c, friction=0.22, mujoco_solref=(c.mujoco_solref[0], 2.0)))))
    for k in (0.5, 2.0, 4.0):
        runs.append((f"hip servo kp x{k:g}", dataclasses.replace(
            s0, hip_servo=dataclasses.replace(h, kp_nm_per_rad=k * h.kp_nm_per_rad))))
    runs.append(("control rate 600 Hz", dataclasses.replace(s0, control_rate_hz=600.0)))
    for label, subj in runs:
        print(f"{name}, {label}: {_asymmetry(subj)}", flush=True)


def _scaled(e: np.ndarray) -> np.ndarray:
    """deg/ms errors -> the problem's scaled state (safety box |x| <= 1), for the Jacobian."""
    return np.concatenate([np.radians(e[:4]) / SAFETY_PEAK, e[4:] / 1000.0 / SAFETY_DURATION])


def newton(name: str, knee: str, walk: str, iterations: int, max_step: float, cycles: int, skip: int) -> None:
    s = make_subject(name)
    sim = make_continuous_simulator("mujoco", s, episodic=walk == "episodic")
    lo, hi = s.impedance_range.low(), s.impedance_range.high()
    step = ActionStep().resolve(s.impedance_range, s.nominal_impedance)
    n, k = (1, 0) if walk == "episodic" else (cycles, skip)

    def measure(x: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        imp = Impedance.from_array(np.clip(x, lo, hi))
        pros = imp if knee == "prosthetic" else s.nominal_impedance
        sim.set_intact(imp if knee == "intact" else s.intact_impedance)
        sim.restart()
        walked = []
        for _ in range(n):
            r = sim.walk(pros)
            if r.fell:
                return None
            walked.append(r.cycles[0])
        e = _errors(walked[k:])
        return e.mean(axis=0), e.std(axis=0)

    x = (s.nominal_impedance if knee == "prosthetic" else s.intact_impedance).to_array().copy()
    for it in range(iterations + 1):
        m = measure(x)
        if m is None:
            print(f"{it}: the walker falls")
            return
        e, sd = m
        print(f"{it}: peak error {np.round(e[:4], 2).tolist()} deg, duration error {np.round(e[4:], 1).tolist()} ms, "
              f"sd STF/STE {sd[0]:.2f}/{sd[1]:.2f}", flush=True)
        if it == iterations:
            break
        jac = np.zeros((8, 12))
        for j in range(12):
            d = np.zeros(12)
            d[j] = step.flat[j]
            a, b = measure((x.flatten() + d).reshape(4, 3)), measure((x.flatten() - d).reshape(4, 3))
            if a is not None and b is not None:
                jac[:, j] = (_scaled(a[0]) - _scaled(b[0])) / 2
        du = -np.linalg.lstsq(jac, _scaled(e), rcond=1e-3)[0]
        if np.abs(du).max() > max_step:
            du *= max_step / np.abs(du).max()
        x = np.clip(x + (du * step.flatten()).reshape(4, 3), lo, hi)
    ref = s.nominal_impedance.to_array()
    print("final / nominal:", np.round(x / ref, 3).tolist())
    np.save(f"tracking-{knee}-{walk}-{name}.npy", x)


def flip(name: str, path: str) -> None:
    s = make_subject(name)
    x = np.load(path)
    sim = make_continuous_simulator("mujoco", s)
    e = _errors([sim.walk(Impedance.from_array(x)).cycles[0] for _ in range(60)])
    for i in (0, 1, 2, 5, 10, 30, 59):
        print(f"cycle {i}: {np.round(e[i], 1).tolist()}")
    print(f"mean of cycles 10-60: {np.round(e[10:].mean(axis=0), 2).tolist()}")


def lookahead(name: str, changes: int = 20) -> None:
    s = make_subject(name)
    step = ActionStep().resolve(s.impedance_range, s.nominal_impedance)
    rng = np.random.default_rng(0)
    sim = make_continuous_simulator("mujoco", s)
    for _ in range(5):
        sim.walk(s.nominal_impedance)
    dp, dd = [], []
    for _ in range(changes):
        r1 = sim.walk(s.nominal_impedance, keep_traces=True)
        new = np.clip(s.nominal_impedance.to_array() + rng.uniform(-1, 1, (4, 3)) * step,
                      s.impedance_range.low(), s.impedance_range.high())
        r2 = sim.walk(Impedance.from_array(new), keep_traces=True)
        t1, t2 = r1.traces[0], r2.traces[0]
        n_main = int(np.searchsorted(t1.t_s, t2.t_s[HISTORY_TICKS] - 1e-9))
        main1 = dataclasses.replace(t1, **{f.name: getattr(t1, f.name)[:n_main] for f in dataclasses.fields(t1)})
        actual = concat_traces(main1, t2, HISTORY_TICKS)
        walked = extract_cycles(actual.knee(0), actual.knee(1), s.fsm)[0].intact
        seen = r1.cycles[0].intact
        assert walked is not None and seen is not None
        dp.append(np.abs(np.degrees(walked.peaks_rad() - seen.peaks_rad())))
        dd.append(np.abs(1000.0 * (walked.durations_s() - seen.durations_s())))
        sim.walk(s.nominal_impedance)
    print(f"{name}: |look-ahead - walked| intact peaks, max per phase {np.round(np.max(dp, axis=0), 3).tolist()} deg; "
          f"durations {np.round(np.max(dd, axis=0), 2).tolist()} ms ({changes} one-step changes of all 12)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", choices=("variants", "newton", "flip", "lookahead"))
    ap.add_argument("--subject", default="tutorial")
    ap.add_argument("--knee", default="prosthetic", choices=("prosthetic", "intact"))
    ap.add_argument("--walk", default="continuous", choices=("continuous", "episodic"))
    ap.add_argument("--iterations", type=int, default=12)
    ap.add_argument("--max-step", type=float, default=1.0)
    ap.add_argument("--cycles", type=int, default=14)
    ap.add_argument("--skip", type=int, default=4)
    ap.add_argument("--impedance", default="tracking-prosthetic-episodic-tutorial.npy")
    a = ap.parse_args()
    if a.what == "variants":
        variants(a.subject)
    elif a.what == "newton":
        newton(a.subject, a.knee, a.walk, a.iterations, a.max_step, a.cycles, a.skip)
    elif a.what == "flip":
        flip(a.subject, a.impedance)
    else:
        lookahead(a.subject)


if __name__ == "__main__":
    main()
