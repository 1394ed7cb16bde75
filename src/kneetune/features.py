"""Gait features of one gait cycle: the one definition used everywhere.

Definitions (flexion-positive knee angle, see :mod:`kneetune`; times in s):

* A **gait cycle** of a knee starts at the entry of its STF phase (its heel
  strike, the FSM's SWE -> STF transition) and ends at the next one.
* **Transition times** are estimated within the control tick
  (:func:`transition_time`).  The FSM switches at the tick at which its
  predicate becomes true; the transition time is where the signal whose
  threshold crossing made the predicate true crossed its threshold between
  the previous tick and this one, by linear interpolation: for STF -> STE
  and SWF -> SWE the last of knee angle, knee rate, smoothed rate and (STF)
  other-foot force to cross.  A foot strike (SWE -> STF, the heel strike;
  STE -> SWF, the other foot's) is a force crossing 0.5 N within microns of
  penetration while rising to tens of body weights within the tick, so its
  crossing is the foot's touchdown, estimated from the foot's height above
  the ground when the signals carry it (the simulator's do), from the force
  otherwise.  The FSM itself is unchanged: this measures when its events
  happened, not when the torque switches.
* **Peak** [rad]: the extreme knee angle over the phase's interval, from its
  entry to its exit transition (the maximum for STF and SWF, flexion peaks;
  the minimum for STE and SWE, extension troughs): the extreme sample
  refined by the parabola through it and its two neighbours (value and
  time, :func:`parabolic_extremum`), or the interpolated angle at an end of
  the interval when the knee is still rising (falling) there
  (:func:`phase_extremum`).
* **Phase duration**, two definitions (:class:`DurationDefinition`):

  - ``transition``: from the phase's entry transition to its exit
    transition.  The four add up to the cycle.
  - ``peak_to_peak`` (the authors' programs and the FPI paper, Sec. II-B:
    "the time interval between two consecutive peaks"): STF from the heel
    strike to the STF peak, then STF peak to STE peak, STE peak to SWF
    peak, SWF peak to SWE peak.

  ``transition`` is the default, here and in the tuning protocol: over
  fine single-parameter sweeps around the nominal (docs/simulation.md,
  "Sub-tick timing") it is the smoother of the two in every phase of both
  presets (largest jump between neighbouring points 0.2-2.5 ms, RMS second
  difference 0.04-1.1 ms), and ``peak_to_peak``
  is not continuous where a trough has two minima of nearly equal depth
  (the adult's STE along STE K and theta_e: jumps of 95-99 ms).  A flat
  peak's time is ill-conditioned; a threshold crossing of a fast-moving
  signal is not.
* **Profile**: the knee angle over the cycle resampled (linear
  interpolation) to 101 points, 0 % to 100 % of the cycle.
* The **intact** knee's features for a prosthetic cycle are those of the
  intact knee's own cycle (from its own heel strike) that starts within the
  prosthetic cycle, i.e. about half a gait later: the target of the dHDP
  tracking paper is the intact knee half a gait ahead.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from kneetune.phases import PHASES, Phase

if TYPE_CHECKING:  # subjects.model imports sim.results, which imports this module
    from kneetune.phases import FsmThresholds

PROFILE_POINTS = 101


class DurationDefinition(StrEnum):
    """Which phase duration :meth:`KneeFeatures.durations_s` returns (see the module docstring)."""

    TRANSITION = "transition"  #: entry to exit transition (interpolated)
    PEAK_TO_PEAK = "peak_to_peak"  #: heel strike to STF peak, then peak to peak (the authors')


@dataclass(frozen=True)
class PhaseFeatures:
    peak_rad: float
    duration_s: float  #: entry to exit transition (``transition`` definition)
    peak_time_s: float = math.nan  #: time of the peak (same clock as the trace)
    #: ``peak_to_peak`` duration: from the previous phase's peak (STF: the heel strike) to this peak
    peak_to_peak_s: float = math.nan

    @property
    def peak_deg(self) -> float:
        return math.degrees(self.peak_rad)


@dataclass(frozen=True)
class KneeFeatures:
    """Features of one knee over one gait cycle."""

    phases: tuple[PhaseFeatures, PhaseFeatures, PhaseFeatures, PhaseFeatures]
    start_s: float  #: time of the heel strike that starts the cycle
    duration_s: float
    profile_rad: NDArray[np.float64]  #: knee angle at 0..100 % of the cycle (101 points)

    def __getitem__(self, phase: Phase) -> PhaseFeatures:
        return self.phases[int(phase)]

    def peaks_rad(self) -> NDArray[np.float64]:
        return np.array([p.peak_rad for p in self.phases])

    def durations_s(self, definition: DurationDefinition | str = DurationDefinition.TRANSITION) -> NDArray[np.float64]:
        """Phase durations [s] under ``definition`` (``transition`` or ``peak_to_peak``)."""
        try:
            d = DurationDefinition(definition)
        except ValueError:
            raise ValueError(
                f"duration definition {definition!r} is not one of {', '.join(DurationDefinition)}"
            ) from None
        if d is DurationDefinition.TRANSITION:
            return np.array([p.duration_s for p in self.phases])
        return np.array([p.peak_to_peak_s for p in self.phases])

    def to_dict(self) -> dict[str, dict[str, float]]:
        return {
            ph.name: {"peak_deg": f.peak_deg, "duration_s": f.duration_s}
            for ph, f in zip(PHASES, self.phases, strict=True)
        }


@dataclass(frozen=True)
class GaitCycle:
    """One prosthetic gait cycle with the intact knee's matching cycle."""

    index: int  #: index of the complete prosthetic cycle within its run (0 = first)
    prosthetic: KneeFeatures
    intact: KneeFeatures | None
    heel_strikes_s: tuple[float, float]  #: prosthetic heel strikes that bound the cycle
    peak_foot_force_n: tuple[float, float]  #: max vertical force (prosthetic, intact foot)

    @property
    def duration_s(self) -> float:
        return self.prosthetic.duration_s

    def to_dict(self) -> dict[str, object]:
        return {
            "duration_s": self.duration_s,
            "prosthetic": self.prosthetic.to_dict(),
            "intact": self.intact.to_dict() if self.intact is not None else None,
        }


@dataclass(frozen=True)
class KneeSignals:
    """One knee's control-rate samples: row ``i`` holds the sensors at
    ``t_s[i]`` and the FSM phase after the update at ``t_s[i]``."""

    t_s: NDArray[np.float64]
    theta_rad: NDArray[np.float64]
    rate_rad_per_s: NDArray[np.float64]
    smoothed_rate_rad_per_s: NDArray[np.float64]  #: the FSM's smoothed rate after the update
    phase: NDArray[np.int8]
    own_force_n: NDArray[np.float64]  #: vertical force on this leg's foot
    other_force_n: NDArray[np.float64]  #: vertical force on the other foot
    #: height of this leg's / the other leg's foot sphere above the ground [m]
    #: (negative: penetrating); None: contact times from the forces alone
    own_clearance_m: NDArray[np.float64] | None = None
    other_clearance_m: NDArray[np.float64] | None = None


def heel_strike_indices(phase: NDArray[np.int8]) -> NDArray[np.intp]:
    """Sample indices at which the FSM enters STF (from SWE)."""
    prev = phase[:-1]
    cur = phase[1:]
    return np.flatnonzero((cur == Phase.STF) & (prev == Phase.SWE)) + 1


def _crossing(x0: float, x1: float, level: float) -> float:
    """Fraction in [0, 1] of the way from ``x0`` to ``x1`` at which ``level`` is crossed."""
    if x1 == x0:
        return 1.0
    return min(1.0, max(0.0, (level - x0) / (x1 - x0)))


#: how many samples before a registered foot strike :func:`_touchdown_time` may look back
TOUCHDOWN_LOOKBACK = 2


def _touchdown_time(t_s: NDArray[np.float64], h: NDArray[np.float64], i: int) -> float:
    """When a foot whose clearance is ``h`` reached the ground, for a strike
    registered at sample ``i``: from the last airborne sample ``k`` before
    ``i`` (at most ``TOUCHDOWN_LOOKBACK`` back: a load cell registers a foot
    that entered the ground late in a tick only at the next one), its height
    extrapolated with its descent rate (the backward difference), within
    ``[t_s[k], t_s[k + 1]]``; without a descent rate the linear
    interpolation of the height."""
    k = i - 1
    while k > i - 1 - TOUCHDOWN_LOOKBACK and k > 0 and float(h[k]) <= 0.0:
        k -= 1
    h0 = float(h[k])
    t0, t1 = float(t_s[k]), float(t_s[k + 1])
    if h0 <= 0.0:
        return t0
    if k >= 1 and float(h[k - 1]) > h0:
        frac = h0 / (float(h[k - 1]) - h0)
    else:
        h1 = float(h[k + 1])
        frac = _crossing(h0, h1, 0.0) if h1 < h0 else 1.0
    return t0 + min(1.0, frac) * (t1 - t0)


def transition_time(sig: KneeSignals, th: FsmThresholds, i: int) -> float:
    """Interpolated time of the FSM transition registered at sample ``i``.

    The predicate that the FSM found true at ``t_s[i]`` (leaving phase
    ``phase[i - 1]``) is a conjunction of threshold conditions; each one
    that was false at ``i - 1`` crossed its threshold in between, at the
    linear interpolation of its signal, and the predicate became true at
    the last of those crossings.  A sample 0, or a predicate already true at
    ``i - 1`` (the phase entered only there), gives ``t_s[i - 1]``
    (``t_s[0]`` for sample 0).

    A foot strike (heel strike ends SWE; the other foot's strike ends STE)
    is a force rising through ``force_on_n`` (0.5 N) within microns of
    penetration, from zero to tens of body weights within one tick: the
    force's linear interpolation would put every strike at the previous
    tick.  With the foot's clearance in the signals the strike time is when
    the foot reaches the ground instead (:func:`_touchdown_time`)."""
    if i <= 0:
        return float(sig.t_s[0])
    j = i - 1
    leaving = int(sig.phase[j])
    t0 = float(sig.t_s[j])
    tick = float(sig.t_s[i]) - t0
    strike: NDArray[np.float64] | None = None
    # (signal, threshold, rises): the condition is "signal > threshold" if
    # it rises into truth, "signal <= threshold" otherwise
    conds: tuple[tuple[NDArray[np.float64], float, bool], ...]
    if leaving == Phase.STF:
        conds = (
            (sig.theta_rad, th.stance_flexion_min_rad, True),
            (sig.rate_rad_per_s, th.rate_threshold_rad_per_s, False),
            (sig.smoothed_rate_rad_per_s, th.rate_threshold_rad_per_s, False),
            (sig.other_force_n, th.force_off_n, False),
        )
    elif leaving == Phase.STE:
        conds = ((sig.other_force_n, th.force_on_n, True),)
        strike = sig.other_clearance_m
    elif leaving == Phase.SWF:
        conds = (
            (sig.theta_rad, th.swing_flexion_min_rad, True),
            (sig.rate_rad_per_s, th.rate_threshold_rad_per_s, False),
            (sig.smoothed_rate_rad_per_s, th.rate_threshold_rad_per_s, False),
        )
    else:
        conds = ((sig.own_force_n, th.force_on_n, True),)
        strike = sig.own_clearance_m
    if strike is not None:
        return _touchdown_time(sig.t_s, strike, i)
    frac = 0.0
    for x, level, rises in conds:
        x0, x1 = float(x[j]), float(x[i])
        was_true = x0 > level if rises else x0 <= level
        if not was_true:
            frac = max(frac, _crossing(x0, x1, level))
    return t0 + frac * tick


def _parabola(t_s: NDArray[np.float64], y: NDArray[np.float64], k: int) -> tuple[float, float, float]:
    """The parabola through samples ``k - 1, k, k + 1`` (uniform sampling):
    (vertex offset in samples, value at ``k``, half the slope term), i.e.
    ``y(k + d) = y[k] + b d + c d^2`` returned as ``(vertex, b, c)``."""
    ym, y0, yp = float(y[k - 1]), float(y[k]), float(y[k + 1])
    b = 0.5 * (yp - ym)
    c = 0.5 * (ym - 2.0 * y0 + yp)
    vertex = -b / (2.0 * c) if c != 0.0 else 0.0
    return vertex, b, c


def parabolic_extremum(t_s: NDArray[np.float64], y: NDArray[np.float64], k: int) -> tuple[float, float]:
    """(value, time) of the vertex of the parabola through samples
    ``k - 1, k, k + 1`` (uniform sampling assumed) for a discrete extremum
    at ``k`` (the vertex lies within half a sample of it); the sample itself
    at either end of the signal or on a flat top."""
    if k <= 0 or k >= len(y) - 1:
        return float(y[k]), float(t_s[k])
    d, b, c = _parabola(t_s, y, k)
    d = min(0.5, max(-0.5, d))
    return float(y[k]) + b * d + c * d * d, float(t_s[k]) + d * float(t_s[k + 1] - t_s[k])


def _at(t_s: NDArray[np.float64], y: NDArray[np.float64], j: int, t: float) -> float:
    """``y`` linearly interpolated at ``t`` in ``[t_s[j], t_s[j + 1]]``."""
    span = float(t_s[j + 1] - t_s[j])
    w = 0.0 if span == 0.0 else (t - float(t_s[j])) / span
    return float(y[j]) + w * (float(y[j + 1]) - float(y[j]))


def phase_extremum(
    t_s: NDArray[np.float64], y: NDArray[np.float64], i0: int, i1: int, t0: float, t1: float, is_max: bool
) -> tuple[float, float]:
    """(value, time) of the extremum of ``y`` over the phase's time interval
    ``[t0, t1]`` (its interpolated entry and exit transitions); the phase is
    registered from sample ``i0`` (the first with ``t_s >= t0``) to ``i1``
    (its exit sample, ``t_s[i1 - 1] < t1 <= t_s[i1]``).

    The extreme sample among ``i0 - 1 .. i1`` (the interval's samples and
    the two that bracket it) is refined by the parabola through it and its
    neighbours (:func:`parabolic_extremum`); a vertex outside the interval
    is moved to the nearer end and the parabola taken there.  When the
    extreme sample is a bracketing one and the signal keeps rising (falling)
    beyond it, the extremum is at that end of the interval, where the signal
    is linearly interpolated.  Ends are common: the knee stops flexing when
    the FSM switches STF -> STE, and it still extends when the other foot's
    strike ends STE; taking the end at its interpolated time (rather than at
    a sample) keeps the peak's time continuous."""
    sign = 1.0 if is_max else -1.0
    z = sign * y
    n = len(z)
    e0 = max(i0 - 1, 0)
    k = e0 + int(np.argmax(z[e0 : i1 + 1]))
    local = 0 < k < n - 1 and z[k] >= z[k - 1] and z[k] >= z[k + 1]
    if not local:
        if k >= i1 and i1 >= 1:  # rising through the exit
            return sign * _at(t_s, z, i1 - 1, t1), t1
        if k <= i0 and i0 >= 1:  # falling from before the entry
            return sign * _at(t_s, z, i0 - 1, t0), t0
        return sign * float(z[k]), float(t_s[k])
    d, b, c = _parabola(t_s, z, k)
    d = min(0.5, max(-0.5, d))
    dt = float(t_s[k + 1] - t_s[k])
    when = min(t1, max(t0, float(t_s[k]) + d * dt))
    d = (when - float(t_s[k])) / dt
    return sign * (float(z[k]) + b * d + c * d * d), when


def knee_cycle_features(sig: KneeSignals, start: int, stop: int, thresholds: FsmThresholds) -> KneeFeatures:
    """Features of the cycle from sample ``start`` (an STF entry) to ``stop``
    (the next STF entry)."""
    t_s, theta, phase = sig.t_s, sig.theta_rad, sig.phase
    if not (0 <= start < stop < len(t_s)):
        raise ValueError(f"cycle bounds [{start}, {stop}] outside the trace of {len(t_s)} samples")
    seg_phase = phase[start:stop]
    entries: list[int] = []
    for ph in PHASES:
        idx = np.flatnonzero(seg_phase == ph)
        if idx.size == 0:
            # The FSM is a ring and advances at most once per tick, so a full
            # cycle visits every phase; an empty phase means a broken trace.
            raise ValueError(f"phase {ph.name} absent from the cycle at t = {t_s[start]:.3f} s")
        entries.append(start + int(idx[0]))
    exits = [*entries[1:], stop]
    times = [transition_time(sig, thresholds, i) for i in (*entries, stop)]
    feats: list[PhaseFeatures] = []
    previous_peak_t = times[0]  # the heel strike
    for n, ph in enumerate(PHASES):
        peak, peak_t = phase_extremum(t_s, theta, entries[n], exits[n], times[n], times[n + 1], ph.peak_is_max)
        feats.append(PhaseFeatures(
            peak_rad=peak, duration_s=times[n + 1] - times[n], peak_time_s=peak_t,
            peak_to_peak_s=peak_t - previous_peak_t,
        ))
        previous_peak_t = peak_t
    t0, t1 = times[0], times[4]
    grid = np.linspace(t0, t1, PROFILE_POINTS)
    lo, hi = max(start - 1, 0), min(stop + 2, len(t_s))
    profile = np.interp(grid, t_s[lo:hi], theta[lo:hi])
    return KneeFeatures(
        phases=(feats[0], feats[1], feats[2], feats[3]),
        start_s=t0,
        duration_s=t1 - t0,
        profile_rad=profile,
    )


def extract_cycles(prosthetic: KneeSignals, intact: KneeSignals, thresholds: FsmThresholds) -> list[GaitCycle]:
    """All complete prosthetic gait cycles of a trace, in order (both knees
    sampled on the same ticks)."""
    hs = heel_strike_indices(prosthetic.phase)
    hs_intact = heel_strike_indices(intact.phase)
    cycles: list[GaitCycle] = []
    for k in range(len(hs) - 1):
        a, b = int(hs[k]), int(hs[k + 1])
        pros = knee_cycle_features(prosthetic, a, b, thresholds)
        t_end = transition_time(prosthetic, thresholds, b)
        other = None
        later = hs_intact[(hs_intact >= a) & (hs_intact < b)]
        if later.size:
            ia = int(later[0])
            nxt = hs_intact[hs_intact > ia]
            if nxt.size:
                other = knee_cycle_features(intact, ia, int(nxt[0]), thresholds)
        cycles.append(
            GaitCycle(
                index=k,
                prosthetic=pros,
                intact=other,
                heel_strikes_s=(pros.start_s, t_end),
                peak_foot_force_n=(
                    float(prosthetic.own_force_n[a:b].max()), float(prosthetic.other_force_n[a:b].max())
                ),
            )
        )
    return cycles
