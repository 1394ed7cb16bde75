"""kneetune's Open-Source Leg FSM against MyoSuite's MyoOSLController on recorded sensor traces."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.myosuite.conftest import require_myosuite

require_myosuite()

from kneetune.controller.prosthesis_fsm import OSL_DEFAULT_ANKLE, OSL_DEFAULT_KNEE  # noqa: E402
from kneetune.impedance import Impedance  # noqa: E402
from kneetune.sim import myosuite_fsm as xc  # noqa: E402


@pytest.fixture(scope="module")
def traces() -> list[xc.SensorTrace]:
    return [
        xc.sample_gait_trace(),
        xc.walker_trace("tutorial", cycles=4),
        xc.myosuite_env_trace(seed=0, steps=200),
        xc.myosuite_env_trace(seed=2, steps=200, reset_type="osl_init"),
    ]


def test_any_reproduces_myosuite_phases_and_torques_on_every_trace(traces: list[xc.SensorTrace]) -> None:
    for tr in traces:
        c = xc.cross_check(tr, rule="any")
        assert c.transitions >= 3, f"{tr.name}: too few transitions to test anything"
        assert c.phases_equal, f"{tr.name}: first phase mismatch at sample {c.first_phase_mismatch}"
        assert c.max_torque_diff_nm <= 1e-9, tr.name


def test_all_is_not_myosuites_rule(traces: list[xc.SensorTrace]) -> None:
    for tr in traces:
        assert not xc.cross_check(tr, rule="all").phases_equal, tr.name


def test_agreement_holds_for_other_gains(traces: list[xc.SensorTrace]) -> None:
    rng = np.random.default_rng(3)
    for tr in traces[:2]:
        knee = Impedance.from_array(OSL_DEFAULT_KNEE.to_array() * rng.uniform(0.5, 1.5, (4, 3)))
        ankle = Impedance.from_array(OSL_DEFAULT_ANKLE.to_array() * rng.uniform(0.5, 1.5, (4, 3)))
        c = xc.cross_check(tr, knee, ankle, rule="any")
        assert c.agrees(1e-9), (tr.name, c)


def test_uploaded_parameters_reach_myosuites_state_machine_only_after_change_osl_mode() -> None:
    from myosuite.envs.myo.assets.leg.myoosl_control import MyoOSLController

    ctrl = MyoOSLController(70.0, init_state="e_stance")
    params = ctrl.getOSLparam[0]
    params["e_stance"]["gain"]["knee_stiffness"] = 500.0
    ctrl.set_osl_param_batch(params, mode=0)
    ctrl.start()
    sens = {"knee_angle": 0.3, "knee_vel": 0.0, "ankle_angle": 0.0, "ankle_vel": 0.0, "load": 0.0}
    ctrl.update(sens)
    default = ctrl.get_osl_torque()["knee"]
    assert default == pytest.approx(99.372 * (math.radians(5.0) - 0.3))
    ctrl.change_osl_mode(0)
    ctrl.update(sens)
    assert ctrl.get_osl_torque()["knee"] == pytest.approx(500.0 * (math.radians(5.0) - 0.3))


def test_myosuites_array_upload_raises_key_error() -> None:
    from myosuite.envs.myo.assets.leg.myoosl_control import MyoOSLController

    ctrl = MyoOSLController(70.0)
    with pytest.raises(KeyError, match="knee"):
        ctrl.set_osl_param_batch(np.zeros(64), mode=0)


def test_the_kneetune_side_runs_through_myosuites_api_with_these_gains() -> None:
    tr = xc.sample_gait_trace(cycles=1)
    th = xc.thresholds_for(tr, "any")
    ctrl = xc.make_myosuite_controller(tr.body_mass_kg, th, OSL_DEFAULT_KNEE, OSL_DEFAULT_ANKLE, tr.initial_phase)
    state = ctrl.STATE_MACHINE.current_state
    assert state.get_name() == "e_swing"
    assert state.state_variables["knee_target_angle"] == pytest.approx(math.radians(60.0))
    assert state.thresholds["knee_vel"] == (pytest.approx(math.radians(3.0)), "below")
