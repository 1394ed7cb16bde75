"""FSM transitions on synthetic signals (no simulator)."""

import math

import pytest

from kneetune.controller.fsm import FsmImpedanceController
from kneetune.impedance import Impedance
from kneetune.phases import FsmThresholds, Phase

IMP = Impedance.from_array([[10.0, 1.0, 0.3], [20.0, 2.0, 0.1], [5.0, 0.5, 1.0], [2.0, 0.1, 0.05]])
TH = FsmThresholds()


def make(phase: Phase, rate: float = 300.0) -> FsmImpedanceController:
    return FsmImpedanceController(IMP, TH, initial_phase=phase, rate_hz=rate)


def test_full_ring_on_synthetic_gait():
    c = make(Phase.SWE)
    t = 0.0
    dt = 1 / 300
    seq = []

    def step(knee_deg, rate, own, other):
        nonlocal t
        c.update(t, math.radians(knee_deg), rate, own, other)
        seq.append(c.phase)
        t += dt

    step(3, -0.5, 0.0, 100.0)  # swing extension, own foot in the air: stay
    assert c.phase is Phase.SWE
    step(2, -0.1, 50.0, 100.0)  # heel strike
    assert c.phase is Phase.STF
    for _ in range(3):
        step(12, 1.0, 500, 100)  # flexing, other foot still loaded
    assert c.phase is Phase.STF
    step(15, 0.0, 500, 0.0)  # flexion stopped but smoothed rate still high
    assert c.phase is Phase.STF
    for _ in range(4):
        step(15, -0.2, 500, 0.0)
    assert c.phase is Phase.STE
    step(5, -0.5, 500, 0.3)  # below the force-on threshold
    assert c.phase is Phase.STE
    step(5, -0.5, 400, 20.0)
    assert c.phase is Phase.SWF
    step(8, 3.0, 0.0, 500.0)  # flexion below 10 deg threshold
    for _ in range(5):
        step(60, -1.0, 0.0, 500.0)
    assert c.phase is Phase.SWE
    # one transition per tick at most
    assert all((int(b) - int(a)) % 4 in (0, 1) for a, b in zip(seq, seq[1:], strict=False))


def test_stance_flexion_needs_other_foot_off():
    c = make(Phase.STF)
    for i in range(10):
        c.update(i / 300, math.radians(20), -1.0, 600.0, 5.0)
    assert c.phase is Phase.STF
    c.update(10 / 300, math.radians(20), -1.0, 600.0, 0.0)
    assert c.phase is Phase.STE


def test_zero_order_hold_and_injected_time():
    c = make(Phase.STF, rate=100.0)
    tau0 = c.update(0.0, 0.2, 0.0, 100.0, 100.0)
    assert tau0 == pytest.approx(-(10.0 * (0.2 - 0.3)))
    # calls between ticks return the held torque, whatever the input
    assert c.update(0.004, 0.9, 5.0, 100.0, 100.0) == tau0
    assert c.update(0.0099, 0.9, 5.0, 100.0, 100.0) == tau0
    tau1 = c.update(0.010, 0.4, 0.0, 100.0, 100.0)
    assert tau1 == pytest.approx(-(10.0 * (0.4 - 0.3)))


def test_impedance_change_takes_effect_at_next_update():
    c = make(Phase.STF)
    c.update(0.0, 0.3, 1.0, 100.0, 100.0)
    assert c.torque_nm == pytest.approx(-1.0)
    c.set_impedance(Impedance.from_array([[10.0, 3.0, 0.3]] * 4))
    assert c.torque_nm == pytest.approx(-1.0)
    c.update(1 / 300, 0.3, 1.0, 100.0, 100.0)
    assert c.torque_nm == pytest.approx(-3.0)


def test_non_finite_sensor_raises_and_bad_rate_is_rejected():
    c = make(Phase.STF)
    with pytest.raises(ValueError, match="non-finite knee torque"):
        c.update(0.0, math.nan, 0.0, 1.0, 1.0)
    with pytest.raises(ValueError, match=r"control rate 20.0 Hz is outside \[50, 10000\]"):
        make(Phase.STF, rate=20.0)


def test_torque_saturation():
    c = FsmImpedanceController(IMP, TH, initial_phase=Phase.STF, max_torque_nm=0.5)
    assert c.update(0.0, 1.3, 0.0, 1.0, 1.0) == -0.5
