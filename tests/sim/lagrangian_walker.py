"""An independent rigid-body model of the walker in free flight: the reference of the OpenSim test.

``tests/sim/test_opensim_backend.py::test_airborne_knee_dynamics_match_a_rigid_body_reference``
compares OpenSim's knee angles of the airborne walker (3 m above the ground, zero knee torque,
hips prescribed) against numbers from this model.  It shares no code with either engine: it is
written from the walker's description (the seed walker facts, /work/shared/reference, and the
``Subject``'s segments), with its own equations of motion.

The chain (planar, x forward, y up, gravity -9.80665 m/s^2): the pelvis translates freely
(``Pelvis_rz`` locked at 0, so the trunk stays upright), each thigh hangs from the pelvis origin
on its hip (prescribed angle ``h(t)``, positive swinging forward), each shank from the thigh's
distal end on its knee (``k``, OpenSim's sign: negative in flexion).  Segments are uniform rods:
COM at mid-length, ``I = m L^2 / 12`` about z.  A segment at absolute angle ``phi`` points along
``(sin phi, -cos phi)``; the thigh's angle is ``h``, the shank's ``h + k``.  The knees stay far
from their stops in the 0.2 s compared (13-89 deg of flexion), so the stops exert nothing.

Equations of motion, in d'Alembert's form of Lagrange's equations: with ``q = (x, y, hR, kR, hL,
kL)``, each COM's position ``p_i(q)`` and angle ``phi_i(q)``, its Jacobians ``J_i = dp_i/dq``
(central differences) and its velocity-product acceleration ``q'^T (d2 p_i / dq2) q'`` (a second
central difference along ``q'``),

    sum_i  J_i^T m_i (J_i q'' + q'^T H_i q') + Jw_i^T I_i Jw_i q'' = sum_i J_i^T m_i g,

i.e. ``M(q) q'' = Q(q, q')`` with the numerical mass matrix ``M``.  The hips' accelerations are
known (the prescribed trajectory, differentiated numerically), so the free part solves
``M_ff q''_f = Q_f - M_fp q''_p`` for ``(x, y, kR, kL)``.  Classical RK4 at 1/3000 s.

Run ``python -m tests.sim.lagrangian_walker`` to print the table the test holds.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numpy.typing import NDArray

from kneetune.subjects import Subject, make_subject
from kneetune.subjects.variation import NOMINAL_GAIT

Array = NDArray[np.float64]
GRAVITY = 9.80665
FREE = [0, 1, 3, 5]  #: x, y, right knee, left knee
HIPS = [2, 4]  #: right hip, left hip (prescribed)
TICKS = (10, 30, 60)  #: control ticks (300 Hz) at which the test compares
#: knee flexion [deg] (right, left) at TICKS, as printed by this module (rounded to 0.001 deg)
REFERENCE_DEG = ((13.123, 19.781), (21.517, 44.843), (27.358, 89.225))


def airborne(subject: Subject) -> Subject:
    """The subject started 3 m above the ground (as in the OpenSim test)."""
    return dataclasses.replace(subject, initial=dataclasses.replace(subject.initial, clearance_m=3.0))


class FlyingWalker:
    def __init__(self, subject: Subject) -> None:
        self.s = subject
        self.lt, self.ls = subject.thigh.length_m, subject.shank.length_m
        mp, mt, ms = subject.pelvis.mass_kg, subject.thigh.mass_kg, subject.shank.mass_kg
        # bodies: pelvis, right thigh, right shank, left thigh, left shank
        self.m = np.array([mp, mt, ms, mt, ms])
        self.inertia = np.array([0.0, mt * self.lt**2 / 12, ms * self.ls**2 / 12, mt * self.lt**2 / 12,
                                 ms * self.ls**2 / 12])  # the pelvis does not rotate
        # each body's angle is a fixed linear map of q
        self.jw = np.zeros((5, 6))
        self.jw[1, 2] = self.jw[2, 2] = self.jw[2, 3] = 1.0
        self.jw[3, 4] = self.jw[4, 4] = self.jw[4, 5] = 1.0

    def positions(self, q: Array) -> Array:
        """COM positions (5 x 2)."""
        x, y, hr, kr, hl, kl = q
        out = np.empty((5, 2))
        out[0] = (x, y)
        for b, h, k in ((1, hr, kr), (3, hl, kl)):
            thigh = np.array([math.sin(h), -math.cos(h)])
            shank = np.array([math.sin(h + k), -math.cos(h + k)])
            out[b] = (x, y) + 0.5 * self.lt * thigh
            out[b + 1] = (x, y) + self.lt * thigh + 0.5 * self.ls * shank
        return out

    def jacobians(self, q: Array, h: float = 1e-6) -> Array:
        """dp_i/dq (5 x 2 x 6) by central differences."""
        jac = np.empty((5, 2, 6))
        for j in range(6):
            e = np.zeros(6)
            e[j] = h
            jac[:, :, j] = (self.positions(q + e) - self.positions(q - e)) / (2 * h)
        return jac

    def velocity_products(self, q: Array, qd: Array, h: float = 1e-4) -> Array:
        """q'^T (d2 p_i / dq2) q' (5 x 2): the second derivative of p_i(q + e q') in e."""
        return (self.positions(q + h * qd) - 2 * self.positions(q) + self.positions(q - h * qd)) / (h * h)

    def accelerations(self, q: Array, qd: Array, qdd_hips: Array) -> Array:
        jac = self.jacobians(q)
        mass = np.einsum("i,iaj,iak->jk", self.m, jac, jac) + np.einsum("i,ij,ik->jk", self.inertia, self.jw,
                                                                        self.jw)
        gravity = np.zeros((5, 2))
        gravity[:, 1] = -GRAVITY * self.m
        rhs = np.einsum("iaj,ia->j", jac, gravity - self.m[:, None] * self.velocity_products(q, qd))
        qdd = np.zeros(6)
        qdd[HIPS] = qdd_hips
        m_ff = mass[np.ix_(FREE, FREE)]
        qdd[FREE] = np.linalg.solve(m_ff, rhs[FREE] - mass[np.ix_(FREE, HIPS)] @ qdd_hips)
        return qdd

    def hips(self, t: float) -> tuple[Array, Array, Array]:
        """Prescribed hip angles, rates and accelerations (right, left) at ``t``."""
        hip, h = self.s.hip, 1e-6
        q, qd, qdd = np.empty(2), np.empty(2), np.empty(2)
        for i, left in enumerate((False, True)):
            q[i], qd[i] = hip.angle_and_rate(t, left, NOMINAL_GAIT)
            qdd[i] = (hip.angle_and_rate(t + h, left, NOMINAL_GAIT)[1]
                      - hip.angle_and_rate(t - h, left, NOMINAL_GAIT)[1]) / (2 * h)
        return q, qd, qdd

    def initial(self) -> tuple[Array, Array]:
        s = self.s
        (hr, hl), (hrd, hld), _ = self.hips(0.0)
        q = np.array([0.0, s.initial_pelvis_height_m(NOMINAL_GAIT), hr, -s.initial.knee_rad[0], hl,
                      -s.initial.knee_rad[1]])
        qd = np.array([s.initial.forward_speed_m_per_s * NOMINAL_GAIT.speed_scale, s.initial.vertical_speed_m_per_s,
                       hrd, -s.initial.knee_rate_rad_per_s[0], hld, -s.initial.knee_rate_rad_per_s[1]])
        return q, qd

    def simulate(self, t_end_s: float, dt_s: float = 1.0 / 3000.0) -> tuple[Array, Array]:
        """RK4 on the free coordinates (x, y, knees and their rates); the hips on their trajectory.
        Returns (times, states: q per step)."""
        q, qd = self.initial()
        z = np.concatenate([q[FREE], qd[FREE]])

        def full(t: float, z: Array) -> tuple[Array, Array, Array]:
            hq, hqd, hqdd = self.hips(t)
            q = np.empty(6)
            qd = np.empty(6)
            q[FREE], qd[FREE] = z[:4], z[4:]
            q[HIPS], qd[HIPS] = hq, hqd
            return q, qd, hqdd

        def f(t: float, z: Array) -> Array:
            q, qd, hqdd = full(t, z)
            return np.concatenate([qd[FREE], self.accelerations(q, qd, hqdd)[FREE]])

        n = int(round(t_end_s / dt_s))
        times, states = [0.0], [full(0.0, z)[0]]
        t = 0.0
        for i in range(n):
            k1 = f(t, z)
            k2 = f(t + dt_s / 2, z + dt_s / 2 * k1)
            k3 = f(t + dt_s / 2, z + dt_s / 2 * k2)
            k4 = f(t + dt_s, z + dt_s * k3)
            z = z + dt_s / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            t = (i + 1) * dt_s
            times.append(t)
            states.append(full(t, z)[0])
        return np.array(times), np.array(states)


def knee_flexion_deg_at_ticks(subject: Subject | None = None, ticks: tuple[int, ...] = TICKS) -> Array:
    """Knee flexion [deg] (right, left) of the airborne walker at the given 300 Hz ticks."""
    s = airborne(subject or make_subject("tutorial"))
    rate = s.control_rate_hz
    times, states = FlyingWalker(s).simulate(max(ticks) / rate)
    idx = [int(round(k / rate * 3000.0)) for k in ticks]
    assert np.allclose(times[idx], np.array(ticks) / rate)
    return np.degrees(-states[idx][:, [3, 5]])


if __name__ == "__main__":  # pragma: no cover - prints the test's reference table
    table = knee_flexion_deg_at_ticks()
    print("tick  right knee [deg]  left knee [deg]")
    for k, (r, left) in zip(TICKS, table, strict=True):
        print(f"{k:4d}  {r:16.3f}  {left:15.3f}")
