"""A test tuner (registered by the tests through ``registry.register``) whose action is NaN in one
phase on every second update, and a constant step in that phase otherwise."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from kneetune.tuners.registry import BuildContext, TunerSpec

PHASE = 1  #: STE
STEP = 0.5  #: the scaled action of the good updates


@dataclass(frozen=True)
class NaNConfig:
    """No settings."""


class NaNTuner:
    name = "nan-test"

    def __init__(self) -> None:
        self.calls = 0

    def act(self, states: NDArray[np.float64], rng: np.random.Generator) -> NDArray[np.float64]:
        self.calls += 1
        u = np.zeros((4, 3))
        u[PHASE] = np.nan if self.calls % 2 == 0 else STEP
        return u

    def observe(self, states: Any, actions: Any, costs: Any, next_states: Any) -> None:
        pass

    def notify_reset(self, phases: NDArray[np.bool_]) -> None:
        pass

    def stats(self) -> dict[str, Any]:
        return {"nan_actions": self.calls // 2}


def build(config: NaNConfig, ctx: BuildContext) -> NaNTuner:
    del config, ctx
    return NaNTuner()


SPEC = TunerSpec(name="nan-test", summary="test tuner: NaN on every second update", config_type=NaNConfig,
                 build=build)
