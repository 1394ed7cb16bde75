"""Offline datasets: collection on the fake walker, validation, pretraining and deployment."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from kneetune.cli import tune as tune_cli
from kneetune.cli.main import app
from kneetune.experiment.collect import collect
from kneetune.experiment.config import ExperimentConfig
from kneetune.experiment.tune import run_experiment
from kneetune.task.dataset import (
    COLUMNS,
    DatasetError,
    head,
    read_datasets,
    validate_dataset,
    validate_table,
    write_dataset,
)
from kneetune.tuners.pice import PICEConfig, pice_experiment
from kneetune.tuners.registry import PretrainRequest, get
from tests.tuning.fakes import fake_factory

CFG = pice_experiment(ExperimentConfig(tuner="pice", trials=2))


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("data") / "random.parquet"
    write_dataset(out, collect(CFG, fake_factory, "random", 40).table)
    return out


def test_collected_rows_are_consistent_transitions(dataset: Path) -> None:
    info = validate_dataset(dataset)
    assert info.rows == 160 and info.samples_per_phase == (40, 40, 40, 40)
    assert info.metadata["behavior"]["name"] == "random" and info.metadata["source"] == "simulation"
    assert info.metadata["subject"]["name"] == "tutorial"
    t = pq.read_table(dataset).to_pydict()
    n = len(t["sample"])
    for k in range(n):
        # the impedance change is the scaled action times the step (nothing clipped at the range here)
        for p, d in (("K", "delta_K_nm_per_rad"), ("B", "delta_B_nms_per_rad"), ("theta_e", "delta_theta_e_rad")):
            step = t[f"step_{p}_{'nm_per_rad' if p == 'K' else 'nms_per_rad' if p == 'B' else 'rad'}"][k]
            assert abs(t[d][k] - t[f"u_{p}"][k] * step) <= 1e-9 * max(1.0, abs(step))
        assert abs(t["K_after_nm_per_rad"][k] - t["K_before_nm_per_rad"][k] - t["delta_K_nm_per_rad"][k]) < 1e-9
    # x' of one update is the x of the next one in the same trial, unless the phase was reset
    rows = {(t["trial"][k], t["update"][k], t["phase_index"][k]): k for k in range(n)}
    checked = 0
    for (trial, upd, m), k in rows.items():
        nxt = rows.get((trial, upd + 1, m))
        if nxt is not None and not t["reset_after"][k]:
            assert t["next_peak_error_rad"][k] == pytest.approx(t["peak_error_rad"][nxt], abs=1e-12)
            assert t["next_duration_error_frac"][k] == pytest.approx(t["duration_error_frac"][nxt], abs=1e-12)
            checked += 1
    assert checked > 100


def test_collection_is_reproducible_and_tuners_can_behave() -> None:
    a = collect(CFG, fake_factory, "random", 10).table
    b = collect(CFG, fake_factory, "random", 10).table
    assert a.equals(b)
    c = collect(dataclasses.replace(CFG, seed=1), fake_factory, "random", 10).table
    assert not a.equals(c)
    fpi = collect(CFG, fake_factory, "fpi", 12)
    assert fpi.samples == 12
    assert json.loads(fpi.table.schema.metadata[b"kneetune.behavior"])["name"] == "fpi"
    with pytest.raises(ValueError, match="is not one of"):
        collect(CFG, fake_factory, "clinician", 5)


def _corrupt(dataset: Path, tmp_path: Path, name: str, column: str, row: int, value: object) -> Path:
    table = pq.read_table(dataset)
    values = table.column(column).to_pylist()
    values[row] = value
    idx = table.column_names.index(column)
    table = table.set_column(idx, column, pa.array(values, type=COLUMNS[column][0]))
    out = tmp_path / name
    pq.write_table(table, out)
    return out


def test_validation_names_the_column_and_row(dataset: Path, tmp_path: Path) -> None:
    cases = [
        ("nan.parquet", "cost", 7, float("nan"), "column 'cost' row 7: value nan is not finite"),
        ("deg.parquet", "peak_error_rad", 3, 12.0, "column 'peak_error_rad' row 3: value 12 is outside"),
        ("null.parquet", "u_B", 5, None, "column 'u_B' row 5: value is missing"),
        ("phase.parquet", "phase", 2, "SWE", "column 'phase' row 2: 'SWE' does not match phase_index"),
        ("step.parquet", "step_K_nm_per_rad", 9, 0.0, "column 'step_K_nm_per_rad' row 9: value 0 is outside"),
    ]
    for name, column, row, value, needle in cases:
        with pytest.raises(DatasetError, match=needle.replace("(", r"\(")):
            validate_dataset(_corrupt(dataset, tmp_path, name, column, row, value))
    table = pq.read_table(dataset)
    meta = dict(table.schema.metadata)
    units = json.loads(meta[b"kneetune.units"])
    units["peak_error_rad"] = "deg"
    meta[b"kneetune.units"] = json.dumps(units).encode()
    with pytest.raises(DatasetError, match="column 'peak_error_rad' has unit 'deg', expected 'rad'"):
        validate_table(table.replace_schema_metadata(meta), "x")
    with pytest.raises(DatasetError, match="column 'cost' is missing"):
        validate_table(table.drop(["cost"]), "x")
    with pytest.raises(DatasetError, match="not a kneetune dataset"):
        validate_table(pa.table({"a": [1, 2]}), "x")
    junk = tmp_path / "junk.parquet"
    junk.write_bytes(b"not parquet at all")
    with pytest.raises(DatasetError, match="not a readable Parquet file"):
        validate_dataset(junk)


def test_cli_validate_exit_codes(dataset: Path, tmp_path: Path) -> None:
    ok = CliRunner().invoke(app, ["data", "validate", str(dataset), "--json"])
    assert ok.exit_code == 0, ok.output
    assert json.loads(ok.stdout)["samples_per_phase"] == [40, 40, 40, 40]
    bad = _corrupt(dataset, tmp_path, "bad.parquet", "next_duration_error_frac", 11, float("inf"))
    res = CliRunner().invoke(app, ["data", "validate", str(bad)])
    assert res.exit_code == 2
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and "column 'next_duration_error_frac' row 11" in lines[0]


def test_cli_collect_writes_a_valid_dataset(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from functools import partial

    monkeypatch.setattr(tune_cli, "simulator_factory", lambda backend: partial(fake_factory))
    out = tmp_path / "d.parquet"
    res = CliRunner().invoke(app, ["data", "collect", "--updates", "6", "--seed", "2", "--out", str(out), "--json"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["samples"] == 6
    assert validate_dataset(out).rows == 24
    res = CliRunner().invoke(app, ["data", "collect", "--behavior", "nosuch", "--out", str(tmp_path / "e.parquet")])
    assert res.exit_code == 2 and not (tmp_path / "e.parquet").exists()


def test_pretrain_and_deploy(dataset: Path, tmp_path: Path) -> None:
    policy = tmp_path / "policy.json"
    spec = get("pice")
    assert spec.pretrain is not None
    summary = spec.pretrain(PICEConfig(), PretrainRequest(out=str(policy), data_files=(str(dataset),)))
    assert set(summary) == {"samples", "iterations", "converged", "r_change_final", "phases_converged",
                            "evaluation", "wall_s"}
    assert summary["samples"] == 40 and summary["iterations"] >= 1
    assert summary["phases_converged"] == 4 if summary["converged"] else summary["phases_converged"] < 4
    doc = json.loads(policy.read_text())
    assert doc["source"] == "offline" and len(doc["training"]) == 4
    cfg = CFG.with_settings("pice", PICEConfig(policy_file=str(policy), online_training=False))
    s = run_experiment(cfg, tmp_path / "run", fake_factory)
    assert s["label"] == "pice-pretrained-offline-only" and s["trials"] == 2
    stats = json.loads((tmp_path / "run" / "trials" / "trial_0000.json").read_text())["tuner_stats"]
    assert all(stats[f"policy_updates_{m}"] == 0 and stats[f"pretrained_{m}"] for m in range(4))
    with pytest.raises(ValueError, match="needs --data"):
        spec.pretrain(PICEConfig(), PretrainRequest(out=str(policy)))


def test_cli_pretrain_json_and_tune_policy(dataset: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from functools import partial

    policy = tmp_path / "p.json"
    res = CliRunner().invoke(app, ["pretrain", "--tuner", "pice", "--data", str(dataset), "--out", str(policy),
                                   "--json"])
    assert res.exit_code == 0, res.output
    assert set(json.loads(res.stdout)) == {"samples", "iterations", "converged", "r_change_final",
                                           "phases_converged", "evaluation", "wall_s"}
    assert json.loads(res.stdout)["evaluation"] == "paper"
    reg = tmp_path / "reg.json"
    res = CliRunner().invoke(app, ["pretrain", "--tuner", "pice", "--data", str(dataset), "--out", str(reg),
                                   "--evaluation", "regularised", "--json"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["evaluation"] == "regularised"
    assert json.loads(reg.read_text())["evaluation"]["evaluation"] == "regularised"
    res = CliRunner().invoke(app, ["pretrain", "--tuner", "pice", "--data", str(dataset), "--out", str(reg),
                                   "--evaluation", "lstd"])
    assert res.exit_code == 2 and "lstd" in res.output
    monkeypatch.setattr(tune_cli, "simulator_factory", lambda backend: partial(fake_factory))
    res = CliRunner().invoke(app, ["tune", "--tuner", "pice", "--policy", str(policy), "--trials", "1",
                                   "--max-cycles", "60", "--out", str(tmp_path / "t"), "--json"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["label"] == "pice-pretrained"
    (tmp_path / "bad.json").write_text("{}")
    res = CliRunner().invoke(app, ["tune", "--tuner", "pice", "--policy", str(tmp_path / "bad.json"),
                                   "--out", str(tmp_path / "t2")])
    assert res.exit_code == 2 and "policy file" in res.output


def test_head_keeps_the_first_samples(dataset: Path) -> None:
    t = head(pq.read_table(dataset), 15)
    assert t.num_rows == 60 and t.schema.metadata == pq.read_table(dataset).schema.metadata
    data = read_datasets([str(dataset)])
    assert data.phase(2).samples == 40
    assert np.all(np.isfinite(data.phase(2).delta))
