"""Deep RL on the tuning protocol: Stable-Baselines3 (SAC or PPO) through ``kneetune/ImpedanceTuning-v0``.

What a user who reaches for a general-purpose deep-RL library would do
(a deep-RL baseline): train a policy on many simulated tuning trials, then tune new
trials with it.

* **Training** (:func:`train`, ``kneetune rl train``): the Gymnasium
  environment of :mod:`kneetune.rl.gym_env` (8 scaled states in, 12
  scaled actions in [-1, 1] out, reward minus the summed stage cost, success
  terminates); every episode is a tuning trial from a fresh initial
  impedance drawn with the protocol's rule from the environment's seeded
  generator; episodes are cut at ``episode_cycles`` gait cycles (default 100,
  so that training sees many initial impedances; the evaluation uses the
  protocol's 500).  ``algo = "sac"`` (default: off-policy, the most
  sample-efficient of SB3's continuous-action algorithms) or ``"ppo"``;
  SB3's default hyperparameters otherwise, networks 64-64, CPU.
* **Evaluation** (:func:`evaluate`, ``kneetune rl evaluate``): the trained
  policy (deterministic) as a :class:`~kneetune.tuners.base.Tuner`
  (:class:`PolicyTuner`) on the protocol's trials: trial ``i`` of run seed
  ``s`` starts from the same initial impedance as trial ``i`` of ``kneetune
  tune`` (the experiment's initial table), which training never saw (its
  draws come from the environment's own seed stream).  The run directory and
  summary are those of ``kneetune tune``.

SB3 and PyTorch are the ``rl`` extra (``pip install kneetune[rl]``), imported
only here; without them these functions raise a ValueError naming the extra.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from kneetune.experiment.config import ExperimentConfig
from kneetune.experiment.tune import SimulatorFactory
from kneetune.task.observation import N_ACTION, N_PHASES

Array = NDArray[np.float64]
ALGOS = ("sac", "ppo")


@dataclass(frozen=True)
class RLConfig:
    """Settings of an SB3 training run (``kneetune rl train``)."""

    algo: str = "sac"
    """``sac`` or ``ppo``."""
    timesteps: int = 20_000
    """Environment steps (one step = one tuning update = one gait cycle)."""
    episode_cycles: int = 100
    """Gait cycles per training episode (the trial's ``max_cycles`` during training)."""
    seed: int = 0
    """Seeds the policy's initialisation, its exploration and the training episodes' initial impedances."""
    hidden: int = 64
    """Units of each of the two hidden layers of the actor and the critic."""

    def __post_init__(self) -> None:
        if self.algo not in ALGOS:
            raise ValueError(f"rl algo {self.algo!r} is not one of {', '.join(ALGOS)}")
        for name, lo, hi in (("timesteps", 1, 10**8), ("episode_cycles", 1, 100_000), ("hidden", 1, 4096),
                             ("seed", 0, 2**31 - 1)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
                raise ValueError(f"rl {name} = {v!r} must be an integer in [{lo}, {hi}]")


def _sb3() -> Any:
    from kneetune.extras import import_optional

    return import_optional("stable_baselines3", extra="rl", needed_for="deep RL (kneetune rl)")


def make_env(cfg: ExperimentConfig, factory: SimulatorFactory | None = None) -> Any:
    """The Gymnasium tuning environment of ``cfg`` (its simulator from ``factory`` if given)."""
    from kneetune.experiment.tune import build_simulator
    from kneetune.rl.gym_env import ImpedanceTuningEnv

    sim = build_simulator(cfg, factory) if factory is not None else None
    return ImpedanceTuningEnv(cfg, simulator=sim)


def train(rl: RLConfig, cfg: ExperimentConfig, out: str | Path,
          factory: SimulatorFactory | None = None) -> dict[str, Any]:
    """Train an SB3 policy on ``cfg``'s subject, backend and noise and save it to ``out`` (a .zip)."""
    sb3 = _sb3()
    import torch
    from stable_baselines3.common.monitor import Monitor

    torch.set_num_threads(1)  # small networks: one thread is fastest, and the simulator needs the other core

    from kneetune.report.atomic import write_atomic

    train_cfg = dataclasses.replace(cfg, protocol=dataclasses.replace(cfg.protocol, max_cycles=rl.episode_cycles))
    env = Monitor(make_env(train_cfg, factory))
    env.reset(seed=rl.seed)
    env.action_space.seed(rl.seed)
    policy_kwargs = {"net_arch": [rl.hidden, rl.hidden]}
    kwargs: dict[str, Any] = {}
    if rl.algo == "ppo":  # a rollout of at most the whole run (SB3's default is 2048 steps)
        n = min(2048, rl.timesteps)
        kwargs["n_steps"] = n
        kwargs["batch_size"] = max(b for b in range(1, min(64, n) + 1) if n % b == 0)
    else:
        kwargs["learning_starts"] = min(100, rl.timesteps // 2)
    algo = sb3.SAC if rl.algo == "sac" else sb3.PPO
    model = algo("MlpPolicy", env, seed=rl.seed, device="cpu", verbose=0, policy_kwargs=policy_kwargs, **kwargs)
    model.learn(total_timesteps=rl.timesteps)
    import io

    buf = io.BytesIO()
    model.save(buf)
    path = Path(out)
    def write(p: Path) -> None:
        p.write_bytes(buf.getvalue())

    write_atomic(path, write)
    returns = [float(r) for r in env.get_episode_rewards()]
    lengths = [int(n) for n in env.get_episode_lengths()]
    return {
        "algo": rl.algo, "timesteps": rl.timesteps, "episodes": len(lengths),
        "successes": int(sum(1 for n in lengths if n < rl.episode_cycles)),
        "last_10_mean_return": float(np.mean(returns[-10:])) if returns else None,
        "subject": cfg.subject, "noise": cfg.noise, "out": str(path),
    }


class PolicyTuner:
    """A trained SB3 policy as a :class:`~kneetune.tuners.base.Tuner` (deterministic; it does not learn)."""

    def __init__(self, model: Any, name: str = "sb3") -> None:
        self.model = model
        self.name = name
        self.updates = 0

    def act(self, states: Array, rng: np.random.Generator) -> Array:
        del rng
        from kneetune.rl.gym_env import OBS_LIMIT

        obs = np.clip(np.nan_to_num(np.asarray(states, dtype=float).reshape(8), nan=0.0), -OBS_LIMIT, OBS_LIMIT)
        action, _ = self.model.predict(obs, deterministic=True)
        self.updates += 1
        return np.clip(np.asarray(action, dtype=float).reshape(N_PHASES, N_ACTION), -1.0, 1.0)

    def observe(self, states: Array, actions: Array, costs: Array, next_states: Array) -> None:
        del states, actions, costs, next_states

    def notify_reset(self, phases: NDArray[np.bool_]) -> None:
        del phases

    def stats(self) -> dict[str, Any]:
        return {"policy_updates": self.updates}


def load_policy(path: str | Path) -> Any:
    """An SB3 model saved by :func:`train` (SAC or PPO, told apart by trying both)."""
    sb3 = _sb3()
    p = Path(path)
    if not p.exists():
        raise ValueError(f"policy file {str(p)!r} does not exist")
    errors = []
    for algo in (sb3.SAC, sb3.PPO):
        try:
            return algo.load(str(p), device="cpu")
        except Exception as exc:  # noqa: BLE001 - SB3 raises various errors for the wrong class or a bad file
            errors.append(f"{algo.__name__}: {exc}")
    raise ValueError(f"policy file {str(p)!r} is not an SB3 SAC or PPO model ({'; '.join(errors)[:300]})")


def evaluate(policy_file: str | Path, cfg: ExperimentConfig, factory: SimulatorFactory,
             out_dir: str | Path | None = None) -> dict[str, Any]:
    """Tune ``cfg.trials`` new trials with the trained policy; the summary of ``kneetune tune``."""
    from kneetune.experiment.results import run_summary, trial_summary, write_summary
    from kneetune.experiment.trial import TrialContext, build_trial, run_trial
    from kneetune.experiment.tune import build_problem, build_simulator, draw_initial_table, trial_streams

    model = load_policy(policy_file)
    sim = build_simulator(cfg, factory)
    problem = build_problem(cfg, sim)
    draws = draw_initial_table(cfg, sim, problem, list(range(cfg.trials)))
    per = []
    for i in range(cfg.trials):
        seed, (_, _, s_act, s_noise) = trial_streams(cfg.seed, i)
        tuner, env = build_trial(TrialContext(cfg, None, sim, problem, draws[i].impedance, tuner=PolicyTuner(model)))
        rec = run_trial(env, tuner, draws[i].impedance, np.random.default_rng(s_act), noise_seed=s_noise)
        per.append(trial_summary(i, seed, rec, draws[i].attempts, cfg.protocol))
    summary = run_summary("sb3", sim.subject.name, sim.backend, cfg.noise, per, cfg.protocol)
    summary["label"] = "sb3"
    summary["policy_file"] = str(policy_file)
    if out_dir is not None:
        write_summary(out_dir, summary)
    return summary
