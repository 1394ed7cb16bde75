"""``kneetune rl train|evaluate``: Stable-Baselines3 on the tuning environment (parsing only)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from kneetune.cli.common import print_json, user_errors

SUBJECT_HELP = "subject preset: tutorial (the papers' 1-kg walker) or adult (Winter's anthropometry)"
NOISE_HELP = "none, sensor5, sensor10, actuator5, actuator10 or human"


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    del bench_app
    rl_app = typer.Typer(help="Deep RL (Stable-Baselines3, the rl extra) on the tuning environment.",
                         no_args_is_help=True)
    rl_app.command("train")(rl_train)
    rl_app.command("evaluate")(rl_evaluate)
    app.add_typer(rl_app, name="rl")


def rl_train(
    out: Annotated[Path, typer.Option(help="the trained policy to write (an SB3 .zip)")],
    algo: Annotated[str, typer.Option(help="sac or ppo")] = "sac",
    timesteps: Annotated[int, typer.Option(min=1, max=10**8, help="environment steps (gait cycles)")] = 20_000,
    episode_cycles: Annotated[int, typer.Option("--episode-cycles", min=1, max=100_000,
                                                help="gait cycles per training episode")] = 100,
    subject: Annotated[str, typer.Option(help=SUBJECT_HELP)] = "tutorial",
    backend: Annotated[str, typer.Option(help="mujoco or opensim")] = "mujoco",
    noise: Annotated[str, typer.Option(help=NOISE_HELP)] = "none",
    seed: Annotated[int, typer.Option(min=0, max=2**31 - 1, help="training seed")] = 0,
    json_out: Annotated[bool, typer.Option("--json", help="print exactly one JSON object")] = False,
) -> None:
    """Train SAC or PPO on many simulated tuning trials (each episode a fresh initial impedance)."""
    from kneetune.cli.common import output_file
    from kneetune.cli.tune import simulator_factory
    from kneetune.tuning.config import ExperimentConfig
    from kneetune.tuning.rl import RLConfig, _sb3, train

    with user_errors():
        rl = RLConfig(algo=algo, timesteps=timesteps, episode_cycles=episode_cycles, seed=seed)
        cfg = ExperimentConfig(subject=subject, backend=backend, noise=noise)
        output_file(out, "--out")
        _sb3()  # the extra is there, before any work
        summary = train(rl, cfg, out, simulator_factory(backend))
    if json_out:
        print_json(summary)
        return
    print(", ".join(f"{k} {v}" for k, v in summary.items()))


def rl_evaluate(
    policy: Annotated[Path, typer.Option(help="a policy written by kneetune rl train")],
    subject: Annotated[str, typer.Option(help=SUBJECT_HELP)] = "tutorial",
    backend: Annotated[str, typer.Option(help="mujoco or opensim")] = "mujoco",
    noise: Annotated[str, typer.Option(help=NOISE_HELP)] = "none",
    trials: Annotated[int, typer.Option(min=1, max=100_000, help="trials")] = 30,
    seed: Annotated[int, typer.Option(min=0, help="run seed (the initial impedances of kneetune tune)")] = 0,
    max_cycles: Annotated[int | None, typer.Option("--max-cycles", help="gait cycles per trial")] = None,
    out: Annotated[Path | None, typer.Option(help="directory for summary.json")] = None,
    json_out: Annotated[bool, typer.Option("--json", help="print exactly one JSON object")] = False,
) -> None:
    """Tune new trials with a trained policy: success rate and tuning cycles, as kneetune tune reports them."""
    from kneetune.cli.tune import simulator_factory
    from kneetune.tuning.config import ExperimentConfig, with_overrides
    from kneetune.tuning.rl import evaluate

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
