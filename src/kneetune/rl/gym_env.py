"""The tuning trial as a Gymnasium environment: ``kneetune/ImpedanceTuning-v0``.

A thin wrapper of :class:`~kneetune.task.env.TuningEnv` (registered with
Gymnasium when :mod:`kneetune` is imported and Gymnasium is installed):

* observation: the 8 scaled states (STF, STE, SWF, SWE x peak, duration),
  ``float64``; the safety box is ``|x| <= 1`` (a violation is observed, then
  reset by the environment, as the protocol says); observations saturate at
  ``OBS_LIMIT`` = 10 safety-box widths (``info["state"]`` keeps the measured value);
* action: the 12 scaled actions (phase-major, K, B, theta_e), ``float32`` in
  ``[-1, 1]`` (one maximum step each);
* reward: minus the sum over phases of the stage cost
  ``x' R_x x + u' R_u u``; its terms are in ``info["cost_terms"]``;
* ``terminated`` on the protocol's success, ``truncated`` at ``max_cycles``
  gait cycles (the environment counts gait cycles, so no TimeLimit wrapper).

``reset(seed=...)`` draws the trial's initial impedance with the protocol's
initial rule from the environment's generator (or takes
``options={"initial": Impedance}``) and seeds the noise from it, so two
resets with the same seed give identical rollouts.  ``gymnasium.make(
"kneetune/ImpedanceTuning-v0")`` with no arguments gives the tutorial walker
on MuJoCo with the default protocol; ``config=ExperimentConfig(...)`` (or
``subject=``, ``backend=``, ``noise=``) chooses another.
"""

from __future__ import annotations

import math
from functools import partial
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from kneetune._gym_registration import ENV_ID
from kneetune.experiment.config import ExperimentConfig
from kneetune.experiment.tune import build_problem, build_simulator
from kneetune.impedance import Impedance
from kneetune.sim.simulator import Simulator
from kneetune.task.env import TuningEnv
from kneetune.task.initial import draw_initial
from kneetune.task.noise import noise_preset
from kneetune.task.observation import ACTION_SHAPE, STATE_SHAPE

__all__ = ["ENV_ID", "OBS_LIMIT", "ImpedanceTuningEnv"]

OBS_LIMIT = 10.0


def _default_factory(backend: str) -> Any:
    from kneetune.sim.registry import make_simulator

    return partial(make_simulator, backend, measure_intact=False)


class ImpedanceTuningEnv(gym.Env[NDArray[np.float64], NDArray[np.float32]]):
    """One tuning trial per episode; one impedance update per step."""

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012

    def __init__(
        self,
        config: ExperimentConfig | None = None,
        *,
        subject: str | None = None,
        backend: str | None = None,
        noise: str | None = None,
        simulator: Simulator | None = None,
    ) -> None:
        from kneetune.experiment.config import with_overrides

        cfg = with_overrides(config or ExperimentConfig(), subject=subject, backend=backend, noise=noise)
        self.config = cfg
        self.sim = simulator or build_simulator(cfg, _default_factory(cfg.backend))
        self.problem = build_problem(cfg, self.sim)
        self.env = TuningEnv(self.sim, self.problem, cfg.protocol, noise_preset(cfg.noise, cfg.human))
        self.observation_space = gym.spaces.Box(-OBS_LIMIT, OBS_LIMIT, shape=(math.prod(STATE_SHAPE),),
                                                dtype=np.float64)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(math.prod(ACTION_SHAPE),), dtype=np.float32)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float64], dict[str, Any]]:
        super().reset(seed=seed)
        initial = (options or {}).get("initial")
        if initial is None:
            initial = draw_initial(self.sim, self.problem, self.np_random, self.config.initial).impedance
        elif not isinstance(initial, Impedance):
            raise ValueError("options['initial'] must be an Impedance")
        noise_seed = int(self.np_random.integers(0, 2**63 - 1))
        obs, info = self.env.reset(initial=initial, seed=noise_seed)
        return self._obs(obs, info), info

    def step(
        self, action: NDArray[np.float32]
    ) -> tuple[NDArray[np.float64], float, bool, bool, dict[str, Any]]:
        u = np.asarray(action, dtype=float).reshape(ACTION_SHAPE)
        obs, cost, terminated, truncated, info = self.env.step(u)
        return self._obs(obs, info), -float(np.sum(cost)), terminated, truncated, info

    @staticmethod
    def _obs(obs: NDArray[np.float64], info: dict[str, Any]) -> NDArray[np.float64]:
        info["state"] = obs
        return np.clip(obs.reshape(8), -OBS_LIMIT, OBS_LIMIT).astype(np.float64)

