"""Single-parameter sweeps around the nominal impedance: how smooth are the features?

A sweep walks one episodic cycle at each of ``points`` values of one
parameter (phase, K / B / theta_e), evenly spaced over ``+- half_width``
maximum steps around the subject's nominal value, all other parameters
nominal.  The maximum step of a parameter is ``step_fraction`` (5 %) of its
admissible range width, the unit of the tuning problem's scaled action
(``kneetune.task.problem.TuningProblem.max_step`` at its default).

Smoothness figures per phase: the largest jump between neighbouring points
(of the peak in degrees, of a duration in ms) and the RMS of the second
differences of a duration (ms): a feature that is a smooth function of the
parameter has small values of both, shrinking with the point spacing; a
branch switch or a quantised time shows as a jump.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from kneetune.features import DurationDefinition
from kneetune.impedance import Impedance
from kneetune.phases import Phase
from kneetune.sim.simulator import Simulator

Array = NDArray[np.float64]

#: parameter index within a phase's (K, B, theta_e)
PARAMETER_NAMES: tuple[str, str, str] = ("K", "B", "theta_e")


@dataclass(frozen=True)
class Sweep:
    """Features of the measured cycle along one parameter (NaN where the walker fell)."""

    subject: str
    backend: str
    phase: Phase
    parameter: int  #: 0 K, 1 B, 2 theta_e
    offsets_steps: Array  #: (n,) in maximum steps from the nominal
    values: Array  #: (n,) the parameter's value (SI)
    peaks_rad: Array  #: (n, 4)
    durations_s: dict[DurationDefinition, Array]  #: (n, 4) per definition
    fell: NDArray[np.bool_]

    @property
    def label(self) -> str:
        return f"{self.phase.name} {PARAMETER_NAMES[self.parameter]}"

    def peak_jumps_deg(self) -> Array:
        """(4,) largest |change| of each phase's peak between neighbouring points [deg]."""
        return _max_abs(np.diff(np.degrees(self.peaks_rad), axis=0))

    def duration_jumps_ms(self, definition: DurationDefinition | str) -> Array:
        """(4,) largest |change| of each phase's duration between neighbouring points [ms]."""
        return _max_abs(np.diff(1000.0 * self.durations_s[DurationDefinition(definition)], axis=0))

    def duration_second_difference_rms_ms(self, definition: DurationDefinition | str) -> Array:
        """(4,) RMS of the second differences of each phase's duration [ms]."""
        d2 = np.diff(1000.0 * self.durations_s[DurationDefinition(definition)], n=2, axis=0)
        out = np.full(4, np.nan)
        for m in range(4):
            col = d2[:, m][np.isfinite(d2[:, m])]
            if col.size:
                out[m] = float(np.sqrt(np.mean(col**2)))
        return out


def _max_abs(d: Array) -> Array:
    out = np.full(d.shape[1], np.nan)
    for m in range(d.shape[1]):
        col = np.abs(d[:, m][np.isfinite(d[:, m])])
        if col.size:
            out[m] = float(col.max())
    return out


def sweep_parameter(
    sim: Simulator,
    phase: Phase,
    parameter: int,
    *,
    half_width_steps: float = 1.0,
    points: int = 41,
    step_fraction: float = 0.05,
) -> Sweep:
    """Walk ``points`` evenly spaced values of one parameter around the nominal."""
    if parameter not in (0, 1, 2):
        raise ValueError(f"parameter {parameter} is not one of 0 (K), 1 (B), 2 (theta_e)")
    if not 2 <= points <= 10_001:
        raise ValueError(f"points = {points} is outside [2, 10001]")
    s = sim.subject
    rng = s.impedance_range
    step = step_fraction * float(rng.width()[int(phase), parameter])
    nominal = s.nominal_impedance.to_array()
    offsets = np.linspace(-half_width_steps, half_width_steps, points)
    lo, hi = float(rng.low()[int(phase), parameter]), float(rng.high()[int(phase), parameter])
    values = np.clip(nominal[int(phase), parameter] + offsets * step, lo, hi)
    peaks = np.full((points, 4), np.nan)
    durs = {d: np.full((points, 4), np.nan) for d in DurationDefinition}
    fell = np.zeros(points, dtype=bool)
    for n, v in enumerate(values):
        arr = nominal.copy()
        arr[int(phase), parameter] = v
        res = sim.walk(Impedance.from_array(arr))
        if res.fell or not res.cycles:
            fell[n] = True
            continue
        knee = res.cycles[0].prosthetic
        peaks[n] = knee.peaks_rad()
        for d in DurationDefinition:
            durs[d][n] = knee.durations_s(d)
    return Sweep(s.name, sim.backend, phase, parameter, offsets, values, peaks, durs, fell)
