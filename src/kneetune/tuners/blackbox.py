"""Black-box optimisers on the tuning protocol: an ask/tell optimiser walks one impedance per update.

What users would pick instead of a learning controller (human-in-the-loop
optimisation: CMA-ES, Zhang et al., Science 2017; Bayesian optimisation, Ding
et al., Science Robotics 2018; docs/protocol-facts.md)
run here on the same environment as every other tuner:

* **Search space.**  ``y`` (12,): the impedance's offset from the trial's
  initial impedance ``I_0`` in maximum steps (the protocol's action unit),
  inside the box ``|y_j| <= box_steps`` intersected with the subject's
  admissible range (when the builder knows ``I_0``), so the search never
  leaves the admissible range.  The optimiser starts at ``y = 0`` (``I_0``),
  whose value the first observation gives for free.
* **One update walks one proposed impedance.**  The environment applies a
  step ``u`` with ``|u_j| <= 1`` to the impedance in force, so a proposal
  farther than one maximum step from it cannot be walked at once: it is
  clipped to the one-step trust box around the impedance in force, and the
  optimiser is told the impedance actually walked (and its value), not the
  one it proposed.  Candidates of a generation are handed out nearest first.
* **Objective.**  ``f = sum z_i^2`` over the 8 states in tolerance units
  (``z = x / tol``: a phase is inside when both its ``|z_i| <= 1``), measured
  on the update that walked the point (the protocol's observation, noise
  included).  A safety violation is measured like any state (large ``f``) and
  the environment resets the violating phases as the protocol says (the
  optimiser's position follows the reset); a fall gives no measurement and
  counts as ``fall_value`` (the value of a state on the edge of the safety box
  in every component, twice).
* **Hold** (``hold``, default on, the rule every tuner here is given): while
  every phase is inside its tolerance the optimiser proposes nothing and the
  impedance is held, as a user stops optimising once the target is reached.
"""

from __future__ import annotations

import math
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from kneetune.impedance import Impedance
from kneetune.task.observation import N_ACTION, N_PHASES, N_STATE
from kneetune.task.problem import TuningProblem

Array = NDArray[np.float64]
N_Z = N_PHASES * N_STATE
N_U = N_PHASES * N_ACTION


class AskTell(Protocol):
    """An ask/tell optimiser over the box: ``start`` once, then ``ask`` / ``tell`` in turn."""

    def start(self, value: float) -> None:
        """The value of ``y = 0`` (the initial impedance, measured before any proposal)."""
        ...

    def ask(self, near: Array) -> Array:
        """The next point to walk (12,), preferably near ``near``."""
        ...

    def tell(self, y: Array, value: float) -> None:
        """The value of the walked point of the last ``ask`` (it may differ from the asked one)."""
        ...

    def best(self) -> tuple[Array, float]:
        """The best point told so far and its value."""
        ...


def search_box(problem: TuningProblem, initial: Impedance | None, box_steps: float) -> tuple[Array, Array]:
    """(lo, hi) (12,) of the search box in maximum steps around ``initial``, inside the range."""
    lo = np.full(N_U, -box_steps)
    hi = np.full(N_U, box_steps)
    if initial is not None:
        step = problem.max_step().reshape(N_U)
        i0 = initial.to_array().reshape(N_U)
        rng = problem.impedance_range
        lo = np.maximum(lo, (rng.low().reshape(N_U) - i0) / step)
        hi = np.minimum(hi, (rng.high().reshape(N_U) - i0) / step)
    return np.minimum(lo, 0.0), np.maximum(hi, 0.0)


class BlackBoxTuner:
    """Drives an :class:`AskTell` optimiser through the protocol (a :class:`~kneetune.tuners.base.Tuner`)."""

    def __init__(self, name: str, optimiser: AskTell, tolerance: Array, lo: Array, hi: Array, *,
                 hold: bool = True) -> None:
        self.name = name
        self.opt = optimiser
        self.tol = np.asarray(tolerance, dtype=float).reshape(N_Z)
        self.lo = np.asarray(lo, dtype=float)
        self.hi = np.asarray(hi, dtype=float)
        self.hold = hold
        self.fall_value = float(2.0 * np.sum((1.0 / self.tol) ** 2))
        self.y = np.zeros(N_U)  #: the impedance in force, offset from I_0 [maximum steps]
        self.pending: Array | None = None  #: the walked point awaiting its value
        self.pending_value: float | None = None
        self.started = False
        self.evaluations = 0
        self.falls = 0
        self.holds = 0
        self.clipped = 0

    def value(self, states: Array) -> float:
        z = np.asarray(states, dtype=float).reshape(N_Z) / self.tol
        if not np.all(np.isfinite(z)):
            return self.fall_value
        return float(z @ z)

    def act(self, states: Array, rng: np.random.Generator) -> Array:
        del rng  # the optimiser has its own seeded generator
        if not self.started:  # the first observation is I_0's value: tell it
            self.started = True
            self.evaluations += 1
            self.opt.start(self.value(states))
        if self.pending is not None:
            if self.pending_value is None:  # no measured consequence: the walk fell
                self.falls += 1
                self.pending_value = self.fall_value
            self._tell(self.pending, self.pending_value)
            self.pending, self.pending_value = None, None
        z = np.asarray(states, dtype=float).reshape(N_PHASES, N_STATE) / self.tol.reshape(N_PHASES, N_STATE)
        if self.hold and np.all(np.isfinite(z)) and bool(np.all(np.abs(z) <= 1.0)):
            self.holds += 1
            return np.zeros((N_PHASES, N_ACTION))
        target = np.clip(self.opt.ask(self.y), self.lo, self.hi)
        walked = np.clip(target, self.y - 1.0, self.y + 1.0)
        if not np.allclose(walked, target):
            self.clipped += 1
        self.pending = walked
        return np.asarray(walked - self.y, dtype=float).reshape(N_PHASES, N_ACTION)

    def observe(self, states: Array, actions: Array, costs: Array, next_states: Array) -> None:
        del states, costs
        u = np.asarray(actions, dtype=float).reshape(N_U)
        if np.all(np.isfinite(u)):
            self.y = np.clip(self.y + u, self.lo, self.hi)
        if self.pending is not None:
            self.pending = self.y.copy()  # what was walked (the environment may have clipped)
            self.pending_value = self.value(next_states)

    def notify_reset(self, phases: NDArray[np.bool_]) -> None:
        mask = np.repeat(np.asarray(phases, dtype=bool).reshape(N_PHASES), N_ACTION)
        self.y[mask] = 0.0

    def stats(self) -> dict[str, Any]:
        best_y, best_f = self.opt.best()
        return {
            "evaluations": self.evaluations,
            "falls": self.falls,
            "holds": self.holds,
            "clipped_proposals": self.clipped,
            "best_value": best_f if math.isfinite(best_f) else None,
            "best_offset_steps": [float(v) for v in best_y],
        }

    def _tell(self, y: Array, value: float) -> None:
        self.evaluations += 1
        self.opt.tell(np.asarray(y, dtype=float).copy(), float(value))
