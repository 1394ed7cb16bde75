"""The small typed Protocols between simulator, controller, tuner and experiment."""

from __future__ import annotations

from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from kneetune.impedance import Impedance
from kneetune.sim.results import EvaluationMode, WalkResult
from kneetune.subjects.model import Subject
from kneetune.subjects.variation import GaitVariation


class Simulator(Protocol):
    """A simulated person walking with a powered prosthetic knee."""

    @property
    def backend(self) -> str: ...

    @property
    def subject(self) -> Subject: ...

    def walk(
        self,
        impedance: Impedance,
        *,
        cycles: int = 1,
        mode: EvaluationMode = EvaluationMode.EPISODIC,
        variation: GaitVariation | None = None,
        keep_traces: bool = False,
    ) -> WalkResult:
        """Walk ``cycles`` measured gait cycles with the prosthetic knee at
        ``impedance`` (validated against the subject's admissible range).
        A fall is returned as ``fell=True``, never raised."""
        ...


class RendersImpedance(Protocol):
    """A simulator whose device renders the commanded impedance only approximately (a leg).

    :class:`~kneetune.task.env.TuningEnv` records what it reports beside
    the impedance the tuner commanded (``TrialRecord.rendered_impedance``).
    """

    def rendered_impedance(self) -> NDArray[np.float64] | None:
        """The (12,) impedance (phase order, K, B, theta_e; SI) the device rendered in the
        last measured cycle of the last walk, each phase at its last tick; None before any."""
        ...


class HearsResets(Protocol):
    """A simulator told of the protocol's safety resets (the clinic's walker).

    :class:`~kneetune.task.env.TuningEnv` calls it when an update's safety test
    has reset phases to the reset impedance, before that impedance is walked; a
    fall's reset is not announced (the walker restarts after a fall anyway).
    """

    def notify_safety_reset(self, phases: NDArray[np.bool_]) -> None:
        """``phases`` (4,): the phases reset to the reset impedance."""
        ...


class Controller(Protocol):
    """Observation and time in, torque out (no clock, no simulator import)."""

    def reset(self, t_s: float) -> None: ...

    def update(
        self,
        t_s: float,
        knee_rad: float,
        knee_vel_rad_per_s: float,
        own_foot_force_n: float,
        other_foot_force_n: float,
    ) -> float: ...


class PhaseLearner(Protocol):
    """One phase's tuner: scaled state in, scaled action out, learns from transitions."""

    def act(self, state: NDArray[np.float64], rng: np.random.Generator) -> NDArray[np.float64]:
        """Action (3,) for the scaled state (2,); may include exploration noise."""
        ...

    def observe(
        self,
        state: NDArray[np.float64],
        action: NDArray[np.float64],
        cost: float,
        next_state: NDArray[np.float64],
    ) -> None:
        """Learn from one transition; ``action`` is the action actually applied
        (after the protocol's clipping to ``|u_i| <= 1``)."""
        ...
