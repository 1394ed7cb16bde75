"""Where a subject walks cleanly: one-parameter-at-a-time scans around nominal.

Used to derive (and to test) each preset's admissible impedance range: for
each of the 12 parameters, the nominal impedance is changed in that parameter
alone over a grid (K and B by factors, theta_e by offsets) and each point is
walked episodically; the clean interval is the contiguous run of clean cycles
(:func:`kneetune.sim.clean.clean_cycle_violations`) that contains nominal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from kneetune.impedance import PARAMETER_SHORT, Impedance, ImpedanceRange
from kneetune.phases import PHASES
from kneetune.sim.clean import clean_cycle_violations
from kneetune.sim.simulator import Simulator
from kneetune.subjects.model import Subject

FACTORS = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.25, 1.5, 1.75, 2.0, 2.5, 3.0, 4.0, 5.0)
OFFSETS_DEG = tuple(float(x) for x in range(-30, 31, 3))


@dataclass(frozen=True)
class ParameterScan:
    phase: str
    parameter: str
    values: tuple[float, ...]
    clean: tuple[bool, ...]
    low: float  #: clean interval around nominal (same unit as values)
    high: float


def _clean(sim: Simulator, imp: Impedance) -> bool:
    r = sim.walk(imp, cycles=1)
    return (not r.fell) and bool(r.cycles) and not clean_cycle_violations(r.cycles[0].prosthetic)


def scan_ranges(sim_factory: object, subject: Subject) -> list[ParameterScan]:
    """Scan every parameter; ``sim_factory(subject) -> Simulator``."""
    nominal = subject.nominal_impedance
    wide = replace(subject, impedance_range=ImpedanceRange.around(
        nominal, low_factor=0.01, high_factor=100.0, equilibrium_margin_rad=1.0))
    sim: Simulator = sim_factory(wide)  # type: ignore[operator]
    out = []
    base = nominal.to_array()
    for i, ph in enumerate(PHASES):
        for j, name in enumerate(PARAMETER_SHORT):
            if j < 2:
                values = tuple(base[i, j] * f for f in FACTORS)
            else:
                values = tuple(base[i, j] + math.radians(o) for o in OFFSETS_DEG)
            flags = []
            for v in values:
                arr = base.copy()
                arr[i, j] = v
                flags.append(_clean(sim, Impedance.from_array(arr)))
            lo, hi = clean_run(flags, FACTORS.index(1.0) if j < 2 else OFFSETS_DEG.index(0.0))
            out.append(ParameterScan(ph.name, name, values, tuple(flags), values[lo], values[hi]))
    return out


def clean_run(flags: list[bool], centre: int) -> tuple[int, int]:
    """First and last index of the run of clean values around ``centre`` (the nominal's)."""
    lo = hi = centre
    while lo > 0 and flags[lo - 1]:
        lo -= 1
    while hi < len(flags) - 1 and flags[hi + 1]:
        hi += 1
    return lo, hi


def format_scans(scans: list[ParameterScan], nominal: Impedance) -> str:
    """Markdown table of the clean intervals (K, B as factors of nominal; theta_e in deg)."""
    arr = nominal.to_array()
    lines = ["| phase | parameter | nominal | clean from | clean to |", "|---|---|---:|---:|---:|"]
    for s in scans:
        i = [p.name for p in PHASES].index(s.phase)
        j = PARAMETER_SHORT.index(s.parameter)
        if j < 2:
            lines.append(f"| {s.phase} | {s.parameter} | {arr[i, j]:.4g} | x{s.low / arr[i, j]:.2f} | "
                         f"x{s.high / arr[i, j]:.2f} |")
        else:
            lines.append(f"| {s.phase} | theta_e [deg] | {math.degrees(arr[i, j]):.2f} | "
                         f"{math.degrees(s.low - arr[i, j]):+.0f} | {math.degrees(s.high - arr[i, j]):+.0f} |")
    return "\n".join(lines)


def clean_fraction(scans: list[ParameterScan]) -> float:
    return float(np.mean([np.mean(s.clean) for s in scans]))
