"""What a tuner observes and commands, declared once: per phase a scaled state and a scaled action.

Per phase (:data:`kneetune.phases.PHASES`, gait order) the state is the peak
error and the duration error, each divided by its safety bound
(:meth:`kneetune.task.problem.TuningProblem.state_scale`), and the action is
the change of stiffness, damping and equilibrium angle, each divided by the
protocol's step, so ``|u| <= 1``.  Tuners, the environment, trial records, the
Gymnasium spaces and the offline datasets take the shapes from here.
"""

from __future__ import annotations

from kneetune.phases import PHASES

STATE_NAMES: tuple[str, ...] = ("peak_error", "duration_error")
"""The state's components per phase (scaled: error / safety bound)."""
ACTION_NAMES: tuple[str, ...] = ("K", "B", "theta_e")
"""The action's components per phase (scaled: change / step)."""
N_PHASES = len(PHASES)
N_STATE = len(STATE_NAMES)
N_ACTION = len(ACTION_NAMES)
STATE_SHAPE: tuple[int, int] = (N_PHASES, N_STATE)
"""One observation: a row per phase."""
ACTION_SHAPE: tuple[int, int] = (N_PHASES, N_ACTION)
"""One action: a row per phase."""
