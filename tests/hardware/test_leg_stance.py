"""The leg's STF -> STE guard (:mod:`kneetune.hardware.stance`): STF ends at the stance flexion peak, not at
a knee that lands flexed and still extending."""

from __future__ import annotations

import numpy as np
import pytest

from kneetune.hardware.direct import LegSettings, direct_walker, make_rule
from kneetune.hardware.stance import FlexionFirst
from kneetune.subjects import make_subject


class _Always:
    """A rule that would leave every phase at once."""

    def leaves(self, phase: int, knee_rad: float, rate: float, smooth: float, own_n: float, other_n: float) -> bool:
        return True


def test_stf_ends_only_after_the_knee_flexed_then_stopped():
    s = make_subject("adult")
    r = make_rule(s, "prosthesis", stance_flexion_first=True)
    assert r is not None
    load = 0.8 * 9.80665 * s.body_mass_kg
    assert not r.leaves(0, 0.15, -0.5, -0.5, load, 0.0)  # landed flexed, extending: the rule alone would leave
    assert make_rule(s, "prosthesis").leaves(0, 0.15, -0.5, -0.5, load, 0.0)  # (it does, without the guard)
    assert not r.leaves(0, 0.15, 0.5, 0.0, load, 0.0)  # flexing
    assert r.leaves(0, 0.20, 0.0, 0.05, load, 0.0)  # then stopped: the stance flexion peak ends STF
    assert r.leaves(1, 0.20, 0.0, 0.0, 50.0, 0.0)  # the other phases are the rule's (unloaded: STE ends)
    assert not r.leaves(0, 0.15, -0.5, -0.5, load, 0.0)  # a new STF starts without the old flexion
    assert FlexionFirst(_Always(), 0.08).leaves(2, 1.0, 0.0, 0.0, 0.0, 0.0)


def test_the_leg_uses_the_guard_by_default_and_the_rule_as_is_when_asked():
    s = make_subject("adult")
    assert isinstance(make_rule(s, "prosthesis", stance_flexion_first=LegSettings().stance_flexion_first),
                      FlexionFirst)
    assert not isinstance(make_rule(s, "prosthesis"), FlexionFirst)
    assert make_rule(s, "two-foot", stance_flexion_first=True) is None  # the papers' rule sees the other foot


#: the initial impedance of Newton's trial 1 (seed 0, footed adult, the admissible box of before its STF
#: interval was widened), per phase STF, STE, SWF, SWE: K [N m/rad], B [N m s/rad], theta_e [rad]
KNOWN_CASE = (
    (71.2605, 25.0392, 0.283576),
    (158.722, 49.1724, 0.199214),
    (15.6250, 1.33717, 0.850610),
    (42.3815, 6.08781, 0.146241),
)


@pytest.mark.parametrize("guard", [True, False])
def test_a_knee_landing_flexed_and_extending_keeps_its_stance_phases_with_the_guard(guard):
    """Known case (:data:`KNOWN_CASE`, Newton trial 1's initial impedance on the leg): SWE leaves the knee
    at 6-9 deg, extending, at heel strike.  The rule as it is leaves STF and STE within a few ticks and walks
    the stance at SWF's impedance (measured: STF 0-12 ms, STE 1-52 ms, SWF 760-838 ms); with the guard the
    phases keep the target's order of magnitude (measured: 158, 424, 233 ms)."""
    from kneetune.impedance import Impedance

    settings = LegSettings(stance_flexion_first=guard)
    subject = make_subject("adult")
    initial = Impedance.from_array(KNOWN_CASE)
    w = direct_walker(subject, initial, settings)
    durs = np.array([w.walk(initial).cycles[0].prosthetic.durations_s() for _ in range(8)])[1:]
    if guard:
        assert durs[:, 0].min() > 0.1 and durs[:, 1].min() > 0.3 and durs[:, 2].max() < 0.3, durs
    else:  # the defect the guard removes, in some of the cycles (measured: 1-2 of 7)
        assert ((durs[:, 0] < 0.05) & (durs[:, 2] > 0.6)).any(), durs
