"""Noise of a trial: sensor noise, actuator noise, human gait-to-gait variability.

* **Sensor noise** (FPI Table III): uniform on each scaled state component,
  ``U(-f, f) * tolerance`` (``f`` = 5 % or 10 % of that component's
  tolerance bound).
* **Actuator noise** (FPI Table III): uniform on each scaled action component,
  ``U(-f, f)`` (``f`` = 5 % or 10 % of the maximum action, which is 1 in
  scaled units), added to the action before it is applied; the learner
  records the action it commanded.
* **Human variability**: every measured gait cycle walks with a fresh
  :class:`~kneetune.subjects.variation.GaitVariation` drawn by
  :func:`kneetune.sim.variability.draw_variation` (magnitudes and their
  measured effect documented there).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from kneetune.sim.variability import HumanVariability, draw_variation
from kneetune.subjects.variation import GaitVariation

NOISE_PRESETS: tuple[str, ...] = ("none", "sensor5", "sensor10", "actuator5", "actuator10", "human")


@dataclass(frozen=True)
class NoiseSpec:
    """Which noise a trial runs with."""

    name: str = "none"
    sensor_fraction: float = 0.0
    actuator_fraction: float = 0.0
    human: HumanVariability | None = None

    def __post_init__(self) -> None:
        for name in ("sensor_fraction", "actuator_fraction"):
            v = getattr(self, name)
            if not (math.isfinite(v) and 0 <= v <= 1):
                raise ValueError(f"noise {name} = {v} must be in [0, 1]")


def noise_preset(name: str, human: HumanVariability | None = None) -> NoiseSpec:
    """The conditions of FPI Table III: ``none``, ``sensor5``, ``sensor10``,
    ``actuator5``, ``actuator10``, ``human``."""
    if name == "none":
        return NoiseSpec("none")
    if name in ("sensor5", "sensor10"):
        return NoiseSpec(name, sensor_fraction=0.05 if name == "sensor5" else 0.10)
    if name in ("actuator5", "actuator10"):
        return NoiseSpec(name, actuator_fraction=0.05 if name == "actuator5" else 0.10)
    if name == "human":
        return NoiseSpec("human", human=human or HumanVariability())
    raise ValueError(f"unknown noise {name!r}; expected one of {', '.join(NOISE_PRESETS)}")


class NoiseModel:
    """Draws a trial's noise from its own generator."""

    def __init__(self, spec: NoiseSpec, tolerance: NDArray[np.float64], rng: np.random.Generator) -> None:
        self.spec = spec
        self.tolerance = np.asarray(tolerance, dtype=float)
        self.rng = rng

    def sensor(self, states: NDArray[np.float64]) -> NDArray[np.float64]:
        f = self.spec.sensor_fraction
        if f == 0:
            return np.asarray(states, dtype=float)
        return np.asarray(states + self.rng.uniform(-f, f, size=states.shape) * self.tolerance, dtype=float)

    def actuator(self, actions: NDArray[np.float64]) -> NDArray[np.float64]:
        f = self.spec.actuator_fraction
        if f == 0:
            return np.asarray(actions, dtype=float)
        return actions + self.rng.uniform(-f, f, size=actions.shape)

    def variation(self) -> GaitVariation | None:
        h = self.spec.human
        if h is None:
            return None
        return draw_variation(self.rng, h)
