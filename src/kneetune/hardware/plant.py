"""The virtual leg's plant: the person (a walker) and the knee actpack's firmware, in simulation.

Everything on the far side of the actuator and sensor interfaces:

* the walker, any :class:`~kneetune.sim.physics.Physics` (the MuJoCo walker),
  stepped one control tick at a time in lockstep with the control loop's
  clock (leg time ``t = tick / rate``, never the wall clock).  A control
  tick is ``ticks_per_tick`` of the walker's own ticks (its
  ``control_rate_hz``: the footed adult's 900 Hz under a 300 Hz leg takes 3);
* the intact knee: its own FSM impedance controller at the subject's intact
  impedance (part of the person, not of the prosthesis), at the walker's own
  rate, like the ankles' FSMs inside the footed walker's physics;
* the actpack: it renders ``torque = -(K (theta - theta_e) + B omega)`` from
  its **device registers** (mode, stiffness and damping units, equilibrium
  counts; :mod:`kneetune.hardware.dephy`) at the true joint state, held over
  each walker tick, clipped at ``torque_limit_nm`` (its current limit): the
  registers (the host's command) are held over the control tick and the
  firmware closes the impedance loop on the joint state in between.  The
  registers are a shared array: the watchdog process writes the safe state
  into them when the control process stops ticking;
* the sensors: a joint encoder (angle, velocity), the motor encoder (the
  true angle times the gear ratio), the prosthesis' load cell and, for the
  two-foot FSM, a load cell under the other foot; fault injection corrupts
  the readings from a given tick on;
* a fall (pelvis too low, non-finite state, no prosthetic foot contact for
  ``subject.heel_strike_timeout``) restarts the walker from its initial
  state (the person gets up); :attr:`falls` counts them.

The walker advances exactly as in :func:`kneetune.sim.runner.run_episode`,
so with the limiter and quantisation switched off and one walker tick per
control tick a cycle here equals the runner's continuous cycle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum

import numpy as np
from numpy.typing import NDArray

from kneetune.controller.fsm import FsmImpedanceController
from kneetune.hardware.dephy import DephyUnits
from kneetune.phases import Phase
from kneetune.sim.physics import Observation, Physics
from kneetune.subjects.model import Subject
from kneetune.subjects.variation import NOMINAL_GAIT, GaitVariation

#: device register layout (float64 array of REG_N)
REG_MODE = 0  #: 0 idle (no torque), 3 impedance (the SDK's CONTROL_MODES values)
REG_K_UNITS = 1
REG_B_UNITS = 2
REG_POS_COUNTS = 3
REG_OWNER = 4  #: 0 the control process, 1 the watchdog (the control process may no longer write)
REG_WRITES = 5  #: number of register writes (diagnostics)
REG_N = 8
MODE_IDLE = 0
MODE_IMPEDANCE = 3
OWNER_CONTROL = 0
OWNER_WATCHDOG = 1

CONTACT_N = 0.5  #: foot contact threshold for the fall timeout [N]


class Fault(StrEnum):
    """Faults the virtual leg can inject (``kneetune leg run --inject FAULT@T_S``)."""

    NAN_ENCODER = "nan-encoder"
    FROZEN_ENCODER = "frozen-encoder"
    SDK_ERROR = "sdk-error"
    TUNER_STALL = "tuner-stall"
    CONTROL_STALL = "control-stall"


@dataclass(frozen=True)
class FaultSpec:
    fault: Fault
    at_s: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.at_s) and self.at_s >= 0):
            raise ValueError(f"fault time {self.at_s} s must be a finite number >= 0")

    @classmethod
    def parse(cls, text: str) -> FaultSpec:
        """``FAULT@T_S``, e.g. ``nan-encoder@3.5``."""
        name, sep, at = text.partition("@")
        allowed = ", ".join(f.value for f in Fault)
        if not sep:
            raise ValueError(f"--inject {text!r} must be FAULT@T_S with FAULT one of {allowed}")
        try:
            fault = Fault(name.strip())
        except ValueError:
            raise ValueError(f"--inject fault {name!r} is not one of {allowed}") from None
        try:
            t = float(at)
        except ValueError:
            raise ValueError(f"--inject time {at!r} is not a number of seconds") from None
        return cls(fault, t)


def new_registers() -> NDArray[np.float64]:
    return np.zeros(REG_N, dtype=np.float64)


#: the least control rate a leg runs at [Hz] (the allowed rates an error names start here)
MIN_LEG_RATE_HZ = 100.0


def physics_ticks_per_tick(subject: Subject, rate_hz: float) -> int:
    """Walker ticks of ``subject`` (at its ``control_rate_hz``) per leg control tick at ``rate_hz``;
    ValueError naming the allowed rates unless it is a whole number of at least one."""
    own = subject.control_rate_hz
    n = own / rate_hz
    if not math.isfinite(n) or n < 1 - 1e-9 or abs(n - round(n)) > 1e-9:
        whole = ", ".join(f"{own / k:g}" for k in range(1, 11) if MIN_LEG_RATE_HZ <= own / k
                          and abs(own / k - round(own / k)) < 1e-9)
        raise ValueError(f"leg rate_hz = {rate_hz:g} must divide {subject.name}'s control rate of {own:g} Hz into "
                         f"whole physics ticks: one of {whole} Hz")
    return int(round(n))


class VirtualPlant:
    """The walker, the intact knee and the actpack; see the module docstring."""

    def __init__(
        self,
        subject: Subject,
        physics: Physics,
        registers: NDArray[np.float64],
        *,
        units: DephyUnits | None = None,
        torque_limit_nm: float = math.inf,
        fault: FaultSpec | None = None,
        variation: GaitVariation = NOMINAL_GAIT,
        rate_hz: float | None = None,
    ) -> None:
        """``rate_hz``: the leg's control rate (None: the walker's own, one walker tick per control tick)."""
        if registers.shape != (REG_N,):
            raise ValueError(f"device registers must have shape ({REG_N},), got {registers.shape}")
        own = subject.control_rate_hz
        n = 1 if rate_hz is None else physics_ticks_per_tick(subject, rate_hz)
        self.subject = subject
        self.physics = physics
        self.registers = registers
        self.units = units or DephyUnits()
        self.torque_limit_nm = torque_limit_nm
        self.fault = fault
        self.variation = variation
        self.ticks_per_tick = n  #: walker ticks per control tick
        self.rate_hz = own / self.ticks_per_tick  #: the leg's control rate
        self._dt = 1.0 / own  #: the walker's tick
        self._fall_height = subject.fall_height_m
        self._timeout = subject.heel_strike_timeout
        self._fault_tick = -1 if fault is None else int(math.ceil(fault.at_s * self.rate_hz - 1e-9))  # leg ticks
        self.fault_first_tick = -1  #: tick at which the injected fault first showed in a reading
        self.falls = 0
        self.tick = 0  #: control ticks since start (leg time = tick / rate)
        self.torque_nm = 0.0
        self._frozen = (math.nan, math.nan)
        self._intact = FsmImpedanceController(
            subject.intact_impedance, subject.fsm, initial_phase=Phase.SWF, rate_hz=own
        )
        self._restart()

    # -- walker ------------------------------------------------------------------
    def _restart(self) -> None:
        self._obs = self.physics.reset(self.variation)
        self._i = 0  # walker ticks since the walker (re)started
        self._intact.reset(0.0)
        self._last_contact_i = 0
        self._contact = self._obs.foot_right_force_n > CONTACT_N
        self._read()

    @property
    def t_s(self) -> float:
        return self.tick * (1.0 / self.rate_hz)

    @property
    def observation(self) -> Observation:
        return self._obs

    def advance(self) -> None:
        """Render the registers' impedance over one control tick (``ticks_per_tick`` walker ticks, the
        registers held) and step the walker; a fall restarts it at once (the rest of the tick is not walked)."""
        self.tick += 1
        for _ in range(self.ticks_per_tick):
            if self._step():
                self.falls += 1
                self._restart()
                return
        self._read()

    def _step(self) -> bool:
        """One walker tick; True if the walker fell."""
        o = self._obs
        reg = self.registers
        if reg[REG_MODE] == MODE_IMPEDANCE:
            u = self.units
            k = u.stiffness_of(int(reg[REG_K_UNITS]))
            b = u.damping_of(int(reg[REG_B_UNITS]))
            th = u.position_of(int(reg[REG_POS_COUNTS]))
            tau = -(k * (o.knee_right_rad - th) + b * o.knee_right_rate_rad_per_s)
            lim = self.torque_limit_nm
            tau = lim if tau > lim else (-lim if tau < -lim else tau)
        else:
            tau = 0.0
        self.torque_nm = tau
        t = self._i * self._dt
        tau_l = self._intact.update(
            t, o.knee_left_rad, o.knee_left_rate_rad_per_s, o.foot_left_force_n, o.foot_right_force_n
        )
        self._obs = self.physics.advance(t + self._dt, tau, tau_l)
        self._i += 1
        o = self._obs
        contact = o.foot_right_force_n > CONTACT_N
        if contact and not self._contact:
            self._last_contact_i = self._i
        self._contact = contact
        return (
            not math.isfinite(o.knee_right_rad + o.knee_left_rad + o.knee_right_rate_rad_per_s
                              + o.knee_left_rate_rad_per_s + o.pelvis_height_m)
            or o.pelvis_height_m < self._fall_height
            or (self._i - self._last_contact_i) * self._dt > self._timeout
        )

    # -- sensors -----------------------------------------------------------------
    def _read(self) -> None:
        o = self._obs
        self.knee_rad = o.knee_right_rad
        self.knee_vel_rad_per_s = o.knee_right_rate_rad_per_s
        self.foot_own_n = o.foot_right_force_n
        self.foot_other_n = o.foot_left_force_n
        self.motor_rad = o.knee_right_rad * self.units.gear_ratio
        enc, vel = o.knee_right_rad, o.knee_right_rate_rad_per_s
        self.sdk_error = False
        if self._fault_tick >= 0 and self.tick >= self._fault_tick:
            f = self.fault.fault if self.fault is not None else None
            first = self.fault_first_tick < 0
            if f is Fault.NAN_ENCODER:
                enc = vel = math.nan
            elif f is Fault.FROZEN_ENCODER:
                if first:
                    self._frozen = (enc, vel)
                enc, vel = self._frozen
            elif f is Fault.SDK_ERROR:
                self.sdk_error = True
            if first and f in (Fault.NAN_ENCODER, Fault.FROZEN_ENCODER, Fault.SDK_ERROR):
                self.fault_first_tick = self.tick
        self.encoder_rad = enc
        self.encoder_vel_rad_per_s = vel

    @property
    def frozen_reading_rad(self) -> float:
        """The angle an injected frozen encoder keeps reporting (NaN before it froze)."""
        return float(self._frozen[0])

    @property
    def current_a(self) -> float:
        """Motor current the rendered torque needs [A]."""
        return self.torque_nm / (self.units.gear_ratio * 0.1133)

    def control_stall_due(self) -> bool:
        """The injected control-process stall is due (the control loop stops ticking)."""
        return (self.fault is not None and self.fault.fault is Fault.CONTROL_STALL
                and self._fault_tick >= 0 and self.tick >= self._fault_tick)

    def tuner_stall_due(self, t_s: float) -> bool:
        return self.fault is not None and self.fault.fault is Fault.TUNER_STALL and t_s >= self.fault.at_s
