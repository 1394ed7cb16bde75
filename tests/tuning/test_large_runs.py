"""A large run starts walking at once: each trial draws its own initial impedance (none drawn up front)."""

from __future__ import annotations

import json
import signal
import subprocess
import time
from pathlib import Path

from tests.cli.harness import CLI, process_env
from tests.cli.test_interrupt import _wait_for


def test_a_run_of_100000_trials_finishes_its_first_trials_at_once(tmp_path: Path) -> None:
    # it used to draw all 100 000 initial impedances first (about 27 min behind "0/N ETA -:--:--")
    run = tmp_path / "run"
    proc = subprocess.Popen([*CLI, "tune", "--trials", "100000", "--max-cycles", "2", "--out", "run", "--json"],
                            cwd=tmp_path, env=process_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        start = time.monotonic()
        _wait_for(lambda: (run / "trials" / "trial_0002.json").exists() or proc.poll() is not None, timeout_s=120)
        assert proc.poll() is None
        first_trials_s = time.monotonic() - start
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 143, err
    kept = {int(p.stem.split("_")[1]) for p in (run / "trials").glob("trial_*[0-9].json")}
    assert {0, 1, 2} <= kept
    # the draws of the finished trials are recorded, and only theirs (none were drawn ahead)
    drawn = {int(k) for k in json.loads((run / "initial.json").read_text())}
    assert kept <= drawn and len(drawn) < 100
    assert first_trials_s < 120
