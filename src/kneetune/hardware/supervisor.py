"""The supervisor: per-tick checks of the readings and the loop timing, latched trips.

Checked on every tick before the FSM runs (the FSM never sees a bad reading):

* the knee angle and velocity are finite and inside their ranges;
* the joint encoder is not frozen: its reading has stayed bit-identical
  for ``frozen_ticks`` ticks while the motor side says the joint moved more
  than ``frozen_motion_rad`` meanwhile: the motor-side angle (motor encoder
  over the gear ratio) minus what the change of torque explains through the
  transmission's series stiffness (the OSL's spring disks; infinite on a
  rigid transmission), counted from the last distinct joint reading.  A
  knee that is still (standing, or at the extension stop with the series
  spring loaded) keeps identical readings and never trips; a frozen encoder
  is harmless, and undetectable, while the joint does not move;
* no SDK exception was raised while reading (reported by the caller);
* the loop is on time: a tick whose period exceeds ``late_factor`` control
  periods is late, and ``late_ticks_to_trip`` late ticks in a row trip.

A trip latches: the caller commands the safe impedance (``safe_stiffness``,
``safe_damping``, theta_e at :attr:`Supervisor.safe_theta`) in the same tick
and never leaves the safe state until restarted.  The safe angle is the last
good joint angle, or the motor-side angle when the joint encoder itself is
the faulty sensor.  Also here: how many heel strikes the tuner may miss
before the initial impedance comes back (``tuner_max_misses``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum


class Trip(IntEnum):
    """Why the supervisor (or the watchdog) set the safe state; 0: not tripped."""

    NONE = 0
    ANGLE_NONFINITE = 1
    ANGLE_RANGE = 2
    VELOCITY_NONFINITE = 3
    VELOCITY_RANGE = 4
    ENCODER_FROZEN = 5
    SDK_ERROR = 6
    LATE_TICKS = 7
    WATCHDOG = 8

    @property
    def text(self) -> str:
        return _TEXT[self]


_TEXT = {
    Trip.NONE: "ok",
    Trip.ANGLE_NONFINITE: "knee angle not finite",
    Trip.ANGLE_RANGE: "knee angle out of range",
    Trip.VELOCITY_NONFINITE: "knee velocity not finite",
    Trip.VELOCITY_RANGE: "knee velocity out of range",
    Trip.ENCODER_FROZEN: "joint encoder frozen",
    Trip.SDK_ERROR: "SDK exception",
    Trip.LATE_TICKS: "repeated late ticks",
    Trip.WATCHDOG: "control process stopped ticking (watchdog)",
}


@dataclass(frozen=True)
class SupervisorConfig:
    """Every threshold of the supervisor and the safe impedance."""

    angle_min_rad: float = math.radians(-10.0)
    """Lowest plausible knee angle [rad] (hyperextension beyond the stop)."""
    angle_max_rad: float = math.radians(135.0)
    """Highest plausible knee angle [rad]."""
    max_speed_rad_per_s: float = 20.0
    """Largest plausible |knee velocity| [rad/s] (swing peaks at about 7 rad/s)."""
    frozen_ticks: int = 1
    """Joint readings identical to the last distinct one for this many ticks are suspect ..."""
    frozen_motion_rad: float = 0.0015
    """... and frozen when the motor side moved the joint more than this meanwhile [rad]
    (4 counts of the OSL's 14-bit AS5048B joint encoder, 0.086 deg: a real encoder repeats
    its reading only while the joint moves less than one count per tick)."""
    series_stiffness_nm_per_rad: float = math.inf
    """Series stiffness between the motor side and the joint [N m/rad] (inf: rigid); the
    spring's deflection Δtorque / stiffness is not joint motion."""
    late_factor: float = 2.0
    """A tick whose period exceeds late_factor control periods is late."""
    late_ticks_to_trip: int = 3
    """Consecutive late ticks that trip."""
    safe_stiffness_nm_per_rad: float = 99.37
    """Safe stiffness (250 device units at N = 41.5, an OSL early-stance value)."""
    safe_damping_nms_per_rad: float = 3.18
    """Safe damping (1000 device units at N = 41.5)."""
    tuner_max_misses: int = 3
    """Heel strikes without the tuner's answer after which the initial impedance returns."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.angle_min_rad) and math.isfinite(self.angle_max_rad)
                and self.angle_min_rad < self.angle_max_rad):
            raise ValueError(f"supervisor angle range [{self.angle_min_rad}, {self.angle_max_rad}] rad is invalid")
        if not self.series_stiffness_nm_per_rad > 0:
            raise ValueError(f"supervisor series_stiffness_nm_per_rad = {self.series_stiffness_nm_per_rad} "
                             "must be positive (inf: rigid)")
        for name in ("max_speed_rad_per_s", "frozen_motion_rad", "safe_stiffness_nm_per_rad",
                     "safe_damping_nms_per_rad"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"supervisor {name} = {v} must be a positive finite number")
        if not (math.isfinite(self.late_factor) and self.late_factor > 1.0):
            raise ValueError(f"supervisor late_factor = {self.late_factor} must be > 1")
        for name in ("frozen_ticks", "late_ticks_to_trip", "tuner_max_misses"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"supervisor {name} = {v!r} must be an integer >= 1")


class Supervisor:
    """Per-tick checks (see the module docstring).  :meth:`check` returns the trip (0: ok)."""

    def __init__(self, config: SupervisorConfig, period_s: float) -> None:
        self.config = config
        self._late_s = config.late_factor * period_s
        self.reset(math.nan)

    def reset(self, theta_rad: float) -> None:
        self.tripped = Trip.NONE
        self.safe_theta = theta_rad
        self.last_good = theta_rad
        self._prev = math.nan
        self._prev_motor = math.nan
        self._prev_torque = 0.0
        self._same = 0
        self._motor_at_freeze = math.nan
        self._torque_at_freeze = 0.0
        self._late = 0

    def check(self, theta: float, omega: float, motor_theta: float, period_s: float,
              torque_nm: float = 0.0) -> Trip:
        """Check one tick's readings; ``period_s``: wall time since the previous tick (0: unpaced);
        ``torque_nm``: the joint torque measured (or commanded) at this reading."""
        if self.tripped:
            return self.tripped
        c = self.config
        trip = Trip.NONE
        if period_s > self._late_s:
            self._late += 1
            if self._late >= c.late_ticks_to_trip:
                trip = Trip.LATE_TICKS
        else:
            self._late = 0
        encoder_fault = False
        if not math.isfinite(theta):
            trip, encoder_fault = Trip.ANGLE_NONFINITE, True
        elif not (c.angle_min_rad <= theta <= c.angle_max_rad):
            trip, encoder_fault = Trip.ANGLE_RANGE, True
        elif not math.isfinite(omega):
            trip, encoder_fault = Trip.VELOCITY_NONFINITE, True
        elif abs(omega) > c.max_speed_rad_per_s:
            trip, encoder_fault = Trip.VELOCITY_RANGE, True
        else:
            if not math.isfinite(torque_nm):
                torque_nm = self._prev_torque
            if theta == self._prev:
                if self._same == 0:  # from the last distinct reading on
                    self._motor_at_freeze = self._prev_motor
                    self._torque_at_freeze = self._prev_torque
                self._same += 1
                moved = (motor_theta - self._motor_at_freeze) - (torque_nm - self._torque_at_freeze) \
                    / c.series_stiffness_nm_per_rad
                if self._same >= c.frozen_ticks and abs(moved) > c.frozen_motion_rad:
                    trip, encoder_fault = Trip.ENCODER_FROZEN, True
            else:
                self._same = 0
            self._prev = theta
            self._prev_motor = motor_theta
            self._prev_torque = torque_nm
        if trip:
            self.trip(trip, motor_theta if encoder_fault else math.nan)
        elif self._same == 0:
            self.last_good = theta
        return trip

    def trip(self, reason: Trip, motor_theta: float = math.nan) -> None:
        """Latch ``reason``; the safe angle is the motor-side angle for encoder faults
        (when finite), else the last good joint angle."""
        if self.tripped:
            return
        self.tripped = reason
        if math.isfinite(motor_theta):
            self.safe_theta = motor_theta
        elif math.isfinite(self.last_good):
            self.safe_theta = self.last_good
        else:
            self.safe_theta = 0.0
