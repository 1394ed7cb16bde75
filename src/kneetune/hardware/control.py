"""The control loop: one tick of the prosthesis controller, and the loop around it.

Each tick (:meth:`ControlLoop.tick`), at leg time ``t = tick / rate``:

1. read every sensor (:class:`~kneetune.hardware.io.LegIO`); an SDK
   exception trips the supervisor;
2. the supervisor checks the readings and the loop timing
   (:mod:`kneetune.hardware.supervisor`);
3. ``FsmImpedanceController.update`` (the same FSM as in simulation; the
   torque it computes is not used: the actpack renders the impedance);
4. at a heel strike (SWE -> STF), the tuner's next impedance is taken from
   the mailbox, validated against the subject's admissible range and used
   from the next tick; a tuner that has not answered by the heel strike at
   which an answer is due keeps the last validated impedance, and after
   ``tuner_max_misses`` such heel strikes the initial impedance comes back;
5. the command limiter (:mod:`kneetune.hardware.limits`);
6. the actpack in IMPEDANCE mode with the limited K, B, theta_e;
7. one row into the preallocated ring (:mod:`kneetune.hardware.shm`).

On a trip the safe impedance (theta_e at the supervisor's safe angle) is
commanded in the same tick, the trip latches and is recorded as an event.

The update cadence with a tuner: impedance ``c`` is applied at heel strike
``h``; the cycle ``h .. h+1`` (the first walked entirely at ``c``) is the
measured one; the tuner answers during cycle ``h+1 .. h+2`` and its answer
is due at heel strike ``h+2``.  So one update takes two gait cycles on a leg.

The loop never allocates containers, runs no logger and no tuner, and does
no file I/O; the cyclic garbage collector is off while it runs.  (Python
floats are objects: "allocation-free" here means no per-tick containers,
arrays or strings.)
"""

from __future__ import annotations

import gc
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from kneetune.controller.fsm import FsmImpedanceController
from kneetune.hardware.io import LegIO, SdkError
from kneetune.hardware.limits import CommandLimiter, CommandLimits
from kneetune.hardware.shm import (
    COL,
    EVENT_TRIP,
    EVENT_TUNER_MISS,
    EVENT_TUNER_REVERT,
    S_DUE,
    S_HEARTBEAT,
    S_HEEL_STRIKES,
    S_LAST_GOOD,
    S_MISSES,
    S_REVERTS,
    S_SAFE_THETA,
    S_STARTED,
    S_STATE,
    S_STOP_REQUEST,
    S_TRIP,
    S_TRIP_TICK,
    S_WALL,
    STATE_RUNNING,
    STATE_TRIPPED,
    Mailbox,
    Ring,
    Status,
)
from kneetune.hardware.supervisor import Supervisor, SupervisorConfig, Trip
from kneetune.impedance import Impedance, ImpedanceRange
from kneetune.phases import Phase


@dataclass(frozen=True)
class ControlConfig:
    """Settings of the control loop."""

    rate_hz: float = 300.0
    """Control rate [Hz]."""
    limits: CommandLimits = field(default_factory=CommandLimits)
    supervisor: SupervisorConfig = field(default_factory=SupervisorConfig)
    max_heel_strikes: int = 1_000_000
    """Stop after this many heel strikes."""
    hold_after_trip_s: float = 0.5
    """Keep ticking in the safe state this long after a trip, then stop."""
    rendezvous_s: float = 0.0
    """Unpaced (fast) virtual leg only: wall time to wait at a heel strike for an answer
    that is due (leg time stands still meanwhile); 0: never wait (a real leg)."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate_hz) and 50.0 <= self.rate_hz <= 2000.0):
            raise ValueError(f"control rate_hz = {self.rate_hz} is outside [50, 2000] Hz")
        if self.limits.rate_hz != self.rate_hz:
            raise ValueError(f"limits.rate_hz = {self.limits.rate_hz} differs from rate_hz = {self.rate_hz}")
        if isinstance(self.max_heel_strikes, bool) or not (isinstance(self.max_heel_strikes, int)
                                                            and self.max_heel_strikes >= 1):
            raise ValueError(f"max_heel_strikes = {self.max_heel_strikes!r} must be an integer >= 1")
        if not (math.isfinite(self.hold_after_trip_s) and self.hold_after_trip_s >= 0):
            raise ValueError(f"hold_after_trip_s = {self.hold_after_trip_s} must be >= 0")
        if not (math.isfinite(self.rendezvous_s) and 0 <= self.rendezvous_s <= 60):
            raise ValueError(f"rendezvous_s = {self.rendezvous_s} must be in [0, 60] s")


class ControlLoop:
    """One prosthesis controller on one :class:`LegIO`; :meth:`tick` is called at the control rate."""

    def __init__(
        self,
        io: LegIO,
        fsm: FsmImpedanceController,
        config: ControlConfig,
        impedance_range: ImpedanceRange,
        initial: Impedance,
        ring: Ring,
        mailbox: Mailbox,
        status: Status,
        *,
        fault_tick: Callable[[], int] | None = None,
        wall: Callable[[], float] = time.monotonic,
    ) -> None:
        impedance_range.validate(initial)
        self.io = io
        self.fsm = fsm
        self.config = config
        self.range = impedance_range
        self.initial = initial
        self.ring = ring
        self.mailbox = mailbox
        self.status = status
        self.limiter = CommandLimiter(config.limits)
        self.supervisor = Supervisor(config.supervisor, 1.0 / config.rate_hz)
        self._fault_tick = fault_tick or (lambda: -1)
        self._wall = wall
        self._dt = 1.0 / config.rate_hz
        self._safe = (config.supervisor.safe_stiffness_nm_per_rad, config.supervisor.safe_damping_nms_per_rad)
        self._max_misses = config.supervisor.tuner_max_misses
        self._hold_ticks = int(round(config.hold_after_trip_s * config.rate_hz))
        self.cmd_id = 0
        self.heel_strikes = 0
        self.misses = 0
        self.reverts = 0
        self._applied_at = -1  # heel strike at which the active command was applied
        self._measure = 1  # gait cycles the tuner measures at the active command
        self._awaiting = False
        self._resets = 0
        self._tripped_ticks = -1
        self.rejected = 0

    # -- lifecycle -----------------------------------------------------------------
    def start(self) -> None:
        io = self.io
        io.start()
        io.read()
        self.fsm.reset(0.0, Phase.STF)
        self.fsm.set_impedance(self.initial)
        self.limiter.reset(io.angle_rad)
        self.supervisor.reset(io.angle_rad)
        self._resets = io.resets
        self._first = True
        self.status.a[S_STATE] = STATE_RUNNING

    def safe_stop(self) -> None:
        """Command the safe impedance at the last good angle, then stop the devices."""
        sv = self.supervisor
        theta = sv.safe_theta if sv.tripped else sv.last_good
        if not math.isfinite(theta):
            theta = 0.0
        try:
            self.io.command(self._safe[0], self._safe[1], theta)
        except SdkError:
            pass
        self.io.stop()

    # -- one tick ------------------------------------------------------------------
    def tick(self, k: int, late_ms: float, period_s: float) -> bool:
        """Run tick ``k``; False when the loop should stop."""
        t0 = self._wall()
        t = k * self._dt
        io = self.io
        sv = self.supervisor
        st = self.status.a
        if not self._first:
            try:
                io.read()
            except SdkError:
                sv.trip(Trip.SDK_ERROR)
        self._first = False
        if not sv.tripped:
            if io.resets != self._resets:  # the virtual walker fell and restarted at a heel strike
                self._resets = io.resets
                self.fsm.reset(t, Phase.STF)
                self.limiter.reset(io.angle_rad)
                sv.reset(io.angle_rad)
            sv.check(io.angle_rad, io.velocity_rad_per_s, io.motor_angle_rad, period_s, io.torque_nm)
        fsm = self.fsm
        if sv.tripped:
            if self._tripped_ticks < 0:
                self._tripped_ticks = 0
                st[S_STATE] = STATE_TRIPPED
                st[S_TRIP] = int(sv.tripped)
                st[S_TRIP_TICK] = k
                st[S_SAFE_THETA] = sv.safe_theta
                self.status.add_event(EVENT_TRIP, t, int(sv.tripped), self._fault_tick(), k)
            try:
                io.command(self._safe[0], self._safe[1], sv.safe_theta)
            except SdkError:
                pass
            self._tripped_ticks += 1
            kt, bt, tht = self._safe[0], self._safe[1], sv.safe_theta
            kc, bc, thc = kt, bt, tht
            active = 0
            keep = self._tripped_ticks <= self._hold_ticks
        else:
            prev = fsm.phase_index
            fsm.update(t, io.angle_rad, io.velocity_rad_per_s, io.own_load_n, io.other_load_n)
            ph = fsm.phase_index
            switched = ph != prev
            if switched and ph == 0:
                self._heel_strike(t)
            kt, bt, tht = fsm.gains
            lim = self.limiter
            lim.limit(switched, io.angle_rad, io.velocity_rad_per_s, kt, bt, tht)
            kc, bc, thc, active = lim.k, lim.b, lim.theta_e, lim.active
            try:
                io.command(kc, bc, thc)
            except SdkError:
                sv.trip(Trip.SDK_ERROR)
            st[S_LAST_GOOD] = sv.last_good
            keep = self.heel_strikes < self.config.max_heel_strikes and st[S_STOP_REQUEST] == 0
        # one row into the ring
        c = self.ring.cols
        i = self.ring.count % self.ring.capacity
        c[COL["t_s"]][i] = t
        c[COL["tick"]][i] = k
        c[COL["late_ms"]][i] = late_ms
        c[COL["period_ms"]][i] = period_s * 1e3
        c[COL["phase"]][i] = fsm.phase_index
        c[COL["angle_rad"]][i] = io.angle_rad
        c[COL["velocity_rad_per_s"]][i] = io.velocity_rad_per_s
        c[COL["motor_angle_rad"]][i] = io.motor_angle_rad
        c[COL["load_own_n"]][i] = io.own_load_n
        c[COL["load_other_n"]][i] = io.other_load_n
        c[COL["k_target"]][i] = kt
        c[COL["b_target"]][i] = bt
        c[COL["theta_e_target"]][i] = tht
        c[COL["k_cmd"]][i] = kc
        c[COL["b_cmd"]][i] = bc
        c[COL["theta_e_cmd"]][i] = thc
        c[COL["k_rendered"]][i] = io.rendered_k
        c[COL["b_rendered"]][i] = io.rendered_b
        c[COL["theta_e_rendered"]][i] = io.rendered_theta_e
        c[COL["torque_nm"]][i] = io.torque_nm
        c[COL["current_a"]][i] = io.current_a
        c[COL["case_temp_c"]][i] = io.case_temp_c
        c[COL["winding_temp_c"]][i] = io.winding_temp_c
        c[COL["supervisor"]][i] = int(sv.tripped)
        c[COL["limits_active"]][i] = active
        c[COL["cmd_id"]][i] = self.cmd_id
        c[COL["heel_strikes"]][i] = self.heel_strikes
        c[COL["plant_resets"]][i] = self._resets
        c[COL["tuner_misses"]][i] = self.misses
        c[COL["compute_us"]][i] = (self._wall() - t0) * 1e6
        self.ring.commit()
        st[S_DUE] = t0 - late_ms * 1e-3
        st[S_HEARTBEAT] = k + 1
        st[S_WALL] = self._wall()
        return keep

    def _heel_strike(self, t: float) -> None:
        self.heel_strikes += 1
        st = self.status.a
        st[S_HEEL_STRIKES] = self.heel_strikes
        if self._applied_at >= 0 and self.heel_strikes <= self._applied_at + self._measure:
            if self.heel_strikes == self._applied_at + self._measure:
                self._awaiting = True  # the measured cycles are complete: an answer is due at the next heel strike
            return
        new = self.mailbox.poll()
        if new is None and self._awaiting and self.misses == 0 and self.config.rendezvous_s > 0:
            deadline = self._wall() + self.config.rendezvous_s
            while new is None and self._wall() < deadline and st[S_STOP_REQUEST] == 0:
                time.sleep(0.0002)
                st[S_WALL] = self._wall()  # alive while waiting: the watchdog must not take over
                new = self.mailbox.poll()
        if new is not None:
            cmd_id, values, cycles = new
            try:
                imp = self.range.validate(Impedance.from_vector(values))
            except ValueError:
                self.rejected += 1  # never applied: keep the last validated impedance
            else:
                self.fsm.set_impedance(imp)
                self.cmd_id = cmd_id
                self._applied_at = self.heel_strikes
                self._measure = cycles
                self._awaiting = False
                self.misses = 0
                st[S_MISSES] = 0
                return
        if self._awaiting:
            self.misses += 1
            st[S_MISSES] = self.misses
            self.status.add_event(EVENT_TUNER_MISS, t, self.misses, -1, int(st[S_HEARTBEAT]))
            if self.misses == self._max_misses:
                self.fsm.set_impedance(self.initial)
                self.cmd_id = 0  # the initial impedance
                self.reverts += 1
                st[S_REVERTS] = self.reverts
                self.status.add_event(EVENT_TUNER_REVERT, t, 0, -1, int(st[S_HEARTBEAT]))


# -- pacing ---------------------------------------------------------------------------
class RealtimePacer:
    """Deadline loop on the monotonic clock: tick ``k`` starts at ``t0 + k / rate``.

    Sleeps to each absolute deadline (no busy wait: the machine is shared), so
    a late tick does not shift the grid.
    """

    def __init__(self, rate_hz: float, clock: Callable[[], float] = time.perf_counter,
                 sleep: Callable[[float], None] = time.sleep) -> None:
        self._dt = 1.0 / rate_hz
        self._clock = clock
        self._sleep = sleep
        self._t0 = 0.0
        self._prev = 0.0

    paced = True

    def start(self) -> None:
        self._t0 = self._clock()
        self._prev = self._t0 - self._dt

    def wait(self, k: int) -> tuple[float, float]:
        """Sleep until tick ``k``'s deadline; (lateness [ms], period since the previous tick [s])."""
        deadline = self._t0 + k * self._dt
        now = self._clock()
        if now < deadline:
            self._sleep(deadline - now)
            now = self._clock()
        period = now - self._prev
        self._prev = now
        return (now - deadline) * 1e3, period


class FreeRunPacer:
    """No pacing (the fast virtual leg): ticks follow each other at once."""

    paced = False

    def start(self) -> None:
        pass

    def wait(self, k: int) -> tuple[float, float]:
        return 0.0, 0.0


def run_loop(loop: ControlLoop, pacer: RealtimePacer | FreeRunPacer, *, stop: Callable[[], bool],
             max_ticks: int | None = None, before_tick: Callable[[int], None] | None = None,
             hist: NDArray[np.float64] | None = None) -> int:
    """Run ticks until the loop asks to stop, ``stop()`` is true or ``max_ticks``; return ticks run.

    ``hist``: a preallocated histogram of tick periods in 10 us bins (paced loops)."""
    loop.start()
    gc.collect()
    gc.disable()
    try:
        pacer.start()
        k = 0
        while max_ticks is None or k < max_ticks:
            late, period = pacer.wait(k)
            if hist is not None and k > 0:
                b = int(period * 1e5)
                hist[b if b < len(hist) else len(hist) - 1] += 1
            if stop():
                break
            if before_tick is not None:
                before_tick(k)
            if not loop.tick(k, late, period):
                k += 1
                break
            k += 1
    finally:
        gc.enable()
    return k


def wait_started(status: Status, timeout_s: float, stop: Callable[[], bool] | None = None) -> bool:
    """Fast mode: wait for the tuner's first command before walking (deterministic start);
    False on the timeout or when ``stop()`` is true (the parent is gone)."""
    end = time.monotonic() + timeout_s
    while status.a[S_STARTED] == 0 and status.a[S_STOP_REQUEST] == 0:
        if time.monotonic() > end or (stop is not None and stop()):
            return False
        time.sleep(0.0005)
    return True

