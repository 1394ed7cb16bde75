"""SIGTERM (``timeout``, a batch scheduler) is handled like Ctrl-C: one line, resume hint, workers gone, exit 143."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

from tests.cli.harness import CLI, default_sigint, process_env, snapshot
from tests.cli.test_interrupt import _children, _finished_trials, _in_simulation, _running, _tune, _wait_for


def test_sigterm_during_a_walk_prints_one_line_exits_143_and_writes_nothing(tmp_path: Path) -> None:
    proc = subprocess.Popen([*CLI, "walk", "--cycles", "100000", "--plot", "knee.png", "--json"], cwd=tmp_path,
                            env=process_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=default_sigint)
    try:
        _wait_for(lambda: _in_simulation(proc.pid) or proc.poll() is not None)
        time.sleep(0.3)
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 143, err
    assert out == ""
    assert err.splitlines() == [
        "kneetune: interrupted: stopped by SIGTERM; files already written are complete and none is half-written"
    ]
    assert snapshot(tmp_path) == set()


def test_sigterm_of_tune_with_workers_stops_them_keeps_trials_and_says_how_to_resume(tmp_path: Path) -> None:
    run = tmp_path / "run"
    # a process group of its own, as under `timeout`, which signals the whole group
    proc = subprocess.Popen(_tune(tmp_path, 4, 100), cwd=tmp_path, env=process_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    workers: list[int] = []
    try:
        _wait_for(lambda: bool(_finished_trials(run)) or proc.poll() is not None, timeout_s=240)
        workers = _children(proc.pid)
        assert len(workers) == 2 and proc.poll() is None
        os.killpg(proc.pid, signal.SIGTERM)
        out, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
        for w in workers:
            if _running(w):
                os.kill(w, signal.SIGKILL)
    kept = _finished_trials(run)
    assert proc.returncode == 143, err
    assert out == ""
    assert err.splitlines() == [
        f"kneetune: interrupted: stopped by SIGTERM; kept {len(kept)} finished trial{'s' if len(kept) != 1 else ''} "
        f"of 4 in 'run' (complete files; {4 - len(kept)} stopped or not started); to resume, rerun the same "
        "command with --out run"
    ]
    _wait_for(lambda: not any(_running(w) for w in workers), timeout_s=5)
    assert 1 <= len(kept) < 4
    again = subprocess.run(_tune(tmp_path, 4, 100), cwd=tmp_path, env=process_env(), capture_output=True, text=True,
                           timeout=600, check=False)
    assert again.returncode == 0, again.stderr
    assert json.loads(again.stdout)["trials"] == 4 and len(_finished_trials(run)) == 4
