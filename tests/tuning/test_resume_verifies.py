"""Resume verifies every trial file against the trial's manifest; a damaged trial is run again and said so."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from tests.cli.harness import run_process

ARGS = ("tune", "--trials", "3", "--max-cycles", "20", "--seed", "3", "--json")


@pytest.fixture(scope="module")
def finished(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("finished")
    r = run_process(*ARGS, "--out", "run", cwd=root)
    assert r.returncode == 0, r.stderr
    return root / "run"


def _copy(finished: Path, tmp_path: Path) -> Path:
    run = tmp_path / "run"
    shutil.copytree(finished, run)
    return run


def _resume(tmp_path: Path) -> tuple[dict, list[str]]:
    r = run_process(*ARGS, "--out", "run", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout), r.stderr.splitlines()


def _intact(run: Path, index: int) -> None:
    """The trial's files are whole and agree with its summary."""
    stem = run / "trials" / f"trial_{index:04d}"
    summary = json.loads(stem.with_suffix(".json").read_text())
    table = pq.read_table(stem.with_suffix(".parquet"))
    assert set(table.column("seed").to_pylist()) == {summary["seed"]}
    assert table.num_rows == summary["manifest"][f"{stem.name}.parquet"]["rows"]
    for name in summary["manifest"]:
        if name.endswith(".json"):
            json.loads((run / "trials" / name).read_text())


def test_a_truncated_trial_record_is_rerun_and_the_run_says_so(finished: Path, tmp_path: Path) -> None:
    run = _copy(finished, tmp_path)
    record = run / "trials" / "trial_0001.parquet"
    record.write_bytes(record.read_bytes()[:1000])
    untouched = (run / "trials" / "trial_0000.parquet").stat().st_mtime_ns
    summary, lines = _resume(tmp_path)
    notes = [line for line in lines if line.startswith("kneetune: note:")]
    assert len(notes) == 1 and "trial 1 " in notes[0] and "trial_0001.parquet" in notes[0], lines
    assert "running it again" in notes[0]
    _intact(run, 1)
    assert (run / "trials" / "trial_0000.parquet").stat().st_mtime_ns == untouched  # the others are kept
    assert summary["per_trial"] == json.loads((finished / "summary.json").read_text())["per_trial"]


def test_a_truncated_artefact_is_rerun(finished: Path, tmp_path: Path) -> None:
    run = _copy(finished, tmp_path)
    policy = run / "trials" / "trial_0002_policy.json"
    policy.write_text(policy.read_text()[:100])
    _, lines = _resume(tmp_path)
    assert [line for line in lines if "note:" in line and "trial_0002_policy.json" in line], lines
    _intact(run, 2)


def test_a_record_whose_summary_was_never_written_is_rerun_and_said_so(finished: Path, tmp_path: Path) -> None:
    run = _copy(finished, tmp_path)
    # a run stopped between the record and the summary (here: the record of another trial)
    shutil.copy(run / "trials" / "trial_0000.parquet", run / "trials" / "trial_0001.parquet")
    (run / "trials" / "trial_0001.json").unlink()
    _, lines = _resume(tmp_path)
    assert [line for line in lines if "note:" in line and "trial 1 " in line and "no summary" in line], lines
    _intact(run, 1)


def test_a_run_written_without_manifests_resumes_and_gets_them(finished: Path, tmp_path: Path) -> None:
    run = _copy(finished, tmp_path)
    for p in (run / "trials").glob("trial_*[0-9].json"):
        doc = json.loads(p.read_text())
        for key in ("manifest", "final_inside", "held_at_end"):
            doc.pop(key)
        p.write_text(json.dumps(doc))
    record = run / "trials" / "trial_0002.parquet"
    record.write_bytes(record.read_bytes()[:-200])  # no checksum to compare: the footer is checked
    _, lines = _resume(tmp_path)
    assert [line for line in lines if "note:" in line and "trial_0002.parquet" in line], lines
    for i in range(3):
        _intact(run, i)
        assert "final_inside" in json.loads((run / "trials" / f"trial_{i:04d}.json").read_text())
