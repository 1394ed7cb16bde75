"""kneetune.runs reads what the commands write: a tune run, a table of runs, their trials, records and provenance."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from kneetune.experiment.config import ExperimentConfig
from kneetune.experiment.tune import run_experiment
from kneetune.reproduce.tables import run_table
from kneetune.runs import open_run
from tests.tuning.fakes import fake_factory


def _cfg() -> ExperimentConfig:
    cfg = ExperimentConfig(tuner="fpi", trials=2, seed=5)
    return dataclasses.replace(cfg, protocol=dataclasses.replace(cfg.protocol, max_cycles=30))


def test_a_tune_run_reads_back_its_trials_records_config_and_provenance(tmp_path: Path) -> None:
    summary = run_experiment(_cfg(), tmp_path / "run", fake_factory)
    run = open_run(tmp_path / "run")
    assert run.kind == "tune"
    assert [t.index for t in run.trials()] == [0, 1]
    assert run.summary()["success_rate"] == summary["success_rate"]
    first = run.trials()[0]
    assert first.summary()["seed"] == summary["per_trial"][0]["seed"]
    records = first.records()
    assert records.num_rows == len(records.column("update")) > 0 and "u_theta_e_STF" in records.column_names
    assert first.has_artefact("value") and isinstance(first.artefact("value"), dict)
    assert run.config()["config"]["tuner"] == "fpi"
    assert set(run.provenance()) == {"kneetune_version", "git_commit", "git_dirty", "source"}
    (tmp_path / "run" / "trials" / "trial_0001.parquet").unlink()  # an unfinished trial is not listed
    assert [t.index for t in run.trials()] == [0]


def test_a_table_directory_reads_as_its_rows(tmp_path: Path) -> None:
    base = dataclasses.replace(_cfg(), trials=1, backend="fake")
    run_table("fpi-table3", base, tmp_path / "table", fake_factory, tuners=("fpi",))
    table = open_run(tmp_path / "table")
    assert table.kind == "reproduce"
    assert {r.path.name for r in table.rows()} >= {"fpi-none", "fpi-human", "fpi-none-joint"}
    assert all(len(r.trials()) == 1 for r in table.rows())


def test_a_directory_that_holds_no_run_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="holds no run"):
        open_run(tmp_path)
    with pytest.raises(ValueError, match="is not a run directory"):
        open_run(tmp_path / "absent")
