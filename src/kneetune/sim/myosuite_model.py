"""MyoSuite's Open-Source Leg model (myo-sim), made walkable at load time with MjSpec.

The package's ``myolegs_osl.xml`` is read unchanged from the installed
``myo_sim``; everything below is added to the in-memory spec before it is
compiled (the package's files are never written):

* a *sagittal carrier*: a massless-ish body with two slide joints, forward
  (the model's heading, world x) and vertical, to which the model's root
  body is welded (an equality constraint): the pelvis keeps its orientation
  (upright, heading fixed) and moves freely forward and up/down;
* joint position actuators (``kt_pos_<joint>``) on both hips (3 axes each),
  the intact knee and ankle, and the intact subtalar and toe joints, which
  follow :class:`RecordedGait` (MyoSuite's ``sample_gait_cycle.csv``);
* the model's ground, its ``terrain`` height field, is raised to z = 0: the package's model has no
  elevation data for it and puts it at z = -1 (MyoSuite's OSL task scene ``myoosl_runtrack.xml``
  puts its flat terrain at z = -0.005); its size (14 m square) and contact parameters are kept,
  and the backend moves the walker back by a whole number of metres when it nears the edge (the
  ground is flat, so nothing physical changes);
* nothing else: the 54 muscles stay in the model with zero excitation, the
  OSL knee and ankle keep the package's torque motors, the ground contact is
  the model's own.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from kneetune.extras import import_optional

#: the model's heading in the world: its pelvis' x axis at qpos0 (the root's reference pose, which the
#: weld keeps: upright; the package's keyframes turn it to face -y)
FORWARD_AXIS = (1.0, 0.0, 0.0)
#: the driven joints: (joint, kp [N m/rad], kv [N m s/rad]), stiff enough to track under body weight
DRIVEN_JOINTS: tuple[tuple[str, float, float], ...] = (
    ("hip_flexion_r", 3000.0, 30.0), ("hip_adduction_r", 3000.0, 30.0), ("hip_rotation_r", 1000.0, 10.0),
    ("hip_flexion_l", 3000.0, 30.0), ("hip_adduction_l", 3000.0, 30.0), ("hip_rotation_l", 1000.0, 10.0),
    ("knee_angle_l", 2000.0, 20.0), ("ankle_angle_l", 1000.0, 5.0),
    ("subtalar_angle_l", 300.0, 2.0), ("mtp_angle_l", 100.0, 0.5),
)
#: columns of the recorded gait cycle that drive joints of the same name
GAIT_COLUMNS: tuple[str, ...] = (
    "hip_flexion_r", "hip_adduction_r", "hip_rotation_r", "hip_flexion_l", "hip_adduction_l", "hip_rotation_l",
    "knee_angle_l", "ankle_angle_l",
)
#: the OSL's joints and motors in the package's model
OSL_KNEE, OSL_ANKLE = "osl_knee_angle_r", "osl_ankle_angle_r"
OSL_KNEE_MOTOR, OSL_ANKLE_MOTOR = "osl_knee_torque_actuator", "osl_ankle_torque_actuator"
#: the load cell between pylon and ankle (MyoSuite reads the axial load as -F_y of this force sensor)
OSL_LOAD_SENSOR = "r_osl_load"
#: sites at the bottom of both feet (MyoSuite puts the lowest of them on the ground at reset)
FOOT_SITES = ("r_heel_btm", "r_toe_btm", "l_heel_btm", "l_toe_btm")
#: its duration, estimated from the feet's backward speed relative to the pelvis in stance against the
#: recorded pelvis speed (left foot 1.02 s, right foot 1.11 s)
SAMPLE_CYCLE_S = 1.06


def model_path() -> Path:
    """``myolegs_osl.xml`` of the installed myo-sim package."""
    import_optional("myo_sim", extra="myosuite", needed_for="MyoSuite's OSL model")
    p = Path(str(resources.files("myo_sim").joinpath("models/legacy/osl/myolegs_osl.xml")))
    if not p.is_file():
        raise FileNotFoundError(f"MyoSuite's OSL model is not in the installed myo_sim package ({p})")
    return p


@dataclass(frozen=True)
class RecordedGait:
    """A periodic gait cycle for the driven joints: Fourier series of each joint angle over the cycle.

    ``phase0`` is the fraction of the cycle at the prosthetic heel strike (t = 0 of a simulation)."""

    joints: tuple[str, ...]
    coefficients: NDArray[np.complex128]  #: (joints, harmonics + 1) complex Fourier coefficients
    period_s: float
    phase0: float
    pelvis_speed_m_per_s: float
    osl_knee_rad: float  #: the OSL knee's recorded angle at the heel strike (initial state)
    osl_ankle_rad: float
    #: the prosthesis' load as a fraction of body weight over the cycle, from the heel strike on (the bench
    #: replays it to the load cell); equally spaced samples
    load_profile: NDArray[np.float64] = field(default_factory=lambda: np.zeros(1))
    #: the OSL ankle's recorded angle over the cycle [rad], sampled as ``load_profile``
    ankle_profile: NDArray[np.float64] = field(default_factory=lambda: np.zeros(1))

    def load_fraction(self, t_s: float) -> float:
        return _periodic(self.load_profile, t_s / self.period_s)

    def osl_ankle(self, t_s: float) -> float:
        return _periodic(self.ankle_profile, t_s / self.period_s)


    def angles(self, t_s: float) -> NDArray[np.float64]:
        """Joint angles [rad] at time ``t_s``."""
        return self._series(t_s, derivative=False)

    def rates(self, t_s: float) -> NDArray[np.float64]:
        return self._series(t_s, derivative=True)

    def _series(self, t_s: float, *, derivative: bool) -> NDArray[np.float64]:
        n = self.coefficients.shape[1]
        k = np.arange(n)
        w = 2.0 * np.pi * k / self.period_s
        arg = w * t_s + 2.0 * np.pi * k * self.phase0
        e = np.exp(1j * arg)
        if derivative:
            e = e * (1j * w)
        scale = np.where(k == 0, 1.0, 2.0)
        return np.asarray(np.real(self.coefficients @ (scale * e)), dtype=float)


def _periodic(samples: NDArray[np.float64], cycles: float) -> float:
    n = len(samples)
    x = (cycles % 1.0) * n
    i = int(x)
    f = x - i
    return float((1.0 - f) * samples[i % n] + f * samples[(i + 1) % n])


def heel_strike_row(cols: dict[str, NDArray[np.float64]]) -> int:
    """The prosthetic heel strike in MyoSuite's sample cycle: the row where the OSL foot is farthest ahead
    of the pelvis (row 128 of 247, knee at -2 deg).  MyoSuite's own phase labels (``run_track.py``,
    ``init_lookup``: early stance from row 99) put it 29 rows earlier, where the knee is still at 31 deg
    and extending."""
    return int(np.argmax(cols["r_foot_relative_X"]))


def sample_gait(harmonics: int = 8, period_s: float = SAMPLE_CYCLE_S, *, sagittal_only: bool = False) -> RecordedGait:
    """MyoSuite's sample gait cycle of its OSL model as a :class:`RecordedGait`; ``sagittal_only``: the hips'
    adduction and rotation held at their means (flexion, knee and ankle as recorded)."""
    cols = read_sample_gait_cycle()
    n = len(cols[GAIT_COLUMNS[0]])
    coef = np.array([np.fft.rfft(cols[c])[: harmonics + 1] / n for c in GAIT_COLUMNS])
    if sagittal_only:
        for i, c in enumerate(GAIT_COLUMNS):
            if "adduction" in c or "rotation" in c:
                coef[i, 1:] = 0.0
    speed = float(np.mean(np.hypot(cols["pelvis_vel_X"], cols["pelvis_vel_Y"])))
    row = heel_strike_row(cols)
    return RecordedGait(GAIT_COLUMNS, coef, period_s, row / n, speed, float(cols["osl_knee_angle_r"][row]),
                        float(cols["osl_ankle_angle_r"][row]), np.roll(derived_load_fraction(cols), -row),
                        np.roll(cols["osl_ankle_angle_r"], -row))


def read_sample_gait_cycle() -> dict[str, NDArray[np.float64]]:
    """Columns of MyoSuite's ``sample_gait_cycle.csv``, read from the installed package."""
    import_optional("myosuite", extra="myosuite", needed_for="MyoSuite's sample gait cycle")
    path = resources.files("myosuite").joinpath("envs/myo/assets/leg/sample_gait_cycle.csv")
    with path.open() as f:
        header = f.readline().strip().split(",")
        data = np.loadtxt(f, delimiter=",", ndmin=2)
    return {name: data[:, i].copy() for i, name in enumerate(header)}


def derived_load_fraction(cols: dict[str, NDArray[np.float64]]) -> NDArray[np.float64]:
    """The prosthesis' load over MyoSuite's sample cycle, which records none, as a fraction of body weight:
    0 while the OSL foot is less than the 60th percentile of its distance below the pelvis
    (``-r_foot_relative_Z``) down, rising linearly to 1.2 at its 95th (stance)."""
    below = -cols["r_foot_relative_Z"]
    lo, hi = np.percentile(below, [60.0, 95.0])
    return np.asarray(1.2 * np.clip((below - lo) / (hi - lo), 0.0, 1.0), dtype=float)


@dataclass(frozen=True)
class ModelIndex:
    """Addresses in the compiled model that the backend reads and writes every step."""

    knee_qpos: int
    knee_dof: int
    ankle_qpos: int
    ankle_dof: int
    knee_motor: int
    ankle_motor: int
    load_adr: int  #: sensordata index of the load cell's axial component
    driven: tuple[int, ...]  #: actuator ids of the position actuators, in DRIVEN_JOINTS order
    driven_qpos: tuple[int, ...]
    driven_dof: tuple[int, ...]
    muscles: NDArray[np.intp]
    forward_qpos: int  #: -1 on the bench (no carrier joints)
    vertical_qpos: int
    forward_dof: int
    vertical_dof: int
    foot_sites: tuple[int, ...]
    root_body: int
    root_qpos: int  #: the root's free joint: position (3) and quaternion (4)
    root_dof: int


def build_model(
    path: Path | None = None, *, pelvis_pitch_rad: float = 0.0, bench: bool = False
) -> tuple[Any, ModelIndex]:
    """The package's OSL model with the carrier, the weld and the position actuators added; its index.

    ``pelvis_pitch_rad``: the pelvis' held forward tilt (positive: anterior, the pelvis' x axis down).
    ``bench``: the carrier has no joints (the pelvis is fixed 1 m up, the feet swing free) and the
    terrain stays where the package has it (1 m below the feet)."""
    mujoco = import_optional("mujoco", extra=None, needed_for="the myosuite backend")
    spec = mujoco.MjSpec.from_file(str(path or model_path()))
    carrier = spec.worldbody.add_body(name="kt_carrier", pos=[0.0, 0.0, 0.0])
    carrier.explicitinertial = True
    carrier.mass = 0.01
    carrier.inertia = [1e-5, 1e-5, 1e-5]
    if not bench:
        carrier.add_joint(name="kt_forward", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=list(FORWARD_AXIS))
        carrier.add_joint(name="kt_vertical", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0.0, 0.0, 1.0])
        spec.geom("terrain").pos = [0.0, 0.0, 0.0]
    root = spec.body("root")
    # the root's pose relative to the carrier is the model's own at qpos0 (upright, heading -y)
    weld = spec.add_equality(type=mujoco.mjtEq.mjEQ_WELD, objtype=mujoco.mjtObj.mjOBJ_BODY,
                             name1="kt_carrier", name2=root.name, name="kt_sagittal")
    weld.solref = [0.004, 1.0]
    quat = np.zeros(4)
    mujoco.mju_euler2Quat(quat, [0.0, pelvis_pitch_rad, 0.0], "xyz")
    # anchor, the root's position and orientation in the carrier's frame, torque scale
    weld.data = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 1.0, *quat, 1.0, 0.0])
    for joint, kp, kv in DRIVEN_JOINTS:
        act = spec.add_actuator(name=f"kt_pos_{joint}", target=joint, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=kp, kv=kv)
        act.ctrllimited = False
    model = spec.compile()

    def jid(name: str) -> int:
        return int(model.joint(name).id)

    def carrier_adr(name: str, table: Any) -> int:
        return -1 if bench else int(table[jid(name)])

    muscles = np.flatnonzero(model.actuator_dyntype == mujoco.mjtDyn.mjDYN_MUSCLE)
    idx = ModelIndex(
        knee_qpos=int(model.jnt_qposadr[jid(OSL_KNEE)]), knee_dof=int(model.jnt_dofadr[jid(OSL_KNEE)]),
        ankle_qpos=int(model.jnt_qposadr[jid(OSL_ANKLE)]), ankle_dof=int(model.jnt_dofadr[jid(OSL_ANKLE)]),
        knee_motor=int(model.actuator(OSL_KNEE_MOTOR).id), ankle_motor=int(model.actuator(OSL_ANKLE_MOTOR).id),
        load_adr=int(model.sensor(OSL_LOAD_SENSOR).adr[0]) + 1,
        driven=tuple(int(model.actuator(f"kt_pos_{j}").id) for j, _, _ in DRIVEN_JOINTS),
        driven_qpos=tuple(int(model.jnt_qposadr[jid(j)]) for j, _, _ in DRIVEN_JOINTS),
        driven_dof=tuple(int(model.jnt_dofadr[jid(j)]) for j, _, _ in DRIVEN_JOINTS),
        muscles=muscles,
        forward_qpos=carrier_adr("kt_forward", model.jnt_qposadr),
        vertical_qpos=carrier_adr("kt_vertical", model.jnt_qposadr),
        forward_dof=carrier_adr("kt_forward", model.jnt_dofadr),
        vertical_dof=carrier_adr("kt_vertical", model.jnt_dofadr),
        foot_sites=tuple(int(model.site(s).id) for s in FOOT_SITES),
        root_body=int(model.body("root").id),
        root_qpos=int(model.jnt_qposadr[jid("root")]),
        root_dof=int(model.jnt_dofadr[jid("root")]),
    )
    return model, idx
