"""The human's gait-to-gait variability, applied to one simulation; the nominal gait is its identity."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class GaitVariation:
    """Gait-to-gait variability of the human, applied to one simulation.

    The prescribed hip trajectory becomes
    ``off + offset + amp * amplitude_scale * f(t / (Tc * period_scale) + phi0 + phase_shift)``
    and the initial forward speed is multiplied by ``speed_scale``.  The
    identity (all defaults) is the nominal subject.
    """

    amplitude_scale: float = 1.0
    period_scale: float = 1.0
    phase_shift: float = 0.0  #: fraction of a cycle
    offset_rad: float = 0.0
    speed_scale: float = 1.0

    def __post_init__(self) -> None:
        for name in ("amplitude_scale", "period_scale", "phase_shift", "offset_rad", "speed_scale"):
            v = getattr(self, name)
            if not math.isfinite(v):
                raise ValueError(f"gait variation {name} = {v} is not finite")
        for name in ("amplitude_scale", "period_scale", "speed_scale"):
            v = getattr(self, name)
            if not 0.5 <= v <= 1.5:
                raise ValueError(f"gait variation {name} = {v} is outside [0.5, 1.5]")


NOMINAL_GAIT = GaitVariation()
