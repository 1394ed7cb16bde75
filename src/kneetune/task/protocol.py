"""The trial protocol's settings, events and record (the trial loop is :func:`kneetune.experiment.trial.run_trial`).

By default the protocol is the authors' reading (docs/protocol-facts.md):

* duration errors are fractions of the target gait cycle (:mod:`kneetune.task.problem`);
* success is counted per phase, 8 of the last 10 updates inside the tolerance
  (:mod:`kneetune.task.success`);
* a safety violation resets only the phases that violated to their initial
  impedance (a fall resets all four; a violation right after a partial reset
  resets all four, as in the authors' program);
* the action of a phase is not scaled while it is inside its tolerance
  (``inside_action_scale = 1``).

kneetune's first reading (durations relative to each phase, the joint
success rule, all four phases reset on any violation) stays available through
``Bounds.duration_reference = "phase"``, ``success_criterion = "joint"`` and
``reset = "all"``.

The trial loop (:func:`kneetune.experiment.trial.run_trial`) is ten lines over
the environment (:class:`~kneetune.task.env.TuningEnv`), which owns
measurement, noise, resets and success.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

import numpy as np
from numpy.typing import NDArray

from kneetune.impedance import Impedance
from kneetune.task.success import SuccessCriterion
from kneetune.validate import check_flag, check_number

Array = NDArray[np.float64]

EVENT_START = "start"
EVENT_OK = "ok"
EVENT_SAFETY = "reset_safety"
EVENT_FALL = "reset_fall"
EVENT_SUCCESS = "success"


class ResetRule(StrEnum):
    PHASE = "phase"  #: reset only the phases that left their safety box (the authors)
    ALL = "all"  #: reset all four phases on any violation


@dataclass(frozen=True)
class ProtocolConfig:
    """Settings of the trial protocol (defaults: the authors' reading, see the module docstring)."""

    max_cycles: int = 500
    """Largest number of gait cycles of a trial (the papers: 500)."""
    success_window: int = 10
    """Number of most recent updates a success window looks at."""
    success_required: int = 8
    """How many of them must be inside the tolerance (8: the authors' tracking program,
    the dHDP and PICE papers; 10: the FPI paper's 'ten consecutive')."""
    success_criterion: str = "phase"
    """``phase``: each phase converges on its own window and the trial succeeds when all
    four have (the dHDP paper); ``simultaneous``: the four windows on the same update
    (the authors' programs); ``joint``: all four inside on the same updates."""
    cycles_per_update: int = 1
    """Gait cycles averaged per tuner update (PICE paper: 4)."""
    reset: str = "phase"
    """``phase``: a safety violation resets only the violating phases to their initial
    impedance (the authors); ``all``: every violation resets all four.  A fall always
    resets all four."""
    reset_escalation: bool = True
    """With ``reset = "phase"``: a violation on the update right after a partial reset
    resets all four phases (the authors' program: 'if the walker still violates')."""
    inside_action_scale: float = 1.0
    """Factor on a phase's action while that phase is inside its tolerance: 1 = off (the
    papers' tuners), 0 = hold.  (One of the authors' programs scaled by 0.2 on an
    in-between status; its intent is unclear, see authors-protocol-facts.md.)"""
    saturate_states: bool = False
    """Give the tuner next states saturated at the safety box (|x_i| <= 1), the domain of
    the learning problem; the record keeps the measured states."""

    def __post_init__(self) -> None:
        for name in ("max_cycles", "success_window", "success_required", "cycles_per_update"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or not 1 <= v <= 100_000:
                raise ValueError(f"protocol {name} = {v!r} must be an integer in [1, 100000]")
        if self.success_required > self.success_window:
            raise ValueError(
                f"protocol success_required = {self.success_required} exceeds success_window = {self.success_window}"
            )
        if self.cycles_per_update > self.max_cycles:
            raise ValueError(f"cycles_per_update = {self.cycles_per_update} exceeds max_cycles = {self.max_cycles}")
        if self.success_criterion not in tuple(SuccessCriterion):
            raise ValueError(
                f"protocol success_criterion {self.success_criterion!r} is not one of {', '.join(SuccessCriterion)}"
            )
        if self.reset not in tuple(ResetRule):
            raise ValueError(f"protocol reset {self.reset!r} is not one of {', '.join(ResetRule)}")
        check_number("protocol inside_action_scale", self.inside_action_scale, 0.0, 1.0)
        for name in ("reset_escalation", "saturate_states"):
            check_flag(f"protocol {name}", getattr(self, name))


@dataclass
class TrialRecord:
    """Everything a trial produced; one row per measured update (arrays of equal length)."""

    cycle: list[int] = field(default_factory=list)  #: gait cycles walked up to this update
    event: list[str] = field(default_factory=list)
    impedance: list[Array] = field(default_factory=list)  #: (12,) impedance walked
    #: (12,) impedance the device rendered, per update, when the simulator reports it (a leg:
    #: :class:`~kneetune.sim.simulator.RendersImpedance`); empty on the simulators, which render exactly
    rendered_impedance: list[Array] = field(default_factory=list)
    peak_error_rad: list[Array] = field(default_factory=list)  #: (4,) true (noise-free) features
    duration_error_frac: list[Array] = field(default_factory=list)  #: (4,) fraction of the duration reference
    state: list[Array] = field(default_factory=list)  #: observed scaled state (STATE_SHAPE)
    action: list[Array] = field(default_factory=list)  #: scaled action commanded after this update (ACTION_SHAPE)
    cost: list[Array] = field(default_factory=list)  #: (4,)
    inside: list[bool] = field(default_factory=list)  #: all four phases inside the tolerance
    phase_inside: list[NDArray[np.bool_]] = field(default_factory=list)  #: (4,)
    reset_phases: list[NDArray[np.bool_]] = field(default_factory=list)  #: (4,) phases reset after this update
    success: bool = False
    tuning_cycles: int | None = None
    resets: int = 0  #: updates that reset at least one phase (falls included)
    phase_resets: NDArray[np.int64] = field(default_factory=lambda: np.zeros(4, dtype=np.int64))
    falls: int = 0
    tuner_failures: int = 0  #: updates whose action had a non-finite component (held instead)
    cycles_run: int = 0
    criterion: str = SuccessCriterion.PHASE.value
    phase_converged_cycle: list[int | None] = field(default_factory=lambda: [None] * 4)
    initial_impedance: Impedance | None = None
    final_impedance: Impedance | None = None
    initial_profile_rad: Array | None = None
    final_profile_rad: Array | None = None
    tuner_stats: dict[str, Any] = field(default_factory=dict)
    #: with a per-cycle target (tracking): the target of each update (4,) [rad], [s] (else empty)
    target_peak_rad: list[Array] = field(default_factory=list)
    target_duration_s: list[Array] = field(default_factory=list)
    initial_target_profile_rad: Array | None = None
    final_target_profile_rad: Array | None = None

    def rms_errors(self, which: str) -> tuple[float, float]:
        """RMS over the 4 phases of (peak error [deg], duration error [%]) of the
        first (``initial``) or last (``final``) measured update."""
        rows = [i for i, p in enumerate(self.peak_error_rad) if np.all(np.isfinite(p))]
        if not rows:
            return math.nan, math.nan
        i = rows[0] if which == "initial" else rows[-1]
        p = np.degrees(self.peak_error_rad[i])
        d = 100.0 * self.duration_error_frac[i]
        return float(np.sqrt(np.mean(p * p))), float(np.sqrt(np.mean(d * d)))


ProgressCallback = Callable[[int, TrialRecord], None]


