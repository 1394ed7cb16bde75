"""Every path that builds a tuner gives it the trial's initial impedance (BuildContext.initial).

Newton clips its impedance offset to the admissible range around the initial
impedance, and the black-box optimisers centre their search box on it; a path
that built the tuner without it (the tracking run and data collection did)
left Newton's offsets unbounded and the black-box box uncentred.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray

from kneetune.experiment.collect import collect
from kneetune.experiment.config import ExperimentConfig, with_overrides
from kneetune.experiment.track import run_tracking
from kneetune.experiment.tune import build_problem, build_simulator, draw_initial_table, run_experiment
from kneetune.fileio import read_json
from kneetune.impedance import Impedance
from kneetune.task.tracking import TrackingConfig
from kneetune.tuners import newton, registry
from kneetune.tuners.registry import BuildContext, TunerSpec
from tests.tuning.fakes import fake_factory
from tests.tuning.tracking_fakes import fake_tracking_factory

SEEN: list[Impedance | None] = []


@dataclass(frozen=True)
class SpyConfig:
    """No settings."""


class HoldStill:
    """Asks for no change and remembers nothing."""

    name = "spy"

    def act(self, states: NDArray[np.float64], rng: np.random.Generator) -> NDArray[np.float64]:
        return np.zeros((4, 3))

    def observe(self, states: NDArray[np.float64], actions: NDArray[np.float64], costs: NDArray[np.float64],
                next_states: NDArray[np.float64]) -> None:
        """Nothing to learn."""

    def notify_reset(self, phases: NDArray[np.bool_]) -> None:
        """Nothing to reset."""

    def stats(self) -> dict[str, Any]:
        return {}


def _build(config: SpyConfig, ctx: BuildContext) -> HoldStill:
    SEEN.append(ctx.initial)
    return HoldStill()


SPEC = TunerSpec(name="spy", summary="records the BuildContext it was built with", config_type=SpyConfig,
                 build=_build)


@pytest.fixture
def spy(monkeypatch: pytest.MonkeyPatch) -> list[Impedance | None]:
    monkeypatch.setitem(registry.ENTRY_POINTS, "spy", f"{__name__}:SPEC")
    monkeypatch.setattr(registry, "_LOADED", {})
    SEEN.clear()
    return SEEN


def _cfg(tuner: str, trials: int = 1, max_cycles: int = 30) -> ExperimentConfig:
    return with_overrides(ExperimentConfig(), tuner=tuner, trials=trials, seed=3, protocol__max_cycles=max_cycles)


def _initials(cfg: ExperimentConfig, trials: list[int]) -> list[Impedance]:
    sim = build_simulator(cfg, fake_factory)
    problem = build_problem(cfg, sim)
    table = draw_initial_table(cfg, sim, problem, trials)
    return [table[i].impedance for i in trials]


def _same(a: Impedance | None, b: Impedance) -> bool:
    return a is not None and np.array_equal(a.to_array(), b.to_array())


def test_tune_builds_each_tuner_from_its_trials_initial_impedance(spy: list[Impedance | None],
                                                                  tmp_path: Path) -> None:
    cfg = _cfg("spy", trials=2)
    run_experiment(cfg, tmp_path / "run", fake_factory)
    # (a first build before any trial only validates the config)
    assert all(_same(a, b) for a, b in zip(spy[-2:], _initials(cfg, [0, 1]), strict=True))


def test_data_collection_builds_its_behaviour_from_the_trials_initial_impedance(
        spy: list[Impedance | None]) -> None:
    cfg = _cfg("spy")
    collect(cfg, fake_factory, "spy", 3)
    assert _same(spy[-1], _initials(cfg, [0])[0])


def test_the_tracking_run_builds_its_tuner_from_the_trials_initial_impedance(spy: list[Impedance | None],
                                                                             tmp_path: Path) -> None:
    out = tmp_path / "track"
    run_tracking(_cfg("spy", max_cycles=20), TrackingConfig(), out, fake_tracking_factory)
    initial = read_json(out / "trials" / "trial_0000.json", "trial summary")["initial_impedance"]
    assert spy[-1] is not None and spy[-1].to_dict() == initial


def test_newton_collecting_data_has_its_offsets_bounded(monkeypatch: pytest.MonkeyPatch) -> None:
    bounds: list[Any] = []
    original = newton.NewtonTuner.__init__

    def spy_init(self: newton.NewtonTuner, *args: Any, **kwargs: Any) -> None:
        bounds.append(kwargs.get("offset_bounds"))
        original(self, *args, **kwargs)

    monkeypatch.setattr(newton.NewtonTuner, "__init__", spy_init)
    collect(_cfg("newton"), fake_factory, "newton", 2)
    assert bounds and bounds[0] is not None
    lo, hi = bounds[0]
    assert np.all(lo <= 0) and np.all(hi >= 0) and np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))
