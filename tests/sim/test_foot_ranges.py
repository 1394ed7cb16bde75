"""The footed walker's continuous clean check (kneetune.sim.foot_ranges): what it flags and what it lets walk."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kneetune.impedance import Impedance
from kneetune.phases import Phase
from kneetune.sim.foot_ranges import check_walk, scuffs
from kneetune.subjects import make_subject
from kneetune.subjects.model import Subject
from tests.conftest import require_backend


def test_scuff_is_a_contact_begun_and_ended_in_swing() -> None:
    st, se, sf, sw = int(Phase.STF), int(Phase.STE), int(Phase.SWF), int(Phase.SWE)
    #          stance ...   toe-off  swing, a touch in swing, swing, heel strike (begins in SWE), stance
    phase = np.array([st, st, se, se, sf, sf, sf, sf, sw, sw, sw, sw, st, st], dtype=np.int8)
    on = np.array([1, 1, 1, 1, 1, 0, 0, 1, 1, 0, 0, 1, 1, 1], dtype=bool)
    t = np.arange(len(on), dtype=np.float64) * 0.01
    touching = np.stack([on, np.zeros_like(on)], axis=1)
    assert scuffs(phase, touching, t, 0.0) == 1  # the touch at ticks 7-8; not toe-off, not heel strike
    assert scuffs(phase, touching, t, 0.08) == 0  # counted from its start only
    clean = on.copy()
    clean[7:9] = False
    assert scuffs(phase, np.stack([clean, clean], axis=1), t, 0.0) == 0


@pytest.fixture(scope="module")
def adult() -> Subject:
    require_backend("mujoco")
    return make_subject("adult")


def _stf(s: Subject, k: float = 1.0, b: float = 1.0, theta_deg: float = 0.0) -> Impedance:
    arr = s.nominal_impedance.to_array()
    arr[0, 0] *= k
    arr[0, 1] *= b
    arr[0, 2] += math.radians(theta_deg)
    return Impedance.from_array(arr)


def test_nominal_walks_clean_and_a_stiff_flexing_stance_falls(adult: Subject) -> None:
    c = check_walk(adult, _stf(adult), cycles=16, settle=6)
    assert c.clean, c.violations
    assert c.cycles == 16 and c.scuffs == 0 and 5.0 < c.stance_peak_deg < 15.0 and c.slip_mm < 5.0
    # STF K x5 towards an equilibrium 30 deg further flexed: the knee gives way in the first stance
    bad = check_walk(adult, _stf(adult, k=5.0, theta_deg=30.0), cycles=16, settle=6)
    assert not bad.clean and bad.violations[0].startswith("fell")


def test_torque_bound_flags_a_damper_over_the_leg_cap(adult: Subject) -> None:
    """STF B x4: the walker walks, but the damper commands 2.4 N m/kg at heel strike."""
    c = check_walk(adult, _stf(adult, b=4.0), cycles=16, settle=6, max_torque_nm_per_kg=2.0)
    assert c.cycles == 16 and c.torque_nm_per_kg > 2.0
    assert [v for v in c.violations if v.startswith("knee torque")]
    free = check_walk(adult, _stf(adult, b=4.0), cycles=16, settle=6)
    assert not [v for v in free.violations if v.startswith("knee torque")]
