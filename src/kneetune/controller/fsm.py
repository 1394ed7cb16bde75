"""Finite-state impedance controller (FS-IC) of one knee.

Four phases in a ring, STF -> STE -> SWF -> SWE -> STF (FPI paper Sec. II,
dHDP paper Sec. II; thresholds in :class:`~kneetune.phases.FsmThresholds`).
In each phase the knee follows the impedance law (FPI eq. (2), written with the
restoring sign of the flexion-positive convention)::

    torque = -(K (theta - theta_e) + B omega)

The controller is time-driven but never reads a clock: the caller passes the
time ``t_s`` of every call.  It updates at ``rate_hz`` (default 300 Hz) and
holds the last torque between updates (zero-order hold), so it can be called
at any rate: by a simulator's physics loop or by a hardware loop.  At most one
phase transition happens per update, so every phase lasts at least one
control period.  The velocity smoother follows the authors' code:
``s <- (s + omega) / 2`` at each update.

The same object runs the intact knee (fixed impedance) and the prosthetic
knee (the impedance being tuned; :meth:`set_impedance` takes effect at the
next update).

The transition predicates are a :class:`TransitionRule`: by default the
papers' rule (:class:`TwoFootRule`, which reads the other foot's load);
:mod:`kneetune.controller.prosthesis_fsm` has a rule that reads only the
prosthesis' own sensors, as Open-Source Leg controllers do.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

from kneetune.impedance import Impedance
from kneetune.phases import FsmThresholds, Phase


@dataclass(frozen=True, slots=True)
class FsmState:
    """Snapshot of the controller after an update."""

    phase: Phase
    torque_nm: float
    smoothed_rate_rad_per_s: float
    transitioned: bool


@dataclass(frozen=True, slots=True)
class FsmSnapshot:
    """Everything :meth:`FsmImpedanceController.restore` needs to continue
    bit-identically from an earlier moment (the impedance excepted: it is
    an input, set with :meth:`~FsmImpedanceController.set_impedance`)."""

    phase: int
    smoothed_rate_rad_per_s: float
    torque_nm: float
    next_update_s: float  #: time of the next scheduled update
    transitioned: bool


def leaves_stance_flexion(th: FsmThresholds, knee: float, rate: float, smooth: float, other_n: float) -> bool:
    """STF -> STE: flexed past the stance threshold, flexion stopped, other foot off."""
    return (
        knee > th.stance_flexion_min_rad
        and rate <= th.rate_threshold_rad_per_s
        and smooth <= th.rate_threshold_rad_per_s
        and other_n <= th.force_off_n
    )


def leaves_stance_extension(th: FsmThresholds, other_n: float) -> bool:
    """STE -> SWF: the other foot strikes the ground."""
    return other_n > th.force_on_n


def leaves_swing_flexion(th: FsmThresholds, knee: float, rate: float, smooth: float) -> bool:
    """SWF -> SWE: flexed past the swing threshold and flexion stopped."""
    return (
        knee > th.swing_flexion_min_rad
        and rate <= th.rate_threshold_rad_per_s
        and smooth <= th.rate_threshold_rad_per_s
    )


def leaves_swing_extension(th: FsmThresholds, own_n: float) -> bool:
    """SWE -> STF: own heel strike."""
    return own_n > th.force_on_n


class TransitionRule(Protocol):
    """When the FSM leaves its current phase (pure predicate over one observation)."""

    def leaves(
        self, phase: int, knee_rad: float, rate: float, smooth: float, own_n: float, other_n: float
    ) -> bool:
        """True when the FSM leaves ``phase`` (an int 0..3) at this update."""
        ...


class TwoFootRule:
    """The papers' rule: STF -> STE and STE -> SWF read the other foot's load."""

    def __init__(self, thresholds: FsmThresholds) -> None:
        self._th = thresholds

    def leaves(
        self, phase: int, knee_rad: float, rate: float, smooth: float, own_n: float, other_n: float
    ) -> bool:
        th = self._th
        if phase == 0:
            return leaves_stance_flexion(th, knee_rad, rate, smooth, other_n)
        if phase == 1:
            return leaves_stance_extension(th, other_n)
        if phase == 2:
            return leaves_swing_flexion(th, knee_rad, rate, smooth)
        return leaves_swing_extension(th, own_n)


class FsmImpedanceController:
    """FS-IC for one knee.  See the module docstring for conventions."""

    def __init__(
        self,
        impedance: Impedance,
        thresholds: FsmThresholds,
        *,
        initial_phase: Phase,
        rate_hz: float = 300.0,
        max_torque_nm: float = math.inf,
        rule: TransitionRule | None = None,
    ) -> None:
        if not (math.isfinite(rate_hz) and 50.0 <= rate_hz <= 10_000.0):
            raise ValueError(f"control rate {rate_hz} Hz is outside [50, 10000] Hz")
        if not max_torque_nm > 0:
            raise ValueError(f"max_torque_nm = {max_torque_nm} must be positive")
        self._rule = TwoFootRule(thresholds) if rule is None else rule
        self._period = 1.0 / rate_hz
        self._initial_phase = initial_phase
        self._max_torque = max_torque_nm
        self._gains = self._unpack(impedance)
        self._pending: tuple[tuple[float, float, float], ...] | None = None
        self.reset(0.0)

    @staticmethod
    def _unpack(impedance: Impedance) -> tuple[tuple[float, float, float], ...]:
        return tuple(
            (p.stiffness_nm_per_rad, p.damping_nms_per_rad, p.equilibrium_rad) for p in impedance.phases
        )

    @property
    def period_s(self) -> float:
        return self._period

    @property
    def phase(self) -> Phase:
        return Phase(self._phase)

    @property
    def phase_index(self) -> int:
        """The current phase as its int value (cheap; for per-tick loops)."""
        return self._phase

    @property
    def torque_nm(self) -> float:
        return self._torque

    @property
    def smoothed_rate_rad_per_s(self) -> float:
        """The smoothed knee rate after the last update (cheap; for per-tick loops)."""
        return self._smooth

    def snapshot(self) -> FsmSnapshot:
        """The controller's internal state (phase, smoothed rate, held torque, tick schedule)."""
        return FsmSnapshot(self._phase, self._smooth, self._torque, self._next_update, self._transitioned)

    def restore(self, snapshot: FsmSnapshot) -> None:
        """Continue from ``snapshot``; the impedance (in use and pending) is left as it is."""
        if not 0 <= snapshot.phase <= 3:
            raise ValueError(f"snapshot phase {snapshot.phase} is outside [0, 3]")
        self._phase = snapshot.phase
        self._smooth = snapshot.smoothed_rate_rad_per_s
        self._torque = snapshot.torque_nm
        self._next_update = snapshot.next_update_s
        self._transitioned = snapshot.transitioned

    @property
    def gains(self) -> tuple[float, float, float]:
        """(K, B, theta_e) of the current phase, as used by the last update."""
        return self._gains[self._phase]

    def phase_gains(self, phase: int) -> tuple[float, float, float]:
        """(K, B, theta_e) of ``phase`` in the impedance in use."""
        return self._gains[phase]

    def reset(self, t_s: float, phase: Phase | None = None) -> None:
        self._phase = int(self._initial_phase if phase is None else phase)
        self._smooth = 0.0
        self._torque = 0.0
        self._next_update = t_s
        self._transitioned = False

    def set_impedance(self, impedance: Impedance) -> None:
        """Use ``impedance`` from the next update on (validated by the caller)."""
        self._pending = self._unpack(impedance)

    def update(
        self,
        t_s: float,
        knee_rad: float,
        knee_vel_rad_per_s: float,
        own_foot_force_n: float,
        other_foot_force_n: float,
    ) -> float:
        """Torque command [N m, flexion positive] at time ``t_s``.

        Between control ticks the previous torque is returned unchanged.
        """
        if t_s + 1e-12 < self._next_update:
            self._transitioned = False
            return self._torque
        # schedule on the fixed grid, so jitter in the caller does not drift it
        self._next_update += self._period * max(1, math.floor((t_s - self._next_update) / self._period) + 1)
        if self._pending is not None:
            self._gains = self._pending
            self._pending = None
        rate = knee_vel_rad_per_s
        self._smooth = 0.5 * (self._smooth + rate)
        p = self._phase
        leave = self._rule.leaves(p, knee_rad, rate, self._smooth, own_foot_force_n, other_foot_force_n)
        if leave:
            p = (p + 1) % 4
            self._phase = p
        self._transitioned = leave
        k, b, eq = self._gains[p]
        torque = -(k * (knee_rad - eq) + b * rate)
        if not math.isfinite(torque):
            raise ValueError(
                f"non-finite knee torque at t = {t_s:.4f} s (knee {knee_rad}, rate {rate}): "
                "the sensor readings are not finite"
            )
        m = self._max_torque
        self._torque = m if torque > m else (-m if torque < -m else torque)
        return self._torque

    def state(self) -> FsmState:
        return FsmState(Phase(self._phase), self._torque, self._smooth, self._transitioned)
