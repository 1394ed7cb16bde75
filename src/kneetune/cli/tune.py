"""``kneetune tune``, ``demo``, ``reproduce``, ``bench tuners|tuning``: parsing only."""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Annotated, Any

import typer

from kneetune.cli.common import fail, print_json, user_errors

SUBJECT_HELP = "subject preset: tutorial (the papers' 1-kg walker) or adult (Winter's anthropometry)"
NOISE_HELP = "none, sensor5, sensor10, actuator5, actuator10 or human"
EXECUTOR_HELP = "process (a local process pool) or ray (one Ray task per trial)"


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    app.command("tune")(tune)
    app.command("demo")(demo)
    app.command("reproduce")(reproduce)
    bench_app.command("tuners")(bench_tuners)
    bench_app.command("tuning")(bench_tuning)


def simulator_factory(backend: str) -> Any:
    """A picklable ``(subject, start=...) -> Simulator`` for ``backend`` (engines imported lazily);
    tuning reads only the prosthetic knee, so the intact knee's cycle is not waited for."""
    from functools import partial

    try:
        from kneetune.sim.registry import BACKENDS, make_simulator
    except ImportError as exc:  # pragma: no cover - depends on the working tree
        fail(f"the walking simulator is not available ({exc})")
    if backend not in BACKENDS:
        fail(f"--backend {backend!r} is not one of {', '.join(BACKENDS)}")
    return partial(make_simulator, backend, measure_intact=False)


def _tuner_help() -> str:
    from kneetune.tuners import registry

    return "registered tuner: " + ", ".join(registry.names())


def tune(
    tuner: Annotated[str | None, typer.Option(help="a registered tuner: fpi, dhdp, oracle (a reference), ...")] = None,
    fpi_mode: Annotated[str | None, typer.Option("--fpi-mode", help="batch or incremental")] = None,
    per: Annotated[bool, typer.Option("--per", help="FPI prioritised experience replay (eqs. 19-20)")] = False,
    supplemental: Annotated[Path | None, typer.Option(help="FPI supplemental value: a trial's _value.json")] = None,
    policy: Annotated[Path | None, typer.Option(help="a pretrained policy (tuners with policy_file)")] = None,
    prior: Annotated[Path | None, typer.Option(help="start from a learnt prior (tuners with prior_file)")] = None,
    subject: Annotated[str | None, typer.Option(help=SUBJECT_HELP)] = None,
    mass_kg: Annotated[float | None, typer.Option("--mass-kg", help="adult body mass in kg")] = None,
    height_m: Annotated[float | None, typer.Option("--height-m", help="adult height in m")] = None,
    backend: Annotated[str | None, typer.Option(help="mujoco or opensim")] = None,
    trials: Annotated[int | None, typer.Option(help="number of trials")] = None,
    max_cycles: Annotated[int | None, typer.Option("--max-cycles", help="gait cycles per trial")] = None,
    noise: Annotated[str | None, typer.Option(help=NOISE_HELP)] = None,
    seed: Annotated[int | None, typer.Option(help="run seed (trial seeds derive from it)")] = None,
    workers: Annotated[int | None, typer.Option(help="parallel trials")] = None,
    executor: Annotated[str | None, typer.Option(help=EXECUTOR_HELP)] = None,
    address: Annotated[str | None, typer.Option(help="Ray cluster address (with --executor ray)")] = None,
    target: Annotated[Path | None, typer.Option(help="target features TOML (default: reachable)")] = None,
    plot: Annotated[Path | None, typer.Option(help="PNG of one trial's convergence (PICE paper Fig. 6)")] = None,
    plot_trial: Annotated[int, typer.Option("--plot-trial", help="which trial --plot draws")] = 0,
    json_out: Annotated[bool, typer.Option("--json", help="print exactly one JSON object")] = False,
    out: Annotated[Path | None, typer.Option(help="output directory (resumes finished trials)")] = None,
    config: Annotated[Path | None, typer.Option(help="experiment config TOML (options override it)")] = None,
) -> None:
    """Run N tuning trials of a registered tuner and summarise success rate and tuning time."""
    from kneetune.tuning.config import ExperimentConfig, load_config, with_overrides
    from kneetune.tuning.experiment import run_experiment
    from kneetune.tuning.trial_plot import plot_trial as draw_trial

    with user_errors():
        cfg = load_config(config) if config else ExperimentConfig()
        cfg = with_overrides(
            cfg,
            tuner=tuner,
            subject=subject,
            mass_kg=mass_kg,
            height_m=height_m,
            backend=backend,
            trials=trials,
            noise=noise,
            seed=seed,
            workers=workers,
            executor=executor,
            address=address,
            target_file=str(target) if target else None,
            protocol__max_cycles=max_cycles,
        )
        if fpi_mode or per or supplemental:
            if cfg.tuner != "fpi":
                raise ValueError("--fpi-mode, --per and --supplemental apply to --tuner fpi only")
            cfg = with_overrides(
                cfg,
                fpi__mode=fpi_mode,
                fpi__prioritized=True if per else None,
                fpi__supplemental_file=str(supplemental) if supplemental else None,
            )
        for option, field_name, value in (("--policy", "policy_file", policy), ("--prior", "prior_file", prior)):
            if value is not None:
                if not hasattr(cfg.settings(), field_name):
                    raise ValueError(f"{option} does not apply to --tuner {cfg.tuner} (its config has no {field_name})")
                cfg = with_overrides(cfg, **{f"{cfg.tuner}__{field_name}": str(value)})
        if plot is not None and not 0 <= plot_trial < cfg.trials:
            raise ValueError(f"--plot-trial {plot_trial} must be in [0, {cfg.trials - 1}]")
        factory = simulator_factory(cfg.backend)
        out_dir = out or Path("runs") / "tune" / f"{cfg.label()}-{cfg.subject}-{cfg.backend}-{cfg.noise}-s{cfg.seed}"

        def on_trial(s: dict[str, Any]) -> None:
            if not json_out:
                tc = s["tuning_cycles"]
                print(
                    f"trial {s['trial']:3d}: {'success' if s['success'] else 'failed '} "
                    f"cycles {tc if tc is not None else '-':>4} resets {s['resets']:3d}",
                    file=sys.stderr,
                )

        summary = run_experiment(cfg, out_dir, factory, on_trial=on_trial)
        if plot is not None:
            draw_trial(out_dir, plot_trial, plot)
    if json_out:
        print_json(summary)
        return
    m, s = summary["tuning_cycles_mean"], summary["tuning_cycles_std"]
    print(
        f"{summary['label']} on {summary['subject']} ({summary['backend']}, noise {summary['noise']}, "
        f"criterion {summary['criterion']}): success {100 * summary['success_rate']:.0f} % of {summary['trials']}, "
        "tuning cycles " + (f"{m:.0f} +- {s:.0f}" if m is not None and s is not None else "-")
        + f"; results in {out_dir}" + (f"; figure {plot}" if plot else "")
    )


def reproduce(
    table: Annotated[str, typer.Argument(help="fpi-table2, fpi-table3 or fpi-table4")],
    subject: Annotated[str, typer.Option(help=SUBJECT_HELP)] = "tutorial",
    mass_kg: Annotated[float | None, typer.Option("--mass-kg", help="adult body mass in kg")] = None,
    height_m: Annotated[float | None, typer.Option("--height-m", help="adult height in m")] = None,
    backend: Annotated[str, typer.Option(help="mujoco or opensim")] = "mujoco",
    trials: Annotated[int, typer.Option(help="trials per row")] = 30,
    seed: Annotated[int, typer.Option(help="run seed (the same initial impedances in every row)")] = 0,
    workers: Annotated[int, typer.Option(help="parallel trials")] = 1,
    executor: Annotated[str, typer.Option(help=EXECUTOR_HELP)] = "process",
    address: Annotated[str | None, typer.Option(help="Ray cluster address (with --executor ray)")] = None,
    max_cycles: Annotated[int | None, typer.Option("--max-cycles", help="gait cycles per trial")] = None,
    config: Annotated[Path | None, typer.Option(help="base experiment config TOML")] = None,
    out: Annotated[Path | None, typer.Option(help="output directory (resumes)")] = None,
    json_out: Annotated[bool, typer.Option("--json", help="print exactly one JSON object")] = False,
) -> None:
    """One paper table: every row with 95 % intervals and the paper's figures; Markdown, JSON and PNG."""
    from kneetune.tuning.config import ExperimentConfig, load_config, with_overrides
    from kneetune.tuning.reproduce import TABLES, run_table

    with user_errors():
        if table not in TABLES:
            raise ValueError(f"table {table!r} is not one of {', '.join(TABLES)}")
        base = load_config(config) if config else ExperimentConfig()
        base = with_overrides(
            base, subject=subject, mass_kg=mass_kg, height_m=height_m, backend=backend, trials=trials,
            seed=seed, workers=workers, executor=executor, address=address, protocol__max_cycles=max_cycles,
        )
        factory = simulator_factory(backend)
        out_dir = out or Path("runs") / "reproduce" / f"{table}-{base.subject}-{backend}-s{seed}"

        def on_trial(tag: str, s: dict[str, Any]) -> None:
            if not json_out:
                print(f"{tag} trial {s['trial']:3d}: {'success' if s['success'] else 'failed'} "
                      f"cycles {s['tuning_cycles']} resets {s['resets']}", file=sys.stderr)

        doc = run_table(table, base, out_dir, factory, on_trial=on_trial)
    if json_out:
        print_json(doc)
        return
    print(Path(doc["markdown"]).read_text(), end="")
    print(f"figure: {doc['figure']}; JSON: {Path(doc['markdown']).with_suffix('.json')}")


def demo(
    subject: Annotated[str, typer.Option(help=SUBJECT_HELP)] = "tutorial",
    backend: Annotated[str, typer.Option(help="mujoco or opensim")] = "mujoco",
    seed: Annotated[int, typer.Option(help="run seed")] = 0,
    trial: Annotated[int, typer.Option(help="trial index within the run")] = 0,
    max_cycles: Annotated[int, typer.Option("--max-cycles", help="gait cycles")] = 500,
    out: Annotated[Path, typer.Option(help="output directory")] = Path("runs/demo"),
) -> None:
    """One FPI tuning trial with a progress bar, a before/after table and PNGs of the profiles and convergence."""
    import dataclasses

    import numpy as np
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
    from rich.table import Table

    from kneetune.phases import PHASE_NAMES
    from kneetune.tuning.config import ExperimentConfig
    from kneetune.tuning.experiment import (
        build_problem,
        build_simulator,
        draw_initial_table,
        prepare_output,
        run_one,
    )
    from kneetune.tuning.results import write_trial
    from kneetune.tuning.trial_plot import plot_trial as draw_trial

    console = Console()
    with user_errors():
        if trial < 0:
            raise ValueError(f"--trial {trial} must be >= 0")
        cfg = ExperimentConfig(tuner="fpi", subject=subject, backend=backend, seed=seed, trials=trial + 1)
        cfg = dataclasses.replace(cfg, protocol=dataclasses.replace(cfg.protocol, max_cycles=max_cycles))
        sim = build_simulator(cfg, simulator_factory(backend))
        problem = build_problem(cfg, sim)
        run_dir = out / f"{cfg.label()}-{subject}-{backend}-s{seed}"
        prepare_output(cfg, run_dir, problem)
        draw = draw_initial_table(cfg, sim, problem, [trial])[trial]
        with Progress(
            TextColumn("FPI tuning"), BarColumn(), MofNCompleteColumn(), TextColumn("cycles"),
            TextColumn("{task.fields[status]}"), TimeElapsedColumn(), console=console,
        ) as bar:
            task = bar.add_task("tune", total=max_cycles, status="")

            def progress(cycles: int, rec: Any) -> None:
                bar.update(task, completed=cycles, status=f"resets {rec.resets}")

            outcome = run_one(cfg, trial, sim, problem, draw, progress=progress)
        write_trial(run_dir, trial, outcome.seed, outcome.record, outcome.summary, outcome.artefacts)
    rec = outcome.record
    table = Table(
        title=f"FPI on {subject} ({backend}), trial {trial} of run seed {seed}: "
        + (f"success after {rec.tuning_cycles} cycles" if rec.success else f"no success in {rec.cycles_run} cycles")
        + f", {rec.resets} resets"
    )
    for col in ("phase", "peak err. before (deg)", "after (deg)", "duration err. before (% cycle)", "after"):
        table.add_column(col, justify="right")
    rows = [i for i, p in enumerate(rec.peak_error_rad) if np.all(np.isfinite(p))]
    first, last = rows[0], rows[-1]
    for m, name in enumerate(PHASE_NAMES):
        table.add_row(
            name,
            f"{math.degrees(rec.peak_error_rad[first][m]):+.2f}",
            f"{math.degrees(rec.peak_error_rad[last][m]):+.2f}",
            f"{100 * rec.duration_error_frac[first][m]:+.1f}",
            f"{100 * rec.duration_error_frac[last][m]:+.1f}",
        )
    console.print(table)
    console.print(
        f"One trial (the first of run seed {seed}), not a statistic: success rates over 30 trials are in "
        "BENCHMARKS.md, section 'tuning' (kneetune bench tuning / kneetune reproduce fpi-table3)."
    )
    png = out / "knee_profiles.png"
    _plot_profiles(png, rec, problem.target, subject)
    conv = out / "convergence.png"
    draw_trial(run_dir, trial, conv)
    console.print(f"knee profiles: {png}; convergence: {conv}")


def _plot_profiles(path: Path, rec: Any, target: Any, subject: str) -> None:
    from kneetune.report.figures import plot_knee_profiles

    curves = {}
    for prof, label in ((rec.initial_profile_rad, "initial"), (rec.final_profile_rad, "final (FPI)"),
                        (target.profile_rad, "target")):
        if prof is not None:
            import numpy as np

            curves[label] = np.asarray(prof, dtype=float)
    plot_knee_profiles(path, curves, title=f"prosthetic knee, {subject}",
                       styles={"initial": "C0--", "final (FPI)": "C1-", "target": "k:"})


def bench_tuners(
    out: Annotated[Path, typer.Option(help="benchmarks file to update")] = Path("BENCHMARKS.md"),
    updates: Annotated[int, typer.Option(help="updates timed per tuner")] = 400,
    json_out: Annotated[bool, typer.Option("--json", help="print one JSON object")] = False,
) -> None:
    """Tuner compute time per update, no simulator (writes BENCHMARKS.md section 'tuners')."""
    from dataclasses import asdict

    from kneetune.tuning.bench import time_tuners, write_tuners_section

    with user_errors():
        rows = time_tuners(updates=updates)
    write_tuners_section(out, rows, f"kneetune bench tuners --updates {updates}")
    if json_out:
        print_json({"rows": [asdict(r) for r in rows]})
        return
    for r in rows:
        print(f"{r.name:22s} mean {r.mean_us:7.0f} us  slowest {r.max_us:7.0f} us (CPU {r.max_cpu_us:6.0f} us) "
              "per 4-phase update")


def bench_tuning(
    out: Annotated[Path, typer.Option(help="benchmarks file to update")] = Path("BENCHMARKS.md"),
    backend: Annotated[str, typer.Option(help="mujoco or opensim")] = "mujoco",
    trials: Annotated[int, typer.Option(help="trials per row")] = 30,
    workers: Annotated[int, typer.Option(help="parallel trials")] = 2,
    executor: Annotated[str, typer.Option(help=EXECUTOR_HELP)] = "process",
    seed: Annotated[int, typer.Option(help="run seed")] = 0,
    runs_dir: Annotated[Path, typer.Option("--runs-dir", help="where the runs are written (resumed)")] = Path(
        "runs/bench-tuning"
    ),
    config: Annotated[Path | None, typer.Option(help="base experiment config TOML")] = None,
    json_out: Annotated[bool, typer.Option("--json", help="print one JSON object")] = False,
) -> None:
    """FPI Table III (every condition, every registered tuner) on tutorial and adult (BENCHMARKS.md 'tuning')."""
    from kneetune.tuning.bench import run_tuning_benchmark, write_tuning_section
    from kneetune.tuning.config import ExperimentConfig, load_config, with_overrides

    with user_errors():
        base = load_config(config) if config else ExperimentConfig()
        base = with_overrides(base, backend=backend, trials=trials, workers=workers, executor=executor, seed=seed)
        factory = simulator_factory(backend)

        def on_trial(tag: str, s: dict[str, Any]) -> None:
            if not json_out:
                print(f"{tag} trial {s['trial']:3d}: {'success' if s['success'] else 'failed'} "
                      f"cycles {s['tuning_cycles']} resets {s['resets']}", file=sys.stderr)

        docs = run_tuning_benchmark(factory, runs_dir, base, on_trial=on_trial)
    command = f"kneetune bench tuning --backend {backend} --trials {trials} --workers {workers} --seed {seed}"
    if config:
        command += f" --config {config}"
    write_tuning_section(out, docs, command, base)
    if json_out:
        print_json({"tables": docs})
        return
    for d in docs:
        print(Path(d["markdown"]).read_text(), end="")
