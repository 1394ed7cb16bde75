"""The subject description: frozen dataclasses shared by every backend.

Geometry is planar (sagittal plane).  Each leg is a thigh and a shank
(uniform rods, centre of mass at mid-length, inertia ``m L^2 / 12`` about the
centre); the foot is a massless contact sphere at the distal end of the
shank.  The pelvis carries the rest of the body mass, moves freely forward
and up, and its pitch is locked (the trunk stays upright).  The hips follow a
prescribed trajectory; both knees are torque-driven by the FSM impedance
controller (right = prosthesis, left = intact knee).

Angles: flexion positive, radians (see :mod:`kneetune`).  Hip angle is the
thigh's angle to the vertical of the upright pelvis, positive forward.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from kneetune.impedance import Impedance, ImpedanceRange
from kneetune.phases import FsmThresholds
from kneetune.subjects.foot import FootModel
from kneetune.subjects.variation import GaitVariation


def _positive(name: str, value: float) -> None:
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name} = {value} must be a positive finite number")


@dataclass(frozen=True)
class Segment:
    """A rigid segment: by default a uniform rod of given mass and length.

    A segment that is not a rod (a prosthesis: :mod:`kneetune.subjects.population`)
    gives its centre of mass as a fraction of its length from the proximal joint
    (``com_fraction``) and its inertia about that centre (``own_inertia_kg_m2``).
    """

    mass_kg: float
    length_m: float
    com_fraction: float = 0.5  #: centre of mass from the proximal end / length
    own_inertia_kg_m2: float | None = None  #: about the COM, planar axis; None: the rod's m L^2 / 12

    def __post_init__(self) -> None:
        _positive("segment mass_kg", self.mass_kg)
        _positive("segment length_m", self.length_m)
        if not (math.isfinite(self.com_fraction) and 0.0 <= self.com_fraction <= 1.0):
            raise ValueError(f"segment com_fraction = {self.com_fraction} must be in [0, 1]")
        if self.own_inertia_kg_m2 is not None:
            _positive("segment own_inertia_kg_m2", self.own_inertia_kg_m2)

    @property
    def inertia_kg_m2(self) -> float:
        """Moment of inertia about the centre of mass, about the planar axis."""
        if self.own_inertia_kg_m2 is not None:
            return self.own_inertia_kg_m2
        return self.mass_kg * self.length_m**2 / 12.0

    @property
    def com_m(self) -> float:
        """Distance of the centre of mass from the proximal joint [m]."""
        return self.com_fraction * self.length_m

    @property
    def inertia_about_proximal_kg_m2(self) -> float:
        """Moment of inertia about the proximal joint (parallel axes)."""
        return self.inertia_kg_m2 + self.mass_kg * self.com_m**2


@dataclass(frozen=True)
class HipTrajectory:
    """Prescribed hip flexion of the right leg; the left leg runs half a cycle later.

    ``hip(t) = offset + amplitude * sum_k (a_k cos 2 pi k phi + b_k sin 2 pi k phi)``
    with ``phi = t / period + phase0`` (degrees in the coefficients, radians
    out).  The Fourier coefficients are a least-squares fit of a normative hip
    flexion curve (simulation notes, Dec 2026) whose mean is replaced by the
    offset.
    """

    amplitude: float
    offset_deg: float
    period_s: float
    phase0: float
    cos_deg: tuple[float, ...] = (18.8274, -2.9955, -0.7222)
    sin_deg: tuple[float, ...] = (-2.5010, -3.7864, 1.5834)
    #: the left (intact) hip's amplitude over the right (prosthetic) hip's: a hip-drive asymmetry
    left_amplitude_scale: float = 1.0

    def __post_init__(self) -> None:
        _positive("hip period_s", self.period_s)
        if not (math.isfinite(self.left_amplitude_scale) and 0.5 <= self.left_amplitude_scale <= 1.5):
            raise ValueError(f"hip left_amplitude_scale = {self.left_amplitude_scale} is outside [0.5, 1.5]")
        if len(self.cos_deg) != len(self.sin_deg):
            raise ValueError("hip trajectory needs as many cosine as sine coefficients")

    def angles_and_rates(
        self, t_s: NDArray[np.float64], left: bool, variation: GaitVariation
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Hip angle [rad] and rate [rad/s] at the times ``t_s`` (vectorised)."""
        period = self.period_s * variation.period_scale
        phi = np.asarray(t_s, dtype=float) / period + (
            self.phase0 + variation.phase_shift + (0.5 if left else 0.0)
        )
        amp = self.amplitude * variation.amplitude_scale
        if left and self.left_amplitude_scale != 1.0:
            amp *= self.left_amplitude_scale
        k = np.arange(1, len(self.cos_deg) + 1, dtype=float)
        w = 2.0 * np.pi * k
        arg = np.multiply.outer(phi, w)
        c, s = np.cos(arg), np.sin(arg)
        a = np.asarray(self.cos_deg)
        b = np.asarray(self.sin_deg)
        ang = c @ a + s @ b
        rate = (-s @ (a * w) + c @ (b * w)) / period
        return np.radians(self.offset_deg + amp * ang) + variation.offset_rad, np.radians(amp * rate)

    def angle_and_rate(self, t_s: float, left: bool, variation: GaitVariation) -> tuple[float, float]:
        """Hip angle [rad] and rate [rad/s] at time ``t_s``."""
        ang, rate = self.angles_and_rates(np.array([t_s]), left, variation)
        return float(ang[0]), float(rate[0])


@dataclass(frozen=True)
class HipServo:
    """Stiff position servo that makes a hip follow its trajectory (MuJoCo).

    ``torque = kp (q_ref - q) + kv (qdot_ref - qdot)``.  OpenSim prescribes the
    hip coordinates kinematically instead (as the papers did).
    """

    kp_nm_per_rad: float
    kv_nms_per_rad: float


@dataclass(frozen=True)
class ContactModel:
    """Foot-ground contact: parameters for each engine's own contact model."""

    sphere_radius_m: float = 0.05
    friction: float = 0.8  #: MuJoCo sliding friction (OpenSim: the ``hc_*_friction`` below)
    #: MuJoCo soft contact (solref time constant and damping ratio, solimp).
    #: MuJoCo finds a contact at the physics step after the foot entered the
    #: ground, 0 to 0.7 mm deep depending on where in the step the touchdown
    #: fell, and this critically damped contact's spring throws the foot back
    #: in proportion: the heel-strike bounce (docs/simulation.md, "Contact").
    #: A heel-strike start keeps it out of the measured features; damping
    #: ratios 2-4 remove it, but then the adult, started from its hand-set
    #: state (lead-in and continuous modes), falls in 1-11 % of one-step
    #: impedance changes (0 % here): without the rebound its first stance
    #: runs 1-1.5 mm lower and its first intact swing can strike 0.1 s early.
    mujoco_solref: tuple[float, float] = (0.002, 1.0)
    mujoco_solimp: tuple[float, float, float, float, float] = (0.95, 0.99, 0.001, 0.5, 2.0)
    #: OpenSim Hunt-Crossley (the tutorial's values, except the stiffness,
    #: derived from ``hc_static_penetration_m``, and the dissipation: the
    #: tutorial's 1e6 and 2.0 sink the foot 6 mm (1-kg walker) to 35 mm (70 kg)
    #: and bounce at heel strike; see docs/simulation-opensim.md).
    hc_stiffness_n_per_m: float = 1.0e6
    hc_dissipation_s_per_m: float = 5.0
    #: OpenSim only: if > 0, the stiffness of both Hunt-Crossley geometries is
    #: derived per subject so that body weight on one foot sphere penetrates
    #: this deep [m], instead of ``hc_stiffness_n_per_m``.
    hc_static_penetration_m: float = 1.0e-3
    hc_static_friction: float = 0.8
    hc_dynamic_friction: float = 0.4
    hc_viscous_friction: float = 0.4
    hc_transition_velocity_m_per_s: float = 0.2

    def __post_init__(self) -> None:
        for name in ("sphere_radius_m", "friction"):
            _positive(name, getattr(self, name))
        tau, ratio = self.mujoco_solref
        if not (math.isfinite(tau) and math.isfinite(ratio) and tau > 0 and ratio > 0):
            raise ValueError(f"mujoco_solref = {self.mujoco_solref} must be (time constant > 0 s, damping ratio > 0)")


#: contact variants of a subject (:meth:`Subject.with_contact`): ``tracking``, the walker of
#: the tracking experiment (:attr:`Subject.tracking_contact`); ``preset``, the subject's
#: ``contact`` (the regulation experiments' walker)
CONTACT_VARIANTS: tuple[str, ...] = ("tracking", "preset")


@dataclass(frozen=True)
class InitialState:
    """State at t = 0: right leg just after heel strike (STF), left leg in swing (SWF)."""

    forward_speed_m_per_s: float
    vertical_speed_m_per_s: float = -0.5
    knee_rad: tuple[float, float] = (0.12, 0.205)  #: right, left (flexion positive)
    knee_rate_rad_per_s: tuple[float, float] = (3.58, 3.32)
    #: clearance of the lowest foot sphere above the ground at t = 0; the
    #: pelvis height follows from it (0.905 m of the papers drops the walker).
    clearance_m: float = 0.002


@dataclass(frozen=True)
class Subject:
    """Everything a backend needs to build and run one walking subject."""

    name: str
    pelvis: Segment  #: pelvis with head-arms-trunk (length unused)
    thigh: Segment
    shank: Segment
    hip_half_width_m: float
    hip: HipTrajectory
    hip_servo: HipServo
    initial: InitialState
    nominal_impedance: Impedance  #: the prosthetic impedance that produces the clean reference cycle
    intact_impedance: Impedance  #: fixed impedance of the intact knee
    impedance_range: ImpedanceRange  #: admissible prosthetic impedance
    contact: ContactModel = field(default_factory=ContactModel)
    #: the contact of the tracking experiment's walker (docs/tracking.md): the foot contact at
    #: which the continuous gait at equal impedance of both knees is symmetric, so that the
    #: prosthetic knee at nominal impedance already walks the intact knee's profile; None: the
    #: same as ``contact``.  Only the tracking experiment uses it (:meth:`with_contact`); every
    #: regulation experiment walks on ``contact``.
    tracking_contact: ContactModel | None = None
    fsm: FsmThresholds = field(default_factory=FsmThresholds)
    knee_range_rad: tuple[float, float] = (0.0, math.radians(140.0))
    control_rate_hz: float = 300.0
    mujoco_dt_s: float = 1.0 / 900.0
    mujoco_integrator: str = "implicitfast"
    opensim_accuracy: float = 1e-3
    episode_s: float = 4.0  #: time budget of one episodic evaluation
    #: 0-based index of the complete cycle measured in episodic mode (0: the
    #: cycle between the first and second heel strikes, i.e. the second right
    #: cycle of the episode counting the stance the episode starts in)
    measured_cycle: int = 0
    pelvis_min_height_m: float = 0.0  #: below this the walker has fallen (0: derived)
    heel_strike_timeout_s: float = 0.0  #: longest time without a prosthetic heel strike (0: derived)
    description: str = ""
    #: ankles and feet (kneetune.subjects.foot); None: the point-footed walker (a sphere at the shank's end)
    foot: FootModel | None = None
    #: the point-footed walker's prosthetic (right) shank, when it differs from the intact
    #: ``shank`` (same length: both legs are equally long); None: ``shank`` on both sides
    prosthetic_shank: Segment | None = None

    def __post_init__(self) -> None:
        _positive("control_rate_hz", self.control_rate_hz)
        if not 100.0 <= self.control_rate_hz <= 2000.0:
            raise ValueError(f"control_rate_hz = {self.control_rate_hz} outside [100, 2000]")
        self.impedance_range.validate(self.nominal_impedance)
        p = self.prosthetic_shank
        if p is not None and (self.foot is not None or p.length_m != self.shank.length_m):
            raise ValueError("prosthetic_shank is the point-footed walker's and must be as long as the intact "
                             f"shank ({self.shank.length_m} m), got {p.length_m} m"
                             + (" on a footed walker (give FootModel.prosthetic_shank)" if self.foot else ""))

    def side_shank(self, prosthetic: bool) -> Segment:
        """The point-footed walker's shank of the prosthetic (right) or intact (left) side."""
        if prosthetic and self.prosthetic_shank is not None:
            return self.prosthetic_shank
        return self.shank

    def with_contact(self, variant: str) -> Subject:
        """This subject on its ``tracking`` contact (:attr:`tracking_contact`; itself if it has
        none) or its ``preset`` contact (itself); ValueError for another variant."""
        if variant not in CONTACT_VARIANTS:
            raise ValueError(f"contact {variant!r} is not one of {', '.join(CONTACT_VARIANTS)}")
        if variant == "preset" or self.tracking_contact is None:
            return self
        return dataclasses.replace(self, contact=self.tracking_contact)

    @property
    def body_mass_kg(self) -> float:
        f = self.foot
        if f is None:
            if self.prosthetic_shank is not None:
                return (self.pelvis.mass_kg + 2 * self.thigh.mass_kg + self.shank.mass_kg
                        + self.prosthetic_shank.mass_kg)
            return self.pelvis.mass_kg + 2 * (self.thigh.mass_kg + self.shank.mass_kg)
        shank = (f.prosthetic_shank or f.shank).mass_kg + f.shank.mass_kg
        foot = (f.prosthetic_foot or f.foot).mass_kg + f.foot.mass_kg
        return self.pelvis.mass_kg + 2 * f.thigh.mass_kg + shank + foot

    @property
    def leg_masses_kg(self) -> tuple[float, ...]:
        """The masses the legs carry, in the order :func:`with_body_mass` subtracts them: both
        thighs, then the shanks (and, on the footed walker, the feet), prosthetic side first."""
        f = self.foot
        if f is None:
            if self.prosthetic_shank is not None:
                return (2 * self.thigh.mass_kg, self.shank.mass_kg, self.prosthetic_shank.mass_kg)
            return (2 * (self.thigh.mass_kg + self.shank.mass_kg),)
        return (2 * f.thigh.mass_kg, (f.prosthetic_shank or f.shank).mass_kg, f.shank.mass_kg,
                (f.prosthetic_foot or f.foot).mass_kg, f.foot.mass_kg)

    @property
    def foot_drop_m(self) -> float:
        """Shank end to the floor with the foot flat (ankle height, or the foot sphere's radius)."""
        return self.contact.sphere_radius_m if self.foot is None else self.foot.ankle_height_m

    @property
    def leg_length_m(self) -> float:
        """Hip to the bottom of the foot (sphere, or flat foot), knee straight."""
        return self.thigh.length_m + self.shank.length_m + self.foot_drop_m

    @property
    def fall_height_m(self) -> float:
        return self.pelvis_min_height_m or 0.6 * self.leg_length_m

    @property
    def heel_strike_timeout(self) -> float:
        return self.heel_strike_timeout_s or 2.0 * self.hip.period_s

    def foot_height_below_hip_m(self, hip_rad: float, knee_rad: float) -> float:
        """Vertical distance from the hip to the bottom of the foot (see :meth:`feet_below_hip_m`)."""
        if self.foot is None:
            return (
                self.thigh.length_m * math.cos(hip_rad)
                + self.shank.length_m * math.cos(hip_rad - knee_rad)
                + self.contact.sphere_radius_m
            )
        return float(self.feet_below_hip_m(np.array([hip_rad]), np.array([knee_rad]))[0])

    def feet_below_hip_m(self, hip_rad: NDArray[np.float64], knee_rad: NDArray[np.float64]) -> NDArray[np.float64]:
        """Vertical distance from the hip to the lowest point of the foot (vectorised): the
        bottom of the foot sphere, or of the lower of the heel and toe spheres with the ankle
        at zero (the foot at right angles to the shank)."""
        hip = np.asarray(hip_rad, dtype=float)
        shank = hip - np.asarray(knee_rad, dtype=float)
        ankle = self.thigh.length_m * np.cos(hip) + self.shank.length_m * np.cos(shank)
        f = self.foot
        if f is None:
            out: NDArray[np.float64] = ankle + self.contact.sphere_radius_m
            return out
        (hx, hz), (tx, tz) = f.contact_points()
        # a point (x forward, z up) of the foot frame turns with the shank: it lies
        # -(x sin(shank) + z cos(shank)) below the ankle
        heel = ankle - hx * np.sin(shank) - hz * np.cos(shank)
        toe = ankle - tx * np.sin(shank) - tz * np.cos(shank)
        out = np.maximum(heel, toe) + f.contact_radius_m
        return out

    def initial_pelvis_height_m(self, variation: GaitVariation) -> float:
        """Pelvis height that puts the lowest foot ``clearance_m`` above ground."""
        drops = []
        for side, left in ((0, False), (1, True)):
            hip, _ = self.hip.angle_and_rate(0.0, left, variation)
            drops.append(self.foot_height_below_hip_m(hip, self.initial.knee_rad[side]))
        return max(drops) + self.initial.clearance_m


def with_body_mass(subject: Subject, body_mass_kg: float) -> Subject:
    """``subject`` weighing ``body_mass_kg``: its pelvis (head, arms and trunk) carries what the
    legs (:attr:`Subject.leg_masses_kg`) leave of it.  The one rule by which a walker whose legs
    are not Winter's fractions of the body (a prosthesis's fixed masses) weighs the person
    wearing them; ValueError if the legs alone weigh that much."""
    rest = body_mass_kg
    for m in subject.leg_masses_kg:
        rest -= m
    if not (math.isfinite(rest) and rest > 0):
        raise ValueError(f"a {body_mass_kg:g} kg body leaves {rest:g} kg for the pelvis once its legs "
                         f"({sum(subject.leg_masses_kg):g} kg) are carried")
    return dataclasses.replace(subject, pelvis=dataclasses.replace(subject.pelvis, mass_kg=rest))
