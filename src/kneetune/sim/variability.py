"""Human gait-to-gait variability: one model, used by ``kneetune walk`` and the tuning protocol.

Every measured gait cycle may walk with its own
:class:`~kneetune.subjects.variation.GaitVariation`, drawn from independent normals
clipped at 3 standard deviations, around the identity: hip amplitude scale
sd 0.5 %, hip period scale sd 0.125 %, hip phase shift sd 0.00125 cycle,
hip offset sd 0.125 deg, initial forward speed scale sd 0.5 %.

Measured at the nominal impedance (MuJoCo, 30 draws): peak sd 0.06-0.66 deg
(tutorial) and 0.03-0.33 deg (adult), duration sd 1.5-3.8 ms (about one
control tick), no falls.  Human stride-to-stride variability is larger
(stride time CV 1-3 %), but these walkers are far more sensitive: at twice
these magnitudes the adult fell in 1 of 30 nominal walks, at four times in 6
of 30 and the tutorial's stance peak jumped by up to 17 deg.  The papers
replayed recorded deviations of two amputees (TF1, TF2), which we do not have.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from kneetune.subjects.variation import GaitVariation


@dataclass(frozen=True)
class HumanVariability:
    """Standard deviations of the per-cycle gait variation (clipped at 3 sd)."""

    amplitude_sd: float = 0.005
    """Hip amplitude scale sd (fraction)."""
    period_sd: float = 0.00125
    """Hip period scale sd (fraction)."""
    phase_sd: float = 0.00125
    """Hip phase shift sd [cycles]."""
    offset_sd_rad: float = math.radians(0.125)
    """Hip offset sd [rad]."""
    speed_sd: float = 0.005
    """Initial forward speed scale sd (fraction)."""

    def __post_init__(self) -> None:
        for name in ("amplitude_sd", "period_sd", "phase_sd", "offset_sd_rad", "speed_sd"):
            v = getattr(self, name)
            if not (math.isfinite(v) and 0 <= v <= 0.1):
                raise ValueError(f"human variability {name} = {v} must be in [0, 0.1]")

    def scaled(self, factor: float) -> HumanVariability:
        """Every standard deviation times ``factor`` (0 to 10)."""
        if not (math.isfinite(factor) and 0.0 <= factor <= 10.0):
            raise ValueError(f"gait variability factor {factor} is outside [0, 10]")
        return HumanVariability(
            self.amplitude_sd * factor, self.period_sd * factor, self.phase_sd * factor,
            self.offset_sd_rad * factor, self.speed_sd * factor,
        )


def _clipped_normal(rng: np.random.Generator, sd: float) -> float:
    return float(sd * np.clip(rng.standard_normal(), -3.0, 3.0))


def draw_variation(rng: np.random.Generator, spec: HumanVariability) -> GaitVariation:
    """One gait cycle's variation (five draws from ``rng``, in a fixed order)."""
    return GaitVariation(
        amplitude_scale=1.0 + _clipped_normal(rng, spec.amplitude_sd),
        period_scale=1.0 + _clipped_normal(rng, spec.period_sd),
        phase_shift=_clipped_normal(rng, spec.phase_sd),
        offset_rad=_clipped_normal(rng, spec.offset_sd_rad),
        speed_scale=1.0 + _clipped_normal(rng, spec.speed_sd),
    )
