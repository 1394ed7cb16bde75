"""A new tuner is one module plus one registry line: this file is the module, the fixture the line.

The toy tuner below is registered from this file alone, then runs through
``kneetune tune``, ``kneetune reproduce fpi-table3 --tuners toy`` and
``kneetune bench tuners``: no other file names it.  A second tuner comes from
a throwaway installed distribution (a ``.dist-info`` with ``entry_points.txt``
on ``sys.path``) through the entry-point group ``kneetune.tuners``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray
from typer.testing import CliRunner

from kneetune.cli import tune as tune_cli
from kneetune.cli.main import app
from kneetune.tuners import registry
from kneetune.tuners.registry import BuildContext, TunerSpec
from kneetune.validate import check_number
from tests.tuning.fakes import fake_factory


@dataclass(frozen=True)
class ToyConfig:
    """``[toy]`` of an experiment config."""

    gain: float = 0.3

    def __post_init__(self) -> None:
        check_number("toy gain", self.gain, 0.0, 1.0)


class ToyTuner:
    """Steps each phase's equilibrium angle against its peak error, proportionally."""

    name = "toy"

    def __init__(self, gain: float) -> None:
        self.gain = gain
        self.updates = 0

    def act(self, states: NDArray[np.float64], rng: np.random.Generator) -> NDArray[np.float64]:
        u = np.zeros((4, 3))
        u[:, 2] = -self.gain * np.asarray(states, dtype=float)[:, 0]
        return np.clip(u, -1.0, 1.0)

    def observe(self, states: NDArray[np.float64], actions: NDArray[np.float64], costs: NDArray[np.float64],
                next_states: NDArray[np.float64]) -> None:
        self.updates += 1

    def notify_reset(self, phases: NDArray[np.bool_]) -> None:
        """Nothing to forget."""

    def stats(self) -> dict[str, Any]:
        return {"updates": self.updates}


def _build(config: ToyConfig, ctx: BuildContext) -> ToyTuner:
    return ToyTuner(config.gain)


SPEC = TunerSpec(name="toy", summary="a proportional toy tuner (tests)", config_type=ToyConfig, build=_build,
                 bench=(("toy", lambda c: c),), tables=("fpi-table3",))


@pytest.fixture
def toy(monkeypatch: pytest.MonkeyPatch) -> None:
    """The one registry line."""
    monkeypatch.setitem(registry.ENTRY_POINTS, "toy", f"{__name__}:SPEC")
    monkeypatch.setattr(registry, "_LOADED", {})
    monkeypatch.setattr(tune_cli, "simulator_factory", lambda backend: fake_factory)


def _json(result: Any) -> dict[str, Any]:
    assert result.exit_code == 0, result.output
    doc: dict[str, Any] = json.loads(result.stdout)
    return doc


def test_a_toy_tuner_registered_from_its_own_file_runs_tune_reproduce_and_bench(toy: None, tmp_path: Path) -> None:
    runner = CliRunner()
    tuned = _json(runner.invoke(app, ["tune", "--tuner", "toy", "--trials", "2", "--max-cycles", "20", "--json",
                                      "--out", str(tmp_path / "tune")]))
    assert tuned["tuner"] == "toy" and tuned["trials"] == 2 and len(tuned["per_trial"]) == 2
    table = _json(runner.invoke(app, ["reproduce", "fpi-table3", "--tuners", "toy", "--trials", "1", "--max-cycles",
                                      "20", "--json", "--out", str(tmp_path / "table")]))
    assert {r["tuner"] for r in table["rows"]} == {"toy"}
    assert {r["noise"] for r in table["rows"]} >= {"none", "sensor5", "actuator10", "human"}
    assert (tmp_path / "table" / "fpi-table3.md").read_text().count("toy") >= len(table["rows"])
    bench = _json(runner.invoke(app, ["bench", "tuners", "--updates", "5", "--json",
                                      "--out", str(tmp_path / "BENCHMARKS.md")]))
    assert "toy" in {r["name"] for r in bench["rows"]}
    assert "toy" in (tmp_path / "BENCHMARKS.md").read_text()


DIST_MODULE = '''
from dataclasses import dataclass

import numpy as np

from kneetune.tuners.registry import TunerSpec


@dataclass(frozen=True)
class StillConfig:
    pass


class Still:
    name = "still"

    def act(self, states, rng):
        return np.zeros((4, 3))

    def observe(self, states, actions, costs, next_states):
        pass

    def notify_reset(self, phases):
        pass

    def stats(self):
        return {"from": "a distribution"}


SPEC = TunerSpec(name="still-inside", summary="holds the impedance (a throwaway distribution)",
                 config_type=StillConfig, build=lambda config, ctx: Still())
'''


def test_an_installed_distribution_adds_a_tuner_through_its_entry_point(tmp_path: Path) -> None:
    site = tmp_path / "site"
    (site / "kneetune_still-0.1.dist-info").mkdir(parents=True)
    (site / "kneetune_still-0.1.dist-info" / "METADATA").write_text(
        "Metadata-Version: 2.1\nName: kneetune-still\nVersion: 0.1\n")
    (site / "kneetune_still-0.1.dist-info" / "entry_points.txt").write_text(
        "[kneetune.tuners]\nstill = kneetune_still:SPEC\n")
    (site / "kneetune_still.py").write_text(textwrap.dedent(DIST_MODULE))
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(site), *filter(None, [env.get("PYTHONPATH")])])
    proc = subprocess.run([sys.executable, "-m", "kneetune.cli.main", "tune", "--tuner", "still", "--trials", "1",
                           "--max-cycles", "5", "--json", "--out", str(tmp_path / "run")],
                          capture_output=True, text=True, env=env, check=False, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    doc = json.loads(proc.stdout)
    assert doc["tuner"] == "still"  # the entry point's name, not the spec's own
    assert doc["per_trial"][0]["tuner_failures"] == 0
    trial = json.loads((tmp_path / "run" / "trials" / "trial_0000.json").read_text())
    assert trial["tuner_stats"] == {"from": "a distribution"}
