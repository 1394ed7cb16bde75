"""The Open-Source Leg's walking FSM: the two transition rules, the torque law, gain changes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kneetune.controller.prosthesis_fsm import (
    OSL_DEFAULT_ANKLE,
    OSL_DEFAULT_KNEE,
    OSL_KNEE_PEAK_NM,
    OslImpedanceController,
    OslRule,
    OslThresholds,
)
from kneetune.impedance import Impedance
from kneetune.phases import Phase

BW = 9.81 * 70.0


def rule(name: str) -> OslRule:
    return OslRule(OslThresholds(body_weight_n=BW, transition_rule=name))  # type: ignore[arg-type]


def test_default_rule_is_the_open_source_legs_all() -> None:
    assert OslThresholds(body_weight_n=BW).transition_rule == "all"


@pytest.mark.parametrize(
    ("load_bw", "ankle_deg", "leaves_all", "leaves_any"),
    [(0.3, 7.0, True, True), (0.3, 5.0, False, True), (0.2, 7.0, False, True), (0.2, 5.0, False, False)],
)
def test_early_stance_needs_load_and_ankle_under_all_either_under_any(
    load_bw: float, ankle_deg: float, leaves_all: bool, leaves_any: bool
) -> None:
    args = (0, 0.1, 0.0, math.radians(ankle_deg), load_bw * BW)
    assert rule("all").leaves(*args) is leaves_all
    assert rule("any").leaves(*args) is leaves_any


@pytest.mark.parametrize(
    ("knee_deg", "rate_deg_s", "leaves_all", "leaves_any"),
    [(55.0, 1.0, True, True), (55.0, 100.0, False, True), (40.0, 1.0, False, True), (40.0, 100.0, False, False)],
)
def test_early_swing_needs_flexion_and_slowing_under_all_either_under_any(
    knee_deg: float, rate_deg_s: float, leaves_all: bool, leaves_any: bool
) -> None:
    args = (2, math.radians(knee_deg), math.radians(rate_deg_s), 0.0, 0.0)
    assert rule("all").leaves(*args) is leaves_all
    assert rule("any").leaves(*args) is leaves_any


@pytest.mark.parametrize("name", ["all", "any"])
def test_late_swing_and_late_stance_are_the_same_under_both_rules(name: str) -> None:
    r = rule(name)
    assert r.leaves(3, math.radians(40.0), 0.0, 0.0, 0.5 * BW)  # loaded
    assert r.leaves(3, math.radians(20.0), 0.0, 0.0, 0.0)  # extended
    assert not r.leaves(3, math.radians(40.0), 0.0, 0.0, 0.3 * BW)
    assert r.leaves(1, 0.1, 0.0, 0.0, 0.1 * BW)
    assert not r.leaves(1, 0.1, 0.0, 0.0, 0.2 * BW)


def test_thresholds_are_strict() -> None:
    r = rule("any")
    assert not r.leaves(1, 0.1, 0.0, 0.0, 0.15 * BW)
    assert not r.leaves(0, 0.1, 0.0, math.radians(6.0), 0.25 * BW)


def test_bad_rule_and_bad_fraction_are_refused() -> None:
    with pytest.raises(ValueError, match="transition_rule = 'most'"):
        OslThresholds(body_weight_n=BW, transition_rule="most")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="unloading_fraction = 3.0"):
        OslThresholds(body_weight_n=BW, unloading_fraction=3.0)


def test_torque_uses_the_new_phases_gains_and_is_clipped() -> None:
    ctrl = OslImpedanceController(OSL_DEFAULT_KNEE, OSL_DEFAULT_ANKLE, OslThresholds(body_weight_n=BW))
    # loaded and dorsiflexed: STF -> STE in this update, STE's gains apply
    knee, rate, ankle = 0.2, 0.5, math.radians(7.0)
    tk, ta = ctrl.update(knee, rate, ankle, 0.0, 0.5 * BW)
    assert ctrl.phase is Phase.STE and ctrl.transitioned
    k, b, eq = 99.372, 1.272, math.radians(8.0)
    assert tk == pytest.approx(-(k * (knee - eq) + b * rate), abs=1e-12)
    ka, ba, eqa = 79.498, 0.063, math.radians(-20.0)
    assert ta == pytest.approx(-(ka * (ankle - eqa) + ba * 0.0), abs=1e-12)
    # a knee far from equilibrium saturates at the actuator's peak
    tk, _ = ctrl.update(2.0, 0.0, ankle, 0.0, 0.5 * BW)
    assert tk == -OSL_KNEE_PEAK_NM


def test_knee_impedance_changes_at_the_next_update() -> None:
    ctrl = OslImpedanceController(OSL_DEFAULT_KNEE, OSL_DEFAULT_ANKLE, OslThresholds(body_weight_n=BW))
    before, _ = ctrl.update(0.3, 0.0, 0.0, 0.0, 0.0)
    stiffer = Impedance.from_array(OSL_DEFAULT_KNEE.to_array() * np.array([2.0, 1.0, 1.0]))
    ctrl.set_knee_impedance(stiffer)
    after, _ = ctrl.update(0.3, 0.0, 0.0, 0.0, 0.0)
    assert ctrl.phase is Phase.STF
    assert after == pytest.approx(2.0 * before, rel=1e-12)
