"""Cross-check of kneetune's Open-Source Leg FSM against MyoSuite's ``MyoOSLController``.

The same sensor trace (knee angle and rate, ankle angle and rate, load-cell
load) and the same gains go through both controllers, one update per
sample; the phase after each update and the knee and ankle torques are
compared.  MyoSuite's controller is driven through its public API only
(docs/myosuite.md, "Two defects"): the parameters are uploaded as a dict
with ``set_osl_param_batch`` and made active with ``change_osl_mode``.

Traces come from three sources here (:func:`sample_gait_trace`,
:func:`walker_trace`, :func:`myosuite_env_trace`); a trace of the
``myosuite`` backend is a fourth (its :class:`~kneetune.sim.myosuite_backend.OslTrace`).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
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
from kneetune.impedance import Impedance
from kneetune.phases import Phase

#: MyoSuite's names of the four phases, in kneetune's phase order (STF, STE, SWF, SWE)
MYOSUITE_PHASES: tuple[str, ...] = ("e_stance", "l_stance", "e_swing", "l_swing")
#: MyoSuite's gravity for body weight (``MyoOSLController.initDefaults``)
MYOSUITE_GRAVITY = 9.81


@dataclass(frozen=True)
class SensorTrace:
    """One recorded sensor trace of the prosthesis (one row per controller update)."""

    name: str
    knee_rad: NDArray[np.float64]
    knee_rate_rad_per_s: NDArray[np.float64]
    ankle_rad: NDArray[np.float64]
    ankle_rate_rad_per_s: NDArray[np.float64]
    load_n: NDArray[np.float64]
    body_mass_kg: float
    initial_phase: Phase = Phase.STF

    def __post_init__(self) -> None:
        n = len(self.knee_rad)
        for f in ("knee_rate_rad_per_s", "ankle_rad", "ankle_rate_rad_per_s", "load_n"):
            if len(getattr(self, f)) != n:
                raise ValueError(f"trace {self.name!r}: {f} has {len(getattr(self, f))} samples, knee_rad {n}")
        if n < 2:
            raise ValueError(f"trace {self.name!r} has {n} samples; at least 2 are needed")


@dataclass(frozen=True)
class FsmRun:
    """Phase (after each update) and torques of one controller over a trace."""

    phase: NDArray[np.int8]
    knee_torque_nm: NDArray[np.float64]
    ankle_torque_nm: NDArray[np.float64]

    @property
    def transitions(self) -> int:
        return int(np.count_nonzero(np.diff(self.phase)))


@dataclass(frozen=True)
class CrossCheck:
    trace: str
    samples: int
    transitions: int
    phases_equal: bool
    first_phase_mismatch: int | None
    max_torque_diff_nm: float

    def agrees(self, tol_nm: float = 1e-9) -> bool:
        return self.phases_equal and self.max_torque_diff_nm <= tol_nm


def thresholds_for(trace: SensorTrace, rule: TransitionRuleName = "any") -> OslThresholds:
    """The default thresholds for the trace's user, body weight as MyoSuite computes it."""
    return OslThresholds.for_mass(trace.body_mass_kg, gravity_m_per_s2=MYOSUITE_GRAVITY, transition_rule=rule)


def run_kneetune(
    trace: SensorTrace,
    thresholds: OslThresholds,
    knee: Impedance = OSL_DEFAULT_KNEE,
    ankle: Impedance = OSL_DEFAULT_ANKLE,
) -> FsmRun:
    """kneetune's :class:`~kneetune.controller.prosthesis_fsm.OslImpedanceController` over ``trace``."""
    ctrl = OslImpedanceController(knee, ankle, thresholds, initial_phase=trace.initial_phase)
    n = len(trace.knee_rad)
    phase = np.empty(n, dtype=np.int8)
    tk, ta = np.empty(n), np.empty(n)
    for i in range(n):
        tk[i], ta[i] = ctrl.update(float(trace.knee_rad[i]), float(trace.knee_rate_rad_per_s[i]),
                                   float(trace.ankle_rad[i]), float(trace.ankle_rate_rad_per_s[i]),
                                   float(trace.load_n[i]))
        phase[i] = ctrl.phase_index
    return FsmRun(phase, tk, ta)


def myosuite_parameters(base: dict[str, Any], th: OslThresholds, knee: Impedance, ankle: Impedance) -> dict[str, Any]:
    """MyoSuite's parameter dict of one mode (as ``getOSLparam[mode]``) with ``th``, ``knee`` and ``ankle``."""
    p = copy.deepcopy(base)
    for i, name in enumerate(MYOSUITE_PHASES):
        g = p[name]["gain"]
        for joint, imp in (("knee", knee), ("ankle", ankle)):
            ph = imp.phases[i]
            g[f"{joint}_stiffness"] = ph.stiffness_nm_per_rad
            g[f"{joint}_damping"] = ph.damping_nms_per_rad
            g[f"{joint}_target_angle"] = ph.equilibrium_rad
    bw = th.body_weight_n
    p["e_stance"]["threshold"] = {"load": (th.stance_load_fraction * bw, "above"),
                                  "ankle_angle": (th.stance_ankle_rad, "above")}
    p["l_stance"]["threshold"] = {"load": (th.unloading_fraction * bw, "below")}
    p["e_swing"]["threshold"] = {"knee_angle": (th.swing_knee_rad, "above"),
                                 "knee_vel": (th.swing_knee_rate_rad_per_s, "below")}
    p["l_swing"]["threshold"] = {"load": (th.heel_strike_fraction * bw, "above"),
                                 "knee_angle": (th.heel_strike_knee_rad, "below")}
    return p


def _myosuite_controller_class() -> Any:
    import_optional("myosuite", extra="myosuite", needed_for="the MyoSuite FSM cross-check")
    from myosuite.envs.myo.assets.leg.myoosl_control import MyoOSLController

    return MyoOSLController


def make_myosuite_controller(
    body_mass_kg: float, thresholds: OslThresholds, knee: Impedance, ankle: Impedance, initial_phase: Phase,
    *, mode: int = 0,
) -> Any:
    """A started ``MyoOSLController`` with these gains and thresholds in effect.

    Parameters go in as a dict (``set_osl_param_batch``'s ndarray branch raises ``KeyError``) and are made
    active with ``change_osl_mode`` (an upload alone does not reach the state machine)."""
    cls = _myosuite_controller_class()
    ctrl = cls(body_mass_kg, init_state=MYOSUITE_PHASES[int(initial_phase)])
    ctrl.set_osl_param_batch(myosuite_parameters(ctrl.getOSLparam[mode], thresholds, knee, ankle), mode=mode)
    ctrl.change_osl_mode(mode)
    ctrl.reset(MYOSUITE_PHASES[int(initial_phase)])
    ctrl.start()
    return ctrl


def run_myosuite(
    trace: SensorTrace,
    thresholds: OslThresholds,
    knee: Impedance = OSL_DEFAULT_KNEE,
    ankle: Impedance = OSL_DEFAULT_ANKLE,
) -> FsmRun:
    """MyoSuite's ``MyoOSLController`` over ``trace`` (``thresholds``' rule is ignored: MyoSuite's is ``any``)."""
    ctrl = make_myosuite_controller(trace.body_mass_kg, thresholds, knee, ankle, trace.initial_phase)
    index = {name: i for i, name in enumerate(MYOSUITE_PHASES)}
    n = len(trace.knee_rad)
    phase = np.empty(n, dtype=np.int8)
    tk, ta = np.empty(n), np.empty(n)
    for i in range(n):
        ctrl.update({"knee_angle": float(trace.knee_rad[i]), "knee_vel": float(trace.knee_rate_rad_per_s[i]),
                     "ankle_angle": float(trace.ankle_rad[i]), "ankle_vel": float(trace.ankle_rate_rad_per_s[i]),
                     "load": float(trace.load_n[i])})
        out = ctrl.get_osl_torque()
        tk[i], ta[i] = float(out["knee"]), float(out["ankle"])
        phase[i] = index[ctrl.STATE_MACHINE.current_state.get_name()]
    return FsmRun(phase, tk, ta)


def compare(name: str, a: FsmRun, b: FsmRun) -> CrossCheck:
    mismatch = np.flatnonzero(a.phase != b.phase)
    diff = max(float(np.max(np.abs(a.knee_torque_nm - b.knee_torque_nm))),
               float(np.max(np.abs(a.ankle_torque_nm - b.ankle_torque_nm))))
    return CrossCheck(name, len(a.phase), b.transitions, mismatch.size == 0,
                      int(mismatch[0]) if mismatch.size else None, diff)


def cross_check(
    trace: SensorTrace,
    knee: Impedance = OSL_DEFAULT_KNEE,
    ankle: Impedance = OSL_DEFAULT_ANKLE,
    rule: TransitionRuleName = "any",
) -> CrossCheck:
    """kneetune's controller under ``rule`` against MyoSuite's over ``trace``, same gains."""
    th = thresholds_for(trace, rule)
    return compare(trace.name, run_kneetune(trace, th, knee, ankle), run_myosuite(trace, th, knee, ankle))


# --- traces ----------------------------------------------------------------------------------------------------

#: the MyoSuite model's mass [kg] (sum of its body masses, MuJoCo 4.0; clinic-facts.md)
MYOSUITE_OSL_MASS_KG = 73.66887849904401


def sample_gait_trace(*, cycles: int = 4, cycle_s: float = 1.06) -> SensorTrace:
    """MyoSuite's ``sample_gait_cycle.csv`` (247 samples of one cycle of the OSL model), repeated.

    The file has the OSL knee and ankle angles but neither a time base nor a load: the rates are
    central differences at ``cycle_s`` per cycle (the duration estimated in
    :mod:`kneetune.sim.myosuite_model`), and the load is derived from the prosthetic foot's height
    below the pelvis (:func:`~kneetune.sim.myosuite_model.derived_load_fraction`).  The trace starts
    where the file does, in early swing (MyoSuite's own phase labels: rows 0-47 ``e_swing``)."""
    if cycles < 1 or not 0.2 <= cycle_s <= 5.0:
        raise ValueError(f"cycles = {cycles} must be >= 1 and cycle_s = {cycle_s} in [0.2, 5] s")
    from kneetune.sim.myosuite_model import derived_load_fraction, read_sample_gait_cycle

    rows = read_sample_gait_cycle()
    knee = np.tile(rows["osl_knee_angle_r"], cycles)
    ankle = np.tile(rows["osl_ankle_angle_r"], cycles)
    dt = cycle_s / len(rows["osl_knee_angle_r"])
    load = MYOSUITE_GRAVITY * MYOSUITE_OSL_MASS_KG * np.tile(derived_load_fraction(rows), cycles)
    return SensorTrace("myosuite sample gait cycle", knee, np.gradient(knee, dt), ankle, np.gradient(ankle, dt),
                       load, MYOSUITE_OSL_MASS_KG, initial_phase=Phase.SWF)


def walker_trace(subject_name: str = "tutorial", cycles: int = 6) -> SensorTrace:
    """The prosthetic knee of kneetune's MuJoCo walker over ``cycles`` cycles at its nominal impedance:
    knee angle and rate, the prosthetic foot's vertical ground force as the load.  The planar walker
    has no ankle joint: the ankle reads 0 (its foot is rigid)."""
    from kneetune.sim.registry import make_simulator
    from kneetune.sim.results import EvaluationMode
    from kneetune.subjects.presets import make_subject

    subj = make_subject(subject_name)
    sim = make_simulator("mujoco", subj, loop="python")
    try:
        res = sim.walk(subj.nominal_impedance, cycles=cycles, mode=EvaluationMode.CONTINUOUS, keep_traces=True)
    finally:
        sim.close()
    tr = res.traces[0]
    zero = np.zeros_like(tr.t_s)
    return SensorTrace(f"kneetune {subject_name} walker", tr.knee_rad[:, 0].copy(), tr.knee_vel_rad_per_s[:, 0].copy(),
                       zero, zero.copy(), tr.foot_force_n[:, 0].copy(), subj.body_mass_kg)


def myosuite_env_trace(*, seed: int = 0, steps: int = 300, reset_type: str = "init") -> SensorTrace:
    """The sensor readings MyoSuite's own OSL task (``myoChallengeOslRunFixed-v0``) feeds its controller,
    recorded at each of ``steps`` environment steps with the muscles inactive (zero action) from a
    reset with ``reset_type`` and ``seed``.  The model falls within a second (nothing in MyoSuite makes
    its muscles walk), so this trace covers stance, the collapse and lying on the ground."""
    import_optional("myosuite", extra="myosuite", needed_for="MyoSuite's OSL task")
    gym = import_optional("gymnasium", extra="myosuite", needed_for="MyoSuite's OSL task")
    import myosuite  # noqa: F401  (registers the environments)

    env = gym.make("myoChallengeOslRunFixed-v0", reset_type=reset_type)
    try:
        env.reset(seed=seed)
        u = env.unwrapped
        init = u.OSL_CTRL.STATE_MACHINE.current_state.get_name()
        rows: list[tuple[float, float, float, float, float]] = []
        action = np.zeros(env.action_space.shape)
        for _ in range(steps):
            s = u._get_osl_sens()
            rows.append((s["knee_angle"], s["knee_vel"], s["ankle_angle"], s["ankle_vel"], s["load"]))
            u.step(action)  # the unwrapped env: its own termination (the fall) does not stop the recording
        mass = float(u.OSL_CTRL.BODY_MASS)
    finally:
        env.close()
    a = np.array(rows, dtype=float)
    return SensorTrace(f"myosuite task, {reset_type} reset, seed {seed}", a[:, 0], a[:, 1], a[:, 2], a[:, 3],
                       a[:, 4], mass, initial_phase=Phase(MYOSUITE_PHASES.index(init)))


def rules_differ(trace: SensorTrace) -> bool:
    """Whether ``all`` and ``any`` give different phase sequences on ``trace`` (default gains)."""
    a = run_kneetune(trace, thresholds_for(trace, "all"))
    b = run_kneetune(trace, thresholds_for(trace, "any"))
    return bool(np.any(a.phase != b.phase))

