"""``kneetune pretrain``: a registered tuner's offline training (parsing only)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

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
from kneetune.experiment.config import MAX_SEED
from kneetune.sim.registry import BackendName
from kneetune.tuners.pice import EvaluationName


def with_evaluation(base: Any, tuner: str, evaluation: str) -> Any:
    """``base`` with the PICE table's ``evaluation`` set (ValueError for another tuner or value)."""
    import dataclasses

    settings = base.settings(tuner)
    if not hasattr(settings, "evaluation"):
        raise ValueError(f"--evaluation applies to a tuner with an evaluation setting (pice), not {tuner!r}")
    return base.with_settings(tuner, dataclasses.replace(settings, evaluation=evaluation))


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    del bench_app
    app.command("pretrain")(pretrain)


def pretrain(
    tuner: Annotated[str, typer.Option(help="a registered tuner that offers offline training")],
    out: Annotated[Path, typer.Option(help="artefact to write (JSON): a policy, a prior, ...")],
    data: Annotated[list[Path] | None, typer.Option(help="offline dataset (Parquet); repeat for several")] = None,
    population: Annotated[int | None, typer.Option(min=1, max=10_000, help="simulated subjects of a prior")] = None,
    seed: Annotated[int, typer.Option(min=0, max=MAX_SEED, help="seed")] = 0,
    subject: Annotated[SubjectName, typer.Option(help=SUBJECT_HELP)] = "tutorial",
    mass_kg: MassKg = None,
    height_m: HeightM = None,
    backend: Annotated[BackendName, typer.Option(help="Physics engine.")] = "mujoco",
    config: Annotated[Path | None, typer.Option(help="experiment config TOML (protocol, bounds, tuner table)")] = None,
    evaluation: Annotated[EvaluationName | None, typer.Option(
        help="PICE policy evaluation: paper (eq. (21)) or regularised (least projected Bellman error, always "
             "converges); default: the config's")] = None,
    json_out: Annotated[bool, typer.Option("--json", help="print exactly one JSON object")] = False,
) -> None:
    """Train a tuner before any online cycle (PICE's Algorithm 1 on offline data, a prior, ...)."""
    from kneetune.experiment.config import ExperimentConfig, load_config
    from kneetune.runguard import output_file_lock
    from kneetune.tuners import registry
    from kneetune.tuners.registry import PretrainRequest

    output_file(out, "--out")
    for path in data or ():
        if not path.is_file():
            fail(f"--data {str(path)!r} is not a readable file (an offline dataset, Parquet)")
    with user_errors():
        spec = registry.get(tuner)
        hook = spec.pretrain_hook()
        if hook is None:
            offered = [n for n in registry.names() if registry.get(n).pretrain is not None]
            raise ValueError(f"tuner {tuner!r} has no offline training; these do: {', '.join(offered) or 'none'}")
        base = load_config(config) if config else ExperimentConfig(tuner=tuner)
        if evaluation is not None:
            base = with_evaluation(base, tuner, evaluation)
        request = PretrainRequest(
            out=str(out), data_files=tuple(str(p) for p in data or ()), population=population, seed=seed,
            subject=subject, mass_kg=mass_kg, height_m=height_m, backend=backend, experiment=base,
        )
        with output_file_lock(out):
            summary = hook(base.settings(tuner), request)
    if json_out:
        print_json(summary)
        return
    print(", ".join(f"{k} {v}" for k, v in summary.items()) + f"; wrote {out}")
