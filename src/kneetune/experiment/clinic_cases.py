"""The clinic benchmark's cases: per person, the start, the requested and the scored target, the oracle.

:func:`clinic_cases` gives, for each person of a :class:`~kneetune.subjects.population.Population`,
a :class:`ClinicCase`: the person and the subject they walk as, the named start impedance
(:data:`STARTS`), the named requested target (:data:`TARGETS`), the target the tuner is scored
against (the request, or the nearest reachable features when it is out of reach:
:func:`kneetune.task.reachable.nearest_reachable`), the distance moved, the oracle's impedance,
the 101-point knee curves of the target and of the oracle's best, and the time it took.  Results
are cached per person on disk (``cache_dir``), written atomically, under a hash of everything
that determines them (the person's walker model among them, :func:`kneetune.subjects.walker_id.model_digest`:
a changed walker is never served a case of the old one), so a 100-person benchmark computes each
person once.

**The walker of the measurements.**  Targets and the oracle are measured on the person walking
continuously, as in a session: every evaluation restarts from the person's nominal heel strike
and walks :data:`CASE_WALK_CYCLES` consecutive cycles at the candidate impedance, the last one
measured (:class:`FromStanding`), so an evaluation depends on the impedance alone and an
impedance whose gait falls within those cycles is out of reach.  (A continuous walker's episodic
mode would restart *every* cycle from the nominal heel strike: an impedance judged by its first
step after a nominal gait, which for normative targets fell in its second continuous cycle.)

**The oracle is judged as the person walks.**  The nearest-reachable search of a normative
target ends at the edge of what the body can walk; judged on noise-free walks, the first version's
oracle impedance then fell 18 times per person in 200 cycles once the strides varied (30 test
people; its ``oracle-hold`` row held success for 47 %).  In continuous walking every candidate
the search would move to is therefore also walked by :class:`VariedJudge`:
:data:`JUDGE_WALKS` walks of :data:`CASE_WALK_CYCLES` cycles from standing, each cycle with its
own draw of the person's stride variation (seeded by the person: every candidate meets the same
strides), at :data:`JUDGE_CV_SCALE` times the person's stride-time CV -- the stability margin: a
candidate must survive strides more variable than the person's own.  A candidate is rejected if
any of those walks falls, and the errors the search compares and the scored target are the mean
over the last :data:`JUDGE_MEAN_CYCLES` cycles of every walk (the centre of the person's varied
gait, not one stride).  If the nominal impedance itself does not survive the margin, the judge
walks the person's own CV (1x); if not even that, the search runs unjudged (``judge_cv_scale``
in ``cases.json`` records which: 1.5, 1.0 or null).

The ``nominal`` target is not judged: its oracle is the person's own nominal impedance, which the
population generator saw walk 30 cycles of the person's own strides.

**Targets** (:data:`TARGETS`):

* ``nominal``: the features of the person's own nominal impedance (the papers' reachable target,
  here on the continuous walker), ``transition`` durations;
* ``normative``: the normative knee at the person's walking speed
  (:func:`kneetune.task.normative.normative_target_at_speed`: dimensionless speed on the
  walker's leg length, over the person's own nominal gait cycle), ``peak_to_peak`` durations;
* ``intact``: the person's own intact knee walking continuously at nominal (mean features of
  cycles 5-9 of a continuous walk, the dHDP paper's tracking target), ``transition`` durations.

**Starts** (:data:`STARTS`):

* ``factory``: one impedance for everyone, the mean nominal impedance of the *training* split's
  default population (100 people, :func:`factory_impedance`; the test people never shape it),
  clipped to each person's admissible range (the device never commands outside it).  The OSL's
  published walking defaults (clinic-facts section 2) are not used: mapped onto our four phases
  they fall outside the admissible range of a 70 kg adult (e.g. the late-stance K 99.4 N m/rad
  against the STE floor 0.5 x 307.5 = 153.8 N m/rad, the early-swing theta_e 60 deg against the
  SWF ceiling 38.9 + 18 = 56.9 deg);
* ``previous``: the oracle's impedance of the previous person of the split under the same target
  (person 0 takes the last person's), clipped to this person's range: the impedance a clinic
  would carry over from its last patient;
* ``range``: :mod:`kneetune.task.initial`'s ``range`` rule, centred on the oracle's impedance
  (the impedance that walks the scored target);
* ``papers``: the papers' relative draw (``relative`` rule), centred likewise: for the nominal
  target this is today's protocol exactly.

The draws of ``range`` and ``papers`` use a stream seeded by the person's identity and the
start's name, and are judged (:func:`kneetune.task.initial.draw_initial`'s acceptance rules) on
the walk from the nominal heel strike at the candidate (:class:`FromStanding`): the walker the
targets are measured on.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from kneetune.experiment.clinic_population import person_stream
from kneetune.experiment.clinic_session import ClinicWalker, WalkerView
from kneetune.features import GaitCycle
from kneetune.impedance import Impedance
from kneetune.report.atomic import write_text_atomic
from kneetune.sim.continuous import ContinuousSimulator, make_continuous_simulator
from kneetune.sim.results import EvaluationMode, WalkResult
from kneetune.subjects.model import Subject
from kneetune.subjects.population import Person, Population, draw_population, mean_nominal
from kneetune.subjects.variation import GaitVariation
from kneetune.subjects.walker_id import model_digest
from kneetune.task.initial import InitialConfig, draw_initial
from kneetune.task.normative import normative_target_at_speed
from kneetune.task.problem import ActionStep, TuningProblem
from kneetune.task.reachable import Reach, ReachConfig, nearest_reachable, profile_rms_deg
from kneetune.task.targets import Target
from kneetune.task.tracking import intact_target

STARTS: tuple[str, ...] = ("factory", "previous", "range", "papers")
TARGETS: tuple[str, ...] = ("nominal", "normative", "intact")
#: phase durations each target kind is measured with
TARGET_DURATIONS: dict[str, str] = {"nominal": "transition", "normative": "peak_to_peak", "intact": "transition"}
FACTORY_PEOPLE = 100
#: cycles of the continuous walk the intact target is measured on, and the first one averaged
INTACT_WALK_CYCLES, INTACT_FIRST_CYCLE = 10, 5
#: bump when what a cached reference (target, oracle) or start holds or how it is computed changes
CACHE_VERSION = "clinic-case-5"
START_CACHE_VERSION = "clinic-start-3"
#: consecutive cycles of each measurement walk from the nominal heel strike (the last one measured)
CASE_WALK_CYCLES = 10


class FromStanding(WalkerView):
    """A :class:`~kneetune.sim.simulator.Simulator` whose every walk starts again from the person's
    nominal heel strike and walks on continuously: ``walk(imp, cycles=n)`` is ``n`` consecutive
    cycles at ``imp``, so the last of them shows the gait the impedance settles into."""

    def __init__(self, walker: ContinuousSimulator) -> None:
        if walker.episodic:
            raise ValueError("FromStanding needs a continuous walker, not an episodic one")
        super().__init__(walker)

    def walk(self, impedance: Impedance, *, cycles: int = 1, mode: EvaluationMode = EvaluationMode.CONTINUOUS,
             variation: GaitVariation | None = None, keep_traces: bool = False) -> WalkResult:
        self._walker.restart()
        return self._walker.walk(impedance, cycles=cycles, mode=mode, variation=variation, keep_traces=keep_traces)

    def close(self) -> None:
        self._walker.close()


#: varied walks per judged candidate, and the cycles of each walk averaged (the last ones)
JUDGE_WALKS, JUDGE_MEAN_CYCLES = 3, 5
#: the judge's stride variability, times the person's own stride-time CV (the stability margin)
JUDGE_CV_SCALE = 1.5
#: the oracle's endurance walk: one session's budget of continuous cycles with the person's own strides
ENDURANCE_CYCLES = 200


def endures(walker: ContinuousSimulator, person: Person,
            cycles: int = ENDURANCE_CYCLES) -> Callable[[Impedance], bool]:
    """``test(impedance) -> bool``: walks ``cycles`` continuous cycles from standing with the
    person's own strides (the sessions' stride model, a stream seeded by the person: the same for
    every impedance) and passes when nothing fell.

    The judge's walks are short (:data:`JUDGE_WALKS` x :data:`CASE_WALK_CYCLES` cycles) against
    sessions of 200 cycles: measured on 10 test people, the judged oracle walked untouched fell 20
    and 14 times in 200 cycles for two of them (0-2 times for the other eight), a fall rate per
    cycle that 30 judged cycles from standing missed."""
    def test(impedance: Impedance) -> bool:
        walker.restart()
        rng = np.random.default_rng(person_stream(person, "endurance"))
        res = ClinicWalker(walker, person.stride_variation, rng).walk(impedance, cycles=cycles)
        walker.restart()
        return not res.fell and len(res.cycles) == cycles
    return test


class VariedJudge(WalkerView):
    """A :class:`~kneetune.sim.simulator.Simulator` that judges an impedance under the person's
    stride variability: ``walk(imp, cycles=n)`` walks :data:`JUDGE_WALKS` walks of ``n`` cycles
    from standing, each cycle with a fresh stride draw at ``cv_scale`` times the person's CV, the
    walks seeded alike for every impedance; it falls if any walk falls, and returns the last
    :data:`JUDGE_MEAN_CYCLES` cycles of every walk (their mean is what the oracle compares)."""

    def __init__(self, walker: ContinuousSimulator, person: Person, cv_scale: float = JUDGE_CV_SCALE,
                 walks: int = JUDGE_WALKS, mean_cycles: int = JUDGE_MEAN_CYCLES) -> None:
        if walker.episodic:
            raise ValueError("VariedJudge needs a continuous walker, not an episodic one")
        if walks < 1 or mean_cycles < 1 or not cv_scale >= 0.0:
            raise ValueError(f"VariedJudge needs walks >= 1, mean_cycles >= 1 and cv_scale >= 0 "
                             f"(got {walks}, {mean_cycles}, {cv_scale})")
        super().__init__(walker)
        self._person = person
        self.cv_scale, self.walks, self.mean_cycles = float(cv_scale), walks, mean_cycles

    def _stride(self, rng: np.random.Generator) -> GaitVariation:
        v, s = self._person.stride_variation(rng), self.cv_scale
        return GaitVariation(period_scale=1.0 + s * (v.period_scale - 1.0),
                             amplitude_scale=1.0 + s * (v.amplitude_scale - 1.0))

    def walk(self, impedance: Impedance, *, cycles: int = 1, mode: EvaluationMode = EvaluationMode.CONTINUOUS,
             variation: GaitVariation | None = None, keep_traces: bool = False) -> WalkResult:
        if variation is not None:
            raise ValueError("a varied judge draws its own stride variation")
        kept: list[GaitCycle] = []
        last: WalkResult | None = None
        for k in range(self.walks):
            self._walker.restart()
            rng = np.random.default_rng(person_stream(self._person, f"judge:{k}"))
            res = ClinicWalker(self._walker, self._stride, rng).walk(impedance, cycles=cycles, mode=mode)
            last = res
            if res.fell or len(res.cycles) < cycles:
                return dataclasses.replace(res, fell=True, fall_reason=res.fall_reason or "short walk")
            kept.extend(res.cycles[-self.mean_cycles:])
        assert last is not None
        self._walker.restart()
        return dataclasses.replace(last, cycles=tuple(kept), traces=())

    def close(self) -> None:
        self._walker.close()


#: how the cases are measured for each walking mode of the sessions
CASE_WALKING: tuple[str, ...] = ("continuous", "episodic")


def _measuring_walker(backend: str, subject: Subject,
                      walking: str = "continuous") -> FromStanding | ContinuousSimulator:
    """The walker the cases are measured on, as the sessions walk: ``continuous``, on from standing
    (:class:`FromStanding`); ``episodic``, every cycle the first step from the nominal heel strike."""
    if walking not in CASE_WALKING:
        raise ValueError(f"clinic walking {walking!r} is not one of {', '.join(CASE_WALKING)}")
    if walking == "episodic":
        return make_continuous_simulator(backend, subject, episodic=True)
    return FromStanding(make_continuous_simulator(backend, subject))


@dataclass(frozen=True)
class ClinicCase:
    """One person's case (see the module docstring)."""

    person: Person
    subject: Subject = field(repr=False)
    start: str
    start_impedance: Impedance
    target_kind: str
    durations: str  #: the phase durations the target uses (``transition`` or ``peak_to_peak``)
    requested: Target  #: the target asked for
    scored: Target  #: the target the tuner is scored against (the request, or the nearest reachable)
    reachable: bool
    moved_tol: tuple[float, float, float, float]  #: per phase, tolerance units (0: not moved)
    moved_peak_deg: tuple[float, float, float, float]
    moved_duration_s: tuple[float, float, float, float]
    oracle_impedance: Impedance
    target_profile_rad: tuple[float, ...]  #: 101 points: the requested target's knee curve
    oracle_profile_rad: tuple[float, ...]  #: 101 points: the oracle's best knee curve
    oracle_walks: int
    judge_cv_scale: float | None  #: the oracle's judge: stride CV scale (None: unjudged)
    seconds: float  #: wall time to compute the case (0 when it came from the cache)
    cached: bool

    @property
    def oracle_rms_deg(self) -> float:
        """Whole-profile RMS [deg] of the oracle's best against the requested target's curve."""
        return profile_rms_deg(self.oracle_profile_rad, self.target_profile_rad)

    def problem(self, step: ActionStep | None = None) -> TuningProblem:
        """The tuning problem of this case: the scored target, the person's admissible range, the
        action step of the papers (5 % of the nominal impedance, floored)."""
        return clinic_problem(self.subject, self.scored, self.durations, step)

    def to_dict(self) -> dict[str, Any]:
        return {
            "person": self.person.to_dict(), "start": self.start,
            "start_impedance": [float(v) for v in self.start_impedance.to_vector()],
            "target": self.target_kind, "durations": self.durations,
            "requested": self.requested.to_dict(), "scored": self.scored.to_dict(), "reachable": self.reachable,
            "moved_tol": list(self.moved_tol), "moved_tol_max": max(self.moved_tol),
            "moved_peak_deg": list(self.moved_peak_deg),
            "moved_peak_deg_max": max(abs(v) for v in self.moved_peak_deg),
            "moved_duration_s": list(self.moved_duration_s),
            "oracle_impedance": [float(v) for v in self.oracle_impedance.to_vector()],
            "oracle_rms_deg": self.oracle_rms_deg, "oracle_walks": self.oracle_walks,
            "judge_cv_scale": self.judge_cv_scale,
            "seconds": self.seconds, "cached": self.cached,
        }


def clinic_problem(subject: Subject, target: Target, durations: str, step: ActionStep | None = None) -> TuningProblem:
    """The clinic's tuning problem of ``subject`` for ``target``."""
    rng = subject.impedance_range
    return TuningProblem(target=target, impedance_range=rng,
                         step=(step or ActionStep()).resolve(rng, subject.nominal_impedance), durations=durations)


def factory_impedance(base: str = "adult-compass") -> Impedance:
    """The ``factory`` start: the mean nominal impedance of the training split's default
    population (:data:`FACTORY_PEOPLE` pure draws)."""
    return mean_nominal(draw_population(FACTORY_PEOPLE, "train", base=base).people)


# -- the per-person reference (target and oracle) ------------------------------------------------
@dataclass(frozen=True)
class _Reference:
    requested: Target
    scored: Target
    reachable: bool
    moved_tol: tuple[float, ...]
    moved_peak_deg: tuple[float, ...]
    moved_duration_s: tuple[float, ...]
    oracle: tuple[float, ...]  #: the oracle's impedance vector
    target_profile: tuple[float, ...]
    oracle_profile: tuple[float, ...]
    walks: int
    seconds: float
    judge_cv_scale: float | None = None  #: the judge's stride CV scale (None: unjudged)
    stepped_back: int = 0  #: accepted candidates the oracle dropped for failing the endurance walk


def _target_dict(t: Target) -> dict[str, Any]:
    return {"peaks_rad": list(t.peaks_rad), "durations_s": list(t.durations_s), "source": t.source,
            "cycle_s": t.cycle_s, "profile_rad": None if t.profile_rad is None else list(t.profile_rad)}


def _target_of(d: dict[str, Any]) -> Target:
    p, du = d["peaks_rad"], d["durations_s"]
    return Target(peaks_rad=(p[0], p[1], p[2], p[3]), durations_s=(du[0], du[1], du[2], du[3]),
                  source=d["source"], cycle_s=d["cycle_s"],
                  profile_rad=None if d["profile_rad"] is None else tuple(d["profile_rad"]))


def _key(*parts: Any) -> str:
    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()[:20]


def requested_target(person: Person, subject: Subject, kind: str, backend: str,
                     config: ReachConfig, walking: str = "continuous") -> Target:
    """The target ``kind`` asks for, for ``person`` (see the module docstring)."""
    if kind not in TARGETS:
        raise ValueError(f"clinic target {kind!r} is not one of {', '.join(TARGETS)}")
    if kind == "intact":
        walker = make_continuous_simulator(backend, subject)
        try:
            res = walker.walk(subject.nominal_impedance, cycles=INTACT_WALK_CYCLES)
        finally:
            walker.close()
        got = None if res.fell else intact_target(res.cycles[INTACT_FIRST_CYCLE:], TARGET_DURATIONS[kind],
                                                  source=f"intact:{person.id}")
        if got is None:
            raise ValueError(f"the intact knee of {person.id} gives no target ({res.fall_reason or 'no cycle'})")
        return got
    sim = _measuring_walker(backend, subject, walking)
    try:
        res = sim.walk(subject.nominal_impedance, cycles=config.cycles)
    finally:
        sim.close()
    if res.fell or not res.cycles:
        raise ValueError(f"{person.id} does not walk at the nominal impedance ({res.fall_reason})")
    feats = res.cycles[-1].prosthetic
    if kind == "nominal":
        return Target.from_features(feats, source=f"nominal:{person.id}", durations=TARGET_DURATIONS[kind])
    return normative_target_at_speed(person.pace.speed_m_per_s, subject.leg_length_m, feats.duration_s)


def reference_key(person: Person, kind: str, backend: str, config: ReachConfig, walking: str = "continuous") -> str:
    """The cache key of a person's reference (target and oracle): everything that determines it."""
    return _key(CACHE_VERSION, "reference", person.to_dict(), model_digest(person.subject()), kind, backend,
                asdict(config), walking, [JUDGE_WALKS, JUDGE_MEAN_CYCLES, JUDGE_CV_SCALE, ENDURANCE_CYCLES])


def _reference(person: Person, kind: str, backend: str, config: ReachConfig, cache_dir: Path | None,
               walking: str = "continuous") -> _Reference:
    key = reference_key(person, kind, backend, config, walking)
    path = None if cache_dir is None else cache_dir / f"{person.id}-{kind}-{key}.json"
    if path is not None and path.is_file():
        d = json.loads(path.read_text())
        return _Reference(_target_of(d["requested"]), _target_of(d["scored"]), d["reachable"],
                          tuple(d["moved_tol"]), tuple(d["moved_peak_deg"]), tuple(d["moved_duration_s"]),
                          tuple(d["oracle"]), tuple(d["target_profile"]), tuple(d["oracle_profile"]),
                          d["walks"], 0.0, d.get("judge_cv_scale"), d.get("stepped_back", 0))
    t0 = time.perf_counter()
    subject = person.subject()
    requested = requested_target(person, subject, kind, backend, config, walking)
    problem = clinic_problem(subject, requested, TARGET_DURATIONS[kind])
    reach, scale = _judged_reach(person, subject, problem, backend, config, walking, judged=kind != "nominal")
    profile = reach.profile_rad if reach.profile_rad is not None else reach.features.profile_rad
    target_profile = requested.profile_rad if requested.profile_rad is not None else tuple(
        float(v) for v in profile)
    ref = _Reference(requested, reach.scored, reach.reachable, tuple(float(v) for v in reach.moved_tol),
                     tuple(float(v) for v in reach.moved_peak_deg), tuple(float(v) for v in reach.moved_duration_s),
                     tuple(float(v) for v in reach.impedance.to_vector()), tuple(target_profile),
                     tuple(float(v) for v in profile), reach.walks, time.perf_counter() - t0, scale,
                     reach.stepped_back)
    if path is not None:
        d = {"person": person.to_dict(), "target": kind, "backend": backend, "reach": asdict(config),
             "requested": _target_dict(ref.requested), "scored": _target_dict(ref.scored),
             "reachable": ref.reachable, "moved_tol": list(ref.moved_tol), "moved_peak_deg": list(ref.moved_peak_deg),
             "moved_duration_s": list(ref.moved_duration_s), "oracle": list(ref.oracle),
             "target_profile": list(ref.target_profile), "oracle_profile": list(ref.oracle_profile),
             "walks": ref.walks, "seconds": ref.seconds, "judge_cv_scale": ref.judge_cv_scale,
             "stepped_back": ref.stepped_back}
        write_text_atomic(path, json.dumps(d, indent=1) + "\n")
    return ref


def _judged_reach(person: Person, subject: Subject, problem: TuningProblem, backend: str, config: ReachConfig,
                  walking: str, *, judged: bool = True) -> tuple[Reach, float | None]:
    """The oracle's search, its candidates judged under the person's stride variability in
    continuous walking (at :data:`JUDGE_CV_SCALE`, else 1x, else unjudged: the module docstring);
    (the reach, the judge's CV scale or None).  ``judged`` False: never judged (the nominal target)."""
    scales: tuple[float | None, ...] = (JUDGE_CV_SCALE, 1.0, None) if walking == "continuous" and judged else (None,)
    for scale in scales:
        sim = _measuring_walker(backend, subject, walking)
        judge = None if scale is None else VariedJudge(make_continuous_simulator(backend, subject), person, scale)
        long_walk = None if scale is None else make_continuous_simulator(backend, subject)
        try:
            return nearest_reachable(sim, problem, config=config, judge=judge,
                                     endure=None if long_walk is None else endures(long_walk, person)), scale
        except ValueError:
            if scale is None:
                raise
        finally:
            sim.close()
            if judge is not None:
                judge.close()
            if long_walk is not None:
                long_walk.close()
    raise AssertionError("unreachable")  # the last scale re-raises


# -- the starts --------------------------------------------------------------------------------
def _draw_start(person: Person, subject: Subject, start: str, kind: str, problem: TuningProblem,
                oracle: Impedance, backend: str, cache_dir: Path | None,
                walking: str = "continuous") -> tuple[Impedance, float]:
    key = _key(START_CACHE_VERSION, "start", person.to_dict(), model_digest(subject), start, kind, backend,
               [float(v) for v in oracle.to_vector()], _target_dict(problem.target), walking)
    path = None if cache_dir is None else cache_dir / f"{person.id}-{kind}-{start}-{key}.json"
    if path is not None and path.is_file():
        return Impedance.from_vector(np.asarray(json.loads(path.read_text())["impedance"], dtype=float)), 0.0
    t0 = time.perf_counter()
    rule = "range" if start == "range" else "relative"
    rng = np.random.default_rng(person_stream(person, f"start:{start}:{kind}"))
    sim = _measuring_walker(backend, subject, walking)
    try:
        draw = draw_initial(sim, problem, rng, InitialConfig(rule=rule), reference=oracle)
    except ValueError as exc:
        raise ValueError(f"start {start!r} for {person.id} (target {kind}): {exc}") from None
    finally:
        sim.close()
    seconds = time.perf_counter() - t0
    if path is not None:
        write_text_atomic(path, json.dumps({"person": person.id, "start": start, "target": kind,
                                            "impedance": [float(v) for v in draw.impedance.to_vector()],
                                            "attempts": draw.attempts, "seconds": seconds}) + "\n")
    return draw.impedance, seconds


def clinic_cases(
    population: Population | Sequence[Person],
    start: str,
    target: str,
    *,
    backend: str = "mujoco",
    cache_dir: str | Path | None = None,
    reach: ReachConfig | None = None,
    walking: str = "continuous",
) -> list[ClinicCase]:
    """One :class:`ClinicCase` per person (see the module docstring), measured as the sessions
    walk (``walking``); ValueError for an unknown start or target, or a person whose start cannot
    be drawn."""
    if start not in STARTS:
        raise ValueError(f"clinic start {start!r} is not one of {', '.join(STARTS)}")
    if target not in TARGETS:
        raise ValueError(f"clinic target {target!r} is not one of {', '.join(TARGETS)}")
    people = tuple(population.people if isinstance(population, Population) else population)
    if not people:
        raise ValueError("clinic cases of no people")
    # episodic: every cycle of a walk is the same first step, so one is enough
    cfg = reach or ReachConfig(cycles=CASE_WALK_CYCLES if walking == "continuous" else 1)
    cache = None if cache_dir is None else Path(cache_dir)
    if cache is not None:
        cache.mkdir(parents=True, exist_ok=True)
    refs = [_reference(p, target, backend, cfg, cache, walking) for p in people]
    factory = factory_impedance(people[0].base) if start == "factory" else None
    cases: list[ClinicCase] = []
    for i, (person, ref) in enumerate(zip(people, refs, strict=True)):
        subject = person.subject()
        durations = TARGET_DURATIONS[target]
        oracle = Impedance.from_vector(np.asarray(ref.oracle, dtype=float))
        seconds = ref.seconds
        box = subject.impedance_range
        if start == "factory":
            assert factory is not None
            start_imp = box.clip(factory)
        elif start == "previous":
            start_imp = box.clip(Impedance.from_vector(np.asarray(refs[i - 1].oracle, dtype=float)))
        else:
            problem = clinic_problem(subject, ref.scored, durations)
            start_imp, s = _draw_start(person, subject, start, target, problem, oracle, backend, cache,
                                        walking)
            seconds += s
        cases.append(ClinicCase(
            person=person, subject=subject, start=start, start_impedance=start_imp, target_kind=target,
            durations=durations, requested=ref.requested, scored=ref.scored, reachable=ref.reachable,
            moved_tol=_four(ref.moved_tol), moved_peak_deg=_four(ref.moved_peak_deg),
            moved_duration_s=_four(ref.moved_duration_s), oracle_impedance=oracle,
            target_profile_rad=ref.target_profile, oracle_profile_rad=ref.oracle_profile,
            oracle_walks=ref.walks, judge_cv_scale=ref.judge_cv_scale, seconds=seconds, cached=seconds == 0.0,
        ))
    return cases


def _four(v: Sequence[float]) -> tuple[float, float, float, float]:
    if len(v) != 4 or not all(math.isfinite(x) for x in v):
        raise ValueError(f"expected 4 finite values, got {list(v)}")
    return (float(v[0]), float(v[1]), float(v[2]), float(v[3]))
