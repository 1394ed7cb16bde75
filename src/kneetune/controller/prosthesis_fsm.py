"""Prosthesis-only transition rule: the FSM reads only the prosthesis' own sensors.

The papers' FSM (:class:`~kneetune.controller.fsm.TwoFootRule`) needs the
other foot's load for STF -> STE (other foot off) and STE -> SWF (other foot
strikes).  An Open-Source Leg has a load cell on the prosthesis only, so its
controllers switch on the prosthesis' own axial load, as a fraction of body
weight, together with the knee angle and velocity:

* STF -> STE: knee flexed past ``stance_flexion_min_rad``, flexion stopped
  (rate and its smoothed value <= ``rate_threshold_rad_per_s``) and the own
  foot carries at least ``loaded_fraction`` of body weight (single support:
  the other foot is off the ground);
* STE -> SWF: the own load fell below ``unloading_fraction`` of body weight
  (weight transfer to the other foot after its heel strike);
* SWF -> SWE: as the papers (flexed past ``swing_flexion_min_rad``, flexion
  stopped);
* SWE -> STF: own load above ``heel_strike_fraction`` of body weight.

The default fractions come from the walkers' own-foot load at the two-foot
FSM's transitions (both presets, nominal impedance, docs/hardware.md
"Prosthesis-only sensing"): in stance the prosthesis carries 0.7-1.3 body
weight with single-tick dips to 0.4 (contact chatter; the walkers have
almost no double support, the other foot is off at the heel strike); at the
other foot's heel strike its load drops within one or two ticks to 0-0.4
body weight; at its own heel strike it jumps from 0 to over 20 body weights.
So 0.3, 0.2 and 0.05 body weight put the transitions on or next to the
papers' FSM's ticks with margin for a real load cell's noise.
Flexion positive, radians, loads in N (own-foot load = -Fz of the OSL load cell).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from kneetune.controller.fsm import leaves_swing_flexion
from kneetune.phases import FsmThresholds


@dataclass(frozen=True)
class ProsthesisThresholds:
    """Thresholds of the prosthesis-only rule; loads as fractions of body weight."""

    body_weight_n: float
    """Body weight of the user [N] (mass x 9.81)."""
    stance_flexion_min_rad: float = math.radians(5.0)
    swing_flexion_min_rad: float = math.radians(10.0)
    rate_threshold_rad_per_s: float = 0.08
    loaded_fraction: float = 0.30
    """STF -> STE needs at least this fraction of body weight on the prosthesis."""
    unloading_fraction: float = 0.20
    """STE -> SWF when the prosthesis' load falls below this fraction of body weight."""
    heel_strike_fraction: float = 0.05
    """SWE -> STF when the prosthesis' load rises above this fraction of body weight."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.body_weight_n) and self.body_weight_n > 0):
            raise ValueError(f"body_weight_n = {self.body_weight_n} must be a positive number of newtons")
        for name in ("loaded_fraction", "unloading_fraction", "heel_strike_fraction"):
            v = getattr(self, name)
            if not (math.isfinite(v) and 0.0 < v < 2.0):
                raise ValueError(f"prosthesis FSM {name} = {v} must be in (0, 2) (fraction of body weight)")
        if self.heel_strike_fraction >= self.unloading_fraction:
            raise ValueError(
                f"heel_strike_fraction = {self.heel_strike_fraction} must be below "
                f"unloading_fraction = {self.unloading_fraction}"
            )

    @classmethod
    def for_body(cls, mass_kg: float, base: FsmThresholds | None = None, **fractions: float) -> ProsthesisThresholds:
        """Thresholds for a user of ``mass_kg``, angles and rate from ``base`` (the papers' defaults)."""
        b = base or FsmThresholds()
        return cls(
            body_weight_n=9.80665 * mass_kg,
            stance_flexion_min_rad=b.stance_flexion_min_rad,
            swing_flexion_min_rad=b.swing_flexion_min_rad,
            rate_threshold_rad_per_s=b.rate_threshold_rad_per_s,
            **fractions,
        )


class ProsthesisOnlyRule:
    """:class:`~kneetune.controller.fsm.TransitionRule` on the prosthesis' own sensors only.

    ``other_n`` is ignored: the rule never reads the other foot.
    """

    def __init__(self, thresholds: ProsthesisThresholds) -> None:
        t = thresholds
        self.thresholds = t
        self._loaded = t.loaded_fraction * t.body_weight_n
        self._unloaded = t.unloading_fraction * t.body_weight_n
        self._strike = t.heel_strike_fraction * t.body_weight_n
        self._swing = FsmThresholds(
            swing_flexion_min_rad=t.swing_flexion_min_rad, rate_threshold_rad_per_s=t.rate_threshold_rad_per_s
        )

    def leaves(
        self, phase: int, knee_rad: float, rate: float, smooth: float, own_n: float, other_n: float
    ) -> bool:
        del other_n
        t = self.thresholds
        if phase == 0:
            return (
                knee_rad > t.stance_flexion_min_rad
                and rate <= t.rate_threshold_rad_per_s
                and smooth <= t.rate_threshold_rad_per_s
                and own_n >= self._loaded
            )
        if phase == 1:
            return own_n < self._unloaded
        if phase == 2:
            return leaves_swing_flexion(self._swing, knee_rad, rate, smooth)
        return own_n > self._strike
