"""MuJoCo backend of the footed walker: :class:`~kneetune.sim.mujoco_backend.MujocoPhysics`
plus the two ankles' impedance FSMs (:mod:`kneetune.sim.ankle`).

The model is :func:`kneetune.sim.mjcf_foot.build_foot_mjcf`'s.  At every
control tick, before the physics steps of the tick, both ankle controllers
read the ankle angle and rate, the own foot's tick-averaged force and the
knee, and their torques are held over the tick (``ctrl[4]`` right,
``ctrl[5]`` left); the hips and knees run as on the point-footed walker.
The ankle phases are part of the snapshot, so a restored simulation
continues bit-identically.  The compiled loop (:mod:`kneetune.sim.compiled`)
runs the same ankle arithmetic in its kernel (:attr:`MujocoFootPhysics.kernel_ankles`
hands it the ankles' gains, thresholds and addresses and takes their phases
back), with bit-identical traces.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from kneetune.sim import _compiled_kernel as kern
from kneetune.sim.ankle import EARLY_STANCE, EARLY_SWING, AnkleFsm
from kneetune.sim.mujoco_backend import MujocoPhysics, MujocoSnapshot
from kneetune.sim.physics import Observation
from kneetune.subjects.model import Subject
from kneetune.subjects.variation import GaitVariation

GRAVITY_M_PER_S2 = 9.80665


@dataclass(frozen=True, eq=False)
class MujocoFootSnapshot(MujocoSnapshot):
    """A :class:`MujocoSnapshot` with the ankle controllers' phases (right, left)."""

    ankle_phase: tuple[int, int] = (EARLY_STANCE, EARLY_SWING)


class MujocoFootPhysics(MujocoPhysics):
    """:class:`~kneetune.sim.physics.Physics` of the footed walker on MuJoCo."""

    def __init__(self, subject: Subject) -> None:
        foot = subject.foot
        if foot is None:
            raise ValueError(f"subject {subject.name!r} has no feet: use MujocoPhysics")
        super().__init__(subject)
        m = self.model
        self._aq = tuple(int(m.jnt_qposadr[m.joint(f"{s}_ankle").id]) for s in ("r", "l"))
        self._av = tuple(int(m.jnt_dofadr[m.joint(f"{s}_ankle").id]) for s in ("r", "l"))
        q, v = self._qadr, self._vadr
        self._kq = (q["r_knee"], q["l_knee"])
        self._kv = (v["r_knee"], v["l_knee"])
        weight = subject.body_mass_kg * GRAVITY_M_PER_S2
        self._ankles = (
            AnkleFsm(foot.prosthetic_ankle, weight, foot.ankle_max_torque_nm, EARLY_STANCE),
            AnkleFsm(foot.intact_ankle, weight, foot.ankle_max_torque_nm, EARLY_SWING),
        )

    def reset(self, variation: GaitVariation) -> Observation:
        obs = super().reset(variation)
        self._ankles[0].phase, self._ankles[1].phase = EARLY_STANCE, EARLY_SWING
        return obs

    def snapshot(self) -> MujocoFootSnapshot:
        base = super().snapshot()
        return MujocoFootSnapshot(
            t_s=base.t_s, variation=base.variation, state=base.state, step=base.step,
            foot_force_n=base.foot_force_n, model_xml=base.model_xml,
            ankle_phase=(self._ankles[0].phase, self._ankles[1].phase),
        )

    def restore(self, snapshot: object) -> Observation:
        if not isinstance(snapshot, MujocoFootSnapshot):
            raise ValueError("a footed walker restores only its own snapshots")
        obs = super().restore(snapshot)
        self._ankles[0].phase, self._ankles[1].phase = snapshot.ankle_phase
        return obs

    @property
    def kernel_ankles(self) -> MujocoFootPhysics:
        """What the compiled loop calls to run the ankles (:meth:`fill_kernel`, :meth:`take_kernel_state`)."""
        return self

    def fill_kernel(self, gains: Any, ist: Any, par: Any, ipar: Any) -> None:
        """Write the ankles' gains (``gains[2 + k]``), phases, thresholds and addresses
        into the compiled kernel's arrays (layout: :mod:`kneetune.sim._compiled_kernel`)."""
        ipar[kern.Q_ANKLE] = 1
        for k, fsm in enumerate(self._ankles):
            gains[2 + k] = fsm.table
            ist[kern.I_ANKLE + k] = fsm.phase
            par[kern.P_A_PUSH + k] = fsm.push_off_rad
            par[kern.P_A_LOAD_ON + k] = fsm.load_on_n
            par[kern.P_A_LOAD_OFF + k] = fsm.load_off_n
            par[kern.P_A_SW_KNEE + k] = fsm.swing_knee_rad
            par[kern.P_A_SW_RATE + k] = fsm.swing_rate_rad_per_s
            par[kern.P_A_FORCE_ON + k] = fsm.force_on_n
            ipar[kern.Q_AQ + k] = self._aq[k]
            ipar[kern.Q_AV + k] = self._av[k]
        if self._ankles[0].max_torque_nm != self._ankles[1].max_torque_nm:
            raise ValueError("the compiled loop takes one ankle torque bound for both ankles")
        par[kern.P_A_MAX] = self._ankles[0].max_torque_nm

    def take_kernel_state(self, ist: Any) -> None:
        """Take over the ankle phases of a compiled loop that stepped ``data`` itself."""
        self._ankles[0].phase = int(ist[kern.I_ANKLE])
        self._ankles[1].phase = int(ist[kern.I_ANKLE + 1])

    @property
    def ankle_phases(self) -> tuple[int, int]:
        return self._ankles[0].phase, self._ankles[1].phase

    def ankle_state(self) -> tuple[float, float, float, float]:
        """Right and left ankle angle [rad] and rate [rad/s] now."""
        d = self.data
        return (float(d.qpos[self._aq[0]]), float(d.qvel[self._av[0]]),
                float(d.qpos[self._aq[1]]), float(d.qvel[self._av[1]]))

    def advance(self, t_next_s: float, knee_torque_right_nm: float, knee_torque_left_nm: float) -> Observation:
        d = self.data
        qpos, qvel, ctrl = d.qpos, d.qvel, d.ctrl
        for k in (0, 1):
            ctrl[4 + k] = self._ankles[k].update(
                float(qpos[self._aq[k]]), float(qvel[self._av[k]]), self._force[k],
                float(qpos[self._kq[k]]), float(qvel[self._kv[k]]),
            )
        return super().advance(t_next_s, knee_torque_right_nm, knee_torque_left_nm)
