"""MuJoCo backend: the subject's walker built from generated MJCF (:mod:`kneetune.sim.mjcf`).

Hips: position servos ``kp (q_ref - q) + kv (qdot_ref - qdot)`` (written as a
MuJoCo position actuator with control ``q_ref + (kv / kp) qdot_ref``), the
reference updated at every physics step.  Knees: torque motors, held
constant over a control tick.  Foot forces: touch sensors on the foot
spheres (normal force, N), averaged over the physics steps of the control
tick, as a load cell's anti-alias filter would (the stiff contact chatters
at the physics rate, so a single sample would flicker).

Snapshots (:meth:`MujocoPhysics.snapshot`) hold MuJoCo's
``mjSTATE_INTEGRATION`` state (time, qpos, qvel, act, history, the solver's
warm start, controls, applied forces, ...: everything ``mj_step`` reads;
``mjSTATE_FULLPHYSICS`` lacks the warm start, and without it the next steps
differ in the last bits) plus the backend's physics-step counter and the
tick-averaged foot forces, so a restored simulation continues bit-identically.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np
from numpy.typing import NDArray

from kneetune.sim.mjcf import build_mjcf
from kneetune.sim.physics import Observation
from kneetune.subjects.model import Subject
from kneetune.subjects.variation import GaitVariation

_CHUNK_S = 2.0
_BADQACC = int(mujoco.mjtWarning.mjWARN_BADQACC)
_NAN = float("nan")
_STATE_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION


@dataclass(frozen=True, eq=False)
class MujocoSnapshot:
    """A saved MuJoCo simulation (see the module docstring)."""

    t_s: float
    variation: GaitVariation
    state: NDArray[np.float64] = field(repr=False)  #: ``mj_getState(..., mjSTATE_INTEGRATION)`` (read-only)
    step: int  #: physics steps taken since reset
    foot_force_n: tuple[float, float]  #: tick-averaged touch sensors (right, left)
    model_xml: str = field(repr=False)  #: the MJCF of the model it belongs to
    backend: str = "mujoco"


def _quiet_warning(message: str) -> None:
    """MuJoCo's warnings go to stderr by default; divergence is detected from
    ``MjData.warning`` instead and reported as a fall by the runner."""
    del message


# Process-wide MuJoCo hook (the only one kneetune installs): keep stderr clean
# for `--json` output.  Divergence is still detected, see `advance`.
mujoco.set_mju_user_warning(_quiet_warning)


class MujocoPhysics:
    """:class:`~kneetune.sim.physics.Physics` on MuJoCo."""

    name = "mujoco"

    def __init__(self, subject: Subject) -> None:
        self._subject = subject
        self.xml = build_mjcf(subject)
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self.data = mujoco.MjData(self.model)
        m = self.model
        jid = {n: m.joint(n).id for n in ("pelvis_tx", "pelvis_ty", "r_hip", "l_hip", "r_knee", "l_knee")}
        self._qadr = {n: int(m.jnt_qposadr[j]) for n, j in jid.items()}
        self._vadr = {n: int(m.jnt_dofadr[j]) for n, j in jid.items()}
        self._touch = (int(m.sensor("r_foot_touch").adr[0]), int(m.sensor("l_foot_touch").adr[0]))
        q, v = self._qadr, self._vadr
        # observation layout: right knee, left knee, pelvis height, right hip, left hip
        self._iq = (q["r_knee"], q["l_knee"], q["pelvis_ty"], q["r_hip"], q["l_hip"])
        self._iv = (v["r_knee"], v["l_knee"])
        self._dt = float(m.opt.timestep)
        self._ff = subject.hip_servo.kv_nms_per_rad / subject.hip_servo.kp_nm_per_rad
        self._variation = GaitVariation()
        #: servo control per physics step: q_ref + (kv / kp) qdot_ref, both hips; rows
        #: rows [_ref_from, _ref_len) of _ref_buf are valid, indexed by physics step (the compiled
        #: loop reads the buffer); rows before _ref_from are never read: both loops read from the
        #: current step on, and a restore to an earlier step fills them first
        self._ref_buf = np.empty((0, 2))
        self._ref_from = 0
        self._ref_len = 0
        #: the same rows as Python floats from _ref_from on, filled on demand (the Python loop's fast path)
        self._hip_ref: list[list[float]] = []
        self._step = 0
        self._force = (0.0, 0.0)

    def _clear_hip_reference(self, from_step: int = 0) -> None:
        """Forget the hip reference; the next rows start at physics step ``from_step``."""
        self._ref_from = from_step
        self._ref_len = from_step
        self._hip_ref = []

    def _extend_hip_reference(self, n_steps: int) -> None:
        """Append ``n_steps`` rows to the hip reference.  Every row is a function of
        its step alone; the chunks are those of the loop that asked for them, the
        Python loop's and the compiled loop's the same (``advance``)."""
        s = self._subject
        start = self._ref_len
        t = (np.arange(start, start + n_steps) * self._dt).astype(float)
        cols = []
        for left in (False, True):
            q, qd = s.hip.angles_and_rates(t, left, self._variation)
            cols.append(q + self._ff * qd)
        chunk = np.stack(cols, axis=1)
        end = start + n_steps
        if end > len(self._ref_buf):
            grown = np.empty((max(end, 2 * len(self._ref_buf)), 2))
            grown[self._ref_from:start] = self._ref_buf[self._ref_from:start]
            self._ref_buf = grown
        self._ref_buf[start:end] = chunk
        self._ref_len = end

    def _hip_reference_list(self) -> list[list[float]]:
        ref = self._hip_ref
        have = self._ref_from + len(ref)
        if have < self._ref_len:
            ref.extend(self._ref_buf[have:self._ref_len].tolist())
        return ref

    def reset(self, variation: GaitVariation) -> Observation:
        s = self._subject
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        if variation != self._variation or self._ref_len == 0 or self._ref_from > 0:
            self._variation = variation
            self._clear_hip_reference()
            self._extend_hip_reference(int(_CHUNK_S / self._dt) * 2)
        q, v = self._qadr, self._vadr
        d.qpos[q["pelvis_tx"]] = 0.0
        d.qpos[q["pelvis_ty"]] = s.initial_pelvis_height_m(variation)
        d.qvel[v["pelvis_tx"]] = s.initial.forward_speed_m_per_s * variation.speed_scale
        d.qvel[v["pelvis_ty"]] = s.initial.vertical_speed_m_per_s
        for side, left, name in ((0, False, "r"), (1, True, "l")):
            hip, hip_rate = s.hip.angle_and_rate(0.0, left, variation)
            d.qpos[q[f"{name}_hip"]] = hip
            d.qvel[v[f"{name}_hip"]] = hip_rate
            d.qpos[q[f"{name}_knee"]] = s.initial.knee_rad[side]
            d.qvel[v[f"{name}_knee"]] = s.initial.knee_rate_rad_per_s[side]
        d.ctrl[:] = 0.0
        self._step = 0
        mujoco.mj_forward(m, d)
        self._force = (float(d.sensordata[self._touch[0]]), float(d.sensordata[self._touch[1]]))
        return self._observe()

    def snapshot(self) -> MujocoSnapshot:
        m, d = self.model, self.data
        state = np.empty(mujoco.mj_stateSize(m, _STATE_SPEC))
        mujoco.mj_getState(m, d, state, _STATE_SPEC)
        state.setflags(write=False)
        return MujocoSnapshot(
            t_s=float(d.time), variation=self._variation, state=state, step=self._step,
            foot_force_n=self._force, model_xml=self.xml,
        )

    def restore(self, snapshot: object) -> Observation:
        if not isinstance(snapshot, MujocoSnapshot) or snapshot.model_xml != self.xml:
            raise ValueError("a MuJoCo snapshot can only be restored on a model of the same subject")
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)  # clears warnings and everything outside the state
        if snapshot.variation != self._variation or self._ref_len == 0 or snapshot.step < self._ref_from:
            # only the rows from the snapshot's step on: a walk that changes its pace every cycle
            # restores at ever later steps, and filling the rows from step 0 made each restore
            # cost as much as the whole walk so far
            self._variation = snapshot.variation
            self._clear_hip_reference(snapshot.step)
            self._extend_hip_reference(int(_CHUNK_S / self._dt) * 2)
        mujoco.mj_setState(m, d, snapshot.state, _STATE_SPEC)
        self._step = snapshot.step
        self._force = snapshot.foot_force_n
        return self._observe()

    def _observe(self) -> Observation:
        d = self.data
        qpos = d.qpos.tolist()
        qvel = d.qvel.tolist()
        iq, iv = self._iq, self._iv
        return Observation(
            d.time,
            qpos[iq[0]], qvel[iv[0]], qpos[iq[1]], qvel[iv[1]],
            self._force[0], self._force[1],
            qpos[iq[2]], qpos[iq[3]], qpos[iq[4]],
        )

    def advance(self, t_next_s: float, knee_torque_right_nm: float, knee_torque_left_nm: float) -> Observation:
        m, d = self.model, self.data
        ctrl = d.ctrl
        ctrl[2] = knee_torque_right_nm
        ctrl[3] = knee_torque_left_nm
        n = max(0, int(round(t_next_s / self._dt)) - self._step)
        if self._step + n >= self._ref_len:
            self._extend_hip_reference(self.reference_chunk(n))
        ref = self._hip_reference_list()
        base = self._ref_from
        step = mujoco.mj_step
        sd = d.sensordata
        ir, il = self._touch
        fr = fl = 0.0
        for k in range(self._step - base, self._step - base + n):
            ctrl[0:2] = ref[k]
            step(m, d)
            fr += sd[ir]
            fl += sd[il]
        self._step += n
        if d.warning[_BADQACC].number:
            # MuJoCo resets the state itself after a bad acceleration: report
            # the divergence instead of the silently reset walker.
            return self._diverged()
        if n:
            self._force = (float(fr) / n, float(fl) / n)
        return self._observe()

    # -- what the compiled loop (kneetune.sim.compiled) steps and hands back --

    def reference_chunk(self, n_steps: int) -> int:
        """How many hip-reference rows to append when a tick of ``n_steps`` physics
        steps would run past the end (the same rule for both loops)."""
        return int(_CHUNK_S / self._dt) + n_steps

    def extend_hip_reference(self, n_steps: int) -> None:
        self._extend_hip_reference(n_steps)

    def hip_reference(self) -> tuple[NDArray[np.float64], int]:
        """The hip-reference buffer (rows: physics steps; columns: right, left) and
        the end of its valid rows (valid from the current step on; the rows of the steps
        before a restore may be unfilled).  Extending may replace the buffer."""
        return self._ref_buf, self._ref_len

    @property
    def reference_start(self) -> int:
        """The first physics step whose hip-reference row is filled (0 unless a restore changed the pace)."""
        return self._ref_from

    @property
    def step_count(self) -> int:
        """Physics steps since the last reset (the row of the hip reference to use next)."""
        return self._step

    @property
    def tick_force_n(self) -> tuple[float, float]:
        """The last tick's averaged touch-sensor forces (right, left) [N]."""
        return self._force

    def set_loop_state(self, step: int, tick_force_n: tuple[float, float]) -> None:
        """Take over the counters of a loop that stepped ``data`` itself."""
        self._step = int(step)
        self._force = (float(tick_force_n[0]), float(tick_force_n[1]))

    @property
    def observation_index(self) -> tuple[tuple[int, ...], tuple[int, ...], tuple[int, int]]:
        """Addresses of the observation: qpos of (right knee, left knee, pelvis height,
        right hip, left hip), qvel of (right knee, left knee), sensordata of the
        touch sensors (right, left)."""
        return self._iq, self._iv, self._touch

    def _diverged(self) -> Observation:
        return Observation(float(self.data.time), _NAN, _NAN, _NAN, _NAN, _NAN, _NAN, _NAN, _NAN, _NAN)

    def close(self) -> None:
        pass
