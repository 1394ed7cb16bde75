"""The virtual leg's processes behind the SDK's interfaces (needs .venv-osl: make test runs it there)."""

import dataclasses
import os
import signal

import numpy as np
import pytest

from kneetune.hardware.direct import LegSettings
from kneetune.hardware.plant import Fault, FaultSpec
from kneetune.tuning.config import ExperimentConfig
from tests.hardware.conftest import require_sdk


def _cfg(max_cycles: int) -> ExperimentConfig:
    cfg = ExperimentConfig(tuner="fpi", subject="adult", seed=0)
    return dataclasses.replace(cfg, protocol=dataclasses.replace(cfg.protocol, max_cycles=max_cycles))


def test_virtual_leg_trial_matches_the_direct_leg_of_the_same_seed(tmp_path):
    require_sdk()
    from kneetune.hardware.run import RunOptions, run_virtual_leg
    from kneetune.hardware.session import start_virtual
    from kneetune.hardware.trial import prepare_trial, run_direct_leg_trial, run_leg_trial
    from kneetune.hardware.walker import LegWalker

    cfg = _cfg(8)
    direct = run_direct_leg_trial(cfg, 0, LegSettings())
    setup = prepare_trial(cfg, 0, LegSettings())
    ses = start_virtual("adult", setup.initial, LegSettings(), paced=False)
    try:
        walker = LegWalker(setup.subject, ses.source, backend="osl-virtual")
        virtual = run_leg_trial(cfg, setup, walker)
    finally:
        ses.stop()
        ses.close()
    assert virtual.record is not None and direct.record is not None
    np.testing.assert_array_equal(np.array(virtual.record.peak_error_rad), np.array(direct.record.peak_error_rad))
    np.testing.assert_array_equal(np.array(virtual.record.impedance), np.array(direct.record.impedance))
    # and the logs: one Parquet file per cycle with units in the schema
    out = run_virtual_leg(_cfg(2), LegSettings(), RunOptions(paced=False, out_dir=tmp_path))
    import pyarrow.parquet as pq

    files = sorted((tmp_path / "cycles").glob("cycle_*.parquet"))
    assert out["leg_cycles"] >= 3 and len(files) == out["leg_cycles"]
    t = pq.read_table(files[0])
    assert b"kneetune.units" in t.schema.metadata and "k_rendered" in t.column_names
    assert t.column("phase").to_pylist()[0] == 0  # a cycle starts at a heel strike (STF)


@pytest.mark.parametrize("fault, within", [("nan-encoder", 0), ("sdk-error", 0), ("frozen-encoder", 12)])
def test_sensor_and_sdk_faults_reach_the_safe_impedance(fault, within):
    require_sdk()
    from kneetune.hardware.run import RunOptions, run_virtual_leg

    out = run_virtual_leg(_cfg(40), LegSettings(), RunOptions(paced=False, fault=FaultSpec.parse(f"{fault}@2.0")))
    trips = [t for t in out["watchdog_trips"] if t["source"] == "supervisor"]
    assert len(trips) == 1
    assert trips[0]["t_s"] >= 2.0
    # nan and SDK errors: the same tick (target: within one); frozen: detection needs the joint to move
    assert trips[0]["safe_within_ticks"] <= within
    assert out["control_state"] == "stopped" and out["stopped"]


def test_stalled_tuner_keeps_validated_impedance_then_restores_the_initial(tmp_path):
    require_sdk()
    import pyarrow.parquet as pq

    from kneetune.hardware.run import RunOptions, run_virtual_leg
    from kneetune.subjects import make_subject

    out = run_virtual_leg(_cfg(40), LegSettings(), RunOptions(paced=False, fault=FaultSpec(Fault.TUNER_STALL, 3.0),
                                                               out_dir=tmp_path))
    assert out["tuner_stalled"]
    reverts = [t for t in out["watchdog_trips"] if t["source"] == "control"]
    assert len(reverts) == 1 and reverts[0]["t_s"] > 3.0
    high = make_subject("adult").impedance_range.high()
    for f in (tmp_path / "cycles").glob("*.parquet"):
        t = pq.read_table(f)
        assert max(t.column("k_target").to_pylist()) <= high[:, 0].max() + 1e-9
        assert max(t.column("b_target").to_pylist()) <= high[:, 1].max() + 1e-9


def test_watchdog_takes_over_a_hung_control_process():
    require_sdk()
    from kneetune.hardware.run import RunOptions, run_virtual_leg

    out = run_virtual_leg(_cfg(40), LegSettings(), RunOptions(paced=True, fault=FaultSpec(Fault.CONTROL_STALL, 1.0)))
    wd = [t for t in out["watchdog_trips"] if t["source"] == "watchdog"]
    assert len(wd) == 1
    assert wd[0]["safe_within_ticks"] <= 15 + 10  # its timeout (15 periods) plus scheduling slack
    assert out["control_exit"] == -signal.SIGKILL


def test_sigint_stops_the_actuator_within_one_period_and_exits_130(tmp_path):
    require_sdk()
    from tests.hardware.legproc import start_leg, wait_ticking

    proc = start_leg(tmp_path)
    try:
        wait_ticking(proc)  # the leg walks (not a fixed sleep: a loaded machine starts it late)
        os.killpg(proc.pid, signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "within one" in lines[0], err
    assert out == ""


def test_realtime_smoke_rate_within_five_percent():
    """Lenient: the precise figures are in BENCHMARKS.md (kneetune bench leg).  A loop
    paced in real time cannot keep its rate on a machine whose cores are all busy with
    other work, so the test is skipped there (it says so) rather than failed."""
    require_sdk()
    import os

    from kneetune.hardware.run import RunOptions, run_virtual_leg

    load = os.getloadavg()[0]
    if load > (os.cpu_count() or 1):
        pytest.skip(f"load average {load:.1f} exceeds the {os.cpu_count()} cores: a real-time rate is not measurable")

    out = run_virtual_leg(_cfg(3), LegSettings(), RunOptions(paced=True))
    assert abs(out["rate_hz_mean"] - 300.0) <= 15.0


def test_leg_check_on_the_virtual_leg_reports_units_and_signs():
    require_sdk()
    from kneetune.hardware.check import check_virtual

    readings = {r.name: r for r in check_virtual("adult", samples=5)}
    assert all(r.ok for r in readings.values())
    assert readings["knee angle (joint encoder)"].mean == pytest.approx(0.12)  # the walker's initial flexion
    assert readings["own-foot load"].unit == "N"


def test_missing_sdk_gives_one_line_naming_the_extra():
    from kneetune.hardware.sdk import SdkMissing
    from kneetune.hardware.sdk import require_sdk as req

    try:
        req(dephy=True)
    except SdkMissing as exc:
        assert "kneetune[osl]" in str(exc) and "\n" not in str(exc)
    else:
        pytest.skip("the SDK is installed here")
