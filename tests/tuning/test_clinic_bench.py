"""The clinic benchmark: a short real run of the command, resume, falls, the two success rules, bad input."""

from __future__ import annotations

import json
import math
import typing
from pathlib import Path

import numpy as np
import pytest

from kneetune.experiment.clinic_bench import (
    CONDITIONS,
    EXECUTORS,
    PRIOR_ROW,
    SPLITS,
    STARTS,
    TARGETS,
    ClinicBenchConfig,
    all_rows,
    ensure_prior,
    parse_rows,
)
from kneetune.experiment.clinic_session import (
    WALKING_MODES,
    SessionCase,
    WalkingConditions,
    run_session,
    session_metrics,
)
from kneetune.experiment.config import ExperimentConfig
from kneetune.features import GaitCycle
from kneetune.impedance import Impedance
from kneetune.sim.continuous import make_continuous_simulator
from kneetune.subjects import Subject, make_subject
from kneetune.subjects.population import DEFAULT_SEEDS
from kneetune.task.noise import NOISE_PRESETS
from kneetune.task.problem import ActionStep, TuningProblem
from kneetune.task.protocol import EVENT_FALL, ProtocolConfig, TrialRecord
from kneetune.task.targets import Target
from kneetune.tuners import registry
from tests.cli.harness import assert_one_line_usage_error, invoke, snapshot

ROW_KEYS = {"tuner", "people", "success_rate", "success_ci95", "success_without_fall_rate", "cycles_mean",
            "cycles_ci95", "cycles_median", "seconds_mean", "falls_per_100", "outside_tolerance_cycles_mean",
            "rms_final_deg_mean", "rms_oracle_deg_mean"}
TOP_KEYS = {"population", "split", "start", "target", "walking", "rows", "per_person", "figures"}


def test_cli_choices_are_the_library_lists() -> None:
    from kneetune.cli import bench_clinic as cli

    assert typing.get_args(cli.SplitName) == SPLITS
    assert typing.get_args(cli.StartName) == STARTS
    assert typing.get_args(cli.TargetName) == TARGETS
    assert typing.get_args(cli.ConditionsName) == CONDITIONS
    assert typing.get_args(cli.WalkingName) == WALKING_MODES
    assert typing.get_args(cli.ExecutorName) == EXECUTORS
    assert typing.get_args(cli.SessionNoise) == tuple(n for n in NOISE_PRESETS if n != "human")
    from kneetune.experiment.clinic_session import STRIDE_MODELS

    assert typing.get_args(cli.StrideModelName) == STRIDE_MODELS
    from kneetune.subjects.population import BASE_PRESETS

    assert typing.get_args(cli.BaseName) == BASE_PRESETS


def test_the_command_line_names_the_protocol_the_stride_model_and_the_base() -> None:
    from kneetune.bench.clinic import command_line

    default = command_line(ClinicBenchConfig(rows=("newton",)), 2)
    assert "--update pice-human" in default and "--stride-model" not in default and "--base" not in default
    other = command_line(ClinicBenchConfig(rows=("newton",), base="adult-compass", walking=WalkingConditions(
        update_protocol="cycle", stride_model="white")), 2)
    assert "--update cycle" in other and "--stride-model white" in other and "--base adult-compass" in other
    assert ClinicBenchConfig().base == "adult"  # the footed adult is the benchmark's walker


def test_the_newton_rows_take_the_benchmarks_newton_options() -> None:
    from kneetune.bench.clinic import command_line
    from kneetune.experiment.clinic_bench import NewtonOptions, row_settings

    cfg = ClinicBenchConfig(rows=("newton",), newton_fall_memory=0.6, newton_full_step=False, newton_caution=0.45)
    opts = NewtonOptions.of(cfg)
    for row, prior in (("newton", None), ("newton+prior", "p.json")):
        _, settings = row_settings(row, prior, opts)
        assert settings.fall_memory == 0.6 and settings.full_boundary_step is False and settings.caution == 0.45
        assert settings.prior_file == prior
    line = command_line(cfg, 2)
    assert "--newton-fall-memory 0.6" in line and "--newton-caution 0.45" in line
    default = ClinicBenchConfig()
    assert "--newton-fall-memory" not in command_line(default, 2) and "newton-full-step" not in command_line(default, 2)
    with pytest.raises(ValueError, match="--newton-fall-memory"):
        ClinicBenchConfig(newton_fall_memory=1.5)
    with pytest.raises(ValueError, match=r"--newton-caution inf must be in \[0, 100\]"):
        ClinicBenchConfig(newton_caution=math.inf)


def test_every_registered_tuner_is_a_row_and_the_oracle_is_not() -> None:
    rows = all_rows()
    for name in registry.names():
        assert (name in rows) == (not registry.get(name).reference), name
    assert PRIOR_ROW in rows and rows.index(PRIOR_ROW) == rows.index("newton") + 1
    assert parse_rows("newton, cmaes,newton") == ("newton", "cmaes")
    with pytest.raises(ValueError, match="'oracle' is not one of"):
        parse_rows("newton,oracle")


def test_command_writes_results_and_resumes(tmp_path: Path) -> None:
    out = tmp_path / "run"
    args = ["bench", "clinic", "--population", "2", "--tuners", "newton", "--max-cycles", "16", "--out", str(out),
            "--json"]
    run = invoke(args, tmp_path)
    assert run.code == 0, run.describe()
    doc = json.loads(run.stdout)
    assert TOP_KEYS <= set(doc)
    assert doc["population"] == 2 and doc["split"] == "test" and doc["start"] == "factory"
    assert doc["walking"]["walking"] == "continuous" and doc["walking"]["noise"] == "sensor10"
    # the seed reported is the one the people were drawn with (the split's default)
    cases = json.loads((out / "cases.json").read_text())["people"]
    assert {c["drawn"]["population_seed"] for c in cases} == {doc["seed"]} == {DEFAULT_SEEDS["test"]}
    (row,) = doc["rows"]
    assert ROW_KEYS <= set(row) and row["tuner"] == "newton" and row["people"] == 2
    lo, hi = row["success_ci95"]
    assert 0.0 <= lo <= row["success_rate"] <= hi <= 1.0
    assert len(doc["per_person"]) == 2
    for p in doc["per_person"]:
        assert p["cycles_walked"] <= 16
        assert (p["cycles_to_success"] is not None) == p["success"]
    for f in doc["figures"]:
        assert Path(f).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (out / "clinic.md").read_text().startswith("# Clinic benchmark")
    assert json.loads((out / "clinic.json").read_text())["rows"] == doc["rows"]
    sessions = sorted((out / "sessions" / "newton").glob("*.json"))
    assert len(sessions) == 2
    stamps = [s.stat().st_mtime_ns for s in sessions]

    again = invoke(args, tmp_path)
    assert again.code == 0, again.describe()
    redo = json.loads(again.stdout)
    assert redo["timing"]["sessions_run"] == 0  # every (tuner, person) was done
    assert [s.stat().st_mtime_ns for s in sessions] == stamps
    assert redo["rows"] == doc["rows"] and redo["per_person"] == doc["per_person"]

    # a deleted session is the only one run again; --report-only runs nothing and reports what is done
    sessions[0].unlink()
    partial = json.loads(invoke([*args, "--report-only"], tmp_path).stdout)
    assert partial["timing"]["sessions_run"] == 0 and not sessions[0].exists()
    assert partial["rows"][0]["people"] == 1 and len(partial["per_person"]) == 1
    third = json.loads(invoke(args, tmp_path).stdout)
    assert third["timing"]["sessions_run"] == 1
    assert third["per_person"] == doc["per_person"]


def test_another_benchmark_in_the_same_directory_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "run"
    base = ["bench", "clinic", "--population", "1", "--tuners", "newton", "--max-cycles", "10", "--out", str(out)]
    assert invoke(base, tmp_path).code == 0
    before = snapshot(tmp_path)
    run = invoke([*base[:-2], "--noise", "sensor5", "--out", str(out)], tmp_path)
    assert_one_line_usage_error(run, "holds a different clinic benchmark")
    assert snapshot(tmp_path) == before


@pytest.mark.parametrize(("args", "needle"), [
    (["--population", "0"], "--population"),
    (["--population", "20000"], "--population"),
    (["--start", "yesterday"], "--start"),
    (["--target", "moon"], "--target"),
    (["--split", "validation"], "--split"),
    (["--tuners", "newton,oracle"], "'oracle' is not one of all"),
    (["--tuners", ","], "names no tuner"),
    (["--drift", "0.5"], "--drift"),
    (["--max-cycles", "5"], "--max-cycles"),
    (["--workers", "0"], "--workers"),
    (["--conditions", "lab"], "--conditions"),
    (["--base", "pogo"], "--base"),
    (["--stride-model", "pink"], "--stride-model"),
    (["--newton-fall-memory", "0.01"], "--newton-fall-memory"),
])
def test_bad_input_is_one_line_and_writes_nothing(tmp_path: Path, args: list[str], needle: str) -> None:
    before = snapshot(tmp_path)
    run = invoke(["bench", "clinic", "--out", str(tmp_path / "run"), *args], tmp_path)
    assert_one_line_usage_error(run, needle)
    assert snapshot(tmp_path) == before


def _record(inside: list[list[bool]]) -> TrialRecord:
    rec = TrialRecord()
    for i, flags in enumerate(inside):
        rec.cycle.append(i + 1)
        rec.phase_inside.append(np.array(flags))
        rec.inside.append(all(flags))
        rec.event.append("ok")
    rec.cycles_run = len(inside)
    return rec


def test_held_and_the_authors_rule_differ_on_a_constructed_history() -> None:
    protocol = ProtocolConfig(success_window=10, success_required=8)
    # each phase converges on its own (8 of 10 inside), but never all four at once at the end:
    # the authors' per-phase rule (latched) calls it a success, the held rule does not
    history = [[True, True, False, False]] * 10 + [[False, False, True, True]] * 10
    m = session_metrics(_record(history), [1.0] * 20, protocol, None)
    assert m["success_authors"] and m["cycles_to_success_authors"] == 18  # phases 3, 4: cycles 11-18 inside
    assert m["authors_end_outside"]
    assert not m["success"] and m["cycles_to_success"] is None and m["seconds_to_success"] is None
    assert m["outside_tolerance_cycles"] == 20

    # all four inside on 8 of the last 10 and on the last: both rules succeed, at cycle 10
    held = [[True] * 4] * 2 + [[False] * 4] * 2 + [[True] * 4] * 8
    m = session_metrics(_record(held), [1.1] * 12, protocol, None)
    assert m["success"] and m["success_authors"]
    assert m["cycles_to_success"] == 10 and m["seconds_to_success"] == pytest.approx(11.0)
    assert m["outside_tolerance_cycles"] == 2


def _nominal_problem(subject: Subject) -> tuple[tuple[GaitCycle, ...], TuningProblem]:
    """Three continuous cycles at the nominal and the problem whose target is the last one's features."""
    walker = make_continuous_simulator("mujoco", subject)
    cycles = walker.walk(subject.nominal_impedance, cycles=3).cycles
    walker.close()
    target = Target.from_features(cycles[-1].prosthetic, source="test")
    return cycles, TuningProblem(target, subject.impedance_range,
                                 step=ActionStep().resolve(subject.impedance_range, subject.nominal_impedance))


def test_a_fall_is_counted_and_the_walk_restarts_from_standing_at_the_initial_impedance() -> None:
    subject = make_subject("adult-compass", mass_kg=70.0, height_m=1.75)
    nominal = subject.nominal_impedance.to_array()
    hi = np.array([[r.high for r in ph] for ph in subject.impedance_range.ranges])
    # swing parameters at the top of the range: the adult falls in the third cycle (measured)
    start = Impedance.from_array(np.vstack([nominal[:2], hi[2:]]))
    cycles, problem = _nominal_problem(subject)
    case = SessionCase("p0", subject, start, problem, np.asarray(cycles[-1].prosthetic.profile_rad), None)
    # the start is outside its own safety box here: without the walk restarting on each full safety
    # reset (tested on its own below) the person walks on into the fall
    conditions = WalkingConditions(noise="none", stride_variability=False, max_cycles=12, update_protocol="cycle",
                                   restart_on_full_reset=False)
    made: list[object] = []

    def factory(subj: object, **kw: object) -> object:
        w = make_continuous_simulator("mujoco", subj, **kw)  # type: ignore[arg-type]
        made.append(w)
        return w

    out = run_session(ExperimentConfig(tuner="cmaes", subject="adult-compass"), registry.get("cmaes"), case, conditions,
                      factory, seed=0, row="cmaes")  # type: ignore[arg-type]
    rec = out.record
    assert out.metrics["falls"] == rec.falls >= 1
    assert out.metrics["walker_falls"] == rec.falls
    falls = [i for i, e in enumerate(rec.event) if e == EVENT_FALL]
    for i in falls:
        assert not np.all(np.isfinite(rec.peak_error_rad[i]))
        if i + 1 < len(rec.impedance):
            # the update after a fall walks the session's initial impedance, from the standing start
            np.testing.assert_allclose(rec.impedance[i + 1], start.to_vector())
    after = [i + 1 for i in falls if i + 1 < len(rec.event) and rec.event[i + 1] != EVENT_FALL]
    assert after, "no walk after a fall completed a cycle"
    assert all(np.all(np.isfinite(rec.peak_error_rad[i])) for i in after)
    assert out.metrics["falls"] == len(falls)
    assert not out.metrics["success"]  # a session with falls in its last 10 cycles cannot hold


def test_the_prior_refuses_test_people(tmp_path: Path) -> None:
    cfg = ClinicBenchConfig(population=2, rows=("newton", PRIOR_ROW))
    (tmp_path / "prior").mkdir()
    doc = {"split": "train", "people": [{"person": "test-001"}]}
    (tmp_path / "prior" / "newton-prior.json").write_text(json.dumps(doc))
    with pytest.raises(ValueError, match="learnt on test people test-001"):
        ensure_prior(cfg, tmp_path, cases=_no_cases, workers=1, executor="process",
                     factory=make_continuous_simulator, evaluated=["test-000", "test-001"])
    (tmp_path / "prior" / "newton-prior.json").write_text(json.dumps({**doc, "split": "test"}))
    with pytest.raises(ValueError, match="not learnt on the training split"):
        ensure_prior(cfg, tmp_path, cases=_no_cases, workers=1, executor="process",
                     factory=make_continuous_simulator, evaluated=["test-000"])


def _no_cases(cfg: ClinicBenchConfig, split: str, n: int,
              cache_dir: Path | None = None, workers: int = 1) -> tuple[list[SessionCase], list[dict[str, object]]]:
    raise AssertionError("the prior exists: no training case is built")


def test_walking_conditions_check_their_values() -> None:
    with pytest.raises(ValueError, match="walking 'treadmill'"):
        WalkingConditions(walking="treadmill")
    with pytest.raises(ValueError, match="noise 'human'"):
        WalkingConditions(noise="human")
    with pytest.raises(ValueError, match="speed_drift_per_100_cycles"):
        WalkingConditions(speed_drift_per_100_cycles=math.inf)


def test_the_clinic_safety_box_contains_the_start_and_no_more() -> None:
    from kneetune.experiment.clinic_session import SAFETY_MARGIN, ClinicProblem

    subject = make_subject("adult-compass")
    target = Target((0.3, 0.05, 1.0, 0.0), (0.2, 0.35, 0.28, 0.28), source="test")
    base = TuningProblem(target, subject.impedance_range)
    start_x = np.array([[0.2, 0.1], [1.1, 0.0], [-0.9, 0.3], [-0.95, -0.2]])
    limit = np.maximum(1.0, np.abs(start_x) + SAFETY_MARGIN)
    problem = ClinicProblem(target, subject.impedance_range, safety_limit=limit)
    # the start itself is safe, though STE is outside the papers' box
    assert problem.inside_safety(start_x).all()
    assert not base.inside_safety(start_x)[1]
    # a phase worse than both the papers' box and its start by more than the margin is reset
    worse = start_x.copy()
    worse[1, 0] = 1.1 + SAFETY_MARGIN + 0.01
    worse[2, 0] = -(0.9 + SAFETY_MARGIN + 0.01)
    np.testing.assert_array_equal(problem.inside_safety(worse), [True, False, False, True])
    # the state is scaled as the papers' problem scales it
    np.testing.assert_allclose(problem.state_scale(), base.state_scale())
    np.testing.assert_allclose(problem.tolerance(), base.tolerance())


def test_the_pice_human_protocol_averages_four_cycles_per_update_with_its_bounds() -> None:
    from kneetune.cli.bench_clinic import UpdateName
    from kneetune.experiment.clinic_session import PICE_HUMAN_SAFETY_PEAK_RAD, UPDATE_PROTOCOLS
    from kneetune.task.problem import Bounds

    assert UPDATE_PROTOCOLS == typing.get_args(UpdateName)
    per_cycle, pice = WalkingConditions(update_protocol="cycle"), WalkingConditions()
    assert pice.update_protocol == "pice-human"  # the clinic's default: PICE's human protocol
    assert per_cycle.protocol().cycles_per_update == 1 and pice.protocol().cycles_per_update == 4
    assert per_cycle.bounds(Bounds()) == Bounds()
    b = pice.bounds(Bounds())
    assert b.tolerance_duration_frac == 0.03 and b.tolerance_peak_rad == Bounds().tolerance_peak_rad
    assert b.safety_peak_rad == (PICE_HUMAN_SAFETY_PEAK_RAD,) * 4
    assert math.isclose(math.degrees(PICE_HUMAN_SAFETY_PEAK_RAD), 12.0, rel_tol=1e-4)
    with pytest.raises(ValueError, match="update protocol 'sliding'"):
        WalkingConditions(update_protocol="sliding")
    # the papers' conditions keep one cycle per update
    from kneetune.experiment.clinic_bench import papers_conditions

    assert papers_conditions(ClinicBenchConfig(walking=pice)).walking.update_protocol == "cycle"


def test_held_success_in_four_cycle_updates_counts_cycles_and_updates() -> None:
    protocol = ProtocolConfig(max_cycles=200, success_window=10, success_required=8, cycles_per_update=4)
    rec = _record([[False] * 4] * 2 + [[True] * 4] * 10)
    rec.cycle = [4 * (i + 1) for i in range(12)]
    rec.cycles_run = 48
    m = session_metrics(rec, [4.2] * 12, protocol, None)  # one walking time per update
    assert m["success"] and m["updates_to_success"] == 10 and m["cycles_to_success"] == 40
    assert m["seconds_to_success"] == pytest.approx(42.0)
    assert m["outside_tolerance_cycles"] == 8  # two updates of four cycles


def test_a_pice_human_session_walks_four_varied_cycles_per_update() -> None:
    subject = make_subject("adult-compass", mass_kg=70.0, height_m=1.75)
    cycles, problem = _nominal_problem(subject)

    def stride(rng: np.random.Generator):  # type: ignore[no-untyped-def]
        from kneetune.subjects.variation import GaitVariation

        return GaitVariation(period_scale=1.0 + 0.02 * float(rng.standard_normal()))

    case = SessionCase("p0", subject, subject.nominal_impedance, problem,
                       np.asarray(cycles[-1].prosthetic.profile_rad), stride, oracle=subject.nominal_impedance)
    conditions = WalkingConditions(noise="none", max_cycles=12, update_protocol="pice-human")
    out = run_session(ExperimentConfig(tuner="newton", subject="adult-compass"), None, case, conditions,
                      _factory, seed=0, row="oracle-hold")  # type: ignore[arg-type]
    rec = out.record
    assert rec.cycle == [4, 8, 12] and out.metrics["cycles_walked"] == 12
    assert len(out.seconds) == 3 and all(3.0 < s < 6.0 for s in out.seconds)  # four cycles each


def _factory(subject: object, **kw: object) -> object:
    return make_continuous_simulator("mujoco", subject, **kw)  # type: ignore[arg-type]


def test_the_start_safety_box_contains_the_starts_own_varied_strides() -> None:
    from kneetune.experiment.clinic_session import (
        SAFETY_MARGIN,
        START_PROBE_CYCLES,
        START_PROBE_FIRST,
        ClinicWalker,
        start_safety_limit,
    )
    from kneetune.subjects.variation import GaitVariation

    subject = make_subject("adult-compass", mass_kg=70.0, height_m=1.75)
    walker = make_continuous_simulator("mujoco", subject)
    try:
        cycles = walker.walk(subject.nominal_impedance, cycles=3).cycles
        walker.restart()
        feats = cycles[-1].prosthetic
        peaks = feats.peaks_rad() + np.radians([0.0, 6.0, 0.0, 0.0])  # STE 6 deg away: near its box
        target = Target(tuple(peaks), tuple(feats.durations_s()), source="test")  # type: ignore[arg-type]
        problem = TuningProblem(target, subject.impedance_range)

        def stride(rng: np.random.Generator) -> GaitVariation:
            z = rng.standard_normal(2)
            return GaitVariation(period_scale=1.0 + 0.03 * float(z[0]), amplitude_scale=1.0 + 0.03 * float(z[1]))

        mean_gait = start_safety_limit(problem, walker, subject.nominal_impedance)
        varied = start_safety_limit(problem, walker, subject.nominal_impedance, stride, np.random.default_rng(5))
        # the same strides again, walked by hand: every measured cycle lies inside the box by the margin
        res = ClinicWalker(walker, stride, np.random.default_rng(5)).walk(subject.nominal_impedance,
                                                                          cycles=START_PROBE_CYCLES)
        walker.restart()
    finally:
        walker.close()
    assert mean_gait is not None and varied is not None
    xs = np.array([problem.scale_state(*problem.errors_of(c.prosthetic)) for c in res.cycles[START_PROBE_FIRST:]])
    assert np.all(np.abs(xs) <= varied - SAFETY_MARGIN + 1e-12)
    np.testing.assert_allclose(varied, np.maximum(1.0, np.abs(xs).max(axis=0) + SAFETY_MARGIN))
    assert not np.allclose(varied, mean_gait)  # the strides' spread widened the box somewhere


def test_base_draws_the_population_on_the_point_footed_walker(tmp_path: Path) -> None:
    out = tmp_path / "run"
    run = invoke(["bench", "clinic", "--population", "1", "--target", "nominal", "--tuners", "oracle-hold",
                  "--max-cycles", "12", "--base", "adult-compass", "--out", str(out), "--json"], tmp_path)
    assert run.code == 0, run.describe()
    (case,) = json.loads((out / "cases.json").read_text())["people"]
    assert case["drawn"]["base"] == "adult-compass"
    assert json.loads((out / "config.json").read_text())["benchmark"]["base"] == "adult-compass"


def test_the_clinic_problem_tells_its_tuners_its_safety_box() -> None:
    from kneetune.experiment.clinic_session import ClinicProblem

    target = Target((0.3, 0.05, 1.0, 0.0), (0.2, 0.35, 0.28, 0.28), source="test")
    r = make_subject("adult").impedance_range
    np.testing.assert_array_equal(TuningProblem(target, r).safety_box(), np.ones((4, 2)))
    limit = np.full((4, 2), 1.7)
    np.testing.assert_array_equal(ClinicProblem(target, r, safety_limit=limit).safety_box(), limit)
    np.testing.assert_array_equal(ClinicProblem(target, r).safety_box(), np.ones((4, 2)))


class _CountingWalker:
    """A stand-in continuous walker: records each walk and whether it started from standing."""

    backend = "stub"

    def __init__(self, subject: Subject, result: object) -> None:
        self.subject = subject
        self.result = result  # what every walk returns
        self.state: object | None = None
        self.falls = 0
        self.from_standing: list[bool] = []

    def set_pace(self, pace: object) -> None:
        del pace

    def restart(self) -> None:
        self.state = None

    def walk(self, impedance: Impedance, **kw: object) -> object:
        del kw
        del impedance
        self.from_standing.append(self.state is None)
        self.state = object()
        return self.result


def test_a_safety_reset_of_all_four_phases_restarts_the_walk_from_standing() -> None:
    from kneetune.experiment.clinic_session import ClinicWalker

    subject = make_subject("adult-compass", mass_kg=70.0, height_m=1.75)
    start = subject.nominal_impedance
    real = make_continuous_simulator("mujoco", subject)
    one = real.walk(start, cycles=1)
    real.close()
    inner = _CountingWalker(subject, one)
    sim = ClinicWalker(inner, None, np.random.default_rng(0), restart_on_full_reset=True)  # type: ignore[arg-type]
    heard = {1: [True, True, True, True], 3: [False, True, False, False]}
    for k in range(5):
        sim.walk(start)
        if k in heard:
            sim.notify_safety_reset(np.array(heard[k]))
    # the first walk starts from standing; the walk after a full reset restarts; a partial one does not
    assert inner.from_standing == [True, False, True, False, False] and sim.restarts == 1
    inner2 = _CountingWalker(subject, one)
    sim2 = ClinicWalker(inner2, None, np.random.default_rng(0))  # type: ignore[arg-type]
    sim2.walk(start)
    sim2.notify_safety_reset(np.ones(4, dtype=bool))
    sim2.walk(start)
    assert inner2.from_standing == [True, False] and sim2.restarts == 0  # without the rule: never
