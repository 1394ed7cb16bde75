"""Clinic cases on the MuJoCo walker: targets, the oracle, the starts, the cache."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from kneetune.experiment.clinic_cases import FACTORY_PEOPLE, clinic_cases, factory_impedance
from kneetune.subjects.population import draw_population
from kneetune.task.reachable import ReachConfig
from tests.conftest import require_backend

FAST = ReachConfig(cycles=2, iterations=1)


@pytest.fixture(scope="module")
def people() -> tuple:  # type: ignore[type-arg]
    return draw_population(2, "test").people


def test_nominal_cases_factory_start_and_cache(people: tuple, tmp_path: Path) -> None:  # type: ignore[type-arg]
    require_backend("mujoco")
    cases = clinic_cases(people, "factory", "nominal", cache_dir=tmp_path, reach=FAST)
    factory = factory_impedance()
    for c in cases:
        assert c.reachable and max(c.moved_tol) == 0.0
        assert c.scored == c.requested
        assert c.oracle_impedance == c.subject.nominal_impedance
        assert len(c.target_profile_rad) == 101 and len(c.oracle_profile_rad) == 101
        assert c.oracle_rms_deg == pytest.approx(0.0, abs=1e-9)
        assert c.start_impedance == c.subject.impedance_range.clip(factory)
        assert c.seconds > 0 and not c.cached
        assert c.problem().durations == "transition"
    files = sorted(p.name for p in tmp_path.iterdir())
    assert len(files) == 2 and all(f.startswith("test-00") for f in files)
    again = clinic_cases(people, "factory", "nominal", cache_dir=tmp_path, reach=FAST)
    assert all(c.cached and c.seconds == 0.0 for c in again)
    assert [c.to_dict() | {"seconds": 0, "cached": 0} for c in again] == [
        c.to_dict() | {"seconds": 0, "cached": 0} for c in cases]
    # another reach setting is another key: not served from this cache
    other = clinic_cases(people[:1], "factory", "nominal", cache_dir=tmp_path, reach=ReachConfig(cycles=3))
    assert not other[0].cached
    json.loads(next(tmp_path.iterdir()).read_text())  # the cache is plain JSON


def test_factory_is_the_training_splits_mean() -> None:
    train = draw_population(FACTORY_PEOPLE, "train").people
    arr = np.mean([p.nominal_impedance().to_array() for p in train], axis=0)
    assert np.allclose(factory_impedance().to_array(), arr)


def test_previous_and_papers_starts(people: tuple, tmp_path: Path) -> None:  # type: ignore[type-arg]
    require_backend("mujoco")
    prev = clinic_cases(people, "previous", "nominal", cache_dir=tmp_path, reach=FAST)
    for i, c in enumerate(prev):
        other = prev[i - 1].oracle_impedance
        assert c.start_impedance == c.subject.impedance_range.clip(other)
    papers = clinic_cases(people, "papers", "nominal", cache_dir=tmp_path, reach=FAST)
    for c in papers:
        ratio = c.start_impedance.to_array() / c.oracle_impedance.to_array()
        assert np.all(np.abs(ratio - 1.0) <= 0.1 + 1e-9)  # the papers' x (1 +- 0.1) around the target's impedance
        assert c.start_impedance != c.oracle_impedance
    again = clinic_cases(people, "papers", "nominal", cache_dir=tmp_path, reach=FAST)
    assert [c.start_impedance for c in again] == [c.start_impedance for c in papers]


def test_normative_target_is_moved_to_reach_and_recorded(people: tuple) -> None:  # type: ignore[type-arg]
    require_backend("mujoco")
    (c,) = clinic_cases(people[:1], "factory", "normative", reach=FAST)
    assert c.durations == "peak_to_peak"
    assert c.requested.source.startswith("normative:v*=")
    assert not c.reachable and c.scored != c.requested
    assert max(c.moved_tol) > 1.0
    assert np.allclose(np.degrees(c.scored.peaks() - c.requested.peaks()), c.moved_peak_deg)
    assert c.requested.profile_rad is not None and c.target_profile_rad == c.requested.profile_rad
    assert c.oracle_rms_deg > 0.5


def test_bad_names_are_refused(people: tuple) -> None:  # type: ignore[type-arg]
    with pytest.raises(ValueError, match="clinic start 'fctory'"):
        clinic_cases(people, "fctory", "nominal")
    with pytest.raises(ValueError, match="clinic target 'norm'"):
        clinic_cases(people, "factory", "norm")


def test_intact_target_is_the_persons_own_intact_knee(people: tuple) -> None:  # type: ignore[type-arg]
    require_backend("mujoco")
    from kneetune.sim.continuous import make_continuous_simulator

    (c,) = clinic_cases(people[1:], "factory", "intact", reach=FAST)
    assert c.requested.source == f"intact:{people[1].id}"
    walk = make_continuous_simulator("mujoco", c.subject).walk(c.subject.nominal_impedance, cycles=10)
    intact = np.mean([cy.intact.peaks_rad() for cy in walk.cycles[5:] if cy.intact is not None], axis=0)
    assert np.allclose(c.requested.peaks(), intact)
    assert c.target_profile_rad == c.requested.profile_rad
    # the prosthetic knee (OSL shank) does not walk its intact knee's profile at nominal
    nominal_peaks = np.mean([cy.prosthetic.peaks_rad() for cy in walk.cycles[5:]], axis=0)
    assert np.abs(np.degrees(nominal_peaks - intact)).max() > 1.5


def test_a_footed_population_gives_cases_too() -> None:
    require_backend("mujoco")
    person = draw_population(1, "test", base="adult").people[0]
    (c,) = clinic_cases([person], "factory", "nominal", reach=FAST)
    assert c.subject.foot is not None and c.reachable
    assert c.start_impedance == c.subject.impedance_range.clip(factory_impedance("adult"))


def test_measurement_walks_go_on_from_standing_and_restart_each_time(people: tuple) -> None:  # type: ignore[type-arg]
    """The oracle's walker: consecutive cycles at the candidate (not the first step repeated), and
    every walk from the same standing start, so a measurement depends on the impedance alone."""
    require_backend("mujoco")
    from kneetune.experiment.clinic_cases import _measuring_walker

    subject = people[0].subject()
    arr = subject.nominal_impedance.to_array()
    arr[0, 0] *= 1.3  # away from the nominal: the gait changes from step to step as it settles
    imp = subject.impedance_range.clip(type(subject.nominal_impedance).from_array(arr))
    sim = _measuring_walker("mujoco", subject)
    try:
        first = sim.walk(imp, cycles=4)
        again = sim.walk(imp, cycles=4)
    finally:
        sim.close()
    assert not first.fell and len(first.cycles) == 4
    peaks = [float(c.prosthetic.peaks_rad()[0]) for c in first.cycles]
    assert max(peaks) - min(peaks) > 1e-4  # consecutive cycles, not one cycle repeated
    def peaks_of(walk):  # type: ignore[no-untyped-def]
        return [c.prosthetic.peaks_rad().tolist() for c in walk.cycles]

    assert peaks_of(again) == peaks_of(first)


def test_cases_of_episodic_sessions_are_measured_on_the_first_step(people: tuple) -> None:  # type: ignore[type-arg]
    """The papers' conditions walk every cycle from the nominal heel strike: their cases are measured so."""
    require_backend("mujoco")
    from kneetune.experiment.clinic_cases import _measuring_walker

    subject = people[0].subject()
    sim = _measuring_walker("mujoco", subject, "episodic")
    try:
        walk = sim.walk(subject.nominal_impedance, cycles=3)
    finally:
        sim.close()
    first = walk.cycles[0].prosthetic.peaks_rad().tolist()
    assert all(c.prosthetic.peaks_rad().tolist() == first for c in walk.cycles)
    with pytest.raises(ValueError, match="clinic walking 'treadmill' is not one of continuous, episodic"):
        _measuring_walker("mujoco", subject, "treadmill")


def test_the_varied_judge_walks_seeded_varied_walks_and_falls_if_any_falls(people: tuple) -> None:  # type: ignore[type-arg]
    require_backend("mujoco")
    from kneetune.experiment.clinic_cases import VariedJudge
    from kneetune.sim.continuous import make_continuous_simulator

    person = people[0]
    subject = person.subject()
    nominal = subject.nominal_impedance

    def peaks_of(walk):  # type: ignore[no-untyped-def]
        return [c.prosthetic.peaks_rad().tolist() for c in walk.cycles]

    judge = VariedJudge(make_continuous_simulator("mujoco", subject), person, walks=2, mean_cycles=2)
    still = VariedJudge(make_continuous_simulator("mujoco", subject), person, cv_scale=0.0, walks=2, mean_cycles=2)
    try:
        first, again = judge.walk(nominal, cycles=3), judge.walk(nominal, cycles=3)
        flat = still.walk(nominal, cycles=3)
        hi = subject.impedance_range.high()
        arr = nominal.to_array()
        arr[2:] = hi[2:]  # swing at the top of the range: the walker falls within a few cycles
        falling = judge.walk(type(nominal).from_array(arr), cycles=6)
    finally:
        judge.close()
        still.close()
    assert not first.fell and len(first.cycles) == 4  # the last 2 cycles of each of 2 walks
    assert peaks_of(again) == peaks_of(first)  # the same strides for every call
    p = peaks_of(first)
    assert p[0] != p[2]  # the two walks draw different strides
    # without variability both walks are the same walk, and differ from the varied ones
    f = peaks_of(flat)
    assert f[0] == f[2] and f != p
    assert falling.fell


def test_a_changed_walker_is_not_served_the_old_walkers_cases(monkeypatch: pytest.MonkeyPatch) -> None:
    """The cache key holds the person's walker model: the same person on a walker whose admissible box
    changed (what the footed adult's STF interval did) keys another case; the person alone did not."""
    from kneetune.experiment.clinic_cases import reference_key
    from kneetune.subjects import presets_foot

    person = draw_population(1, "test", base="adult", walks=lambda p: True).people[0]
    before = reference_key(person, "normative", "mujoco", FAST)
    assert reference_key(person, "normative", "mujoco", FAST) == before
    wider = tuple((k_lo * 0.5, *rest) for k_lo, *rest in presets_foot.FOOT_RANGE)
    monkeypatch.setattr(presets_foot, "FOOT_RANGE", wider)
    assert reference_key(person, "normative", "mujoco", FAST) != before
