"""The Gymnasium environment on the MuJoCo walker is deterministic over a whole episode with seeded noise."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from tests.conftest import require_backend

gym = pytest.importorskip("gymnasium")

CYCLES = 8


def _episode(noise: str, seed: int) -> dict[str, Any]:
    """One whole episode (until truncated at CYCLES gait cycles) with seeded random actions."""
    from kneetune.experiment.config import ExperimentConfig
    from kneetune.rl.gym_env import ENV_ID

    cfg = ExperimentConfig(subject="tutorial", backend="mujoco", noise=noise, seed=seed)
    cfg = replace(cfg, protocol=replace(cfg.protocol, max_cycles=CYCLES))
    env = gym.make(ENV_ID, config=cfg)
    env.action_space.seed(seed)
    obs, info = env.reset(seed=seed)
    out: dict[str, Any] = {"obs": [obs], "rewards": [], "states": [info["state"]], "actions": []}
    done = False
    while not done:
        a = env.action_space.sample()
        obs, r, term, trunc, info = env.step(a)
        out["obs"].append(obs)
        out["rewards"].append(r)
        out["states"].append(info["state"])
        out["actions"].append(a)
        done = term or trunc
    out["truncated"], out["cycles"] = trunc, info["cycles"]
    env.close()
    return out


@pytest.mark.parametrize("noise", ["sensor10", "actuator10", "human"])
def test_a_whole_mujoco_episode_is_the_same_for_the_same_seed(noise: str) -> None:
    require_backend("mujoco")
    a, b, c = _episode(noise, 3), _episode(noise, 3), _episode(noise, 4)
    assert a["truncated"] and a["cycles"] == CYCLES  # the whole episode, to its truncation
    for key in ("obs", "states", "actions"):
        np.testing.assert_array_equal(np.array(a[key]), np.array(b[key]), err_msg=key)
    assert a["rewards"] == b["rewards"]
    assert not np.array_equal(np.array(a["obs"]), np.array(c["obs"]))  # another seed, another episode
    # the noise is really there: the same seed without noise gives other states
    clean = _episode("none", 3)
    assert not np.array_equal(np.array(a["states"][1:]), np.array(clean["states"][1:]))
