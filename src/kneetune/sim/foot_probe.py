"""What the footed walker's trace does not carry: ankle angles and foot slip, per control tick.

:class:`ProbedFootPhysics` is :class:`~kneetune.sim.mujoco_foot.MujocoFootPhysics`
that records, after every control tick, both ankle angles and, for each of the
four contact spheres, whether it touches the floor and the forward velocity
of its lowest material point (the sphere centre's velocity plus the foot's
rotation times the radius).  Integrated over a contact interval, that
velocity is the slip of the foot at that contact: a sphere that rolls or
pivots without slipping has a lowest material point at rest.  It runs the
Python control loop (one observation per tick is needed).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from kneetune.sim.mujoco_foot import MujocoFootPhysics
from kneetune.sim.physics import Observation
from kneetune.subjects.model import Subject
from kneetune.subjects.variation import GaitVariation

SPHERES: tuple[str, ...] = ("r_heel", "r_toe", "l_heel", "l_toe")


@dataclass(frozen=True)
class FootRecord:
    t_s: NDArray[np.float64]  #: (n,)
    ankle_rad: NDArray[np.float64]  #: (n, 2) right, left (dorsiflexion positive)
    touching: NDArray[np.bool_]  #: (n, 4) per sphere of :data:`SPHERES`
    slip_velocity_m_per_s: NDArray[np.float64]  #: (n, 4)

    def slips_m(self, t_from_s: float = 0.0) -> NDArray[np.float64]:
        """The net slip [m] of every contact interval (of any sphere) that starts at or after
        ``t_from_s`` and ends before the record does."""
        dt = np.diff(self.t_s, prepend=self.t_s[0])
        out: list[float] = []
        for j in range(len(SPHERES)):
            on = self.touching[:, j]
            start = -1
            for i in range(1, len(on)):
                if on[i] and not on[i - 1]:
                    start = i
                elif not on[i] and on[i - 1] and start >= 0:
                    if self.t_s[start] >= t_from_s:
                        out.append(float(np.sum(self.slip_velocity_m_per_s[start:i, j] * dt[start:i])))
                    start = -1
        slips: NDArray[np.float64] = np.abs(np.array(out, dtype=float))
        return slips


class ProbedFootPhysics(MujocoFootPhysics):
    """:class:`MujocoFootPhysics` that records a :class:`FootRecord` (Python loop only)."""

    compiled_loop = False

    def __init__(self, subject: Subject) -> None:
        super().__init__(subject)
        m = self.model
        self._gid = [int(m.geom(n).id) for n in SPHERES]
        foot = subject.foot
        assert foot is not None
        self._radius = foot.contact_radius_m
        self._vel = np.zeros(6)
        self._rows: list[tuple[float, ...]] = []

    def reset(self, variation: GaitVariation) -> Observation:
        obs = super().reset(variation)
        self._rows = []
        self._record()
        return obs

    def _record(self) -> None:
        m, d = self.model, self.data
        row = [float(d.time), float(d.qpos[self._aq[0]]), float(d.qpos[self._aq[1]])]
        touch, slip = [], []
        for g in self._gid:
            mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_GEOM, g, self._vel, 0)
            # world frame: rotation (x, y, z) then translation; the lowest point is -r z from the centre
            slip.append(float(self._vel[3] - self._radius * self._vel[1]))
            touch.append(1.0 if d.geom_xpos[g][2] - self._radius <= 0.0 else 0.0)
        self._rows.append((*row, *touch, *slip))

    def advance(self, t_next_s: float, knee_torque_right_nm: float, knee_torque_left_nm: float) -> Observation:
        obs = super().advance(t_next_s, knee_torque_right_nm, knee_torque_left_nm)
        self._record()
        return obs

    def record(self) -> FootRecord:
        a = np.array(self._rows, dtype=float).reshape(-1, 11)
        return FootRecord(t_s=a[:, 0], ankle_rad=a[:, 1:3], touching=a[:, 3:7] > 0.5,
                          slip_velocity_m_per_s=a[:, 7:11])
