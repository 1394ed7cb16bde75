"""The footed adult on the leg's control loop (no SDK): its control rate, no fall, the safety checks."""

import numpy as np
import pytest

from kneetune.hardware.direct import DirectLeg, LegSettings, direct_walker
from kneetune.hardware.plant import Fault, FaultSpec
from kneetune.subjects import make_subject


@pytest.fixture(scope="module")
def foot():
    return make_subject("adult-foot")


def test_the_footed_adult_walks_the_direct_leg_at_its_own_control_rate(foot):
    """With a torque limit far above anything the nominal asks (10 N m/kg) and the papers'
    two-foot FSM the leg walks the footed adult without a fall, at 900 Hz (``rate_hz`` 900:
    one physics tick per control tick; the default is 300 Hz, tests/hardware/test_leg_rate.py)."""
    from kneetune.hardware.limits import CommandLimits

    limits = CommandLimits.for_subject(foot.impedance_range, foot.knee_range_rad,
                                       max_torque_nm=10.0 * foot.body_mass_kg, rate_hz=foot.control_rate_hz)
    settings = LegSettings(fsm="two-foot", limits=limits, rate_hz=foot.control_rate_hz)
    assert DirectLeg(foot, foot.nominal_impedance, settings).plant.rate_hz == foot.control_rate_hz == 900.0
    w = direct_walker(foot, foot.nominal_impedance, settings)
    cycles = [w.walk(foot.nominal_impedance) for _ in range(6)]
    assert not any(c.fell for c in cycles)
    assert w.source.plant.falls == 0  # nor between the measured cycles
    assert all(0.9 < c.cycles[0].prosthetic.duration_s < 1.2 for c in cycles)  # the footed adult's 1.045 s
    err = w.rendered[-1].error()
    assert np.all(err[:, 0] <= 0.3975 / 2 + 1e-9)  # K within half a device unit, as on the point-footed leg


@pytest.mark.parametrize("rate", [900.0, 300.0])
def test_a_nan_encoder_on_the_footed_leg_commands_the_safe_state_on_the_same_tick(foot, rate):
    from kneetune.hardware.shm import COL
    from kneetune.hardware.supervisor import SupervisorConfig

    leg = DirectLeg(foot, foot.nominal_impedance, LegSettings(rate_hz=rate), fault=FaultSpec(Fault.NAN_ENCODER, 1.5))
    while leg.running():
        leg.pump()
    rows = leg.ring.rows(0, leg.ring.count)
    sup, tick, k_cmd = rows[COL["supervisor"]], rows[COL["tick"]], rows[COL["k_cmd"]]
    tripped = np.flatnonzero(sup != 0)
    assert tripped.size, "the supervisor never tripped"
    first = leg.plant.fault_first_tick
    assert first == round(1.5 * rate)  # leg time runs at the leg's control rate
    assert int(tick[tripped[0]]) == first  # the same tick as the first faulty reading
    np.testing.assert_array_equal(k_cmd[tripped[0]:], SupervisorConfig().safe_stiffness_nm_per_rad)
    assert len(tick) - tripped[0] == round(0.5 * rate) + 1  # held 0.5 s, then stopped


@pytest.mark.parametrize("fsm", ["prosthesis", "two-foot"])
def test_the_footed_nominal_walks_the_leg_under_its_default_torque_limit(foot, fsm):
    """The footed nominal is searched under 1.4 N m/kg of commanded knee torque, so the leg's default
    limits (2 N m/kg) render it: no fall in 6 cycles with either FSM, and the leg's torque stays
    under its cap (before the bound the SWE spring asked 8.7 N m/kg and the walker fell).  With the
    papers' two-foot FSM, the simulated walker's, it stays under the search's bound too; the
    prosthesis-only FSM leaves STE later (its own load cell), with the knee already flexing under
    STE's damping: 1.5 N m/kg there."""
    from kneetune.hardware.direct import LEG_TORQUE_CAP_NM_PER_KG
    from kneetune.hardware.shm import COL
    from kneetune.sim.continuous_gait import MAX_KNEE_TORQUE_NM_PER_KG

    w = direct_walker(foot, foot.nominal_impedance, LegSettings(fsm=fsm))
    cycles = [w.walk(foot.nominal_impedance) for _ in range(6)]
    assert not any(c.fell for c in cycles)
    assert w.source.plant.falls == 0
    leg = w.source
    torque = leg.ring.rows(0, leg.ring.count)[COL["torque_nm"]]
    bound = MAX_KNEE_TORQUE_NM_PER_KG if fsm == "two-foot" else LEG_TORQUE_CAP_NM_PER_KG
    assert np.abs(torque).max() < bound * foot.body_mass_kg
