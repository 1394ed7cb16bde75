"""Trial protocol on the fake simulator: resets, success criteria, noise, seeding, range invariant."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kneetune.experiment.trial import run_trial
from kneetune.impedance import Impedance
from kneetune.task.env import TuningEnv
from kneetune.task.initial import InitialConfig, draw_initial
from kneetune.task.noise import noise_preset
from kneetune.task.problem import Bounds, TuningProblem
from kneetune.task.protocol import EVENT_FALL, EVENT_SAFETY, ProtocolConfig
from kneetune.task.targets import reachable_target
from kneetune.tuners.base import PerPhaseTuner
from tests.tuning.fakes import FakeSimulator


class ConstantLearner:
    """Always the same action; counts resets."""

    def __init__(self, action: np.ndarray) -> None:
        self.action = np.asarray(action, dtype=float)
        self.resets = 0
        self.observed = 0

    def act(self, state: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        return self.action.copy()

    def observe(self, state: np.ndarray, action: np.ndarray, cost: float, next_state: np.ndarray) -> None:
        self.observed += 1

    def notify_reset(self) -> None:
        self.resets += 1

    def stats(self) -> dict[str, int]:
        return {"resets_seen": self.resets}


def constant_tuner(action: tuple[float, float, float], phase: int | None = None) -> PerPhaseTuner:
    learners = []
    for m in range(4):
        a = np.asarray(action) if phase is None or m == phase else np.zeros(3)
        learners.append(ConstantLearner(a))
    return PerPhaseTuner("constant", learners)


def _setup(**sim_kw: float) -> tuple[FakeSimulator, TuningProblem]:
    sim = FakeSimulator(**sim_kw)
    problem = TuningProblem(reachable_target(sim), sim.subject.impedance_range)
    return sim, problem


def _trial(
    sim: FakeSimulator,
    problem: TuningProblem,
    tuner: PerPhaseTuner,
    initial: Impedance,
    protocol: ProtocolConfig,
    noise: str = "none",
    noise_seed: int = 0,
):
    env = TuningEnv(sim, problem, protocol, noise_preset(noise))
    return run_trial(env, tuner, initial, np.random.default_rng(0), noise_seed=noise_seed)


def _offset(sim: FakeSimulator, phase_theta: dict[int, float]) -> Impedance:
    a = sim.subject.nominal_impedance.to_array()
    for m, d in phase_theta.items():
        a[m, 2] += d
    return Impedance.from_array(a)


def test_a_violation_resets_only_the_violating_phase() -> None:
    sim, problem = _setup()
    initial = _offset(sim, {0: 0.01})
    tuner = constant_tuner((0.0, 0.0, 1.0), phase=2)  # walk theta_e of SWF away, forever
    rec = _trial(sim, problem, tuner, initial, ProtocolConfig(max_cycles=60, reset_escalation=False))
    assert rec.resets >= 2 and not rec.success
    for i, ev in enumerate(rec.event[:-1]):
        if ev == EVENT_SAFETY:
            assert rec.reset_phases[i].tolist() == [False, False, True, False]
            np.testing.assert_array_equal(rec.impedance[i + 1], initial.to_vector())  # SWF back, others unchanged
    assert rec.phase_resets.tolist() == [0, 0, rec.resets, 0]
    assert tuner.learners[2].resets == rec.resets  # type: ignore[attr-defined]
    assert tuner.learners[0].resets == 0  # type: ignore[attr-defined]


class DriftSim(FakeSimulator):
    """The SWF peak drifts with the other phases' theta_e: resetting SWF alone does not help."""

    def features(self, impedance: Impedance, variation: object) -> tuple[np.ndarray, np.ndarray]:
        peaks, durs = super().features(impedance, variation)
        d = impedance.to_array()[0, 2] - self.subject_.nominal_impedance.to_array()[0, 2]
        peaks = peaks.copy()
        peaks[2] += 2.0 * d
        return peaks, durs


def test_a_violation_right_after_a_partial_reset_resets_all_four() -> None:
    sim = DriftSim()
    problem = TuningProblem(reachable_target(FakeSimulator()), sim.subject.impedance_range)
    tuner = constant_tuner((0.0, 0.0, 1.0), phase=0)  # STF's theta_e drives SWF's peak out
    rec = _trial(sim, problem, tuner, sim.subject.nominal_impedance, ProtocolConfig(max_cycles=80))
    partial = [i for i, r in enumerate(rec.reset_phases) if r.any() and not r.all()]
    assert partial, "the first violation resets SWF only"
    i = partial[0]
    assert rec.reset_phases[i + 1].all()  # still violating: everything is reset
    np.testing.assert_array_equal(rec.impedance[i + 2], sim.subject.nominal_impedance.to_vector())


def test_reset_all_rule_resets_every_phase() -> None:
    sim, problem = _setup()
    tuner = constant_tuner((0.0, 0.0, 1.0), phase=2)
    rec = _trial(sim, problem, tuner, _offset(sim, {0: 0.01}), ProtocolConfig(max_cycles=40, reset="all"))
    assert rec.resets >= 1
    assert all(r.all() for r, e in zip(rec.reset_phases, rec.event, strict=True) if e == EVENT_SAFETY)


def test_a_fall_is_a_counted_reset_of_all_phases() -> None:
    sim, problem = _setup(fall_peak_rad=0.1)  # falls before the safety bound of SWF
    tuner = constant_tuner((0.0, 0.0, 1.0), phase=2)
    rec = _trial(sim, problem, tuner, sim.subject.nominal_impedance, ProtocolConfig(max_cycles=40))
    falls = [i for i, e in enumerate(rec.event) if e == EVENT_FALL]
    assert rec.falls >= 1 and falls
    assert all(rec.reset_phases[i].all() for i in falls)
    assert rec.resets >= rec.falls


class ListeningSim(FakeSimulator):
    """Records the safety resets the environment announces (``HearsResets``) and when they came."""

    def __init__(self, **kw: float) -> None:
        super().__init__(**kw)
        self.heard: list[tuple[int, list[bool]]] = []
        self.walks = 0

    def walk(self, impedance: Impedance, **kw: object):  # type: ignore[no-untyped-def]
        self.walks += 1
        return super().walk(impedance, **kw)  # type: ignore[arg-type]

    def notify_safety_reset(self, phases: np.ndarray) -> None:
        self.heard.append((self.walks, np.asarray(phases, dtype=bool).tolist()))


def test_the_simulator_hears_every_safety_reset_before_the_reset_impedance_is_walked() -> None:
    sim = ListeningSim()
    problem = TuningProblem(reachable_target(FakeSimulator()), sim.subject.impedance_range)
    tuner = constant_tuner((0.0, 0.0, 1.0), phase=2)  # SWF's theta_e out of its box, again and again
    rec = _trial(sim, problem, tuner, _offset(sim, {0: 0.01}), ProtocolConfig(max_cycles=60, reset_escalation=False))
    resets = [r.tolist() for r, e in zip(rec.reset_phases, rec.event, strict=True) if e == EVENT_SAFETY]
    assert len(resets) >= 2
    assert [h for _, h in sim.heard] == resets == [[False, False, True, False]] * len(resets)
    safety_updates = [i + 1 for i, e in enumerate(rec.event) if e == EVENT_SAFETY]  # 1-based walks
    assert [w for w, _ in sim.heard] == safety_updates  # heard after the violating walk, before the next


def test_a_fall_is_not_announced_as_a_safety_reset() -> None:
    sim = ListeningSim(fall_peak_rad=0.1)
    problem = TuningProblem(reachable_target(FakeSimulator()), sim.subject.impedance_range)
    rec = _trial(sim, problem, constant_tuner((0.0, 0.0, 1.0), phase=2), sim.subject.nominal_impedance,
                 ProtocolConfig(max_cycles=40))
    assert rec.falls >= 1
    assert len(sim.heard) == sum(e == EVENT_SAFETY for e in rec.event)


def test_nothing_outside_the_admissible_range_is_walked() -> None:
    sim, problem = _setup(fall_peak_rad=10.0)
    tuner = constant_tuner((1.0, -1.0, 0.0))  # K up, B down until the range clips them
    box = problem.impedance_range
    # a huge safety bound so that the clip, not a reset, stops the walk
    problem = TuningProblem(problem.target, box, Bounds(safety_peak_rad=(9.0, 9.0, 9.0, 9.0), safety_duration_frac=9.0))
    _trial(sim, problem, tuner, sim.subject.nominal_impedance, ProtocolConfig(max_cycles=80))
    lo, hi = box.low(), box.high()
    for imp in sim.calls:
        a = imp.to_array()
        assert np.all(a >= lo) and np.all(a <= hi)
    assert np.isclose(sim.calls[-1].to_array()[0, 0], hi[0, 0])  # K reached its upper limit
    assert np.isclose(sim.calls[-1].to_array()[0, 1], lo[0, 1])


class ScriptedSim(FakeSimulator):
    """Each phase's peak set by a script of inside/outside flags (one row per walk)."""

    def __init__(self, script: list[list[bool]] | list[bool]) -> None:
        super().__init__()
        self.script = [row if isinstance(row, list) else [row] * 4 for row in script]
        self.k = 0

    def features(self, impedance: Impedance, variation: object) -> tuple[np.ndarray, np.ndarray]:
        peaks, durs = super().features(self.subject_.nominal_impedance, None)
        row = self.script[min(self.k, len(self.script) - 1)]
        self.k += 1
        return peaks + np.where(row, 0.0, 0.05), durs


def _scripted(script: list, **protocol: object):
    sim = ScriptedSim(script)
    problem = TuningProblem(reachable_target(FakeSimulator()), sim.subject.impedance_range)
    return _trial(sim, problem, constant_tuner((0.0, 0.0, 0.0)), sim.subject.nominal_impedance,
                  ProtocolConfig(**protocol))  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("window", "required", "script", "expected"),
    [
        (10, 10, [True] * 20, 10),
        (10, 10, [False] * 3 + [True] * 20, 13),
        (10, 10, [True] * 9 + [False] + [True] * 20, 20),
        (10, 8, [True] * 9 + [False] + [True] * 20, 10),
        (10, 8, [True, False] * 5 + [True] * 20, 16),
    ],
)
def test_success_window(window: int, required: int, script: list[bool], expected: int) -> None:
    rec = _scripted(script, success_window=window, success_required=required)
    assert rec.success
    assert rec.tuning_cycles == expected


def _staggered() -> list[list[bool]]:
    """STF and STE inside from the start, SWF from update 6, SWE from update 11; then STF
    leaves for good at update 14."""
    rows = []
    for k in range(40):
        rows.append([k < 14, True, k >= 5, k >= 10])
    return rows


def test_phase_criterion_converges_phases_one_by_one() -> None:
    rec = _scripted(_staggered(), success_window=10, success_required=8, success_criterion="phase")
    # a window is judged once full: STF, STE at 10; SWF (inside from update 6) at 13; SWE (from 11) at 18
    assert rec.phase_converged_cycle == [10, 10, 13, 18]
    assert rec.success and rec.tuning_cycles == 18  # STF left at 14 but had converged


def test_simultaneous_and_joint_criteria_need_the_phases_together() -> None:
    sim_rec = _scripted(_staggered(), success_window=10, success_required=8, success_criterion="simultaneous")
    assert not sim_rec.success  # by the time SWE's window is full, STF's is not
    joint = _scripted([[True] * 4] * 3 + [[True, False, True, True]] + [[True] * 4] * 20,
                      success_window=10, success_required=10, success_criterion="joint")
    assert joint.tuning_cycles == 14


def test_no_success_within_max_cycles() -> None:
    rec = _scripted([False] * 1000, max_cycles=50)
    assert not rec.success and rec.tuning_cycles is None and rec.cycles_run == 50


def test_cycles_per_update_counts_gait_cycles() -> None:
    rec = _scripted([True] * 100, cycles_per_update=3, success_required=10)
    assert rec.tuning_cycles == 30


def test_inside_action_scale_holds_phases_inside_their_tolerance() -> None:
    sim, problem = _setup()
    initial = _offset(sim, {2: 0.08})  # only SWF starts outside
    tuner = constant_tuner((0.0, 0.0, -0.3))
    rec = _trial(sim, problem, tuner, initial, ProtocolConfig(max_cycles=4, inside_action_scale=0.0))
    acts = np.array([a for a in rec.action if np.all(np.isfinite(a))])
    assert np.all(acts[:, [0, 1, 3], :] == 0.0)  # phases inside: held
    assert np.all(acts[:, 2, 2] == -0.3)


class NanLearner(ConstantLearner):
    def act(self, state: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        return np.array([math.nan, 0.0, 0.5])


def test_a_non_finite_action_holds_the_impedance_and_is_counted() -> None:
    sim, problem = _setup()
    learners = [ConstantLearner(np.zeros(3)) for _ in range(4)]
    learners[1] = NanLearner(np.zeros(3))
    initial = _offset(sim, {0: 0.02})
    rec = _trial(sim, problem, PerPhaseTuner("nan", learners), initial, ProtocolConfig(max_cycles=6))
    assert rec.tuner_failures == 5 and rec.cycles_run == 6  # the run went on
    for imp in rec.impedance:
        np.testing.assert_array_equal(imp, initial.to_vector())  # STE held, the rest act 0


def test_sensor_noise_is_uniform_within_the_fraction_of_tolerance() -> None:
    sim, problem = _setup()
    initial = _offset(sim, {0: 0.02, 1: 0.02, 2: 0.02, 3: 0.02})
    rec = _trial(sim, problem, constant_tuner((0.0, 0.0, 0.0)), initial, ProtocolConfig(max_cycles=40),
                 "sensor10", 1)
    true = np.array(
        [problem.scale_state(p, d) for p, d in zip(rec.peak_error_rad, rec.duration_error_frac, strict=True)]
    )
    diff = np.array(rec.state) - true
    tol = problem.tolerance()
    assert np.all(np.abs(diff) <= 0.10 * tol + 1e-12)
    assert np.abs(diff).max() > 0.05 * tol.min()  # noise is really there


def test_actuator_noise_perturbs_the_applied_step() -> None:
    sim, problem = _setup()
    initial = _offset(sim, {0: 0.03, 1: 0.03, 2: 0.03, 3: 0.03})
    rec = _trial(sim, problem, constant_tuner((0.0, 0.0, 0.0)), initial, ProtocolConfig(max_cycles=20),
                 "actuator10", 1)
    steps = np.diff(np.array(rec.impedance), axis=0).reshape(-1, 4, 3) / problem.max_step()
    assert np.all(np.abs(steps) <= 0.10 + 1e-9)
    assert np.abs(steps).max() > 0.05


def test_human_variability_is_seeded_and_per_cycle() -> None:
    def run(seed: int) -> tuple[list[object], list[np.ndarray]]:
        sim, problem = _setup()
        rec = _trial(sim, problem, constant_tuner((0.0, 0.0, 0.0)), sim.subject.nominal_impedance,
                     ProtocolConfig(max_cycles=15), "human", seed)
        return sim.variations, rec.peak_error_rad

    v1, p1 = run(5)
    v2, p2 = run(5)
    v3, _ = run(6)
    assert v1 == v2 and v1 != v3
    assert len(set(v1)) == len(v1)  # a fresh variation every cycle
    np.testing.assert_array_equal(np.array(p1), np.array(p2))


@pytest.mark.parametrize("rule", ["relative", "range"])
def test_initial_draw_is_seeded_and_feasible(rule: str) -> None:
    sim, problem = _setup()
    if rule == "range":
        # the whole range, and a safety box tight enough that the rule rejects candidates
        cfg = InitialConfig(rule=rule, spread=1.0)
        problem = TuningProblem(problem.target, problem.impedance_range, Bounds(safety_peak_rad=(0.08,) * 4))
    else:
        cfg = InitialConfig(rule=rule, spread=0.1, accept_duration_frac=0.005)  # tight enough to reject
    a = draw_initial(sim, problem, np.random.default_rng(3), cfg)
    b = draw_initial(sim, problem, np.random.default_rng(3), cfg)
    c = draw_initial(sim, problem, np.random.default_rng(4), cfg)
    assert a.impedance == b.impedance and a.impedance != c.impedance
    states = problem.scale_state(*problem.errors_of(a.features))
    assert not problem.inside_tolerance(states).all()
    problem.impedance_range.validate(a.impedance)
    if rule == "range":
        assert problem.inside_safety(states).all()
    else:
        ratio = a.impedance.to_array() / sim.subject.nominal_impedance.to_array()
        assert np.all(np.abs(ratio - 1.0) <= 0.1 + 1e-12)
        peaks, durs = problem.features_of(a.features)
        assert np.all(np.degrees(np.abs(peaks - problem.target.peaks())) <= np.array(cfg.accept_peak_deg))
        dd = np.abs(durs - problem.target.durations()) / problem.target.cycle_duration_s()
        assert np.all(dd <= cfg.accept_duration_frac)
    assert a.attempts > 1  # candidates were rejected: the checks above are not vacuous


def test_rms_errors_of_a_record() -> None:
    sim, problem = _setup()
    initial = _offset(sim, {0: 0.02, 1: 0.02, 2: 0.02, 3: 0.02})
    rec = _trial(sim, problem, constant_tuner((0.0, 0.0, -0.5)), initial, ProtocolConfig(max_cycles=2))
    p0, _ = rec.rms_errors("initial")
    p1, _ = rec.rms_errors("final")
    assert math.isfinite(p0) and p1 < p0


class RecordingLearner(ConstantLearner):
    def __init__(self, action: np.ndarray) -> None:
        super().__init__(action)
        self.next_states: list[np.ndarray] = []

    def observe(self, state: np.ndarray, action: np.ndarray, cost: float, next_state: np.ndarray) -> None:
        self.next_states.append(np.asarray(next_state))


def test_next_states_given_to_the_tuner_are_saturated_at_the_safety_box() -> None:
    sim, problem = _setup()
    learners = [RecordingLearner(np.zeros(3)) for _ in range(4)]
    learners[2] = RecordingLearner(np.array([0.0, 0.0, 1.0]))
    tuner = PerPhaseTuner("rec", learners)
    tight = TuningProblem(problem.target, problem.impedance_range, Bounds(safety_peak_rad=(0.184, 0.131, 0.03, 0.105)))
    rec = _trial(sim, tight, tuner, _offset(sim, {0: 0.02}), ProtocolConfig(max_cycles=30, saturate_states=True))
    assert rec.resets >= 1
    assert max(np.abs(np.array(rec.state)[:, 2, 0])) > 1.0  # the record keeps the measured state
    seen = np.array(learners[2].next_states)
    assert np.all(np.abs(seen) <= 1.0)


def test_duration_errors_are_fractions_of_the_cycle_by_default() -> None:
    sim, problem = _setup()
    per_phase = TuningProblem(problem.target, problem.impedance_range, Bounds(duration_reference="phase"))
    durs = problem.target.durations() + 0.01
    _, dd_cycle = problem.errors(problem.target.peaks(), durs)
    _, dd_phase = per_phase.errors(problem.target.peaks(), durs)
    np.testing.assert_allclose(dd_cycle, 0.01 / problem.target.cycle_duration_s())
    np.testing.assert_allclose(dd_phase, 0.01 / problem.target.durations())


def test_oracle_reference_tunes_the_fake_walker() -> None:
    from kneetune.tuners.oracle import measure_jacobians, oracle_tuner

    sim, problem = _setup()
    jac = measure_jacobians(sim, problem)
    own, cross = jac.own_to_cross()
    assert own > cross > 0
    initial = _offset(sim, {0: 0.03, 1: 0.03, 2: 0.03, 3: 0.03})
    rec = _trial(sim, problem, oracle_tuner(jac, problem), initial, ProtocolConfig(max_cycles=100))
    assert rec.success and rec.resets == 0
