"""The leg's control rate (``LegSettings.rate_hz``): its range, its default, the plant's physics ticks per
control tick, and what the run directory, the CLI and the serve layer do with it.  No wall-clock timing:
everything here counts ticks."""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import numpy as np
import pytest

from kneetune.hardware.direct import (
    DEFAULT_LEG_RATE_HZ,
    DirectLeg,
    LegSettings,
    control_config,
    direct_walker,
    leg_rate_hz,
)
from kneetune.hardware.plant import (
    MODE_IMPEDANCE,
    REG_B_UNITS,
    REG_K_UNITS,
    REG_MODE,
    REG_POS_COUNTS,
    VirtualPlant,
    physics_ticks_per_tick,
)
from kneetune.sim.registry import make_physics
from kneetune.subjects import make_subject


@pytest.fixture(scope="module")
def adult():
    return make_subject("adult")


@pytest.mark.parametrize("rate", [99.0, 1001.0, float("nan"), float("inf"), True])
def test_a_rate_outside_the_range_is_refused_naming_it(rate):
    with pytest.raises(ValueError, match=r"leg rate_hz = .* is outside \[100, 1000\] Hz"):
        LegSettings(rate_hz=rate)


def test_a_rate_that_does_not_divide_the_walkers_rate_is_refused_naming_the_allowed_ones(adult):
    with pytest.raises(ValueError, match=r"rate_hz = 400 must divide adult's control rate of 900 Hz .*"
                                         r"one of 900, 450, 300, 225, 180, 150, 100 Hz"):
        leg_rate_hz(adult, LegSettings(rate_hz=400.0))
    with pytest.raises(ValueError, match="must divide"):
        leg_rate_hz(make_subject("adult-compass"), LegSettings(rate_hz=900.0))  # faster than its walker


def test_the_default_rate_is_300_hz_and_the_footed_walker_takes_3_physics_ticks_per_control_tick(adult):
    assert DEFAULT_LEG_RATE_HZ == 300.0
    for name in ("adult", "adult-compass", "tutorial"):
        assert leg_rate_hz(make_subject(name)) == 300.0
    assert physics_ticks_per_tick(adult, 300.0) == 3
    cfg = control_config(adult, LegSettings())
    assert cfg.rate_hz == cfg.limits.rate_hz == 300.0
    leg = DirectLeg(adult, adult.nominal_impedance, LegSettings())
    assert leg.plant.rate_hz == 300.0 and leg.plant.ticks_per_tick == 3
    assert leg.loop.fsm._period == 1.0 / 300.0  # noqa: SLF001 - the FSM runs at the leg rate
    for _ in range(30):
        leg.loop.tick(leg.tick, 0.0, 0.0)
        leg.tick += 1
    assert leg.plant.falls == 0
    assert leg.plant.physics.step_count == 3 * (leg.tick - 1)  # the first tick reads, it does not advance
    assert leg.plant.tick == leg.tick - 1


def _held(subject, rate_hz, ticks):
    """The plant with one impedance held in its registers (no control loop) for ``ticks`` control ticks."""
    plant = VirtualPlant(subject, make_physics("mujoco", subject), np.zeros(8), rate_hz=rate_hz)
    reg = plant.registers
    reg[REG_MODE] = MODE_IMPEDANCE
    reg[REG_K_UNITS], reg[REG_B_UNITS] = 150, 4000
    reg[REG_POS_COUNTS] = plant.units.position_counts(0.35)
    out = []
    for _ in range(ticks):
        plant.advance()
        out.append((plant.knee_rad, plant.knee_vel_rad_per_s, plant.torque_nm, plant.foot_own_n, plant.foot_other_n))
    assert plant.falls == 0
    return np.array(out)


def test_a_slower_leg_holds_the_command_and_the_actpack_and_the_person_keep_the_walkers_rate(adult):
    """Known answer: with the registers held, a 300-Hz leg's plant is the 900-Hz plant read every third
    tick, bit for bit: the actpack renders the held impedance at every physics tick (its firmware loop), the
    intact knee and the ankles run their FSMs at 900 Hz.  Holding the torque over the control tick, or
    running the intact knee at the leg's rate, would differ."""
    n = 120  # 0.4 s: the held impedance does not let the walker fall yet
    slow = _held(adult, 300.0, n)
    fast = _held(adult, None, 3 * n)
    np.testing.assert_array_equal(slow, fast[2::3])


def test_the_footed_adult_walks_the_default_300_hz_leg_as_the_900_hz_leg_within_the_tuning_tolerance(adult):
    """The leg's rate changes the gait by less than the tuners' tolerance: per phase the peak within
    1.5 deg (``Bounds.tolerance_peak_rad``) and the duration within 1 % of the cycle (measured
    2026-12-22: 0.56 deg, 0.55 %; scripts/leg_rate_gait.py); no fall in 8 measured cycles."""
    from kneetune.task.problem import Bounds

    feats = {}
    for rate in (900.0, 300.0):
        w = direct_walker(adult, adult.nominal_impedance, LegSettings(rate_hz=rate))
        cyc = [w.walk(adult.nominal_impedance) for _ in range(8)]
        assert not any(c.fell for c in cyc) and w.source.plant.falls == 0
        f = [c.cycles[0].prosthetic for c in cyc[3:]]
        feats[rate] = (np.mean([x.peaks_rad() for x in f], axis=0), np.mean([x.durations_s() for x in f], axis=0))
    peaks = np.abs(feats[300.0][0] - feats[900.0][0])
    durs = np.abs(feats[300.0][1] - feats[900.0][1]) / feats[900.0][1].sum()
    assert peaks.max() < Bounds().tolerance_peak_rad, np.degrees(peaks)
    assert durs.max() < 0.01, durs


@pytest.mark.parametrize("floor", [-1.0, 50.5, float("nan"), True])
def test_a_watchdog_floor_outside_its_range_is_refused_naming_it(floor):
    with pytest.raises(ValueError, match=r"leg watchdog_floor_ms = .* is outside \[0, 50\] ms"):
        LegSettings(watchdog_floor_ms=floor)


def test_the_watchdog_deadline_is_two_and_a_half_periods_at_least_the_floor():
    from kneetune.hardware.direct import WATCHDOG_FLOOR_MS, watchdog_deadline_s

    assert WATCHDOG_FLOOR_MS == 0.0  # by default a control stall is safe within 3 ticks
    assert watchdog_deadline_s(300.0, LegSettings()) == 2.5 / 300.0
    assert watchdog_deadline_s(300.0, LegSettings(watchdog_floor_ms=25.0)) == 0.025
    assert watchdog_deadline_s(100.0, LegSettings(watchdog_floor_ms=25.0)) == 2.5 / 100.0  # the periods' own
    assert watchdog_deadline_s(900.0, LegSettings(watchdog_floor_ms=5.0)) == 0.005


def test_the_run_directory_records_the_leg_rate(adult):
    from kneetune.experiment.config import ExperimentConfig
    from kneetune.hardware.run import RunOptions, run_identity

    cfg = ExperimentConfig(tuner="fpi", subject="adult")
    assert run_identity(cfg, LegSettings(), RunOptions())["rate_hz"] == 300.0
    assert run_identity(cfg, LegSettings(rate_hz=900.0), RunOptions())["rate_hz"] == 900.0
    assert run_identity(cfg, LegSettings(watchdog_floor_ms=25.0), RunOptions())["watchdog_floor_ms"] == 25.0
    compass = dataclasses.replace(cfg, subject="adult-compass")
    assert run_identity(compass, LegSettings(), RunOptions())["rate_hz"] == 300.0


@pytest.mark.parametrize("args", [["leg", "run", "--virtual", "--subject", "adult", "--rate-hz", "400"],
                                  ["leg", "check", "--virtual", "--subject", "adult-compass", "--rate-hz", "900"],
                                  ["bench", "leg", "--subject", "adult", "--rate-hz", "400", "--out", "OUT"]])
def test_the_cli_refuses_a_bad_rate_in_one_line_before_anything_starts(args, tmp_path):
    out = tmp_path / "BENCHMARKS.md"
    args = [str(out) if a == "OUT" else a for a in args]
    r = subprocess.run([sys.executable, "-m", "kneetune.cli.main", *args], capture_output=True, text=True, timeout=300,
                       cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("kneetune: error: ") and "rate_hz" in lines[0], r.stderr
    assert r.stdout == ""
    assert not out.exists() and list(tmp_path.iterdir()) == []  # nothing written
