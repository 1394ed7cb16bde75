"""Compare variants of the clinic's Newton row on one split, person by person.

Each variant is the benchmark's own Newton row (``kneetune bench clinic``'s defaults: the same
cases, streams and walking conditions) with some :class:`~kneetune.tuners.newton.NewtonConfig`
fields overridden.  Choose the defaults on the training split; the test split is for the
benchmark's figures.  Per variant it prints the held success, success without a fall, the mean
cycles to success, falls and safety resets per person, and the people it wins and loses against
the first variant (paired: every variant meets the same person with the same strides and noise).

    PYTHONPATH=src python scripts/clinic_newton_sweep.py --cache RUN/cases-cache --split train \\
        --population 40 --variant base: --variant sig1:safety_sigmas=1 [--prior FILE] [--workers 2] \\
        [--out sweep.json]

A variant is ``NAME:KEY=VALUE,KEY=VALUE`` (``NAME:`` alone: the defaults); ``NAME@TAG:...`` walks
the same people with the tuner's own streams (exploration, sensor noise) drawn under another name,
a replicate that shows how much of a difference is chance (the strides are the person's own).  ``--conditions
KEY=VALUE`` overrides a :class:`~kneetune.experiment.clinic_session.WalkingConditions` field for
every variant (e.g. ``restart_on_full_reset=false``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from kneetune.experiment.clinic_bench import ClinicBenchConfig, NewtonOptions, default_cases, default_factory
from kneetune.experiment.clinic_session import WalkingConditions, run_session
from kneetune.experiment.config import ExperimentConfig
from kneetune.experiment.pool import run_in_processes
from kneetune.subjects.population import DEFAULT_SEEDS
from kneetune.tuners import registry
from kneetune.tuners.newton import NewtonConfig


def _value(cls: type, key: str, text: str) -> Any:
    fields = {f.name: f for f in dataclasses.fields(cls)}
    if key not in fields:
        raise SystemExit(f"{cls.__name__} has no field {key!r}")
    kind = str(fields[key].type)
    if kind == "bool":
        return text.lower() in ("1", "true", "yes")
    if kind == "int":
        return int(text)
    if kind == "float":
        return float(text)
    return None if text.lower() == "none" else text


def field_overrides(cls: type, items: Iterable[str]) -> dict[str, Any]:
    """``KEY=VALUE`` items as ``cls``'s fields, each value of its field's type (``none``: None)."""
    out: dict[str, Any] = {}
    for item in filter(None, items):
        k, v = item.split("=", 1)
        out[k] = _value(cls, k, v)
    return out


def _no_setup() -> None:
    """The workers need nothing before their first session."""


def _session(index: int, args: tuple[Any, str, NewtonConfig, WalkingConditions, int]) -> dict[str, Any]:
    del index
    case, row, settings, conditions, seed = args
    t0 = time.perf_counter()
    out = run_session(ExperimentConfig(tuner="newton", subject="adult-compass"), registry.get("newton"), case,
                      conditions, default_factory("mujoco"), seed=seed, row=row, settings=settings)
    m = out.metrics
    return {"person": case.person_id, "success": bool(m["success"]), "cycles": m["cycles_to_success"],
            "falls": int(m["falls"]), "resets": int(m["safety_resets"]), "restarts": int(m["walk_restarts"]),
            "outside": int(m["outside_tolerance_cycles"]), "wall_s": time.perf_counter() - t0}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cache", required=True, help="a run's cases-cache directory")
    ap.add_argument("--split", default="train")
    ap.add_argument("--population", type=int, default=40)
    ap.add_argument("--variant", action="append", default=[], help="NAME:KEY=VALUE,... (NewtonConfig)")
    ap.add_argument("--conditions", default="", help="KEY=VALUE,... (WalkingConditions, every variant)")
    ap.add_argument("--prior", default=None, help="a newton prior file for every variant (the newton+prior row)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    bench = ClinicBenchConfig(population=args.population, split=args.split)
    cases, _ = default_cases(bench, args.split, args.population, Path(args.cache))
    conditions = dataclasses.replace(WalkingConditions(),
                                     **field_overrides(WalkingConditions, args.conditions.split(",")))
    base = NewtonOptions.of(bench).config(args.prior)
    row = "newton+prior" if args.prior else "newton"
    seed = DEFAULT_SEEDS[args.split]
    variants = args.variant or ["base:"]
    results: dict[str, list[dict[str, Any]]] = {}
    for spec in variants:
        name, _, text = spec.partition(":")
        settings = dataclasses.replace(base, **field_overrides(NewtonConfig, text.split(",")))
        t0 = time.perf_counter()
        tag = name.partition("@")[2]
        walked = f"{row}@{tag}" if tag else row
        todo = {k: (c, walked, settings, conditions, seed) for k, c in enumerate(cases)}
        # the project's pool: its workers die with this process, and Ctrl-C stops them
        done = dict(run_in_processes(max(1, args.workers), _no_setup, (), _session, todo))
        rows = [done[k] for k in sorted(done)]
        results[name] = rows
        ok = [r for r in rows if r["success"]]
        first = results[next(iter(results))]
        won = [r["person"] for r, f in zip(rows, first, strict=True) if r["success"] and not f["success"]]
        lost = [r["person"] for r, f in zip(rows, first, strict=True) if f["success"] and not r["success"]]
        print(f"{name:24s} success {len(ok):3d}/{len(rows)} no-fall {sum(r['falls'] == 0 for r in ok):3d} "
              f"cycles {np.mean([r['cycles'] for r in ok]) if ok else float('nan'):6.1f} "
              f"falls/p {np.mean([r['falls'] for r in rows]):5.2f} "
              f"resets/p {np.mean([r['resets'] for r in rows]):5.2f} "
              f"restarts/p {np.mean([r['restarts'] for r in rows]):5.2f} "
              f"wall {time.perf_counter() - t0:5.1f}s  +{len(won)} -{len(lost)}", flush=True)
    if args.out:
        Path(args.out).write_text(json.dumps({"split": args.split, "variants": variants,
                                              "conditions": args.conditions, "results": results}, indent=1))


if __name__ == "__main__":
    main()
