"""``kneetune bench walker``: does the footed adult walk like a person, without a limp, regularly?

Measured in continuous walking at equal knee impedance (the subject's nominal on
both knees) on the symmetric footed walker (``adult-foot-symmetric``: equal
segments and ankle controllers, so that a limp can only come from the
dynamics), per person of a grid of body mass x height x pace:

* ``fell``: any walk fell;
* ``limp_peak_deg_max``: the largest difference between the two knees' mean STF,
  STE and SWF peaks over cycles ``settle``..``cycles`` (the largest over the
  person's walks); ``limp_duration_pct_max``: the same for the phase durations,
  in % of the cycle;
* ``limit_cycle_spread_deg`` (the reference person, walked from ``states``
  perturbed initial states, :func:`kneetune.sim.continuous_gait.perturbed`):
  the largest spread, over the states, of any mean peak of either knee;
* ``jitter_sd_deg_max``: the largest cycle-to-cycle sd of any peak (noise-free);
* ``slip_mm_max``: the largest net slip of any foot contact sphere over one
  contact interval (:mod:`kneetune.sim.foot_probe`), measured on one walk.

``normative_rms_deg``: the reference person's mean knee (both knees), hip and
ankle curves (cycles ``settle``.., heel strike to heel strike) against the
normative adult curves of :mod:`kneetune.subjects.normative_adult`; ``--figure``
draws the overlay.  ``cycles_per_s``: continuous cycles per CPU second of the
simulation loop (compiled), measured as ``kneetune bench walk`` measures it
(:func:`continuous_rate`), of the footed walker, and of the point-footed
``adult`` in the same run (``cycles_per_s_previous_adult``, their ratio, and
the point-footed adult's ``mujoco.rollout`` ceiling, which says how fast the
host is: the issue's 275-292 cycles/s were measured where that ceiling was 289).

Paces follow the tracking experiment's rule (``kneetune.task.tracking.pace_variation``); at
each pace both knees walk the nominal time-scaled with the hip clock (:func:`pace_impedance`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from kneetune.features import heel_strike_indices
from kneetune.impedance import Impedance
from kneetune.report.figures import save_png
from kneetune.sim.continuous_gait import (
    MAX_KNEE_TORQUE_NM_PER_KG,
    ContinuousWalk,
    gait_measures,
    heel_step_cost,
    perturbed,
    torque_penalty,
    walk_from_start,
)
from kneetune.subjects import make_subject
from kneetune.subjects.model import Subject
from kneetune.subjects.variation import NOMINAL_GAIT, GaitVariation

Array = NDArray[np.float64]
SUBJECT = "adult-foot-symmetric"
PREVIOUS = "adult-compass"
GRID_MASSES_KG = (50.0, 80.0, 110.0)
GRID_HEIGHTS_M = (1.55, 1.75, 1.95)
GRID_PACES_PCT = (80, 90, 100, 110, 120)
NORMATIVE_SOURCE = "Vicon adult normal (gaitutils 0.13.9 normal.gcd); hip = thigh to vertical"
#: The human knee's net moment in swing, per kg: a flexor moment that brakes the shank's extension in
#: late swing, of the order of 0.2-0.4 N m/kg in able-bodied level walking at natural cadence
#: (Winter, The Biomechanics and Motor Control of Human Gait, 2nd ed., 1991, knee moment of
#: normal walking; the book was not at hand here, the range is the commonly quoted one).
HUMAN_SWING_KNEE_TORQUE_NM_PER_KG = (0.2, 0.4)
HUMAN_SWING_SOURCE = "Winter 1991, The Biomechanics and Motor Control of Human Gait, normal cadence, late swing"


@dataclass
class PersonRow:
    mass_kg: float
    height_m: float
    pace: float  #: percent of the person's own pace
    engine: str
    fell: bool
    limp_peak_deg_max: float
    limp_duration_pct_max: float
    limit_cycle_spread_deg: float | None
    jitter_sd_deg_max: float
    slip_mm_max: float | None
    cycles: int
    fall_reason: str | None = None
    #: the largest commanded knee torque of either knee at any tick of the person's walks [N m/kg]
    knee_torque_peak_nm_per_kg: float = math.nan

    def to_dict(self) -> dict[str, Any]:
        def num(x: float | None) -> float | None:
            return None if x is None or not math.isfinite(x) else round(float(x), 4)
        return {"mass_kg": self.mass_kg, "height_m": self.height_m, "pace": self.pace, "engine": self.engine,
                "fell": self.fell, "limp_peak_deg_max": num(self.limp_peak_deg_max),
                "limp_duration_pct_max": num(self.limp_duration_pct_max),
                "limit_cycle_spread_deg": num(self.limit_cycle_spread_deg),
                "jitter_sd_deg_max": num(self.jitter_sd_deg_max), "slip_mm_max": num(self.slip_mm_max),
                "cycles": self.cycles, "fall_reason": self.fall_reason,
                "knee_torque_peak_nm_per_kg": num(self.knee_torque_peak_nm_per_kg)}


def _pace(percent: float) -> GaitVariation:
    from kneetune.task.tracking import pace_variation

    return NOMINAL_GAIT if percent == 100 else pace_variation(percent)


def pace_impedance(subject: Subject, variation: GaitVariation) -> Impedance:
    """The knees' nominal impedance at a pace, as the tracking scenarios walk it
    (:func:`kneetune.task.tracking.pace_impedance`: time-scaled on a footed walker)."""
    from kneetune.task.tracking import pace_impedance as at_pace

    return at_pace(subject, subject.nominal_impedance, variation)


def probed_walk(subject: Subject, cycles: int, variation: GaitVariation = NOMINAL_GAIT,
                engine: str = "mujoco") -> tuple[ContinuousWalk, dict[str, Array], float]:
    """One continuous walk on the probed physics of ``engine`` at the pace's knee impedance
    (:func:`pace_impedance`): its features, the mean joint curves over its cycles from
    ``min(20, cycles // 2)`` on (101 points, deg), and the largest slip [mm]."""
    phys = _probed_physics(subject, engine)
    walk = walk_from_start(phys, subject, pace_impedance(subject, variation), cycles, variation=variation,
                           keep_trace=True)
    rec = phys.probe_record() if engine == "opensim" else phys.record()
    tr = walk.trace
    assert tr is not None
    hs = heel_strike_indices(tr.phase[:, 0])
    first = min(20, max(len(hs) // 2, 1))
    grid = np.linspace(0.0, 1.0, 101)
    acc: dict[str, list[Array]] = {"knee_prosthetic": [], "knee_intact": [], "hip": [], "ankle": []}
    hs_l = heel_strike_indices(tr.phase[:, 1])
    for a, b in zip(hs[first:-1], hs[first + 1:], strict=False):
        t = tr.t_s[a:b + 1]
        u = (t - t[0]) / (t[-1] - t[0])
        acc["knee_prosthetic"].append(np.interp(grid, u, np.degrees(tr.knee_rad[a:b + 1, 0])))
        acc["hip"].append(np.interp(grid, u, np.degrees(tr.hip_rad[a:b + 1, 0])))
        acc["ankle"].append(np.interp(grid, u, np.degrees(rec.ankle_rad[a:b + 1, 0])))
    for a, b in zip(hs_l[first:-1], hs_l[first + 1:], strict=False):
        t = tr.t_s[a:b + 1]
        u = (t - t[0]) / (t[-1] - t[0])
        acc["knee_intact"].append(np.interp(grid, u, np.degrees(tr.knee_rad[a:b + 1, 1])))
    curves = {k: (np.mean(v, axis=0) if v else np.full(101, np.nan)) for k, v in acc.items()}
    t_from = float(tr.t_s[hs[first]]) if len(hs) > first else math.inf
    slips = rec.slips_m(t_from)
    return walk, curves, float(slips.max() * 1000.0) if slips.size else math.nan


def _probed_physics(subject: Subject, engine: str) -> Any:
    """The footed physics of ``engine`` that records ankle angles and contact slip (``.record()``)."""
    if engine == "opensim":
        from kneetune.sim.opensim_foot import OpenSimFootPhysics

        return OpenSimFootPhysics(subject, probe=True)
    if engine != "mujoco":
        raise ValueError(f"bench walker runs on mujoco or opensim, not {engine!r}")
    from kneetune.sim.foot_probe import ProbedFootPhysics

    return ProbedFootPhysics(subject)


def _row(person: Subject, mass: float, height: float, pace: float, walks: list[ContinuousWalk], settle: int,
         cycles: int, slip_mm: float | None, spread: bool, engine: str = "mujoco") -> PersonRow:
    """One person's row; ``mass`` and ``height`` label it, the torque per kg is of ``person``'s body mass."""
    fell = any(w.fell or w.cycles < cycles for w in walks)
    # a walk that did not fall but has fewer measured cycles ran FSM cycles without a gait cycle of
    # both knees (a knee's FSM ringing through its phases in a few ticks): not a fall, but no gait
    reason = next((w.fall_reason for w in walks if w.fell), None) or next(
        (f"{cycles - w.cycles} of {cycles} FSM cycles without both knees' gait cycles"
         for w in walks if w.cycles < cycles), None)
    ms = [gait_measures(w.window(settle)) for w in walks if w.cycles > settle + 1]
    torque = max(float(w.peak_torque_nm.max()) for w in walks) / person.body_mass_kg if walks else math.nan
    if not ms:
        nan = math.nan
        return PersonRow(mass, height, pace, engine, True, nan, nan, None, nan, slip_mm, 0, reason, torque)
    sp: float | None = None
    if spread and len(ms) > 1:
        means = np.stack([m.mean_peak_deg for m in ms])
        sp = float((means.max(axis=0) - means.min(axis=0)).max())
    return PersonRow(
        mass, height, pace, engine, fell,
        max(m.limp_peak_deg for m in ms), max(m.limp_duration_pct for m in ms), sp,
        max(m.jitter_sd_deg for m in ms), slip_mm, min(w.cycles for w in walks), reason, torque)


def continuous_rate(name: str, cycles: int = 150, repeats: int = 3) -> tuple[float, float]:
    """Continuous cycles per CPU second of the simulating thread, measured as ``kneetune bench walk``
    measures it (where the issue's 275-292 for the point-footed adult come from): the simulation
    loop of ``WalkingSimulator.walk`` (compiled where it runs) over ``cycles`` consecutive cycles at
    the nominal impedance, the model building, the heel-strike lead-in and the feature extraction
    excluded, best of ``repeats``; and the same run's ``mujoco.rollout`` ceiling (the physics
    alone, replaying the run's per-step controls; point-footed subjects only, else nan)."""
    from kneetune.bench.walk import _best, _continuous, _mujoco_replay
    from kneetune.sim.registry import make_simulator
    from kneetune.sim.results import EvaluationMode

    s = make_subject(name)
    sim = make_simulator("mujoco", s, measure_intact=False)
    sim.walk(s.nominal_impedance)  # warm-up: compiled kernel, heel-strike lead-in
    rate = _best(repeats, lambda: _continuous(sim, s, cycles))
    ceiling = math.nan
    if s.foot is None:  # the replay drives hips and knees only (the footed walker's ankles are not in the trace)
        run = sim.walk(s.nominal_impedance, cycles=cycles, mode=EvaluationMode.CONTINUOUS, keep_traces=True)
        ceiling = _mujoco_replay(sim, s, run, repeats)[0].cpu_per_s
    return rate.cpu_per_s, ceiling


def walked_rate(walks: list[ContinuousWalk], period_s: float) -> float:
    """Continuous cycles per CPU second over ``walks`` (their own clocks)."""
    cpu = sum(w.cpu_s for w in walks)
    return sum(w.sim_s for w in walks) / period_s / cpu if cpu > 0 else math.nan


def engine_agreement(walk: ContinuousWalk, reference: ContinuousWalk, settle: int) -> dict[str, Any]:
    """``walk`` (one engine) against ``reference`` (MuJoCo) in continuous walking: the differences
    of the prosthetic knee's mean peaks [deg] and mean phase durations [% of the reference's
    duration] over cycles ``settle``.. of both walks."""
    a, b = walk.window(settle), reference.window(settle)
    if walk.fell or reference.fell or a.cycles < 2 or b.cycles < 2:
        return {"cycles": min(a.cycles, b.cycles), "fell": True}
    dp = a.prosthetic_peak_deg.mean(axis=0) - b.prosthetic_peak_deg.mean(axis=0)
    db = a.prosthetic_duration_s.mean(axis=0) / b.prosthetic_duration_s.mean(axis=0) - 1.0
    return {"cycles": min(a.cycles, b.cycles), "fell": False,
            "peak_diff_deg": [round(float(x), 3) for x in dp],
            "duration_diff_pct": [round(float(x) * 100.0, 2) for x in db],
            "max_peak_diff_deg": round(float(np.abs(dp).max()), 3),
            "max_duration_diff_pct": round(float(np.abs(db).max()) * 100.0, 2),
            "cycle_s": [round(float(a.cycle_s.mean()), 4), round(float(b.cycle_s.mean()), 4)]}


def bench_walker(*, cycles: int = 500, states: int = 10, grid_cycles: int = 60, settle: int = 20,
                 seed: int = 0, figure: Path | None = None, subject: str = SUBJECT,
                 grid: bool = True, engine: str = "mujoco") -> dict[str, Any]:
    """Every figure of ``kneetune bench walker`` (see the module docstring) on ``engine``
    (``mujoco`` or ``opensim``; on OpenSim also the agreement with MuJoCo)."""
    from kneetune.sim.registry import make_physics
    from kneetune.subjects.normative_adult import PERCENT, curves, rms_deg

    rng = np.random.default_rng(seed)
    ref = make_subject(subject)
    people: list[PersonRow] = []
    # the reference person: `states` perturbed starts (the first unperturbed), `cycles` cycles each
    # on OpenSim (~1 % of MuJoCo's rate) the unperturbed walk is the probed one (slip, joint curves)
    probe_first = engine != "mujoco"
    pw, curv, slip = probed_walk(ref, cycles if probe_first else min(cycles, 60), engine=engine)
    walks = [pw] if probe_first else []
    # each start on a physics of its own subject: a physics resets to its own subject's initial
    # state (the unperturbed start draws nothing: the perturbed states are the same on both engines)
    for k in range(len(walks), states):
        start = ref if k == 0 else perturbed(ref, rng)
        phys = make_physics(engine, start)
        walks.append(walk_from_start(phys, start, ref.nominal_impedance, cycles))
        phys.close()
    people.append(_row(ref, 70.0, 1.75, 100.0, walks, settle, cycles, slip, spread=True, engine=engine))
    pct = np.linspace(0.0, 100.0, 101)
    knee = 0.5 * (curv["knee_prosthetic"] + curv["knee_intact"])
    norm = {"knee": rms_deg(pct, knee, "knee"), "hip": rms_deg(pct, curv["hip"], "hip"),
            "ankle": rms_deg(pct, curv["ankle"], "ankle")}
    if grid:
        for mass in GRID_MASSES_KG:
            for height in GRID_HEIGHTS_M:
                person = make_subject(subject, mass_kg=mass, height_m=height)
                for pace in GRID_PACES_PCT:
                    var = _pace(pace)
                    w, _, slip_p = probed_walk(person, grid_cycles, var, engine=engine)
                    people.append(_row(person, mass, height, float(pace), [w], settle, grid_cycles, slip_p,
                                       spread=False, engine=engine))
    if figure is not None:
        _figure(figure, pct, curv, PERCENT, curves())
    peaks = [p.knee_torque_peak_nm_per_kg for p in people if math.isfinite(p.knee_torque_peak_nm_per_kg)]
    out: dict[str, Any] = {"subject": subject, "engine": engine, "people": [p.to_dict() for p in people],
                           "normative_rms_deg": {k: round(v, 3) for k, v in norm.items()},
                           "normative_source": NORMATIVE_SOURCE,
                           "knee_torque_nm_per_kg": knee_torque_report(walks, ref.body_mass_kg),
                           "knee_torque_peak_all_nm_per_kg": round(max(peaks), 3) if peaks else None}
    if engine == "mujoco":
        rate, _ = continuous_rate(subject)
        rate_prev, ceiling_prev = continuous_rate(PREVIOUS)
        out["cycles_per_s"] = round(rate, 1)
        out["cycles_per_s_previous_adult"] = round(rate_prev, 1)
        out["cycles_per_s_ratio"] = round(rate / rate_prev, 3)
        out["previous_adult_physics_only_cycles_per_s"] = round(ceiling_prev, 1)
        return out
    # OpenSim: the rate of the walks above (Python loop), the point-footed adult's over a short walk,
    # and the agreement with MuJoCo from the same unperturbed start over the same cycles
    out["cycles_per_s"] = round(walked_rate(walks, ref.hip.period_s), 3)
    old = make_subject(PREVIOUS)
    old_phys = make_physics(engine, old)
    old_walk = walk_from_start(old_phys, old, old.nominal_impedance, 4)
    out["cycles_per_s_previous_adult"] = round(walked_rate([old_walk], old.hip.period_s), 3)
    out["cycles_per_s_ratio"] = round(out["cycles_per_s"] / out["cycles_per_s_previous_adult"], 3)
    mj = make_physics("mujoco", ref)
    reference = walk_from_start(mj, ref, ref.nominal_impedance, cycles)
    out["engine_agreement"] = {"against": "mujoco", **engine_agreement(walks[0], reference, settle)}
    out["cycles_per_s_mujoco"] = round(walked_rate([reference], ref.hip.period_s), 1)
    out["episodic_agreement"] = _episodic(ref)
    return out


def knee_torque_report(walks: list[ContinuousWalk], mass_kg: float) -> dict[str, Any]:
    """The reference person's peak commanded knee torque per phase [N m/kg] (the largest over its
    walks, both knees, every tick), beside the search's bound, the leg's cap and the human knee's."""
    from kneetune.hardware.direct import LEG_TORQUE_CAP_NM_PER_KG

    if not walks:
        return {}
    peak = np.max(np.stack([w.peak_torque_nm for w in walks]), axis=(0, 1)) / mass_kg
    return {"walker_by_phase": {ph: round(float(v), 3) for ph, v in zip(("STF", "STE", "SWF", "SWE"), peak,
                                                                         strict=True)},
            "search_bound": MAX_KNEE_TORQUE_NM_PER_KG, "leg_cap": LEG_TORQUE_CAP_NM_PER_KG,
            "human_swing": list(HUMAN_SWING_KNEE_TORQUE_NM_PER_KG), "human_source": HUMAN_SWING_SOURCE}


def _episodic(subject: Subject) -> dict[str, Any]:
    """MuJoCo against OpenSim on one episodic cycle (:func:`kneetune.sim.compare.compare_engines`)."""
    from kneetune.sim.compare import compare_engines

    try:
        c = compare_engines(subject)
    except ValueError as exc:
        return {"fell": True, "reason": str(exc)}
    return {"fell": False, "peak_diff_deg": [round(float(x), 3) for x in c.peak_diff_deg],
            "duration_diff_pct": [round(float(x) * 100.0, 2) for x in c.duration_diff_frac],
            "max_peak_diff_deg": round(float(np.abs(c.peak_diff_deg).max()), 3),
            "max_duration_diff_pct": round(float(np.abs(c.duration_diff_frac).max()) * 100.0, 2)}


def _figure(path: Path, pct: Array, walker: dict[str, Array], norm_pct: Array, norm: dict[str, Array]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6))
    pairs = (("knee", ("knee_prosthetic", "knee_intact")), ("hip", ("hip",)), ("ankle", ("ankle",)))
    for ax, (joint, keys) in zip(axes, pairs, strict=True):
        ax.plot(norm_pct, norm[joint], "k--", label="normative adult (Vicon, gaitutils)")
        for k in keys:
            ax.plot(pct, walker[k], label=k.replace("_", " "))
        ax.set_title(joint + (" (thigh to vertical)" if joint == "hip" else ""))
        ax.set_xlabel("% gait cycle")
        ax.set_ylabel("deg (flexion / dorsiflexion +)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    save_png(fig, path, dpi=110)


def describe(result: dict[str, Any]) -> str:
    lines = [f"# kneetune bench walker ({result['subject']}, {result.get('engine', 'mujoco')})",
             "| mass kg | height m | pace % | fell | limp peak deg | limp duration % | spread deg | jitter sd deg "
             "| slip mm | cycles | knee torque N m/kg |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for p in result["people"]:
        lines.append("| " + " | ".join(str(p[k]) for k in (
            "mass_kg", "height_m", "pace", "fell", "limp_peak_deg_max", "limp_duration_pct_max",
            "limit_cycle_spread_deg", "jitter_sd_deg_max", "slip_mm_max", "cycles",
            "knee_torque_peak_nm_per_kg") if k in p) + " |")
    n = result["normative_rms_deg"]
    lines.append(f"normative RMS [deg]: knee {n['knee']}, hip {n['hip']}, ankle {n['ankle']}")
    tq = result.get("knee_torque_nm_per_kg")
    if tq:
        lines.append("peak commanded knee torque [N m/kg], reference person, every tick of its walks: "
                     + ", ".join(f"{k} {v}" for k, v in tq["walker_by_phase"].items())
                     + f"; largest of any person: {result.get('knee_torque_peak_all_nm_per_kg')}"
                     + f" (bound of the nominal search {tq['search_bound']}, leg cap {tq['leg_cap']}); "
                     + f"human knee in swing {tq['human_swing']} ({tq['human_source']})")
    lines.append(f"continuous cycles/s (CPU): {result['cycles_per_s']} (point-footed adult "
                 f"{result['cycles_per_s_previous_adult']}, ratio {result['cycles_per_s_ratio']}"
                 + (f"; the point-footed adult's physics alone, mujoco.rollout: "
                    f"{result['previous_adult_physics_only_cycles_per_s']})"
                    if "previous_adult_physics_only_cycles_per_s" in result else ")"))
    agree = result.get("engine_agreement")
    if agree:
        lines.append(f"against {agree['against']} in continuous walking over {agree['cycles']} cycles: "
                     + ("fell" if agree["fell"] else
                        f"peaks {agree['peak_diff_deg']} deg (max {agree['max_peak_diff_deg']}), durations "
                        f"{agree['duration_diff_pct']} % (max {agree['max_duration_diff_pct']})"))
    return "\n".join(lines)


#: the pace-regularity cost's extra walks: (height m, pace %), 40 cycles each at the pace's knee
#: impedance; jitter over cycles 15-40 above :data:`JITTER_FREE_DEG` costs ((excess / 0.01 deg)^2).
#: The tallest person at the slowest and the fastest pace bound the knee torque per kg (it grows
#: with height; the stance peaks with the slow pace's first steps, swing's with the fast pace).
PACE_COST_WALKS: tuple[tuple[float, float], ...] = ((1.75, 120.0), (1.55, 100.0), (1.95, 110.0), (1.55, 80.0),
                                                    (1.95, 80.0), (1.95, 120.0))
JITTER_FREE_DEG = 0.07


def pace_regularity_cost(sim_factory: object, subject: Subject, impedance: Impedance,
                         rng: np.random.Generator, *,
                         max_torque_nm_per_kg: float | None = MAX_KNEE_TORQUE_NM_PER_KG,
                         heel_step_scale_nm_per_kg: float | None = None) -> float:
    """``kneetune subject search --cost continuous-paces``: the continuous cost
    (:func:`kneetune.sim.continuous_gait.continuous_cost`) plus the regularity of walks at other
    sizes and paces (:data:`PACE_COST_WALKS`), so that the nominal is regular over the pace range,
    not only at the reference person's own pace.  A fall costs 1000 plus 50 per missing cycle."""
    import dataclasses

    from kneetune.sim.continuous_gait import _wide_range, continuous_cost
    from kneetune.sim.registry import make_physics
    from kneetune.subjects.presets_foot import knee_impedance_at_pace

    cost = continuous_cost(sim_factory, subject, impedance, rng, max_torque_nm_per_kg=max_torque_nm_per_kg,
                           heel_step_scale_nm_per_kg=heel_step_scale_nm_per_kg)
    cycles = 40
    for height, pace in PACE_COST_WALKS:
        person = make_subject(subject.name, mass_kg=subject.body_mass_kg, height_m=height)
        r_k = person.nominal_impedance.to_array()[0, 0] / subject.nominal_impedance.to_array()[0, 0]
        r_b = person.nominal_impedance.to_array()[0, 1] / subject.nominal_impedance.to_array()[0, 1]
        arr = impedance.to_array()
        arr[:, 0] *= r_k
        arr[:, 1] *= r_b
        var = _pace(pace)
        imp = knee_impedance_at_pace(Impedance.from_array(arr), var)
        person = dataclasses.replace(person, nominal_impedance=imp, intact_impedance=imp,
                                     impedance_range=_wide_range(imp))
        phys = make_physics("mujoco", person)
        w = walk_from_start(phys, person, imp, cycles, variation=var)
        phys.close()
        cost += torque_penalty(w, person, max_torque_nm_per_kg) + heel_step_cost(w, person, heel_step_scale_nm_per_kg)
        if w.fell or w.cycles < cycles:
            cost += 1e3 + 50.0 * (cycles - w.cycles)
            continue
        jit = gait_measures(w.window(15)).jitter_sd_deg
        cost += (max(0.0, jit - JITTER_FREE_DEG) / 0.01) ** 2
    return cost
