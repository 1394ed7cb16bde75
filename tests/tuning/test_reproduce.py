"""``reproduce`` tables on the fake simulator: rows, intervals, schema, resume, Ray equals processes."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from kneetune.cli import tune as tune_cli
from kneetune.cli.main import app
from kneetune.experiment.config import ExperimentConfig
from kneetune.experiment.tune import run_experiment
from kneetune.reproduce.tables import run_table
from kneetune.tuners import registry
from tests.tuning.fakes import fake_factory


def _base(**kw: object) -> ExperimentConfig:
    cfg = ExperimentConfig(backend="fake", trials=2, seed=3, **kw)  # type: ignore[arg-type]
    return replace(cfg, protocol=replace(cfg.protocol, max_cycles=40))


def test_fpi_table3_has_every_condition_and_resumes(tmp_path: Path) -> None:
    doc = run_table("fpi-table3", _base(), tmp_path, fake_factory)
    noises = {(r["tuner"], r["noise"]) for r in doc["rows"] if r["criterion"] == "phase"}
    with_rows = [n for n in registry.names() if "fpi-table3" in registry.get(n).tables]
    assert {"fpi", "dhdp", "newton", "cmaes", "bo"} <= set(with_rows)
    for tuner in with_rows:
        for noise in ("none", "sensor5", "sensor10", "actuator5", "actuator10", "human"):
            assert (tuner, noise) in noises
    prior_rows = [r for r in doc["rows"] if r["label"] == "newton + prior"]
    assert [r["noise"] for r in prior_rows] == ["none", "sensor5", "sensor10", "actuator5", "actuator10", "human"]
    assert (tmp_path / "newton-prior.json").exists()
    assert "in** the population" in (tmp_path / "fpi-table3.md").read_text()  # the tutorial is in every population
    row = next(r for r in doc["rows"] if r["tuner"] == "fpi" and r["noise"] == "none" and r["criterion"] == "phase")
    assert row["paper"] == {"success_rate": 28 / 30, "tuning_cycles_mean": 107}
    lo, hi = row["success_ci95"]
    assert 0 <= lo <= row["success_rate"] <= hi <= 1
    for name in ("fpi-table3.md", "fpi-table3.json", "fpi-table3.png"):
        assert (tmp_path / name).stat().st_size > 0
    first = (tmp_path / "fpi-none" / "trials" / "trial_0000.parquet").stat().st_mtime_ns
    again = run_table("fpi-table3", _base(), tmp_path, fake_factory)
    assert (tmp_path / "fpi-none" / "trials" / "trial_0000.parquet").stat().st_mtime_ns == first
    assert again["rows"] == doc["rows"]


def test_fpi_table3_tuners_subset_runs_only_their_rows_in_the_same_directories(tmp_path: Path) -> None:
    doc = run_table("fpi-table3", _base(), tmp_path, fake_factory, tuners=("fpi", "dhdp"))
    assert {r["tuner"] for r in doc["rows"]} == {"fpi", "dhdp"}
    assert len(doc["rows"]) == 6 + 1 + 6 + 1 + 1  # conditions, joint rule; dHDP's adaptive-action row
    assert not (tmp_path / "newton-prior.json").exists() and not (tmp_path / "newton-none").exists()
    full = run_table("fpi-table3", _base(), tmp_path / "all", fake_factory)
    same = {r["key"] if "key" in r else (r["label"], r["noise"]): r for r in full["rows"]}
    for r in doc["rows"]:  # the same rows as in the full table (a subset is not a different experiment)
        assert same[r["key"] if "key" in r else (r["label"], r["noise"])]["success_rate"] == r["success_rate"]
    from kneetune.reproduce.tables import check_table

    with pytest.raises(ValueError, match="'oracle' has no rows in fpi-table3"):
        check_table("fpi-table3", _base(), tmp_path / "x", tuners=("fpi", "oracle"))
    with pytest.raises(ValueError, match="at least one"):
        check_table("fpi-table3", _base(), tmp_path / "x", tuners=())
    with pytest.raises(ValueError, match="applies to the FPI tables"):
        check_table("dhdp-table3", _base(), tmp_path / "x", tuners=("fpi",))


def test_reproduce_json_schema(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(tune_cli, "simulator_factory", lambda backend: fake_factory)
    res = CliRunner().invoke(app, ["reproduce", "fpi-table4", "--trials", "2", "--max-cycles", "30",
                                   "--out", str(tmp_path / "t4"), "--json"])
    assert res.exit_code == 0, res.output
    obj = json.loads(res.stdout)
    assert {"table", "subject", "trials", "rows", "markdown", "figure"} <= set(obj)
    assert [r["label"] for r in obj["rows"]] == [
        "fpi ER (A)(B)(A)(A)", "fpi PER (A)(B)(B)(A)", "fpi PER + supp. value (A)(B)(B)(B)"]
    for r in obj["rows"]:
        assert {"tuner", "noise", "trials", "success_rate", "success_ci95", "tuning_cycles_mean",
                "tuning_cycles_ci95", "paper"} <= set(r)
        assert set(r["paper"]) == {"success_rate", "tuning_cycles_mean"}
    assert (tmp_path / "t4" / "supplemental-source" / "trials" / "trial_0000_value.json").exists()


def test_ray_executor_gives_the_process_pool_results(tmp_path: Path) -> None:
    pytest.importorskip("ray")
    a = run_experiment(replace(_base(), workers=2), tmp_path / "p", fake_factory)
    b = run_experiment(replace(_base(), workers=2, executor="ray"), tmp_path / "r", fake_factory)
    assert a == b
    for i in range(2):
        pa = (tmp_path / "p" / "trials" / f"trial_{i:04d}.parquet").read_bytes()
        pb = (tmp_path / "r" / "trials" / f"trial_{i:04d}.parquet").read_bytes()
        assert pa == pb


def test_ctrl_c_in_a_table_keeps_the_finished_trials_of_every_row_and_counts_them(tmp_path: Path) -> None:
    from kneetune.experiment.tune import RunInterrupted

    seen: list[tuple[int, int]] = []

    def stop_at_the_fifth(tag: str, summary: dict[str, object]) -> None:
        if len(seen) == 4:
            raise KeyboardInterrupt  # as Ctrl-C while the driver reports the fifth trial
        seen.append((len(seen), 0))

    progress: list[tuple[int, int]] = []
    with pytest.raises(RunInterrupted) as stop:
        run_table("fpi-table2", _base(), tmp_path, fake_factory, on_trial=stop_at_the_fifth,
                  on_progress=lambda f, t: progress.append((f, t)))
    assert (stop.value.finished, stop.value.total) == (5, 10)  # 5 rows x 2 trials; the fifth was written
    assert progress[-1] == (4, 10) and progress[0] == (0, 10)
    kept = sorted(p.relative_to(tmp_path).as_posix() for p in tmp_path.glob("*/trials/trial_*[0-9].json"))
    assert len(kept) == 5
    files = {name: ((tmp_path / name).read_bytes(), (tmp_path / name).stat().st_mtime_ns)
             for name in kept for name in (name, name.replace(".json", ".parquet"))}
    doc = run_table("fpi-table2", _base(), tmp_path, fake_factory)  # resumes
    assert sum(r["trials"] for r in doc["rows"]) == 10
    # the kept trials were not run again (their files untouched) ...
    assert {name: ((tmp_path / name).read_bytes(), (tmp_path / name).stat().st_mtime_ns) for name in files} == files
    # ... and the resumed table is the uninterrupted one, row for row
    whole = run_table("fpi-table2", _base(), tmp_path / "whole", fake_factory)

    def rows(d: dict[str, Any]) -> list[dict[str, Any]]:
        return [{k: v for k, v in r.items() if k != "run_dir"} for r in d["rows"]]

    assert rows(doc) == rows(whole) and all(r["trials"] == 2 for r in doc["rows"])
    for r in doc["rows"]:  # and trial for trial (the rows' statistics could hide a changed trial)
        resumed = json.loads((Path(r["run_dir"]) / "summary.json").read_text())["per_trial"]
        uninterrupted = json.loads((tmp_path / "whole" / Path(r["run_dir"]).name / "summary.json").read_text())
        assert resumed == uninterrupted["per_trial"]


def test_reproduce_resumes_through_the_cli_after_ctrl_c(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """`kneetune reproduce` interrupted (Ctrl-C in the third trial), then the same command again."""
    from kneetune.experiment import tune as experiment

    monkeypatch.setattr(tune_cli, "simulator_factory", lambda backend: fake_factory)
    run_one = experiment.run_one
    calls = {"n": 0}

    def interrupted_in_the_third(*args: Any, **kwargs: Any) -> Any:
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        return run_one(*args, **kwargs)

    def command(out: Path) -> list[str]:
        return ["reproduce", "fpi-table4", "--trials", "2", "--max-cycles", "30", "--out", str(out), "--json"]

    out = tmp_path / "t4"
    monkeypatch.setattr(experiment, "run_one", interrupted_in_the_third)
    first = CliRunner().invoke(app, command(out))
    monkeypatch.setattr(experiment, "run_one", run_one)
    assert first.exit_code == 130, first.output
    assert first.stdout == ""
    assert first.stderr.strip().splitlines()[-1] == (
        f"kneetune: interrupted: stopped by Ctrl-C; kept 2 finished trials of 7 in {str(out)!r} (complete files; "
        f"5 stopped or not started); to resume, rerun the same command with --out {out}")  # 3 rows + the source
    kept = sorted(out.glob("*/trials/trial_*[0-9].*"))
    assert len(kept) == 4  # two trials, their record and summary
    stamps = {p: (p.read_bytes(), p.stat().st_mtime_ns) for p in kept}
    again = CliRunner().invoke(app, command(out))
    assert again.exit_code == 0, again.output
    assert {p: (p.read_bytes(), p.stat().st_mtime_ns) for p in kept} == stamps  # resumed, not rerun
    whole = CliRunner().invoke(app, command(tmp_path / "whole"))
    assert whole.exit_code == 0, whole.output

    def rows(res: Any) -> list[dict[str, Any]]:
        return [{k: v for k, v in r.items() if k != "run_dir"} for r in json.loads(res.stdout)["rows"]]

    assert rows(again) == rows(whole) and all(r["trials"] == 2 for r in rows(again))
    for row in json.loads(again.stdout)["rows"]:
        run = Path(row["run_dir"])
        resumed = json.loads((run / "summary.json").read_text())["per_trial"]
        assert resumed == json.loads((tmp_path / "whole" / run.name / "summary.json").read_text())["per_trial"]
