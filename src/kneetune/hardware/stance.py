"""The leg's STF -> STE at the stance flexion peak: the knee must have flexed in STF first.

The prosthesis-only rule (:class:`~kneetune.controller.prosthesis_fsm.ProsthesisOnlyRule`) leaves
STF when the knee is flexed past ``stance_flexion_min_rad``, its rate (and smoothed rate) at most
``rate_threshold_rad_per_s`` and the own foot loaded; the papers' two-foot rule also needs the other
foot off the ground, which the prosthesis-only rule cannot see.  A knee that lands flexed past the
threshold and still extending meets the angle and rate conditions in the first tick of STF: the FSM
then leaves STF at once, leaves STE on the next dip of the heel-strike load, and walks the whole
stance at SWF's impedance.  Measured on the footed adult's direct leg (Newton trial 0 of seed 0's
trial 1, its initial impedance: SWE leaves the knee at 6-9 deg): STF 0-12 ms, STE 1-52 ms, SWF
760-838 ms against the target's 160, 429, 212 ms, so every update was outside the safety box, the
protocol reset all phases to the same initial impedance on each of 200 updates and the trial never
moved (docs/hardware.md "Newton's failing trials").  "Flexion stopped" means the stance flexion
peak: :class:`FlexionFirst` lets STF end only after the knee's rate has been above the rate threshold
at some tick of that STF (the knee flexed), then stopped.
"""

from __future__ import annotations

import math

from kneetune.controller.fsm import TransitionRule


class FlexionFirst:
    """:class:`~kneetune.controller.fsm.TransitionRule`: ``rule`` whose STF -> STE needs the knee to have
    flexed (rate above ``rate_threshold_rad_per_s``) in that STF first; the other transitions are ``rule``'s.

    Stateful (it remembers whether the knee flexed in the current STF), so one instance per FSM; the
    memory is cleared in every other phase (a reset to STF after a fall starts afresh)."""

    def __init__(self, rule: TransitionRule, rate_threshold_rad_per_s: float) -> None:
        if not math.isfinite(rate_threshold_rad_per_s):
            raise ValueError(f"rate threshold = {rate_threshold_rad_per_s} rad/s must be finite")
        self.rule = rule
        self._rate = rate_threshold_rad_per_s
        self._flexed = False

    def leaves(self, phase: int, knee_rad: float, rate: float, smooth: float, own_n: float, other_n: float) -> bool:
        leave = self.rule.leaves(phase, knee_rad, rate, smooth, own_n, other_n)
        if phase != 0:
            self._flexed = False
            return leave
        self._flexed = self._flexed or rate > self._rate
        if leave and self._flexed:
            self._flexed = False
            return True
        return False
