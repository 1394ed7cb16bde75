"""The ``myosuite`` backend: MyoSuite's Open-Source Leg model walking under kneetune's OSL FSM.

The model is the package's own (:mod:`kneetune.sim.myosuite_model` adds a
sagittal carrier and joint position actuators at load time).  Both hips, the
intact knee and the intact ankle follow the recorded gait cycle; the muscles
get zero excitation; the OSL knee and ankle run
:class:`~kneetune.controller.prosthesis_fsm.OslImpedanceController` on the
model's own sensors, read as MyoSuite's OSL task reads them (joint angle and
velocity, load = -F_y of ``r_osl_load``).  The knee's impedance is the one
under test; the ankle keeps MyoSuite's defaults.

The control loop runs at every physics step (the model's 1 ms): the
transition times of the feature code are then exact to a millisecond.
Features come from :func:`kneetune.features.extract_cycles`, the same code
as the other engines; the intact knee is position-driven (no FSM), so a
cycle's intact features are None.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from kneetune.controller.prosthesis_fsm import (
    OSL_DEFAULT_ANKLE,
    OSL_DEFAULT_KNEE,
    OslImpedanceController,
    OslThresholds,
    TransitionRuleName,
)
from kneetune.extras import import_optional
from kneetune.features import GaitCycle, KneeSignals, extract_cycles
from kneetune.impedance import Impedance
from kneetune.phases import FsmThresholds, Phase
from kneetune.sim.myosuite_model import RecordedGait, build_model, sample_gait

#: MyoSuite's fall criterion for its OSL model (pelvis below this height) [m]
FALL_HEIGHT_M = 0.6
#: no prosthetic heel strike for this long is a fall (the cycle is about 1.06 s)
HEEL_STRIKE_TIMEOUT_S = 3.0
#: MyoSuite's gravity for body weight (its controller's)
GRAVITY = 9.81
#: the model's ground is 14 m square: past this forward position the walker is moved back by
#: :data:`GROUND_SHIFT_M` (flat ground: nothing physical changes)
GROUND_EDGE_M = 4.0
GROUND_SHIFT_M = 8.0

#: columns of :attr:`OslTrace.rows`
TRACE_FIELDS: tuple[str, ...] = (
    "t_s", "knee_rad", "knee_rate_rad_per_s", "ankle_rad", "ankle_rate_rad_per_s", "load_n", "phase",
    "knee_torque_nm", "ankle_torque_nm", "pelvis_height_m", "pelvis_forward_m", "intact_knee_rad",
    "intact_foot_force_n", "hip_right_rad", "hip_left_rad",
)


@dataclass(frozen=True)
class OslTrace:
    """One row per control tick (:data:`TRACE_FIELDS`)."""

    rows: NDArray[np.float64]

    def col(self, name: str) -> NDArray[np.float64]:
        return self.rows[:, TRACE_FIELDS.index(name)]

    def prosthetic_signals(self) -> KneeSignals:
        knee_rate = self.col("knee_rate_rad_per_s")
        return KneeSignals(
            t_s=self.col("t_s"), theta_rad=self.col("knee_rad"), rate_rad_per_s=knee_rate,
            smoothed_rate_rad_per_s=knee_rate, phase=self.col("phase").astype(np.int8),
            own_force_n=self.col("load_n"), other_force_n=self.col("intact_foot_force_n"),
        )

    def intact_signals(self) -> KneeSignals:
        """The intact knee is driven, not FSM-controlled: its phase stays STF (no cycles of its own)."""
        z = np.zeros(len(self.rows))
        return KneeSignals(
            t_s=self.col("t_s"), theta_rad=self.col("intact_knee_rad"), rate_rad_per_s=z,
            smoothed_rate_rad_per_s=z, phase=z.astype(np.int8), own_force_n=self.col("intact_foot_force_n"),
            other_force_n=self.col("load_n"),
        )


@dataclass(frozen=True)
class OslWalk:
    """The outcome of one simulation."""

    trace: OslTrace
    cycles: list[GaitCycle]
    fell: bool
    fall_reason: str | None
    wall_s: float
    sim_s: float
    heel_strikes: int


@dataclass
class _State:
    """Everything needed to continue a simulation bit-identically."""

    qpos: NDArray[np.float64]
    qvel: NDArray[np.float64]
    act: NDArray[np.float64]
    ctrl: NDArray[np.float64]
    qacc_warmstart: NDArray[np.float64]
    time_s: float
    phase: int
    t0_s: float  #: gait clock offset: the gait's t = time_s - t0_s
    history: list[tuple[float, ...]] = field(default_factory=list)
    shifted_m: float = 0.0  #: how far the walker has been moved back on the ground so far


class MyoOslWalker:
    """MyoSuite's OSL model walking with kneetune's FSM impedance on the OSL knee and ankle."""

    name = "myosuite"

    def __init__(
        self,
        *,
        gait: RecordedGait | None = None,
        transition_rule: TransitionRuleName = "all",
        ankle: Impedance = OSL_DEFAULT_ANKLE,
        pelvis_pitch_rad: float = 0.0,
        bench: bool = False,
    ) -> None:
        self._mj = import_optional("mujoco", extra=None, needed_for="the myosuite backend")
        self.bench = bench
        self.name = "myosuite-bench" if bench else "myosuite"
        self.model, self.index = build_model(pelvis_pitch_rad=pelvis_pitch_rad, bench=bench)
        self._pelvis_quat = np.zeros(4)
        self._mj.mju_euler2Quat(self._pelvis_quat, [0.0, pelvis_pitch_rad, 0.0], "xyz")
        self.data = self._mj.MjData(self.model)
        self.gait = gait or sample_gait()
        self.body_mass_kg = float(np.sum(self.model.body_mass[1:]) - self.model.body_mass[self._carrier_body()])
        self.thresholds = OslThresholds.for_mass(self.body_mass_kg, gravity_m_per_s2=GRAVITY,
                                                 transition_rule=transition_rule)
        self.ankle = ankle
        self._gear = (float(self.model.actuator_gear[self.index.knee_motor, 0]),
                      float(self.model.actuator_gear[self.index.ankle_motor, 0]))
        self._ctrlrange = (self.model.actuator_ctrlrange[self.index.knee_motor].copy(),
                           self.model.actuator_ctrlrange[self.index.ankle_motor].copy())
        #: the intact foot's touch sensors (heel and toes)
        self._touch = (int(self.model.sensor("l_foot").adr[0]), int(self.model.sensor("l_toes").adr[0]))
        self._intact_knee_qpos = int(self.model.jnt_qposadr[self.model.joint("knee_angle_l").id])

    def _bench_load(self, t_s: float) -> float:
        """On the bench the load cell reads the recorded cycle's load at the hip's clock."""
        return self.gait.load_fraction(t_s) * self.thresholds.body_weight_n

    def _carrier_body(self) -> int:
        return int(self.model.body("kt_carrier").id)

    @property
    def dt_s(self) -> float:
        return float(self.model.opt.timestep)

    # --- state ---------------------------------------------------------------------------------------------

    def initial_state(self) -> _State:
        """The prosthetic heel strike of the recorded cycle: driven joints on the gait, the OSL knee and
        ankle at the recorded angles, the lowest foot on the ground, forward speed the recorded one."""
        mj, m, d, ix, g = self._mj, self.model, self.data, self.index, self.gait
        mj.mj_resetData(m, d)
        q = d.qpos
        q[list(ix.driven_qpos[: len(g.joints)])] = g.angles(0.0)
        q[ix.knee_qpos], q[ix.ankle_qpos] = g.osl_knee_rad, g.osl_ankle_rad
        q[ix.root_qpos + 3: ix.root_qpos + 7] = self._pelvis_quat
        v = d.qvel
        v[:] = 0.0
        if not self.bench:
            mj.mj_kinematics(m, d)
            lowest = min(float(d.site_xpos[s][2]) for s in ix.foot_sites)
            q[ix.vertical_qpos] -= lowest - 0.002
            # the root's free joint follows the carrier (the weld's reference is qpos0)
            q[ix.root_qpos + 2] = 1.0 + q[ix.vertical_qpos]
            v[ix.forward_dof] = g.pelvis_speed_m_per_s
            v[ix.root_dof] = g.pelvis_speed_m_per_s
        v[list(ix.driven_dof[: len(g.joints)])] = g.rates(0.0)
        d.act[:] = 0.0
        d.ctrl[:] = 0.0
        mj.mj_forward(m, d)
        return self._save(Phase.STF, 0.0, [], 0.0)

    def _save(self, phase: int, t0: float, history: list[tuple[float, ...]], shifted_m: float) -> _State:
        d = self.data
        return _State(d.qpos.copy(), d.qvel.copy(), d.act.copy(), d.ctrl.copy(), d.qacc_warmstart.copy(),
                      float(d.time), int(phase), t0, list(history), shifted_m)

    def _load(self, s: _State) -> None:
        d = self.data
        d.qpos[:], d.qvel[:], d.act[:], d.ctrl[:] = s.qpos, s.qvel, s.act, s.ctrl
        d.qacc_warmstart[:] = s.qacc_warmstart
        d.time = s.time_s
        self._mj.mj_forward(self.model, d)

    # --- the loop ------------------------------------------------------------------------------------------

    def run(
        self,
        knee: Impedance = OSL_DEFAULT_KNEE,
        *,
        cycles: int,
        start: _State | None = None,
        t_max_s: float | None = None,
        capture_heel_strike: int = 0,
        schedule: Callable[[int], Impedance | None] | None = None,
        on_step: Callable[[Any], None] | None = None,
    ) -> tuple[OslWalk, _State | None]:
        """Walk until ``cycles`` complete prosthetic cycles, a fall or ``t_max_s`` of simulation; with
        ``capture_heel_strike = n`` stop at the n-th heel strike and return the state there.
        ``schedule(k)``, called at each heel strike after the first with the cycles completed, may
        return the knee impedance from there on; ``on_step(data)`` sees the simulation at every tick."""
        mj, m, d, ix, g = self._mj, self.model, self.data, self.index, self.gait
        st = self.initial_state() if start is None else start
        self._load(st)
        ctrl = OslImpedanceController(knee, self.ankle, self.thresholds, initial_phase=Phase(st.phase))
        rows: list[tuple[float, ...]] = list(st.history)
        t_limit = d.time + (t_max_s if t_max_s is not None else (cycles + 2) * g.period_s * 2.0)
        gk, ga = self._gear
        (klo, khi), (alo, ahi) = self._ctrlrange
        driven = list(ix.driven)
        n_g = len(g.joints)
        driven_g = driven[:n_g]
        muscles = ix.muscles
        sd = d.sensordata
        t_l1, t_l2 = self._touch
        hs = 0
        last_hs = d.time
        fell, reason = False, None
        captured: _State | None = None
        prev = st.phase
        shifted = st.shifted_m
        bench_load = self._bench_load if self.bench else None
        wall0 = time.perf_counter()
        sim0 = d.time
        while True:
            t = float(d.time)
            q, v = d.qpos, d.qvel
            knee_q, knee_v = float(q[ix.knee_qpos]), float(v[ix.knee_dof])
            ankle_q, ankle_v = float(q[ix.ankle_qpos]), float(v[ix.ankle_dof])
            load = bench_load(t - st.t0_s) if bench_load is not None else -float(sd[ix.load_adr])
            pelvis_h = float(d.xpos[ix.root_body][2])
            if not math.isfinite(knee_q + knee_v + ankle_q + ankle_v + load + pelvis_h):
                fell, reason = True, f"non-finite state at t = {t:.3f} s"
                break
            if capture_heel_strike and hs == capture_heel_strike - 1 and prev == 3 and ctrl.rule.leaves(
                    3, knee_q, knee_v, ankle_q, load):  # SWE -> STF reads no ankle
                captured = self._save(3, st.t0_s, rows[-3:], shifted)
                break
            tk, ta = ctrl.update(knee_q, knee_v, ankle_q, ankle_v, load,
                                 transition_ankle_rad=g.osl_ankle(t - st.t0_s) if bench_load is not None else None)
            ph = ctrl.phase_index
            x_root = float(d.xpos[ix.root_body][0])
            rows.append((t, knee_q, knee_v, ankle_q, ankle_v, load, ph, tk, ta, pelvis_h,
                         x_root + shifted, float(q[self._intact_knee_qpos]),
                         float(sd[t_l1] + sd[t_l2]), float(q[ix.driven_qpos[0]]), float(q[ix.driven_qpos[3]])))
            if ph == 0 and prev == 3:
                hs += 1
                last_hs = t
                if schedule is not None:
                    new = schedule(hs - 1)
                    if new is not None:
                        ctrl.set_knee_impedance(new)
            prev = ph
            if hs > cycles:
                break
            if not self.bench and x_root > GROUND_EDGE_M:
                q[ix.forward_qpos] -= GROUND_SHIFT_M
                q[ix.root_qpos] -= GROUND_SHIFT_M
                shifted += GROUND_SHIFT_M
                mj.mj_forward(m, d)
            if pelvis_h < FALL_HEIGHT_M:
                fell, reason = True, f"pelvis at {pelvis_h:.3f} m below {FALL_HEIGHT_M:.2f} m at t = {t:.3f} s"
                break
            if t - last_hs > HEEL_STRIKE_TIMEOUT_S:
                fell, reason = True, f"no prosthetic heel strike for {HEEL_STRIKE_TIMEOUT_S:.1f} s (t = {t:.3f} s)"
                break
            if t >= t_limit:
                fell, reason = True, f"only {max(hs - 1, 0)} of {cycles} gait cycles within {t - sim0:.2f} s"
                break
            d.ctrl[ix.knee_motor] = min(max(tk / gk, klo), khi)
            d.ctrl[ix.ankle_motor] = min(max(ta / ga, alo), ahi)
            d.ctrl[muscles] = 0.0
            d.ctrl[driven_g] = g.angles(t - st.t0_s)
            if on_step is not None:
                on_step(d)
            mj.mj_step(m, d)
        wall = time.perf_counter() - wall0
        trace = OslTrace(np.array(rows, dtype=float).reshape(-1, len(TRACE_FIELDS)))
        cycles_out = []
        if captured is None and len(rows) > 2:
            cycles_out = extract_cycles(trace.prosthetic_signals(), trace.intact_signals(), FsmThresholds())
        return OslWalk(trace, cycles_out[:cycles], fell, reason, wall, float(d.time) - sim0, hs), captured
