"""MJCF of the footed walker (a :class:`~kneetune.subjects.Subject` with a
:class:`~kneetune.subjects.foot.FootModel`).

The frame and the hip and knee conventions are those of :mod:`kneetune.sim.mjcf`
(x forward, z up, hinges about -y for hip flexion, +y for knee flexion), and
the joint, actuator and sensor names the point-footed walker's, so that
:class:`~kneetune.sim.mujoco_backend.MujocoPhysics` addresses both alike.  Each
shank carries an ankle hinge about -y (dorsiflexion positive) and a foot with
two contact spheres, heel and metatarsal heads; a box site around the sole
carries the foot's touch sensor (the sum of both spheres' normal forces).
Actuators, in control order: both hip servos, both knee motors (as the
point-footed walker), then both ankle motors (``ctrl[4]`` right, ``ctrl[5]``
left, dorsiflexion positive).  The four sphere-floor contacts are explicit
``<pair>``s (no broadphase), island discovery off.
"""

from __future__ import annotations

from kneetune.subjects.foot import Body, FootModel
from kneetune.subjects.model import Subject

_OFF_AXIS_INERTIA = 1e-4


def _f(v: float) -> str:
    return f"{v:.9g}"


def _inertial(b: Body) -> str:
    i = _f(b.inertia_kg_m2)
    return (f'<inertial pos="{_f(b.com_x_m)} 0 {_f(b.com_z_m)}" mass="{_f(b.mass_kg)}" '
            f'diaginertia="{i} {i} {_f(_OFF_AXIS_INERTIA)}"/>')


def _leg(subject: Subject, foot: FootModel, side: str, y: float, prosthetic: bool) -> str:
    th, sh = subject.thigh.length_m, subject.shank.length_m
    shank = (foot.prosthetic_shank if prosthetic else None) or foot.shank
    foot_body = (foot.prosthetic_foot if prosthetic else None) or foot.foot
    lo, hi = subject.knee_range_rad
    alo, ahi = foot.ankle_range_rad
    (hx, hz), (tx, tz) = foot.contact_points()
    r = foot.contact_radius_m
    half_x = 0.5 * (tx - hx) + 1.5 * r
    return f"""
      <body name="{side}_thigh" pos="0 {_f(y)} 0">
        <joint name="{side}_hip" type="hinge" axis="0 -1 0"/>
        {_inertial(foot.thigh)}
        <body name="{side}_shank" pos="0 0 {_f(-th)}">
          <joint name="{side}_knee" type="hinge" axis="0 1 0" limited="true" range="{_f(lo)} {_f(hi)}"/>
          {_inertial(shank)}
          <body name="{side}_foot" pos="0 0 {_f(-sh)}">
            <joint name="{side}_ankle" type="hinge" axis="0 -1 0" limited="true" range="{_f(alo)} {_f(ahi)}"/>
            {_inertial(foot_body)}
            <geom name="{side}_heel" type="sphere" size="{_f(r)}" pos="{_f(hx)} 0 {_f(hz)}"
                  mass="0" contype="0" conaffinity="0" condim="3"/>
            <geom name="{side}_toe" type="sphere" size="{_f(r)}" pos="{_f(tx)} 0 {_f(tz)}"
                  mass="0" contype="0" conaffinity="0" condim="3"/>
            <site name="{side}_foot_site" type="box" size="{_f(half_x)} {_f(3 * r)} {_f(1.5 * r)}"
                  pos="{_f(0.5 * (hx + tx))} 0 {_f(hz)}"/>
          </body>
        </body>
      </body>"""


def build_foot_mjcf(subject: Subject) -> str:
    """The MJCF text of a footed ``subject``'s walker."""
    foot = subject.foot
    if foot is None:
        raise ValueError(f"subject {subject.name!r} has no feet (build it with kneetune.sim.mjcf.build_mjcf)")
    c = subject.contact
    servo = subject.hip_servo
    w = subject.hip_half_width_m
    pel = subject.pelvis
    pel_i = _f(pel.inertia_kg_m2)
    solref = " ".join(_f(v) for v in c.mujoco_solref)
    solimp = " ".join(_f(v) for v in c.mujoco_solimp)
    friction = f"{_f(c.friction)} {_f(c.friction)} 0.005 0.0001 0.0001"
    pairs = "\n".join(
        f'    <pair geom1="floor" geom2="{side}_{part}" condim="3" friction="{friction}" '
        f'solref="{solref}" solimp="{solimp}"/>'
        for side in ("r", "l") for part in ("heel", "toe")
    )
    gear = _f(1.0)
    return f"""<mujoco model="kneetune-{subject.name}">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{subject.mujoco_dt_s:.12g}" gravity="0 0 -9.80665" integrator="{subject.mujoco_integrator}"
          cone="{foot.mujoco_cone}" impratio="{_f(foot.mujoco_impratio)}">
    <flag island="disable"/>
  </option>
  <worldbody>
    <geom name="floor" type="plane" size="500 2 0.1" contype="0" conaffinity="0" condim="3"/>
    <body name="pelvis" pos="0 0 0">
      <joint name="pelvis_tx" type="slide" axis="1 0 0"/>
      <joint name="pelvis_ty" type="slide" axis="0 0 1"/>
      <inertial pos="0 0 0" mass="{_f(pel.mass_kg)}" diaginertia="{pel_i} {pel_i} {pel_i}"/>
      {_leg(subject, foot, "r", -w, prosthetic=True)}
      {_leg(subject, foot, "l", w, prosthetic=False)}
    </body>
  </worldbody>
  <contact>
{pairs}
  </contact>
  <actuator>
    <position name="r_hip_servo" joint="r_hip" kp="{_f(servo.kp_nm_per_rad)}" kv="{_f(servo.kv_nms_per_rad)}"/>
    <position name="l_hip_servo" joint="l_hip" kp="{_f(servo.kp_nm_per_rad)}" kv="{_f(servo.kv_nms_per_rad)}"/>
    <motor name="r_knee_motor" joint="r_knee" gear="{gear}"/>
    <motor name="l_knee_motor" joint="l_knee" gear="{gear}"/>
    <motor name="r_ankle_motor" joint="r_ankle" gear="{gear}"/>
    <motor name="l_ankle_motor" joint="l_ankle" gear="{gear}"/>
  </actuator>
  <sensor>
    <touch name="r_foot_touch" site="r_foot_site"/>
    <touch name="l_foot_touch" site="l_foot_site"/>
  </sensor>
</mujoco>
"""
