"""Ctrl-C during a walk's first numba compilation: how often the command exits 130 at once.

    python scripts/ctrl_c_cold_cache.py --runs 12

Each run deletes this checkout's numba caches (``src/**/*.nbi``, ``*.nbc``), starts
``kneetune walk --cycles 100000 --json`` with Python's SIGINT handler, sends SIGINT 0.3 s
after MuJoCo's library is loaded (the sequence of
``tests/cli/test_interrupt.py::test_ctrl_c_during_a_walk...``) and waits up to 15 s for the
exit (docs/reliability.md, "What Ctrl-C does").  Prints one line per run.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"


def _in_simulation(pid: int) -> bool:
    try:
        return "mujoco" in Path(f"/proc/{pid}/maps").read_text()
    except OSError:
        return False


def one_run(cwd: str) -> str:
    for f in [*SRC.rglob("*.nbi"), *SRC.rglob("*.nbc")]:
        f.unlink()
    env = {**os.environ, "PYTHONPATH": str(SRC)}
    proc = subprocess.Popen([sys.executable, "-m", "kneetune.cli.main", "walk", "--cycles", "100000", "--json"],
                            cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    while not _in_simulation(proc.pid) and proc.poll() is None:
        time.sleep(0.05)
    time.sleep(0.3)
    proc.send_signal(signal.SIGINT)
    try:
        _, err = proc.communicate(timeout=15)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        return "still walking 15 s after Ctrl-C (killed)"
    return f"exit {proc.returncode}: {err.strip().splitlines()[-1] if err.strip() else ''}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=10)
    a = ap.parse_args()
    if not 1 <= a.runs <= 1000:
        raise SystemExit(f"--runs {a.runs} is outside [1, 1000]")
    with tempfile.TemporaryDirectory() as cwd:
        for i in range(a.runs):
            print(i, one_run(cwd), flush=True)


if __name__ == "__main__":
    main()
