"""A fake walking simulator for the tuning tests (no physics).

A smooth, mildly nonlinear, coupled map from the 12 impedance parameters to
the four phases' peaks and durations, with a fall region, durations in steps
of one 300 Hz control tick, optional deterministic roughness and optional
use of :class:`GaitVariation`.  Built on a real subject's nominal impedance
and admissible range.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

import numpy as np

from kneetune.features import PROFILE_POINTS, GaitCycle, KneeFeatures, PhaseFeatures
from kneetune.impedance import Impedance
from kneetune.sim.results import EvaluationMode, WalkResult
from kneetune.subjects import Subject, make_subject
from kneetune.subjects.variation import GaitVariation

P0 = np.array([0.316, 0.09, 1.045, 0.05])  # nominal peaks [rad]
D0 = np.array([0.183, 0.363, 0.280, 0.293])  # nominal durations [s]
TICK = 1.0 / 300.0


@dataclass
class FakeSimulator:
    """Simulator protocol on an analytic feature map."""

    subject_: Subject = field(default_factory=lambda: make_subject("tutorial"))
    roughness_rad: float = 0.0
    fall_peak_rad: float = 0.30
    calls: list[Impedance] = field(default_factory=list)
    variations: list[GaitVariation | None] = field(default_factory=list)

    @property
    def backend(self) -> str:
        return "fake"

    @property
    def subject(self) -> Subject:
        return self.subject_

    def features(self, impedance: Impedance, variation: GaitVariation | None) -> tuple[np.ndarray, np.ndarray]:
        nom = self.subject_.nominal_impedance.to_array()
        a = impedance.to_array()
        dk = (a[:, 0] - nom[:, 0]) / nom[:, 0]
        db = (a[:, 1] - nom[:, 1]) / nom[:, 1]
        dth = a[:, 2] - nom[:, 2]
        own = 0.5 * dth + 0.04 * db - 0.015 * dk + 0.4 * dth**2
        prev = np.roll(own, 1)
        peaks = P0 + own + 0.2 * prev
        rel = 1.0 + 0.35 * dth - 0.06 * db + 0.02 * dk + 0.1 * np.roll(dth, 1)
        durs = D0 * np.clip(rel, 0.5, 1.5)
        durs = durs * D0.sum() / durs.sum()  # the cycle length follows the hip period
        if self.roughness_rad > 0:
            h = hashlib.sha256(np.round(a, 12).tobytes()).digest()
            r = np.random.default_rng(int.from_bytes(h[:8], "little"))
            peaks = peaks + r.uniform(-self.roughness_rad, self.roughness_rad, 4)
        if variation is not None:
            peaks = peaks + variation.offset_rad + 0.1 * (variation.amplitude_scale - 1.0)
            durs = durs * variation.period_scale
        durs = np.maximum(np.round(durs / TICK), 1) * TICK
        return peaks, durs

    def walk(
        self,
        impedance: Impedance,
        *,
        cycles: int = 1,
        mode: EvaluationMode = EvaluationMode.EPISODIC,
        variation: GaitVariation | None = None,
        keep_traces: bool = False,
    ) -> WalkResult:
        self.subject_.impedance_range.validate(impedance)
        self.calls.append(impedance)
        self.variations.append(variation)
        peaks, durs = self.features(impedance, variation)
        fell = bool(np.any(np.abs(peaks - P0) > self.fall_peak_rad))
        if fell:
            return WalkResult("fake", self.subject_.name, mode, (), True, "peak error", 0.0)
        knee = _knee(peaks, durs)
        cyc = GaitCycle(0, knee, None, (0.0, knee.duration_s), (1.0, 1.0))
        return WalkResult("fake", self.subject_.name, mode, tuple(cyc for _ in range(cycles)), False, None, 0.0)


def _knee(peaks: np.ndarray, durs: np.ndarray) -> KneeFeatures:
    t = np.concatenate([[0.0], np.cumsum(durs)])
    tp = np.array([0.0, *(t[:-1] + 0.6 * durs), t[-1]])
    vp = np.array([0.05, *peaks, 0.05])
    grid = np.linspace(0.0, t[-1], PROFILE_POINTS)
    phases = tuple(PhaseFeatures(float(p), float(d)) for p, d in zip(peaks, durs, strict=True))
    return KneeFeatures(phases, 0.0, float(t[-1]), np.interp(grid, tp, vp))  # type: ignore[arg-type]


def fake_factory(subject: Subject, **measurement: object) -> FakeSimulator:
    """Picklable simulator factory for the experiment tests (the measurement options
    of the real simulators, e.g. ``start``, do not apply to the analytic map)."""
    del measurement
    return FakeSimulator(subject_=subject)


def rough_fake_factory(subject: Subject, **measurement: object) -> FakeSimulator:
    del measurement
    return FakeSimulator(subject_=subject, roughness_rad=0.003)
