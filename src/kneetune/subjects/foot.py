"""Ankles and feet: the segments, contacts and ankle controllers of the footed walker.

A :class:`FootModel` on a :class:`~kneetune.subjects.model.Subject` turns the
point-footed walker into one with an ankle hinge and a foot per leg (built by
:mod:`kneetune.sim.mjcf_foot`, stepped by :mod:`kneetune.sim.mujoco_foot`).

Segments carry Winter's centre-of-mass position and radius of gyration
(Winter, *Biomechanics and Motor Control of Human Movement*, 4th ed.,
Table 4.1: thigh COM 0.433 of its length from the hip, radius of gyration
about the COM 0.323 of its length; leg 0.433 and 0.302; foot 0.50 of the
heel-toe length and 0.475), not uniform rods.  The foot is Winter's: length
0.152 of height, ankle height 0.039 of height (his Fig. 4.1); it touches the
floor at two spheres, under the heel and under the metatarsal heads.

The prosthetic side's shank and foot take the masses of the Open-Source Leg
as modelled in myo-sim 0.2.3 (``myo_sim/models/legacy/osl/assets/myolegs_osl_chain.xml``):
knee assembly 2.2455 kg (COM 0.059 m below the knee axis), tibial pylon
0.0629 kg (0.2315 m), ankle assembly 1.739 kg (COM 0.0454 m above the ankle
axis, which is 0.4076 m below the knee), foot 0.291 kg (COM 0.065 m forward
and 0.048 m below the ankle).  The knee-ankle distance is the intact
shank's, so that both legs have one length; the masses sit at the same
fractions of it.

Ankle angles: dorsiflexion positive, radians; ankle torque dorsiflexion
positive.  Each ankle runs a 4-phase impedance FSM (:class:`AnkleController`)
with ``torque = -(K (theta - theta_e) + B omega)`` per phase:

* ``early_stance`` (from the own heel strike): stance dorsiflexion stiffness;
* ``late_stance`` (once the ankle dorsiflexes past ``push_off_dorsiflexion_rad``
  with the own foot loaded above ``load_on_fraction`` of body weight):
  push-off, a plantarflexed equilibrium;
* ``early_swing`` (once the own foot's load falls below ``load_off_fraction``
  of body weight) and ``late_swing`` (once the knee passes
  ``swing_knee_rad`` of flexion or its flexion rate falls below
  ``swing_knee_rate_rad_per_s``): the foot held at an angle.

These are the phases and transitions of the Open-Source Leg's walking
controller (``opensourceleg`` walking example, as in MyoSuite's
``myoosl_control.py``: ``e_stance``, ``l_stance``, ``e_swing``, ``l_swing``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: Winter's Table 4.1 (segment mass / body mass, COM from the proximal end / length,
#: radius of gyration about the COM / length) and his foot dimensions (fractions of height)
WINTER_THIGH_COM, WINTER_THIGH_GYRATION = 0.433, 0.323
WINTER_SHANK_COM, WINTER_SHANK_GYRATION = 0.433, 0.302
WINTER_FOOT = (0.0145, 0.152)  #: mass fraction, heel-toe length / height
WINTER_FOOT_GYRATION = 0.475
WINTER_ANKLE_HEIGHT = 0.039  #: ankle axis above the sole / height

#: The Open-Source Leg's moving parts below the knee axis (myo-sim 0.2.3, see the module
#: docstring): (mass kg, COM below the knee as a fraction of the 0.4076 m knee-ankle distance,
#: own inertia about the planar axis kg m^2)
OSL_KNEE_ANKLE_M = 0.4076
OSL_SHANK_PARTS: tuple[tuple[float, float, float], ...] = (
    (2.2455, 0.05901 / 0.4076, 0.0093),  # knee assembly
    (0.0629248, 0.2315 / 0.4076, 0.001),  # tibial pylon
    (1.739, (0.4076 - 0.04539) / 0.4076, 0.0053),  # ankle assembly
)
OSL_FOOT = (0.291, 0.064562, -0.048401, 0.0014)  #: mass, COM forward, COM up (from the ankle), inertia


@dataclass(frozen=True)
class Body:
    """A rigid body in the sagittal plane: mass, centre of mass in its parent joint's frame
    (``com_x_m`` forward, ``com_z_m`` up, at zero joint angles), inertia about the COM."""

    mass_kg: float
    com_x_m: float
    com_z_m: float
    inertia_kg_m2: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.mass_kg) and self.mass_kg > 0):
            raise ValueError(f"body mass_kg = {self.mass_kg} must be a positive finite number")
        if not (math.isfinite(self.inertia_kg_m2) and self.inertia_kg_m2 > 0):
            raise ValueError(f"body inertia_kg_m2 = {self.inertia_kg_m2} must be a positive finite number")


def winter_segment(mass_kg: float, length_m: float, com_fraction: float, gyration_fraction: float) -> Body:
    """A leg segment hanging from its proximal joint, with Winter's COM and radius of gyration."""
    return Body(mass_kg, 0.0, -com_fraction * length_m, mass_kg * (gyration_fraction * length_m) ** 2)


def lumped(parts: tuple[tuple[float, float, float, float], ...]) -> Body:
    """One body from point-like parts (mass, x, z, own inertia): total mass, common COM,
    inertia about it (parallel axes)."""
    m = sum(p[0] for p in parts)
    x = sum(p[0] * p[1] for p in parts) / m
    z = sum(p[0] * p[2] for p in parts) / m
    inertia = sum(p[3] + p[0] * ((p[1] - x) ** 2 + (p[2] - z) ** 2) for p in parts)
    return Body(m, x, z, inertia)


def osl_shank(shank_length_m: float) -> Body:
    """The Open-Source Leg below the knee, its parts at their fractions of ``shank_length_m``."""
    return lumped(tuple((m, 0.0, -f * shank_length_m, i) for m, f, i in OSL_SHANK_PARTS))


def osl_foot() -> Body:
    m, x, z, i = OSL_FOOT
    return Body(m, x, z, i)


ANKLE_PHASE_NAMES: tuple[str, ...] = ("early_stance", "late_stance", "early_swing", "late_swing")


@dataclass(frozen=True)
class AnkleImpedance:
    """Per ankle phase (:data:`ANKLE_PHASE_NAMES`): (K [N m/rad], B [N m s/rad], theta_e [rad,
    dorsiflexion positive])."""

    table: tuple[tuple[float, float, float], ...]

    def __post_init__(self) -> None:
        if len(self.table) != 4 or any(len(r) != 3 for r in self.table):
            raise ValueError("an ankle impedance has 4 phases of (K, B, theta_e)")
        for name, (k, b, th) in zip(ANKLE_PHASE_NAMES, self.table, strict=True):
            if not (math.isfinite(k) and math.isfinite(b) and math.isfinite(th) and k >= 0 and b >= 0):
                raise ValueError(f"ankle {name} impedance ({k}, {b}, {th}) needs finite K >= 0, B >= 0, theta_e")

    def scaled(self, k_scale: float, b_scale: float) -> AnkleImpedance:
        return AnkleImpedance(tuple((k * k_scale, b * b_scale, th) for k, b, th in self.table))


@dataclass(frozen=True)
class AnkleTransitions:
    """Thresholds of the ankle FSM (see the module docstring)."""

    push_off_dorsiflexion_rad: float
    load_on_fraction: float
    load_off_fraction: float
    swing_knee_rad: float = math.radians(50.0)
    swing_knee_rate_rad_per_s: float = math.radians(3.0)
    force_on_n: float = 0.5  #: heel strike (the knee FSM's threshold)


#: The Open-Source Leg's ankle defaults (opensourceleg walking example and MyoSuite's
#: ``myoosl_control.py``, shared/reference/clinic-facts.md section 2): K, B, theta_e per phase
OSL_ANKLE = AnkleImpedance((
    (19.874, 0.0, math.radians(-2.0)),
    (79.498, 0.063, math.radians(-20.0)),
    (7.949, 0.0, math.radians(25.0)),
    (7.949, 0.0, math.radians(15.0)),
))
#: its transitions: late stance once the ankle dorsiflexes past 6 deg under more than 0.25 body
#: weight, swing once the load falls below 0.15 body weight
OSL_ANKLE_TRANSITIONS = AnkleTransitions(math.radians(6.0), 0.25, 0.15)


@dataclass(frozen=True)
class AnkleController:
    impedance: AnkleImpedance
    transitions: AnkleTransitions


@dataclass(frozen=True)
class FootModel:
    """Ankles, feet and their controllers (see the module docstring)."""

    foot: Body  #: intact foot, in the ankle frame
    prosthetic_shank: Body | None  #: None: the intact shank on both sides
    prosthetic_foot: Body | None
    shank: Body  #: intact shank (Winter), in the knee frame
    thigh: Body  #: thigh (Winter), in the hip frame
    ankle_height_m: float  #: ankle axis above the sole
    heel_x_m: float  #: heel contact sphere, forward of the ankle (negative: behind)
    toe_x_m: float  #: metatarsal contact sphere, forward of the ankle
    contact_radius_m: float
    intact_ankle: AnkleController
    prosthetic_ankle: AnkleController
    ankle_range_rad: tuple[float, float] = (math.radians(-30.0), math.radians(30.0))
    #: largest ankle torque magnitude [N m] (the OSL ankle's 168 N m in MyoSuite, scaled by mass)
    ankle_max_torque_nm: float = 168.2
    #: MuJoCo friction cone and impedance ratio of the foot contacts: an elliptic cone with
    #: ``impratio`` 10 makes friction ten times stiffer than the normal contact, so that the
    #: soft contact's creep stays under the no-slip bound (docs/simulation.md)
    mujoco_cone: str = "elliptic"
    mujoco_impratio: float = 10.0

    def __post_init__(self) -> None:
        if not self.heel_x_m < self.toe_x_m:
            raise ValueError(f"heel_x_m = {self.heel_x_m} must lie behind toe_x_m = {self.toe_x_m}")
        if not 0 < self.contact_radius_m < self.ankle_height_m:
            raise ValueError(f"contact_radius_m = {self.contact_radius_m} must be in (0, ankle height)")

    @property
    def symmetric(self) -> bool:
        """Both legs have the same segments and the same ankle controller."""
        return (self.prosthetic_shank is None and self.prosthetic_foot is None
                and self.prosthetic_ankle == self.intact_ankle)

    def contact_points(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """Heel and toe sphere centres in the ankle frame (x forward, z up)."""
        z = -(self.ankle_height_m - self.contact_radius_m)
        return (self.heel_x_m, z), (self.toe_x_m, z)
