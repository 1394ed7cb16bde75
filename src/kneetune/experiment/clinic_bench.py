"""The clinic benchmark: every tuner, one session per person of a population, resumable.

``kneetune bench clinic`` runs :func:`run_clinic_bench`.  For each row (a registered
tuner, ``newton+prior``: Newton with a population prior learnt on the training
split only) and each person of the split, one clinic session
(:mod:`kneetune.experiment.clinic_session`) from the named start towards the named
target.  The people, starts and targets are the clinic cases
(:func:`kneetune.experiment.clinic_cases.clinic_cases`).

The output directory holds ``config.json`` (the benchmark's identity and
provenance), ``cases.json`` (who the people are, their starts and scored
targets), ``prior/newton-prior.json`` (with ``newton+prior``),
``sessions/<row>/<person>.json`` (one per finished session, written atomically:
a rerun skips them) and the results ``clinic.json``, ``clinic.md``,
``clinic-cdf.png`` and ``clinic-population.png``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from kneetune.experiment.clinic_cases import clinic_cases
from kneetune.experiment.clinic_population import clinic_population
from kneetune.experiment.clinic_report import write_results
from kneetune.experiment.clinic_session import (
    SessionCase,
    WalkerFactory,
    WalkingConditions,
    run_session,
)
from kneetune.experiment.config import ExperimentConfig
from kneetune.experiment.pool import run_in_processes
from kneetune.experiment.prior import fit_subject, level_samples, population_prior
from kneetune.experiment.tune import RunInterrupted
from kneetune.extras import import_optional, require
from kneetune.fileio import json_safe, read_json
from kneetune.report.atomic import check_output_dir, write_text_atomic
from kneetune.report.provenance import provenance_record
from kneetune.runguard import hold, refuse_if_held
from kneetune.subjects.population import BASE_PRESETS, CLINIC_BASE, DEFAULT_SEEDS
from kneetune.tuners import registry
from kneetune.tuners.newton import NewtonConfig

SPLITS = ("test", "train")
STARTS = ("factory", "previous", "range", "papers")
TARGETS = ("nominal", "normative", "intact")
CONDITIONS = ("clinic", "papers")
EXECUTORS = ("process", "ray")
PRIOR_ROW = "newton+prior"
#: the reference row: the oracle's impedance walked untouched (the ceiling the person's variability leaves)
HOLD_ROW = "oracle-hold"
#: the registered tuners that are references, not rows (the oracle is the RMS baseline)
_REFERENCES = ("oracle",)
MAX_POPULATION = 10_000

CaseBuilder = Callable[..., tuple[list[SessionCase], list[dict[str, Any]]]]
"""``builder(config, split, people, cache_dir) -> (session cases, their cases.json rows)``."""


def all_rows() -> tuple[str, ...]:
    """Every row of ``--tuners all``: each registered tuner but the references, then newton+prior."""
    names = [n for n in registry.names() if n not in _REFERENCES and not registry.get(n).reference]
    if "newton" in names:
        names.insert(names.index("newton") + 1, PRIOR_ROW)
    return (*names, HOLD_ROW)


def parse_rows(text: str) -> tuple[str, ...]:
    """``all`` or a comma-separated list of rows (ValueError naming a bad one and the allowed)."""
    allowed = all_rows()
    if text.strip() == "all":
        return allowed
    rows = tuple(dict.fromkeys(t.strip() for t in text.split(",") if t.strip()))
    if not rows:
        raise ValueError(f"--tuners {text!r} names no tuner; expected all or a list of {', '.join(allowed)}")
    for r in rows:
        if r not in allowed:
            raise ValueError(f"--tuners {r!r} is not one of all, {', '.join(allowed)}")
    return rows


@dataclass(frozen=True)
class ClinicBenchConfig:
    """What one benchmark run is (its identity: a rerun with another one is refused)."""

    population: int = 100
    split: str = "test"
    seed: int | None = None
    """Population seed (None: the split's fixed default)."""
    start: str = "factory"
    target: str = "normative"
    rows: tuple[str, ...] = ()
    """Rows (tuners); empty: all."""
    conditions: str = "clinic"
    walking: WalkingConditions = field(default_factory=WalkingConditions)
    backend: str = "mujoco"
    prior_population: int = 20
    """People of the training split the newton+prior row's prior is learnt from."""
    base: str = CLINIC_BASE
    """The population's base walker (:data:`kneetune.subjects.population.BASE_PRESETS`)."""
    newton_average: int = 1
    """The newton and newton+prior rows' ``average_cycles`` (:class:`~kneetune.tuners.newton.NewtonConfig`)."""
    newton_fall_memory: float = 0.0
    """The newton rows' ``fall_memory`` (0: off).  The five newton defaults here were chosen on the
    training split (docs/clinic-benchmark.md, "Seventh version": 40 people, each variant walked
    with replicate exploration streams), never on the test split."""
    newton_full_step: bool = False
    """The newton rows' ``full_boundary_step``."""
    newton_hold_on_estimate: bool = False
    """The newton rows' ``hold_on_estimate``."""
    newton_level_jump_gate: float = 0.0
    """The newton rows' ``level_jump_gate`` (0: off)."""
    newton_caution: float = 0.3
    """The newton rows' ``caution``: the weight of the model's uncertainty in the step's expected cost."""

    def __post_init__(self) -> None:
        n = self.population
        if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= MAX_POPULATION:
            raise ValueError(f"--population {n!r} must be an integer in [1, {MAX_POPULATION}]")
        p = self.prior_population
        if isinstance(p, bool) or not isinstance(p, int) or not 1 <= p <= MAX_POPULATION:
            raise ValueError(f"--prior-population {p!r} must be an integer in [1, {MAX_POPULATION}]")
        for name, value, allowed in (("--split", self.split, SPLITS), ("--start", self.start, STARTS),
                                     ("--target", self.target, TARGETS),
                                     ("--conditions", self.conditions, CONDITIONS)):
            if value not in allowed:
                raise ValueError(f"{name} {value!r} is not one of {', '.join(allowed)}")
        n_avg = self.newton_average
        if isinstance(n_avg, bool) or not isinstance(n_avg, int) or not 1 <= n_avg <= 20:
            raise ValueError(f"--newton-average {n_avg!r} must be an integer in [1, 20]")
        fm = self.newton_fall_memory
        if isinstance(fm, bool) or not isinstance(fm, (int, float)) or not (fm == 0 or 0.05 <= fm <= 1.0):
            raise ValueError(f"--newton-fall-memory {fm!r} must be 0 (off) or in [0.05, 1]")
        if not isinstance(self.newton_full_step, bool):
            raise ValueError(f"--newton-full-step {self.newton_full_step!r} must be true or false")
        if not isinstance(self.newton_hold_on_estimate, bool):
            raise ValueError(f"--newton-hold-on-estimate {self.newton_hold_on_estimate!r} must be true or false")
        jg = self.newton_level_jump_gate
        if isinstance(jg, bool) or not isinstance(jg, (int, float)) or not (jg == 0 or 1.0 <= jg <= 100.0):
            raise ValueError(f"--newton-level-jump-gate {jg!r} must be 0 (off) or in [1, 100]")
        ca = self.newton_caution
        if isinstance(ca, bool) or not isinstance(ca, (int, float)) or not (math.isfinite(ca) and 0 <= ca <= 100):
            raise ValueError(f"--newton-caution {ca!r} must be in [0, 100]")
        if self.base not in BASE_PRESETS:
            raise ValueError(f"--base {self.base!r} is not one of {', '.join(BASE_PRESETS)}")
        if self.seed is not None and (isinstance(self.seed, bool) or not 0 <= self.seed < 2**32):
            raise ValueError(f"--seed {self.seed!r} must be an integer in [0, 4294967295]")
        allowed_rows = all_rows()
        for r in self.rows:
            if r not in allowed_rows:
                raise ValueError(f"--tuners {r!r} is not one of all, {', '.join(allowed_rows)}")

    def resolved_rows(self) -> tuple[str, ...]:
        return self.rows or all_rows()

    def identity(self) -> dict[str, Any]:
        """What a run directory holds results of: everything but the rows (more rows may be run
        into the same directory later; each (row, person) session is kept once)."""
        d = dataclasses.asdict(self)
        del d["rows"]
        return d


def papers_conditions(cfg: ClinicBenchConfig) -> ClinicBenchConfig:
    """FPI Table III's setting on the same people: nominal targets, the papers' relative start,
    episodic walking without stride variability, the authors' per-phase rule, 500 cycles."""
    walking = dataclasses.replace(cfg.walking, walking="episodic", stride_variability=False,
                                  speed_drift_per_100_cycles=0.0, stop_rule="phase", max_cycles=500,
                                  safety_from_start=False, update_protocol="cycle")
    return dataclasses.replace(cfg, conditions="papers", start="papers", target="nominal", walking=walking)


# -- one session in a worker ----------------------------------------------------
@dataclass(frozen=True)
class NewtonOptions:
    """The benchmark's settings of its newton rows (:class:`~kneetune.tuners.newton.NewtonConfig`)."""

    average_cycles: int = 1
    fall_memory: float = 0.0
    full_boundary_step: bool = False
    hold_on_estimate: bool = False
    level_jump_gate: float = 0.0
    caution: float = NewtonConfig.caution

    @staticmethod
    def of(cfg: ClinicBenchConfig) -> NewtonOptions:
        return NewtonOptions(cfg.newton_average, float(cfg.newton_fall_memory), cfg.newton_full_step,
                             cfg.newton_hold_on_estimate, float(cfg.newton_level_jump_gate),
                             float(cfg.newton_caution))

    def config(self, prior_file: str | None = None) -> NewtonConfig:
        return NewtonConfig(prior_file=prior_file, average_cycles=self.average_cycles,
                            fall_memory=self.fall_memory, full_boundary_step=self.full_boundary_step,
                            hold_on_estimate=self.hold_on_estimate, level_jump_gate=self.level_jump_gate,
                            caution=self.caution)


@dataclass(frozen=True)
class SessionTask:
    row: str
    case: SessionCase
    prior_file: str | None = None
    newton: NewtonOptions = field(default_factory=NewtonOptions)


def row_settings(row: str, prior_file: str | None,
                 newton: NewtonOptions | None = None) -> tuple[str | None, Any]:
    """(registered tuner, its settings) of a row (None: the oracle-hold reference)."""
    opts = newton or NewtonOptions()
    if row == HOLD_ROW:
        return None, None
    if row == PRIOR_ROW:
        if prior_file is None:
            raise ValueError("the newton+prior row needs its prior file")
        return "newton", opts.config(prior_file)
    if row == "newton":
        return row, opts.config()
    return row, registry.get(row).default_config()


_WORKER: dict[str, Any] = {}


def _worker_init(seed: int, conditions: WalkingConditions, factory: WalkerFactory) -> None:
    _WORKER.update(seed=seed, conditions=conditions, factory=factory, cache={})


def session_result(task: SessionTask, seed: int, conditions: WalkingConditions,
                   factory: WalkerFactory, cache: dict[str, Any] | None = None) -> dict[str, Any]:
    """One session's JSON document (metrics, per-update history, level samples for a prior)."""
    tuner, settings = row_settings(task.row, task.prior_file, task.newton)
    spec = None if tuner is None else registry.get(tuner)
    cfg = ExperimentConfig(tuner=tuner or "newton", subject="adult-compass")
    t0 = time.perf_counter()
    out = run_session(cfg, spec, task.case, conditions, factory, seed=seed, row=task.row, settings=settings,
                      cache=cache)
    rec = out.record
    z, s = level_samples(rec, task.case.problem.tolerance())
    return {
        "row": task.row,
        "person": task.case.person_id,
        **out.metrics,
        "wall_s": time.perf_counter() - t0,
        "history": {
            "cycle": list(rec.cycle),
            "event": list(rec.event),
            "phase_inside": [[bool(v) for v in f] for f in rec.phase_inside],
            "seconds": out.seconds,
        },
        "level_samples": {"z": z.tolist(), "s": s.tolist()},
    }


def _worker_run(index: int, task: SessionTask) -> dict[str, Any]:
    del index
    return session_result(task, _WORKER["seed"], _WORKER["conditions"], _WORKER["factory"], _WORKER["cache"])


def _ray_session(task: SessionTask, seed: int, conditions: WalkingConditions,
                 factory: WalkerFactory) -> dict[str, Any]:
    return session_result(task, seed, conditions, factory)


def _results(tasks: dict[int, SessionTask], seed: int, conditions: WalkingConditions, factory: WalkerFactory,
             workers: int, executor: str) -> Iterator[tuple[int, dict[str, Any]]]:
    if executor == "ray":
        yield from _ray_results(tasks, seed, conditions, factory, workers)
        return
    if workers <= 1:
        cache: dict[str, Any] = {}
        for i, t in tasks.items():
            yield i, session_result(t, seed, conditions, factory, cache)
        return
    yield from run_in_processes(workers, _worker_init, (seed, conditions, factory), _worker_run, tasks)


def _ray_results(tasks: dict[int, SessionTask], seed: int, conditions: WalkingConditions,
                 factory: WalkerFactory, workers: int) -> Iterator[tuple[int, dict[str, Any]]]:
    ray: Any = import_optional("ray", extra="ray", needed_for="--executor ray")
    started = not ray.is_initialized()
    if started:
        ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
    try:
        remote = ray.remote(num_cpus=1)(_ray_session)
        refs = {remote.remote(t, seed, conditions, factory): i for i, t in tasks.items()}
        pending = list(refs)
        try:
            while pending:
                ready, pending = ray.wait(pending, num_returns=1)
                for ref in ready:
                    yield refs[ref], ray.get(ref)
        finally:
            for ref in pending:
                ray.cancel(ref, force=True)
    finally:
        if started:
            ray.shutdown()


# -- the run ------------------------------------------------------------------
RUN_FILES = ("config.json", "cases.json", "clinic.json", "clinic.md", "clinic-cdf.png", "clinic-population.png")


def default_factory(backend: str) -> WalkerFactory:
    from kneetune.sim.continuous import make_continuous_simulator
    from kneetune.sim.registry import require_backend

    require_backend(backend)
    return partial(make_continuous_simulator, backend)


def _no_init() -> None:
    return None


def _warm_case(index: int, item: tuple[Any, str, str, str, Path, str]) -> int:
    person, start, target, backend, cache_dir, walking = item
    clinic_cases([person], "factory" if start == "previous" else start, target, backend=backend,
                 cache_dir=cache_dir, walking=walking)
    return index


def default_cases(cfg: ClinicBenchConfig, split: str, people: int, cache_dir: Path | None = None,
                  workers: int = 1) -> tuple[list[SessionCase], list[dict[str, Any]]]:
    """The clinic cases (:func:`kneetune.experiment.clinic_cases.clinic_cases`) of ``people`` people
    of ``split`` who walk at their nominal impedance (the benchmark's seed for its own split, the
    split's default seed otherwise), as sessions and as ``cases.json`` rows.  With ``workers``, each
    person's case is computed on the process pool first (into ``cache_dir``)."""
    pop = clinic_population(people, split, cfg.seed if split == cfg.split else None, backend=cfg.backend,
                            base=cfg.base)
    if cache_dir is not None and workers > 1 and len(pop.people) > 1:
        # each person's target and oracle on the pool first (cached on disk), then all at once
        todo = dict(enumerate(pop.people))
        for _ in run_in_processes(min(workers, len(todo)), _no_init, (), _warm_case,
                                  {i: (p, cfg.start, cfg.target, cfg.backend, cache_dir, cfg.walking.walking)
                                   for i, p in todo.items()}):
            pass
    cases = clinic_cases(pop, cfg.start, cfg.target, backend=cfg.backend, cache_dir=cache_dir,
                         walking=cfg.walking.walking)
    sessions, rows = [], []
    for c in cases:
        p = c.person
        sessions.append(SessionCase(p.id, c.subject, c.start_impedance, c.problem(),
                                    np.asarray(c.target_profile_rad, dtype=float), p.stride_variation,
                                    c.oracle_rms_deg, oracle=c.oracle_impedance))
        case = c.to_dict()
        rows.append({**case, "person": p.id, "drawn": case["person"], "mass_kg": p.mass_kg, "height_m": p.height_m,
                     "speed_m_per_s": p.pace.speed_m_per_s, "stride_time_cv": p.stride_time_cv,
                     "redrawn_in_population": pop.redrawn})
    return sessions, rows


def population_seed(split: str, seed: int | None) -> int:
    """The population seed of a split: ``seed``, or the split's fixed default."""
    return DEFAULT_SEEDS[split] if seed is None else int(seed)




def session_path(out: Path, row: str, person: str) -> Path:
    return out / "sessions" / row / f"{person}.json"


def check_clinic_bench(cfg: ClinicBenchConfig, out_dir: str | Path, executor: str, workers: int) -> None:
    """Before any work: the options, the executor's package and the output directory."""
    if executor not in EXECUTORS:
        raise ValueError(f"--executor {executor!r} is not one of {', '.join(EXECUTORS)}")
    if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= 256:
        raise ValueError(f"--workers {workers!r} must be an integer in [1, 256]")
    if executor == "ray":
        require("ray", extra="ray", needed_for="--executor ray")
    refuse_if_held(out_dir)
    check_output_dir(out_dir, "--out", files=RUN_FILES)
    path = Path(out_dir) / "config.json"
    if path.exists():
        old = read_json(path, "clinic benchmark config")
        new = json.loads(json.dumps(json_safe(cfg.identity())))
        if not isinstance(old, dict) or old.get("benchmark") != new:
            raise ValueError(f"--out {str(out_dir)!r} holds a different clinic benchmark; choose another --out")


def run_clinic_bench(cfg: ClinicBenchConfig, out_dir: str | Path, *, cases: CaseBuilder | None = None,
                     workers: int = 1, executor: str = "process", factory: WalkerFactory | None = None,
                     on_session: Callable[[dict[str, Any]], None] | None = None,
                     report_only: bool = False) -> dict[str, Any]:
    """Run the sessions of ``cfg`` not yet finished in ``out_dir``; write and return the results
    (``report_only``: run nothing, write the results of the sessions finished so far)."""
    if cfg.conditions == "papers" and cfg.walking.walking != "episodic":
        cfg = papers_conditions(cfg)
    check_clinic_bench(cfg, out_dir, executor, workers)
    out = Path(out_dir)
    fac = factory or default_factory(cfg.backend)
    if cases is None:
        cases = default_cases
    pop_seed = population_seed(cfg.split, cfg.seed)
    with hold(out):
        session_cases, rows_doc = cases(cfg, cfg.split, cfg.population, out / "cases-cache", workers=workers)
        _write_identity(cfg, out, rows_doc)
        rows = cfg.resolved_rows()
        prior_file: str | None = None
        if PRIOR_ROW in rows and not report_only:
            prior_file = str(ensure_prior(cfg, out, cases=cases, workers=workers, executor=executor, factory=fac,
                                          evaluated=[c.person_id for c in session_cases]))
        tasks: dict[int, SessionTask] = {}
        done: dict[tuple[str, str], dict[str, Any]] = {}
        k = 0
        # person by person (every row of a person before the next person): an interrupted run has
        # every row on the same people
        for case in session_cases:
            for row in rows:
                doc = _read_session(session_path(out, row, case.person_id))
                if doc is not None:
                    done[(row, case.person_id)] = doc
                elif not report_only:
                    tasks[k] = SessionTask(row, case, prior_file if row == PRIOR_ROW else None,
                                           NewtonOptions.of(cfg))
                k += 1
        n_workers = max(1, min(workers, len(tasks), os.cpu_count() or 1)) if tasks else 1
        load0 = os.getloadavg()[0]
        baseline = baseline_walk(fac, session_cases[0]) if tasks else None
        t0 = time.perf_counter()
        try:
            for i, doc in _results(tasks, pop_seed, cfg.walking, fac, n_workers, executor):
                t = tasks[i]
                write_text_atomic(session_path(out, t.row, t.case.person_id), json.dumps(json_safe(doc)))
                done[(t.row, t.case.person_id)] = doc
                if on_session is not None:
                    on_session(doc)
        except KeyboardInterrupt:
            kept = sum(_read_session(session_path(out, r, c.person_id)) is not None
                       for r in rows for c in session_cases)
            raise RunInterrupted(out, kept, len(rows) * len(session_cases)) from None
        wall = time.perf_counter() - t0
        header = {"population": cfg.population, "split": cfg.split, "seed": pop_seed, "start": cfg.start,
                  "target": cfg.target, "conditions": cfg.conditions, "walking": cfg.walking.to_dict(),
                  "backend": cfg.backend}
        return write_results(header, out, rows, [c.person_id for c in session_cases], rows_doc, done,
                             timing={"wall_s": wall, "sessions_run": len(tasks), "workers": n_workers,
                                     "executor": executor, "load_start": load0, "load_end": os.getloadavg()[0],
                                     "baseline": baseline})


BASELINE_CYCLES = 30


def baseline_walk(factory: WalkerFactory, case: SessionCase) -> dict[str, float]:
    """A small baseline timed in the same run (the machine may be shared): the first person
    walking :data:`BASELINE_CYCLES` continuous cycles at their nominal impedance, in the driver."""
    walker = factory(case.subject)
    try:
        walker.walk(case.subject.nominal_impedance, cycles=1)  # compile and start outside the timing
        t0 = time.perf_counter()
        res = walker.walk(case.subject.nominal_impedance, cycles=BASELINE_CYCLES)
        wall = time.perf_counter() - t0
    finally:
        walker.close()
    return {"cycles": float(len(res.cycles)), "wall_s": wall, "cycles_per_s": len(res.cycles) / wall,
            "load": os.getloadavg()[0]}


def _read_session(path: Path) -> dict[str, Any] | None:
    if not path.exists():
        return None
    doc = read_json(path, "clinic session")
    return doc if isinstance(doc, dict) else None


def _write_identity(cfg: ClinicBenchConfig, out: Path, rows_doc: list[dict[str, Any]]) -> None:
    path = out / "config.json"
    if not path.exists():
        write_text_atomic(path, json.dumps(json_safe({"benchmark": cfg.identity(), **provenance_record()}),
                                           indent=1))
    write_text_atomic(out / "cases.json", json.dumps(json_safe({"split": cfg.split, "people": rows_doc}), indent=1))


# -- the population prior of newton+prior ---------------------------------------
def ensure_prior(cfg: ClinicBenchConfig, out: Path, *, cases: CaseBuilder, workers: int, executor: str,
                 factory: WalkerFactory, evaluated: list[str]) -> Path:
    """The newton+prior row's prior, learnt from uninformed Newton sessions of the training split
    (``prior_population`` people, the split's default seed, the benchmark's conditions); written
    once and reused.  Raises if a person it was learnt from is one the benchmark evaluates on the
    test split (nothing is ever trained on the test split)."""
    path = out / "prior" / "newton-prior.json"
    train_cfg = dataclasses.replace(cfg, split="train", seed=None, population=cfg.prior_population)
    if not path.exists():
        train_cases, _ = cases(train_cfg, "train", cfg.prior_population, out / "cases-cache", workers=workers)
        # the prior is learnt from the benchmark's own newton row (its options) on the training split
        tasks = {i: SessionTask("newton", c, newton=NewtonOptions.of(cfg)) for i, c in enumerate(train_cases)}
        n_workers = max(1, min(workers, len(tasks), os.cpu_count() or 1))
        seed = population_seed("train", None)
        fits, people = [], []
        docs = dict(_results(tasks, seed, cfg.walking, factory, n_workers, executor))
        for i in sorted(docs):
            d = docs[i]
            z = np.asarray(d["level_samples"]["z"], dtype=float).reshape(-1, 8)
            s = np.asarray(d["level_samples"]["s"], dtype=float).reshape(-1, 12)
            if len(z) >= 2:
                fits.append(fit_subject([(z, s)], NewtonConfig().structure))
            people.append({"person": d["person"], "success": d["success"], "samples": len(z)})
        base = NewtonConfig()
        prior = population_prior(fits, base.structure, base.prior_floor_sd)
        doc = {**prior.to_dict(), "model": "level", "split": "train", "seed": seed, "people": people,
               "conditions": cfg.walking.to_dict(), "start": cfg.start, "target": cfg.target,
               "newton": dataclasses.asdict(NewtonOptions.of(cfg))}
        write_text_atomic(path, json.dumps(json_safe(doc), indent=1))
    doc = read_json(path, "newton prior")
    if not isinstance(doc, dict) or doc.get("split") != "train":
        raise ValueError(f"the prior {str(path)!r} was not learnt on the training split")
    learnt = {p["person"] for p in doc.get("people", [])}
    if cfg.split == "test":
        overlap = sorted(learnt.intersection(evaluated))
        if overlap:
            raise ValueError(f"the prior {str(path)!r} was learnt on test people {', '.join(overlap[:5])}")
    return path


__all__ = ["CONDITIONS", "DEFAULT_SEEDS", "HOLD_ROW", "PRIOR_ROW", "SPLITS", "STARTS", "TARGETS", "ClinicBenchConfig",
           "all_rows", "check_clinic_bench", "ensure_prior", "papers_conditions", "parse_rows",
           "run_clinic_bench"]
