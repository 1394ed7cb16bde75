"""Two concurrent ``tune`` runs into one directory: one is refused naming the other's PID; the directory
holds one run and resumes (it used to mix the two seeds)."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest

from tests.cli.harness import CLI, process_env


def _tune(seed: int) -> list[str]:
    return [*CLI, "tune", "--trials", "4", "--max-cycles", "20", "--out", "run", "--seed", str(seed), "--json"]


@pytest.mark.parametrize("attempt", range(2))
def test_two_concurrent_tunes_into_one_directory_one_is_refused_and_the_directory_stays_whole(
    tmp_path: Path, attempt: int
) -> None:
    del attempt
    procs = {seed: subprocess.Popen(_tune(seed), cwd=tmp_path, env=process_env(), stdout=subprocess.PIPE,
                                    stderr=subprocess.PIPE, text=True) for seed in (3, 4)}
    results = {}
    try:
        for seed, proc in procs.items():
            out, err = proc.communicate(timeout=600)
            results[seed] = (proc.returncode, out, err)
    finally:
        for proc in procs.values():
            proc.kill()
    codes = sorted(r[0] for r in results.values())
    assert codes == [0, 2], results
    winner = next(s for s, r in results.items() if r[0] == 0)
    loser = next(s for s in results if s != winner)
    lines = results[loser][2].splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith("kneetune: error: run is in use by another run"), lines
    assert f"PID {procs[winner].pid} (" in lines[0], lines
    assert results[loser][1] == ""
    # the directory holds the winner's run only, and it resumes
    run = tmp_path / "run"
    assert json.loads((run / "config.json").read_text())["config"]["seed"] == winner
    seeds = {json.loads(p.read_text())["seed"] for p in (run / "trials").glob("trial_*[0-9].json")}
    summary = json.loads((run / "summary.json").read_text())
    assert seeds == {t["seed"] for t in summary["per_trial"]} and len(seeds) == 4
    again = subprocess.run(_tune(winner), cwd=tmp_path, env=process_env(), capture_output=True, text=True,
                           timeout=600, check=False)
    assert again.returncode == 0, again.stderr
    assert json.loads(again.stdout)["per_trial"] == summary["per_trial"]
