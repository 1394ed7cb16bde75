"""Tuner protocols shared by every tuner, and the four-phase wrapper.

Two levels:

* :class:`PhaseTuner`: one phase's learner (FPI, dHDP, ...).  It extends
  :class:`kneetune.sim.simulator.PhaseLearner` (``act`` / ``observe``) with a
  reset notice and a few counters.
* :class:`Tuner`: what the trial protocol drives.  It maps the four phases'
  states (a 4 x 2 array) to the four phases' actions (a 4 x 3 array).  Four
  independent :class:`PhaseTuner` s wrapped by :class:`PerPhaseTuner` are the
  papers' structure; a black-box optimiser (ask/tell over the 12 parameters)
  implements :class:`Tuner` directly and may ignore the states.

Arrays are in scaled units (see :mod:`kneetune.tuners`): rows in phase order
STF, STE, SWF, SWE; state columns (peak, duration); action columns
(K, B, theta_e).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from kneetune.sim.simulator import PhaseLearner
from kneetune.task.observation import N_ACTION, N_PHASES, N_STATE


@runtime_checkable
class PhaseTuner(PhaseLearner, Protocol):
    """One phase's learner: :class:`kneetune.sim.simulator.PhaseLearner` (``act`` /
    ``observe``) plus a reset notice and counters."""

    def notify_reset(self) -> None:
        """The impedance was reset to the trial's initial setting (the
        trajectory is broken; weights are kept)."""
        ...

    def stats(self) -> dict[str, Any]:
        """Counters for the trial record (e.g. number of policy updates)."""
        ...


class Tuner(Protocol):
    """What the trial protocol drives: 4 x 2 states in, 4 x 3 actions out."""

    name: str

    def act(self, states: NDArray[np.float64], rng: np.random.Generator) -> NDArray[np.float64]: ...

    def observe(
        self,
        states: NDArray[np.float64],
        actions: NDArray[np.float64],
        costs: NDArray[np.float64],
        next_states: NDArray[np.float64],
    ) -> None: ...

    def notify_reset(self, phases: NDArray[np.bool_]) -> None:
        """The impedance of ``phases`` (a (4,) mask) was reset to the trial's initial setting."""
        ...

    def stats(self) -> dict[str, Any]: ...


class PerPhaseTuner:
    """Four independent phase learners, one per phase (the papers' Fig. 1)."""

    def __init__(self, name: str, learners: Sequence[PhaseTuner]) -> None:
        if len(learners) != N_PHASES:
            raise ValueError(f"a per-phase tuner needs {N_PHASES} learners, got {len(learners)}")
        self.name = name
        self.learners = tuple(learners)

    def act(self, states: NDArray[np.float64], rng: np.random.Generator) -> NDArray[np.float64]:
        states = _check(states, N_STATE, "states")
        return np.stack([lr.act(states[m], rng) for m, lr in enumerate(self.learners)])

    def observe(
        self,
        states: NDArray[np.float64],
        actions: NDArray[np.float64],
        costs: NDArray[np.float64],
        next_states: NDArray[np.float64],
    ) -> None:
        states = _check(states, N_STATE, "states")
        next_states = _check(next_states, N_STATE, "next_states")
        actions = _check(actions, N_ACTION, "actions")
        costs = np.asarray(costs, dtype=float).reshape(N_PHASES)
        for m, lr in enumerate(self.learners):
            lr.observe(states[m], actions[m], float(costs[m]), next_states[m])

    def notify_reset(self, phases: NDArray[np.bool_] | None = None) -> None:
        """Tell the learners of the reset ``phases`` (all four when None)."""
        for m, lr in enumerate(self.learners):
            if phases is None or bool(phases[m]):
                lr.notify_reset()

    def stats(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for m, lr in enumerate(self.learners):
            for key, value in lr.stats().items():
                out[f"{key}_{m}"] = value
        return out


def _check(a: NDArray[np.float64], cols: int, what: str) -> NDArray[np.float64]:
    arr = np.asarray(a, dtype=float)
    if arr.shape != (N_PHASES, cols):
        raise ValueError(f"{what} must have shape ({N_PHASES}, {cols}), got {arr.shape}")
    return arr
