"""CMA-ES on the tuning protocol (``--tuner cmaes``): the human-in-the-loop optimisation standard.

Hansen's covariance matrix adaptation evolution strategy, from the ``cma``
package (pycma), over the 12 impedance parameters as offsets from the trial's
initial impedance in maximum steps (:mod:`kneetune.tuners.blackbox`: the
search box, the one-step trust box, the objective, the hold rule).  Zhang et
al. (Science 2017) tuned 4 exoskeleton parameters this way in about an hour
of walking.

The mean starts at the initial impedance with step size ``sigma0`` (1 maximum
step: the initial impedance is within 10 % = 2 steps of the reference), the
default population ``4 + 3 ln 12 = 11``.  pycma's own boundary handling is
not used (with it, pycma disregards the walked points that differ from the
asked ones); the box and the trust box clip the proposals instead and pycma
is told the walked points (``tell`` re-checks such points' step lengths).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from kneetune.tuners.blackbox import N_U, BlackBoxTuner, search_box
from kneetune.tuners.registry import BuildContext, TunerSpec

Array = NDArray[np.float64]


@dataclass(frozen=True)
class CMAESConfig:
    """Settings of the CMA-ES baseline (the TOML table ``[cmaes]``)."""

    sigma0: float = 1.0
    """Initial step size [maximum steps]."""
    popsize: int = 0
    """Population per generation (0: pycma's default, 4 + 3 ln 12 = 11)."""
    box_steps: float = 4.0
    """Half-width of the search box around the initial impedance [maximum steps]."""
    hold: bool = True
    """Hold the impedance while every phase is inside its tolerance."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.sigma0) and 0 < self.sigma0 <= 10):
            raise ValueError(f"cmaes sigma0 = {self.sigma0} must be in (0, 10]")
        if isinstance(self.popsize, bool) or not isinstance(self.popsize, int) or not 0 <= self.popsize <= 1000:
            raise ValueError(f"cmaes popsize = {self.popsize!r} must be an integer in [0, 1000] (0: default)")
        if not (math.isfinite(self.box_steps) and 0.5 <= self.box_steps <= 100):
            raise ValueError(f"cmaes box_steps = {self.box_steps} must be in [0.5, 100]")


class CMAOptimiser:
    """pycma's ask/tell, one candidate at a time (an :class:`~kneetune.tuners.blackbox.AskTell`)."""

    def __init__(self, config: CMAESConfig, lo: Array, hi: Array, seed: int) -> None:
        from kneetune.extras import import_optional

        cma = import_optional("cma", extra="baselines", needed_for="--tuner cmaes")
        opts: dict[str, Any] = {"seed": seed, "verbose": -9, "verb_log": 0, "verb_disp": 0,
                                "tolx": 1e-9, "tolfun": 0, "tolflatfitness": 10**9, "maxiter": 10**9}
        if config.popsize:
            opts["popsize"] = config.popsize
        self.es = cma.CMAEvolutionStrategy(np.zeros(N_U), config.sigma0, opts)
        self.lo, self.hi = lo, hi
        self.queue: list[Array] = []
        self.walked: list[Array] = []
        self.values: list[float] = []
        self.best_y = np.zeros(N_U)
        self.best_f = math.inf
        self.generations = 0

    def start(self, value: float) -> None:
        self._best(np.zeros(N_U), value)

    def ask(self, near: Array) -> Array:
        if not self.queue:
            self.queue = [np.asarray(x, dtype=float) for x in self.es.ask()]
        i = int(np.argmin([np.max(np.abs(np.clip(x, self.lo, self.hi) - near)) for x in self.queue]))
        return self.queue.pop(i)

    def tell(self, y: Array, value: float) -> None:
        self._best(y, value)
        self.walked.append(y)
        self.values.append(value)
        if len(self.walked) == self.es.popsize:
            self.es.tell(self.walked, self.values)
            self.walked, self.values, self.queue = [], [], []
            self.generations += 1

    def best(self) -> tuple[Array, float]:
        return self.best_y, self.best_f

    def _best(self, y: Array, value: float) -> None:
        if value < self.best_f:
            self.best_y, self.best_f = y.copy(), value


def build(config: CMAESConfig, ctx: BuildContext) -> BlackBoxTuner:
    lo, hi = search_box(ctx.problem, ctx.initial, config.box_steps)
    seed = int(ctx.rng.integers(1, 2**31 - 1))
    return BlackBoxTuner("cmaes", CMAOptimiser(config, lo, hi, seed), ctx.problem.tolerance(), lo, hi,
                         hold=config.hold)


SPEC = TunerSpec(
    name="cmaes",
    summary="baseline: CMA-ES (pycma) over the 12 parameters, one walked impedance per update",
    config_type=CMAESConfig,
    build=build,
    tables=("fpi-table3",),
)
