"""Continuous walking at the nominal impedance: falls and the drift of every feature.

``kneetune bench continuous`` walks each preset ``cycles`` consecutive gait
cycles at its nominal impedance on the continuous simulator
(:class:`~kneetune.sim.continuous.ContinuousSimulator`, from the nominal heel
strike), on the tracking experiment's contact and on the preset's
(:meth:`~kneetune.subjects.model.Subject.with_contact`), and reports, per
knee and feature, the mean and standard deviation over all cycles and the
change of the mean from the first to the last tenth of the walk (the
drift), with the falls and the CPU time per cycle.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from kneetune.phases import PHASE_NAMES
from kneetune.report.benchmarks_md import section_preamble, update_section
from kneetune.sim.continuous import make_continuous_simulator
from kneetune.subjects import make_subject

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Drift:
    """Feature statistics of one continuous walk (peaks in deg, durations in ms)."""

    subject: str
    backend: str
    contact: str  #: the contact variant (tracking, preset)
    cycles: int
    falls: int
    cpu_ms_per_cycle: float  #: process CPU time (robust to a shared machine's load)
    #: (knee, quantity) -> (4,) per phase; knee in prosthetic/intact, quantity in peak_deg/duration_ms
    mean: dict[str, list[float]] = field(default_factory=dict)
    sd: dict[str, list[float]] = field(default_factory=dict)
    drift: dict[str, list[float]] = field(default_factory=dict)
    cycle_s_mean: float = math.nan
    cycle_s_sd: float = math.nan

    def to_dict(self) -> dict[str, Any]:
        return {
            "subject": self.subject, "backend": self.backend, "contact": self.contact, "cycles": self.cycles,
            "falls": self.falls,
            "cpu_ms_per_cycle": self.cpu_ms_per_cycle, "cycle_s_mean": self.cycle_s_mean,
            "cycle_s_sd": self.cycle_s_sd, "mean": self.mean, "sd": self.sd, "drift": self.drift,
        }

    def describe(self) -> str:
        pm = self.mean["prosthetic_peak_deg"]
        ps = self.sd["prosthetic_peak_deg"]
        return (f"{self.subject} ({self.backend}, {self.contact} contact): {self.cycles} cycles, {self.falls} falls, "
                f"{self.cpu_ms_per_cycle:.1f} ms CPU/cycle; prosthetic peaks "
                + ", ".join(f"{n} {m:.2f} +- {s:.2f}" for n, m, s in zip(PHASE_NAMES, pm, ps, strict=True))
                + " deg")


def drift(subject: str, backend: str = "mujoco", cycles: int = 500, contact: str = "tracking") -> Drift:
    """Walk ``cycles`` cycles of ``subject`` on its ``contact`` at its nominal impedance and measure the drift."""
    s = make_subject(subject).with_contact(contact)
    sim = make_continuous_simulator(backend, s)
    imp = s.nominal_impedance
    rows: dict[str, list[Array]] = {k: [] for k in ("prosthetic_peak_deg", "prosthetic_duration_ms",
                                                      "intact_peak_deg", "intact_duration_ms")}
    length: list[float] = []
    t0 = time.process_time()
    for _ in range(cycles):
        res = sim.walk(imp)
        if res.fell or not res.cycles:
            continue
        c = res.cycles[0]
        length.append(c.duration_s)
        for knee, f in (("prosthetic", c.prosthetic), ("intact", c.intact)):
            if f is None:
                continue
            rows[f"{knee}_peak_deg"].append(np.degrees(f.peaks_rad()))
            rows[f"{knee}_duration_ms"].append(1000.0 * f.durations_s())
    cpu = (time.process_time() - t0) / cycles * 1000.0
    mean, sd, dr = {}, {}, {}
    for key, vals in rows.items():
        a = np.array(vals).reshape(-1, 4)
        tenth = max(1, len(a) // 10)
        mean[key] = a.mean(axis=0).tolist() if len(a) else [math.nan] * 4
        sd[key] = a.std(axis=0, ddof=1).tolist() if len(a) > 1 else [math.nan] * 4
        dr[key] = (a[-tenth:].mean(axis=0) - a[:tenth].mean(axis=0)).tolist() if len(a) else [math.nan] * 4
    return Drift(s.name, backend, contact, cycles, sim.falls, cpu, mean, sd, dr,
                 float(np.mean(length)) if length else math.nan,
                 float(np.std(length, ddof=1)) if len(length) > 1 else math.nan)


def markdown(rows: list[Drift], command: str) -> str:
    lines = ["## Continuous walking at the nominal impedance", "", section_preamble(command),
             "Mean +- sd over all cycles, and drift (mean of the last tenth minus mean of the first tenth); "
             "peaks in deg, durations (transition definition) in ms.  The last rows are the tracking error "
             "of eq. (8) at the nominal impedance: on the preset's contact the walker limps, on the tracking "
             "contact it does not (MuJoCo; docs/tracking.md, \"The tracking walker\").", ""]
    for r in rows:
        lines += [f"**{r.subject}** ({r.backend}, {r.contact} contact): {r.cycles} cycles, {r.falls} falls, cycle "
                  f"{r.cycle_s_mean:.4f} +- {r.cycle_s_sd:.4f} s, {r.cpu_ms_per_cycle:.1f} ms of CPU per cycle "
                  "(with the intact look-ahead)", "",
                  "| knee | feature | " + " | ".join(PHASE_NAMES) + " |", "|---|---|---|---|---|---|"]
        for key in r.mean:
            knee, quantity = key.split("_", 1)
            cells = [f"{m:.2f} +- {s:.2f} ({d:+.2f})" for m, s, d in zip(r.mean[key], r.sd[key], r.drift[key],
                                                                          strict=True)]
            lines.append(f"| {knee} | {quantity.replace('_', ' ')} | " + " | ".join(cells) + " |")
        for quantity in ("peak_deg", "duration_ms"):
            diff = np.subtract(r.mean[f"prosthetic_{quantity}"], r.mean[f"intact_{quantity}"])
            lines.append(f"| prosthetic - intact | {quantity.replace('_', ' ')} | "
                         + " | ".join(f"{d:+.2f}" for d in diff) + " |")
        lines.append("")
    return "\n".join(lines)


def write_drift_section(path: str | Path, rows: list[Drift], command: str) -> Path:
    return update_section(path, "continuous", markdown(rows, command))
