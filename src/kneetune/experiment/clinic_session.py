"""One clinic session: a person walks on, without a reset, while one tuner tunes their knee.

The session is a :class:`~kneetune.task.env.TuningEnv` trial (built by
:func:`kneetune.experiment.trial.build_trial`, run by ``run_trial``) on a
:class:`ClinicWalker`, with the clinic's protocol:

* **continuous walking** (default): one simulation for the whole session
  (:class:`~kneetune.sim.continuous.ContinuousSimulator`); each update walks the
  next gait cycle from where the last one ended.  ``episodic`` walking (the
  papers' OpenSim protocol, every cycle from the same heel strike) is the
  comparison preset;
* **stride-to-stride variability**: before every cycle the walker draws the
  person's hip-drive variation (:meth:`kneetune.subjects.population.Person.stride_variation`:
  the person's stride-time CV) and sets it as the pace of the next cycle
  (phase-continuous: the draw's phase shift is dropped, the walk keeps the hip
  phase continuous);
* an optional **slow drift of speed**: the hip period scale drifts linearly by
  ``speed_drift_per_100_cycles`` (fraction per 100 cycles, clipped to +-20 %);
* **sensor noise** of FPI Table III on the observed state (``noise``, default
  ``sensor10``: uniform +-10 % of each tolerance bound);
* **a fall** is counted (``TrialRecord.falls``), the walk restarts from the
  person's standing start (the continuous walker's clean start: its hand-set
  initial posture walked to a heel strike) and the environment resets all four
  phases to the session's initial impedance;
* the session ends when the success holds (``held``: all four phases inside the
  tolerance on 8 of the last 10 updates and on the last) or after
  ``max_cycles`` gait cycles.

:func:`session_metrics` reads the record: success that holds at the end, the
authors' per-phase rule on the same history, cycles and seconds of walking to
success, falls and safety resets, cycles outside the tolerance, and the final
whole-profile RMS error (101 points) against the target profile.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from kneetune.experiment.config import ExperimentConfig
from kneetune.experiment.trial import TrialContext, build_trial, run_trial
from kneetune.impedance import Impedance
from kneetune.sim.continuous import ContinuousSimulator
from kneetune.sim.results import EvaluationMode, WalkResult
from kneetune.sim.simulator import Simulator
from kneetune.subjects.model import Subject
from kneetune.subjects.variation import NOMINAL_GAIT, GaitVariation
from kneetune.task.cost import StageCost
from kneetune.task.noise import NOISE_PRESETS
from kneetune.task.problem import Bounds, TuningProblem
from kneetune.task.protocol import ProtocolConfig, TrialRecord
from kneetune.task.reachable import profile_rms_deg
from kneetune.task.success import SuccessCriterion, criteria_cycles, held_at_end
from kneetune.tuners.registry import TunerSpec
from kneetune.validate import check_flag, check_number

Array = NDArray[np.float64]

WALKING_MODES = ("continuous", "episodic")
#: how the features are measured per update and judged (see :class:`WalkingConditions`)
UPDATE_PROTOCOLS = ("cycle", "pice-human")
#: the PICE paper's human experiments (Li et al., PICE, section IV-A): an update every 4 gait
#: cycles with the features averaged over them, tolerance +-1.5 deg and +-3 % durations, peak
#: safety +-12 deg in every phase
PICE_HUMAN_CYCLES = 4
PICE_HUMAN_TOLERANCE_DURATION = 0.03
PICE_HUMAN_SAFETY_PEAK_RAD = 0.20944  # 12 deg
#: the largest speed drift over a session (hip period scale), whatever the rate
MAX_DRIFT = 0.2
#: how a cycle's stride draw becomes its hip drive (see :class:`ClinicWalker`)
STRIDE_MODELS = ("persistent", "white")
#: lag-1 autocorrelation of the ``persistent`` stride times: that of fractional Gaussian noise
#: with the DFA exponent alpha = 0.83 of a healthy young adult's stride intervals (Hausdorff et
#: al. 1995, J Appl Physiol 78:349; PhysioNet's tutorial figure), 0.5 (2^(2 alpha) - 2)
STRIDE_LAG1 = 0.5 * (2.0 ** (2 * 0.83) - 2.0)


@dataclass(frozen=True)
class WalkingConditions:
    """How the person walks during a session (defaults: the clinic)."""

    walking: str = "continuous"
    """``continuous``: no reset between cycles; ``episodic``: every cycle from the same heel strike."""
    noise: str = "sensor10"
    """Sensor or actuator noise of FPI Table III (:data:`kneetune.task.noise.NOISE_PRESETS`, not ``human``)."""
    stride_variability: bool = True
    """Draw the person's hip-drive variation before every cycle."""
    stride_model: str = "persistent"
    """How the draws become the hip drive (:class:`ClinicWalker`): ``persistent`` (default:
    correlated from stride to stride, stride length following stride time) or ``white`` (the
    first version: independent period and amplitude draws every cycle)."""
    speed_drift_per_100_cycles: float = 0.0
    """Linear drift of the hip period scale per 100 cycles (fraction; 0 = none)."""
    max_cycles: int = 200
    """The session's budget of gait cycles (about 3.5 min of walking at 1.05 s a cycle)."""
    safety_from_start: bool = True
    """Widen each phase's safety box to contain the start's own errors plus :data:`SAFETY_MARGIN`
    (see :class:`ClinicProblem`); False: the papers' box, centred on the target, as it is."""
    stop_rule: str = "held"
    """The session's stopping rule: ``held`` (the clinic's) or ``phase`` (the authors' per-phase rule)."""
    success_window: int = 10
    success_required: int = 8
    restart_on_full_reset: bool = True
    """A safety reset of all four phases to the initial impedance also restarts the walk from
    standing, as a fall does (:class:`ClinicWalker`): in continuous walking the walker can settle
    into another gait (a limit cycle with the STE/SWF boundary moved by 10 % of the cycle) in which
    the initial impedance itself violates its box, and the reset rule then loops to the end of the
    session (measured: 5 of 15 training sessions of Newton, 28-48 of 50 updates in resets).  The
    reset sends the person back to the gait "known to be safe" only if it restarts the walk.
    False: the first versions' rule (impedance reset only)."""
    update_protocol: str = "pice-human"
    """``pice-human`` (default): the one published human-in-the-loop protocol (PICE, section
    IV-A): an update every 4 cycles, the features averaged over them "to reduce noise introduced
    by human stride-to-stride variance", tolerance 1.5 deg and 3 % durations "to account for the
    inherent walking variability" (PICE's refs. 44 and 49, Winter 1984), peak safety 12 deg in
    every phase (the duration safety bound, which PICE does not state, stays dHDP's 12 %).  The
    window and budget stay in updates and cycles: 8 of 10 *updates*, so the held rule cannot be
    met before 40 cycles.  ``cycle``: the strict per-cycle rule, one gait cycle per update, each
    judged on its own, the papers' simulation bounds (dHDP Table II: tolerance 1.5 deg and 2 %
    durations); its held rule cannot be met before 10 cycles."""

    def __post_init__(self) -> None:
        if self.walking not in WALKING_MODES:
            raise ValueError(f"walking {self.walking!r} is not one of {', '.join(WALKING_MODES)}")
        if self.noise not in NOISE_PRESETS or self.noise == "human":
            allowed = ", ".join(n for n in NOISE_PRESETS if n != "human")
            raise ValueError(f"noise {self.noise!r} is not one of {allowed}")
        check_number("speed_drift_per_100_cycles", self.speed_drift_per_100_cycles, -0.2, 0.2)
        check_flag("safety_from_start", self.safety_from_start)
        check_flag("stride_variability", self.stride_variability)
        check_flag("restart_on_full_reset", self.restart_on_full_reset)
        if self.stride_model not in STRIDE_MODELS:
            raise ValueError(f"stride model {self.stride_model!r} is not one of {', '.join(STRIDE_MODELS)}")
        if self.update_protocol not in UPDATE_PROTOCOLS:
            raise ValueError(f"update protocol {self.update_protocol!r} is not one of {', '.join(UPDATE_PROTOCOLS)}")
        # the protocol checks the window, the budget and their ranges
        self.protocol()

    def protocol(self) -> ProtocolConfig:
        """The session's protocol: its stopping rule, the cycles per update."""
        if self.stop_rule not in (SuccessCriterion.HELD.value, SuccessCriterion.PHASE.value):
            raise ValueError(f"stop_rule {self.stop_rule!r} is not one of held, phase")
        n = PICE_HUMAN_CYCLES if self.update_protocol == "pice-human" else 1
        return ProtocolConfig(max_cycles=self.max_cycles, success_window=self.success_window,
                              success_required=self.success_required,
                              success_criterion=self.stop_rule, cycles_per_update=n)

    def bounds(self, base: Bounds) -> Bounds:
        """The tolerance and safety bounds of the update protocol (``base``: the problem's own)."""
        if self.update_protocol != "pice-human":
            return base
        peak = PICE_HUMAN_SAFETY_PEAK_RAD
        return dataclasses.replace(base, safety_peak_rad=(peak, peak, peak, peak),
                                   tolerance_duration_frac=PICE_HUMAN_TOLERANCE_DURATION)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


StrideDraw = Callable[[np.random.Generator], GaitVariation]
"""``draw(rng) -> GaitVariation``: one cycle's hip-drive variation around the person's mean (picklable)."""


class WalkerView:
    """The pass-through part of a simulator that walks through a continuous walker it wraps: its
    backend and subject are the walker's (:class:`ClinicWalker`, and the cases' walkers in
    :mod:`kneetune.experiment.clinic_cases`)."""

    def __init__(self, walker: ContinuousSimulator) -> None:
        self._walker = walker

    @property
    def backend(self) -> str:
        return self._walker.backend

    @property
    def subject(self) -> Subject:
        return self._walker.subject


class ClinicWalker(WalkerView):
    """A person walking on through a session: a continuous (or episodic) walker whose every cycle
    walks the person's own stride variation and the session's speed drift (see the module docstring).

    It records, per walk (one update), the seconds walked: the cycles' durations, or for a fall
    one hip period (the time to fall is not measured) -- :attr:`seconds`.

    ``stride_model`` says how the person's draws (``stride``: independent period and amplitude
    scales at their stride-time CV) become the hip drive:

    * ``persistent`` (default): the stride-time deviation is an AR(1) process,
      ``x_k = r x_(k-1) + sqrt(1 - r^2) e_k`` with ``e_k`` the draw's period deviation, so its
      standard deviation stays the person's CV while consecutive strides are correlated with
      ``r`` = :data:`STRIDE_LAG1` (0.58: healthy stride intervals are persistent, DFA alpha
      0.83, Hausdorff et al. 1995); and the amplitude follows the period (``amplitude_scale =
      period_scale``), so a longer stride is a longer step at the same hip speed, not a slower,
      shorter one: people hold their stride speed and let stride length and time co-vary
      (Dingwell & Cusumano 2010, Gait Posture 32:348, doi:10.1016/j.gaitpost.2010.06.004:
      stride length and time persistent, stride speed anti-persistent).  The process restarts
      at 0 after a fall.  The draws' amplitude components are consumed but unused, so the
      streams stay those of ``white``;
    * ``white``: the first version, each cycle an independent draw of period and amplitude.
      Measured on the oracle's impedance (10 test people, 200 cycles each): 44 falls, and the
      stride before a fall was slow and short (period z +0.78, amplitude z -0.55 on average),
      a drop of stride speed that people do not walk."""

    def __init__(self, walker: ContinuousSimulator, stride: StrideDraw | None,
                 rng: np.random.Generator, *, speed_drift_per_100_cycles: float = 0.0,
                 base_pace: GaitVariation = NOMINAL_GAIT, stride_model: str = "persistent",
                 restart_on_full_reset: bool = False) -> None:
        if stride_model not in STRIDE_MODELS:
            raise ValueError(f"stride model {stride_model!r} is not one of {', '.join(STRIDE_MODELS)}")
        super().__init__(walker)
        self._stride = stride
        self._rng = rng
        self._model = stride_model
        self._x = 0.0  #: the persistent model's stride-time deviation
        self._drift = float(speed_drift_per_100_cycles)
        self._base = base_pace
        self.seconds: list[float] = []  #: per cycle walked (a fallen cycle: one hip period)
        self.update_seconds: list[float] = []  #: per walk (one update of a session)
        self.paces: list[GaitVariation] = []
        #: a safety reset of all four phases restarts the walk from standing at the next walk
        self._restart_on_full_reset = restart_on_full_reset
        self._restart_pending = False
        self.restarts = 0  #: walks restarted from standing by a full reset (falls not counted)

    @property
    def falls(self) -> int:
        return self._walker.falls

    def notify_safety_reset(self, phases: NDArray[np.bool_]) -> None:
        """:class:`~kneetune.sim.simulator.HearsResets`: with ``restart_on_full_reset``, a reset of
        all four phases restarts the walk from standing before the reset impedance is walked."""
        if self._restart_on_full_reset and bool(np.all(phases)):
            self._restart_pending = True

    def pace(self) -> GaitVariation:
        """The next cycle's hip drive: the session's drift and, with variability, a fresh draw.

        A walk that restarts from standing (the first, and the one after a fall) starts with the
        person's mean gait (the walker's start state for it is computed once and reused)."""
        cycles = len(self.seconds)
        drift = float(np.clip(self._drift * cycles / 100.0, -MAX_DRIFT, MAX_DRIFT))
        period = self._base.period_scale * (1.0 + drift)
        if self._stride is None or self._walker.state is None:
            self._x = 0.0
            return dataclasses.replace(self._base, period_scale=period, phase_shift=0.0)
        v = self._stride(self._rng)
        if self._model == "persistent":
            r = STRIDE_LAG1
            self._x = r * self._x + math.sqrt(1.0 - r * r) * (v.period_scale - 1.0)
            v = GaitVariation(period_scale=1.0 + self._x, amplitude_scale=1.0 + self._x)
        return GaitVariation(
            amplitude_scale=self._base.amplitude_scale * v.amplitude_scale,
            period_scale=period * v.period_scale,
            phase_shift=0.0,
            offset_rad=self._base.offset_rad + v.offset_rad,
            speed_scale=self._base.speed_scale * v.speed_scale,
        )

    def walk(self, impedance: Impedance, *, cycles: int = 1, mode: EvaluationMode = EvaluationMode.CONTINUOUS,
             variation: GaitVariation | None = None, keep_traces: bool = False) -> WalkResult:
        if variation is not None:
            raise ValueError("a clinic walker draws its own stride variation")
        out: list[WalkResult] = []
        n0 = len(self.seconds)
        if self._restart_pending:
            self._restart_pending = False
            if self._walker.state is not None:  # (after a fall the walk restarts anyway)
                self.restarts += 1
            self._walker.restart()
        for _ in range(cycles):
            pace = self.pace()
            self.paces.append(pace)
            self._walker.set_pace(pace)
            res = self._walker.walk(impedance, cycles=1, mode=mode, keep_traces=keep_traces)
            out.append(res)
            if res.fell:
                self.seconds.append(self.subject.hip.period_s * pace.period_scale)
                break
            self.seconds.append(float(sum(c.prosthetic.duration_s for c in res.cycles)))
        self.update_seconds.append(float(sum(self.seconds[n0:])))
        if len(out) == 1:
            return out[0]
        last = out[-1]
        return dataclasses.replace(
            last, cycles=tuple(c for r in out for c in r.cycles), wall_s=sum(r.wall_s for r in out),
            traces=tuple(t for r in out for t in r.traces))


@dataclass(frozen=True)
class SessionCase:
    """What one session of one person is built from (the clinic case's parts this layer needs)."""

    person_id: str
    subject: Subject
    start: Impedance
    problem: TuningProblem
    """The person's tuning problem: the scored target (the nearest reachable features of the
    requested one), its duration definition, the admissible range and the action step."""
    target_profile_rad: Array | None
    """The requested target's 101-point knee profile (None: not known; the RMS is then not reported)."""
    stride: StrideDraw | None
    """The person's stride-to-stride variation of the hip drive, one draw per cycle (None: none)."""
    oracle_rms_deg: float | None = None
    """The oracle's whole-profile RMS error to the target profile [deg]."""
    pace: GaitVariation = NOMINAL_GAIT
    """The person's mean hip drive (speed, asymmetry are the subject's own)."""
    oracle: Impedance | None = None
    """The oracle's impedance (the ``oracle-hold`` reference row walks it untouched)."""


#: how far past the start's own errors a phase may go before it is reset [safety-box units]
SAFETY_MARGIN = 0.25
#: cycles walked (continuously, from standing, with the person's stride variation) to measure the
#: start's errors, and the first of them measured (the earlier ones settle from standing)
START_PROBE_CYCLES, START_PROBE_FIRST = 10, 2


@dataclass(frozen=True)
class ClinicProblem(TuningProblem):
    """A tuning problem whose safety test starts from where the session starts.

    The papers' safety box is centred on the target (FPI, dHDP Table II), and a phase that
    leaves it is reset to the initial impedance.  Their starts are drawn near the target, so the
    start is always inside.  A clinic's factory start far from a normative target is often at or
    beyond that box (measured: late-swing peak errors of -0.84 to -0.99 box units for 10 of 10
    people), and there the rule loops: the reset impedance violates again, and a session spent
    178-195 of its 200 cycles in resets.  Here a phase is reset when its error leaves the box
    widened, per phase and component, to ``|start error| + SAFETY_MARGIN`` (the largest over the
    start's cycles with the person's stride variation, :func:`start_safety_limit`): when it is
    worse than both the papers' bound and the gait the person walked in on.  The state the tuners see is
    scaled as always (by the papers' box)."""

    safety_limit: Array | None = field(default=None, repr=False)
    """(4, 2) largest |scaled state| per phase and component (None: 1, the papers' box)."""

    def safety_box(self) -> Array:
        return super().safety_box() if self.safety_limit is None else np.asarray(self.safety_limit, dtype=float)


def start_safety_limit(problem: TuningProblem, walker: ContinuousSimulator, start: Impedance,
                       stride: StrideDraw | None = None, rng: np.random.Generator | None = None,
                       stride_model: str = "persistent") -> Array | None:
    """(4, 2) safety limits of :class:`ClinicProblem` from the start's errors: the largest
    |scaled state| of cycles :data:`START_PROBE_FIRST` on of :data:`START_PROBE_CYCLES` continuous
    cycles from standing, each with its own draw of the person's stride variation (``stride``,
    from ``rng``; None: the mean gait), plus :data:`SAFETY_MARGIN` (None if the start does not
    walk them: the papers' box).

    The reset rule sends a phase back to the start, "known to be safe": the box must contain the
    start's gait as the person walks it.  Measured on the mean gait alone (the first version: the
    mean of 2 noise-free cycles), the start's own stride-to-stride spread left the box, and 92 %
    of Newton's safety resets (2989 of 3240, 30 test people, normative target) came right after a
    reset: the reset impedance violating again, up to 191 cycles in a row."""
    sim = walker if stride is None else ClinicWalker(walker, stride, rng or np.random.default_rng(0),
                                                     stride_model=stride_model)
    res = sim.walk(start, cycles=START_PROBE_CYCLES)
    walker.restart()
    if res.fell or len(res.cycles) < START_PROBE_CYCLES:
        return None
    xs = [problem.scale_state(*problem.errors_of(c.prosthetic)) for c in res.cycles[START_PROBE_FIRST:]]
    return np.asarray(np.maximum(1.0, np.max(np.abs(xs), axis=0) + SAFETY_MARGIN), dtype=float)


def session_problem(cfg: ExperimentConfig, case: SessionCase, safety_limit: Array | None = None) -> ClinicProblem:
    """The case's tuning problem with the stage-cost weights of the tuner's paper."""
    r_x, r_u = cfg.stage_cost_weights()
    base = dataclasses.replace(case.problem, stage_cost=StageCost(r_x, r_u))
    fields_ = {f.name: getattr(base, f.name) for f in dataclasses.fields(TuningProblem)}
    return ClinicProblem(**fields_, safety_limit=safety_limit)


class HoldTuner:
    """The ``oracle-hold`` reference: commands nothing, so the session walks its start (the
    oracle's impedance) throughout: what the person's own variability allows at the best impedance."""

    name = "oracle-hold"

    def act(self, states: Array, rng: np.random.Generator) -> Array:
        del states, rng
        return np.zeros((4, 3))

    def observe(self, states: Array, actions: Array, costs: Array, next_states: Array) -> None:
        del states, actions, costs, next_states

    def notify_reset(self, phases: NDArray[np.bool_]) -> None:
        del phases

    def stats(self) -> dict[str, Any]:
        return {}


WalkerFactory = Callable[..., ContinuousSimulator]
"""``factory(subject, episodic=..., pace=...) -> ContinuousSimulator`` (picklable)."""


@dataclass
class SessionOutcome:
    record: TrialRecord
    seconds: list[float]
    metrics: dict[str, Any]


def session_streams(seed: int, tuner: str, person_id: str) -> list[np.random.SeedSequence]:
    """[tuner, exploration, noise, stride] streams of one (tuner, person) session: the same
    person walks the same strides and noise with every tuner (paired comparison)."""
    key = [int(b) for b in person_id.encode()]
    person = np.random.SeedSequence(seed, spawn_key=(31, *key))
    stride, noise = person.spawn(2)
    tkey = [int(b) for b in tuner.encode()]
    tuner_ss, act = np.random.SeedSequence(seed, spawn_key=(37, *key, 0, *tkey)).spawn(2)
    return [tuner_ss, act, noise, stride]


def run_session(cfg: ExperimentConfig, spec: TunerSpec[Any] | None, case: SessionCase, conditions: WalkingConditions,
                factory: WalkerFactory, *, seed: int, row: str, settings: Any = None,
                reference: Callable[[], Simulator | None] | None = None,
                cache: dict[str, Any] | None = None) -> SessionOutcome:
    """One session of ``row`` (a tuner, with ``settings``; ``spec`` None: the ``oracle-hold``
    reference from the case's oracle impedance) on ``case``; nothing is written."""
    s_tuner, s_act, s_noise, s_stride = session_streams(seed, row, case.person_id)
    protocol = conditions.protocol()
    cfg = dataclasses.replace(cfg, noise=conditions.noise, protocol=protocol)
    walker = factory(case.subject, episodic=conditions.walking == "episodic", pace=case.pace)
    sim = ClinicWalker(walker, case.stride if conditions.stride_variability else None,
                       np.random.default_rng(s_stride),
                       speed_drift_per_100_cycles=conditions.speed_drift_per_100_cycles, base_pace=case.pace,
                       stride_model=conditions.stride_model,
                       restart_on_full_reset=conditions.restart_on_full_reset)
    case = dataclasses.replace(case, problem=dataclasses.replace(
        case.problem, bounds=conditions.bounds(case.problem.bounds)))
    start = case.start
    hold = spec is None
    if hold:
        if case.oracle is None:
            raise ValueError(f"{case.person_id} has no oracle impedance to hold")
        start = case.oracle
    try:
        stride = case.stride if conditions.stride_variability else None
        key = [int(b) for b in case.person_id.encode()]
        probe = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(41, *key)))  # the same for every row
        limit = (start_safety_limit(case.problem, walker, start, stride, probe, conditions.stride_model)
                 if conditions.safety_from_start else None)
        problem = session_problem(cfg, case, limit)
        falls0 = walker.falls  # the start's probe is not part of the session
        tuner, env = build_trial(TrialContext(cfg, spec, sim, problem, start, s_tuner, settings=settings,
                                              reference=reference, cache=cache,
                                              tuner=HoldTuner() if hold else None))
        rec = run_trial(env, tuner, start, np.random.default_rng(s_act), noise_seed=s_noise)
    finally:
        walker.close()
    metrics = session_metrics(rec, sim.update_seconds, protocol, case.target_profile_rad)
    metrics["oracle_rms_deg"] = case.oracle_rms_deg
    metrics["walker_falls"] = sim.falls - falls0
    metrics["walk_restarts"] = sim.restarts
    metrics["safety_limit"] = None if limit is None else limit.tolist()
    return SessionOutcome(rec, list(sim.update_seconds), metrics)


def session_metrics(rec: TrialRecord, seconds: list[float], protocol: ProtocolConfig,
                    target_profile_rad: Array | None) -> dict[str, Any]:
    """The per-session metrics (see the module docstring) of a finished record.

    ``seconds``: walking time of each update (one per update, as the walker recorded them)."""
    window, required = protocol.success_window, protocol.success_required
    held = held_at_end(rec.phase_inside, window, required)
    crit = criteria_cycles(rec.phase_inside, rec.cycle, window, required)
    authors = crit[SuccessCriterion.PHASE.value]
    cycles: int | None = None
    secs: float | None = None
    updates: int | None = None
    if held:
        cycles = crit[SuccessCriterion.HELD.value]
        if cycles is not None:
            k = rec.cycle.index(cycles) + 1
            updates = k
            secs = float(sum(seconds[:k])) if len(seconds) >= k else None
    outside = sum(protocol.cycles_per_update for ok in rec.inside if not ok)
    final_inside = [bool(v) for v in rec.phase_inside[-1]] if rec.phase_inside else None
    return {
        "success": bool(held),
        "success_authors": authors is not None,
        "cycles_to_success_authors": authors,
        "authors_end_outside": authors is not None and not all(final_inside or [False]),
        "cycles_to_success": cycles,
        "updates_to_success": updates,
        "seconds_to_success": secs,
        "falls": int(rec.falls),
        "safety_resets": int(rec.resets - rec.falls),
        "outside_tolerance_cycles": int(outside),
        "cycles_walked": int(rec.cycles_run),
        "seconds_walked": float(sum(seconds)),
        "final_inside": final_inside,
        "rms_final_deg": None if rec.final_profile_rad is None or target_profile_rad is None
        else profile_rms_deg(rec.final_profile_rad, target_profile_rad),
        "tuner_failures": int(rec.tuner_failures),
        "final_impedance": None if rec.final_impedance is None else rec.final_impedance.to_vector().tolist(),
    }


__all__ = ["MAX_DRIFT", "SAFETY_MARGIN", "STRIDE_LAG1", "STRIDE_MODELS", "WALKING_MODES", "ClinicProblem",
           "ClinicWalker", "HoldTuner", "SessionCase", "SessionOutcome", "StrideDraw", "WalkerFactory",
           "WalkingConditions",
           "run_session", "session_metrics", "session_problem", "session_streams", "start_safety_limit"]
