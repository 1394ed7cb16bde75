"""``kneetune data collect``: walk a behaviour policy on the task and keep its transitions as a dataset table.

The format (columns, units, metadata, reading and validation) is :mod:`kneetune.task.dataset`.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import pyarrow as pa
from numpy.typing import NDArray

from kneetune.phases import PHASE_NAMES
from kneetune.report.provenance import provenance_record
from kneetune.task.dataset import COLUMNS, DATASET_FORMAT, UNITS, Array


# -- collection ------------------------------------------------------------------------------
class RandomBehavior:
    """The ``random`` behaviour policy: ``u ~ N(0, sd^2 I)`` per scaled action component,
    clipped to ``|u| <= 1``, whatever the state (a Gaussian behaviour policy)."""

    name = "random"

    def __init__(self, sd: float = 0.5) -> None:
        if not (math.isfinite(sd) and sd > 0):
            raise ValueError(f"random behaviour sd = {sd} must be > 0")
        self.sd = sd

    def act(self, states: Array, rng: np.random.Generator) -> Array:
        return np.asarray(np.clip(self.sd * rng.standard_normal((4, 3)), -1.0, 1.0), dtype=float)

    def observe(self, states: Array, actions: Array, costs: Array, next_states: Array) -> None:
        """No learning."""

    def notify_reset(self, phases: NDArray[np.bool_]) -> None:
        """Nothing to do."""

    def stats(self) -> dict[str, Any]:
        return {"sd": self.sd}


@dataclass
class Collection:
    table: pa.Table
    trials: int
    resets: int
    falls: int
    wall_s: float

    @property
    def samples(self) -> int:
        return int(self.table.num_rows // 4)


def subject_document(subject: Any, mass_kg: float | None, height_m: float | None) -> dict[str, Any]:
    return {"name": subject.name, "description": subject.description, "body_mass_kg": subject.body_mass_kg,
            "mass_kg": mass_kg, "height_m": height_m, "hip_period_s": subject.hip.period_s}


def collect(
    cfg: Any,
    factory: Callable[..., Any],
    behavior: str,
    updates: int,
    *,
    random_sd: float = 0.5,
    progress: Callable[[int], None] | None = None,
) -> Collection:
    """Walk ``updates`` impedance updates of ``behavior`` (``random`` or a registered tuner) on
    ``cfg``'s subject and protocol, trial after trial (each from the run's initial table of
    ``cfg.seed``), and return the samples as a dataset table (nothing is written)."""
    from kneetune.experiment.config import to_dict
    from kneetune.experiment.trial import TrialContext, build_trial
    from kneetune.experiment.tune import (
        build_problem,
        build_simulator,
        draw_initial_table,
        protocol_dict,
        trial_streams,
    )
    from kneetune.tuners import registry

    if isinstance(updates, bool) or not isinstance(updates, int) or not 1 <= updates <= 1_000_000:
        raise ValueError(f"--updates {updates!r} must be an integer in [1, 1000000]")
    spec = None if behavior == "random" else registry.get(behavior)  # ValueError naming the registered tuners
    t0 = time.perf_counter()
    sim = build_simulator(cfg, factory)
    problem = build_problem(cfg, sim)
    scale = problem.state_scale()
    divisor = problem.duration_divisor()
    cycle = problem.target.cycle_duration_s()
    step = problem.max_step()
    rows: dict[str, list[Any]] = {name: [] for name in COLUMNS}
    trials = resets = falls = 0
    samples = 0
    behavior_doc: dict[str, Any] = {"name": behavior}
    while samples < updates:
        trial = trials
        trials += 1
        _, (_, s_tuner, s_act, s_noise) = trial_streams(cfg.seed, trial)
        initial = draw_initial_table(cfg, sim, problem, [trial])[trial].impedance
        if behavior == "random":
            tuner, env = build_trial(TrialContext(cfg, None, sim, problem, initial, tuner=RandomBehavior(random_sd)))
            behavior_doc["settings"] = {"sd": random_sd, "distribution": "normal, clipped to |u| <= 1"}
        else:
            tuner, env = build_trial(TrialContext(cfg, spec, sim, problem, initial, s_tuner,
                                                  settings=cfg.settings(behavior)))
            behavior_doc["settings"] = to_dict(cfg.settings(behavior))
        rng = np.random.default_rng(s_act)
        obs, info = env.reset(initial=initial, seed=s_noise)
        done = bool(info["done"])
        update = 0
        while not done and samples < updates:
            before = env.impedance.to_array()
            n_walked = len(env.record.impedance)
            action = tuner.act(obs, rng)
            nxt, cost, terminated, truncated, info = env.step(action)
            if info["learn"]:
                after = np.asarray(env.record.impedance[n_walked], dtype=float).reshape(4, 3)
                xn = np.asarray(info["next_state"], dtype=float)
                u = np.asarray(info["action"], dtype=float)
                for m in range(4):
                    _add_row(rows, samples, trial, update, m, obs[m], xn[m], u[m], step[m], float(cost[m]),
                             before[m], after[m], bool(info["reset_phases"][m]), scale[m], divisor[m], cycle,
                             problem.target.peaks()[m], problem.target.durations()[m])
                samples += 1
                update += 1
                if progress is not None:
                    progress(samples)
                tuner.observe(obs, info["action"], cost, info["next_state"])
            else:
                falls += 1
            if info["reset_phases"].any():
                resets += 1
                tuner.notify_reset(info["reset_phases"])
            obs, done = nxt, terminated or truncated
    table = pa.table({name: pa.array(rows[name], type=COLUMNS[name][0]) for name in COLUMNS})
    meta = {
        "format": DATASET_FORMAT,
        "units": UNITS,
        "subject": subject_document(sim.subject, cfg.mass_kg, cfg.height_m),
        "behavior": behavior_doc,
        "seed": cfg.seed,
        "source": "simulation",
        "backend": sim.backend,
        "noise": cfg.noise,
        "protocol": protocol_dict(cfg),
        "stage_cost": {"r_x": list(problem.stage_cost.r_x), "r_u": list(problem.stage_cost.r_u)},
        "created": provenance_record(),
    }
    table = table.replace_schema_metadata({f"kneetune.{k}": json.dumps(v) for k, v in meta.items()})
    return Collection(table, trials, resets, falls, time.perf_counter() - t0)


def _add_row(rows: dict[str, list[Any]], sample: int, trial: int, update: int, m: int, x: Array, xn: Array,
             u: Array, step: Array, cost: float, before: Array, after: Array, reset: bool, scale: Array,
             divisor: float, cycle: float, target_peak: float, target_duration: float) -> None:
    def raw(s: Array) -> tuple[float, float]:
        return float(s[0] * scale[0]), float(s[1] * scale[1] * divisor / cycle)

    p, d = raw(x)
    pn, dn = raw(xn)
    values = {
        "sample": sample, "trial": trial, "update": update, "phase": PHASE_NAMES[m], "phase_index": m,
        "peak_error_rad": p, "duration_error_frac": d,
        "u_K": float(u[0]), "u_B": float(u[1]), "u_theta_e": float(u[2]),
        "step_K_nm_per_rad": float(step[0]), "step_B_nms_per_rad": float(step[1]),
        "step_theta_e_rad": float(step[2]),
        "delta_K_nm_per_rad": float(after[0] - before[0]), "delta_B_nms_per_rad": float(after[1] - before[1]),
        "delta_theta_e_rad": float(after[2] - before[2]),
        "cost": cost, "next_peak_error_rad": pn, "next_duration_error_frac": dn,
        "K_before_nm_per_rad": float(before[0]), "B_before_nms_per_rad": float(before[1]),
        "theta_e_before_rad": float(before[2]),
        "K_after_nm_per_rad": float(after[0]), "B_after_nms_per_rad": float(after[1]),
        "theta_e_after_rad": float(after[2]),
        "reset_after": reset, "target_peak_rad": float(target_peak), "target_duration_s": float(target_duration),
        "target_cycle_s": float(cycle),
    }
    for k, v in values.items():
        rows[k].append(v)
