"""An experiment: N seeded tuning trials, in parallel on processes or Ray, resumable.

* Trial ``i`` of a run with seed ``s`` draws everything from
  ``SeedSequence(s, spawn_key=(i,))``; its integer ``seed`` (recorded)
  re-creates the same streams on its own.  Four independent streams per
  trial: initial impedance, tuner initialisation, tuner exploration, noise.
  The initial impedance of trial ``i`` therefore depends only on the run seed
  and ``i`` (and the subject, backend, measurement and initial rule), so
  different tuners and noise conditions start from the same settings trial
  by trial (paired comparisons).  The table of initial impedances is drawn
  once, in the driver, and written to ``initial.json``.
* Trials run serially, in ``workers`` processes (``executor = "process"``)
  or as Ray tasks (``executor = "ray"``, on a local Ray or the cluster at
  ``address``); each worker builds its own simulator, returns the trial's
  record and the driver writes it.  Results do not depend on the executor or
  the number of workers (tested).
* The output directory holds ``config.json`` (resolved config and protocol,
  git commit); finished trials (their JSON summary exists) are not run again,
  and a directory written with a different config is refused.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

import kneetune
from kneetune.fileio import read_json
from kneetune.impedance import Impedance
from kneetune.interfaces import Simulator
from kneetune.report.atomic import write_text_atomic
from kneetune.report.benchmarks_md import git_commit
from kneetune.subjects import Subject, make_subject
from kneetune.tuners import registry
from kneetune.tuners.registry import BuildContext
from kneetune.tuning.config import ExperimentConfig, to_dict
from kneetune.tuning.cost import StageCost
from kneetune.tuning.env import TuningEnv
from kneetune.tuning.initial import InitialDraw, initial_table
from kneetune.tuning.noise import noise_preset
from kneetune.tuning.problem import TuningProblem
from kneetune.tuning.protocol import ProgressCallback, TrialRecord, run_trial
from kneetune.tuning.results import read_trial_summary, run_summary, trial_summary, write_summary, write_trial
from kneetune.tuning.targets import Target, load_target_toml, reachable_target

SimulatorFactory = Callable[..., Simulator]
"""``factory(subject, start=...) -> Simulator`` (a picklable callable)."""


def build_subject(cfg: ExperimentConfig) -> Subject:
    return make_subject(cfg.subject, mass_kg=cfg.mass_kg, height_m=cfg.height_m)


def build_simulator(cfg: ExperimentConfig, factory: SimulatorFactory) -> Simulator:
    """The simulator of ``cfg``'s subject, measuring as ``cfg.measurement`` says."""
    return factory(build_subject(cfg), start=cfg.measurement.start)


def build_problem(cfg: ExperimentConfig, sim: Simulator) -> TuningProblem:
    """Target (reachable or from a file), admissible range, bounds, step and stage cost."""
    durations = cfg.measurement.durations
    if cfg.target_file:
        target: Target = load_target_toml(cfg.target_file)
        reference = None
    else:
        target = reachable_target(sim, durations=durations)
        reference = sim.subject.nominal_impedance
    r_x, r_u = cfg.stage_cost_weights()
    return TuningProblem(
        target=target,
        impedance_range=sim.subject.impedance_range,
        bounds=cfg.bounds,
        step=cfg.step.resolve(sim.subject.impedance_range, reference),
        stage_cost=StageCost(r_x, r_u),
        durations=durations,
    )


def trial_seed(run_seed: int, index: int) -> int:
    """Integer seed of trial ``index`` (child ``index`` of SeedSequence(run_seed))."""
    child = np.random.SeedSequence(run_seed, spawn_key=(index,))
    return int(child.generate_state(1, dtype=np.uint32)[0])


def trial_streams(run_seed: int, index: int) -> tuple[int, list[np.random.SeedSequence]]:
    """(integer seed, [initial, tuner, exploration, noise] streams) of a trial."""
    seed = trial_seed(run_seed, index)
    return seed, list(np.random.SeedSequence(seed).spawn(4))


def draw_initial_table(cfg: ExperimentConfig, sim: Simulator, problem: TuningProblem,
                       indices: list[int]) -> dict[int, InitialDraw]:
    """The initial impedance of each trial in ``indices`` (from its own stream)."""
    streams = [trial_streams(cfg.seed, i)[1][0] for i in indices]
    return dict(zip(indices, initial_table(sim, problem, cfg.initial, streams), strict=True))


@dataclass
class TrialOutcome:
    summary: dict[str, Any]
    record: TrialRecord
    artefacts: dict[str, Any]
    seed: int
    attempts: int


def run_one(
    cfg: ExperimentConfig,
    index: int,
    sim: Simulator,
    problem: TuningProblem,
    initial: InitialDraw,
    *,
    cache: dict[str, Any] | None = None,
    progress: ProgressCallback | None = None,
) -> TrialOutcome:
    """Run trial ``index`` of ``cfg`` from ``initial`` (nothing is written)."""
    seed, (_, s_tuner, s_act, s_noise) = trial_streams(cfg.seed, index)
    spec = registry.get(cfg.tuner)
    ctx = BuildContext(problem=problem, rng=np.random.default_rng(s_tuner), simulator=sim,
                       cache={} if cache is None else cache, initial=initial.impedance)
    tuner = spec.build(cfg.settings(), ctx)
    env = TuningEnv(sim, problem, cfg.protocol, noise_preset(cfg.noise, cfg.human))
    rec = run_trial(env, tuner, initial.impedance, np.random.default_rng(s_act), noise_seed=s_noise, progress=progress)
    summary = trial_summary(index, seed, rec, initial.attempts, cfg.protocol)
    return TrialOutcome(summary, rec, spec.artefacts(tuner), seed, initial.attempts)


def prepare_output(cfg: ExperimentConfig, out_dir: str | Path, problem: TuningProblem) -> None:
    """Write ``config.json`` or check that the directory was written with the same config."""
    out = Path(out_dir)
    path = out / "config.json"
    ident = cfg.identity()
    if path.exists():
        data = read_json(path, "experiment config")
        old = _flatten(data.get("config", {}) if isinstance(data, dict) else {})
        new = _flatten(json.loads(json.dumps(ident)))
        diff = sorted(k for k in set(new) | set(old) if old.get(k) != new.get(k))
        if diff:
            raise ValueError(
                f"output directory {str(out)!r} holds results of a different config "
                f"(differs in {', '.join(diff[:6])}{', ...' if len(diff) > 6 else ''}); choose another --out"
            )
        return
    doc = {
        "config": ident,
        "resolved": to_dict(cfg),
        "protocol": protocol_dict(cfg),
        "target": problem.target.to_dict(),
        "step": {"K_B_theta_e_per_phase": problem.max_step().tolist()},
        "git_commit": git_commit(),
        "kneetune_version": kneetune.__version__,
    }
    write_text_atomic(path, json.dumps(doc, indent=1))


def protocol_dict(cfg: ExperimentConfig) -> dict[str, Any]:
    """The resolved protocol: measurement, bounds, step rule, initial rule, trial protocol."""
    return {
        "measurement": to_dict(cfg.measurement),
        "bounds": to_dict(cfg.bounds),
        "step": to_dict(cfg.step),
        "initial": to_dict(cfg.initial),
        **to_dict(cfg.protocol),
    }


def _flatten(d: Any, prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    if isinstance(d, dict):
        for k, v in d.items():
            out.update(_flatten(v, f"{prefix}{k}."))
        return out
    out[prefix.rstrip(".")] = d
    return out


# -- executors ---------------------------------------------------------------
_WORKER: dict[str, Any] = {}


def _worker_init(cfg: ExperimentConfig, factory: SimulatorFactory) -> None:
    sim = build_simulator(cfg, factory)
    _WORKER.update(cfg=cfg, sim=sim, problem=build_problem(cfg, sim), cache={})


def _worker_run(index: int, initial: InitialDraw) -> TrialOutcome:
    return run_one(_WORKER["cfg"], index, _WORKER["sim"], _WORKER["problem"], initial, cache=_WORKER["cache"])


def _ray_trial(cfg: ExperimentConfig, factory: SimulatorFactory, index: int, initial: InitialDraw) -> TrialOutcome:
    """One trial as a self-contained Ray task (builds its own simulator)."""
    sim = build_simulator(cfg, factory)
    return run_one(cfg, index, sim, build_problem(cfg, sim), initial)


def _run_serial(cfg: ExperimentConfig, sim: Simulator, problem: TuningProblem,
                todo: dict[int, InitialDraw]) -> Iterator[tuple[int, TrialOutcome]]:
    cache: dict[str, Any] = {}
    for i, draw in todo.items():
        yield i, run_one(cfg, i, sim, problem, draw, cache=cache)


def _run_processes(cfg: ExperimentConfig, factory: SimulatorFactory, workers: int,
                   todo: dict[int, InitialDraw]) -> Iterator[tuple[int, TrialOutcome]]:
    with ProcessPoolExecutor(max_workers=workers, initializer=_worker_init, initargs=(cfg, factory)) as pool:
        futures = {pool.submit(_worker_run, i, draw): i for i, draw in todo.items()}
        for fut in as_completed(futures):
            yield futures[fut], fut.result()


def _run_ray(cfg: ExperimentConfig, factory: SimulatorFactory, workers: int,
             todo: dict[int, InitialDraw]) -> Iterator[tuple[int, TrialOutcome]]:
    try:
        import ray
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ValueError(f"--executor ray needs Ray: pip install kneetune[ray] ({exc})") from None
    started = False
    if not ray.is_initialized():
        os.environ.setdefault("RAY_AUTH_MODE", "disabled")
        if cfg.address:
            ray.init(address=cfg.address, log_to_driver=False)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
        started = True
    try:
        task = ray.remote(num_cpus=1)(_ray_trial)
        refs = {task.remote(cfg, factory, i, draw): i for i, draw in todo.items()}
        pending = list(refs)
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            for ref in ready:
                yield refs[ref], ray.get(ref)
    finally:
        if started:
            ray.shutdown()


def run_experiment(
    cfg: ExperimentConfig,
    out_dir: str | Path,
    factory: SimulatorFactory,
    *,
    on_trial: Callable[[dict[str, Any]], None] | None = None,
) -> dict[str, Any]:
    """Run the trials of ``cfg`` not yet finished in ``out_dir``; return the run summary."""
    sim = build_simulator(cfg, factory)
    problem = build_problem(cfg, sim)
    registry.get(cfg.tuner).build(cfg.settings(), BuildContext(problem, np.random.default_rng(0), sim))  # validates
    prepare_output(cfg, out_dir, problem)
    done: dict[int, dict[str, Any]] = {}
    for i in range(cfg.trials):
        s = read_trial_summary(out_dir, i)
        if s is not None:
            done[i] = s
    todo_idx = [i for i in range(cfg.trials) if i not in done]
    todo = draw_initial_table(cfg, sim, problem, todo_idx) if todo_idx else {}
    if todo:
        _record_initial_table(out_dir, todo)
    workers = min(cfg.workers, len(todo)) if todo else 1
    if cfg.executor == "ray":
        results = _run_ray(cfg, factory, workers, todo)
    elif workers <= 1:
        results = _run_serial(cfg, sim, problem, todo)
    else:
        results = _run_processes(cfg, factory, min(workers, os.cpu_count() or 1), todo)
    for i, out in results:
        write_trial(out_dir, i, out.seed, out.record, out.summary, out.artefacts)
        done[i] = out.summary
        if on_trial:
            on_trial(out.summary)
    trials = [done[i] for i in range(cfg.trials)]
    summary = run_summary(cfg.tuner, sim.subject.name, sim.backend, cfg.noise, trials, cfg.protocol)
    summary["label"] = cfg.label()
    summary["protocol"] = protocol_dict(cfg)
    write_summary(out_dir, summary)
    return summary


def _record_initial_table(out_dir: str | Path, draws: dict[int, InitialDraw]) -> None:
    path = Path(out_dir) / "initial.json"
    table: dict[str, Any] = {}
    if path.exists():
        old = read_json(path, "initial impedance table")
        if isinstance(old, dict):
            table.update(old)
    table.update({str(i): d.to_dict() for i, d in draws.items()})
    write_text_atomic(path, json.dumps(dict(sorted(table.items(), key=lambda kv: int(kv[0]))), indent=1))


def initial_impedance(out_dir: str | Path, index: int) -> Impedance | None:
    """Trial ``index``'s initial impedance from a run directory's ``initial.json``."""
    path = Path(out_dir) / "initial.json"
    if not path.exists():
        return None
    row = read_json(path, "initial impedance table").get(str(index))
    return None if row is None else Impedance.from_vector(row["vector"])
