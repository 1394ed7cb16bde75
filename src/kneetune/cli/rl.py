"""``kneetune rl train|evaluate``: Stable-Baselines3 on the tuning environment (parsing only)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

import typer

from kneetune.cli.common import SUBJECT_HELP, SubjectName, fail, output_dir, output_file, print_json, user_errors
from kneetune.cli.tune import NOISE_HELP, NoiseName
from kneetune.experiment.config import MAX_SEED, MAX_TRIALS
from kneetune.sim.registry import BackendName

AlgoName = Literal["sac", "ppo"]  # tuning.rl.RLConfig.algo


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    del bench_app
    rl_app = typer.Typer(help="Deep RL (Stable-Baselines3, the rl extra) on the tuning environment.",
                         no_args_is_help=True)
    rl_app.command("train")(rl_train)
    rl_app.command("evaluate")(rl_evaluate)
    app.add_typer(rl_app, name="rl")


def rl_train(
    out: Annotated[Path, typer.Option(help="the trained policy to write (an SB3 .zip)")],
    algo: Annotated[AlgoName, typer.Option(help="SB3 algorithm.")] = "sac",
    timesteps: Annotated[int, typer.Option(min=1, max=10**8, help="environment steps (gait cycles)")] = 20_000,
    episode_cycles: Annotated[int, typer.Option("--episode-cycles", min=1, max=100_000,
                                                help="gait cycles per training episode")] = 100,
    subject: Annotated[SubjectName, typer.Option(help=SUBJECT_HELP)] = "tutorial",
    backend: Annotated[BackendName, typer.Option(help="Physics engine.")] = "mujoco",
    noise: Annotated[NoiseName, typer.Option(help=NOISE_HELP)] = "none",
    seed: Annotated[int, typer.Option(min=0, max=MAX_SEED, help="training seed")] = 0,
    json_out: Annotated[bool, typer.Option("--json", help="print exactly one JSON object")] = False,
) -> None:
    """Train SAC or PPO on many simulated tuning trials (each episode a fresh initial impedance)."""
    from kneetune.cli.tune import simulator_factory
    from kneetune.experiment.config import ExperimentConfig
    from kneetune.rl.train import RLConfig, _sb3, train

    output_file(out, "--out")
    with user_errors():
        rl = RLConfig(algo=algo, timesteps=timesteps, episode_cycles=episode_cycles, seed=seed)
        cfg = ExperimentConfig(subject=subject, backend=backend, noise=noise)
        _sb3()  # the extra is there, before any work
        summary = train(rl, cfg, out, simulator_factory(backend))
    if json_out:
        print_json(summary)
        return
    print(", ".join(f"{k} {v}" for k, v in summary.items()))


def rl_evaluate(
    policy: Annotated[Path, typer.Option(help="a policy written by kneetune rl train")],
    subject: Annotated[SubjectName, typer.Option(help=SUBJECT_HELP)] = "tutorial",
    backend: Annotated[BackendName, typer.Option(help="Physics engine.")] = "mujoco",
    noise: Annotated[NoiseName, typer.Option(help=NOISE_HELP)] = "none",
    trials: Annotated[int, typer.Option(min=1, max=MAX_TRIALS, help="trials")] = 30,
    seed: Annotated[int, typer.Option(min=0, max=MAX_SEED, help="run seed (the initial impedances of kneetune tune)")]
    = 0,
    max_cycles: Annotated[int | None, typer.Option("--max-cycles", min=1, max=100_000,
                                                   help="gait cycles per trial (default 500)",
                                                   show_default=False)] = None,
    out: Annotated[Path | None, typer.Option(help="directory for summary.json")] = None,
    json_out: Annotated[bool, typer.Option("--json", help="print exactly one JSON object")] = False,
) -> None:
    """Tune new trials with a trained policy: success rate and tuning cycles, as kneetune tune reports them."""
    from kneetune.cli.tune import simulator_factory
    from kneetune.experiment.config import ExperimentConfig, with_overrides
    from kneetune.rl.train import evaluate

    if not policy.is_file():
        fail(f"--policy {str(policy)!r} is not a file (a policy written by kneetune rl train)")
    output_dir(out, "--out", files=("summary.json",))
    with user_errors():
        cfg = with_overrides(ExperimentConfig(subject=subject, backend=backend, noise=noise, trials=trials,
                                              seed=seed), protocol__max_cycles=max_cycles)
        summary = evaluate(policy, cfg, simulator_factory(backend), out)
    if json_out:
        print_json(summary)
        return
    m, s = summary["tuning_cycles_mean"], summary["tuning_cycles_std"]
    print(f"sb3 policy {policy} on {summary['subject']} ({summary['backend']}, noise {summary['noise']}): "
          f"success {100 * summary['success_rate']:.0f} % of {summary['trials']}, tuning cycles "
          + (f"{m:.0f} +- {s:.0f}" if m is not None and s is not None else "-"))
