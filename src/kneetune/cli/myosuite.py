"""``kneetune bench myosuite``: MyoSuite's OSL model beside the MuJoCo walker (writes BENCHMARKS.md)."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    del app
    bench_app.command("myosuite")(bench_myosuite)


def bench_myosuite(
    out: Annotated[Path, typer.Option(help="Benchmarks file to update (its other sections are kept).")] = Path(
        "BENCHMARKS.md"),
    cycles: Annotated[int, typer.Option(min=0, max=10_000, help="Continuous cycles per engine for the "
                                                                "throughput rows (0: none).")] = 20,
    runs: Annotated[
        list[Path] | None,
        typer.Option("--run", help="A finished `kneetune tune` run directory to tabulate (repeatable).",
                     show_default=False),
    ] = None,
) -> None:
    """The FSM cross-check, cycles per second of the myosuite engines and the MuJoCo walker in one run,
    and the success and tuning cycles of the given tuning runs."""
    from kneetune.bench.myosuite import run_myosuite_benchmark
    from kneetune.cli.common import output_file, user_errors
    from kneetune.sim.registry import require_backend

    output_file(out, "--out", readable=True)
    with user_errors():
        require_backend("myosuite")
        for r in runs or []:
            if not (r / "summary.json").is_file():
                raise ValueError(f"--run {str(r)!r} is not a finished tuning run (no summary.json)")
        command = " ".join(["kneetune bench myosuite", *sys.argv[3:]])
        print(run_myosuite_benchmark(out, cycles=cycles, runs=list(runs or []), command=command))
