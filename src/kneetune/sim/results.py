"""Value types returned by a walking simulation."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np
from numpy.typing import NDArray

from kneetune.features import GaitCycle, KneeSignals


class EvaluationMode(StrEnum):
    """How a simulator turns an impedance into measured gait cycles.

    * ``episodic``: every measured cycle comes from a fresh simulation (as the
      papers did), started as :class:`EpisodeStart` says.
    * ``continuous``: one simulation of N consecutive cycles; impedance
      changes take effect at the prosthetic heel strike.
    """

    EPISODIC = "episodic"
    CONTINUOUS = "continuous"


class EpisodeStart(StrEnum):
    """Where an episodic evaluation starts, and so what its measured cycle follows.

    * ``heel_strike`` (default): at the subject's *nominal heel strike*, the
      full simulation state (physics and both FSM controllers) at the
      prosthetic heel strike that starts the ``lead_in`` measured cycle when
      the subject walks at its nominal impedance (under the evaluation's
      gait variation), hip clock aligned.  The measured cycle is the one that
      starts there, so every feature is caused by the impedance under test
      in the cycle's own order (FPI paper, Sec. V: "the initial state of
      phase i + 1 is the end state of phase i"), and a walk simulates one
      cycle instead of a lead-in and a cycle.
    * ``lead_in``: from the subject's hand-set initial state (t = 0), with
      the impedance under test from the start; the measured cycle is the
      subject's ``measured_cycle`` (by default the first complete prosthetic
      cycle, from the first heel strike to the second).  Its stance follows a
      swing that already ran under the impedance under test.
    """

    HEEL_STRIKE = "heel_strike"
    LEAD_IN = "lead_in"


@dataclass(frozen=True)
class Trace:
    """Signals sampled at the control rate (one row per control tick)."""

    t_s: NDArray[np.float64]
    knee_rad: NDArray[np.float64]  #: (n, 2): prosthetic (right), intact (left)
    knee_vel_rad_per_s: NDArray[np.float64]  #: (n, 2)
    smoothed_rate_rad_per_s: NDArray[np.float64]  #: (n, 2) the FSMs' smoothed knee rates after the update
    phase: NDArray[np.int8]  #: (n, 2) FSM phase after the update at t
    foot_force_n: NDArray[np.float64]  #: (n, 2) vertical ground force on each foot
    torque_nm: NDArray[np.float64]  #: (n, 2) commanded knee torque, flexion positive
    pelvis_height_m: NDArray[np.float64]
    hip_rad: NDArray[np.float64]  #: (n, 2) hip flexion angles (right, left)
    #: (n, 2) height of each foot sphere's lowest point above the ground [m]
    #: (negative: penetrating), from the pelvis height, hip and knee angles
    foot_clearance_m: NDArray[np.float64]

    def knee(self, side: int) -> KneeSignals:
        """The signals of one knee (0: prosthetic, right; 1: intact, left) for feature extraction."""
        other = 1 - side
        return KneeSignals(
            t_s=self.t_s, theta_rad=self.knee_rad[:, side], rate_rad_per_s=self.knee_vel_rad_per_s[:, side],
            smoothed_rate_rad_per_s=self.smoothed_rate_rad_per_s[:, side], phase=self.phase[:, side],
            own_force_n=self.foot_force_n[:, side], other_force_n=self.foot_force_n[:, other],
            own_clearance_m=self.foot_clearance_m[:, side], other_clearance_m=self.foot_clearance_m[:, other],
        )


@dataclass(frozen=True)
class WalkResult:
    """Outcome of one call to :meth:`Simulator.walk`."""

    backend: str
    subject: str
    mode: EvaluationMode
    cycles: tuple[GaitCycle, ...]
    fell: bool
    fall_reason: str | None
    wall_s: float  #: wall time of the simulation itself (model building excluded)
    traces: tuple[Trace, ...] = field(default=(), repr=False)
    #: CPU time of the simulating thread over the same span as ``wall_s`` (0 where
    #: not measured); not in :meth:`to_dict`, which reports the walk, not the machine
    cpu_s: float = 0.0

    def to_dict(self) -> dict[str, object]:
        return {
            "backend": self.backend,
            "subject": self.subject,
            "mode": self.mode.value,
            "fell": self.fell,
            "fall_reason": self.fall_reason,
            "wall_s": self.wall_s,
            "cycles": [c.to_dict() for c in self.cycles],
        }
