"""Cross-engine agreement: the same subject and impedance on two backends."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from kneetune.impedance import Impedance
from kneetune.phases import PHASE_NAMES
from kneetune.sim.registry import make_simulator
from kneetune.subjects.model import Subject

#: agreement tolerances of the cross-engine conformance test: chosen from the
#: measured differences (docs/simulation.md), never wider than 5 deg / 15 %.
PEAK_TOLERANCE_DEG = 5.0
DURATION_TOLERANCE_FRAC = 0.15


@dataclass(frozen=True)
class EngineComparison:
    subject: str
    backends: tuple[str, str]
    peaks_deg: tuple[tuple[float, ...], tuple[float, ...]]
    durations_s: tuple[tuple[float, ...], tuple[float, ...]]
    cycle_s: tuple[float, float]

    @property
    def peak_diff_deg(self) -> NDArray[np.float64]:
        diff: NDArray[np.float64] = np.subtract(self.peaks_deg[1], self.peaks_deg[0], dtype=float)
        return diff

    @property
    def duration_diff_frac(self) -> NDArray[np.float64]:
        a = np.asarray(self.durations_s[0], dtype=float)
        b = np.asarray(self.durations_s[1], dtype=float)
        return np.asarray((b - a) / a, dtype=float)

    def within(self, peak_deg: float = PEAK_TOLERANCE_DEG, duration_frac: float = DURATION_TOLERANCE_FRAC) -> bool:
        return bool(np.all(np.abs(self.peak_diff_deg) <= peak_deg)
                    and np.all(np.abs(self.duration_diff_frac) <= duration_frac))

    def markdown_rows(self) -> list[str]:
        rows = []
        a, b = self.backends
        for i, ph in enumerate(PHASE_NAMES):
            rows.append(
                f"| {self.subject} | {ph} | {self.peaks_deg[0][i]:.1f} | {self.peaks_deg[1][i]:.1f} | "
                f"{self.peak_diff_deg[i]:+.1f} | {self.durations_s[0][i] * 1000:.0f} | "
                f"{self.durations_s[1][i] * 1000:.0f} | {100 * self.duration_diff_frac[i]:+.1f} % |"
            )
        del a, b
        return rows


def compare_engines(subject: Subject, impedance: Impedance | None = None,
                    backends: tuple[str, str] = ("mujoco", "opensim")) -> EngineComparison:
    """Walk one episodic cycle on each backend; raises ValueError if either falls."""
    imp = subject.nominal_impedance if impedance is None else impedance
    peaks, durs, cyc = [], [], []
    for b in backends:
        res = make_simulator(b, subject).walk(imp, cycles=1)
        if res.fell or not res.cycles:
            raise ValueError(f"{subject.name} fell on {b}: {res.fall_reason}")
        k = res.cycles[0].prosthetic
        peaks.append(tuple(float(x) for x in np.degrees(k.peaks_rad())))
        durs.append(tuple(float(x) for x in k.durations_s()))
        cyc.append(k.duration_s)
    return EngineComparison(subject.name, backends, (peaks[0], peaks[1]), (durs[0], durs[1]), (cyc[0], cyc[1]))
