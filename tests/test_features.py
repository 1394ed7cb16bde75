"""Feature extraction on synthetic signals with known answers."""

import numpy as np
import pytest

from kneetune.features import (
    PROFILE_POINTS,
    DurationDefinition,
    KneeSignals,
    extract_cycles,
    heel_strike_indices,
    knee_cycle_features,
    parabolic_extremum,
    phase_extremum,
    transition_time,
)
from kneetune.phases import FsmThresholds, Phase

TH = FsmThresholds()
RATE = 300.0


def signals(theta, phase, rate=None, smooth=None, own=None, other=None, t=None) -> KneeSignals:
    n = len(theta)
    zero = np.zeros(n)
    return KneeSignals(
        t_s=np.arange(n) / RATE if t is None else np.asarray(t, float),
        theta_rad=np.asarray(theta, float),
        rate_rad_per_s=zero if rate is None else np.asarray(rate, float),
        smoothed_rate_rad_per_s=zero if smooth is None else np.asarray(smooth, float),
        phase=np.asarray(phase, np.int8),
        own_force_n=zero if own is None else np.asarray(own, float),
        other_force_n=zero if other is None else np.asarray(other, float),
    )


LENGTHS = [60, 90, 84, 66]
PEAKS = [0.30, 0.05, 1.00, 0.02]
#: per phase: knee baseline [rad], rate [rad/s], own and other foot force [N].
#: Rates fall 0.18 -> -0.02 rad/s and forces rise 0 -> 1 N at each phase's
#: exit sample, so every transition crosses its threshold (0.08 rad/s, 0.5 N)
#: half a tick before the sample at which the FSM registers it.
BASE = {Phase.STF: (0.1, 0.18, 1.0, 0.0), Phase.STE: (0.2, -0.02, 1.0, 0.0),
        Phase.SWF: (0.5, 0.18, 0.0, 1.0), Phase.SWE: (0.2, -0.02, 0.0, 1.0)}


def synthetic(shift: int = 0) -> tuple[KneeSignals, list[int]]:
    """Two cycles of phases of LENGTHS ticks (then a trailing STF), after
    ``shift`` + 1 SWE samples, with one extreme sample (PEAKS) per phase;
    returns the signals and the indices of the extreme samples."""
    phase, theta, rate, own, other, where = [], [], [], [], [], []
    for _ in range(shift + 1):
        phase.append(3)
        theta.append(0.0)
        rate.append(-0.02)
        own.append(0.0)
        other.append(1.0)
    for _ in range(2):
        for ph, n in zip(Phase, LENGTHS, strict=True):
            base, r, fo, fx = BASE[ph]
            seg = [base] * n
            seg[n // 2] = PEAKS[int(ph)]
            where.append(len(theta) + n // 2)
            phase += [int(ph)] * n
            theta += seg
            rate += [r] * n
            own += [fo] * n
            other += [fx] * n
    phase += [0] * 10
    theta += [0.1] * 10
    rate += [0.18] * 10
    own += [1.0] * 10
    other += [0.0] * 10
    # the phase's exit sample is the next phase's first: its rate -0.02 ends STF and SWF
    rate_arr = np.array(rate)
    for k in range(1, len(phase)):
        if phase[k] != phase[k - 1] and phase[k - 1] in (0, 2):
            rate_arr[k] = -0.02
    return signals(theta, phase, rate=rate_arr, smooth=rate_arr, own=own, other=other), where


def test_heel_strikes_and_durations_and_peaks():
    sig, where = synthetic()
    lengths, half = LENGTHS, 0.5 / RATE
    hs = heel_strike_indices(sig.phase)
    assert list(hs) == [1, 1 + sum(lengths), 1 + 2 * sum(lengths)]
    f = knee_cycle_features(sig, int(hs[0]), int(hs[1]), TH)
    # every transition half a tick before its sample: durations are the tick counts
    assert f.start_s == pytest.approx(sig.t_s[1] - half, abs=1e-15)
    np.testing.assert_allclose(f.durations_s(), np.array(lengths) / RATE, atol=1e-12)
    # an isolated extreme sample between two equal neighbours: the parabola
    # peaks at the sample itself
    np.testing.assert_allclose(f.peaks_rad(), PEAKS, atol=1e-15)
    np.testing.assert_allclose([p.peak_time_s for p in f.phases], sig.t_s[where[:4]], atol=1e-12)
    # peak to peak: heel strike -> STF peak -> STE peak -> SWF peak -> SWE peak
    marks = np.concatenate([[sig.t_s[1] - half], sig.t_s[where[:4]]])
    np.testing.assert_allclose(f.durations_s("peak_to_peak"), np.diff(marks), atol=1e-12)
    np.testing.assert_allclose(f.durations_s(DurationDefinition.PEAK_TO_PEAK), np.diff(marks), atol=1e-12)
    assert f.duration_s == pytest.approx(sum(lengths) / RATE)
    assert f.profile_rad.shape == (PROFILE_POINTS,)
    assert f.profile_rad[0] == pytest.approx(0.05)  # half way from the SWE sample (0) to the STF one (0.1)
    with pytest.raises(ValueError, match="duration definition 'midpoint' is not one of transition, peak_to_peak"):
        f.durations_s("midpoint")


def test_parabola_recovers_the_vertex_of_a_sampled_parabola():
    t = np.arange(20) / RATE
    t_peak, top = 7.3 / RATE, 0.4
    y = top - 50.0 * (t - t_peak) ** 2
    value, when = parabolic_extremum(t, y, int(np.argmax(y)))
    assert when == pytest.approx(t_peak, abs=1e-12)
    assert value == pytest.approx(top, abs=1e-12)
    # a minimum the same way
    value, when = parabolic_extremum(t, -y, int(np.argmin(-y)))
    assert (value, when) == pytest.approx((-top, t_peak), abs=1e-12)
    # at either end of the signal: the sample itself
    assert parabolic_extremum(t, y, 0) == (y[0], t[0])
    assert parabolic_extremum(t, y, 19) == (y[19], t[19])


def test_phase_extremum_inside_and_at_the_ends_of_the_interval():
    t = np.arange(20) / RATE
    y = 0.4 - 50.0 * (t - 7.3 / RATE) ** 2
    # the vertex inside the interval: the parabola's vertex
    assert phase_extremum(t, y, 3, 12, 2.5 / RATE, 11.2 / RATE, True) == pytest.approx((0.4, 7.3 / RATE), abs=1e-12)
    # the interval ends at 7.1 ticks, before the vertex: the parabola there
    value, when = phase_extremum(t, y, 3, 8, 2.5 / RATE, 7.1 / RATE, True)
    assert when == pytest.approx(7.1 / RATE, abs=1e-15)
    assert value == pytest.approx(0.4 - 50.0 * (0.2 / RATE) ** 2, abs=1e-12)
    # still rising through the exit (extreme sample beyond it): the exit, interpolated
    ramp = np.linspace(0.0, 1.9, 20)
    assert phase_extremum(t, ramp, 3, 9, 2.5 / RATE, 8.25 / RATE, True) == pytest.approx((0.825, 8.25 / RATE))
    # minima: falling through the exit, and rising from before the entry
    falling = 1.9 - ramp
    assert phase_extremum(t, falling, 3, 9, 2.5 / RATE, 8.25 / RATE, False) == pytest.approx((1.075, 8.25 / RATE))
    assert phase_extremum(t, ramp, 3, 9, 2.5 / RATE, 8.25 / RATE, False) == pytest.approx((0.25, 2.5 / RATE))


def test_heel_strike_time_is_interpolated_in_the_foot_force():
    # SWE, then the foot force ramps 0 -> 30 N over one tick: 0.5 N is reached at 1/60 of it
    sig = signals(np.zeros(4), [3, 3, 0, 0], own=[0.0, 0.0, 30.0, 40.0])
    assert transition_time(sig, TH, 2) == pytest.approx((1 + 0.5 / 30.0) / RATE, abs=1e-15)
    # the other foot's strike ends STE the same way
    sig = signals(np.zeros(3), [1, 1, 2], other=[0.1, 0.1, 2.1])
    assert transition_time(sig, TH, 2) == pytest.approx((1 + 0.2) / RATE, abs=1e-15)


def test_foot_strike_time_comes_from_the_foot_clearance_when_known():
    # the foot descends 2 mm per tick and is 0.5 mm up at the last airborne
    # sample: it touches down a quarter tick later, whatever the force does
    h = np.array([4.5e-3, 2.5e-3, 0.5e-3, -0.1e-3])
    sig = KneeSignals(np.arange(4) / RATE, np.zeros(4), np.zeros(4), np.zeros(4), np.array([3, 3, 3, 0], np.int8),
                      np.array([0.0, 0.0, 0.0, 9000.0]), np.zeros(4), own_clearance_m=h, other_clearance_m=h)
    assert transition_time(sig, TH, 3) == pytest.approx(2.25 / RATE, abs=1e-15)
    # the force alone would put it at the previous tick
    sig_f = KneeSignals(sig.t_s, sig.theta_rad, sig.rate_rad_per_s, sig.smoothed_rate_rad_per_s, sig.phase,
                        sig.own_force_n, sig.other_force_n)
    assert transition_time(sig_f, TH, 3) == pytest.approx((2 + 0.5 / 9000.0) / RATE, abs=1e-15)
    # the other foot's strike ends STE the same way
    ste = KneeSignals(sig.t_s, sig.theta_rad, sig.rate_rad_per_s, sig.smoothed_rate_rad_per_s,
                      np.array([1, 1, 1, 2], np.int8), sig.other_force_n, sig.own_force_n,
                      own_clearance_m=np.zeros(4), other_clearance_m=h)
    assert transition_time(ste, TH, 3) == pytest.approx(2.25 / RATE, abs=1e-15)


def test_stance_flexion_exit_takes_the_last_condition_to_cross():
    # STF -> STE at sample 2: knee above 5 deg throughout, other foot unloads
    # (1.5 -> 0 N: crosses 0.5 N at 2/3), the rate falls (0.38 -> -0.02:
    # crosses 0.08 at 3/4): the predicate became true with the rate, at 3/4
    knee = np.radians([10.0, 10.0, 10.0])
    sig = signals(knee, [0, 0, 1], rate=[0.5, 0.38, -0.02], smooth=[0.0, 0.0, 0.0], other=[2.0, 1.5, 0.0])
    assert transition_time(sig, TH, 2) == pytest.approx((1 + 0.75) / RATE, abs=1e-15)
    # the same, but the knee rises through 5 deg later, at 0.9 of the tick
    knee = np.radians([4.0, 4.0, 4.0 + 1.0 / 0.9])
    sig = signals(knee, [0, 0, 1], rate=[0.5, 0.38, -0.02], other=[2.0, 1.5, 0.0])
    assert transition_time(sig, TH, 2) == pytest.approx((1 + 0.9) / RATE, abs=1e-12)
    # swing flexion ends with its smoothed rate: 0.28 -> 0.0 crosses 0.08 at 5/7
    knee = np.radians([40.0, 40.0, 40.0])
    sig = signals(knee, [2, 2, 3], rate=[0.0, 0.0, -0.3], smooth=[0.5, 0.28, 0.0])
    assert transition_time(sig, TH, 2) == pytest.approx((1 + 5 / 7) / RATE, abs=1e-15)
    # a predicate already true at the previous tick (the phase entered there)
    sig = signals(knee, [1, 2, 3], rate=[0.0, 0.0, 0.0])
    assert transition_time(sig, TH, 2) == pytest.approx(1 / RATE)


def test_extract_cycles_pairs_the_intact_cycle_half_a_gait_later():
    sig, _ = synthetic()
    shift = sum(LENGTHS) // 2
    late, _ = synthetic(shift)
    n = len(sig.t_s)
    intact = signals(late.theta_rad[:n] * 0.9, late.phase[:n], rate=late.rate_rad_per_s[:n],
                     smooth=late.rate_rad_per_s[:n], own=late.own_force_n[:n], other=late.other_force_n[:n])
    cycles = extract_cycles(sig, intact, TH)
    assert len(cycles) == 2
    c = cycles[0]
    assert c.heel_strikes_s == pytest.approx((sig.t_s[1] - 0.5 / RATE, sig.t_s[1 + sum(LENGTHS)] - 0.5 / RATE))
    assert c.intact is not None
    assert c.intact.start_s == pytest.approx(sig.t_s[1 + shift] - 0.5 / RATE)
    np.testing.assert_allclose(c.intact.durations_s(), np.array(LENGTHS) / RATE, atol=1e-12)
    np.testing.assert_allclose(c.intact.peaks_rad(), 0.9 * np.array(PEAKS), atol=1e-15)


def test_broken_trace_is_an_error():
    sig, _ = synthetic()
    broken = sig.phase.copy()
    broken[broken == int(Phase.SWF)] = int(Phase.STE)
    bad = KneeSignals(sig.t_s, sig.theta_rad, sig.rate_rad_per_s, sig.smoothed_rate_rad_per_s, broken,
                      sig.own_force_n, sig.other_force_n)
    with pytest.raises(ValueError, match="SWF absent"):
        knee_cycle_features(bad, 1, 301, TH)
