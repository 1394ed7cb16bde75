"""A fixed linear state feedback per phase: ``u = G x`` (no learning).

Used as the *oracle* reference of the tuning benchmark: with ``G`` the LQR
gain of the phase's own linearised dynamics ``x_{k+1} = x_k + B_m u_k``
(``B_m`` measured by finite differences, :mod:`kneetune.tuners.oracle`) and
the tuners' stage cost, it is the best policy of FPI's policy class (eq. (28))
for four decoupled phases.  It shows what the per-phase structure allows on a
subject, separately from what a learner manages to learn.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import solve_discrete_are

Array = NDArray[np.float64]


def lqr_gain(b: Array, r_x: Array, r_u: Array) -> Array:
    """``G`` (3 x 2) minimising ``sum x' R_x x + u' R_u u`` for ``x+ = x + B u``."""
    b = np.asarray(b, dtype=float)
    p = solve_discrete_are(np.eye(b.shape[0]), b, r_x, r_u)
    return np.asarray(-np.linalg.solve(r_u + b.T @ p @ b, b.T @ p), dtype=float)


class LinearFeedback:
    """``u = G x`` for one phase (implements :class:`kneetune.tuners.base.PhaseTuner`)."""

    def __init__(self, gain: Array) -> None:
        self.gain = np.asarray(gain, dtype=float)
        if self.gain.shape != (3, 2):
            raise ValueError(f"linear feedback gain must be 3 x 2, got {self.gain.shape}")

    def act(self, state: Array, rng: np.random.Generator) -> Array:
        return np.asarray(self.gain @ np.asarray(state, dtype=float), dtype=float)

    def observe(self, state: Array, action: Array, cost: float, next_state: Array) -> None:
        """No learning."""

    def notify_reset(self) -> None:
        """Nothing to reset."""

    def stats(self) -> dict[str, Any]:
        return {}
