"""One run per output directory: a second run into a busy directory is refused naming the holder's PID."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from kneetune.runguard import hold, output_file_lock, refuse_if_held
from kneetune.runlock import RunDirLocked
from tests.cli.harness import CLI, process_env

HOLD = """
import sys, time
from kneetune.runguard import hold
with hold(sys.argv[1], "kneetune tune"):
    print("held", flush=True)
    time.sleep(60)
"""


def _holder(directory: Path) -> subprocess.Popen[str]:
    proc = subprocess.Popen([sys.executable, "-c", HOLD, str(directory)], env=process_env(),
                            stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None and proc.stdout.readline().strip() == "held"
    return proc


def test_the_probe_names_the_holder_and_creates_nothing(tmp_path: Path) -> None:
    free = tmp_path / "free"
    refuse_if_held(free)
    assert not free.exists()
    proc = _holder(tmp_path / "busy")
    try:
        with pytest.raises(RunDirLocked, match=rf"PID {proc.pid} \(kneetune tune\)"):
            refuse_if_held(tmp_path / "busy")
    finally:
        proc.kill()
        proc.wait()
    refuse_if_held(tmp_path / "busy")  # released by the kernel


def test_a_hold_is_reentrant_in_its_process_and_leaves_no_empty_directory(tmp_path: Path) -> None:
    d = tmp_path / "new"
    with hold(d, "a"), hold(d, "b"):
        refuse_if_held(d)  # our own hold is not another run's
    assert not d.exists()  # nothing was written: the lock and the directory it made are gone


def test_a_command_that_is_refused_by_a_busy_reproduce_directory_writes_nothing(tmp_path: Path) -> None:
    proc = _holder(tmp_path / "table")
    try:
        before = {p.name for p in (tmp_path / "table").iterdir()}
        r = subprocess.run([*CLI, "reproduce", "fpi-table2", "--trials", "1", "--max-cycles", "2", "--out", "table"],
                           cwd=tmp_path, env=process_env(), capture_output=True, text=True, timeout=300, check=False)
    finally:
        proc.kill()
        proc.wait()
    assert r.returncode == 2 and len(r.stderr.splitlines()) == 1, r.stderr
    assert f"PID {proc.pid}" in r.stderr
    assert {p.name for p in (tmp_path / "table").iterdir()} == before


def test_an_output_file_lock_refuses_a_second_writer_and_is_removed(tmp_path: Path) -> None:
    target = tmp_path / "data.parquet"
    with output_file_lock(target, "kneetune data collect"):
        code = ("import sys\nfrom kneetune.runguard import output_file_lock\n"
                "try:\n    with output_file_lock(sys.argv[1]):\n        pass\n"
                "except Exception as e:\n    print(e)\n")
        r = subprocess.run([sys.executable, "-c", code, str(target)], env=process_env(), capture_output=True,
                           text=True, timeout=60, check=False)
        import os

        assert f"PID {os.getpid()} (kneetune data collect)" in r.stdout, r
    assert list(tmp_path.iterdir()) == []
