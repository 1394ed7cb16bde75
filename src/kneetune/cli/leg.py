"""``kneetune leg run|check`` and ``kneetune bench leg``: parsing only (the hardware path)."""

from __future__ import annotations

import contextlib
import dataclasses
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Literal

import typer

from kneetune.cli.common import (
    AnySubjectName,
    HeightM,
    MassKg,
    fail,
    output_dir,
    output_file,
    print_json,
    user_errors,
)
from kneetune.cli.subject import ANY_SUBJECT_HELP
from kneetune.experiment.config import MAX_SEED, MAX_TRIALS

if TYPE_CHECKING:
    from kneetune.hardware.direct import LegSettings

EXIT_SIGINT = 130
MAX_LEG_CYCLES = 10_000
MAX_SAMPLES = 100_000
FSMName = Literal["prosthesis", "two-foot"]  # hardware.direct.LegSettings.fsm


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    leg_app = typer.Typer(help="The hardware path: an Open-Source Leg, or the virtual leg.", no_args_is_help=True)
    leg_app.command("run")(leg_run)
    leg_app.command("check")(leg_check)
    app.add_typer(leg_app, name="leg")
    bench_app.command("leg")(bench_leg)


#: why the leg commands default to the point-footed adult (docs/hardware.md, "The footed adult")
LEG_DEFAULT_HELP = (" Default: adult-compass, the walker the leg's first sections were measured on.")
#: ``--rate-hz``: the range is hardware.direct.LEG_RATE_RANGE_HZ's (the divisibility is checked there)
RateHz = Annotated[float | None, typer.Option(
    "--rate-hz", min=100.0, max=1000.0,
    help="the leg's control rate in Hz, 100-1000, a whole fraction of the walker's own rate (the "
         "virtual walker takes that many of its ticks per control tick). Default: 300 Hz "
         "(the footed adult's 900-Hz walker: 3 physics ticks per control tick)", show_default=False)]


WatchdogFloorMs = Annotated[float | None, typer.Option(
    "--watchdog-floor-ms", min=0.0, max=50.0,
    help="the paced watchdog's least deadline in ms, 0-50 (its deadline is 2.5 control periods, at least this). "
         "Default: 0 (2.5 periods: a stall safe within 3 ticks); a host that pauses the control process "
         "for longer needs more (25 ms outlasted this project's shared host)", show_default=False)]


def _leg_settings(subject: str, mass_kg: float | None, height_m: float | None, rate_hz: float | None,
                  fsm: str = "prosthesis", watchdog_floor_ms: float | None = None) -> LegSettings:
    """The leg's settings, with the rate checked against the walker (ValueError: one line)."""
    from kneetune.hardware.direct import LegSettings, leg_rate_hz
    from kneetune.subjects import make_subject

    settings = LegSettings(fsm=fsm, rate_hz=rate_hz)
    if watchdog_floor_ms is not None:
        settings = dataclasses.replace(settings, watchdog_floor_ms=watchdog_floor_ms)
    leg_rate_hz(make_subject(subject, mass_kg=mass_kg, height_m=height_m), settings)
    return settings


def _sdk() -> None:
    from kneetune.hardware.sdk import SdkMissing, require_sdk

    try:
        require_sdk()
    except SdkMissing as exc:
        fail(str(exc))


def leg_run(
    virtual: Annotated[bool, typer.Option("--virtual", help="the virtual leg (MuJoCo walker behind the SDK)")] = False,
    config: Annotated[Path | None, typer.Option(help="leg.toml of a real leg (see docs/hardware.md)")] = None,
    subject: Annotated[AnySubjectName, typer.Option(help="Virtual leg: " + ANY_SUBJECT_HELP + LEG_DEFAULT_HELP)
                       ] = "adult-compass",
    mass_kg: MassKg = None,
    height_m: HeightM = None,
    tuner: Annotated[str, typer.Option(help="a registered tuner (the hardware path is tested with fpi and dhdp)")]
    = "fpi",
    max_cycles: Annotated[int, typer.Option("--max-cycles", min=1, max=MAX_LEG_CYCLES,
                                            help="measured gait cycles (updates) of the trial")] = 100,
    seed: Annotated[int, typer.Option(min=0, max=MAX_SEED, help="run seed (trial seeds as in kneetune tune)")] = 0,
    trial: Annotated[int, typer.Option(min=0, max=MAX_TRIALS - 1, help="trial index within the run seed")] = 0,
    fsm: Annotated[FSMName, typer.Option(help="prosthesis (own load cell only) or two-foot")] = "prosthesis",
    inject: Annotated[str | None, typer.Option(help="FAULT@T_S: nan-encoder, frozen-encoder, tuner-stall, "
                                                    "sdk-error or control-stall at T_S seconds")] = None,
    fast: Annotated[bool, typer.Option("--fast", help="unpaced: as fast as the machine allows (no timing figures)")]
    = False,
    rate_hz: RateHz = None,
    watchdog_floor_ms: WatchdogFloorMs = None,
    out: Annotated[Path | None, typer.Option(help="directory for the per-cycle Parquet logs")] = None,
    json_out: Annotated[bool, typer.Option("--json", help="print exactly one JSON object")] = False,
) -> None:
    """Run a tuning trial through the whole hardware path: control, tuner and watchdog processes."""
    from kneetune.experiment.config import ExperimentConfig
    from kneetune.hardware.plant import FaultSpec
    from kneetune.hardware.trial import leg_tuners

    if virtual == (config is not None):
        fail("give exactly one of --virtual and --config leg.toml")
    if tuner not in leg_tuners():
        fail(f"--tuner {tuner!r} is not one of {', '.join(leg_tuners())} (the tuners that run on a leg)")
    if config is not None and rate_hz is not None:
        fail("--rate-hz is for the virtual leg: a real leg's rate is leg.toml's rate_hz")
    with user_errors():
        fault = FaultSpec.parse(inject) if inject else None
        settings = _leg_settings(subject, mass_kg, height_m, rate_hz, fsm=fsm, watchdog_floor_ms=watchdog_floor_ms)
    output_dir(out, "--out")
    if config is not None:  # the leg.toml (limits within the actuator's ceilings) before anything else
        with user_errors():
            from kneetune.hardware.config import load_leg_config

            load_leg_config(config)
    _sdk()
    if config is not None:
        fail("tuning on a real leg is not enabled in this version: run `kneetune leg check --config` and the "
             "checklist in docs/hardware.md; the control path is exercised on the virtual leg")
    with user_errors():
        cfg = ExperimentConfig(tuner=tuner, subject=subject, mass_kg=mass_kg, height_m=height_m, seed=seed)
        cfg = dataclasses.replace(cfg, protocol=dataclasses.replace(cfg.protocol, max_cycles=max_cycles))
        from kneetune.hardware.run import Interrupted, RunOptions, run_virtual_leg

        try:
            result = run_virtual_leg(cfg, settings, RunOptions(paced=not fast, fault=fault, out_dir=out, trial=trial))
        except Interrupted as exc:
            print(exc.line, file=sys.stderr)
            raise typer.Exit(exc.code) from None
    code = int(result["exit_code"])
    if json_out:
        print_json(result)
        if code:
            raise typer.Exit(code)
        return
    rate = result["rate_hz_mean"]
    print(f"virtual leg, {result['subject']}, {result['tuner']}: "
          + (f"success after {result['tuning_cycles']} measured cycles" if result["success"] else "no success")
          + f" ({result['leg_cycles']} gait cycles walked)"
          + (f"; loop {rate:.1f} Hz, p99 period {result['period_p99_ms']:.2f} ms, {result['late_ticks']} late ticks"
             if rate else "")
          + "".join(f"; {t['source']}: {t['reason']} at {t['t_s']:.2f} s, safe within {t['safe_within_ticks']} ticks"
                    for t in result["watchdog_trips"]))
    if code:
        from kneetune.hardware.run import EXIT_CODES

        print(f"kneetune: leg: exit {code}: {EXIT_CODES[code]}"
              + (f"; incidents in {result['events']}" if result["events"] else ""), file=sys.stderr)
        raise typer.Exit(code)


def leg_check(
    virtual: Annotated[bool, typer.Option("--virtual", help="check the virtual leg's devices")] = False,
    config: Annotated[Path | None, typer.Option(help="leg.toml of a real leg")] = None,
    subject: Annotated[AnySubjectName, typer.Option(help="Virtual leg: " + ANY_SUBJECT_HELP + LEG_DEFAULT_HELP)
                       ] = "adult-compass",
    samples: Annotated[int, typer.Option(min=1, max=MAX_SAMPLES, help="reads per sensor")] = 30,
    rate_hz: RateHz = None,
    json_out: Annotated[bool, typer.Option("--json", help="print exactly one JSON object")] = False,
) -> None:
    """Read every sensor and report units and signs before anything moves (nothing is commanded)."""
    if virtual == (config is not None):
        fail("give exactly one of --virtual and --config leg.toml")
    if virtual:
        with user_errors():
            _leg_settings(subject, None, None, rate_hz)
    elif rate_hz is not None:
        fail("--rate-hz is for the virtual leg: a real leg's rate is leg.toml's rate_hz")
    leg_cfg = None
    if config is not None:  # the leg.toml and its device files before the SDK is touched
        with user_errors():
            from kneetune.hardware.config import load_leg_config
            from kneetune.hardware.ports import check_ports

            leg_cfg = load_leg_config(config)
            check_ports(leg_cfg)
    _sdk()
    with user_errors():
        if leg_cfg is None:
            from kneetune.hardware.check import check_virtual

            readings = check_virtual(subject, samples, rate_hz)
        else:
            from kneetune.hardware.check import check_leg
            from kneetune.hardware.config import real_devices
            from kneetune.hardware.io import SdkLegIO
            from kneetune.hardware.ports import sdk_output_captured

            with sdk_output_captured(leg_cfg.actuator_port):
                act, enc, cell = real_devices(leg_cfg)
                io = SdkLegIO(act, enc, cell)
                for dev in (act, enc, cell):
                    dev.start()
            try:
                with sdk_output_captured(leg_cfg.actuator_port):
                    readings = check_leg(io, samples=samples, body_weight_n=9.80665 * leg_cfg.body_mass_kg)
            finally:
                with contextlib.suppress(Exception), sdk_output_captured(leg_cfg.actuator_port):
                    io.stop()
    ok = all(r.ok for r in readings)
    if json_out:
        print_json({"ok": ok, "virtual": virtual, "readings": [r.to_dict() for r in readings]})
    else:
        for r in readings:
            print(f"{'ok  ' if r.ok else 'FAIL'} {r.name:40s} {r.mean:10.4f} +- {r.spread:.4f} {r.unit:24s} {r.note}")
    if not ok:
        raise typer.Exit(1)


def bench_leg(
    out: Annotated[Path, typer.Option(help="benchmarks file to update")] = Path("BENCHMARKS.md"),
    subject: Annotated[AnySubjectName, typer.Option(help=ANY_SUBJECT_HELP + " Default: adult-compass, the walker "
                                                    "the benchmark's sections were measured on.")] = "adult-compass",
    seconds: Annotated[float, typer.Option(min=1.0, max=3600.0, help="seconds of paced loop per timing row")] = 60.0,
    trials: Annotated[int, typer.Option(min=0, max=MAX_TRIALS,
                                        help="FPI trials for the tuning comparison (0: skip)")] = 30,
    max_cycles: Annotated[int, typer.Option("--max-cycles", min=1, max=MAX_LEG_CYCLES,
                                            help="measured cycles per trial")] = 500,
    tuners: Annotated[str, typer.Option(help="comma-separated registered tuners for the tuning comparison "
                                             "(default: fpi, and newton where registered)", show_default=False)]
    = "",
    faults_only: Annotated[bool, typer.Option("--faults-only", help="only the fault reactions in control ticks "
                                                                    "(section 'leg-faults')")] = False,
    rate_hz: RateHz = None,
    watchdog_floor_ms: WatchdogFloorMs = None,
    json_out: Annotated[bool, typer.Option("--json", help="print one JSON object")] = False,
) -> None:
    """Loop rate and p99 with a tuner process, fault reactions, tuners on the virtual leg vs direct (BENCHMARKS.md
    'leg' and 'leg-faults')."""
    from kneetune.hardware.trial import leg_tuners

    names = tuple(t for t in tuners.split(",") if t) if tuners else tuple(t for t in ("fpi", "newton")
                                                                         if t in leg_tuners())
    bad = [t for t in names if t not in leg_tuners()] or ([] if names else [tuners])
    if bad:
        fail(f"--tuners {tuners!r}: {bad[0]!r} is not one of {', '.join(leg_tuners())}")
    output_file(out, "--out", readable=True)
    with user_errors():
        settings = _leg_settings(subject, None, None, rate_hz, watchdog_floor_ms=watchdog_floor_ms)
    rate_opt = (f" --rate-hz {rate_hz:g}" if rate_hz is not None else "") + (
        f" --watchdog-floor-ms {watchdog_floor_ms:g}" if watchdog_floor_ms is not None else "")
    _sdk()
    if faults_only:
        from kneetune.hardware.fault_bench import run_fault_benchmark

        with user_errors():
            faults = run_fault_benchmark(out, subject=subject, command=f"kneetune bench leg --faults-only --subject "
                                                                         f"{subject}{rate_opt}", settings=settings)
        if json_out:
            print_json(faults)
        else:
            print(f"wrote {out}")
        return
    from kneetune.hardware.bench import run_leg_benchmark

    command = (f"kneetune bench leg --subject {subject} --seconds {seconds:g} --trials {trials} "
               f"--max-cycles {max_cycles} --tuners {','.join(names)}{rate_opt}")
    with user_errors():
        res = run_leg_benchmark(out, subject=subject, seconds=seconds, trials=trials, max_cycles=max_cycles,
                                command=command, tuners=names, settings=settings)
    if json_out:
        print_json(res)
        return
    for r in res["timing"]:
        print(f"{'tuner running' if r['with_tuner'] else 'tuner idle':14s} {r['rate_hz_mean']:.2f} Hz, "
              f"p99 {r['period_p99_ms']:.2f} ms, max {r['period_max_ms']:.2f} ms, late ticks {r['late_ticks']}")
    print(f"wrote {out}")

