"""The one adapter between a serve session and the library: a trial's tuner, environment and run directory.

It builds what :func:`kneetune.experiment.tune.run_one` (the simulator) and
:func:`kneetune.hardware.trial.run_leg_trial` (the virtual leg) build, with the
session's target in place of the reachable one, and returns the pieces instead of
running the trial: the session (:mod:`kneetune.serve.session`) drives the loop itself,
cycle by cycle, so that it can pause, take a manual edit or go safe between two cycles.
The trial has the same seeds as trial 0 of ``kneetune tune`` with the same config.

Every call into the experiment and hardware layers is in this module.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from kneetune.impedance import Impedance
from kneetune.serve.requests import SessionRequest, TargetSpec
from kneetune.sim.simulator import Simulator
from kneetune.subjects.model import Subject
from kneetune.task.env import TuningEnv
from kneetune.task.problem import TuningProblem
from kneetune.task.protocol import TrialRecord
from kneetune.task.targets import Target, target_from_mapping
from kneetune.tuners import registry
from kneetune.tuners.base import Tuner

Array = NDArray[np.float64]
BACKEND = "mujoco"


class LegLink:
    """A running virtual leg: its control and watchdog processes (never this process' threads)."""

    def __init__(self, session: Any, walker: Any) -> None:
        self.session = session
        self.walker = walker
        self.ticks0 = int(session.source.status.a[0])
        self.wall0 = time.monotonic()
        self.closed = False

    def timing(self) -> dict[str, Any]:
        """Loop rate, p99 period, late ticks and trips so far, measured as ``bench leg`` measures."""
        from kneetune.hardware.session import timing, trips

        status = self.session.source.status
        ticks = int(status.a[0])
        tm = timing(self.session.path, self.session.rate_hz, ticks, time.monotonic() - self.wall0, self.ticks0)
        return {"rate_hz": tm["rate_hz_mean"], "rate_target_hz": self.session.rate_hz,
                "watchdog_deadline_ms": self.session.deadline_s * 1e3, "period_p99_ms": tm["period_p99_ms"],
                "period_max_ms": tm["period_max_ms"], "late_ticks": tm["late_ticks"],
                "watchdog_trips": trips(status), "ticks": ticks}

    def safe(self) -> None:
        """The control process commands the safe impedance and stops the actuator at its next tick."""
        self.session.source.request_stop()

    def close(self) -> dict[str, Any]:
        if self.closed:
            return {}
        out = self.timing()
        self.session.stop()
        self.session.close()
        self.closed = True
        return out


@dataclass
class Trial:
    """Everything a session drives: the environment, the tuner and the trial's seeds."""

    request: SessionRequest
    subject: Subject
    problem: TuningProblem
    env: TuningEnv
    tuner: Tuner
    initial: Impedance
    attempts: int
    seed: int
    rng: np.random.Generator
    noise_seed: np.random.SeedSequence
    backend: str
    limits_low: Array  #: (4, 3) the limiter's limits of a manual edit (the admissible range on the simulator)
    limits_high: Array
    leg: LegLink | None = None

    @property
    def recorder(self) -> Recorder:
        sim = self.env.sim
        assert isinstance(sim, Recorder)
        return sim

    def artefacts(self) -> dict[str, Any]:
        return registry.get(self.request.config.tuner).artefacts(self.tuner)

    def close(self) -> dict[str, Any]:
        return self.leg.close() if self.leg is not None else {}


def _subject(req: SessionRequest) -> Subject:
    from kneetune.experiment.tune import build_subject

    return build_subject(req.config)


def resolve_target(spec: TargetSpec, sim: Simulator, durations: str, nominal: Target) -> Target:
    """The session's target: nominal (reachable), normative at a speed, the intact knee, or custom."""
    from kneetune.task.normative import normative_target

    if spec.kind == "nominal":
        return nominal
    if spec.kind == "normative":
        return normative_target(spec.speed, nominal.cycle_duration_s())
    if spec.kind == "custom":
        return target_from_mapping(spec.phases, source="custom", where="target phases")
    from kneetune.sim.registry import make_simulator
    from kneetune.sim.results import EpisodeStart
    from kneetune.task.tracking import intact_target

    both = make_simulator(BACKEND, sim.subject, start=EpisodeStart.HEEL_STRIKE, measure_intact=True)
    res = both.walk(sim.subject.nominal_impedance, cycles=1)
    target = None if res.fell or not res.cycles else intact_target(res.cycles, durations, source="intact")
    if target is None:
        raise ValueError(f"the intact knee of {sim.subject.name!r} gives no gait cycle to target")
    return dataclasses.replace(target, profile_rad=tuple(float(v) for v in res.cycles[0].intact.profile_rad)
                               if res.cycles[0].intact is not None else None)


def check_start(problem: TuningProblem, features: Any) -> None:
    """ValueError (one line) if the initial impedance's cycle is outside the target's safety box: the
    protocol would reset those phases to the same impedance on every update."""
    from kneetune.phases import PHASE_NAMES

    x = problem.scale_state(*problem.errors_of(features))
    out = [f"{PHASE_NAMES[m]} (peak {x[m, 0]:+.2f}, duration {x[m, 1]:+.2f})" for m in range(4)
           if not np.all(np.abs(x[m]) <= 1.0)]
    if out:
        raise ValueError(f"target {problem.target.source!r} is outside the safety box of the initial impedance's "
                         f"cycle in {', '.join(out)} (scaled errors; the box is +-1): the protocol would reset "
                         "those phases on every update; choose a nearer target")


def _build(req: SessionRequest, walked: Simulator, problem: TuningProblem, initial: Impedance, tuner_seed: Any,
           reference: Simulator | None) -> tuple[Tuner, TuningEnv]:
    """The session's tuner and environment, built as every trial is (:func:`~kneetune.experiment.trial.build_trial`);
    ``reference``: what a reference tuner (the oracle) may measure (None on a leg)."""
    from kneetune.experiment.trial import TrialContext, build_trial

    cfg = req.config
    return build_trial(TrialContext(cfg, registry.get(cfg.tuner), walked, problem, initial, tuner_seed,
                                    reference=lambda: reference))


def simulator_trial(req: SessionRequest) -> Trial:
    """Trial 0 of the request's config on the episodic MuJoCo walker (as ``kneetune tune``)."""
    from kneetune.experiment.tune import build_problem, draw_initial_table, trial_streams
    from kneetune.sim.registry import make_simulator
    from kneetune.sim.results import EpisodeStart

    cfg = req.config
    subject = _subject(req)
    sim = make_simulator(BACKEND, subject, start=EpisodeStart(cfg.measurement.start), measure_intact=False)
    nominal = build_problem(cfg, sim)
    # the initial impedance is drawn as ``kneetune tune`` draws it (against the walker's own features: paired
    # with tune's trial 0); the session's target must then be within the safety box of what it walks
    seed, (_, s_tuner, s_act, s_noise) = trial_streams(cfg.seed, 0)
    draw = draw_initial_table(cfg, sim, nominal, [0])[0]
    target = resolve_target(req.target, sim, cfg.measurement.durations, nominal.target)
    problem = dataclasses.replace(nominal, target=target)
    check_start(problem, draw.features)
    tuner, env = _build(req, Recorder(sim), problem, draw.impedance, s_tuner, sim)
    rng = subject.impedance_range
    return Trial(req, subject, problem, env, tuner, draw.impedance, draw.attempts, seed, np.random.default_rng(s_act),
                 s_noise, sim.backend, rng.low(), rng.high())


def virtual_leg_trial(req: SessionRequest) -> Trial:
    """Trial 0 on the virtual leg at its control rate: the control and watchdog processes are started
    here (``kneetune leg run --virtual``'s); this process runs the tuner, as ``leg run`` does."""
    from kneetune.hardware.direct import LegSettings, subject_limits
    from kneetune.hardware.sdk import require_sdk
    from kneetune.hardware.session import start_virtual
    from kneetune.hardware.trial import prepare_trial
    from kneetune.hardware.walker import LegWalker

    require_sdk()
    cfg = req.config
    settings = LegSettings()
    setup = prepare_trial(cfg, 0, settings)
    problem = setup.problem
    if req.target.kind != "nominal":
        problem = dataclasses.replace(problem, target=resolve_target(req.target, _NoSim(setup.subject),
                                                                     cfg.measurement.durations, problem.target))
    s_tuner, s_act, s_noise = setup.streams
    session = start_virtual(cfg.subject, setup.initial, settings, paced=True, mass_kg=cfg.mass_kg,
                            height_m=cfg.height_m)
    walker = LegWalker(setup.subject, session.source, backend="osl-virtual")
    tuner, env = _build(req, Recorder(walker), problem, setup.initial, s_tuner, None)
    lim = subject_limits(setup.subject, settings)
    r = setup.subject.impedance_range
    low, high = r.low().copy(), r.high().copy()
    high[:, 0] = np.minimum(high[:, 0], lim.max_stiffness_nm_per_rad)
    high[:, 1] = np.minimum(high[:, 1], lim.max_damping_nms_per_rad)
    low[:, 2] = np.maximum(low[:, 2], lim.equilibrium_min_rad)
    high[:, 2] = np.minimum(high[:, 2], lim.equilibrium_max_rad)
    return Trial(req, setup.subject, problem, env, tuner, setup.initial, setup.initial_attempts, setup.seed,
                 np.random.default_rng(s_act), s_noise, "osl-virtual", low, high, leg=LegLink(session, walker))


@dataclass
class _NoSim:
    """A subject only, for the targets that need no walk (normative, custom)."""

    subject: Subject
    backend: str = "osl-virtual"

    def walk(self, *args: Any, **kwargs: Any) -> Any:
        raise ValueError("this target needs the simulator")


def check_leg(runs_dir: Path, name: str) -> Path:
    """A real leg ``runs_dir/legs/NAME``: its ``leg.toml`` and a passing ``kneetune leg check`` record
    (``check.json``, the ``--json`` output, newer than the config); ValueError with one line otherwise.
    Tuning on a real leg is then refused as ``kneetune leg run --config`` refuses it (not enabled in this
    version): the serving process never runs a leg's control loop."""
    from kneetune.hardware.config import load_leg_config

    leg_dir = runs_dir / "legs" / name
    config, record = leg_dir / "leg.toml", leg_dir / "check.json"
    if not config.is_file():
        raise ValueError(f"leg {name!r} has no leg.toml in the runs directory's legs/{name}/")
    load_leg_config(config)
    if not record.is_file():
        raise ValueError(f"leg {name!r} has no check record: run `kneetune leg check --config legs/{name}/leg.toml "
                         f"--json > legs/{name}/check.json` first")
    try:
        data = json.loads(record.read_text())
    except (OSError, ValueError):
        raise ValueError(f"leg {name!r}: check.json is not a `kneetune leg check --json` record") from None
    if not isinstance(data, dict) or data.get("ok") is not True or data.get("virtual") is not False:
        raise ValueError(f"leg {name!r}: the last `kneetune leg check` did not pass; fix the leg and check again")
    if record.stat().st_mtime < config.stat().st_mtime:
        raise ValueError(f"leg {name!r}: leg.toml changed after its check; run `kneetune leg check` again")
    raise ValueError("tuning on a real leg is not enabled in this version: run `kneetune leg check --config` and the "
                     "checklist in docs/hardware.md; the control path is exercised on the virtual leg")


def build_trial(req: SessionRequest, runs_dir: Path) -> Trial:
    if req.plant == "simulator":
        return simulator_trial(req)
    if req.plant == "virtual-leg":
        return virtual_leg_trial(req)
    assert req.leg is not None
    check_leg(runs_dir, req.leg)
    raise AssertionError("unreachable")


# -- the run directory (the format of ``kneetune tune``) ------------------------------------------
def start_run_dir(trial: Trial, out: Path) -> None:
    """``config.json`` and ``initial.json`` of trial 0."""
    from kneetune.experiment.tune import prepare_output, record_initial_table

    prepare_output(trial.request.config, out, trial.problem)
    record_initial_table(out, {0: _Draw(trial.initial, trial.attempts)})  # type: ignore[dict-item]


@dataclass
class _Draw:
    impedance: Impedance
    attempts: int

    def to_dict(self) -> dict[str, Any]:
        return {"attempts": self.attempts, "impedance": self.impedance.to_dict(),
                "vector": [float(v) for v in self.impedance.to_vector()]}


def finish_run_dir(trial: Trial, out: Path, rec: TrialRecord) -> dict[str, Any]:
    """The trial's Parquet record, artefacts and summary, and the run's ``summary.json``."""
    from kneetune.experiment.results import run_summary, trial_summary, write_summary, write_trial

    cfg = trial.request.config
    summary = trial_summary(0, trial.seed, rec, trial.attempts, cfg.protocol)
    write_trial(out, 0, trial.seed, rec, summary, trial.artefacts())
    run = run_summary(cfg.tuner, trial.subject.name, trial.backend, cfg.noise, [summary], cfg.protocol)
    run["label"] = cfg.label()
    run["walker"] = cfg.walker()
    write_summary(out, run)
    return summary


def convergence_png(out: Path, path: Path) -> Path:
    """The convergence figure of the run's trial 0 (``kneetune tune --plot``'s)."""
    from kneetune.experiment.trial_plot import plot_trial

    return plot_trial(out, 0, path)


def diagnostics(tuner: Tuner) -> dict[str, Any]:
    """The tuner's own diagnostics: its statistics, and a model's per-parameter uncertainty where it has one."""
    out: dict[str, Any] = {}
    try:
        out["stats"] = tuner.stats()
    except Exception:  # noqa: BLE001  (a tuner's statistics are informative, never fatal)
        out["stats"] = {}
    model = getattr(tuner, "model", None)
    factor = getattr(model, "uncertainty_factor", None)
    if callable(factor):
        try:
            u = np.asarray(factor(), dtype=float).reshape(-1)
            if u.size == 12 and np.all(np.isfinite(u)):
                out["uncertainty"] = [float(v) for v in u]
        except Exception:  # noqa: BLE001
            pass
    return out


def safety_and_tolerance(problem: TuningProblem) -> dict[str, Any]:
    """The target and its tolerance and safety bands in the page's units (deg, s)."""
    t = problem.target
    b = problem.bounds
    cycle = t.cycle_duration_s()
    div = problem.duration_divisor(t)
    return {
        "peak_deg": [math.degrees(v) for v in t.peaks_rad],
        "duration_s": list(t.durations_s),
        "cycle_s": cycle,
        "profile_deg": None if t.profile_rad is None else [math.degrees(v) for v in t.profile_rad],
        "tolerance_peak_deg": math.degrees(b.tolerance_peak_rad),
        "tolerance_duration_s": [float(b.tolerance_duration_frac * d) for d in np.broadcast_to(div, (4,))],
        "source": t.source,
    }


class Recorder:
    """The trial's simulator, keeping the last walk's result (each cycle's profile and duration for the live
    views and the real-time pace); everything else is the simulator's own."""

    def __init__(self, sim: Any, fallback_cycle_s: float = 1.0) -> None:
        self._sim = sim
        self.last: Any = None
        self.walked_s = 0.0  #: gait time walked since the last :meth:`take_walked`
        self.fallback_cycle_s = fallback_cycle_s  #: what a cycle that fell counts

    def walk(self, impedance: Impedance, **kwargs: Any) -> Any:
        self.last = res = self._sim.walk(impedance, **kwargs)
        n = int(kwargs.get("cycles", 1))
        got = [float(c.prosthetic.duration_s) for c in res.cycles]
        self.walked_s += sum(got) + self.fallback_cycle_s * max(0, n - len(got))
        return res

    def take_walked(self) -> float:
        out, self.walked_s = self.walked_s, 0.0
        return out

    def __getattr__(self, name: str) -> Any:
        return getattr(self._sim, name)

    def last_cycle(self) -> tuple[list[float] | None, float | None]:
        """(the last measured cycle's knee profile [deg], its duration [s]); Nones after a fall."""
        res = self.last
        if res is None or res.fell or not res.cycles:
            return None, None
        knee = res.cycles[-1].prosthetic
        return [math.degrees(v) for v in knee.profile_rad], float(knee.duration_s)


_PREVIEW: dict[tuple[str, str, str], dict[str, Any]] = {}


def preview_target(subject_name: str, kind: str, speed: str) -> dict[str, Any]:
    """The target a session of ``subject_name`` would have (for the form, before a session), cached."""
    from kneetune.serve.requests import TARGETS, parse_target
    from kneetune.sim.registry import make_simulator
    from kneetune.subjects import SUBJECT_NAMES, make_subject
    from kneetune.task.targets import reachable_target

    if subject_name not in SUBJECT_NAMES:
        raise ValueError(f"subject {subject_name!r} is not one of {', '.join(SUBJECT_NAMES)}")
    if kind not in TARGETS or kind == "custom":
        raise ValueError(f"target kind {kind!r} is not one of nominal, normative, intact")
    key = (subject_name, kind, speed)
    if key not in _PREVIEW:
        spec = parse_target({"kind": kind, "speed": speed})
        subject = make_subject(subject_name)
        sim = make_simulator(BACKEND, subject, measure_intact=False)
        nominal = reachable_target(sim)
        target = resolve_target(spec, sim, "transition", nominal)
        problem = TuningProblem(target=target, impedance_range=subject.impedance_range)
        _PREVIEW[key] = safety_and_tolerance(problem)
    return _PREVIEW[key]
