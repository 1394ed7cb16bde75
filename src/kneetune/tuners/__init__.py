"""Tuners: pure numerics that turn per-phase states into per-phase actions.

Nothing here imports a simulator.  A tuner sees only *scaled* quantities
(see :mod:`kneetune.task.problem`): per phase a state ``x = (peak error,
duration error)`` divided by the safety bound, and an action ``u = (dK, dB,
dtheta_e)`` divided by the maximum step, so that ``|u_i| <= 1``.
"""

from kneetune.tuners.base import PerPhaseTuner, PhaseTuner, Tuner

__all__ = ["PerPhaseTuner", "PhaseTuner", "Tuner"]
