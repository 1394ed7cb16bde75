"""Where the footed walker walks cleanly: one-parameter scans in continuous walking.

:mod:`kneetune.sim.feasibility` judges one episodic cycle by the clean window of
:mod:`kneetune.sim.clean` (stance flexion peak 8-30 deg), which was set with the first
point-footed walkers, on which a stance peak under 8 deg went with a stance that did not
flex.  The footed walker's nominal stance peak is 8.3 deg, so that window cuts its STF
interval off a little under nominal.  Here a change is judged by what it does to the
footed walker in continuous walking: only the prosthetic (right) knee's impedance
changes, the intact knee keeps the nominal, as in tuning.  A walk of ``cycles`` cycles
from the hand-set start is clean when, over cycles ``settle``.. (the lead-in excluded):

* it does not fall, and every FSM cycle is a gait cycle of both knees (no phase ringing);
* every prosthetic phase lasts at least :data:`~kneetune.sim.clean.MIN_PHASE_S`;
* the stance flexion peak stays under :data:`BUCKLE_DEG` (the clean window's top: a knee
  that flexes further in stance is giving way) and the swing peak inside the clean
  window :data:`~kneetune.sim.clean.SWF_PEAK_DEG`;
* neither foot scuffs: no contact interval of a foot begins and ends while its knee is
  in swing (SWF, SWE), i.e. the foot left the floor, touched it and left it again before
  its heel strike;
* optionally, the commanded knee torque stays under a bound per kg at every tick from cycle
  ``settle`` on (the leg's cap: what the prosthesis can render).

The largest slip of a contact sphere is reported beside, not judged: the no-slip bound
(:data:`SLIP_MAX_MM`) is a target of the walker's contact at nominal, and the heaviest, tallest
person at 120 % pace slips 4.5 mm at nominal already (docs/simulation.md, "The admissible STF
interval (fifth session)").

The stance peak has no lower edge here: a knee that barely flexes in stance (or stays
straight, as a locked prosthetic knee does) still walks; where softening STF stops the
knee flexing at all, the STF phase shortens under the phase minimum, which is caught.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from kneetune.impedance import PARAMETER_SHORT, Impedance, ImpedanceRange
from kneetune.phases import PHASES, Phase
from kneetune.sim.clean import MIN_PHASE_S, STF_PEAK_DEG, SWF_PEAK_DEG
from kneetune.sim.feasibility import FACTORS, OFFSETS_DEG, ParameterScan, clean_run
from kneetune.subjects.model import Subject
from kneetune.subjects.variation import NOMINAL_GAIT, GaitVariation

Array = NDArray[np.float64]
BUCKLE_DEG = STF_PEAK_DEG[1]
SLIP_MAX_MM = 5.0
CYCLES = 40
SETTLE = 10
_SWING = (int(Phase.SWF), int(Phase.SWE))
PHASE_NAMES: tuple[str, ...] = tuple(ph.name for ph in PHASES)


@dataclass(frozen=True)
class FootedWalkCheck:
    """One continuous walk at a prosthetic impedance: what it did and what was unclean."""

    violations: tuple[str, ...]
    cycles: int  #: gait cycles of both knees walked
    stance_peak_deg: float  #: prosthetic STF peak, mean over cycles settle..
    stance_peak_min_deg: float  #: its smallest
    swing_peak_deg: float
    stf_s: float  #: mean STF duration
    scuffs: int  #: foot contact intervals begun and ended in the own knee's swing (both feet)
    slip_mm: float  #: the largest net slip of any contact interval
    torque_nm_per_kg: float  #: the largest commanded knee torque, both knees, every tick from cycle settle
    jitter_deg: float  #: the largest cycle-to-cycle sd of a prosthetic peak

    @property
    def clean(self) -> bool:
        return not self.violations


def scuffs(phase: NDArray[np.int8], touching: NDArray[np.bool_], t_s: Array, t_from_s: float) -> int:
    """Contact intervals of one foot (``touching``: (n, spheres)) that begin and end while its
    knee's ``phase`` is in swing, counted from ``t_from_s``."""
    on: NDArray[np.bool_] = np.asarray(touching.any(axis=1), dtype=bool)
    swing = np.isin(phase, _SWING)
    n = 0
    start = -1
    for i in range(1, len(on)):
        if on[i] and not on[i - 1]:
            start = i
        elif not on[i] and on[i - 1] and start >= 0:
            if t_s[start] >= t_from_s and bool(swing[start:i + 1].all()):
                n += 1
            start = -1
    return n


def check_walk(subject: Subject, impedance: Impedance, *, cycles: int = CYCLES, settle: int = SETTLE,
               variation: GaitVariation = NOMINAL_GAIT,
               max_torque_nm_per_kg: float | None = None) -> FootedWalkCheck:
    """Walk ``subject`` (footed, MuJoCo, probed) with ``impedance`` on the prosthetic knee and its
    intact impedance on the other; see the module docstring."""
    from kneetune.sim.continuous_gait import peak_torque_by_phase
    from kneetune.sim.foot_probe import SPHERES, ProbedFootPhysics
    from kneetune.sim.runner import run_episode

    if subject.foot is None:
        raise ValueError(f"subject {subject.name!r} has no feet: the continuous scan is for the footed walker")
    wide = dataclasses.replace(subject, impedance_range=ImpedanceRange.around(
        impedance, low_factor=0.01, high_factor=100.0, equilibrium_margin_rad=1.0))
    phys = ProbedFootPhysics(wide)
    period = subject.hip.period_s * variation.period_scale
    try:
        ep = run_episode(phys, wide, impedance, complete_cycles=cycles, t_max_s=(cycles + 3) * 1.5 * period,
                         variation=variation, need_intact=True)
        rec = phys.record()
    finally:
        phys.close()
    cyc = [c for c in ep.cycles if c.intact is not None]
    out: list[str] = []
    if ep.fell:
        out.append(f"fell ({ep.fall_reason}) after {len(cyc)} cycles")
    elif len(cyc) < cycles:
        out.append(f"{cycles - len(cyc)} of {cycles} FSM cycles without both knees' gait cycles")
    measured = cyc[settle:]
    nan = math.nan
    tr = ep.trace
    start_torque = float(peak_torque_by_phase(tr).max()) / subject.body_mass_kg if tr.t_s.size else nan
    if not measured:
        if not out:
            out.append("no cycle to measure")
        return FootedWalkCheck(tuple(out), len(cyc), nan, nan, nan, nan, 0, nan, start_torque, nan)
    peaks = np.array([np.degrees(c.prosthetic.peaks_rad()) for c in measured])
    durations = np.array([c.prosthetic.durations_s() for c in measured])
    shortest = float(durations.min())
    if shortest < MIN_PHASE_S - 1e-9:
        ph = PHASES[int(np.argmin(durations.min(axis=0)))].name
        out.append(f"{ph} lasts {shortest * 1000:.0f} ms < {MIN_PHASE_S * 1000:.0f} ms")
    stf, swf = peaks[:, int(Phase.STF)], peaks[:, int(Phase.SWF)]
    if stf.max() > BUCKLE_DEG:
        out.append(f"knee buckles: stance peak {stf.max():.1f} deg > {BUCKLE_DEG:g} deg")
    lo, hi = SWF_PEAK_DEG
    if not (lo <= swf.min() and swf.max() <= hi):
        out.append(f"swing peak {swf.min():.1f}-{swf.max():.1f} deg outside [{lo:g}, {hi:g}] deg")
    t_from = measured[0].prosthetic.start_s
    # the limit cycle's torque: the hand-set start's knee rate through STF's damping is not the gait's
    settled = tr.t_s >= t_from
    torque = float(np.abs(tr.torque_nm[settled]).max()) / subject.body_mass_kg
    if rec.touching.shape != (tr.t_s.size, len(SPHERES)):
        raise RuntimeError(f"foot record of {rec.touching.shape} ticks x spheres does not match the trace's "
                           f"{tr.t_s.size} ticks")
    # SPHERES: right heel, right toe (the prosthetic side, knee 0), left heel, left toe (knee 1)
    n_scuff = sum(scuffs(tr.phase[:, side], rec.touching[:, 2 * side:2 * side + 2], tr.t_s, t_from)
                  for side in (0, 1))
    if n_scuff:
        out.append(f"{n_scuff} foot scuffs in swing")
    slips = rec.slips_m(t_from)
    slip = float(slips.max() * 1000.0) if slips.size else nan
    if max_torque_nm_per_kg is not None and torque > max_torque_nm_per_kg:
        out.append(f"knee torque {torque:.2f} N m/kg > {max_torque_nm_per_kg:g} N m/kg")
    jitter = float(peaks.std(axis=0, ddof=1).max()) if len(peaks) > 1 else nan
    return FootedWalkCheck(tuple(out), len(cyc), float(stf.mean()), float(stf.min()), float(swf.mean()),
                           float(durations[:, int(Phase.STF)].mean()), n_scuff, slip, torque, jitter)


@dataclass(frozen=True)
class FootedScan:
    scan: ParameterScan
    checks: tuple[FootedWalkCheck, ...]


def scan_footed_ranges(subject: Subject, *, phases: tuple[str, ...] = PHASE_NAMES,
                       cycles: int = CYCLES, settle: int = SETTLE,
                       max_torque_nm_per_kg: float | None = None) -> list[FootedScan]:
    """Scan each parameter of ``phases`` alone around the nominal (the grid of
    :mod:`kneetune.sim.feasibility`) with :func:`check_walk`; the clean interval is the run of
    clean walks that contains nominal."""
    base = subject.nominal_impedance.to_array()
    out = []
    names = list(PHASE_NAMES)
    for ph in phases:
        i = names.index(ph)
        for j, name in enumerate(PARAMETER_SHORT):
            values = (tuple(base[i, j] * f for f in FACTORS) if j < 2
                      else tuple(base[i, j] + math.radians(o) for o in OFFSETS_DEG))
            checks = []
            for v in values:
                arr = base.copy()
                arr[i, j] = v
                checks.append(check_walk(subject, Impedance.from_array(arr), cycles=cycles, settle=settle,
                                         max_torque_nm_per_kg=max_torque_nm_per_kg))
            flags = [c.clean for c in checks]
            lo, hi = clean_run(flags, FACTORS.index(1.0) if j < 2 else OFFSETS_DEG.index(0.0))
            scan = ParameterScan(ph, name, values, tuple(flags), values[lo], values[hi])
            out.append(FootedScan(scan, tuple(checks)))
    return out


def format_footed_scans(scans: list[FootedScan], nominal: Impedance) -> str:
    """Markdown: the clean interval of each parameter, then every walk of the scan (what broke it)."""
    from kneetune.sim.feasibility import format_scans

    lines = [format_scans([s.scan for s in scans], nominal), "",
             "| phase | parameter | value | clean | stance peak deg (min) | STF ms | swing peak deg | scuffs "
             "| slip mm | torque N m/kg | jitter deg | why not clean |",
             "|---|---|---:|---|---|---:|---:|---:|---:|---:|---:|---|"]
    arr = nominal.to_array()
    names = [p.name for p in PHASES]
    for s in scans:
        i, j = names.index(s.scan.phase), PARAMETER_SHORT.index(s.scan.parameter)
        for v, c in zip(s.scan.values, s.checks, strict=True):
            label = f"x{v / arr[i, j]:.2f}" if j < 2 else f"{math.degrees(v - arr[i, j]):+.0f}"
            lines.append(f"| {s.scan.phase} | {s.scan.parameter} | {label} | {'yes' if c.clean else 'no'} | "
                         f"{c.stance_peak_deg:.1f} ({c.stance_peak_min_deg:.1f}) | {c.stf_s * 1000:.0f} | "
                         f"{c.swing_peak_deg:.1f} | "
                         f"{c.scuffs} | {c.slip_mm:.2f} | {c.torque_nm_per_kg:.2f} | {c.jitter_deg:.3f} | "
                         f"{'; '.join(c.violations)} |")
    return "\n".join(lines)
