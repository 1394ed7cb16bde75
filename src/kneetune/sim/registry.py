"""Backends by name, imported lazily (a missing engine names the extra to install)."""

from __future__ import annotations

from typing import Literal, get_args

from kneetune.extras import import_optional, is_installed, require
from kneetune.sim.physics import Physics
from kneetune.sim.results import EpisodeStart
from kneetune.sim.runner import LoopChoice, WalkingSimulator
from kneetune.subjects.model import Subject

BackendName = Literal["mujoco", "opensim"]
BACKENDS: tuple[str, ...] = get_args(BackendName)
#: the Python package each backend needs, and the extra of pyproject.toml that brings it (None: base install)
BACKEND_PACKAGES: dict[str, tuple[str, str | None]] = {"mujoco": ("mujoco", None), "opensim": ("opensim", "opensim")}
DEFAULT_BACKEND = "mujoco"


def make_physics(backend: str, subject: Subject) -> Physics:
    """The physics of ``subject`` on ``backend``, imported lazily."""
    if backend not in BACKEND_PACKAGES:
        raise ValueError(f"unknown backend {backend!r}; expected one of {', '.join(BACKENDS)}")
    module, extra = BACKEND_PACKAGES[backend]
    import_optional(module, extra=extra, needed_for=f"the {backend} backend")
    if backend == "opensim":
        if subject.foot is not None:
            raise ValueError(f"the footed walker {subject.name!r} runs on mujoco only so far (docs/simulation.md)")
        from kneetune.sim.opensim_backend import OpenSimPhysics

        return OpenSimPhysics(subject)
    if subject.foot is not None:
        from kneetune.sim.mujoco_foot import MujocoFootPhysics

        return MujocoFootPhysics(subject)
    from kneetune.sim.mujoco_backend import MujocoPhysics

    return MujocoPhysics(subject)


def make_simulator(
    backend: str,
    subject: Subject,
    *,
    start: EpisodeStart = EpisodeStart.HEEL_STRIKE,
    measure_intact: bool = True,
    loop: LoopChoice = "auto",
) -> WalkingSimulator:
    """A walking simulator of ``subject`` on ``backend`` ("mujoco" or "opensim");
    ``start``, ``measure_intact`` and ``loop``: see :class:`WalkingSimulator`."""
    return WalkingSimulator(subject, make_physics(backend, subject), start=start, measure_intact=measure_intact,
                            loop=loop)


def backend_available(backend: str) -> bool:
    """Whether ``backend``'s engine is installed (checked without importing it)."""
    return backend in BACKEND_PACKAGES and is_installed(BACKEND_PACKAGES[backend][0])


def require_backend(backend: str) -> None:
    """Before any work: ValueError for an unknown backend, :class:`~kneetune.extras.MissingExtraError`
    naming the extra for one that is not installed."""
    if backend not in BACKEND_PACKAGES:
        raise ValueError(f"unknown backend {backend!r}; expected one of {', '.join(BACKENDS)}")
    module, extra = BACKEND_PACKAGES[backend]
    require(module, extra=extra, needed_for=f"the {backend} backend")
