"""Deep RL (the rl extra): an SB3 smoke test of a few hundred environment steps, then an evaluation."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from kneetune.experiment.config import ExperimentConfig
from kneetune.rl.train import RLConfig
from tests.conftest import require_extra

from .fakes import fake_factory


def test_rl_settings_are_checked() -> None:
    with pytest.raises(ValueError, match="algo 'dqn'"):
        RLConfig(algo="dqn")
    with pytest.raises(ValueError, match="timesteps"):
        RLConfig(timesteps=0)


class _Still:
    """A policy that never moves the impedance (the do-nothing baseline)."""

    def predict(self, obs: np.ndarray, deterministic: bool = True) -> tuple[np.ndarray, None]:
        return np.zeros(12), None


@pytest.mark.parametrize("algo", ["sac", "ppo"])
def test_sb3_trains_a_few_hundred_steps_and_the_policy_tunes_new_trials(tmp_path: Path, algo: str,
                                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    require_extra("stable_baselines3", "rl")
    from kneetune.experiment.tune import run_experiment
    from kneetune.rl import train as rl
    from kneetune.rl.train import PolicyTuner, evaluate, load_policy, train

    cfg = ExperimentConfig(backend="fake", trials=2, seed=5)
    out = tmp_path / "policy.zip"
    summary = train(RLConfig(algo=algo, timesteps=300, episode_cycles=30, seed=1), cfg, out, fake_factory)
    assert summary["timesteps"] == 300 and summary["episodes"] >= 300 // 30
    model = load_policy(out)
    obs = np.random.default_rng(0).uniform(-1, 1, (4, 2))
    u = PolicyTuner(model).act(obs, np.random.default_rng(0))
    assert u.shape == (4, 3) and np.all(np.abs(u) <= 1.0)
    np.testing.assert_array_equal(u.reshape(12), np.clip(model.predict(obs.reshape(8), deterministic=True)[0], -1, 1))
    short = dataclasses.replace(cfg, protocol=dataclasses.replace(cfg.protocol, max_cycles=25))
    res = evaluate(out, short, fake_factory, tmp_path / "eval")
    assert res["trials"] == 2 and len(res["per_trial"]) == 2
    assert (tmp_path / "eval" / "summary.json").exists()
    # new trials: those of `kneetune tune` with the same seed (the experiment's initial table)
    tune = run_experiment(short, tmp_path / "tune", fake_factory)
    assert [t["rms_peak_error_deg_initial"] for t in res["per_trial"]] == [
        t["rms_peak_error_deg_initial"] for t in tune["per_trial"]]
    # the policy tunes them: every trial ends with at most 0.8 of its initial peak error (measured
    # 0.54-0.56 with SAC, 0.67-0.69 with PPO), where a policy that does nothing keeps all of it
    for t in res["per_trial"]:
        assert t["rms_peak_error_deg_final"] <= 0.8 * t["rms_peak_error_deg_initial"], t
    monkeypatch.setattr(rl, "load_policy", lambda path: _Still())
    still = evaluate(out, short, fake_factory)
    for t in still["per_trial"]:
        assert t["rms_peak_error_deg_final"] == t["rms_peak_error_deg_initial"] and not t["success"]


def test_a_missing_policy_file_is_one_clear_error(tmp_path: Path) -> None:
    require_extra("stable_baselines3", "rl")
    from kneetune.rl.train import load_policy

    with pytest.raises(ValueError, match="does not exist"):
        load_policy(tmp_path / "none.zip")
