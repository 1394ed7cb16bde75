"""Winter's segment fractions, the adult presets' ranges and their scaling (point-footed and footed adults).

Segment masses as fractions of body mass and lengths as fractions of height,
from Winter, *Biomechanics and Motor Control of Human Movement* (Table 4.1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from kneetune.subjects.model import HipServo, HipTrajectory, InitialState

WINTER_THIGH = (0.100, 0.245)
WINTER_SHANK = (0.0465, 0.246)
WINTER_HAT = 0.678  #: head-arms-trunk, carried by the pelvis

ADULT_MASS_RANGE_KG = (50.0, 110.0)
ADULT_HEIGHT_RANGE_M = (1.55, 1.95)


@dataclass(frozen=True)
class AdultScale:
    """An adult against the 70 kg, 1.75 m reference: ``r_m`` and ``r_l`` the mass and height ratios;
    times scale with ``r_l^0.5``, stiffness (knee, ankle, hip servo) with ``r_m r_l`` and damping
    with ``r_m r_l^1.5``."""

    mass: float
    """``r_m``."""
    stiffness: float
    damping: float
    time: float


def adult_scale(mass_kg: float, height_m: float) -> AdultScale:
    """The scale of an adult of ``mass_kg`` and ``height_m``; ValueError naming a value outside the
    supported range."""
    lo, hi = ADULT_MASS_RANGE_KG
    if not (math.isfinite(mass_kg) and lo <= mass_kg <= hi):
        raise ValueError(f"--mass-kg {mass_kg:g} is outside the supported range [{lo:g}, {hi:g}] kg")
    lo, hi = ADULT_HEIGHT_RANGE_M
    if not (math.isfinite(height_m) and lo <= height_m <= hi):
        raise ValueError(f"--height-m {height_m:g} is outside the supported range [{lo:g}, {hi:g}] m")
    r_m, r_l = mass_kg / 70.0, height_m / 1.75
    return AdultScale(r_m, r_m * r_l, r_m * r_l**1.5, r_l**0.5)


def adult_drive(scale: AdultScale) -> dict[str, Any]:
    """The adult's hip clock, hip servo and initial state at ``scale`` (``Subject`` keyword arguments)."""
    t = scale.time
    return {
        "hip": HipTrajectory(amplitude=1.05232, offset_deg=0.03465, period_s=1.04507 * t, phase0=0.01918),
        "hip_servo": HipServo(kp_nm_per_rad=80000.0 * scale.stiffness, kv_nms_per_rad=2000.0 * scale.damping),
        "initial": InitialState(
            forward_speed_m_per_s=1.4658 * t,
            vertical_speed_m_per_s=-0.5 * t,
            knee_rate_rad_per_s=(3.58 / t, 3.32 / t),
        ),
    }
