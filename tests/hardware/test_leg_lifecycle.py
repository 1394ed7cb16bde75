"""The leg's processes die with the command that started them; one run per --out directory.

Needs the SDK (.venv-osl: make test runs tests/hardware there)."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tests.hardware.conftest import require_sdk

SRC = str(Path(__file__).resolve().parents[2] / "src")


def _children(pid: int) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
        except OSError:
            continue
        if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
            out.append(int(d.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")


def _session_dir(pid: int) -> Path | None:
    try:
        maps = Path(f"/proc/{pid}/maps").read_text()
    except OSError:
        return None
    for line in maps.splitlines():
        if "kneetune-leg-" in line and line.rstrip().endswith("status.f64"):
            return Path(line.split(maxsplit=5)[5]).parent
    return None


def _start_leg(tmp_path: Path, *extra: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "kneetune.cli.main", "leg", "run", "--virtual", "--max-cycles", "1000", *extra],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True, cwd=tmp_path,
        env={**os.environ, "PYTHONPATH": SRC},
    )


def _wait_ticking(proc: subprocess.Popen[str], ticks: int = 150, timeout_s: float = 120.0) -> tuple[list[int], Path]:
    """The command's children (control, watchdog, resource tracker) and the session's shared memory,
    once the control loop has run ``ticks`` ticks."""
    from kneetune.hardware.shm import S_HEARTBEAT, S_N

    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        assert proc.poll() is None, proc.communicate()
        kids = _children(proc.pid)
        shm = next((d for d in map(_session_dir, kids) if d is not None), None)
        if shm is not None and (shm / "status.f64").exists():
            status = np.memmap(shm / "status.f64", dtype=np.float64, mode="r", shape=(S_N,))
            if status[S_HEARTBEAT] >= ticks and len(kids) >= 3:
                return kids, shm
        time.sleep(0.1)
    raise AssertionError("the virtual leg did not start ticking")


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_a_killed_leg_run_leaves_no_process_and_no_shared_memory(tmp_path, sig):
    """SIGTERM or SIGKILL of `leg run` (the command only, not its process group): within 2 s the
    control process, the watchdog and the resource tracker are gone, and so is /dev/shm's session."""
    require_sdk()
    proc = _start_leg(tmp_path)
    try:
        kids, shm = _wait_ticking(proc)
        os.kill(proc.pid, sig)
        out, err = proc.communicate(timeout=30)
        end = time.monotonic() + 2.0
        while time.monotonic() < end and (any(map(_alive, kids)) or shm.exists()):
            time.sleep(0.05)
        assert not [k for k in kids if _alive(k)], f"left running after {sig.name}: {kids}"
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
    proc = _start_leg(tmp_path, "--out", str(out_dir))
    try:
        kids, shm = _wait_ticking(proc)
        regs = np.memmap(shm / "registers.f64", dtype=np.float64, mode="r", shape=(8,)).copy()
        assert regs[0] == 3  # walking in IMPEDANCE mode
        os.kill(proc.pid, signal.SIGKILL)
        proc.communicate(timeout=30)
        end = time.monotonic() + 2.0
        while time.monotonic() < end and any(map(_alive, kids)):
            time.sleep(0.05)
        assert not [k for k in kids if _alive(k)]
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    from kneetune.hardware.events import read_events

    kinds = [e["event"] for e in read_events(out_dir / "events.jsonl")]
    assert "parent_gone" in kinds
    safe = [e for e in read_events(out_dir / "events.jsonl") if e["event"] == "safe_state"]
    assert safe and safe[-1]["source"] == "control"
