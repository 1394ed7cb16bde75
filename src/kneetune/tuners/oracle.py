"""Oracle reference: per-phase LQR gains from measured own-phase Jacobians.

``B_m`` (2 x 3) = d x_m / d u_m, the change of phase m's scaled state per
unit scaled action of its own three parameters, by central differences of
``+- 2`` maximum steps around the subject's nominal impedance (12 x 2 walks).
Cross-phase Jacobians are measured too and reported (they are what four
independent learners must live with).  The oracle knows the nominal impedance
and the local dynamics: it is a reference, not a tuner.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from kneetune.impedance import Impedance
from kneetune.sim.simulator import Simulator
from kneetune.task.problem import TuningProblem
from kneetune.tuners.base import PerPhaseTuner
from kneetune.tuners.linear import LinearFeedback, lqr_gain
from kneetune.tuners.registry import BuildContext, TunerSpec
from kneetune.validate import check_number

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Jacobians:
    full: Array  #: (4, 2, 4, 3): d x[m, i] / d u[n, j]

    def own(self, m: int) -> Array:
        return np.asarray(self.full[m, :, m, :], dtype=float)

    def own_to_cross(self) -> tuple[float, float]:
        """Mean sum |entries| of an own-phase block and of a cross-phase block."""
        own = np.mean([np.abs(self.own(m)).sum() for m in range(4)])
        cross = np.mean([np.abs(self.full[m, :, n, :]).sum() for m in range(4) for n in range(4) if n != m])
        return float(own), float(cross)


def measure_jacobians(sim: Simulator, problem: TuningProblem, steps: float = 2.0) -> Jacobians:
    """Central differences of the scaled state w.r.t. the scaled actions at the nominal."""
    nom = sim.subject.nominal_impedance.to_array()
    ms = problem.max_step()
    lo, hi = problem.impedance_range.low(), problem.impedance_range.high()

    def state(a: Array) -> Array:
        res = sim.walk(Impedance.from_array(np.clip(a, lo, hi)))
        if res.fell or not res.cycles:
            raise ValueError("the subject falls within 2 steps of its nominal impedance")
        return problem.scale_state(*problem.errors_of(res.cycles[0].prosthetic))

    full = np.zeros((4, 2, 4, 3))
    for n in range(4):
        for j in range(3):
            plus, minus = nom.copy(), nom.copy()
            plus[n, j] += steps * ms[n, j]
            minus[n, j] -= steps * ms[n, j]
            full[:, :, n, j] = (state(plus) - state(minus)) / (2 * steps)
    return Jacobians(full)


def oracle_tuner(jac: Jacobians, problem: TuningProblem) -> PerPhaseTuner:
    rx = np.diag(problem.stage_cost.r_x)
    ru = np.diag(problem.stage_cost.r_u)
    return PerPhaseTuner("oracle", [LinearFeedback(lqr_gain(jac.own(m), rx, ru)) for m in range(4)])


@dataclass(frozen=True)
class OracleConfig:
    """Settings of the oracle reference."""

    difference_steps: float = 2.0
    """Central differences at +- this many maximum steps around the nominal impedance."""

    def __post_init__(self) -> None:
        check_number("oracle difference_steps", self.difference_steps, 0.0, 10.0, low_open=True)


def build(config: OracleConfig, ctx: BuildContext) -> PerPhaseTuner:
    """Measure (once per process and problem) the Jacobians, then the per-phase LQR gains."""
    if ctx.simulator is None:
        raise ValueError("the oracle reference needs the simulator to measure its Jacobians")
    key = f"oracle-jacobians:{id(ctx.problem)}:{config.difference_steps}"
    if key not in ctx.cache:
        ctx.cache[key] = measure_jacobians(ctx.simulator, ctx.problem, config.difference_steps)
    jac: Jacobians = ctx.cache[key]
    return oracle_tuner(jac, ctx.problem)


SPEC = TunerSpec(
    name="oracle",
    summary="reference, not a tuner: per-phase LQR on Jacobians measured at the nominal impedance",
    config_type=OracleConfig,
    build=build,
    reference=True,
)
