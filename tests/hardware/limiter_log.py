"""Checks of a control log's commanded impedance against the command limiter's rules.

Shared by the direct-leg tests (the ring's rows) and the virtual-leg tests (the per-cycle Parquet
files): both read the commanded K, B and theta_e *after* the limiter, its flags, and what the
device rendered, per control tick.  The rules are those of :mod:`kneetune.hardware.limits`,
checked from the log alone (the limiter is not run again).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from kneetune.hardware.dephy import DephyUnits
from kneetune.hardware.limits import LIMIT_EQUILIBRIUM_RAMP, LIMIT_TORQUE_BAND, CommandLimits

Columns = Mapping[str, NDArray[np.float64]]


@dataclass
class LimiterReading:
    ticks: int  #: ticks checked
    active: dict[int, int]  #: ticks on which each limit bit acted
    switches: int  #: phase switches at which torque continuity was checked
    max_theta_e_shift_rad: float  #: largest |theta_e commanded - theta_e targeted|


def check_commands(log: Columns, limits: CommandLimits, units: DephyUnits | None) -> LimiterReading:
    """Assert the limiter's rules on every walking tick of ``log``; ``units``: also check the
    rendered columns are the commanded values at the device's resolution (None: exact gains)."""
    c = {k: np.asarray(v, dtype=float) for k, v in log.items()}
    n = len(c["tick"])
    lo, hi = limits.equilibrium_min_rad, limits.equilibrium_max_rad
    dt = 1.0 / limits.rate_hz
    dk = limits.stiffness_rate_nm_per_rad_per_s * dt
    dth = limits.equilibrium_rate_rad_per_s * dt
    flags = c["limits_active"].astype(int)
    k, b, th = c["k_cmd"], c["b_cmd"], c["theta_e_cmd"]
    kt, bt, tht = c["k_target"], c["b_target"], c["theta_e_target"]
    theta, omega = c["angle_rad"], c["velocity_rad_per_s"]
    walking = c["supervisor"] == 0
    active = {bit: 0 for bit in (1, 2, 4, 8, 16, 32)}
    switches = 0
    checked = 0
    for i in range(n):
        if not walking[i]:
            continue
        checked += 1
        where = f"tick {int(c['tick'][i])} (phase {int(c['phase'][i])}, flags {flags[i]})"
        for bit in active:
            active[bit] += bool(flags[i] & bit)
        # caps and the torque band hold on every tick
        assert 0.0 <= k[i] <= limits.max_stiffness_nm_per_rad, where
        assert 0.0 <= b[i] <= limits.max_damping_nms_per_rad, where
        assert lo <= th[i] <= hi, where
        assert k[i] * abs(theta[i] - th[i]) <= limits.max_torque_nm * (1 + 1e-9), where
        # no flag: the command is the FSM's target, unchanged
        if flags[i] == 0:
            assert (k[i], b[i], th[i]) == (kt[i], bt[i], tht[i]), where
        if flags[i] & LIMIT_EQUILIBRIUM_RAMP and not flags[i] & LIMIT_TORQUE_BAND:
            assert th[i] != tht[i], where
        if units is not None:  # what reaches the device is the limited command, at its resolution
            assert abs(c["k_rendered"][i] - k[i]) <= units.stiffness_quantum_nm_per_rad / 2 + 1e-9, where
            assert abs(c["b_rendered"][i] - b[i]) <= units.damping_quantum_nms_per_rad / 2 + 1e-12, where
            assert abs(c["theta_e_rendered"][i] - th[i]) <= units.position_quantum_rad / 2 + 1e-12, where
        if i == 0 or not walking[i - 1] or c["plant_resets"][i] != c["plant_resets"][i - 1]:
            continue  # the limiter restarted (a fall: the walker got up) or this is the first tick
        band = bool(flags[i] & LIMIT_TORQUE_BAND)
        # stiffness ramp (both ways); only the torque band may lower K faster
        if k[i] < k[i - 1] - dk - 1e-9:
            assert band and abs(k[i] * abs(theta[i] - th[i]) - limits.max_torque_nm) <= 1e-9 * limits.max_torque_nm, \
                where
        assert k[i] <= k[i - 1] + dk + 1e-9, where
        switched = c["phase"][i] != c["phase"][i - 1]
        if not (switched or band or flags[i - 1] & LIMIT_TORQUE_BAND):
            assert abs(th[i] - th[i - 1]) <= dth + 1e-9, where
        # at a phase switch the torque is continuous: the new command's torque at this reading is
        # the previous command's (unless the blend left the equilibrium range or the band acted)
        if switched and limits.blend_at_switch and k[i] > 1e-9 and not band and lo < th[i] < hi:
            tau = -(k[i] * (theta[i] - th[i]) + b[i] * omega[i])
            tau_prev = -(k[i - 1] * (theta[i] - th[i - 1]) + b[i - 1] * omega[i])
            assert abs(tau - tau_prev) <= 1e-9 * max(1.0, abs(tau_prev)), where
            switches += 1
    shift = float(np.max(np.abs(th - tht)[walking])) if walking.any() else 0.0
    return LimiterReading(checked, active, switches, shift)
