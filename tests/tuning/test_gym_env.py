"""The Gymnasium wrapper: registered on import, passes the env checker, seeded rollouts."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

from kneetune.experiment.config import ExperimentConfig  # noqa: E402
from kneetune.rl.gym_env import ENV_ID, ImpedanceTuningEnv  # noqa: E402
from tests.conftest import require_backend  # noqa: E402
from tests.tuning.fakes import FakeSimulator  # noqa: E402


def _fake_env() -> ImpedanceTuningEnv:
    return ImpedanceTuningEnv(ExperimentConfig(backend="fake"), simulator=FakeSimulator())


def test_check_env_passes_on_the_fake_walker() -> None:
    from gymnasium.utils.env_checker import check_env

    check_env(_fake_env(), skip_render_check=True)


def test_same_seed_same_rollout_and_reward_is_minus_the_stage_cost() -> None:
    def rollout(seed: int) -> tuple[list[np.ndarray], list[float]]:
        env = _fake_env()
        env.action_space.seed(seed)
        obs, _ = env.reset(seed=seed)
        seen, rewards = [obs], []
        for _ in range(12):
            obs, r, term, trunc, info = env.step(env.action_space.sample())
            seen.append(obs)
            rewards.append(r)
            assert r == pytest.approx(-(info["cost_terms"]["state"] + info["cost_terms"]["action"]).sum())
            if term or trunc:
                break
        return seen, rewards

    a, ra = rollout(4)
    b, rb = rollout(4)
    c, _ = rollout(5)
    np.testing.assert_array_equal(np.array(a), np.array(b))
    assert ra == rb
    assert not np.array_equal(a[0], c[0])


@pytest.mark.parametrize("order", ["import gymnasium, kneetune", "import kneetune, gymnasium"])
def test_registered_once_kneetune_is_imported(order: str) -> None:
    code = f"{order}\nprint({ENV_ID!r} in gymnasium.registry)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "True"


def test_make_with_no_arguments_is_the_tutorial_on_mujoco() -> None:
    require_backend("mujoco")
    from gymnasium.utils.env_checker import check_env

    env = gym.make(ENV_ID)
    inner = env.unwrapped
    assert inner.sim.subject.name == "tutorial" and inner.sim.backend == "mujoco"
    check_env(inner, skip_render_check=True)
    obs, info = env.reset(seed=0)
    assert obs.shape == (8,) and info["cycles"] == 1
