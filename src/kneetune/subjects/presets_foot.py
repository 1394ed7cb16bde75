"""The footed adult walker (ankles and feet, :mod:`kneetune.subjects.foot`).

``adult_foot(mass_kg, height_m)`` is the amputee: the right shank and foot
are the Open-Source Leg's (masses from myo-sim 0.2.3), the left leg is
Winter's; both ankles run the intact ankle FSM (:data:`INTACT_ANKLE`) by
default.  ``prosthetic_ankle="osl"`` runs the OSL's ankle defaults on the
right instead (:data:`kneetune.subjects.foot.OSL_ANKLE`): measured, that
walker falls within the first stance (1.05 s, MuJoCo): the OSL's early-stance
19.9 N m/rad cannot hold a 70 kg walker whose hips follow a clock (ten times
the OSL's gains: a fall after 16 cycles), so it is not the default.
``symmetric=True`` gives both legs the intact segments and the intact ankle
controller: the walker on which a limp (a difference between the two knees
at equal knee impedance) can only come from the dynamics.

Sizes other than the 70 kg, 1.75 m reference scale by dynamic similarity
as :func:`kneetune.subjects.presets.adult_compass` does (stiffness with ``r_m r_l``,
damping with ``r_m r_l^1.5``, times with ``r_l^0.5``); the OSL's masses are
absolute (a device does not scale with its user), its ankle gains scale
like the intact ones.
"""

from __future__ import annotations

import dataclasses
import math

from kneetune.impedance import Impedance, ImpedanceRange
from kneetune.phases import FsmThresholds
from kneetune.subjects.anthropometry import (
    WINTER_HAT,
    WINTER_SHANK,
    WINTER_THIGH,
    adult_drive,
    adult_scale,
)
from kneetune.subjects.foot import (
    OSL_ANKLE,
    OSL_ANKLE_TRANSITIONS,
    WINTER_ANKLE_HEIGHT,
    WINTER_FOOT,
    WINTER_FOOT_GYRATION,
    WINTER_SHANK_COM,
    WINTER_SHANK_GYRATION,
    WINTER_THIGH_COM,
    WINTER_THIGH_GYRATION,
    AnkleController,
    AnkleImpedance,
    AnkleTransitions,
    Body,
    FootModel,
    osl_foot,
    osl_shank,
    winter_segment,
)
from kneetune.subjects.model import ContactModel, Segment, Subject, with_body_mass
from kneetune.subjects.variation import GaitVariation

#: heel and metatarsal-head contacts as fractions of the foot's length, from the ankle
#: (the ankle lies a fifth of the foot's length in front of the heel, the metatarsal heads
#: at about 73 % of it: Winter's Fig. 4.1 and the foot's usual proportions)
HEEL_FRACTION, TOE_FRACTION = -0.20, 0.53
CONTACT_RADIUS_FRACTION = 0.02 / 1.75  #: contact sphere radius / height

#: The intact ankle's impedance FSM at 70 kg, 1.75 m (K N m/rad, B N m s/rad, theta_e rad):
#: stance dorsiflexion stiffness 4.3 N m/rad/kg (human quasi-stiffness in controlled
#: dorsiflexion is of the order of 0.07-0.1 N m/deg/kg), push-off towards 15 deg of
#: plantarflexion in late stance; in swing the foot is held at 4 deg of dorsiflexion, stiffly
#: enough for toe clearance (with 30 N m/rad at 0 deg the toe scuffed right after toe-off).
#: Gains chosen by hand so that the walker walks, not tuned.  The swing hold angle (first 5 deg;
#: the normative adult's swing ankle is near neutral) from a scan of 0-5 deg in steps of 1: knee
#: RMS against the normative curve 5.17, 5.04, 4.98, 4.95, 4.97, 5.02 deg (70 kg, 1.75 m, 100 %
#: pace, cycles 20-60); 3 deg, the best fit, lets one of the bench's perturbed starts fall in its
#: second step (pelvis 0.555 m), 4 deg does not (docs/simulation.md, "Knee RMS: the swing ankle").
INTACT_ANKLE = AnkleImpedance((
    (300.0, 3.0, 0.0),
    (250.0, 3.0, math.radians(-15.0)),
    (120.0, 2.0, math.radians(4.0)),
    (120.0, 2.0, math.radians(4.0)),
))
INTACT_ANKLE_TRANSITIONS = AnkleTransitions(math.radians(6.0), 0.25, 0.15)
#: MuJoCo contact of the heel and toe spheres: time constant 4 ms, damping ratio 1.5 (the
#: point-footed walker's 2 ms, 1.0 bounced the 2-cm spheres off the floor at heel strike)
FOOT_SOLREF = (0.004, 1.5)
#: Both FSMs (knees and ankles) run at 900 Hz, one physics step per tick: at 300 Hz the
#: tick-quantised phase switches left a cycle-to-cycle sd of 0.12-0.17 deg in the peaks and
#: 5-7 mm of slip; at 900 Hz 0.07-0.12 deg and 2-4 mm (a powered prosthesis' controller runs at
#: 0.5-1 kHz: the Open-Source Leg's loop at 1 kHz held 997 Hz, shared/reference/simulation-notes.md).
FOOT_CONTROL_RATE_HZ = 900.0


#: The knee's nominal impedance at 70 kg, 1.75 m (K N m/rad, B N m s/rad, theta_e rad), per phase
#: STF, STE, SWF, SWE; the same on both knees.  Searched under a bound on the commanded knee torque
#: (1.4 N m/kg at every tick of every walk of the cost,
#: :data:`~kneetune.sim.continuous_gait.MAX_KNEE_TORQUE_NM_PER_KG`): the table before it
#: (SWE K 487 N m/rad, B 60.9, theta_e -5.9 deg) commanded 610-680 N m (8.7-9.7 N m/kg) at the start
#: of SWE, four times what a powered knee renders (the Open-Source Leg's 142 N m) and over the leg
#: path's 2 N m/kg cap, so the rendered knee was not the simulated one.  Its SWE K and B x0.15 with
#: theta_e +5 deg (``configs/subjects/adult-foot-search-start.toml``) walk with SWE at 1.26 N m/kg
#: and a knee RMS of 3.9 deg; from there ``kneetune subject search --subject adult-foot-symmetric
#: --cost continuous-paces --start configs/subjects/adult-foot-search-start.toml --generations 14
#: --sigma-log 0.15 --sigma-rad 0.04 --seed 0`` (cost 2540 -> 34.4, under the bound from generation
#: 13), then ``--start configs/subjects/adult-foot-search-stage2.toml`` (that result)
#: ``--generations 7 --sigma-log 0.08 --sigma-rad 0.03 --seed 2``
#: with the cost's two tallest-person walks added (1.95 m at 80 and 120 %: cost 1055 -> 25.7) gave
#: this table but SWE theta_e 7.92 deg: largest torque 1.33 N m/kg over the bench's size x pace
#: walks, jitter <= 0.067 deg on all, knee RMS 5.065 deg.  A scan of SWE theta_e alone (+0, +0.25,
#: +0.375, +0.5, +1, +2 deg: knee RMS 5.065, 4.984, 4.931, 4.886, 4.55, 3.82 deg; of the 15
#: distinct size x pace walks 0, 0, 2, 3, 4, 3 over 0.1 deg jitter) gave +0.25 deg, the one step
#: that meets both (docs/simulation.md, "The knee-torque bound").
FOOT_KNEE_NOMINAL = (
    (67.607, 24.1085, math.radians(16.1187)),  # STF
    (153.541, 52.5362, math.radians(10.9132)),  # STE
    (14.9104, 1.41629, math.radians(48.3498)),  # SWF
    (46.7485, 5.58012, math.radians(8.16548)),  # SWE
)


#: The knees' nominal before the torque bound (same layout): walks like :data:`FOOT_KNEE_NOMINAL`
#: but commands 8.7-9.7 N m/kg at the start of SWE; kept to reproduce the measurements made on it
#: (the FSM's 30-deg swing threshold, docs/simulation.md "The perturbed start that lost 7 cycles").
FOOT_KNEE_NOMINAL_UNBOUNDED = (
    (69.0774, 31.4233, math.radians(15.936)),  # STF
    (132.773, 115.606, math.radians(0.519524)),  # STE
    (18.3111, 1.4636, math.radians(50.221)),  # SWF
    (487.139, 60.8614, math.radians(-5.8819)),  # SWE
)


#: Admissible ranges per phase (K_lo, K_hi, B_lo, B_hi as factors of nominal, theta_e_lo,
#: theta_e_hi as offsets in deg).
#: STF from continuous walks (``kneetune subject ranges --subject adult --continuous --phase STF``,
#: :mod:`kneetune.sim.foot_ranges`: the prosthetic knee changed alone, 40 cycles; no fall, no phase
#: ringing, no phase under 40 ms, no foot scuff, no stance peak over 30 deg, the swing peak in
#: 45-75 deg, the knee torque under the leg's 2 N m/kg cap), not from the episodic cycle's clean
#: window: that window's 8-deg floor on the stance peak dates from the first point-footed walkers,
#: and the footed nominal's stance peak (8.3 deg episodic) sat on it, so the old interval (K x0.7-4,
#: B x0.2-1.1, theta_e -2..+24) stopped a little under nominal.  Measured on ``adult`` and
#: ``adult-foot-symmetric`` (70 kg, 1.75 m): every K x0.1-x5 and theta_e -30..+30 walks cleanly, B
#: x0.1-x3; softening STF changes the continuous stance peak by 1.3 deg at most (9.3 -> 8.0-8.9 on
#: the amputee) and breaks nothing; each edge alone also walks cleanly at the four size corners
#: (50/110 kg x 1.55/1.95 m) at 80 or 120 % pace.  Edges: K x0.1 and B x0.1, the scan's floor; K x4
#: and theta_e -24..+24 rounded inwards from the scan's ends as before (a joint change can still
#: fall: STF K x4 with theta_e +24, or with B x2, buckles the knee in the first steps, as K x4 with
#: theta_e +24 did in the old box; the tuning protocol resets on it); B x2 is the torque-cap edge:
#: at 110 kg, 1.95 m, 120 % pace STF B x2 commands 1.97 N m/kg, x2.5 2.49 (x4 at 70 kg, 1.75 m:
#: 2.39), so B x2 is the largest grid factor under the cap for every person measured
#: (docs/simulation.md, "The admissible STF interval (fifth session)").
#: STE, SWF, SWE: inside the one-parameter clean intervals of ``kneetune subject ranges --subject
#: adult-foot-symmetric`` (MuJoCo, heel-strike start, episodic), rounded inwards: STE K x0.1-x5, B
#: x0.1-x5, theta_e -30..+30; SWF K x0.1-x2, B x0.6-x2.5, theta_e -30..+12; SWE K x0.1-x4, B
#: x0.1-x5, theta_e -30..+30.  The tops of STE B and SWE K are lowered further so that the nominal
#: cycle's torque at the box's edge stays under the leg path's 2 N m/kg cap (STE B x2: its peak,
#: mostly damping, 0.75 -> about 1.5 N m/kg; SWE K x2.5: the spring at the start of SWE about 1.7
#: N m/kg).
FOOT_RANGE = (
    (0.1, 4.0, 0.1, 2.0, -24.0, 24.0),  # STF
    (0.2, 4.0, 0.2, 2.0, -24.0, 24.0),  # STE
    (0.2, 1.75, 0.7, 2.0, -24.0, 9.0),  # SWF
    (0.2, 2.5, 0.2, 4.0, -24.0, 24.0),  # SWE
)

PROSTHETIC_ANKLES: tuple[str, ...] = ("intact", "osl")

#: The knees' FSM thresholds: the papers' except SWF -> SWE, which needs the knee flexed past
#: 30 deg (the papers' 10 deg).  SWF starts at the other foot's heel strike, when the trailing
#: knee (5.7 deg in the limit cycle, flexion stopped) is already extending under STE impedance:
#: with 10 deg, a trailing knee at 11.6 deg after a perturbed start passed SWF -> SWE -> STF in
#: three ticks, the leg swung with stance impedance, its toe scuffed, and each scuff's contact
#: spike rang the other knee's FSM round its ring (7 spurious cycles; docs/simulation.md, "The
#: perturbed start that lost 7 cycles").  30 deg lies between that and the lowest swing peak the
#: search admits (52 deg, :data:`kneetune.sim.continuous_gait.SWF_PEAK_MARGIN_DEG`), and at the
#: nominal the knee passes it long before the swing peak, so the limit cycle is unchanged.
FOOT_FSM = FsmThresholds(swing_flexion_min_rad=math.radians(30.0))



def adult_foot(mass_kg: float = 70.0, height_m: float = 1.75, *, symmetric: bool = False,
               friction: float = 0.8, prosthetic_ankle: str = "intact", name: str = "") -> Subject:
    """The footed anthropometric adult (see the module docstring)."""
    scale = adult_scale(mass_kg, height_m)
    if prosthetic_ankle not in PROSTHETIC_ANKLES:
        raise ValueError(f"prosthetic ankle {prosthetic_ankle!r} is not one of {', '.join(PROSTHETIC_ANKLES)}")
    if not 0.6 <= friction <= 1.0:
        raise ValueError(f"friction {friction:g} is outside the shoe-on-floor range [0.6, 1.0]")
    k_scale, b_scale = scale.stiffness, scale.damping
    lt, ls = WINTER_THIGH[1] * height_m, WINTER_SHANK[1] * height_m
    foot_len = WINTER_FOOT[1] * height_m
    ankle_h = WINTER_ANKLE_HEIGHT * height_m
    m_foot = WINTER_FOOT[0] * mass_kg
    heel_x, toe_x = HEEL_FRACTION * foot_len, TOE_FRACTION * foot_len
    # Winter's foot COM: midway between heel and toe tips, half the ankle height down
    com_x = (HEEL_FRACTION + 0.5) * foot_len
    foot_body = Body(m_foot, com_x, -0.5 * ankle_h, m_foot * (WINTER_FOOT_GYRATION * foot_len) ** 2)
    intact = AnkleController(INTACT_ANKLE.scaled(k_scale, b_scale), INTACT_ANKLE_TRANSITIONS)
    prosthetic = (AnkleController(OSL_ANKLE.scaled(k_scale, b_scale), OSL_ANKLE_TRANSITIONS)
                  if prosthetic_ankle == "osl" and not symmetric else intact)
    foot = FootModel(
        foot=foot_body,
        prosthetic_shank=None if symmetric else osl_shank(ls),
        prosthetic_foot=None if symmetric else osl_foot(),
        shank=winter_segment(WINTER_SHANK[0] * mass_kg, ls, WINTER_SHANK_COM, WINTER_SHANK_GYRATION),
        thigh=winter_segment(WINTER_THIGH[0] * mass_kg, lt, WINTER_THIGH_COM, WINTER_THIGH_GYRATION),
        ankle_height_m=ankle_h,
        heel_x_m=heel_x,
        toe_x_m=toe_x,
        contact_radius_m=CONTACT_RADIUS_FRACTION * height_m,
        intact_ankle=intact,
        prosthetic_ankle=prosthetic,
        ankle_max_torque_nm=168.2 * scale.mass,
    )
    base = Impedance.from_array(FOOT_KNEE_NOMINAL)
    arr = base.to_array()
    arr[:, 0] *= k_scale
    arr[:, 1] *= b_scale
    nominal = Impedance.from_array(arr)
    kind = "symmetric" if symmetric else f"amputee (OSL shank and foot on the right, {prosthetic_ankle} ankle FSM)"
    # Winter's HAT fraction on the pelvis, then the pelvis takes up the difference between the
    # person's mass and the legs' (the OSL's fixed masses differ from Winter's shank and foot)
    return with_body_mass(Subject(
        name=name or ("adult-foot-symmetric" if symmetric else "adult-foot"),
        pelvis=Segment(WINTER_HAT * mass_kg, 0.2),
        thigh=Segment(WINTER_THIGH[0] * mass_kg, lt),
        shank=Segment(WINTER_SHANK[0] * mass_kg, ls),
        hip_half_width_m=0.10,
        **adult_drive(scale),
        nominal_impedance=nominal,
        intact_impedance=nominal,
        impedance_range=ImpedanceRange.relative(nominal, FOOT_RANGE),
        contact=dataclasses.replace(ContactModel(), friction=friction, hc_static_friction=friction,
                                    mujoco_solref=FOOT_SOLREF),
        foot=foot,
        control_rate_hz=FOOT_CONTROL_RATE_HZ,
        fsm=FOOT_FSM,
        description=f"footed adult, {mass_kg:g} kg, {height_m:g} m, {kind}",
    ), mass_kg)


def knee_impedance_at_pace(impedance: Impedance, variation: GaitVariation) -> Impedance:
    """The knees' impedance for a pace: ``impedance`` time-scaled with the hip clock.

    A pace stretches the hip clock's period by ``variation.period_scale`` (``s``); a knee whose
    trajectory is to keep its shape in the stretched time needs its stiffness times ``1 / s^2``
    and its damping times ``1 / s`` (the time scaling of ``I theta'' = -K (theta - theta_e) - B
    theta'``, as the sizes' dynamic similarity scales time with ``r_l^0.5``); the equilibria stay.
    With the tracking experiment's pace rule (period x p^-0.5) that is K x p and B x p^0.5.
    Measured on ``adult-foot-symmetric`` (docs/simulation.md): at the 100 %-pace nominal every
    person fell at 120 % pace (the other foot's heel strike came with the trailing knee near
    10 deg and extending, its FSM ran on through SWF and SWE while the foot was still loaded, the
    leg swung with stance impedance and scuffed);
    time-scaled, every person of the grid walks 60 cycles.  (That fall was measured with the swing
    ankle held at 5 deg; held at 4 deg, :data:`INTACT_ANKLE`, the reference person walks 21 cycles
    at 120 % pace at the 100 %-pace nominal, its knee peaks growing, then falls.)
    Human knee quasi-stiffness in stance also rises with walking speed (Shamaei, Sawicki and
    Dollar, PLoS ONE 8(12) e81841, 2013).
    """
    s = variation.period_scale
    if not (math.isfinite(s) and s > 0):
        raise ValueError(f"period_scale = {s} must be a positive finite number")
    arr = impedance.to_array()
    arr[:, 0] /= s * s
    arr[:, 1] /= s
    return Impedance.from_array(arr)
