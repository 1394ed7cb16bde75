"""Bayesian optimisation on the tuning protocol (``--tuner bo``): optuna's TPE sampler.

Ding et al. (Science Robotics 2018) tuned 2 hip-exoskeleton parameters by
Bayesian optimisation (Gaussian process, seeded with 6 points) in about 21
minutes of walking.  Here, over the 12 impedance parameters as offsets from
the trial's initial impedance in maximum steps (:mod:`kneetune.tuners.blackbox`:
the search box, the one-step trust box, the objective, the hold rule).

**Why TPE, not optuna's Gaussian-process sampler.**  optuna's ``GPSampler``
needs PyTorch (kneetune keeps torch in the ``rl`` extra, out of the core) and
refits its GP and optimises its acquisition at every proposal, a cost that
grows with the cube of the evaluations: a failing 500-cycle trial would take
minutes of compute for each of a table's 30 trials x 6 conditions x 2
subjects.  The tree-structured Parzen estimator (multivariate, so the 12
parameters are modelled jointly) proposes in milliseconds and is optuna's
default.  Its first ``startup_trials`` (6, Ding et al.'s seeding) proposals are
uniform in the box.  Every walked point is added to the study with its value
(``create_trial``), and the proposal that led to it is marked failed (TPE
ignores failed trials), so the sampler learns from what was walked.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from kneetune.tuners.blackbox import N_U, BlackBoxTuner, search_box
from kneetune.tuners.registry import BuildContext, TunerSpec

Array = NDArray[np.float64]


@dataclass(frozen=True)
class BOConfig:
    """Settings of the Bayesian-optimisation baseline (the TOML table ``[bo]``)."""

    startup_trials: int = 6
    """Uniform proposals before the TPE model is used (Ding et al. seeded their BO with 6)."""
    box_steps: float = 4.0
    """Half-width of the search box around the initial impedance [maximum steps]."""
    hold: bool = True
    """Hold the impedance while every phase is inside its tolerance."""

    def __post_init__(self) -> None:
        if isinstance(self.startup_trials, bool) or not isinstance(self.startup_trials, int) \
                or not 1 <= self.startup_trials <= 1000:
            raise ValueError(f"bo startup_trials = {self.startup_trials!r} must be an integer in [1, 1000]")
        if not (math.isfinite(self.box_steps) and 0.5 <= self.box_steps <= 100):
            raise ValueError(f"bo box_steps = {self.box_steps} must be in [0.5, 100]")


class TPEOptimiser:
    """optuna's TPE through ask / add_trial (an :class:`~kneetune.tuners.blackbox.AskTell`)."""

    def __init__(self, config: BOConfig, lo: Array, hi: Array, seed: int) -> None:
        from kneetune.extras import import_optional

        optuna = import_optional("optuna", extra="baselines", needed_for="--tuner bo")
        self.optuna: Any = optuna
        optuna.logging.set_verbosity(optuna.logging.WARNING)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # multivariate TPE is flagged experimental
            sampler = optuna.samplers.TPESampler(seed=seed, multivariate=True,
                                                 n_startup_trials=config.startup_trials)
        self.study: Any = optuna.create_study(sampler=sampler, direction="minimize")
        self.dists = {f"y{j:02d}": optuna.distributions.FloatDistribution(float(lo[j]), float(hi[j]))
                      for j in range(N_U)}
        self.asked: Any = None
        self.best_y = np.zeros(N_U)
        self.best_f = math.inf

    def start(self, value: float) -> None:
        self._add(np.zeros(N_U), value)

    def ask(self, near: Array) -> Array:
        del near
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            self.asked = self.study.ask(self.dists)
        return np.array([self.asked.params[k] for k in self.dists], dtype=float)

    def tell(self, y: Array, value: float) -> None:
        if self.asked is not None:
            self.study.tell(self.asked, state=self.optuna.trial.TrialState.FAIL)
            self.asked = None
        self._add(y, value)

    def best(self) -> tuple[Array, float]:
        return self.best_y, self.best_f

    def _add(self, y: Array, value: float) -> None:
        params = {k: float(np.clip(v, d.low, d.high)) for (k, d), v in zip(self.dists.items(), y, strict=True)}
        self.study.add_trial(self.optuna.trial.create_trial(params=params, distributions=self.dists, value=value))
        if value < self.best_f:
            self.best_y, self.best_f = y.copy(), value


def build(config: BOConfig, ctx: BuildContext) -> BlackBoxTuner:
    lo, hi = search_box(ctx.problem, ctx.initial, config.box_steps)
    seed = int(ctx.rng.integers(1, 2**31 - 1))
    return BlackBoxTuner("bo", TPEOptimiser(config, lo, hi, seed), ctx.problem.tolerance(), lo, hi,
                         hold=config.hold)


SPEC = TunerSpec(
    name="bo",
    summary="baseline: Bayesian optimisation (optuna TPE) over the 12 parameters, one walked impedance per update",
    config_type=BOConfig,
    build=build,
    tables=("fpi-table3",),
)
