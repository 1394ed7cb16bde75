"""One tuning trial: the tuner acts on each observed state of the task's environment and learns from each transition."""

from __future__ import annotations

import numpy as np

from kneetune.impedance import Impedance
from kneetune.task.env import TuningEnv
from kneetune.task.protocol import ProgressCallback, TrialRecord
from kneetune.tuners.base import Tuner


def run_trial(
    env: TuningEnv,
    tuner: Tuner,
    initial: Impedance,
    rng: np.random.Generator,
    *,
    noise_seed: int | np.random.SeedSequence | None = None,
    progress: ProgressCallback | None = None,
) -> TrialRecord:
    """One tuning trial from ``initial``: the tuner acts on each observed state and
    learns from each measured transition until the environment ends the trial.

    ``rng`` drives the tuner's exploration; the environment's noise has its own
    generator (``noise_seed``).  Every impedance walked is inside the subject's range.
    """
    obs, info = env.reset(initial=initial, seed=noise_seed)
    if progress is not None:
        progress(env.record.cycles_run, env.record)
    done = info["done"]
    while not done:
        action = tuner.act(obs, rng)
        nxt, cost, terminated, truncated, info = env.step(action)
        if info["learn"]:
            tuner.observe(obs, info["action"], cost, info["next_state"])
        if info["reset_phases"].any():
            tuner.notify_reset(info["reset_phases"])
        obs, done = nxt, terminated or truncated
        if progress is not None:
            progress(env.record.cycles_run, env.record)
    env.record.tuner_stats = tuner.stats()
    return env.record
