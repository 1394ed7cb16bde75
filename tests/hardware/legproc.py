"""Helpers for tests that run `kneetune leg run` as a command: its children, its shared memory, its ticks."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

SRC = str(Path(__file__).resolve().parents[2] / "src")


def children(pid: int) -> list[int]:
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


def alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")


def session_dir(pid: int) -> Path | None:
    try:
        maps = Path(f"/proc/{pid}/maps").read_text()
    except OSError:
        return None
    for line in maps.splitlines():
        if "kneetune-leg-" in line and line.rstrip().endswith("status.f64"):
            return Path(line.split(maxsplit=5)[5]).parent
    return None


def start_leg(tmp_path: Path, *extra: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "kneetune.cli.main", "leg", "run", "--virtual", "--max-cycles", "1000", *extra],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True, cwd=tmp_path,
        env={**os.environ, "PYTHONPATH": SRC},
        # a child of a background job inherits SIGINT ignored: restore the terminal's default
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )


def wait_ticking(proc: subprocess.Popen[str], ticks: int = 150, timeout_s: float = 120.0) -> tuple[list[int], Path]:
    """The command's children (control, watchdog, resource tracker) and the session's shared memory,
    once the control loop has run ``ticks`` ticks."""
    from kneetune.hardware.shm import S_HEARTBEAT, S_N

    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        assert proc.poll() is None, proc.communicate()
        kids = children(proc.pid)
        shm = next((d for d in map(session_dir, kids) if d is not None), None)
        if shm is not None and (shm / "status.f64").exists():
            status = np.memmap(shm / "status.f64", dtype=np.float64, mode="r", shape=(S_N,))
            if status[S_HEARTBEAT] >= ticks and len(kids) >= 3:
                return kids, shm
        time.sleep(0.1)
    raise AssertionError("the virtual leg did not start ticking")
