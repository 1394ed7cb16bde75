"""The smaller findings of the run-directory review: default names, an unreachable target, trial records."""

from __future__ import annotations

import json
from pathlib import Path

from tests.cli.harness import run_process, snapshot


def test_default_output_names_carry_the_config_so_a_second_config_gets_its_own_directory(tmp_path: Path) -> None:
    base = ("tune", "--trials", "1", "--json")
    first = run_process(*base, "--max-cycles", "3", cwd=tmp_path)
    # the second used to fail: "holds results of a different config"
    second = run_process(*base, "--max-cycles", "4", cwd=tmp_path)
    assert first.returncode == 0, first.stderr
    assert second.returncode == 0, second.stderr
    dirs = sorted(p.name for p in (tmp_path / "runs" / "tune").iterdir())
    assert len(dirs) == 2 and all(len(d.rsplit("-", 1)[1]) == 8 for d in dirs)
    # the same config finds the same directory
    again = run_process(*base, "--max-cycles", "3", "--trials", "2", cwd=tmp_path)
    assert again.returncode == 0, again.stderr
    assert sorted(p.name for p in (tmp_path / "runs" / "tune").iterdir()) == dirs
    assert json.loads(again.stdout)["trials"] == 2


def test_an_unreachable_target_gets_its_own_message_and_nothing_is_written(tmp_path: Path) -> None:
    (tmp_path / "far.toml").write_text(
        "[STF]\npeak_deg = 18.0\nduration_s = 0.187\n[STE]\npeak_deg = 5.0\nduration_s = 0.357\n"
        "[SWF]\npeak_deg = 120.0\nduration_s = 0.290\n[SWE]\npeak_deg = -3.5\nduration_s = 0.287\n")
    (tmp_path / "few.toml").write_text("[initial]\nmax_attempts = 20\n")
    before = snapshot(tmp_path)
    r = run_process("tune", "--trials", "2", "--target", "far.toml", "--config", "few.toml", "--out", "run",
                    cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("kneetune: error: "), lines
    assert "out of reach" in lines[0] and "SWF" in lines[0] and "120.0 deg" in lines[0], lines
    assert "lower the initial spread" not in lines[0]
    assert snapshot(tmp_path) == before  # no config.json, no run directory


def test_data_validate_says_a_trial_record_is_a_trial_record(tmp_path: Path) -> None:
    r = run_process("tune", "--trials", "1", "--max-cycles", "3", "--out", "run", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    record = tmp_path / "run" / "trials" / "trial_0000.parquet"
    v = run_process("data", "validate", str(record), cwd=tmp_path)
    assert v.returncode == 2
    lines = v.stderr.splitlines()
    assert len(lines) == 1 and "is a trial record of kneetune tune (trial 0, seed " in lines[0], lines
    assert "kneetune data collect" in lines[0]
