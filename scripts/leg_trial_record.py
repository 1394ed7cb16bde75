"""A tuner's trials on the direct leg (the leg's control loop in one process), update by update.

For each trial: success, tuning cycles, the reason the leg stopped, falls, resets per phase, and
then per update (``--verbose``): the event, which phases are inside the tolerance, the peak errors
[deg] and duration errors [% of the duration reference] per phase, and which phases were reset; the
last update's impedance against the admissible range (a parameter at its bound is named).  The
episodic simulation's result for the same trial (``kneetune tune``'s) is printed beside it.

    PYTHONPATH=src .venv/bin/python scripts/leg_trial_record.py --subject adult --tuner newton \\
        --trials 0-4 --max-cycles 200 [--rate-hz 300] [--verbose]
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from kneetune.experiment.config import ExperimentConfig
from kneetune.hardware.direct import LegSettings
from kneetune.hardware.trial import run_direct_leg_trial
from kneetune.phases import PHASE_NAMES


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--subject", default="adult")
    ap.add_argument("--tuner", default="newton")
    ap.add_argument("--trials", default="0-4")
    ap.add_argument("--max-cycles", type=int, default=200)
    ap.add_argument("--rate-hz", type=float, default=None)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--rule-as-is", action="store_true", help="the prosthesis-only rule without the leg's "
                    "stance-flexion guard (LegSettings.stance_flexion_first False)")
    ap.add_argument("--episodic", action="store_true", help="also run the episodic simulation's trial")
    ap.add_argument("--verbose", action="store_true")
    a = ap.parse_args()
    lo, _, hi = a.trials.partition("-")
    idx = list(range(int(lo), int(hi or lo) + 1))
    cfg = ExperimentConfig(tuner=a.tuner, subject=a.subject, seed=a.seed, trials=max(idx) + 1)
    cfg = dataclasses.replace(cfg, protocol=dataclasses.replace(cfg.protocol, max_cycles=a.max_cycles))
    settings = LegSettings(rate_hz=a.rate_hz, stance_flexion_first=not a.rule_as_is)
    if a.episodic:
        from kneetune.experiment.tune import build_problem, build_subject, draw_initial_table, run_one
        from kneetune.sim.registry import make_simulator

        sim = make_simulator("mujoco", build_subject(cfg), measure_intact=False)
        problem = build_problem(cfg, sim)
        draws = draw_initial_table(cfg, sim, problem, idx)
    for i in idx:
        out = run_direct_leg_trial(cfg, i, settings)
        rec = out.record
        s = out.summary
        line = (f"trial {i}: success {s['success']}, tuning cycles {s['tuning_cycles']}, stopped {out.stopped}, "
                f"falls (walker restarts) {out.walker.source.plant.falls}")
        if rec is not None:
            line += (f", updates {len(rec.cycle)}, resets {rec.resets} per phase {rec.phase_resets.tolist()}, "
                     f"record falls {rec.falls}, tuner failures {rec.tuner_failures}, "
                     f"converged cycle per phase {rec.phase_converged_cycle}")
        if a.episodic:
            ep = run_one(cfg, i, sim, problem, draws[i]).summary
            line += f"; episodic: success {ep['success']}, tuning cycles {ep['tuning_cycles']}"
        print(line, flush=True)
        if rec is None:
            continue
        if a.verbose:
            for k in range(len(rec.cycle)):
                pe = np.degrees(rec.peak_error_rad[k])
                de = 100 * rec.duration_error_frac[k]
                inside = "".join("x" if v else "." for v in rec.phase_inside[k])
                reset = ",".join(PHASE_NAMES[m] for m in range(4) if rec.reset_phases[k][m]) or "-"
                print(f"  {k:3d} cyc {rec.cycle[k]:4d} {rec.event[k]:10s} in {inside} peak "
                      + " ".join(f"{v:+6.2f}" for v in pe) + " dur% " + " ".join(f"{v:+6.2f}" for v in de)
                      + f" reset {reset}")
        if rec.impedance:
            rng = out.walker.subject.impedance_range
            imp = np.asarray(rec.impedance[-1]).reshape(4, 3)
            low, high = rng.low(), rng.high()
            names = ("K", "B", "theta_e")
            at = [f"{PHASE_NAMES[m]} {names[j]} at {'low' if abs(imp[m, j] - low[m, j]) < 1e-9 else 'high'}"
                  for m in range(4) for j in range(3)
                  if abs(imp[m, j] - low[m, j]) < 1e-9 or abs(imp[m, j] - high[m, j]) < 1e-9]
            pe = np.degrees(rec.peak_error_rad[-1])
            de = 100 * rec.duration_error_frac[-1]
            print(f"  last update: peak err [deg] {np.round(pe, 2).tolist()}, duration err [%] "
                  f"{np.round(de, 2).tolist()}, inside {rec.phase_inside[-1].tolist()}; at a bound: {at or 'none'}")


if __name__ == "__main__":
    main()
