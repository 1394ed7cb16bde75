"""The compiled control loop's kernel and its data layout (used by :mod:`kneetune.sim.compiled`).

:func:`build` compiles :func:`loop` with numba (``njit`` with the explicit
:data:`SIGNATURE`, ``nogil``, cached on disk); importing this module needs
no numba.  The layout constants live here, in the kernel's own source
file, because numba's disk cache is keyed on that file: a changed constant
recompiles the kernel.  The arithmetic is that of
:meth:`kneetune.controller.fsm.FsmImpedanceController.update` with
:class:`~kneetune.controller.fsm.TwoFootRule`, of
:meth:`kneetune.sim.mujoco_backend.MujocoPhysics.advance` and of the loop of
:func:`kneetune.sim.runner.run_episode`, operation for operation (no
fast-math), so that the trace rows are bit-identical to the Python loop's.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

# -- return codes of the kernel --
END = 0  #: the tick budget is spent
NONFINITE = 1  #: non-finite observation at the top of a tick
CAPTURED = 2  #: stopped before the capture heel strike's update
DONE = 3  #: the cycles asked for are complete
PELVIS = 4  #: the pelvis is below the fall height
TIMEOUT = 5  #: no prosthetic heel strike within the timeout
SCHEDULE = 6  #: a prosthetic heel strike with a schedule: call it, resume at the stop checks
NEED_REFERENCE = 7  #: extend the hip reference, resume at the physics steps
ROWS_FULL = 8  #: grow the row buffer, resume at the tick's top
BAD_TORQUE = 9  #: a controller computed a non-finite torque (the Python loop raises ValueError)

# -- integer state (ist) --
I_TICK, I_STAGE, I_STEP, I_HS, I_INTACT, I_PREV_R, I_PREV_L, I_NROWS = 0, 1, 2, 3, 4, 5, 6, 7
I_PHASE, I_TRANS = 8, 10  #: two entries each: prosthetic (right), intact (left)
I_PENDING, I_NSTEPS, I_BAD = 12, 13, 14
I_ANKLE = 15  #: two entries: the ankle FSMs' phases (footed walker)
N_ISTATE = 17
# -- float state (fst) --
F_SMOOTH, F_TORQUE, F_NEXT = 0, 2, 4  #: two entries each
F_LAST_HS, F_FORCE = 6, 7  #: F_FORCE: right, left
N_FSTATE = 9
# -- observation (obs) --
O_KNEE_R, O_RATE_R, O_KNEE_L, O_RATE_L, O_F_R, O_F_L, O_PELVIS, O_HIP_R, O_HIP_L = range(9)
N_OBS = 9
# -- float parameters (par) --
P_DT, P_PERIOD, P_DT_PHYS, P_STANCE_MIN, P_SWING_MIN, P_RATE, P_FORCE_ON, P_FORCE_OFF = range(8)
P_FALL, P_TIMEOUT, P_MAX_TORQUE = 8, 9, 10
#: the ankle FSMs' thresholds (two entries each: right, left; kneetune.sim.ankle) and torque bound
P_A_PUSH, P_A_LOAD_ON, P_A_LOAD_OFF, P_A_SW_KNEE, P_A_SW_RATE, P_A_FORCE_ON = 11, 13, 15, 17, 19, 21
P_A_MAX = 23
N_PAR = 24
# -- integer parameters (ipar) --
Q_N_MAX, Q_COMPLETE, Q_NEED_INTACT, Q_CAPTURE, Q_SCHEDULE, Q_HISTORY, Q_BADQACC = range(7)
Q_IQ, Q_IV, Q_TOUCH = 7, 12, 14  #: 5 qpos, 2 qvel, 2 sensordata addresses
Q_ANKLE, Q_AQ, Q_AV = 16, 17, 19  #: footed walker (0/1); ankle qpos, qvel addresses (right, left)
N_IPAR = 21

ROW_WIDTH = 16

#: the kernel's numba signature (explicit: compiled once, eagerly, cached on disk)
SIGNATURE = (
    "int64(int64, int64, int64, float64[::1], float64[::1], float64[::1], float64[::1], int32[:],"
    " float64[:, ::1], int64, float64[:, ::1], float64[:, :, ::1], float64[:, ::1],"
    " int64[::1], float64[::1], float64[::1], float64[::1], int64[::1])"
)


def _call_step_typer(typingctx: Any, fn: Any, model: Any, data: Any) -> Any:
    """Typing of ``call_step(fn, model, data)``: ``((void (*)(void *, void *)) fn)(model, data)``."""
    from llvmlite import ir
    from numba import types

    del typingctx
    sig = types.void(fn, model, data)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        del signature
        vp = ir.IntType(8).as_pointer()
        fnty = ir.FunctionType(ir.VoidType(), [vp, vp])
        f = builder.inttoptr(args[0], fnty.as_pointer())
        builder.call(f, [builder.inttoptr(args[1], vp), builder.inttoptr(args[2], vp)])
        return context.get_dummy_value()

    return sig, codegen


def _update_py(k: int, t: float, knee: float, rate: float, own: float, other: float,
           gains: Any, pending: Any, ist: Any, fst: Any, par: Any) -> bool:
    """``FsmImpedanceController.update`` of knee ``k`` (0: prosthetic, 1: intact) under
    ``TwoFootRule``; False when its torque is not finite (the controller raises)."""
    nxt = fst[F_NEXT + k]
    if t + 1e-12 < nxt:
        ist[I_TRANS + k] = 0
        return True
    period = par[P_PERIOD]
    steps = math.floor((t - nxt) / period) + 1
    if steps < 1:
        steps = 1
    fst[F_NEXT + k] = nxt + period * steps
    if k == 0 and ist[I_PENDING] != 0:
        for ph in range(4):
            for j in range(3):
                gains[0, ph, j] = pending[ph, j]
        ist[I_PENDING] = 0
    smooth = 0.5 * (fst[F_SMOOTH + k] + rate)
    fst[F_SMOOTH + k] = smooth
    p = ist[I_PHASE + k]
    th = par[P_RATE]
    if p == 0:
        leave = knee > par[P_STANCE_MIN] and rate <= th and smooth <= th and other <= par[P_FORCE_OFF]
    elif p == 1:
        leave = other > par[P_FORCE_ON]
    elif p == 2:
        leave = knee > par[P_SWING_MIN] and rate <= th and smooth <= th
    else:
        leave = own > par[P_FORCE_ON]
    if leave:
        p = (p + 1) % 4
        ist[I_PHASE + k] = p
    ist[I_TRANS + k] = 1 if leave else 0
    torque = -(gains[k, p, 0] * (knee - gains[k, p, 2]) + gains[k, p, 1] * rate)
    if not math.isfinite(torque):
        return False
    m = par[P_MAX_TORQUE]
    fst[F_TORQUE + k] = m if torque > m else (-m if torque < -m else torque)
    return True


def _ankle_py(k: int, ankle: float, rate: float, force: float, knee: float, knee_rate: float,
              gains: Any, ist: Any, par: Any) -> float:
    """``kneetune.sim.ankle.AnkleFsm.update`` of ankle ``k`` (0: right, 1: left); the torque
    (non-finite when it is: the caller reports it).  Its gains are ``gains[2 + k]``."""
    p = ist[I_ANKLE + k]
    if p == 0:
        leave = ankle > par[P_A_PUSH + k] and force > par[P_A_LOAD_ON + k]
    elif p == 1:
        leave = force < par[P_A_LOAD_OFF + k]
    elif p == 2:
        leave = knee > par[P_A_SW_KNEE + k] or knee_rate < par[P_A_SW_RATE + k]
    else:
        leave = force > par[P_A_FORCE_ON + k]
    if leave:
        p = (p + 1) % 4
        ist[I_ANKLE + k] = p
    torque: float = -(gains[2 + k, p, 0] * (ankle - gains[2 + k, p, 2]) + gains[2 + k, p, 1] * rate)
    if not math.isfinite(torque):
        return torque
    m: float = par[P_A_MAX]
    return m if torque > m else (-m if torque < -m else torque)


#: bound by :func:`build` to the compiled helpers (``loop`` calls them by these names)
update: Callable[..., bool] = _update_py
ankle_update: Callable[..., float] = _ankle_py
call_step: Any = None


def loop(fn: int, model: int, data: int, qpos: Any, qvel: Any, ctrl: Any, sensordata: Any,
         warning: Any, ref: Any, ref_len: int, rows: Any, gains: Any, pending: Any,
         ist: Any, fst: Any, obs: Any, par: Any, ipar: Any) -> int:
    """Run ticks from the state in ``ist``/``fst``/``obs`` until a return code
    (:mod:`kneetune.sim.compiled`); every array is updated in place."""
    dt = par[P_DT]
    n_max = ipar[Q_N_MAX]
    complete = ipar[Q_COMPLETE]
    ir_ = ipar[Q_TOUCH]
    il_ = ipar[Q_TOUCH + 1]
    i = ist[I_TICK]
    stage = ist[I_STAGE]
    while True:
        t = i * dt
        if stage == 0:
            if i >= n_max:
                ist[I_TICK] = i
                return END
            if ist[I_NROWS] >= rows.shape[0]:
                ist[I_TICK] = i
                return ROWS_FULL
            if not math.isfinite(obs[O_KNEE_R] + obs[O_RATE_R] + obs[O_KNEE_L] + obs[O_RATE_L]
                                 + obs[O_F_R] + obs[O_F_L] + obs[O_PELVIS]):
                ist[I_TICK] = i
                return NONFINITE
            if (ipar[Q_CAPTURE] != 0 and ist[I_HS] == ipar[Q_CAPTURE] - 1 and ist[I_PHASE] == 3
                    and obs[O_F_R] > par[P_FORCE_ON] and ist[I_NROWS] >= ipar[Q_HISTORY]):
                ist[I_TICK] = i
                return CAPTURED
            if not update(0, t, obs[O_KNEE_R], obs[O_RATE_R], obs[O_F_R], obs[O_F_L],
                          gains, pending, ist, fst, par):
                ist[I_TICK] = i
                ist[I_BAD] = 0
                return BAD_TORQUE
            if not update(1, t, obs[O_KNEE_L], obs[O_RATE_L], obs[O_F_L], obs[O_F_R],
                          gains, pending, ist, fst, par):
                ist[I_TICK] = i
                ist[I_BAD] = 1
                return BAD_TORQUE
            ph_r = ist[I_PHASE]
            ph_l = ist[I_PHASE + 1]
            r = ist[I_NROWS]
            rows[r, 0] = t
            rows[r, 1] = obs[O_KNEE_R]
            rows[r, 2] = obs[O_KNEE_L]
            rows[r, 3] = obs[O_RATE_R]
            rows[r, 4] = obs[O_RATE_L]
            rows[r, 5] = fst[F_SMOOTH]
            rows[r, 6] = fst[F_SMOOTH + 1]
            rows[r, 7] = ph_r
            rows[r, 8] = ph_l
            rows[r, 9] = obs[O_F_R]
            rows[r, 10] = obs[O_F_L]
            rows[r, 11] = fst[F_TORQUE]
            rows[r, 12] = fst[F_TORQUE + 1]
            rows[r, 13] = obs[O_PELVIS]
            rows[r, 14] = obs[O_HIP_R]
            rows[r, 15] = obs[O_HIP_L]
            ist[I_NROWS] = r + 1
            if ph_l == 0 and ist[I_PREV_L] == 3 and ist[I_HS] >= complete:
                ist[I_INTACT] += 1
            if ph_r == 0 and ist[I_PREV_R] == 3:
                ist[I_HS] += 1
                fst[F_LAST_HS] = t
                if ist[I_HS] == complete:
                    ist[I_INTACT] = 0
                if ipar[Q_SCHEDULE] != 0 and ist[I_HS] >= 1:
                    ist[I_TICK] = i
                    ist[I_STAGE] = 1
                    return SCHEDULE
            stage = 1
        if stage == 1:
            ist[I_PREV_R] = ist[I_PHASE]
            ist[I_PREV_L] = ist[I_PHASE + 1]
            ist[I_STAGE] = 0
            if ist[I_HS] > complete and (ipar[Q_NEED_INTACT] == 0 or ist[I_INTACT] >= 2):
                ist[I_TICK] = i
                return DONE
            if obs[O_PELVIS] < par[P_FALL]:
                ist[I_TICK] = i
                return PELVIS
            if t - fst[F_LAST_HS] > par[P_TIMEOUT]:
                ist[I_TICK] = i
                return TIMEOUT
            n = int(np.rint((t + dt) / par[P_DT_PHYS])) - ist[I_STEP]
            if n < 0:
                n = 0
            ist[I_NSTEPS] = n
            if ist[I_STEP] + n >= ref_len:
                ist[I_TICK] = i
                ist[I_STAGE] = 2
                return NEED_REFERENCE
        # stage 2: hold the knee (and ankle) torques over the tick's physics steps
        n = ist[I_NSTEPS]
        step = ist[I_STEP]
        if ipar[Q_ANKLE] != 0:
            for k in range(2):
                tau = ankle_update(k, qpos[ipar[Q_AQ + k]], qvel[ipar[Q_AV + k]], fst[F_FORCE + k],
                                   obs[O_KNEE_R] if k == 0 else obs[O_KNEE_L],
                                   obs[O_RATE_R] if k == 0 else obs[O_RATE_L], gains, ist, par)
                if not math.isfinite(tau):
                    ist[I_TICK] = i
                    ist[I_STAGE] = 2
                    ist[I_BAD] = 2 + k
                    return BAD_TORQUE
                ctrl[4 + k] = tau
        ctrl[2] = fst[F_TORQUE]
        ctrl[3] = fst[F_TORQUE + 1]
        fr = 0.0
        fl = 0.0
        for k in range(step, step + n):
            ctrl[0] = ref[k, 0]
            ctrl[1] = ref[k, 1]
            call_step(fn, model, data)
            fr += sensordata[ir_]
            fl += sensordata[il_]
        ist[I_STEP] = step + n
        if warning[ipar[Q_BADQACC]] != 0:
            for j in range(N_OBS):
                obs[j] = np.nan
        else:
            if n:
                fst[F_FORCE] = fr / n
                fst[F_FORCE + 1] = fl / n
            obs[O_KNEE_R] = qpos[ipar[Q_IQ]]
            obs[O_RATE_R] = qvel[ipar[Q_IV]]
            obs[O_KNEE_L] = qpos[ipar[Q_IQ + 1]]
            obs[O_RATE_L] = qvel[ipar[Q_IV + 1]]
            obs[O_F_R] = fst[F_FORCE]
            obs[O_F_L] = fst[F_FORCE + 1]
            obs[O_PELVIS] = qpos[ipar[Q_IQ + 2]]
            obs[O_HIP_R] = qpos[ipar[Q_IQ + 3]]
            obs[O_HIP_L] = qpos[ipar[Q_IQ + 4]]
        i += 1
        ist[I_TICK] = i
        ist[I_STAGE] = 0
        stage = 0


def build(cache: bool) -> Callable[..., int]:
    """:func:`loop` compiled by numba (raises what numba raises: the caller falls back)."""
    global update, ankle_update, call_step
    from numba import njit
    from numba.extending import intrinsic

    call_step = intrinsic(_call_step_typer)
    update = njit(inline="always")(_update_py)
    ankle_update = njit(inline="always")(_ankle_py)
    compiled: Callable[..., int] = njit(SIGNATURE, nogil=True, cache=cache)(loop)
    return compiled
