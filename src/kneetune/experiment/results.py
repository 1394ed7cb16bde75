"""Trial records as Parquet, trial and run summaries as JSON; all written atomically.

Layout of an experiment directory::

    config.json              resolved config and protocol, git commit, kneetune version
    initial.json             the run's table of initial impedances (one per trial)
    trials/trial_0007.parquet   one row per update of trial 7 (see below)
    trials/trial_0007.json      the trial's summary (its presence = finished) and manifest
                             (size, SHA-256, rows of the trial's other files)
    trials/trial_0007_<artefact>.json  the tuner's artefacts (FPI: ``value``, the
                             final Q-functions, a supplemental value)
    summary.json             the run summary (the ``kneetune tune --json`` object)

Parquet columns: ``trial, seed, success, tuning_cycles, resets`` (constant
per trial), ``update, cycle, event, inside``, per phase ``p`` in STF, STE,
SWF, SWE: ``peak_error_rad_p, duration_error_frac_p`` (true features; the
duration error is a fraction of the protocol's duration reference),
``x_peak_p, x_duration_p`` (observed scaled state), ``inside_p`` (inside the
tolerance), ``reset_p`` (the phase was reset after this update), ``u_K_p,
u_B_p, u_theta_e_p`` (scaled action taken after this update), ``cost_p``, and
the impedance walked ``K_p, B_p, theta_e_rad_p``; with a per-cycle target (tracking)
also the target of each update, ``target_peak_rad_p, target_duration_s_p``; on a
leg also the impedance the device rendered ``K_rendered_p, B_rendered_p,
theta_e_rad_rendered_p``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from kneetune.experiment.manifest import end_state, trial_manifest
from kneetune.fileio import json_safe
from kneetune.phases import PHASE_NAMES
from kneetune.report.atomic import write_atomic, write_text_atomic
from kneetune.runs import Run, trial_stem
from kneetune.task.observation import STATE_SHAPE
from kneetune.task.protocol import ProtocolConfig, TrialRecord
from kneetune.task.success import criteria_cycles


def trial_summary(
    index: int, seed: int, rec: TrialRecord, initial_attempts: int, protocol: ProtocolConfig
) -> dict[str, Any]:
    """Per-trial summary (an entry of ``per_trial`` of the run summary, plus extras)."""
    p0, d0 = rec.rms_errors("initial")
    p1, d1 = rec.rms_errors("final")
    return {
        "trial": index,
        "seed": seed,
        "success": rec.success,
        "tuning_cycles": rec.tuning_cycles,
        "resets": rec.resets,
        "rms_peak_error_deg_initial": p0,
        "rms_peak_error_deg_final": p1,
        "rms_duration_error_pct_initial": d0,
        "rms_duration_error_pct_final": d1,
        "phase_converged_cycle": dict(zip(PHASE_NAMES, rec.phase_converged_cycle, strict=True)),
        **end_state(rec.phase_inside, protocol),
        "criteria_cycles": criteria_cycles(
            rec.phase_inside, rec.cycle, protocol.success_window, protocol.success_required
        ),
        "phase_resets": dict(zip(PHASE_NAMES, (int(v) for v in rec.phase_resets), strict=True)),
        "falls": rec.falls,
        "tuner_failures": rec.tuner_failures,
        "cycles_run": rec.cycles_run,
        "initial_attempts": initial_attempts,
        "initial_impedance": rec.initial_impedance.to_dict() if rec.initial_impedance else None,
        "final_impedance": rec.final_impedance.to_dict() if rec.final_impedance else None,
        "tuner_stats": rec.tuner_stats,
    }


PER_TRIAL_KEYS = (
    "seed",
    "success",
    "tuning_cycles",
    "resets",
    "rms_peak_error_deg_initial",
    "rms_peak_error_deg_final",
    "rms_duration_error_pct_initial",
    "rms_duration_error_pct_final",
    "phase_converged_cycle",
    "tuner_failures",
)
"""The per-trial entries of the run summary; ``tuner_failures`` counts the updates whose action
had a non-finite component (the environment held those phases' impedance instead)."""

END_KEYS = ("final_inside", "held_at_end")
"""Per-trial entries of the run summary that trial summaries of older runs may lack."""


def record_table(index: int, seed: int, rec: TrialRecord) -> pa.Table:
    n = len(rec.event)
    cols: dict[str, Any] = {
        "trial": np.full(n, index, dtype=np.int32),
        "seed": np.full(n, seed, dtype=np.int64),
        "success": np.full(n, rec.success),
        "tuning_cycles": pa.array([rec.tuning_cycles] * n, type=pa.int32()),
        "resets": np.full(n, rec.resets, dtype=np.int32),
        "update": np.arange(n, dtype=np.int32),
        "cycle": np.asarray(rec.cycle, dtype=np.int32),
        "event": pa.array(rec.event, type=pa.string()),
        "inside": np.asarray(rec.inside, dtype=bool),
    }
    pe = np.array(rec.peak_error_rad).reshape(n, 4)
    de = np.array(rec.duration_error_frac).reshape(n, 4)
    st = np.array(rec.state).reshape(n, *STATE_SHAPE)
    ac = np.array(rec.action).reshape(n, 4, 3)
    co = np.array(rec.cost).reshape(n, 4)
    im = np.array(rec.impedance).reshape(n, 4, 3)
    pi = np.array(rec.phase_inside, dtype=bool).reshape(n, 4)
    rs = np.array(rec.reset_phases, dtype=bool).reshape(n, 4)
    for m, name in enumerate(PHASE_NAMES):
        cols[f"peak_error_rad_{name}"] = pe[:, m]
        cols[f"duration_error_frac_{name}"] = de[:, m]
        cols[f"x_peak_{name}"] = st[:, m, 0]
        cols[f"x_duration_{name}"] = st[:, m, 1]
        cols[f"inside_{name}"] = pi[:, m]
        cols[f"reset_{name}"] = rs[:, m]
        cols[f"u_K_{name}"] = ac[:, m, 0]
        cols[f"u_B_{name}"] = ac[:, m, 1]
        cols[f"u_theta_e_{name}"] = ac[:, m, 2]
        cols[f"cost_{name}"] = co[:, m]
        cols[f"K_{name}"] = im[:, m, 0]
        cols[f"B_{name}"] = im[:, m, 1]
        cols[f"theta_e_rad_{name}"] = im[:, m, 2]
    if rec.rendered_impedance:  # a leg: what the device rendered (absent on the simulators)
        ri = np.array(rec.rendered_impedance).reshape(n, 4, 3)
        for m, name in enumerate(PHASE_NAMES):
            cols[f"K_rendered_{name}"] = ri[:, m, 0]
            cols[f"B_rendered_{name}"] = ri[:, m, 1]
            cols[f"theta_e_rad_rendered_{name}"] = ri[:, m, 2]
    if rec.target_peak_rad:  # a per-cycle target (tracking): the target of each update
        tp = np.array(rec.target_peak_rad).reshape(n, 4)
        td = np.array(rec.target_duration_s).reshape(n, 4)
        for m, name in enumerate(PHASE_NAMES):
            cols[f"target_peak_rad_{name}"] = tp[:, m]
            cols[f"target_duration_s_{name}"] = td[:, m]
    return pa.table(cols)


def write_trial(
    out_dir: str | Path,
    index: int,
    seed: int,
    rec: TrialRecord,
    summary: dict[str, Any],
    artefacts: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Write the trial's Parquet record, its artefacts, then its JSON summary (last:
    its presence marks the trial finished) with the manifest of the others
    (:mod:`kneetune.experiment.manifest`: size, SHA-256, rows)."""
    tdir = Path(out_dir) / "trials"
    stem = trial_stem(index)
    table = record_table(index, seed, rec)
    write_atomic(tdir / f"{stem}.parquet", lambda p: pq.write_table(table, p))
    for name, value in (artefacts or {}).items():
        write_text_atomic(tdir / f"{stem}_{name}.json", json.dumps(json_safe(value), indent=1, allow_nan=False))
    doc = {**summary, "manifest": trial_manifest(out_dir, index)}
    write_text_atomic(tdir / f"{stem}.json", json.dumps(json_safe(doc), indent=1, allow_nan=False))
    return doc


def trial_finished(out_dir: str | Path, index: int) -> bool:
    """Whether trial ``index`` is finished in ``out_dir``: its record and, written last, its summary exist."""
    return Run(Path(out_dir)).trial(index).finished


def read_trial_summary(out_dir: str | Path, index: int, seed: int | None = None) -> dict[str, Any] | None:
    """The finished trial's summary, or None if it has not finished.

    ValueError naming the file if it is not the summary of trial ``index`` (of
    seed ``seed``, when given): not JSON, not an object, a key missing, another
    trial's number or seed.  Deleting the file makes the trial run again.
    """
    trial = Run(Path(out_dir)).trial(index)
    if not trial.finished:
        return None
    p = trial.summary_path
    data = trial.summary()
    hint = "delete it to run the trial again"
    if not isinstance(data, dict):
        raise ValueError(f"trial summary {str(p)!r} is not a JSON object; {hint}")
    missing = [k for k in ("trial", *PER_TRIAL_KEYS) if k not in data]
    if missing:
        raise ValueError(f"trial summary {str(p)!r} lacks {', '.join(missing)}; {hint}")
    if data["trial"] != index or (seed is not None and data["seed"] != seed):
        raise ValueError(
            f"trial summary {str(p)!r} is trial {data['trial']!r} with seed {data['seed']!r}, not trial {index}"
            + (f" with seed {seed}" if seed is not None else "") + f"; {hint}"
        )
    if not isinstance(data["success"], bool) or not isinstance(data["resets"], int):
        raise ValueError(f"trial summary {str(p)!r} has a malformed success or resets entry; {hint}")
    return data


def run_summary(
    tuner: str,
    subject: str,
    backend: str,
    noise: str,
    trials: list[dict[str, Any]],
    protocol: ProtocolConfig | None = None,
) -> dict[str, Any]:
    """The run summary; tuning statistics over the successful trials (sample sd)."""
    ok = [t["tuning_cycles"] for t in trials if t["success"]]
    n = len(trials)
    ends = [t.get("final_inside") for t in trials]
    mean = float(np.mean(ok)) if ok else None
    std = float(np.std(ok, ddof=1)) if len(ok) >= 2 else (0.0 if ok else None)
    return {
        "tuner": tuner,
        "subject": subject,
        "backend": backend,
        "noise": noise,
        "trials": n,
        "criterion": (protocol or ProtocolConfig()).success_criterion,
        "success_rate": (len(ok) / n) if n else 0.0,
        "tuning_cycles_mean": mean,
        "tuning_cycles_std": std,
        "tuner_failures": sum(int(t["tuner_failures"]) for t in trials),
        # success that holds: the successes that end with a phase outside, and the `held` test at the end
        "successes_ending_outside": sum(1 for t, e in zip(trials, ends, strict=True)
                                        if t["success"] and e is not None and not all(e.values())),
        "held_rate": (sum(1 for t in trials if t["success"] and t.get("held_at_end")) / n) if n else 0.0,
        "per_trial": [{**{k: t[k] for k in PER_TRIAL_KEYS},
                       **{k: t[k] for k in END_KEYS if k in t}} for t in trials],
    }


def write_summary(out_dir: str | Path, summary: dict[str, Any]) -> Path:
    return write_text_atomic(Path(out_dir) / "summary.json", json.dumps(json_safe(summary), indent=1, allow_nan=False))

