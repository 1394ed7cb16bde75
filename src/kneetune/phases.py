"""The four phases of the finite-state impedance controller, in gait order, and the FSM's transition thresholds."""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum


class Phase(IntEnum):
    """Gait phases in the order they occur within one gait cycle.

    A gait cycle of the prosthetic (right) knee starts at its heel strike, i.e.
    at the entry of STF, and ends at the next entry of STF.
    """

    STF = 0  #: stance flexion
    STE = 1  #: stance extension
    SWF = 2  #: swing flexion
    SWE = 3  #: swing extension

    @property
    def next(self) -> Phase:
        return Phase((self.value + 1) % 4)

    @property
    def peak_is_max(self) -> bool:
        """True where the phase's peak is the maximum flexion (STF, SWF).

        In STE and SWE the knee extends and the peak is the minimum flexion.
        """
        return self in (Phase.STF, Phase.SWF)


PHASES: tuple[Phase, ...] = (Phase.STF, Phase.STE, Phase.SWF, Phase.SWE)
PHASE_NAMES: tuple[str, ...] = tuple(p.name for p in PHASES)


def parse_phase(name: str) -> Phase:
    """Phase from its name (case-insensitive); ValueError names the allowed ones."""
    try:
        return Phase[name.strip().upper()]
    except KeyError:
        raise ValueError(f"unknown phase {name!r}; expected one of {', '.join(PHASE_NAMES)}") from None


@dataclass(frozen=True)
class FsmThresholds:
    """Transition thresholds of the FSM (the papers' values as defaults).

    With flexion-positive angles the papers' rules read:

    * STF -> STE: knee > ``stance_flexion_min_rad``, knee rate and its smoothed
      value <= ``rate_threshold_rad_per_s``, other foot force <= ``force_off_n``;
    * STE -> SWF: other foot force > ``force_on_n``;
    * SWF -> SWE: knee > ``swing_flexion_min_rad``, knee rate and its smoothed
      value <= ``rate_threshold_rad_per_s``;
    * SWE -> STF: own foot force > ``force_on_n`` (heel strike).
    """

    stance_flexion_min_rad: float = math.radians(5.0)
    swing_flexion_min_rad: float = math.radians(10.0)
    rate_threshold_rad_per_s: float = 0.08
    force_on_n: float = 0.5
    force_off_n: float = 0.5
