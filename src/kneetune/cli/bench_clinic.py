"""``kneetune bench clinic``: every tuner on a population of simulated amputees (docs/clinic-benchmark.md)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

import typer

from kneetune.sim.registry import BackendName

SplitName = Literal["test", "train"]  # experiment.clinic_bench.SPLITS
StartName = Literal["factory", "previous", "range", "papers"]  # experiment.clinic_bench.STARTS
TargetName = Literal["nominal", "normative", "intact"]  # experiment.clinic_bench.TARGETS
ConditionsName = Literal["clinic", "papers"]  # experiment.clinic_bench.CONDITIONS
WalkingName = Literal["continuous", "episodic"]  # experiment.clinic_session.WALKING_MODES
SessionNoise = Literal["none", "sensor5", "sensor10", "actuator5", "actuator10"]  # task.noise.NOISE_PRESETS - human
UpdateName = Literal["cycle", "pice-human"]  # experiment.clinic_session.UPDATE_PROTOCOLS
StrideModelName = Literal["persistent", "white"]  # experiment.clinic_session.STRIDE_MODELS
BaseName = Literal["adult-compass", "adult"]  # subjects.population.BASE_PRESETS
ExecutorName = Literal["process", "ray"]  # experiment.clinic_bench.EXECUTORS


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    del app
    bench_app.command("clinic")(bench_clinic_cmd)


def bench_clinic_cmd(
    population: Annotated[int, typer.Option(min=1, max=10_000, help="People of the split.")] = 100,
    split: Annotated[SplitName, typer.Option(help="test (held out) or train.")] = "test",
    seed: Annotated[int | None, typer.Option(min=0, max=2**32 - 1, help="Draw another population of the split "
                                             "(default: the split's fixed seed).", show_default=False)] = None,
    start: Annotated[StartName, typer.Option(help="Starting impedance (docs/clinic-benchmark.md).")] = "factory",
    target: Annotated[TargetName, typer.Option(help="Target features (docs/clinic-benchmark.md).")] = "normative",
    tuners: Annotated[str, typer.Option(help="all, or a comma-separated list (newton+prior: Newton with the "
                                             "training split's prior).")] = "all",
    workers: Annotated[int, typer.Option(min=1, max=256, help="Parallel sessions.")] = 1,
    executor: Annotated[ExecutorName, typer.Option(help="Local processes, or Ray tasks (the ray extra).")]
    = "process",
    out: Annotated[Path, typer.Option(help="Run directory (resumed if it holds this benchmark).")]
    = Path("runs/bench/clinic"),
    conditions: Annotated[ConditionsName, typer.Option(help="clinic, or papers: FPI Table III's setting "
                                                            "(nominal targets, papers' start, episodic walking, "
                                                            "the authors' rule, 500 cycles).")] = "clinic",
    walking: Annotated[WalkingName, typer.Option(help="No reset between cycles, or every cycle from the same "
                                                      "heel strike.")] = "continuous",
    noise: Annotated[SessionNoise, typer.Option(help="Sensor or actuator noise of FPI Table III.")] = "sensor10",
    drift: Annotated[float, typer.Option(min=-0.2, max=0.2, help="Slow drift of the hip period per 100 cycles "
                                                                 "(fraction).")] = 0.0,
    max_cycles: Annotated[int, typer.Option(min=10, max=100_000, help="Gait cycles per session.")] = 200,
    update: Annotated[UpdateName, typer.Option(help="pice-human: PICE's human protocol (4 cycles averaged per "
                                                    "update, 1.5 deg, 3 %, safety 12 deg); cycle: one gait cycle "
                                                    "per update, judged alone (tolerance 1.5 deg, 2 %).")]
    = "pice-human",
    stride_model: Annotated[StrideModelName, typer.Option(help="persistent: strides correlated from one to the "
                                                               "next, stride length following stride time; "
                                                               "white: independent draws every cycle.")]
    = "persistent",
    base: Annotated[BaseName, typer.Option(help="The population's base walker: the footed adult (the "
                                                "default) or the point-footed adult-compass.")]
    = "adult",
    newton_average: Annotated[int, typer.Option(min=1, max=20, help="The newton rows hold each impedance this "
                                                "many updates and learn from their mean.")] = 1,
    newton_fall_memory: Annotated[float, typer.Option(min=0.0, max=1.0, help="The newton rows keep short of "
                                                      "where they fell, at this fraction of the fall's "
                                                      "distance (0: off).")] = 0.0,
    newton_full_step: Annotated[bool | None, typer.Option(help="The newton rows take a step clipped by the "
                                                          "action bound whole (the gain damps interior "
                                                          "steps only). Default: off.", show_default=False)]
    = None,
    newton_hold_on_estimate: Annotated[bool | None, typer.Option(help="The newton rows also hold while their "
                                                                 "model's estimate is inside the tolerance. "
                                                                 "Default: off.", show_default=False)] = None,
    newton_level_jump_gate: Annotated[float, typer.Option(min=0.0, max=100.0, help="The newton rows take an "
                                                          "innovation beyond this many sd as a jump of the "
                                                          "level (0: off).")] = 0.0,
    newton_caution: Annotated[float, typer.Option(min=0.0, max=100.0, help="The newton rows' weight of their "
                                                  "model's uncertainty in a step's expected cost.")] = 0.3,
    restart_on_reset: Annotated[bool | None, typer.Option(help="A safety reset of all four phases restarts the "
                                                          "walk from standing, as a fall does. Default: on.",
                                                          show_default=False)] = None,
    prior_population: Annotated[int, typer.Option(min=1, max=10_000, help="Training-split people "
                                                  "newton+prior's prior is learnt from.")] = 20,
    backend: Annotated[BackendName, typer.Option(help="Physics engine.")] = "mujoco",
    benchmarks: Annotated[Path | None, typer.Option(help="Also write the rows as BENCHMARKS.md's 'clinic' "
                                                         "section into this file.", show_default=False)] = None,
    report_only: Annotated[bool, typer.Option(help="Run nothing: write the results of the sessions finished "
                                                   "so far in --out.")] = False,
    json_out: Annotated[bool, typer.Option("--json", help="Print exactly one JSON object.")] = False,
) -> None:
    """Clinic sessions of every tuner: factory start, normative targets, continuous walking, falls counted."""
    from kneetune.cli.common import output_file, print_json, user_errors

    output_file(benchmarks, "--benchmarks", readable=True)
    with user_errors():
        from kneetune.bench.clinic import clinic_section, command_line
        from kneetune.experiment.clinic_bench import ClinicBenchConfig, parse_rows, run_clinic_bench
        from kneetune.experiment.clinic_session import WalkingConditions

        walk = WalkingConditions(walking=walking, noise=noise, speed_drift_per_100_cycles=drift,
                                 max_cycles=max_cycles, update_protocol=update, stride_model=stride_model,
                                 restart_on_full_reset=WalkingConditions.restart_on_full_reset
                                 if restart_on_reset is None else restart_on_reset)
        cfg = ClinicBenchConfig(population=population, split=split, seed=seed, start=start, target=target,
                                rows=parse_rows(tuners), conditions=conditions, walking=walk, backend=backend,
                                prior_population=prior_population, base=base, newton_average=newton_average,
                                newton_fall_memory=newton_fall_memory, newton_level_jump_gate=newton_level_jump_gate,
                                newton_caution=newton_caution,
                                **{k: v for k, v in (("newton_full_step", newton_full_step),
                                                     ("newton_hold_on_estimate", newton_hold_on_estimate))
                                   if v is not None})
        if conditions == "papers":
            from kneetune.experiment.clinic_bench import papers_conditions

            cfg = papers_conditions(cfg)

        def report(doc: dict[str, object]) -> None:
            if not json_out:
                print(f"{doc['row']:>14s} {doc['person']}: {'success' if doc['success'] else 'no success'}"
                      f" cycles {doc['cycles_to_success']} falls {doc['falls']}", flush=True)

        result = run_clinic_bench(cfg, out, workers=workers, executor=executor,
                                  on_session=report, report_only=report_only)
        if benchmarks is not None:
            from kneetune.report.benchmarks_md import update_section

            update_section(benchmarks, "clinic", clinic_section(result, command_line(cfg, workers)))
    if json_out:
        print_json(result)
        return
    from kneetune.experiment.clinic_report import rows_table

    print(rows_table(result))
    print(f"wrote {out / 'clinic.md'}, {out / 'clinic.json'} and the figures")
