"""Physics engines by name, imported lazily (a missing engine names the extra to install).

An engine is an :class:`EngineSpec`: its name, the package it needs (and the
extra that brings it) and its :class:`~kneetune.sim.physics.Physics` class as
``"module:Class"``.  A new engine is one module with a ``Physics`` class and one
line in :data:`ENGINES`; ``--backend`` offers every registered engine.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal, cast

from kneetune.extras import import_optional, is_installed, require
from kneetune.sim.physics import Physics
from kneetune.sim.results import EpisodeStart
from kneetune.sim.runner import LoopChoice, WalkingSimulator
from kneetune.subjects.model import Subject


@dataclass(frozen=True)
class EngineSpec:
    """A registered physics engine."""

    name: str
    package: str
    """The Python package the engine needs."""
    extra: str | None
    """The extra of pyproject.toml that brings it (None: the base install)."""
    physics: str
    """``"module:Class"`` of its :class:`~kneetune.sim.physics.Physics` (``Class(subject)``)."""


#: name -> engine, in the order ``--backend`` lists them (the first is the default)
ENGINES: dict[str, EngineSpec] = {
    "mujoco": EngineSpec("mujoco", "mujoco", None, "kneetune.sim.mujoco_backend:MujocoPhysics"),
    "opensim": EngineSpec("opensim", "opensim", "opensim", "kneetune.sim.opensim_backend:OpenSimPhysics"),
}
BACKENDS: tuple[str, ...] = tuple(ENGINES)
if TYPE_CHECKING:
    BackendName = str
else:
    BackendName = Literal[BACKENDS]  # the --backend choices: every registered engine
#: the Python package each backend needs, and the extra of pyproject.toml that brings it (None: base install)
BACKEND_PACKAGES: dict[str, tuple[str, str | None]] = {e.name: (e.package, e.extra) for e in ENGINES.values()}
DEFAULT_BACKEND = BACKENDS[0]


def _engine(backend: str) -> EngineSpec:
    if backend not in ENGINES:
        raise ValueError(f"unknown backend {backend!r}; expected one of {', '.join(BACKENDS)}")
    return ENGINES[backend]


def make_physics(backend: str, subject: Subject) -> Physics:
    """The physics of ``subject`` on ``backend``, imported lazily."""
    engine = _engine(backend)
    import_optional(engine.package, extra=engine.extra, needed_for=f"the {backend} backend")
    module, _, attr = engine.physics.partition(":")
    return cast(Physics, getattr(importlib.import_module(module), attr)(subject))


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
    return backend in ENGINES and is_installed(ENGINES[backend].package)


def require_backend(backend: str) -> None:
    """Before any work: ValueError for an unknown backend, :class:`~kneetune.extras.MissingExtraError`
    naming the extra for one that is not installed."""
    engine = _engine(backend)
    require(engine.package, extra=engine.extra, needed_for=f"the {backend} backend")
