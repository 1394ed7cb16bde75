"""What a physics backend must offer the shared control loop (:mod:`kneetune.sim.runner`).

A backend integrates the multibody model of a :class:`~kneetune.subjects.Subject`;
it knows nothing of the FSM, the features or the tuner.  Knee angles are
reported and knee torques accepted in the package convention (flexion
positive, radians, N m); the conversion to the engine's own coordinates
happens inside the backend.

A backend can also save the simulation at an observation and continue from
it later (:meth:`Physics.snapshot`, :meth:`Physics.restore`): that is how an
episodic evaluation starts at the subject's nominal heel strike
(:class:`~kneetune.sim.results.EpisodeStart`).  A snapshot is opaque to the
caller and only valid on the physics object (or one of the same backend and
subject) that made it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from kneetune.subjects.model import Subject
from kneetune.subjects.variation import GaitVariation


@dataclass(frozen=True, slots=True)
class Observation:
    """Sensor readings at one instant (the prosthesis' own sensors plus the other foot)."""

    t_s: float
    knee_right_rad: float
    knee_right_rate_rad_per_s: float
    knee_left_rad: float
    knee_left_rate_rad_per_s: float
    foot_right_force_n: float  #: vertical ground reaction force on the right foot, >= 0
    foot_left_force_n: float
    pelvis_height_m: float
    hip_right_rad: float
    hip_left_rad: float


class PhysicsSnapshot(Protocol):
    """A backend's saved simulation state (opaque outside its backend)."""

    @property
    def backend(self) -> str: ...

    @property
    def t_s(self) -> float:
        """Simulation time of the snapshot [s]."""
        ...

    @property
    def variation(self) -> GaitVariation:
        """The gait variation the hips follow in the saved simulation."""
        ...


class Physics(Protocol):
    """A backend's integrator for one subject."""

    name: str

    def reset(self, variation: GaitVariation) -> Observation:
        """Start a fresh simulation at the subject's initial state (t = 0)."""
        ...

    def advance(self, t_next_s: float, knee_torque_right_nm: float, knee_torque_left_nm: float) -> Observation:
        """Hold the knee torques (zero-order hold) and integrate to ``t_next_s``;
        the hips follow the subject's prescribed trajectory meanwhile."""
        ...

    def snapshot(self) -> PhysicsSnapshot:
        """The full simulation state at the last observation (after :meth:`reset`,
        :meth:`advance` or :meth:`restore`), including the backend's own
        counters and filtered sensor values."""
        ...

    def restore(self, snapshot: PhysicsSnapshot) -> Observation:
        """Continue from ``snapshot``; returns the observation it was taken at.

        MuJoCo continues bit-identically; OpenSim within the integrator's
        accuracy (a fresh integrator starts from the saved state)."""
        ...

    def close(self) -> None: ...


class PhysicsFactory(Protocol):
    def __call__(self, subject: Subject) -> Physics: ...
