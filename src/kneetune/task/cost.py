"""Stage cost ``U(x, u) = x' R_x x + u' R_u u`` (FPI eq. (52), dHDP eq. (10)).

``x`` and ``u`` are the scaled state and action of :mod:`kneetune.task.problem`.
The papers' matrices: ``R_x = diag(1, 1)``; ``R_u = diag(0.1, 0.2, 0.1)``
(FPI, Section V-A) and ``diag(0.1, 0.1, 0.1)`` (dHDP, Section IV-B).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FPI_R_X = (1.0, 1.0)
FPI_R_U = (0.1, 0.2, 0.1)
DHDP_R_X = (1.0, 1.0)
DHDP_R_U = (0.1, 0.1, 0.1)


@dataclass(frozen=True)
class StageCost:
    """Quadratic stage cost with diagonal weights."""

    r_x: tuple[float, float] = FPI_R_X
    r_u: tuple[float, float, float] = FPI_R_U

    def __post_init__(self) -> None:
        if len(self.r_x) != 2 or len(self.r_u) != 3:
            raise ValueError(f"stage cost needs 2 state and 3 action weights, got {self.r_x}, {self.r_u}")
        for v in (*self.r_x, *self.r_u):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"stage cost weight {v} must be positive (positive definite R_x, R_u)")

    def __call__(self, x: NDArray[np.float64], u: NDArray[np.float64]) -> NDArray[np.float64]:
        """Cost per row: ``x`` (..., 2), ``u`` (..., 3) -> (...)."""
        x = np.asarray(x, dtype=float)
        u = np.asarray(u, dtype=float)
        return np.asarray((x * x) @ np.asarray(self.r_x) + (u * u) @ np.asarray(self.r_u), dtype=float)
