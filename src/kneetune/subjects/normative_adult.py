"""Normative adult sagittal joint angles over the gait cycle (the figures, with their source).

Source: the mean curves of Vicon's adult normal data as shipped in gaitutils 0.13.9
(``gaitutils/data/normal.gcd``, the package is GPLv3: these are its numbers, not its file),
51 samples from 0 to 100 % of the cycle in 2 % steps, heel strike at 0 %, degrees:
knee flexion (``KneeFlexExt``), hip flexion relative to the pelvis (``HipFlexExt``), the
pelvis' anterior tilt (``PelvicTilt``) and ankle dorsiflexion (``DorsiPlanFlex``).  Its
speed is 1.281 m/s at 121.2 steps/min, foot off at 58 % (gaitutils'
``timedist_normaldata.json``).  Winter's own adult curves (*Biomechanics and Motor Control of
Human Movement*) are not in any package; these are the normative adult curves that are
(shared/reference/clinic-facts.md, section 1).

The walker's hip angle is the thigh's angle to the vertical (its pelvis is upright); the
comparable normative curve is the hip flexion minus the pelvic tilt (:data:`THIGH_DEG`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

PERCENT = np.linspace(0.0, 100.0, 51)

KNEE_DEG = np.array([
    0.384, 1.167, 3.255, 5.357, 8.092, 11.704, 14.576, 15.516, 15.428, 15.195, 14.919, 14.333, 13.147, 11.420,
    9.533, 7.866, 6.459, 5.070, 3.634, 2.528, 1.815, 1.387, 1.219, 1.423, 2.015, 2.976, 4.479, 6.641, 9.780,
    14.327, 20.584, 28.351, 36.863, 44.903, 51.764, 57.197, 60.994, 63.209, 63.994, 63.286, 61.021, 57.319,
    52.207, 45.867, 38.513, 30.657, 22.756, 15.133, 8.447, 3.487, 1.023,
])
HIP_DEG = np.array([
    33.546, 33.749, 33.784, 33.195, 32.347, 31.559, 30.343, 28.317, 26.050, 24.101, 22.358, 20.425, 17.904,
    15.049, 12.352, 9.879, 7.548, 5.329, 3.174, 1.249, -0.559, -2.238, -3.793, -5.174, -6.465, -7.752, -8.832,
    -9.519, -9.751, -9.378, -8.045, -5.618, -2.383, 1.455, 5.832, 10.497, 14.791, 18.426, 21.746, 24.956,
    27.869, 30.374, 32.369, 33.737, 34.337, 34.401, 34.308, 34.203, 34.085, 33.807, 33.496,
])
PELVIC_TILT_DEG = np.array([
    10.891, 10.912, 10.878, 10.707, 10.301, 9.688, 9.010, 8.465, 8.194, 8.258, 8.437, 8.540, 8.442, 8.320,
    8.323, 8.402, 8.551, 8.785, 9.036, 9.299, 9.525, 9.787, 10.105, 10.451, 10.731, 10.858, 10.904, 10.951,
    10.891, 10.552, 9.943, 9.218, 8.537, 8.202, 8.279, 8.558, 8.698, 8.587, 8.478, 8.541, 8.683, 8.805, 8.923,
    9.006, 9.008, 9.013, 9.152, 9.391, 9.667, 9.884, 10.019,
])
ANKLE_DEG = np.array([
    1.982, 2.229, 1.146, -0.395, -1.006, -0.407, 0.646, 1.760, 3.145, 4.600, 5.858, 6.900, 7.726, 8.417, 8.891,
    9.496, 10.275, 11.038, 11.758, 12.618, 13.613, 14.500, 15.403, 16.179, 16.492, 16.319, 15.738, 14.578,
    12.495, 9.243, 5.036, 0.336, -4.327, -8.515, -10.878, -10.619, -8.472, -5.907, -3.464, -1.297, 0.553,
    1.808, 2.346, 2.269, 1.926, 1.843, 1.808, 1.698, 1.796, 2.050, 1.674,
])
#: the thigh's angle to the vertical: hip flexion relative to the pelvis minus its anterior tilt
THIGH_DEG = HIP_DEG - PELVIC_TILT_DEG
SOURCE = "Vicon adult normal (gaitutils 0.13.9, data/normal.gcd), mean curves"


def curves() -> dict[str, NDArray[np.float64]]:
    """The normative curves the walker is compared with: knee, hip (thigh to vertical), ankle."""
    return {"knee": KNEE_DEG, "hip": THIGH_DEG, "ankle": ANKLE_DEG}


def rms_deg(percent: NDArray[np.float64], walker_deg: NDArray[np.float64], joint: str) -> float:
    """RMS difference [deg] between a walker's curve (sampled at ``percent`` of its cycle) and the
    normative ``joint`` curve, over the normative samples."""
    w = np.interp(PERCENT, percent, walker_deg)
    return float(np.sqrt(np.mean((w - curves()[joint]) ** 2)))
