"""One tuning trial: build its tuner and environment (:func:`build_trial`), then run it (:func:`run_trial`).

Every path that runs a trial builds it here: ``kneetune tune`` and the
paper tables, the tracking runs, data collection, the leg, deep RL's policy
and the prior's population trials.  The tuner's spec is resolved once by the
caller and passed in; the tuner gets the trial's initial impedance (Newton's
offset bounds and the black-box search box depend on it).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from kneetune.experiment.config import ExperimentConfig
from kneetune.impedance import Impedance
from kneetune.sim.simulator import Simulator
from kneetune.task.env import TargetTask, TuningEnv
from kneetune.task.noise import noise_preset
from kneetune.task.problem import TuningProblem
from kneetune.task.protocol import ProgressCallback, TrialRecord
from kneetune.tuners.base import Tuner
from kneetune.tuners.registry import BuildContext, TunerSpec


@dataclass(frozen=True)
class TrialContext:
    """What one trial is built from."""

    cfg: ExperimentConfig
    spec: TunerSpec[Any] | None
    """The tuner's spec, resolved once per run (None: :attr:`tuner` is given)."""
    simulator: Simulator
    """What the environment walks: a simulator, a continuous walker or a leg."""
    problem: TuningProblem
    initial: Impedance
    """The trial's initial impedance (the tuner knows it, as a leg does)."""
    tuner_seed: np.random.SeedSequence | int | None = None
    """The tuner-initialisation stream."""
    settings: Any = None
    """The tuner's config (default: the experiment config's)."""
    reference: Callable[[], Simulator | None] | None = None
    """How to make what a reference (the oracle) may measure (None: :attr:`simulator` itself)."""
    cache: dict[str, Any] | None = None
    """Per-process cache shared by the trials of one run."""
    task: TargetTask | None = None
    """A per-cycle target (tracking scenarios); None: the fixed target."""
    tuner: Tuner | None = None
    """A tuner made outside the registry (a trained deep-RL policy, a random behaviour policy)."""


def build_trial(ctx: TrialContext) -> tuple[Tuner, TuningEnv]:
    """The trial's tuner (built by its spec, from the trial's initial impedance) and environment."""
    cfg = ctx.cfg
    tuner = ctx.tuner
    if tuner is None:
        if ctx.spec is None:
            raise ValueError("a trial needs a tuner spec or a tuner")
        measured: Simulator | None = None
        if ctx.spec.reference:  # a tuner never sees the simulator; a reference measures it
            measured = ctx.simulator if ctx.reference is None else ctx.reference()
        settings = cfg.settings() if ctx.settings is None else ctx.settings
        build = BuildContext(problem=ctx.problem, rng=np.random.default_rng(ctx.tuner_seed), simulator=measured,
                             cache={} if ctx.cache is None else ctx.cache, initial=ctx.initial)
        tuner = ctx.spec.build(settings, build)
    env = TuningEnv(ctx.simulator, ctx.problem, cfg.protocol, noise_preset(cfg.noise, cfg.human), task=ctx.task)
    return tuner, env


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
