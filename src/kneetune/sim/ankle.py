"""The ankle's impedance FSM (phases and transitions: :mod:`kneetune.subjects.foot`).

One :class:`AnkleFsm` per ankle, updated once per control tick with the
tick's readings (ankle angle and rate, the own foot's tick-averaged vertical
force, the knee's angle and rate); the torque it returns is held over the
tick (zero-order hold), like the knees'.  At most one transition per update.
"""

from __future__ import annotations

import math

from kneetune.subjects.foot import AnkleController

EARLY_STANCE, LATE_STANCE, EARLY_SWING, LATE_SWING = 0, 1, 2, 3


class AnkleFsm:
    """A 4-phase ankle impedance controller (dorsiflexion positive)."""

    def __init__(self, controller: AnkleController, body_weight_n: float, max_torque_nm: float,
                 phase: int = EARLY_STANCE) -> None:
        self.table = controller.impedance.table
        tr = controller.transitions
        self.push_off_rad = tr.push_off_dorsiflexion_rad
        self.load_on_n = tr.load_on_fraction * body_weight_n
        self.load_off_n = tr.load_off_fraction * body_weight_n
        self.swing_knee_rad = tr.swing_knee_rad
        self.swing_rate_rad_per_s = tr.swing_knee_rate_rad_per_s
        self.force_on_n = tr.force_on_n
        self.max_torque_nm = max_torque_nm
        self.phase = phase

    def update(self, ankle_rad: float, ankle_rate: float, force_n: float, knee_rad: float, knee_rate: float) -> float:
        """The next phase from this tick's readings, and that phase's torque [N m]."""
        p = self.phase
        if p == EARLY_STANCE:
            leave = ankle_rad > self.push_off_rad and force_n > self.load_on_n
        elif p == LATE_STANCE:
            leave = force_n < self.load_off_n
        elif p == EARLY_SWING:
            leave = knee_rad > self.swing_knee_rad or knee_rate < self.swing_rate_rad_per_s
        else:
            leave = force_n > self.force_on_n
        if leave:
            p = (p + 1) % 4
            self.phase = p
        k, b, th = self.table[p]
        torque = -(k * (ankle_rad - th) + b * ankle_rate)
        if not math.isfinite(torque):
            raise ValueError(f"non-finite ankle torque {torque} (ankle {ankle_rad} rad, rate {ankle_rate} rad/s)")
        m = self.max_torque_nm
        return m if torque > m else (-m if torque < -m else torque)
