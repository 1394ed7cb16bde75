"""The run-directory lock: a second holder is refused by PID, a dead holder's lock is free."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from kneetune.runlock import RunDirLocked, run_dir_lock

HOLD = """
import sys, time
from kneetune.runlock import run_dir_lock
with run_dir_lock(sys.argv[1], "holder"):
    print("held", flush=True)
    time.sleep(60)
"""


def _start_holder(directory: Path) -> subprocess.Popen[str]:
    proc = subprocess.Popen([sys.executable, "-c", HOLD, str(directory)], stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    assert proc.stdout.readline().strip() == "held"
    return proc


def test_a_second_run_is_refused_naming_the_holder_pid(tmp_path: Path) -> None:
    proc = _start_holder(tmp_path)
    try:
        with pytest.raises(RunDirLocked, match=rf"PID {proc.pid} \(holder\)"), run_dir_lock(tmp_path, "tune"):
            pass
    finally:
        proc.kill()
        proc.wait()


def test_a_killed_holder_never_blocks_the_resume(tmp_path: Path) -> None:
    proc = _start_holder(tmp_path)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    with run_dir_lock(tmp_path, "tune") as path:
        assert path.read_text().split()[0] == str(os.getpid())


def test_the_same_process_can_take_it_again_after_release(tmp_path: Path) -> None:
    with run_dir_lock(tmp_path, "a"):
        pass
    with run_dir_lock(tmp_path, "b") as path:
        assert path.read_text().strip().endswith("b")
