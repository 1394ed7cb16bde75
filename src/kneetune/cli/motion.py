"""``kneetune motion generate|track|sweep-theta`` and ``kneetune bench qp`` (knee-ankle prosthesis).

Parsing only; the work is in :mod:`kneetune.kneeankle`.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated, Any, Literal

import typer

from kneetune.cli.common import fail, output_file, print_json, user_errors
from kneetune.kneeankle.qp import Displacement
from kneetune.kneeankle.rlc_params import DEFAULT_THETAS, PAPER_PSI, PAPER_THETA, RLCParams
from kneetune.kneeankle.solvers import SolverName

motion_app = typer.Typer(
    help="Knee-ankle prosthesis: repetitive motion generation (QP/VPCDNN) and tracking (RLC).",
    no_args_is_help=True,
)

#: ``kneetune.kneeankle.rlc.ControllerName`` (a test checks they agree); that module imports
#: scipy.interpolate, too slow for ``kneetune --help``
ControllerName = Literal["rlc", "pd"]

SOURCE_HELP = "Desired foot speed: 'default' (built-in), 'walker', or a CSV file (time_s, speed_mps)."
SOLVER_HELP = (
    "QP solver: vpcdnn (compiled), vpcdnn-python (interpreted), quadprog or quadprog-direct (base install); "
    "daqp, clarabel, osqp or piqp "
    "(the 'qp' extra); cvxopt (pip install cvxopt)."
)
SPEED_SCALE_HELP = "Scale of the built-in profile, in (0, 2]."
Q0_HELP = "Start posture q(0) 'knee,ankle' in rad."


def _png(path: Path | None, option: str) -> Path | None:
    """Before any work: a --plot path must end in .png and be writable."""
    if path is not None and path.suffix.lower() != ".png":
        fail(f"{option} {str(path)!r} must end in .png")
    return output_file(path, option)


def _solver(name: str) -> None:
    from kneetune.kneeankle.solvers import require_solver

    with user_errors():
        require_solver(name)


def _flush_c_stdio() -> None:
    try:
        import ctypes

        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):  # pragma: no cover - non-POSIX libc
        pass


@contextmanager
def _quiet_stdout(active: bool) -> Iterator[None]:
    """Send file-descriptor 1 to stderr while active: some solver backends print
    from C (e.g. OSQP's polishing notice) and ``--json`` must print one object."""
    if not active:
        yield
        return
    sys.stdout.flush()
    saved = os.dup(1)
    os.dup2(2, 1)
    try:
        yield
    finally:
        sys.stdout.flush()
        _flush_c_stdio()
        os.dup2(saved, 1)
        os.close(saved)


@contextmanager
def _failures() -> Iterator[None]:
    """A solver that finds no solution or a diverging plant: one line, exit 2."""
    try:
        yield
    except typer.Exit:  # already handled (typer's Exit is a RuntimeError)
        raise
    except RuntimeError as exc:
        fail(str(exc))


def _q0(text: str) -> tuple[float, float]:
    try:
        parts = [float(p) for p in text.split(",")]
    except ValueError:
        fail(f"--q0 {text!r} must be two numbers 'knee,ankle' in rad")
    if len(parts) != 2:
        fail(f"--q0 {text!r} must be two numbers 'knee,ankle' in rad")
    return parts[0], parts[1]


def _profile(source: str, speed_scale: float) -> Any:
    from kneetune.kneeankle import speed

    if source != "default" and speed_scale != speed.DEFAULT_SPEED_SCALE:
        raise ValueError("--speed-scale applies to --source default only")
    if source == "default":
        return speed.default_profile(speed_scale=speed_scale)
    if source == "walker":
        return speed.walker_foot_speed()
    return speed.from_csv(Path(source))


@motion_app.command("generate")
def generate(
    source: Annotated[str, typer.Option("--source", help=SOURCE_HELP)] = "default",
    solver: Annotated[SolverName, typer.Option("--solver", metavar="<solver>", help=SOLVER_HELP)] = "vpcdnn",
    q0: Annotated[str, typer.Option("--q0", help=Q0_HELP)] = "0.3,0",
    speed_scale: Annotated[float, typer.Option("--speed-scale", help=SPEED_SCALE_HELP)] = 0.6,
    displacement: Annotated[
        Displacement, typer.Option("--displacement", help="step: W = M + delta dt I; paper: W = M.")
    ] = "step",
    position_gain: Annotated[
        float, typer.Option("--position-gain", min=0.0, help="Foot-position feedback in 1/s (0: open loop).")
    ] = 20.0,
    plot: Annotated[
        Path | None, typer.Option("--plot", help="Write the trajectories (Fig. 5) to this PNG.", show_default=False)
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
) -> None:
    """Generate one cycle of joint motion that reproduces the desired foot speed."""
    _solver(solver)
    _png(plot, "--plot")
    with user_errors(), _failures(), _quiet_stdout(as_json):
        from kneetune.kneeankle.generate import generate_motion, zero_displacement
        from kneetune.kneeankle.qp import QPParams

        profile = _profile(source, speed_scale)
        params = QPParams(displacement=displacement, position_gain_per_s=position_gain)
        start = _q0(q0)
        motion = generate_motion(profile, solver, params=params, q0_rad=start)  # type: ignore[arg-type]
        baseline_z0 = generate_motion(profile, "quadprog-direct", params=zero_displacement(params), q0_rad=start)  # type: ignore[arg-type]
        baseline_pinv = generate_motion(profile, "quadprog-direct", q0_rad=start, method="pinv")  # type: ignore[arg-type]
        out = motion.summary()
        out["source"] = profile.source
        out["baseline_drift_rad"] = {
            "qp_delta0": [float(v) for v in baseline_z0.drift_rad],
            "pseudo_inverse": [float(v) for v in baseline_pinv.drift_rad],
        }
        if plot is not None:
            from kneetune.kneeankle.figures import plot_generated

            plot_generated(
                {
                    f"QP, {motion.solver}": motion,
                    "QP, delta = 0 (z = 0)": baseline_z0,
                    "pseudo-inverse, eq. (5)": baseline_pinv,
                },
                plot,
            )
            out["plot"] = str(plot)
    if as_json:
        print_json(out)
        return
    drift = motion.drift_rad
    st = motion.solve_time_us
    p99 = out["solve_time_us"]["p99"]  # type: ignore[index]
    print(
        f"{motion.solver}: {motion.steps} QPs, drift knee {drift[0]:+.2e} rad, ankle "
        f"{drift[1]:+.2e} rad; max equality residual {out['max_equality_residual']:.1e} m/s"
    )
    print(
        f"solve time mean {st.mean():.1f} us, p99 {p99:.1f} us, "
        f"max {st.max():.1f} us; speed-limited steps {motion.speed_limited_steps}"
    )
    print(f"baseline drift (knee, ankle) rad: {out['baseline_drift_rad']}")


@motion_app.command("track")
def track_cmd(
    controller: Annotated[ControllerName, typer.Option("--controller", help="Tracking controller.")] = "rlc",
    cycles: Annotated[int, typer.Option("--cycles", min=1, max=100, help="Consecutive gait cycles.")] = 10,
    source: Annotated[str, typer.Option("--source", help=SOURCE_HELP)] = "default",
    solver: Annotated[
        SolverName, typer.Option("--solver", metavar="<solver>", help="Trajectory generation's " + SOLVER_HELP)
    ] = "vpcdnn",
    speed_scale: Annotated[float, typer.Option("--speed-scale", help=SPEED_SCALE_HELP)] = 0.6,
    q0: Annotated[str, typer.Option("--q0", help=Q0_HELP)] = "0.3,0",
    theta: Annotated[
        float,
        typer.Option("--theta", min=0.0, help=f"RLC learning rate Theta of eq. (48), N m/rad (paper {PAPER_THETA:g})."),
    ] = RLCParams().theta,
    psi: Annotated[
        float,
        typer.Option("--psi", min=0.0, help=f"RLC rate Psi of eq. (47); 0: no L term (paper {PAPER_PSI:g})."),
    ] = RLCParams().psi,
    plot: Annotated[
        Path | None,
        typer.Option("--plot", help="Write the tracking errors (Fig. 7) to this PNG.", show_default=False),
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
) -> None:
    """Track the generated trajectory for N cycles with the RLC or the PD baseline."""
    _solver(solver)
    _png(plot, "--plot")
    with user_errors(), _failures(), _quiet_stdout(as_json):
        from kneetune.kneeankle.generate import generate_motion
        from kneetune.kneeankle.rlc import DesiredTrajectory, track_controllers

        params = RLCParams(theta=theta, psi=psi)
        profile = _profile(source, speed_scale)
        motion = generate_motion(profile, solver, q0_rad=_q0(q0))  # type: ignore[arg-type]
        traj = DesiredTrajectory.from_motion(motion, profile)
        # with --plot the other controller runs too, for the comparison of Fig. 7
        other: ControllerName = "pd" if controller == "rlc" else "rlc"
        names = (controller,) if plot is None else (controller, other)
        results = track_controllers(traj, names, cycles=cycles, params=params)
        result = results[controller]
        out = result.summary()
        if plot is not None:
            from kneetune.kneeankle.figures import plot_tracking

            plot_tracking(list(results.values()), plot)
            out["plot"] = str(plot)
    if as_json:
        print_json(out)
        return
    gains = f" (Theta {theta:g}, Psi {psi:g})" if controller == "rlc" else ""
    print(f"{controller}{gains}: {cycles} cycles")
    for i, c in enumerate(result.cycles, 1):
        e, m = c.rms_error_rad, c.max_error_rad
        print(
            f"  cycle {i:2d}: RMS knee {e[0]:.4f} ankle {e[1]:.4f} rad; max knee {m[0]:.4f} "
            f"ankle {m[1]:.4f} rad; foot speed RMS {c.rms_foot_speed_error_mps:.4f} m/s"
        )
    ratio = result.error_ratio
    print(f"  RMS error cycle {cycles} / cycle 1: knee {ratio[0]:.3f}, ankle {ratio[1]:.3f}")


def _thetas(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        fail(f"--thetas {text!r} must be comma-separated numbers")
    if not values or any(not (v > 0 and v < float("inf")) for v in values):
        fail(f"--thetas {text!r}: every Theta must be finite and > 0")
    return values


@motion_app.command("sweep-theta")
def sweep_theta(
    out: Annotated[Path, typer.Option("--out", help="Figure to write (PNG).")] = Path(
        "docs/figures/rlc_theta_sweep.png"
    ),
    cycles: Annotated[int, typer.Option("--cycles", min=2, max=100, help="Consecutive gait cycles per run.")] = 10,
    thetas: Annotated[str, typer.Option("--thetas", help="Comma-separated Theta values, N m/rad.")] = ",".join(
        f"{t:g}" for t in DEFAULT_THETAS
    ),
    psi: Annotated[
        float,
        typer.Option("--psi", min=0.0, help=f"RLC rate Psi of eq. (47); 0: no L term (paper {PAPER_PSI:g})."),
    ] = RLCParams().psi,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
) -> None:
    """RLC error ratio (last / first cycle) against Theta, knee and ankle; writes the figure."""
    _png(out, "--out")
    values = _thetas(thetas)
    with user_errors(), _failures(), _quiet_stdout(as_json):
        from kneetune.kneeankle.figures import plot_theta_sweep
        from kneetune.kneeankle.generate import generate_motion
        from kneetune.kneeankle.model import KneeAnkleModel
        from kneetune.kneeankle.rlc import DesiredTrajectory
        from kneetune.kneeankle.speed import default_profile
        from kneetune.kneeankle.theta_sweep import theta_sweep

        profile = default_profile()
        traj = DesiredTrajectory.from_motion(generate_motion(profile, "vpcdnn"), profile)
        sweep = theta_sweep(traj, values, cycles=cycles, params=RLCParams(psi=psi))
        plot_theta_sweep(sweep, out, torque_limit_nm=KneeAnkleModel().params.torque_limit_nm)
        result = sweep.as_dict()
        result["plot"] = str(out)
    if as_json:
        print_json(result)
        return
    pd = sweep.pd_error_ratio
    print(f"RMS error cycle {cycles} / cycle 1 (PD: knee {pd[0]:.3f}, ankle {pd[1]:.3f})")
    for r in sweep.rows:
        print(
            f"  Theta {r.theta:8g}: knee {r.error_ratio[0]:.3f} ankle {r.error_ratio[1]:.3f}  "
            f"(analysis >= {r.predicted_ratio[0]:.3f}, {r.predicted_ratio[1]:.3f}); "
            f"peak torque {r.last_max_abs_torque_nm[0]:.1f}, {r.last_max_abs_torque_nm[1]:.1f} N m"
        )
    print(f"wrote {out}")


def bench_qp(
    out: Annotated[
        Path, typer.Option("--out", help="Benchmarks file to update (its other sections are kept).")
    ] = Path("BENCHMARKS.md"),
    repeats: Annotated[
        int, typer.Option("--repeats", min=1, max=1000, help="Passes over the gait's QPs per solver.")
    ] = 5,
    plot: Annotated[
        Path | None, typer.Option("--plot", help="Write the solve times (Fig. 6) to this PNG.", show_default=False)
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
) -> None:
    """Time every QP solver on the same gait's QPs; update BENCHMARKS.md (section qp)."""
    output_file(out, "--out", readable=True)
    _png(plot, "--plot")
    with user_errors(), _failures(), _quiet_stdout(as_json):
        from kneetune.kneeankle.bench import run_qp_benchmark

        result = run_qp_benchmark(out, repeats=repeats, plot=plot)
        summary = {
            "qps": result["qps"],
            "vpcdnn_backend": result["vpcdnn_backend"],
            "solvers": {
                k: {kk: v[kk] for kk in ("mean_us", "p99_us", "max_us", "agrees")} for k, v in result["solvers"].items()
            },
            "verdict": result["verdict"],
        }
    if as_json:
        print_json(summary)
        return
    for k, v in result["solvers"].items():
        print(
            f"{k:16s} mean {v['mean_us']:9.1f} us  p99 {v['p99_us']:9.1f} us  "
            f"max {v['max_us']:9.1f} us  agrees {v['agrees']}"
        )
    print(f"vpcdnn: {result['vpcdnn_backend']}")
    print(result["verdict"])
    print(f"wrote {out}")


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    """Add ``motion`` to ``app`` and ``qp`` to ``bench_app``."""
    app.add_typer(motion_app, name="motion")
    bench_app.command("qp")(bench_qp)
