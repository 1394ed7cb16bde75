"""``kneetune subject``: inspect presets, search a nominal impedance, scan clean ranges."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

import typer

from kneetune.cli.common import SUBJECT_HELP, AnySubjectName, HeightM, MassKg, print_json, user_errors
from kneetune.sim.registry import BackendName

ANY_SUBJECT_HELP = (SUBJECT_HELP[:-1] + ", or the footed adult-foot-symmetric (both legs intact; mujoco, "
                    "opensim; search --cost continuous: mujoco).")

BACKEND_HELP = "Physics engine the cycles are simulated on."

subject_app = typer.Typer(help="Subject presets: describe, search the nominal impedance, scan ranges.",
                          no_args_is_help=True)


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    del bench_app
    app.add_typer(subject_app, name="subject")


@subject_app.command("show")
def show(
    subject: Annotated[AnySubjectName, typer.Option(help=ANY_SUBJECT_HELP)] = "tutorial",
    mass_kg: MassKg = None,
    height_m: HeightM = None,
) -> None:
    """Print the nominal impedance (TOML) and the admissible range."""
    import math

    from kneetune.phases import PHASES
    from kneetune.subjects import make_subject

    with user_errors():
        s = make_subject(subject, mass_kg=mass_kg, height_m=height_m)
    print(f"# {s.description}; body mass {s.body_mass_kg:.2f} kg, hip period {s.hip.period_s:.4f} s")
    print(s.nominal_impedance.to_toml())
    lo, hi = s.impedance_range.low(), s.impedance_range.high()
    for i, ph in enumerate(PHASES):
        print(f"# admissible {ph.name}: K [{lo[i, 0]:.4g}, {hi[i, 0]:.4g}] N m/rad, "
              f"B [{lo[i, 1]:.4g}, {hi[i, 1]:.4g}] N m s/rad, "
              f"theta_e [{math.degrees(lo[i, 2]):.2f}, {math.degrees(hi[i, 2]):.2f}] deg")


@subject_app.command("search")
def search(
    subject: Annotated[AnySubjectName, typer.Option(help=ANY_SUBJECT_HELP)] = "tutorial",
    backend: Annotated[BackendName, typer.Option(help=BACKEND_HELP)] = "mujoco",
    seed: Annotated[int, typer.Option(min=0, help="Seed of the evolution strategy's random draws.")] = 0,
    generations: Annotated[
        int, typer.Option(min=1, max=1000, help="Generations of the evolution strategy.")
    ] = 30,
    json_out: Annotated[
        bool, typer.Option("--json", help="Print one JSON object (cost, evaluations, impedance, history).")
    ] = False,
    sigma_log: Annotated[float, typer.Option(min=0.01, max=1.0, help="Initial step of log K and log B.")] = 0.3,
    sigma_rad: Annotated[float, typer.Option(min=0.001, max=0.5, help="Initial step of theta_e, in rad.")] = 0.08,
    cost: Annotated[
        Literal["episodic", "continuous", "continuous-paces"],
        typer.Option(help="episodic (a clean, robust cycle from the heel strike), continuous (a long walk "
                          "from the hand-set state: human-like, no limp, regular, one gait; mujoco) or "
                          "continuous-paces (continuous, and regular at other sizes and paces; footed subjects)")
    ] = "episodic",
    max_knee_torque: Annotated[
        float | None,
        typer.Option("--max-knee-torque", min=0.0,
                     help="Bound on the commanded knee torque, N m per kg of body mass, at every tick of "
                          "every walk of a continuous cost (both knees, spring and damping); 0: no bound. "
                          "Default 1.4 (the leg path caps the torque at 2 N m/kg). Continuous costs only.")
    ] = None,
    heel_step_scale: Annotated[
        float | None,
        typer.Option("--heel-step-scale", min=0.001,
                     help="Add ((heel-strike knee-torque step, N m/kg) / this)^2 per walk to a continuous "
                          "cost (default: off).")
    ] = None,
    start: Annotated[
        Path | None,
        typer.Option(help="Start from this impedance (TOML, as `kneetune subject show` prints) instead of the "
                          "preset's nominal.")
    ] = None,
) -> None:
    """Evolution-strategy search of a clean, robust nominal impedance (starts at the preset's)."""
    import functools

    from kneetune.bench.walker import pace_regularity_cost
    from kneetune.impedance import load_impedance_toml
    from kneetune.sim.continuous_gait import MAX_KNEE_TORQUE_NM_PER_KG, continuous_cost
    from kneetune.sim.operating_point import describe, search_operating_point
    from kneetune.sim.registry import make_simulator, require_backend
    from kneetune.subjects import make_subject

    with user_errors():
        require_backend(backend)
        s = make_subject(subject)
        if cost != "episodic" and backend != "mujoco":
            raise ValueError(f"--cost {cost} runs on --backend mujoco")
        if cost == "continuous-paces" and s.foot is None:
            raise ValueError(f"--cost continuous-paces needs a footed subject (adult, adult-foot-symmetric), "
                             f"not {subject!r}")
        if cost == "episodic" and (max_knee_torque is not None or heel_step_scale is not None):
            raise ValueError("--max-knee-torque and --heel-step-scale take a continuous --cost "
                             "(continuous, continuous-paces), not episodic")
        first = s.nominal_impedance if start is None else load_impedance_toml(start)
    bound = MAX_KNEE_TORQUE_NM_PER_KG if max_knee_torque is None else (max_knee_torque or None)
    cost_fn = None if cost == "episodic" else functools.partial(
        {"continuous": continuous_cost, "continuous-paces": pace_regularity_cost}[cost],
        max_torque_nm_per_kg=bound, heel_step_scale_nm_per_kg=heel_step_scale)
    res = search_operating_point(lambda sub: make_simulator(backend, sub), s, start=first,
                                 seed=seed, generations=generations, sigma_log=sigma_log, sigma_rad=sigma_rad,
                                 cost=cost_fn)
    if json_out:
        print_json({"cost": res.cost, "evaluations": res.evaluations, "impedance": res.impedance.to_dict(),
                    "history": list(res.history)})
    else:
        print(f"best cost {res.cost:.4g} after {res.evaluations} evaluations")
        print(describe(res.impedance))


@subject_app.command("ranges")
def ranges(
    subject: Annotated[AnySubjectName, typer.Option(help=ANY_SUBJECT_HELP)] = "tutorial",
    backend: Annotated[BackendName, typer.Option(help=BACKEND_HELP)] = "mujoco",
    continuous: Annotated[bool, typer.Option(
        "--continuous", help="Footed walkers (MuJoCo): judge each change by a continuous walk of the "
        "prosthetic knee (no fall, no phase ringing, no foot scuff, no buckle, no slip over 5 mm, knee "
        "torque under the leg's cap), not by the episodic cycle's clean window; prints every walk.")] = False,
    phase: Annotated[Literal["all", "STF", "STE", "SWF", "SWE"], typer.Option(
        help="With --continuous: scan only this phase's three parameters.")] = "all",
) -> None:
    """One-parameter-at-a-time scan of where the nominal cycle stays clean (Markdown table)."""
    from kneetune.sim.feasibility import format_scans, scan_ranges
    from kneetune.sim.registry import make_simulator, require_backend
    from kneetune.subjects import make_subject

    with user_errors():
        require_backend(backend)
        s = make_subject(subject)
        if continuous:
            from kneetune.hardware.direct import LEG_TORQUE_CAP_NM_PER_KG
            from kneetune.phases import PHASES
            from kneetune.sim.foot_ranges import format_footed_scans, scan_footed_ranges

            chosen = tuple(p.name for p in PHASES) if phase == "all" else (phase,)
            if s.foot is None:
                raise ValueError(f"--continuous scans a footed walker (adult, adult-foot-symmetric), not {subject!r}")
            if backend != "mujoco":
                raise ValueError(f"--continuous runs on mujoco, not {backend}")
            footed = scan_footed_ranges(s, phases=chosen, max_torque_nm_per_kg=LEG_TORQUE_CAP_NM_PER_KG)
            print(format_footed_scans(footed, s.nominal_impedance))
            return
    scans = scan_ranges(lambda sub: make_simulator(backend, sub), s)
    print(format_scans(scans, s.nominal_impedance))
