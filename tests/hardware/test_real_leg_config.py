"""A real leg's leg.toml: limits within the actuator's ceilings; `leg check` without a leg (no SDK needed)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from kneetune.hardware.config import load_leg_config

SRC = str(Path(__file__).resolve().parents[2] / "src")


def _toml(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "leg.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("table, key, value, ceiling", [
    ("limits", "max_stiffness_nm_per_rad", "1e9", "397.49"),
    ("limits", "max_damping_nms_per_rad", "10.0", "3.18"),
    ("limits", "max_torque_nm", "200.0", "145.25"),
    ("supervisor", "safe_stiffness_nm_per_rad", "500.0", "397.49"),
])
def test_a_limit_above_the_actuators_ceiling_is_refused_naming_value_and_ceiling(tmp_path, table, key, value,
                                                                                   ceiling):
    path = _toml(tmp_path, f"[{table}]\n{key} = {value}\n")
    with pytest.raises(ValueError) as exc:
        load_leg_config(path)
    msg = str(exc.value)
    assert "\n" not in msg and key in msg and ceiling in msg and "ceiling" in msg


def test_limits_at_the_ceilings_and_below_are_accepted_and_ceilings_scale_with_the_gear_ratio(tmp_path):
    from kneetune.hardware.ceilings import ActuatorCeilings

    cfg = load_leg_config(_toml(tmp_path, "[limits]\nmax_torque_nm = 145.25\nmax_stiffness_nm_per_rad = 397.49\n"))
    assert cfg.limits.max_torque_nm == 145.25
    c = ActuatorCeilings(41.5)
    assert c.stiffness_nm_per_rad == pytest.approx(397.49, abs=0.01)
    assert c.damping_nms_per_rad == pytest.approx(3.18, abs=0.01)
    assert c.torque_nm == pytest.approx(145.25)  # the OSL's documented peak (25 A)
    assert c.continuous_torque_nm == pytest.approx(29.05)  # "~29 N m" (5 A)
    half = ActuatorCeilings(41.5 / 2)
    assert half.stiffness_nm_per_rad == pytest.approx(c.stiffness_nm_per_rad / 4)
    assert half.torque_nm == pytest.approx(c.torque_nm / 2)
    with pytest.raises(ValueError, match="ceiling"):  # the same stiffness is too much for a smaller ratio
        load_leg_config(_toml(tmp_path, "gear_ratio = 20.75\n[limits]\nmax_stiffness_nm_per_rad = 397.49\n"))


def test_leg_run_refuses_a_limit_above_its_ceiling_before_anything_starts(tmp_path):
    path = _toml(tmp_path, "[limits]\nmax_stiffness_nm_per_rad = 1e9\n")
    r = subprocess.run([sys.executable, "-m", "kneetune.cli.main", "leg", "run", "--config", str(path)],
                       capture_output=True, text=True, cwd=tmp_path, env={**os.environ, "PYTHONPATH": SRC},
                       timeout=120)
    assert r.returncode == 2 and r.stdout == ""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "1e+09" in lines[0] and "397.49" in lines[0], r.stderr


def test_leg_check_without_a_leg_names_the_port_prints_nothing_on_stdout_and_creates_nothing(tmp_path):
    port = tmp_path / "ttyACM9"
    matrix = tmp_path / "m.txt"
    matrix.write_text("\n".join(" ".join("1" if i == j else "0" for j in range(6)) for i in range(6)))
    path = _toml(tmp_path, f'actuator_port = "{port}"\nloadcell_matrix_file = "{matrix}"\n')
    home = tmp_path / "home"
    home.mkdir()
    r = subprocess.run([sys.executable, "-m", "kneetune.cli.main", "leg", "check", "--config", str(path), "--json"],
                       capture_output=True, text=True, cwd=tmp_path,
                       env={**os.environ, "PYTHONPATH": SRC, "HOME": str(home)}, timeout=120)
    assert r.returncode == 2
    assert r.stdout == ""  # --json: nothing but the JSON object, and on an error nothing at all
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and str(port) in lines[0], r.stderr
    assert list(home.iterdir()) == []  # no ~/.dephy
    assert sorted(p.name for p in tmp_path.iterdir()) == ["home", "leg.toml", "m.txt"]


def test_the_sdks_output_is_captured_and_an_error_names_the_port(capfd):
    from kneetune.hardware.ports import DeviceError, sdk_output_captured

    with pytest.raises(DeviceError) as exc:
        with sdk_output_captured("/dev/ttyACM0"):
            os.write(1, b"Warning: unable to access S3 to obtain updated available versions.\n")
            raise FileNotFoundError("available_versions.yaml")
    out, err = capfd.readouterr()
    assert out == "" and err == ""
    assert "/dev/ttyACM0" in str(exc.value) and "unable to access S3" in str(exc.value)
    with sdk_output_captured("/dev/ttyACM0") as said:
        print("chatter")
        sys.stdout.flush()
    assert said == ["chatter"] and capfd.readouterr().out == ""
    json.dumps(said)
