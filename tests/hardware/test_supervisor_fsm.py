"""Supervisor trips and the prosthesis-only FSM rule (no simulator)."""

import math

import pytest

from kneetune.controller.fsm import FsmImpedanceController
from kneetune.controller.prosthesis_fsm import ProsthesisOnlyRule, ProsthesisThresholds
from kneetune.hardware.supervisor import Supervisor, SupervisorConfig, Trip
from kneetune.impedance import Impedance
from kneetune.phases import FsmThresholds, Phase

DT = 1 / 300


def test_nan_angle_trips_in_the_same_tick_with_the_last_good_angle():
    sv = Supervisor(SupervisorConfig(), DT)
    sv.reset(0.1)
    assert sv.check(0.2, 1.0, 0.2, DT) is Trip.NONE
    assert sv.check(math.nan, 1.0, 0.2034, DT) is Trip.ANGLE_NONFINITE
    assert sv.safe_theta == 0.2034  # the motor-side angle: the joint encoder is the faulty sensor
    assert sv.check(0.3, 1.0, 0.3, DT) is Trip.ANGLE_NONFINITE  # latched


def test_frozen_encoder_needs_motion_of_the_motor_side():
    cfg = SupervisorConfig(frozen_ticks=3, frozen_motion_rad=0.005)
    sv = Supervisor(cfg, DT)
    sv.reset(0.2)
    for _ in range(10):  # standing still: identical readings are no fault
        assert sv.check(0.2, 0.0, 0.2, DT) is Trip.NONE
    motor = 0.2
    trip = Trip.NONE
    for _ in range(5):
        motor += 0.004
        trip = sv.check(0.2, 0.0, motor, DT)
        if trip:
            break
    assert trip is Trip.ENCODER_FROZEN
    assert sv.safe_theta == pytest.approx(motor)


def test_late_ticks_trip_after_the_configured_run():
    sv = Supervisor(SupervisorConfig(late_ticks_to_trip=3), DT)
    sv.reset(0.1)
    assert sv.check(0.1, 0.0, 0.1, 3 * DT) is Trip.NONE
    assert sv.check(0.11, 0.0, 0.11, DT) is Trip.NONE  # an on-time tick resets the count
    assert sv.check(0.12, 0.0, 0.12, 2.5 * DT) is Trip.NONE
    assert sv.check(0.13, 0.0, 0.13, 2.5 * DT) is Trip.NONE
    assert sv.check(0.14, 0.0, 0.14, 2.5 * DT) is Trip.LATE_TICKS
    assert sv.safe_theta == 0.13


def test_velocity_out_of_range_trips():
    sv = Supervisor(SupervisorConfig(max_speed_rad_per_s=20.0), DT)
    sv.reset(0.1)
    assert sv.check(0.1, 25.0, 0.1, DT) is Trip.VELOCITY_RANGE


def test_prosthesis_rule_uses_only_the_own_load():
    th = ProsthesisThresholds.for_body(70.0)
    bw = th.body_weight_n
    imp = Impedance.from_array([[10.0, 1.0, 0.3], [20.0, 2.0, 0.1], [5.0, 0.5, 1.0], [2.0, 0.1, 0.05]])
    c = FsmImpedanceController(imp, FsmThresholds(),
                               initial_phase=Phase.SWE, rule=ProsthesisOnlyRule(th))
    t = 0.0

    def step(knee_deg, rate, own, other):
        nonlocal t
        c.update(t, math.radians(knee_deg), rate, own, other)
        t += DT
        return c.phase

    assert step(2, -0.1, 0.01 * bw, 1000.0) is Phase.SWE  # below the heel-strike fraction, other foot ignored
    assert step(2, -0.1, 0.2 * bw, 0.0) is Phase.STF
    for _ in range(3):
        step(15, 0.0, 0.1 * bw, 0.0)  # flexion stopped but the prosthesis is not loaded
    assert c.phase is Phase.STF
    assert step(15, 0.0, 0.9 * bw, 1000.0) is Phase.STE
    assert step(10, -0.5, 0.5 * bw, 1000.0) is Phase.STE  # the other foot's load does not end STE
    assert step(10, -0.5, 0.1 * bw, 0.0) is Phase.SWF


def test_prosthesis_thresholds_validate():
    with pytest.raises(ValueError, match="heel_strike_fraction"):
        ProsthesisThresholds(body_weight_n=700.0, heel_strike_fraction=0.5, unloading_fraction=0.2)
