"""Trace clinic sessions of the Newton tuner, update by update, against the oracle.

For each chosen held-out person (normative target, factory start, the clinic cases from
``--cache``), run one session of ``--row`` exactly as ``kneetune bench clinic`` does (same
streams, same conditions) and print, per update: the cycle, the event (ok, fall, safety reset,
success), the impedance's distance from the factory start and from the oracle's impedance
(max-norm and RMS in maximum action steps), the true (noise-free) error against the scored,
reachable target (largest |error| in tolerance units, and which phase/component), the step
commanded (max |u|) and the fraction of it the safety test kept.  Per session it summarises:
the falls (cycle, distance from start and from oracle), the nearest approach to the oracle, where
the session ends, the updates spent walking back after each fall, and the oracle's own error.

    PYTHONPATH=src python scripts/clinic_newton_trace.py --cache /tmp/clinic5/cases-cache \\
        --people test-000,test-004 [--row newton|newton+prior --prior FILE] [--newton KEY=VALUE ...] \\
        [--verbose] [--out trace.json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
from clinic_newton_sweep import field_overrides  # scripts/: the same KEY=VALUE parser

from kneetune.experiment.clinic_bench import ClinicBenchConfig, NewtonOptions, default_cases, default_factory
from kneetune.experiment.clinic_session import WalkingConditions, run_session
from kneetune.experiment.config import ExperimentConfig
from kneetune.subjects.population import DEFAULT_SEEDS
from kneetune.tuners import registry
from kneetune.tuners.newton import NewtonConfig


def trace_session(case: Any, row: str, settings: NewtonConfig, conditions: WalkingConditions,
                  seed: int) -> dict[str, Any]:
    cfg = ExperimentConfig(tuner="newton", subject="adult-compass")
    spec = registry.get("newton")
    t0 = time.perf_counter()
    out = run_session(cfg, spec, case, conditions, default_factory("mujoco"), seed=seed, row=row,
                      settings=settings)
    wall = time.perf_counter() - t0
    rec = out.record
    prob = case.problem
    step = prob.max_step().reshape(12)
    start = case.start.to_vector()
    oracle = case.oracle.to_vector()
    tp = prob.bounds.tolerance_peak_rad
    # the session's own protocol's tolerance (pice-human widens the duration tolerance)
    td = conditions.bounds(prob.bounds).tolerance_duration_frac
    scales = list(rec.tuner_stats.get("step_scales", []))
    d_so = (oracle - start) / step
    updates = []
    for k in range(len(rec.cycle)):
        imp = np.asarray(rec.impedance[k], dtype=float)
        ds, do = (imp - start) / step, (imp - oracle) / step
        dp, dd = np.asarray(rec.peak_error_rad[k]), np.asarray(rec.duration_error_frac[k])
        err = np.stack([dp / tp, dd / td], axis=1)  # (4, 2) true error, tolerance units
        a = np.asarray(rec.action[k], dtype=float)
        finite = bool(np.all(np.isfinite(err)))
        j = int(np.nanargmax(np.abs(err))) if finite else -1
        updates.append({
            "cycle": rec.cycle[k], "event": rec.event[k],
            "from_start_max": float(np.max(np.abs(ds))), "from_start_rms": float(np.sqrt(np.mean(ds * ds))),
            "from_oracle_max": float(np.max(np.abs(do))), "from_oracle_rms": float(np.sqrt(np.mean(do * do))),
            "progress": float(1.0 - np.linalg.norm(do) / max(np.linalg.norm(d_so), 1e-9)),
            "err_max_tol": float(np.max(np.abs(err))) if finite else None,
            "err_where": None if j < 0 else f"{'STF STE SWF SWE'.split()[j // 2]}-{'pd'[j % 2]}",
            "err_tol": None if not finite else np.round(err, 2).tolist(),
            "inside": bool(rec.inside[k]),
            "step_max": float(np.nanmax(np.abs(a))) if np.any(np.isfinite(a)) else None,
            "reset": [bool(v) for v in rec.reset_phases[k]],
        })
    # step scales are per act(): one per update that was followed by an action
    acts = [u for u in updates if u["step_max"] is not None]
    for u, sc in zip(acts, scales, strict=False):
        u["step_kept"] = sc
    falls = [{"cycle": u["cycle"], "from_start_max": u["from_start_max"], "from_oracle_max": u["from_oracle_max"],
              "from_oracle_rms": u["from_oracle_rms"], "progress": u["progress"]}
             for u in updates if u["event"] == "reset_fall"]  # the impedance walked when it fell
    # updates after each fall until the session is back as close to the oracle as before it
    back = []
    for i, u in enumerate(updates):
        if u["event"] != "reset_fall" or i == 0:
            continue
        before = updates[i - 1]["from_oracle_rms"]
        n = next((m - i for m in range(i + 1, len(updates)) if updates[m]["from_oracle_rms"] <= before), None)
        back.append(n)
    kept = [s for s in scales if s is not None]
    best = min(updates, key=lambda u: u["from_oracle_rms"])
    last = updates[-1]
    return {
        "person": case.person_id, "row": row, "success": out.metrics["success"],
        "cycles": rec.cycles_run, "falls": rec.falls, "safety_resets": out.metrics["safety_resets"],
        "walk_restarts": out.metrics["walk_restarts"],
        "wall_s": wall,
        "start_to_oracle_max": float(np.max(np.abs(d_so))), "start_to_oracle_rms": float(np.sqrt(np.mean(d_so**2))),
        "start_to_oracle_updates_at_gain": float(np.max(np.abs(d_so)) / max(settings.gain, 1e-9)),
        "falls_at": falls, "updates_to_walk_back": back,
        "best": {k: best[k] for k in ("cycle", "from_oracle_rms", "from_oracle_max", "err_max_tol", "progress")},
        "end": {k: last[k] for k in ("cycle", "event", "from_oracle_rms", "from_oracle_max", "err_max_tol",
                                     "err_where", "progress", "inside")},
        "steps": len(kept), "steps_cut_to_zero": sum(1 for s in kept if s == 0.0),
        "steps_shortened": sum(1 for s in kept if 0.0 < s < 1.0),
        "holds": sum(1 for s in scales if s is None),
        "mean_step_max": float(np.mean([u["step_max"] for u in acts])) if acts else None,
        "inside_updates": sum(u["inside"] for u in updates), "updates": len(updates),
        "trace": updates,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cache", default="/tmp/clinic5/cases-cache")
    ap.add_argument("--split", default="test")
    ap.add_argument("--population", type=int, default=30)
    ap.add_argument("--people", default="", help="comma-separated ids (default: all of the population)")
    ap.add_argument("--row", default="newton")
    ap.add_argument("--prior", default=None, help="the newton+prior row's prior file")
    ap.add_argument("--newton", action="append", default=[], help="NewtonConfig override KEY=VALUE")
    ap.add_argument("--update", default="pice-human")
    ap.add_argument("--no-restart", action="store_true", help="a full safety reset does not restart the walk")
    ap.add_argument("--verbose", action="store_true", help="print every update")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    bench = ClinicBenchConfig(population=args.population, split=args.split)
    cases, _ = default_cases(bench, args.split, args.population, Path(args.cache))
    want = [p for p in args.people.split(",") if p] or [c.person_id for c in cases]
    conditions = dataclasses.replace(WalkingConditions(), update_protocol=args.update,
                                     restart_on_full_reset=not args.no_restart)
    # the benchmark's own newton row (its clinic defaults: fall memory, whole boundary steps, ...)
    settings = dataclasses.replace(NewtonOptions.of(bench).config(args.prior),
                                   **field_overrides(NewtonConfig, args.newton))
    seed = DEFAULT_SEEDS[args.split]
    results = []
    for case in cases:
        if case.person_id not in want:
            continue
        r = trace_session(case, args.row, settings, conditions, seed)
        if args.verbose:
            for u in r["trace"]:
                print(f"  {u['cycle']:4d} {u['event']:8s} start {u['from_start_max']:5.2f} oracle "
                      f"{u['from_oracle_max']:5.2f}/{u['from_oracle_rms']:5.2f} prog {u['progress']:+.2f} "
                      f"err {u['err_max_tol'] if u['err_max_tol'] is None else round(u['err_max_tol'], 2)} "
                      f"{u['err_where']} step {u['step_max']} kept {u.get('step_kept')}")
        summary = {k: v for k, v in r.items() if k != "trace"}
        print(json.dumps(summary), flush=True)
        results.append(r)
    n = len(results)
    if n:
        print(f"people {n}: success {sum(r['success'] for r in results)}, falls/person "
              f"{np.mean([r['falls'] for r in results]):.2f}, end progress "
              f"{np.mean([r['end']['progress'] for r in results]):.2f}, best progress "
              f"{np.mean([r['best']['progress'] for r in results]):.2f}, cut-to-zero steps "
              f"{np.mean([r['steps_cut_to_zero'] for r in results]):.1f}, shortened "
              f"{np.mean([r['steps_shortened'] for r in results]):.1f} of {np.mean([r['steps'] for r in results]):.1f}")
    if args.out:
        Path(args.out).write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
