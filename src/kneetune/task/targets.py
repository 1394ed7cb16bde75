"""Targets of the tuning: per-phase peak angle [rad] and duration [s].

* :func:`reachable_target`: the features of the measured cycle produced by a
  reference impedance of the subject (by default ``subject.nominal_impedance``),
  as the papers' authors did; the tuner never sees that impedance.
* :func:`load_target_toml`: a target given directly as features, one table
  per phase::

      cycle_s = 1.12        # optional: the gait cycle [s]; default the sum of the durations
      [STF]
      peak_deg = 18.1       # or peak_rad
      duration_s = 0.183

Flexion positive (see :mod:`kneetune`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from kneetune.features import KneeFeatures
from kneetune.fileio import angle_rad, phase_tables, read_toml, required
from kneetune.impedance import Impedance
from kneetune.phases import PHASE_NAMES
from kneetune.sim.simulator import Simulator


@dataclass(frozen=True)
class Target:
    """Target features per phase (STF, STE, SWF, SWE)."""

    peaks_rad: tuple[float, float, float, float]
    durations_s: tuple[float, float, float, float]
    source: str
    profile_rad: tuple[float, ...] | None = field(default=None, repr=False)
    cycle_s: float | None = None
    """Target gait cycle duration [s] (duration errors are fractions of it); None: the
    sum of the four durations (the cycle, for transition-based durations)."""

    def __post_init__(self) -> None:
        if len(self.peaks_rad) != 4 or len(self.durations_s) != 4:
            raise ValueError("a target needs 4 peaks and 4 durations (STF, STE, SWF, SWE)")
        if self.cycle_s is not None and not (math.isfinite(self.cycle_s) and 0.2 <= self.cycle_s <= 5.0):
            raise ValueError(f"target cycle_s = {self.cycle_s} must be in [0.2, 5] s")
        for name, d in zip(PHASE_NAMES, self.durations_s, strict=True):
            if not (math.isfinite(d) and d > 0):
                raise ValueError(f"target {name} duration_s = {d} must be positive")
        for name, p in zip(PHASE_NAMES, self.peaks_rad, strict=True):
            if not (math.isfinite(p) and -0.5 <= p <= 2.5):
                raise ValueError(f"target {name} peak = {math.degrees(p):.3g} deg outside [-28.6, 143] deg")

    def peaks(self) -> NDArray[np.float64]:
        return np.asarray(self.peaks_rad, dtype=float)

    def durations(self) -> NDArray[np.float64]:
        return np.asarray(self.durations_s, dtype=float)

    def cycle_duration_s(self) -> float:
        """The target gait cycle [s]."""
        return float(self.cycle_s) if self.cycle_s is not None else float(sum(self.durations_s))

    @classmethod
    def from_features(cls, features: KneeFeatures, source: str, durations: str = "transition") -> Target:
        p = features.peaks_rad()
        d = features.durations_s(durations)
        return cls(
            peaks_rad=(float(p[0]), float(p[1]), float(p[2]), float(p[3])),
            durations_s=(float(d[0]), float(d[1]), float(d[2]), float(d[3])),
            source=source,
            profile_rad=tuple(float(v) for v in features.profile_rad),
            cycle_s=float(features.duration_s),
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "source": self.source,
            "cycle_s": self.cycle_duration_s(),
            **{
                name: {"peak_deg": math.degrees(p), "duration_s": d}
                for name, p, d in zip(PHASE_NAMES, self.peaks_rad, self.durations_s, strict=True)
            },
        }


def reachable_target(sim: Simulator, reference: Impedance | None = None, durations: str = "transition") -> Target:
    """Features of the measured cycle of ``reference`` (default: the subject's
    nominal impedance) on the nominal gait; ValueError if the subject falls."""
    imp = sim.subject.nominal_impedance if reference is None else reference
    res = sim.walk(imp, cycles=1)
    if res.fell or not res.cycles:
        raise ValueError(f"the reference impedance of subject {sim.subject.name!r} does not walk ({res.fall_reason})")
    return Target.from_features(
        res.cycles[0].prosthetic, source=f"reachable:{sim.subject.name}:{sim.backend}", durations=durations
    )


_KEYS = {"peak_deg", "peak_rad", "duration_s"}


def target_from_mapping(data: Mapping[str, Any], source: str, where: str | None = None) -> Target:
    """Target from one table per phase with ``peak_deg`` (or ``peak_rad``) and ``duration_s``,
    and an optional top-level ``cycle_s``; errors start with ``where`` (default ``source``)."""
    try:
        return _target_from_mapping(data, source, where or source)
    except ValueError as exc:
        message = str(exc)
        prefix = where or source
        raise ValueError(message if message.startswith(prefix) else f"{prefix}: {message}") from None


def _target_from_mapping(data: Mapping[str, Any], source: str, where: str) -> Target:
    peaks: list[float] = []
    durations: list[float] = []
    cycle = data.get("cycle_s") if isinstance(data, Mapping) else None
    if cycle is not None and (isinstance(cycle, bool) or not isinstance(cycle, int | float)):
        raise ValueError(f"{where}: cycle_s = {cycle!r} must be a number of seconds")
    if isinstance(data, Mapping) and "cycle_s" in data:
        data = {k: v for k, v in data.items() if k != "cycle_s"}
    for name, table in zip(PHASE_NAMES, phase_tables(data, where, _KEYS), strict=True):
        peaks.append(angle_rad(table, "peak", where, name))
        durations.append(required(table, "duration_s", where, name))
    return Target(
        peaks_rad=(peaks[0], peaks[1], peaks[2], peaks[3]),
        durations_s=(durations[0], durations[1], durations[2], durations[3]),
        source=source,
        cycle_s=None if cycle is None else float(cycle),
    )


def load_target_toml(path: str | Path) -> Target:
    """Target features from a TOML file (one table per phase)."""
    return target_from_mapping(read_toml(path, "target file"), source=f"file:{Path(path)}",
                               where=f"target file {str(path)!r}")
