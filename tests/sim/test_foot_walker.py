"""The footed adult walker: model, ankle FSM, both loops bit-identical, and its gait in continuous walking."""

from __future__ import annotations

import dataclasses
import math
import typing
from functools import cache

import numpy as np
import pytest

from kneetune.cli.common import AnySubjectName
from kneetune.sim import compiled
from kneetune.sim.ankle import EARLY_STANCE, EARLY_SWING, LATE_STANCE, LATE_SWING, AnkleFsm
from kneetune.sim.continuous_gait import ContinuousWalk, gait_measures, perturbed, walk_from_start
from kneetune.sim.registry import make_physics, make_simulator
from kneetune.sim.runner import run_episode
from kneetune.subjects import make_subject
from kneetune.subjects.foot import AnkleController, AnkleImpedance, AnkleTransitions
from kneetune.subjects.normative_adult import KNEE_DEG, PERCENT, rms_deg
from kneetune.subjects.presets import ALL_SUBJECT_NAMES, FOOTED_SUBJECT_NAMES
from tests.conftest import require_backend

G = 9.80665


def test_cli_choices_list_every_preset() -> None:
    assert typing.get_args(AnySubjectName) == ALL_SUBJECT_NAMES


@pytest.mark.parametrize("name", FOOTED_SUBJECT_NAMES)
def test_model_masses_and_joints(name: str) -> None:
    require_backend("mujoco")
    s = make_subject(name, mass_kg=80.0, height_m=1.85)
    phys = make_physics("mujoco", s)
    m = phys.model
    assert float(m.body_mass.sum()) == pytest.approx(s.body_mass_kg, rel=1e-9)
    assert m.nu == 6 and m.nq == 8
    for j in ("r_ankle", "l_ankle"):
        lo, hi = m.jnt_range[m.joint(j).id]
        assert (lo, hi) == pytest.approx((math.radians(-30), math.radians(30)))
    foot = s.foot
    assert foot is not None
    # Winter: foot 1.45 % of body mass; the prosthetic side carries the OSL's 4.05 kg shank in the amputee
    assert foot.foot.mass_kg == pytest.approx(0.0145 * 80.0)
    shank_r = m.body_mass[m.body("r_shank").id]
    shank_l = m.body_mass[m.body("l_shank").id]
    if foot.symmetric:
        assert shank_r == shank_l
    else:
        assert shank_r == pytest.approx(2.2455 + 0.0629248 + 1.739)
        assert shank_l == pytest.approx(0.0465 * 80.0)


def test_feet_geometry_is_the_old_formula_without_feet() -> None:
    s = make_subject("adult-compass")
    hip, knee = np.array([0.3, -0.2]), np.array([0.1, 0.5])
    old = s.thigh.length_m * np.cos(hip) + s.shank.length_m * np.cos(hip - knee) + s.contact.sphere_radius_m
    assert np.array_equal(s.feet_below_hip_m(hip, knee), old)
    f = make_subject("adult-foot-symmetric")
    # upright leg: the sole is the ankle height below the shank's end
    assert f.foot_height_below_hip_m(0.0, 0.0) == pytest.approx(f.leg_length_m)


def test_ankle_fsm_phases_and_torque() -> None:
    imp = AnkleImpedance(((100.0, 1.0, 0.0), (200.0, 2.0, -0.2), (50.0, 0.5, 0.1), (40.0, 0.4, 0.05)))
    tr = AnkleTransitions(push_off_dorsiflexion_rad=0.1, load_on_fraction=0.25, load_off_fraction=0.15,
                          swing_knee_rad=math.radians(50), swing_knee_rate_rad_per_s=math.radians(3))
    fsm = AnkleFsm(AnkleController(imp, tr), body_weight_n=700.0, max_torque_nm=60.0)
    assert fsm.update(0.05, 0.0, 600.0, 0.2, 0.0) == pytest.approx(-5.0) and fsm.phase == EARLY_STANCE
    assert fsm.update(0.12, 0.0, 100.0, 0.2, 0.0) == pytest.approx(-12.0) and fsm.phase == EARLY_STANCE  # unloaded
    assert fsm.update(0.12, 0.5, 600.0, 0.2, 0.0) == -60.0 and fsm.phase == LATE_STANCE  # clipped at 60 N m
    assert fsm.phase == LATE_STANCE and fsm.update(0.0, 0.0, 110.0, 0.5, 3.0) == pytest.approx(-(200 * 0.2))
    assert fsm.phase == LATE_STANCE  # 110 N > 0.15 BW = 105 N
    fsm.update(0.0, 0.0, 100.0, 0.5, 3.0)
    assert fsm.phase == EARLY_SWING
    fsm.update(0.0, 0.0, 0.0, 0.6, 3.0)  # knee still flexing fast and below 50 deg
    assert fsm.phase == EARLY_SWING
    fsm.update(0.0, 0.0, 0.0, 0.9, 3.0)  # past 50 deg
    assert fsm.phase == LATE_SWING
    fsm.update(0.0, 0.0, 0.4, 0.1, -1.0)
    assert fsm.phase == LATE_SWING
    fsm.update(0.0, 0.0, 0.6, 0.1, -1.0)  # heel strike
    assert fsm.phase == EARLY_STANCE
    with pytest.raises(ValueError, match="non-finite ankle torque"):
        fsm.update(math.nan, 0.0, 0.0, 0.0, 0.0)


@pytest.mark.parametrize("name", FOOTED_SUBJECT_NAMES)
def test_compiled_loop_is_bit_identical(name: str) -> None:
    require_backend("mujoco")
    if not compiled.compiled_backend().available:
        pytest.skip(compiled.compiled_backend().description)
    s = make_subject(name)
    traces = {}
    for loop in ("python", "compiled"):
        phys = make_physics("mujoco", s)
        ep = run_episode(phys, s, s.nominal_impedance, complete_cycles=4, t_max_s=8.0, loop=loop)
        assert not ep.fell, ep.fall_reason
        traces[loop] = (ep.trace, phys.snapshot())  # type: ignore[attr-defined]
    (a, sa), (b, sb) = traces["python"], traces["compiled"]
    for f in dataclasses.fields(a):
        assert np.array_equal(getattr(a, f.name), getattr(b, f.name)), f.name
    assert np.array_equal(sa.state, sb.state) and sa.ankle_phase == sb.ankle_phase


def test_heel_strike_start_restores_ankles() -> None:
    """Episodic evaluations from the nominal heel strike repeat bit for bit (the ankle phases are
    part of the snapshot), on both loops."""
    require_backend("mujoco")
    s = make_subject("adult-foot-symmetric")
    res = {}
    for loop in ("python", "compiled"):
        if loop == "compiled" and not compiled.compiled_backend().available:
            continue
        sim = make_simulator("mujoco", s, loop=loop)  # type: ignore[arg-type]
        r1, r2 = sim.walk(s.nominal_impedance), sim.walk(s.nominal_impedance)
        assert not r1.fell and r1.cycles
        assert r1.cycles[0].to_dict() == r2.cycles[0].to_dict()
        res[loop] = r1.cycles[0].to_dict()
    if len(res) == 2:
        assert res["python"] == res["compiled"]


@cache
def _walk(seed: int, cycles: int = 40) -> ContinuousWalk:
    s = make_subject("adult-foot-symmetric")
    start = s if seed == 0 else perturbed(s, np.random.default_rng(seed))
    return walk_from_start(make_physics("mujoco", start), start, s.nominal_impedance, cycles)


def test_no_limp_at_equal_impedance() -> None:
    """Equal segments, equal impedance: the two knees' peaks agree within 0.5 deg and their phase
    durations within 1 % of the cycle (cycles 20-40), and the walk is regular."""
    require_backend("mujoco")
    w = _walk(0)
    assert not w.fell and w.cycles == 40, w.fall_reason
    m = gait_measures(w.window(20))
    assert m.limp_peak_deg < 0.5
    assert m.limp_duration_pct < 1.0
    assert m.jitter_sd_deg < 0.3


def test_perturbed_starts_reach_one_gait() -> None:
    require_backend("mujoco")
    means = []
    for seed in (0, 1, 2):
        w = _walk(seed)
        assert not w.fell and w.cycles == 40, w.fall_reason
        means.append(gait_measures(w.window(20)).mean_peak_deg)
    spread = np.ptp(np.stack(means), axis=0).max()
    assert spread < 0.2
    # the starts differ: their first cycles do
    first = np.stack([_walk(seed).prosthetic_peak_deg[0] for seed in (0, 1, 2)])
    assert np.ptp(first, axis=0).max() > 0.1


def test_the_point_footed_adult_limps_where_the_footed_one_does_not() -> None:
    """The measure can fail: on the point-footed adult's own contact the same measure finds its limp."""
    require_backend("mujoco")
    s = make_subject("adult")
    w = walk_from_start(make_physics("mujoco", s), s, s.nominal_impedance, 40)
    assert gait_measures(w.window(20)).limp_peak_deg > 1.0


def test_slip_probe() -> None:
    require_backend("mujoco")
    from kneetune.sim.foot_probe import ProbedFootPhysics

    s = make_subject("adult-foot-symmetric")
    phys = ProbedFootPhysics(s)
    w = walk_from_start(phys, s, s.nominal_impedance, 12)
    assert not w.fell
    rec = phys.record()
    slips = rec.slips_m(t_from_s=3.0)
    assert slips.size >= 4 * 8  # every sphere touches once per cycle at least
    assert slips.max() < 0.005
    # a foot that slides registers: the same walk on (nearly) frictionless ice slips further
    ice = dataclasses.replace(s, contact=dataclasses.replace(s.contact, friction=0.05))
    p2 = ProbedFootPhysics(ice)
    walk_from_start(p2, ice, ice.nominal_impedance, 3)
    assert p2.record().slips_m().max() > 0.005


def test_normative_rms() -> None:
    assert rms_deg(PERCENT, KNEE_DEG, "knee") == 0.0
    assert rms_deg(PERCENT, KNEE_DEG + 2.0, "knee") == pytest.approx(2.0)


def test_bad_sizes_and_options() -> None:
    with pytest.raises(ValueError, match="--mass-kg 30"):
        make_subject("adult-foot", mass_kg=30.0)
    from kneetune.subjects.presets_foot import adult_foot

    with pytest.raises(ValueError, match="friction 0.3"):
        adult_foot(friction=0.3)
    with pytest.raises(ValueError, match="prosthetic ankle 'spring'"):
        adult_foot(prosthetic_ankle="spring")


def test_an_engine_without_a_footed_model_says_so(monkeypatch: pytest.MonkeyPatch) -> None:
    from kneetune.sim import registry

    point_only = registry.EngineSpec("point-only", "mujoco", None, "kneetune.sim.mujoco_backend:MujocoPhysics")
    monkeypatch.setitem(registry.ENGINES, "point-only", point_only)
    with pytest.raises(ValueError, match="runs on mujoco, opensim only"):
        make_physics("point-only", make_subject("adult-foot"))


@pytest.mark.parametrize("name", FOOTED_SUBJECT_NAMES)
def test_each_single_parameter_edge_of_the_admissible_box_walks_cleanly(name: str) -> None:
    """The footed box (FOOT_RANGE): every STE, SWF and SWE edge walks a clean episodic cycle (the
    intervals of ``kneetune subject ranges --subject adult-foot-symmetric``); every STF edge walks
    continuously and cleanly with the prosthetic knee changed alone (``--continuous``:
    :func:`kneetune.sim.foot_ranges.check_walk`, the leg's torque cap included)."""
    require_backend("mujoco")
    from kneetune.hardware.direct import LEG_TORQUE_CAP_NM_PER_KG
    from kneetune.sim.clean import clean_cycle_violations
    from kneetune.sim.foot_ranges import check_walk

    s = make_subject(name)
    sim = make_simulator("mujoco", s)
    lo, hi = s.impedance_range.low(), s.impedance_range.high()
    base = s.nominal_impedance.to_array()
    bad = []
    for i in range(4):
        for j in range(3):
            for edge in (lo[i, j], hi[i, j]):
                arr = base.copy()
                arr[i, j] = edge
                imp = type(s.nominal_impedance).from_array(arr)
                if i == 0:
                    c = check_walk(s, imp, cycles=16, settle=6, max_torque_nm_per_kg=LEG_TORQUE_CAP_NM_PER_KG)
                    if not c.clean:
                        bad.append((i, j, edge, c.violations))
                    continue
                res = sim.walk(imp)
                if res.fell or not res.cycles or clean_cycle_violations(res.cycles[0].prosthetic):
                    bad.append((i, j, edge, res.fall_reason))
    assert bad == []


def test_the_stf_box_reaches_below_the_episodic_clean_window() -> None:
    """The STF floor is not the episodic window's: at STF K x0.1 the episodic stance peak is under
    8 deg, and the walker walks on cleanly (the reason the box was derived again)."""
    require_backend("mujoco")
    from kneetune.sim.clean import clean_cycle_violations
    from kneetune.sim.foot_ranges import check_walk

    s = make_subject("adult-foot-symmetric")
    arr = s.nominal_impedance.to_array()
    arr[0, 0] = s.impedance_range.low()[0, 0]
    imp = type(s.nominal_impedance).from_array(arr)
    res = make_simulator("mujoco", s).walk(imp)
    assert res.cycles and any("STF peak" in v for v in clean_cycle_violations(res.cycles[0].prosthetic))
    assert check_walk(s, imp, cycles=16, settle=6).clean


def test_knee_impedance_at_pace_is_time_scaled() -> None:
    from kneetune.subjects.presets_foot import knee_impedance_at_pace
    from kneetune.task.tracking import pace_variation

    s = make_subject("adult-foot-symmetric")
    base = s.nominal_impedance.to_array()
    fast = knee_impedance_at_pace(s.nominal_impedance, pace_variation(120)).to_array()
    assert np.allclose(fast[:, 0], base[:, 0] * 1.2)
    assert np.allclose(fast[:, 1], base[:, 1] * 1.2**0.5)
    assert np.array_equal(fast[:, 2], base[:, 2])


def test_fast_pace_walks() -> None:
    """At 120 % pace the footed walker keeps walking at the time-scaled knee impedance.  (At the
    100 %-pace nominal it fell within 5-7 cycles with the swing ankle held at 5 deg; held at
    4 deg it walks 21 cycles, its knee peaks growing, then falls: measured, not asserted.)"""
    require_backend("mujoco")
    from kneetune.bench.walker import pace_impedance
    from kneetune.task.tracking import pace_variation

    s = make_subject("adult-foot-symmetric")
    var = pace_variation(120)
    phys = make_physics("mujoco", s)
    w = walk_from_start(phys, s, pace_impedance(s, var), 14, variation=var)
    assert not w.fell and w.cycles == 14, w.fall_reason
    m = gait_measures(w.window(6))
    assert m.limp_peak_deg < 0.5 and 45.0 < m.mean_peak_deg[0, 2] < 78.0


def test_adult_foot_is_the_default_footed_adult() -> None:
    """The alias walks the default (footed) adult bit for bit (only the name differs)."""
    require_backend("mujoco")
    a, c = make_subject("adult", mass_kg=80.0), make_subject("adult-foot", mass_kg=80.0)
    assert c.name == "adult-foot" and c.foot is not None
    assert dataclasses.replace(c, name="adult") == a
    ra = make_simulator("mujoco", a).walk(a.nominal_impedance)
    rc = make_simulator("mujoco", c).walk(c.nominal_impedance)
    assert np.array_equal(ra.cycles[0].prosthetic.peaks_rad(), rc.cycles[0].prosthetic.peaks_rad())


def test_pace_regularity_cost_counts_the_other_walks_jitter(monkeypatch: pytest.MonkeyPatch) -> None:
    """``--cost continuous-paces`` adds the jitter of walks at other sizes and paces: their walks
    cost more than the continuous cost alone, and more again when no jitter is free (every one of
    the four walks varies by several hundredths of a degree from cycle to cycle)."""
    require_backend("mujoco")
    import kneetune.bench.walker as bw
    from kneetune.sim.continuous_gait import continuous_cost

    s = make_subject("adult-foot-symmetric")
    base = continuous_cost(None, s, s.nominal_impedance, np.random.default_rng(0))
    paces = bw.pace_regularity_cost(None, s, s.nominal_impedance, np.random.default_rng(0))
    assert paces >= base
    monkeypatch.setattr(bw, "JITTER_FREE_DEG", 0.0)
    strict = bw.pace_regularity_cost(None, s, s.nominal_impedance, np.random.default_rng(0))
    assert strict > paces + 4 * (0.03 / 0.01) ** 2


#: a perturbed start (the 5th of ``kneetune bench walker``'s seed 0): 4.7 % slower, the right knee
#: 1.5 deg less flexed; its second step lands while the left (trailing) knee is 11.6 deg flexed
SKIPPING_START = dict(forward_speed_m_per_s=1.3967, knee_rad=(0.0938, 0.2169),
                      knee_rate_rad_per_s=(3.6854, 3.3966))


@pytest.mark.parametrize("papers_thresholds", [False, True])
def test_a_trailing_knee_flexed_past_ten_degrees_does_not_skip_its_swing(papers_thresholds: bool) -> None:
    """With the papers' SWF -> SWE threshold (10 deg) the trailing knee of this start runs
    STE -> SWF -> SWE -> STF in three ticks at the other foot's strike, swings with stance
    impedance and scuffs, and the scuffs ring the other FSM (cycles of a few ms); the footed
    walker's 30 deg keeps every cycle a step with a swing.  Measured on the knees' nominal before
    the torque bound (on today's nominal this start's trailing knee does not reach 10 deg there)."""
    require_backend("mujoco")
    from kneetune.impedance import Impedance
    from kneetune.phases import FsmThresholds
    from kneetune.subjects.presets_foot import FOOT_KNEE_NOMINAL_UNBOUNDED

    ref = make_subject("adult-foot-symmetric")
    s = dataclasses.replace(ref, initial=dataclasses.replace(ref.initial, **SKIPPING_START))
    if papers_thresholds:
        s = dataclasses.replace(s, fsm=FsmThresholds())
    w = walk_from_start(make_physics("mujoco", s), s, Impedance.from_array(FOOT_KNEE_NOMINAL_UNBOUNDED), 6)
    steps_ok = (not w.fell and w.cycles == 6 and bool(np.all(w.cycle_s > 0.8))
                and bool(np.all(w.prosthetic_peak_deg[:, 2] > 45.0)) and bool(np.all(w.intact_peak_deg[:, 2] > 45.0)))
    assert steps_ok != papers_thresholds, (w.cycles, w.cycle_s, w.intact_peak_deg[:, 2])


def test_bench_row_says_when_cycles_are_missing_without_a_fall() -> None:
    """A walk that ran its FSM cycles without falling but measured fewer gait cycles is reported
    as not walking, with the reason (not as a silent fall with no reason)."""
    from kneetune.bench.walker import _row

    n = 8
    rng = np.random.default_rng(3)
    peaks = 20.0 + rng.normal(0.0, 0.01, (n, 4))
    dur = np.full((n, 4), 0.25)
    prof = np.zeros((n, 101))
    w = ContinuousWalk(False, None, peaks, peaks.copy(), dur, dur.copy(), prof, prof.copy(),
                       np.full(n, 1.0), 1.0, float(n))
    ref = make_subject("adult-foot-symmetric")
    ok = _row(ref, 70.0, 1.75, 100.0, [w], 2, n, 1.0, spread=False)
    assert not ok.fell and ok.fall_reason is None
    short = _row(ref, 70.0, 1.75, 100.0, [w], 2, n + 2, 1.0, spread=False)
    assert short.fell and short.fall_reason is not None and "2 of 10 FSM cycles" in short.fall_reason


@pytest.mark.slow
def test_the_bench_starts_all_walk_500_cycles_on_one_gait() -> None:
    """The experiment behind the bench's one-gait row: the 10 starts of seed 0 (the one that lost
    7 cycles with the papers' swing threshold among them) walk 500 cycles and meet within 0.2 deg."""
    require_backend("mujoco")
    from kneetune.bench.walker import bench_walker

    ref = bench_walker(grid=False)["people"][0]
    assert not ref["fell"] and ref["cycles"] == 500, ref
    assert ref["limit_cycle_spread_deg"] < 0.2 and ref["limp_peak_deg_max"] < 0.5
