"""The one module that drives tuning trials on a leg, on the same ``TuningEnv`` and registry as in simulation.

It mirrors :func:`kneetune.experiment.tune.run_one` with the leg in place
of the episodic simulator, tuner-agnostic: any registered tuner that is not
a reference (FPI, dHDP, and whatever joins the registry):

* trial ``i`` of run seed ``s`` has the same seeds, and therefore the same
  initial impedance, as trial ``i`` of ``kneetune tune`` (the draw is made on
  the episodic simulator, against the episodic target): paired comparisons;
* the target is the reachable one **on this leg**: the features of the
  subject's nominal impedance walked continuously on a direct leg with the
  same settings (a steady cycle; the limiter's ramp and the device's
  quantisation are part of the leg), unless the config names a target file;
* the trial is :func:`kneetune.experiment.trial.run_trial` over a
  :class:`~kneetune.task.env.TuningEnv` whose simulator is the leg's
  :class:`~kneetune.hardware.walker.LegWalker`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from kneetune.experiment.config import ExperimentConfig
from kneetune.experiment.results import trial_summary
from kneetune.experiment.trial import TrialContext, build_trial, run_trial
from kneetune.experiment.tune import build_problem, build_subject, draw_initial_table, trial_streams
from kneetune.hardware.direct import LegSettings, direct_walker
from kneetune.hardware.walker import LegStopped, LegWalker
from kneetune.impedance import Impedance
from kneetune.subjects.model import Subject
from kneetune.task.cost import StageCost
from kneetune.task.problem import TuningProblem
from kneetune.task.protocol import TrialRecord
from kneetune.task.targets import Target, load_target_toml
from kneetune.tuners import registry


def leg_tuners() -> tuple[str, ...]:
    """Registered tuners that can run on a leg (not the references, which measure the subject)."""
    return tuple(n for n in registry.names() if not registry.get(n).reference)

WalkerFactory = Callable[[Subject, Impedance], LegWalker]


@dataclass(frozen=True)
class TrialSetup:
    subject: Subject
    seed: int
    initial: Impedance
    initial_attempts: int
    problem: TuningProblem
    streams: tuple[np.random.SeedSequence, ...]  #: tuner init, exploration, noise


def leg_target(subject: Subject, settings: LegSettings, cycles: int = 4, durations: str = "transition") -> Target:
    """Features of the nominal impedance's steady cycle on a direct leg with ``settings``."""
    w = direct_walker(subject, subject.nominal_impedance, settings)
    res = None
    for _ in range(cycles):
        res = w.walk(subject.nominal_impedance)
    if res is None or res.fell or not res.cycles:
        raise ValueError(f"the nominal impedance of {subject.name!r} does not walk on the leg")
    return Target.from_features(res.cycles[0].prosthetic, source=f"leg:{subject.name}:{settings.fsm}",
                                durations=durations)


def prepare_trial(cfg: ExperimentConfig, index: int, settings: LegSettings) -> TrialSetup:
    """Seeds, initial impedance (paired with ``kneetune tune``) and the leg's tuning problem."""
    if cfg.tuner not in leg_tuners():
        raise ValueError(f"tuner {cfg.tuner!r} is not available on the leg; expected one of {', '.join(leg_tuners())}")
    if cfg.noise == "human":
        raise ValueError("noise 'human' draws a gait variation per cycle, which a continuously walking leg cannot")
    from kneetune.sim.registry import make_simulator

    subject = build_subject(cfg)
    from kneetune.sim.results import EpisodeStart

    episodic = make_simulator(cfg.backend, subject, start=EpisodeStart(cfg.measurement.start), measure_intact=False)
    seed, (_, s_tuner, s_act, s_noise) = trial_streams(cfg.seed, index)
    draw = draw_initial_table(cfg, episodic, build_problem(cfg, episodic), [index])[index]
    if cfg.target_file:
        target, reference = load_target_toml(cfg.target_file), None
    else:
        target = leg_target(subject, settings, durations=cfg.measurement.durations)
        reference = subject.nominal_impedance
    r_x, r_u = cfg.stage_cost_weights()
    problem = TuningProblem(target=target, impedance_range=subject.impedance_range, bounds=cfg.bounds,
                            step=cfg.step.resolve(subject.impedance_range, reference), stage_cost=StageCost(r_x, r_u),
                            durations=cfg.measurement.durations)
    return TrialSetup(subject, seed, draw.impedance, draw.attempts, problem, (s_tuner, s_act, s_noise))


@dataclass
class LegTrialOutcome:
    summary: dict[str, Any]
    record: TrialRecord | None
    walker: LegWalker
    stopped: str | None  #: why the leg stopped before the trial ended (trip, stall, SIGINT), else None


def run_leg_trial(cfg: ExperimentConfig, setup: TrialSetup, walker: LegWalker) -> LegTrialOutcome:
    """One tuning trial of ``cfg``'s tuner on ``walker`` (see the module docstring)."""
    s_tuner, s_act, s_noise = setup.streams
    # the leg starts from the initial impedance and knows it (the black-box tuners' search box, Newton's
    # impedance offset clipped at the admissible range as the environment clips it)
    tuner, env = build_trial(TrialContext(cfg, registry.get(cfg.tuner), walker, setup.problem, setup.initial,
                                          s_tuner))
    try:
        rec = run_trial(env, tuner, setup.initial, np.random.default_rng(s_act), noise_seed=s_noise)
    except LegStopped as exc:
        summary = {"success": False, "tuning_cycles": None, "seed": setup.seed, "resets": None}
        return LegTrialOutcome(summary, None, walker, str(exc))
    return LegTrialOutcome(trial_summary(0, setup.seed, rec, setup.initial_attempts, cfg.protocol), rec, walker, None)


def run_direct_leg_trial(cfg: ExperimentConfig, index: int, settings: LegSettings) -> LegTrialOutcome:
    """Trial ``index`` on the direct leg (this process, no SDK)."""
    setup = prepare_trial(cfg, index, settings)
    return run_leg_trial(cfg, setup, direct_walker(setup.subject, setup.initial, settings))
