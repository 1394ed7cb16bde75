"""Ceilings of a real leg's configured limits: the knee actuator's documented maxima.

A ``leg.toml`` may lower every limit, never raise one above what the
actuator can do or what its SDK declares it accepts
(:func:`check_limits`, called when the config is loaded, before any device
is opened or process started).  The OSL knee's Dephy actpack, with its
sources:

* **stiffness and damping**: 1000 device units each, the SDK's declared
  IMPEDANCE ``max_gains`` (``opensourceleg`` 3.5.0,
  ``opensourceleg/actuators/dephy.py``, ``DEPHY_CONTROL_MODE_CONFIGS``:
  ``k=1000, b=1000``), which the SDK never enforces.  In joint units they
  scale with the gear ratio squared (:mod:`kneetune.hardware.dephy`): at
  N = 41.5, 397.49 N m/rad and 3.18 N m s/rad;
* **torque**: the peak (instantaneous) current of 25 A times the torque
  constant 0.14 N m/A times the gear ratio: 145.25 N m at N = 41.5, the
  OSL's documented "peak torque (instantaneous) ~145.25 N m"
  (neurobionics/opensourceleg.org, ``lib/hardware-specs.ts``: "calculated
  based on Dephy's actuator specifications at 25A and 5A"; 0.14 N m/A is the
  actuators made from 2024 on, earlier ones have 0.112 N m/A and reach
  116 N m: the ceiling is the larger, the prosthetist's limit is lower);
* **current**: 25 A peak, 5 A continuous (the same source; continuous:
  about 29 N m at the joint).  kneetune commands impedance, not current, so
  the current enters through the torque ceiling; the continuous limit is the
  actpack firmware's I2t protection (the SDK raises ``I2tLimitException``);
* **velocity**: peak speed 6.13 rad/s at the joint (the same source).  It is
  what the motor can drive, not a bound on the knee (a person swings the
  knee faster, about 7 rad/s in the walkers' swing, back-driving the
  motor), so it caps no configured limit: the supervisor's velocity bound
  (20 rad/s) is a plausibility check of the reading.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from kneetune.hardware.dephy import DephyUnits
from kneetune.hardware.limits import SDK_MAX_GAIN_UNITS, CommandLimits
from kneetune.hardware.supervisor import SupervisorConfig

SOURCE = ("opensourceleg 3.5.0 DEPHY_CONTROL_MODE_CONFIGS (IMPEDANCE max_gains k = b = 1000 units); "
          "opensourceleg.org hardware specs (25 A peak, 5 A continuous, 0.14 N m/A, 6.13 rad/s at N = 41.5)")


@dataclass(frozen=True)
class ActuatorCeilings:
    """Documented maxima of the OSL knee's Dephy actpack (see the module docstring for sources)."""

    gear_ratio: float = 41.5
    max_gain_units: int = SDK_MAX_GAIN_UNITS
    peak_current_a: float = 25.0
    continuous_current_a: float = 5.0
    torque_constant_nm_per_a: float = 0.14
    peak_speed_rad_per_s_at_41_5: float = 6.13

    @property
    def stiffness_nm_per_rad(self) -> float:
        return DephyUnits(self.gear_ratio).stiffness_of(self.max_gain_units)

    @property
    def damping_nms_per_rad(self) -> float:
        return DephyUnits(self.gear_ratio).damping_of(self.max_gain_units)

    @property
    def torque_nm(self) -> float:
        return self.peak_current_a * self.torque_constant_nm_per_a * self.gear_ratio

    @property
    def continuous_torque_nm(self) -> float:
        return self.continuous_current_a * self.torque_constant_nm_per_a * self.gear_ratio

    @property
    def peak_speed_rad_per_s(self) -> float:
        return self.peak_speed_rad_per_s_at_41_5 * 41.5 / self.gear_ratio


def _over(value: float, ceiling: float) -> bool:
    return not (math.isfinite(value) and value <= ceiling * (1.0 + 1e-9))


def check_limits(limits: CommandLimits, supervisor: SupervisorConfig, gear_ratio: float,
                 where: str = "leg config") -> ActuatorCeilings:
    """ValueError (one line naming the value and the ceiling) when a limit exceeds the actuator's ceiling."""
    c = ActuatorCeilings(gear_ratio)
    units = f"at gear ratio {gear_ratio:g}"
    checks = (
        ("[limits] max_stiffness_nm_per_rad", limits.max_stiffness_nm_per_rad, c.stiffness_nm_per_rad, "N m/rad",
         f"{c.max_gain_units} device units {units}, the SDK's declared IMPEDANCE max_gains"),
        ("[limits] max_damping_nms_per_rad", limits.max_damping_nms_per_rad, c.damping_nms_per_rad, "N m s/rad",
         f"{c.max_gain_units} device units {units}, the SDK's declared IMPEDANCE max_gains"),
        ("[limits] max_torque_nm", limits.max_torque_nm, c.torque_nm, "N m",
         f"{c.peak_current_a:g} A peak x {c.torque_constant_nm_per_a:g} N m/A {units}"),
        ("[supervisor] safe_stiffness_nm_per_rad", supervisor.safe_stiffness_nm_per_rad, c.stiffness_nm_per_rad,
         "N m/rad", f"{c.max_gain_units} device units {units}"),
        ("[supervisor] safe_damping_nms_per_rad", supervisor.safe_damping_nms_per_rad, c.damping_nms_per_rad,
         "N m s/rad", f"{c.max_gain_units} device units {units}"),
    )
    for name, value, ceiling, unit, why in checks:
        if _over(value, ceiling):
            raise ValueError(f"{where}: {name} = {value:g} {unit} exceeds the Dephy actpack's ceiling of "
                             f"{ceiling:.2f} {unit} ({why})")
    return c
