"""``kneetune bench pice-offline``: wall time of PICE's offline training (parsing only)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated

import typer

from kneetune.cli.common import output_file, print_json, user_errors
from kneetune.tuners.pice import EVALUATIONS


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    del app
    bench_app.command("pice-offline")(bench_pice_offline)


def bench_pice_offline(
    out: Annotated[Path, typer.Option(help="Benchmarks file to update (section 'pice-offline').")]
    = Path("BENCHMARKS.md"),
    samples: Annotated[int, typer.Option(min=3, max=100_000, help="Samples per phase.")] = 135,
    repeats: Annotated[int, typer.Option(min=1, max=100, help="Trainings per row (the best is reported).")] = 3,
    data: Annotated[list[Path] | None, typer.Option(help="Also time a dataset (kneetune data collect); "
                                                        "repeatable.", show_default=False)] = None,
    seed: Annotated[int, typer.Option(min=0, max=2**32 - 1, help="Seed of the synthetic data and the random "
                                                               "initial policies.")] = 0,
    evaluation: Annotated[list[str] | None, typer.Option(
        help=f"Policy evaluation to time: {' or '.join(EVALUATIONS)}; repeatable (default: both).",
        show_default=False)] = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print exactly one JSON object.")] = False,
) -> None:
    """PICE Algorithm 1 on 135 samples per phase: synthetic (compiled and Python kernels) and datasets."""
    from dataclasses import asdict

    from kneetune.bench.pice import time_offline, write_offline_section
    from kneetune.task.dataset import validate_dataset

    output_file(out, "--out", readable=True)
    files = list(data or [])
    with user_errors():
        for f in files:
            validate_dataset(f)
        evaluations = list(evaluation or EVALUATIONS)
        for e in evaluations:
            if e not in EVALUATIONS:
                raise ValueError(f"--evaluation {e!r} is not one of {', '.join(EVALUATIONS)}")
        load_start = os.getloadavg()[0]
        rows = time_offline(samples=samples, repeats=repeats, seed=seed, data_files=files, evaluations=evaluations)
        extra = "".join(f" --evaluation {e}" for e in evaluations) + "".join(f" --data {f}" for f in files)
        write_offline_section(out, rows, f"kneetune bench pice-offline --samples {samples} --repeats {repeats}"
                                         f"{extra}", (load_start, os.getloadavg()[0]))
    if json_out:
        print_json({"rows": [asdict(r) for r in rows]})
        return
    for r in rows:
        print(f"{r.source:40s} {r.evaluation:11s} {r.kernel:8s} {r.best_s:7.3f} s  iterations {list(r.iterations)}  "
              f"converged {sum(r.converged)}/4")
