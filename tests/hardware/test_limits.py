"""The command limiter on its own, and the Dephy device units."""

import math

import numpy as np
import pytest

from kneetune.hardware.dephy import DephyUnits
from kneetune.hardware.limits import LIMIT_TORQUE_BAND, CommandLimiter, CommandLimits

LIM = CommandLimits(max_stiffness_nm_per_rad=400.0, max_damping_nms_per_rad=5.0, equilibrium_min_rad=0.0,
                    equilibrium_max_rad=2.0, max_torque_nm=80.0, stiffness_rate_nm_per_rad_per_s=3000.0,
                    equilibrium_rate_rad_per_s=20.0)


def test_random_commands_never_exceed_the_limits():
    rng = np.random.default_rng(0)
    lim = CommandLimiter(LIM)
    lim.reset(0.3)
    special = [math.nan, math.inf, -math.inf, 1e12, -1e12]
    dt = 1.0 / LIM.rate_hz
    dk, dth = LIM.stiffness_rate_nm_per_rad_per_s * dt, LIM.equilibrium_rate_rad_per_s * dt
    prev_k, prev_b, prev_th = lim.k, lim.b, lim.theta_e
    prev_band = False
    checked = {"down": 0, "theta_e": 0, "switch": 0}
    for i in range(100_000):
        theta = rng.uniform(-1.0, 3.0)
        omega = rng.uniform(-20, 20)
        k, b, th = rng.uniform(-100, 2000), rng.uniform(-5, 50), rng.uniform(-3, 5)
        if i % 97 == 5:
            k = special[i % len(special)]
        if i % 89 == 7:
            theta = special[(i // 89) % len(special)]
        switched = rng.random() < 0.1
        lim.limit(switched, theta, omega, k, b, th)
        assert 0.0 <= lim.k <= LIM.max_stiffness_nm_per_rad
        assert 0.0 <= lim.b <= LIM.max_damping_nms_per_rad
        assert LIM.equilibrium_min_rad <= lim.theta_e <= LIM.equilibrium_max_rad
        # the torque band's last action (a tick without a reading keeps the previous command)
        band = bool(lim.active & LIMIT_TORQUE_BAND) if math.isfinite(theta) else prev_band
        if math.isfinite(theta):
            assert lim.k * abs(theta - lim.theta_e) <= LIM.max_torque_nm * (1 + 1e-9)
        if i > 0:  # the ramps bind (the first tick starts from the target)
            assert lim.k <= prev_k + dk + 1e-9  # upward stiffness ramp
            # downward: only the torque band may lower K faster (to max_torque / |theta - theta_e|)
            if lim.k < prev_k - dk - 1e-9:
                assert band and lim.k * abs(theta - lim.theta_e) == pytest.approx(LIM.max_torque_nm)
            else:
                checked["down"] += prev_k - lim.k > 0.5 * dk
            # theta_e moves at most its rate per tick, except where it restarts at a switch (the
            # torque blend) or the torque band moves it (this tick, or the last one, which it left)
            if not (switched or band or prev_band):
                assert abs(lim.theta_e - prev_th) <= dth + 1e-9
                checked["theta_e"] += abs(lim.theta_e - prev_th) > 0.5 * dth
            # torque continuity at a switch: the new command gives the old command's torque at this
            # reading, unless the blend's angle left the equilibrium range or the band acted
            if (switched and math.isfinite(theta) and lim.k > 1e-9 and not band
                    and LIM.equilibrium_min_rad < lim.theta_e < LIM.equilibrium_max_rad):
                tau_prev = -(prev_k * (theta - prev_th) + prev_b * omega)
                assert lim.torque_nm(theta, omega) == pytest.approx(tau_prev, rel=1e-9, abs=1e-9)
                checked["switch"] += 1
        prev_k, prev_b, prev_th, prev_band = lim.k, lim.b, lim.theta_e, band
    assert min(checked.values()) > 1000, checked  # every rule was exercised, not vacuously true


def test_torque_is_continuous_at_a_phase_switch_then_ramps():
    lim_cfg = CommandLimits(max_stiffness_nm_per_rad=1000.0, max_damping_nms_per_rad=100.0, max_torque_nm=500.0,
                            equilibrium_rate_rad_per_s=30.0)
    lim = CommandLimiter(lim_cfg)
    lim.reset(0.23)
    theta, omega = 0.23, 0.0
    lim.limit(False, theta, omega, 93.6, 23.1, 0.326)  # stance flexion (start blends from zero torque)
    for _ in range(20):
        lim.limit(False, theta, omega, 93.6, 23.1, 0.326)
    tau_before = lim.torque_nm(theta, omega)
    assert tau_before == pytest.approx(-93.6 * (theta - 0.326))
    lim.limit(True, theta, omega, 307.5, 82.7, 0.0)  # entering STE: the unlimited step is -80 N m
    assert lim.torque_nm(theta, omega) == pytest.approx(tau_before, abs=1e-9)
    steps = 0
    while lim.theta_e > 1e-12 and steps < 100:
        prev = lim.theta_e
        lim.limit(False, theta, omega, 307.5, 82.7, 0.0)
        assert prev - lim.theta_e <= 30.0 / 300.0 + 1e-12
        steps += 1
    assert lim.theta_e == pytest.approx(0.0)
    assert steps == math.ceil((tau_before / 307.5 + theta) / (30.0 / 300.0))


def test_torque_band_and_out_of_range_knee():
    lim = CommandLimiter(CommandLimits(max_stiffness_nm_per_rad=400.0, max_torque_nm=40.0,
                                       equilibrium_rate_rad_per_s=math.inf, blend_at_switch=False))
    lim.reset(1.0)
    lim.limit(True, 1.0, 0.0, 400.0, 1.0, 0.2)  # wants 320 N m: theta_e moves to theta - 0.1
    assert lim.theta_e == pytest.approx(0.9)
    assert lim.k == 400.0
    lim.limit(False, -0.5, 0.0, 400.0, 1.0, 0.2)  # knee far beyond the extension stop
    assert lim.theta_e == 0.0
    assert lim.k * 0.5 == pytest.approx(40.0)


def test_limits_refuse_bad_values():
    with pytest.raises(ValueError, match="max_torque_nm"):
        CommandLimits(max_torque_nm=-1)
    with pytest.raises(ValueError, match="equilibrium range"):
        CommandLimits(equilibrium_min_rad=1.0, equilibrium_max_rad=0.5)


def test_dephy_quanta_and_nearest_unit():
    u = DephyUnits(41.5)
    assert u.stiffness_quantum_nm_per_rad == pytest.approx(0.3975, abs=1e-4)
    assert u.damping_quantum_nms_per_rad == pytest.approx(0.00318, abs=1e-5)
    # the SDK truncates: 0.39 N m/rad is 0 units, the nearest-unit command gives 1
    assert u.stiffness_units(0.39) == 0
    assert u.stiffness_units(u.nearest_stiffness(0.39)) == 1
    rng = np.random.default_rng(1)
    for k in rng.uniform(0, 1500, 2000):
        assert abs(u.rendered_stiffness(k) - k) <= u.stiffness_quantum_nm_per_rad / 2 + 1e-9
    for b in rng.uniform(0, 100, 2000):
        assert abs(u.rendered_damping(b) - b) <= u.damping_quantum_nms_per_rad / 2 + 1e-12
    for th in rng.uniform(-0.5, 2.0, 2000):
        assert abs(u.rendered_position(th) - th) <= u.position_quantum_rad / 2 + 1e-12
