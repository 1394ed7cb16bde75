"""The control loop's view of the leg: read every sensor, command one impedance.

:class:`LegIO` is what :class:`~kneetune.hardware.control.ControlLoop` drives.
Two implementations with identical arithmetic:

* :class:`SdkLegIO`: any ``opensourceleg`` actuator, encoder and load cell
  (``DephyActuator``, ``AS5048B``, a ``LoadcellBase`` on a real leg; the
  virtual devices of :mod:`kneetune.hardware.virtual_sdk` on the virtual
  leg).  The actuator is put into IMPEDANCE mode once at start (leaving a
  mode stops the motor and sleeps 0.1 s, so modes never change in the loop);
  stiffness and damping are sent only when their device units change (each
  ``set_output_impedance`` costs >= 5 ms on the Dephy: the SDK retries the
  gains message 5 times with 1 ms sleeps), the equilibrium every tick;
* :class:`PlantIO`: the virtual plant directly, without the SDK (the direct
  simulation of the same loop, and the environment without the SDK).

Sign conventions at this boundary: knee angle flexion positive [rad], the
load cell's Fz is negative in stance, so the own-foot load is ``-Fz`` [N].
Commands are sent at the nearest device unit (:mod:`kneetune.hardware.dephy`);
:attr:`rendered_k` etc. are what the device renders.
"""

from __future__ import annotations

import math
from typing import Any, Protocol

from kneetune.hardware.dephy import DephyUnits
from kneetune.hardware.plant import (
    MODE_IMPEDANCE,
    OWNER_CONTROL,
    REG_B_UNITS,
    REG_K_UNITS,
    REG_MODE,
    REG_OWNER,
    REG_POS_COUNTS,
    REG_WRITES,
    VirtualPlant,
)


class SdkError(RuntimeError):
    """An exception raised by the SDK (or the device) while reading or commanding."""


class LegIO(Protocol):
    """Sensors in, impedance out; attributes refreshed by :meth:`read`."""

    angle_rad: float
    velocity_rad_per_s: float
    motor_angle_rad: float  #: motor encoder / gear ratio [rad]
    own_load_n: float
    other_load_n: float  #: NaN without a load cell under the other foot
    torque_nm: float
    current_a: float
    case_temp_c: float
    winding_temp_c: float
    rendered_k: float
    rendered_b: float
    rendered_theta_e: float
    resets: int  #: restarts of the virtual walker (falls); 0 on a real leg

    def start(self) -> None: ...

    def read(self) -> None:
        """Refresh every reading; raises :class:`SdkError` if the SDK or device fails."""
        ...

    def command(self, k: float, b: float, theta_e: float) -> None:
        """Command the impedance (IMPEDANCE mode); raises :class:`SdkError` on failure."""
        ...

    def stop(self) -> None: ...


class _Rendered:
    """Nearest-unit commands and what the device renders (shared by both IOs)."""

    def __init__(self, units: DephyUnits) -> None:
        self.units = units
        self.rendered_k = 0.0
        self.rendered_b = 0.0
        self.rendered_theta_e = math.nan
        self._k_units = -1
        self._b_units = -1

    def _gains(self, k: float, b: float) -> tuple[float, float, bool]:
        u = self.units
        ks, bs = u.nearest_stiffness(k), u.nearest_damping(b)
        ku, bu = u.stiffness_units(ks), u.damping_units(bs)
        changed = ku != self._k_units or bu != self._b_units
        if changed:
            self._k_units, self._b_units = ku, bu
            self.rendered_k = u.stiffness_of(ku)
            self.rendered_b = u.damping_of(bu)
        return ks, bs, changed

    def _position(self, theta_e: float) -> float:
        u = self.units
        ts = u.nearest_position(theta_e)
        self.rendered_theta_e = u.position_of(u.position_counts(ts))
        return ts


class PlantIO(_Rendered):
    """:class:`LegIO` on a :class:`~kneetune.hardware.plant.VirtualPlant`, no SDK.

    ``other_foot``: a load cell under the intact foot too (the two-foot FSM);
    without it the other foot's load reads NaN, as on the OSL and the virtual
    leg (which has that load cell only for the two-foot FSM)."""

    case_temp_c = 30.0
    winding_temp_c = 30.0

    def __init__(self, plant: VirtualPlant, *, other_foot: bool = False) -> None:
        super().__init__(plant.units)
        self.plant = plant
        self.other_foot = other_foot
        self._started = False
        self.other_load_n = math.nan
        self.resets = 0

    def start(self) -> None:
        self.plant.registers[REG_MODE] = MODE_IMPEDANCE
        self._started = False
        self._refresh()

    def read(self) -> None:
        p = self.plant
        if self._started:
            p.advance()
        self._started = True
        self._refresh()
        if p.sdk_error:
            raise SdkError("virtual actpack: corrupt packet (injected sdk-error)")

    def _refresh(self) -> None:
        p = self.plant
        n = p.units.gear_ratio
        self.angle_rad = p.encoder_rad
        self.velocity_rad_per_s = p.encoder_vel_rad_per_s
        self.motor_angle_rad = (p.knee_rad * n) / n
        self.own_load_n = p.foot_own_n
        self.other_load_n = p.foot_other_n if self.other_foot else math.nan
        self.torque_nm = p.torque_nm
        self.current_a = p.current_a
        self.resets = p.falls

    def command(self, k: float, b: float, theta_e: float) -> None:
        reg = self.plant.registers
        if reg[REG_OWNER] != OWNER_CONTROL:
            return  # the watchdog holds the device
        ks, bs, changed = self._gains(k, b)
        if changed:
            reg[REG_K_UNITS] = self.units.stiffness_units(ks)
            reg[REG_B_UNITS] = self.units.damping_units(bs)
        reg[REG_POS_COUNTS] = self.units.position_counts(self._position(theta_e))
        reg[REG_WRITES] += 1

    def stop(self) -> None:
        pass


class SdkLegIO(_Rendered):
    """:class:`LegIO` over ``opensourceleg`` devices (real or virtual).

    ``other_loadcell``: an optional ``LoadcellBase`` under the intact foot
    (for the two-foot FSM).  ``plant``: the virtual plant behind virtual
    devices (only to count its restarts).
    """

    def __init__(
        self,
        actuator: Any,
        encoder: Any,
        loadcell: Any,
        *,
        other_loadcell: Any = None,
        units: DephyUnits | None = None,
        plant: VirtualPlant | None = None,
    ) -> None:
        super().__init__(units or DephyUnits(actuator.gear_ratio))
        self.actuator = actuator
        self.encoder = encoder
        self.loadcell = loadcell
        self.other_loadcell = other_loadcell
        self.plant = plant
        self.other_load_n = math.nan
        self.resets = 0
        self.angle_rad = self.velocity_rad_per_s = self.motor_angle_rad = math.nan
        self.own_load_n = self.torque_nm = self.current_a = math.nan
        self.case_temp_c = self.winding_temp_c = math.nan

    def start(self) -> None:
        from kneetune.hardware.sdk import control_modes

        for dev in (self.actuator, self.encoder, self.loadcell, self.other_loadcell):
            if dev is not None:
                dev.start()
        self.actuator.set_control_mode(control_modes().IMPEDANCE)
        self._refresh()

    def read(self) -> None:
        try:
            self.actuator.update()
            self.encoder.update()
            self.loadcell.update()
            if self.other_loadcell is not None:
                self.other_loadcell.update()
        except Exception as exc:  # the SDK raises many types (thermal, I2t, I/O, corrupt packet)
            raise SdkError(f"{type(exc).__name__}: {exc}") from exc
        self._refresh()

    def _refresh(self) -> None:
        a = self.actuator
        self.angle_rad = float(self.encoder.position)
        self.velocity_rad_per_s = float(self.encoder.velocity)
        self.motor_angle_rad = float(a.output_position)
        self.own_load_n = -float(self.loadcell.fz)
        if self.other_loadcell is not None:
            self.other_load_n = -float(self.other_loadcell.fz)
        self.torque_nm = float(a.motor_torque) * a.gear_ratio
        self.current_a = float(a.motor_current) / 1000.0
        self.case_temp_c = float(a.case_temperature)
        self.winding_temp_c = float(a.winding_temperature)
        if self.plant is not None:
            self.resets = self.plant.falls

    def command(self, k: float, b: float, theta_e: float) -> None:
        try:
            ks, bs, changed = self._gains(k, b)
            if changed:
                self.actuator.set_output_impedance(k=ks, b=bs)
            self.actuator.set_output_position(value=self._position(theta_e))
        except Exception as exc:
            raise SdkError(f"{type(exc).__name__}: {exc}") from exc

    def stop(self) -> None:
        for dev in (self.actuator, self.encoder, self.loadcell, self.other_loadcell):
            if dev is not None:
                try:
                    dev.stop()
                except Exception:  # stopping must reach every device
                    pass
