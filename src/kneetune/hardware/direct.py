"""The leg path without processes or SDK: the control loop and the virtual plant in one process.

:class:`DirectLeg` runs exactly the per-tick code of the control process
(:class:`~kneetune.hardware.control.ControlLoop` on a
:class:`~kneetune.hardware.io.PlantIO`) in the caller's process, one tick at
a time when the walker asks for rows.  It is the *direct simulation* of the
leg: with the same subject, settings and seed, a trial on it gives the same
features as a trial on the virtual leg's processes (tested), and it runs
where the SDK is not installed.  :func:`direct_walker` wraps it as a
:class:`~kneetune.sim.simulator.Simulator` (:class:`~kneetune.hardware.walker.LegWalker`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from kneetune.controller.fsm import FsmImpedanceController, TransitionRule
from kneetune.controller.prosthesis_fsm import ProsthesisOnlyRule, ProsthesisThresholds
from kneetune.hardware.control import ControlConfig, ControlLoop
from kneetune.hardware.dephy import DephyUnits
from kneetune.hardware.io import PlantIO
from kneetune.hardware.limits import CommandLimits
from kneetune.hardware.plant import MIN_LEG_RATE_HZ, FaultSpec, VirtualPlant, new_registers, physics_ticks_per_tick
from kneetune.hardware.shm import S_STOP_REQUEST, Mailbox, Ring, Status
from kneetune.hardware.stance import FlexionFirst
from kneetune.hardware.supervisor import SupervisorConfig
from kneetune.hardware.walker import CycleSink, LegWalker
from kneetune.impedance import Impedance
from kneetune.phases import Phase
from kneetune.subjects.model import Subject

FSM_RULES = ("two-foot", "prosthesis")
#: the paced watchdog's least deadline [ms] (:attr:`LegSettings.watchdog_floor_ms`); 0 by default, so that
#: a control stall is safe within 3 ticks (2.5 periods: 8.3 ms at 300 Hz).  On this project's shared host
#: (not real-time, SCHED_FIFO granted) the control process was once paused for 18.1 ms at load 5.8 (CPU
#: steal), which that deadline takes for a stall; a floor of 25 ms outlasts it at the price of a slower
#: reaction (docs/hardware.md "The footed adult's control rate")
WATCHDOG_FLOOR_MS = 0.0


@dataclass(frozen=True)
class LegSettings:
    """Everything that defines a (virtual) leg's behaviour apart from the subject."""

    fsm: str = "prosthesis"
    """Transition rule: ``prosthesis`` (own load cell only, as an OSL) or ``two-foot`` (the papers')."""
    limits: CommandLimits | None = None
    """Command limits; None: :func:`subject_limits` of the subject."""
    supervisor: SupervisorConfig = field(default_factory=SupervisorConfig)
    gear_ratio: float = 41.5
    torque_limit_nm: float | None = None
    """The actpack's own torque limit (its current limit); None: the limits' max_torque_nm x 1.2."""
    quantise: bool = True
    """Render the Dephy device units (False: exact gains, for comparisons)."""
    rate_hz: float | None = None
    """The leg's control rate [Hz] (loop, limiter, supervisor, watchdog); None: :func:`leg_rate_hz`'s
    default.  The virtual plant takes ``subject rate / rate_hz`` physics ticks per control tick."""
    watchdog_floor_ms: float = WATCHDOG_FLOOR_MS
    """The paced watchdog's deadline is 2.5 control periods but never less than this [ms]
    (:func:`watchdog_deadline_s`); 0 (the default): 2.5 periods alone, a control stall safe within 3
    ticks.  A host that pauses the control process longer than 1.5 periods needs a floor above its
    pauses (docs/hardware.md, "The footed adult's control rate")."""
    stance_flexion_first: bool = True
    """Prosthesis-only FSM: STF -> STE only after the knee has flexed in STF (its rate above the rate
    threshold): "flexion stopped" then means the stance flexion peak, not a knee still extending at
    heel strike (:mod:`kneetune.hardware.stance`; False: the rule as it is)."""

    def __post_init__(self) -> None:
        if self.fsm not in FSM_RULES:
            raise ValueError(f"fsm {self.fsm!r} is not one of {', '.join(FSM_RULES)}")
        r = self.rate_hz
        if r is not None and (isinstance(r, bool) or not isinstance(r, (int, float)) or not math.isfinite(r)
                              or not LEG_RATE_RANGE_HZ[0] <= r <= LEG_RATE_RANGE_HZ[1]):
            raise ValueError(f"leg rate_hz = {r!r} is outside [{LEG_RATE_RANGE_HZ[0]:g}, "
                             f"{LEG_RATE_RANGE_HZ[1]:g}] Hz")
        f = self.watchdog_floor_ms
        if isinstance(f, bool) or not isinstance(f, (int, float)) or not (math.isfinite(f) and 0 <= f <= 50):
            raise ValueError(f"leg watchdog_floor_ms = {f!r} is outside [0, 50] ms")


def watchdog_deadline_s(rate_hz: float, settings: LegSettings | None = None) -> float:
    """The paced watchdog's deadline: 2.5 control periods, at least the settings' floor."""
    from kneetune.hardware.watchdog import PACED_DEADLINE_PERIODS

    floor = (settings.watchdog_floor_ms if settings is not None else WATCHDOG_FLOOR_MS) * 1e-3
    return max(PACED_DEADLINE_PERIODS / rate_hz, floor)


#: the control rates a leg may run at [Hz]: a powered prosthesis' controller runs at 0.1-1 kHz (the
#: Open-Source Leg's SDK 3.5.0 example loop ``robots/osl.py`` at 200 Hz, its Dephy actuator streams at
#: 500 Hz by default, and its SoftRealtimeLoop held 997 Hz at 1 kHz: shared/reference/simulation-notes.md)
LEG_RATE_RANGE_HZ = (MIN_LEG_RATE_HZ, 1000.0)
#: the leg's default control rate: what a controller on a host that is not real-time holds with its
#: watchdog (2.5 periods = 8.3 ms; docs/hardware.md "The footed adult"); a walker whose own rate is
#: not a multiple of it runs the leg at its own rate
DEFAULT_LEG_RATE_HZ = 300.0


def leg_rate_hz(subject: Subject, settings: LegSettings | None = None) -> float:
    """The leg's control rate for ``subject`` (``settings.rate_hz`` or the default), checked to divide the
    walker's control rate (its physics tick: the person's FSMs, the intact knee and ankles) into a whole
    number of physics ticks per control tick (:func:`physics_ticks_per_tick`)."""
    rate = settings.rate_hz if settings is not None else None
    if rate is None:
        try:
            physics_ticks_per_tick(subject, DEFAULT_LEG_RATE_HZ)
        except ValueError:
            return subject.control_rate_hz
        return DEFAULT_LEG_RATE_HZ
    physics_ticks_per_tick(subject, rate)
    return float(rate)


#: the virtual leg's torque limit per kg of body mass (2 N m/kg: 140 N m at 70 kg, the Open-Source
#: Leg's knee peak is 142 N m)
LEG_TORQUE_CAP_NM_PER_KG = 2.0


def subject_limits(subject: Subject, settings: LegSettings | None = None, **overrides: float | bool) -> CommandLimits:
    """The virtual leg's command limits for a simulated subject: caps at the top of its admissible
    range, torque limit :data:`LEG_TORQUE_CAP_NM_PER_KG` (the walkers' nominal cycles peak below
    1.4 N m/kg: the footed walker's nominal is searched under that bound,
    :data:`kneetune.sim.continuous_gait.MAX_KNEE_TORQUE_NM_PER_KG`)."""
    return CommandLimits.for_subject(
        subject.impedance_range, subject.knee_range_rad, max_torque_nm=LEG_TORQUE_CAP_NM_PER_KG * subject.body_mass_kg,
        rate_hz=leg_rate_hz(subject, settings), **overrides,
    )


def make_rule(subject: Subject, fsm: str, *, stance_flexion_first: bool = False) -> TransitionRule | None:
    """The transition rule (None: the FSM's two-foot rule); ``stance_flexion_first``: the prosthesis-only
    rule's STF ends only after the knee flexed (:mod:`kneetune.hardware.stance`)."""
    if fsm == "two-foot":
        return None
    if fsm == "prosthesis":
        th = ProsthesisThresholds.for_body(subject.body_mass_kg, subject.fsm)
        rule = ProsthesisOnlyRule(th)
        return FlexionFirst(rule, th.rate_threshold_rad_per_s) if stance_flexion_first else rule
    raise ValueError(f"fsm {fsm!r} is not one of {', '.join(FSM_RULES)}")


def make_fsm(subject: Subject, fsm: str | LegSettings, initial: Impedance,
             rate_hz: float | None = None) -> FsmImpedanceController:
    """The prosthesis' FSM at the leg's control rate (``rate_hz``; None: the subject's); ``fsm`` a rule's
    name or the leg's settings (its rule and the rule's guards)."""
    rate = subject.control_rate_hz if rate_hz is None else rate_hz
    s = fsm if isinstance(fsm, LegSettings) else LegSettings(fsm=fsm)
    return FsmImpedanceController(initial, subject.fsm, initial_phase=Phase.STF, rate_hz=rate,
                                  rule=make_rule(subject, s.fsm, stance_flexion_first=s.stance_flexion_first))


def control_config(subject: Subject, settings: LegSettings, **kw: float | int) -> ControlConfig:
    rate = leg_rate_hz(subject, settings)
    limits = settings.limits or subject_limits(subject, settings)
    if limits.rate_hz != rate:
        limits = dataclasses.replace(limits, rate_hz=rate)
    return ControlConfig(rate_hz=rate, limits=limits, supervisor=settings.supervisor,
                         **kw)  # type: ignore[arg-type]


class DirectLeg:
    """:class:`~kneetune.hardware.walker.LegSource` running the control loop in this process."""

    def __init__(self, subject: Subject, initial: Impedance, settings: LegSettings | None = None, *,
                 fault: FaultSpec | None = None, max_heel_strikes: int = 1_000_000,
                 max_cycle_s: float = 10.0) -> None:
        from kneetune.sim.registry import make_physics

        if not (math.isfinite(max_cycle_s) and 1.0 <= max_cycle_s <= 600.0):
            raise ValueError(f"max_cycle_s = {max_cycle_s} must be in [1, 600] s")
        s = settings or LegSettings()
        self.settings = s
        cfg = control_config(subject, s, max_heel_strikes=max_heel_strikes)
        self.registers = new_registers()
        units = DephyUnits(s.gear_ratio) if s.quantise else _ExactUnits(s.gear_ratio)
        self.plant = VirtualPlant(subject, make_physics("mujoco", subject), self.registers, units=units,
                                  torque_limit_nm=s.torque_limit_nm or 1.2 * cfg.limits.max_torque_nm, fault=fault,
                                  rate_hz=cfg.rate_hz)
        self.ring = Ring.local()
        self.mailbox = Mailbox.local()
        self.status = Status.local()
        io = PlantIO(self.plant, other_foot=s.fsm == "two-foot")
        self.loop = ControlLoop(io, make_fsm(subject, s, initial, cfg.rate_hz), cfg,
                                subject.impedance_range, initial, self.ring, self.mailbox, self.status,
                                fault_tick=lambda: self.plant.fault_first_tick, wall=_ZeroClock())
        self.loop.start()
        self.tick = 0
        self._running = True
        self._max_cycle_ticks = int(round(max_cycle_s * cfg.rate_hz))
        #: why the leg stopped by itself (None while it runs or when asked to stop)
        self.stopped_reason: str | None = None

    def pump(self) -> None:
        """Run ticks until the next heel strike (or the loop stops).

        A walker that neither falls nor strikes the heel within ``max_cycle_s``
        of leg time (it stands, or is stuck) stops the leg: the gait cycle
        awaited never comes, and the trial ends as stopped."""
        hs = self.loop.heel_strikes
        ticks = 0
        while self._running and self.loop.heel_strikes == hs:
            self._running = self.loop.tick(self.tick, 0.0, 0.0)
            self.tick += 1
            ticks += 1
            if self.status.a[S_STOP_REQUEST]:
                self._running = False
            elif ticks >= self._max_cycle_ticks:
                self._running = False
                self.stopped_reason = (f"no heel strike within {ticks / self.loop.config.rate_hz:.0f} s of leg time "
                                       "(the walker stands or is stuck)")
                self.loop.safe_stop()

    def running(self) -> bool:
        return self._running

    def request_stop(self) -> None:
        self.status.a[S_STOP_REQUEST] = 1


class _ZeroClock:
    """The direct leg never reads the wall clock (its rows' timing columns are 0)."""

    def __call__(self) -> float:
        return 0.0


class _ExactUnits(DephyUnits):
    """Device units fine enough that quantisation vanishes (comparisons only)."""

    @property
    def stiffness_units_per_motor_nm_per_rad(self) -> float:
        return super().stiffness_units_per_motor_nm_per_rad * 1e9

    @property
    def damping_units_per_motor_nms_per_rad(self) -> float:
        return super().damping_units_per_motor_nms_per_rad * 1e9

    @property
    def rad_per_count(self) -> float:
        return super().rad_per_count * 1e-9


def direct_walker(subject: Subject, initial: Impedance, settings: LegSettings | None = None, *,
                  fault: FaultSpec | None = None, sink: CycleSink | None = None) -> LegWalker:
    """A :class:`~kneetune.sim.simulator.Simulator` on the direct leg (one process, no SDK)."""
    leg = DirectLeg(subject, initial, settings, fault=fault)
    return LegWalker(subject, leg, backend="leg-direct", sink=sink,
                     stall_at_s=fault.at_s if fault is not None and fault.fault.value == "tuner-stall" else None)
