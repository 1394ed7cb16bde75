import math

import numpy as np
import pytest

from kneetune.impedance import Impedance, impedance_from_mapping, load_impedance_toml
from kneetune.phases import Phase


def test_vector_roundtrip_is_phase_major(tutorial):
    imp = tutorial.nominal_impedance
    vec = imp.to_vector()
    assert vec.shape == (12,)
    assert vec[3] == imp[Phase.STE].stiffness_nm_per_rad
    assert vec[8] == imp[Phase.SWF].equilibrium_rad
    assert Impedance.from_vector(vec) == imp


def test_bad_shape_and_nan_are_rejected():
    with pytest.raises(ValueError, match=r"4 x 3"):
        Impedance.from_array(np.ones((3, 3)))
    arr = np.ones((4, 3))
    arr[2, 1] = math.nan
    with pytest.raises(ValueError, match=r"SWF\.damping_nms_per_rad = nan is not finite"):
        Impedance.from_array(arr)


def test_out_of_range_names_phase_parameter_value_and_range(tutorial):
    arr = tutorial.nominal_impedance.to_array()
    arr[1, 0] = 1e6
    with pytest.raises(ValueError, match=r"STE K = 1e\+06 is outside the admissible range \["):
        tutorial.impedance_range.validate(Impedance.from_array(arr))
    arr = tutorial.nominal_impedance.to_array()
    arr[3, 2] = math.radians(80)
    with pytest.raises(ValueError, match=r"SWE theta_e = 80 deg is outside the admissible range \[.* deg"):
        tutorial.impedance_range.validate(Impedance.from_array(arr))


def test_toml_roundtrip_and_errors(tmp_path, tutorial):
    p = tmp_path / "imp.toml"
    p.write_text(tutorial.nominal_impedance.to_toml())
    loaded = load_impedance_toml(p)
    np.testing.assert_allclose(loaded.to_array(), tutorial.nominal_impedance.to_array(), rtol=1e-12)

    p.write_text("[STF]\nstiffness_nm_per_rad = 1\n")
    with pytest.raises(ValueError, match=r"missing table \[STE\]"):
        load_impedance_toml(p)
    both = {ph.name: {"stiffness_nm_per_rad": 1.0, "damping_nms_per_rad": 0.1, "equilibrium_deg": 5.0,
                      "equilibrium_rad": 0.1} for ph in Phase}
    with pytest.raises(ValueError, match="needs exactly one of equilibrium_deg, equilibrium_rad"):
        impedance_from_mapping(both)
    no_k = {ph.name: {"damping_nms_per_rad": 0.1, "equilibrium_deg": 5.0} for ph in Phase}
    with pytest.raises(ValueError, match=r"\[STF\] is missing stiffness_nm_per_rad"):
        impedance_from_mapping(no_k)
    p.write_text("not = [toml")
    with pytest.raises(ValueError, match="not valid TOML"):
        load_impedance_toml(p)
    with pytest.raises(ValueError, match="does not exist"):
        load_impedance_toml(tmp_path / "missing.toml")
    table = {"stiffness_nm_per_rad": 1.0, "damping_nms_per_rad": 0.1, "equilibrium_deg": 5.0}
    data = {ph.name: dict(table) for ph in Phase}
    data["SWF"]["stifness"] = 2.0
    with pytest.raises(ValueError, match=r"\[SWF\] has unknown key"):
        impedance_from_mapping(data)
    data = {ph.name: dict(table) for ph in Phase}
    data["STF"]["damping_nms_per_rad"] = "high"
    with pytest.raises(ValueError, match=r"STF.damping_nms_per_rad = 'high' is not a number"):
        impedance_from_mapping(data)


def test_restoring_sign():
    imp = Impedance.from_array([[10.0, 1.0, 0.2]] * 4)
    p = imp[Phase.STF]
    assert p.torque_nm(0.3, 0.0) == pytest.approx(-1.0)  # flexed past equilibrium: extend
    assert p.torque_nm(0.1, 0.0) == pytest.approx(1.0)
    assert p.torque_nm(0.2, 2.0) == pytest.approx(-2.0)  # flexing: damping opposes


def test_target_file(tmp_path):
    from kneetune.task.targets import load_target_toml

    p = tmp_path / "target.toml"
    tables = (f"[{ph.name}]\npeak_deg = {10.0 * (i + 1)}\nduration_s = 0.25\n" for i, ph in enumerate(Phase))
    p.write_text("".join(tables))
    t = load_target_toml(p)
    np.testing.assert_allclose(t.peaks(), np.radians([10.0, 20.0, 30.0, 40.0]))
    np.testing.assert_allclose(t.durations(), 0.25)
    p.write_text(p.read_text().replace("duration_s = 0.25\n", "", 1))
    with pytest.raises(ValueError, match=r"\[STF\] is missing duration_s"):
        load_target_toml(p)
    p.write_text("[STF]\npeak_deg = 'x'\n")
    with pytest.raises(ValueError, match="STF.peak_deg = 'x' is not a number"):
        load_target_toml(p)
