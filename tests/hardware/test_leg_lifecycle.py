"""The leg's processes die with the command that started them; one run per --out directory.

Needs the SDK (.venv-osl: make test runs tests/hardware there)."""

import os
import signal
import time

import numpy as np
import pytest

from tests.hardware.conftest import require_sdk
from tests.hardware.legproc import alive, start_leg, wait_ticking


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_a_killed_leg_run_leaves_no_process_and_no_shared_memory(tmp_path, sig):
    """SIGTERM or SIGKILL of `leg run` (the command only, not its process group): within 2 s the
    control process, the watchdog and the resource tracker are gone, and so is /dev/shm's session."""
    require_sdk()
    proc = start_leg(tmp_path)
    try:
        kids, shm = wait_ticking(proc)
        os.kill(proc.pid, sig)
        out, err = proc.communicate(timeout=30)
        end = time.monotonic() + 2.0
        while time.monotonic() < end and (any(map(alive, kids)) or shm.exists()):
            time.sleep(0.05)
        assert not [k for k in kids if alive(k)], f"left running after {sig.name}: {kids}"
        assert not shm.exists(), f"{shm} left after {sig.name}"
        if sig == signal.SIGTERM:
            assert proc.returncode == 143, err
            lines = [ln for ln in err.splitlines() if ln.strip()]
            assert len(lines) == 1 and "SIGTERM" in lines[0] and "stopped" in lines[0], err
            assert out == ""
        else:
            assert proc.returncode == -signal.SIGKILL
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def test_an_orphaned_control_process_commands_the_safe_impedance_and_stops(tmp_path):
    """After SIGKILL of the command the control process commands the safe impedance in the tick it
    finds its parent gone, and the watchdog writes that into the run's events."""
    require_sdk()
    out_dir = tmp_path / "run"
    proc = start_leg(tmp_path, "--out", str(out_dir))
    try:
        kids, shm = wait_ticking(proc)
        regs = np.memmap(shm / "registers.f64", dtype=np.float64, mode="r", shape=(8,)).copy()
        assert regs[0] == 3  # walking in IMPEDANCE mode
        os.kill(proc.pid, signal.SIGKILL)
        proc.communicate(timeout=30)
        end = time.monotonic() + 2.0
        while time.monotonic() < end and any(map(alive, kids)):
            time.sleep(0.05)
        assert not [k for k in kids if alive(k)]
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    from kneetune.hardware.events import read_events

    kinds = [e["event"] for e in read_events(out_dir / "events.jsonl")]
    assert "parent_gone" in kinds
    safe = [e for e in read_events(out_dir / "events.jsonl") if e["event"] == "safe_state"]
    assert safe and safe[-1]["source"] == "control"
