"""``kneetune data collect|validate``: offline datasets of tuning transitions (parsing only)."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from kneetune.cli.common import (
    SUBJECT_HELP,
    HeightM,
    MassKg,
    SubjectName,
    fail,
    output_file,
    print_json,
    user_errors,
)
from kneetune.cli.tune import NOISE_HELP, NoiseName
from kneetune.experiment.config import MAX_SEED
from kneetune.sim.registry import BackendName

data_app = typer.Typer(help="Offline datasets of tuning transitions (Parquet): collect, validate.",
                       no_args_is_help=True)


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    del bench_app
    app.add_typer(data_app, name="data")


@data_app.command("collect")
def collect(
    out: Annotated[Path, typer.Option(help="dataset to write (Parquet)")],
    behavior: Annotated[str, typer.Option(help="behaviour policy: random (Gaussian actions) or a registered tuner")]
    = "random",
    updates: Annotated[int, typer.Option(min=1, max=1_000_000, help="impedance updates (samples per phase)")] = 135,
    seed: Annotated[int, typer.Option(min=0, max=MAX_SEED, help="run seed (initial impedances, behaviour, noise)")]
    = 0,
    subject: Annotated[SubjectName | None, typer.Option(help=SUBJECT_HELP + " Default: the config's.",
                                                        show_default=False)] = None,
    mass_kg: MassKg = None,
    height_m: HeightM = None,
    backend: Annotated[BackendName | None, typer.Option(help="Physics engine (default: the config's).",
                                                        show_default=False)] = None,
    noise: Annotated[NoiseName | None, typer.Option(help=NOISE_HELP + " Default: the config's.",
                                                    show_default=False)] = None,
    random_sd: Annotated[float, typer.Option("--random-sd", min=0.01, max=10.0,
                                             help="sd of the random behaviour's scaled actions")] = 0.5,
    config: Annotated[Path | None, typer.Option(help="experiment config TOML (default: the PICE protocol)")] = None,
    json_out: Annotated[bool, typer.Option("--json", help="print exactly one JSON object")] = False,
) -> None:
    """Walk N impedance updates of a behaviour policy in simulation and write the samples (x, u, g, x')."""
    from kneetune.cli.tune import simulator_factory
    from kneetune.experiment.collect import collect as collect_samples
    from kneetune.experiment.config import ExperimentConfig, load_config, with_overrides
    from kneetune.runguard import output_file_lock
    from kneetune.task.dataset import write_dataset
    from kneetune.tuners import registry
    from kneetune.tuners.pice import pice_experiment

    if behavior != "random" and behavior not in registry.names():
        fail(f"--behavior {behavior!r} is not random or one of {', '.join(registry.names())}")
    output_file(out, "--out")
    with user_errors():
        base = load_config(config) if config else pice_experiment(ExperimentConfig(tuner="pice"))
        cfg = with_overrides(base, subject=subject, mass_kg=mass_kg, height_m=height_m, backend=backend,
                             noise=noise, seed=seed)
        factory = simulator_factory(cfg.backend)

        def progress(n: int) -> None:
            if not json_out and (n % 25 == 0 or n == updates):
                print(f"\r{n}/{updates} updates", end="", file=sys.stderr, flush=True)

        with output_file_lock(out):
            result = collect_samples(cfg, factory, behavior, updates, random_sd=random_sd, progress=progress)
            write_dataset(out, result.table)
        if not json_out:
            print(file=sys.stderr)
    summary = {"out": str(out), "rows": result.table.num_rows, "samples": result.samples, "trials": result.trials,
               "resets": result.resets, "falls": result.falls, "wall_s": result.wall_s}
    if json_out:
        print_json(summary)
        return
    print(f"wrote {out}: {result.samples} samples x 4 phases from {result.trials} trial(s) of {behavior}, "
          f"{result.resets} resets, {result.falls} falls, {result.wall_s:.1f} s")


@data_app.command("validate")
def validate(
    file: Annotated[Path, typer.Argument(help="dataset (Parquet) to check")],
    json_out: Annotated[bool, typer.Option("--json", help="print exactly one JSON object")] = False,
) -> None:
    """Check a dataset's schema, units and values; a bad file gives one line naming the column and row (exit 2)."""
    from kneetune.task.dataset import validate_dataset

    with user_errors():
        info = validate_dataset(file)
    if json_out:
        print_json({"valid": True, **info.to_dict()})
        return
    subj = info.metadata.get("subject") or {}
    beh = info.metadata.get("behavior") or {}
    print(f"{file}: valid, {info.rows} rows, samples per phase {list(info.samples_per_phase)}, subject "
          f"{subj.get('description', subj.get('name'))}, behaviour {beh.get('name')}, seed {info.metadata.get('seed')}")
