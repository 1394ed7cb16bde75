"""The black-box baselines (CMA-ES, TPE) on a linear problem: one-step moves, the box, falls, the hold."""

from __future__ import annotations

import numpy as np
import pytest

from kneetune.impedance import Impedance
from kneetune.subjects import make_subject
from kneetune.task.cost import StageCost
from kneetune.task.problem import TuningProblem
from kneetune.task.targets import Target
from kneetune.tuners import registry
from kneetune.tuners.blackbox import BlackBoxTuner, search_box
from kneetune.tuners.registry import BuildContext


def _problem() -> TuningProblem:
    s = make_subject("tutorial")
    target = Target((0.3, 0.08, 1.0, 0.0), (0.18, 0.36, 0.29, 0.29), "synthetic")
    return TuningProblem(target, s.impedance_range, stage_cost=StageCost((1.0, 1.0), (0.1, 0.2, 0.1)))


def _loop(tuner: BlackBoxTuner, jac: np.ndarray, x0: np.ndarray, cycles: int) -> tuple[list, list]:
    rng = np.random.default_rng(0)
    y = np.zeros(12)
    ys, xs = [y.copy()], []
    obs = (x0.reshape(8) + jac @ y).reshape(4, 2)
    xs.append(obs)
    for _ in range(cycles):
        u = np.clip(tuner.act(obs, rng), -1, 1)
        y = y + u.reshape(12)
        nxt = (x0.reshape(8) + jac @ y).reshape(4, 2)
        tuner.observe(obs, u, np.zeros(4), nxt)
        obs = nxt
        ys.append(y.copy())
        xs.append(obs)
    return ys, xs


@pytest.mark.parametrize("name", ["cmaes", "bo"])
def test_every_move_is_at_most_one_step_and_stays_in_the_box(name: str) -> None:
    problem = _problem()
    s = make_subject("tutorial")
    spec = registry.get(name)
    ctx = BuildContext(problem, np.random.default_rng(1), initial=s.nominal_impedance)
    tuner = spec.build(spec.default_config(), ctx)
    lo, hi = tuner.lo, tuner.hi
    rng = np.random.default_rng(2)
    jac = rng.normal(scale=0.05, size=(8, 12))
    ys, _ = _loop(tuner, jac, np.full((4, 2), 0.6), 60)
    moves = np.diff(np.asarray(ys), axis=0)
    assert np.max(np.abs(moves)) <= 1.0 + 1e-12
    assert np.all(np.asarray(ys) >= lo - 1e-12) and np.all(np.asarray(ys) <= hi + 1e-12)
    # the initial impedance and one per update; the last walked point is told at the next act
    assert tuner.evaluations == 60 and tuner.pending is not None


@pytest.mark.parametrize("name", ["cmaes", "bo"])
def test_the_optimiser_improves_on_the_initial_value(name: str) -> None:
    problem = _problem()
    spec = registry.get(name)
    cfg = dataclass_replace(spec.default_config(), hold=False)
    tuner = spec.build(cfg, BuildContext(problem, np.random.default_rng(3)))
    jac = np.zeros((8, 12))
    for m in range(4):
        jac[2 * m:2 * m + 2, 3 * m:3 * m + 3] = [[0.3, 0.0, 0.2], [0.0, 0.25, -0.1]]
    x0 = np.full((4, 2), 0.5)
    _, xs = _loop(tuner, jac, x0, 150)
    f0 = tuner.value(xs[0])
    _, best = tuner.opt.best()
    assert best < 0.25 * f0


def dataclass_replace(cfg: object, **kw: object) -> object:
    import dataclasses

    return dataclasses.replace(cfg, **kw)  # type: ignore[type-var]


def test_the_search_box_never_leaves_the_admissible_range() -> None:
    problem = _problem()
    s = make_subject("tutorial")
    arr = s.impedance_range.low().copy()
    arr = arr + 0.3 * problem.max_step()  # 0.3 steps above every lower limit
    lo, hi = search_box(problem, Impedance.from_array(arr), 4.0)
    assert np.allclose(lo, -0.3)
    walked_low = arr.reshape(12) + lo * problem.max_step().reshape(12)
    walked_high = arr.reshape(12) + hi * problem.max_step().reshape(12)
    assert np.all(walked_low >= s.impedance_range.low().reshape(12) - 1e-12)
    assert np.all(walked_high <= s.impedance_range.high().reshape(12) + 1e-12)


def test_a_fall_counts_as_the_fall_value_and_a_reset_moves_the_position() -> None:
    problem = _problem()
    spec = registry.get("cmaes")
    tuner = spec.build(spec.default_config(), BuildContext(problem, np.random.default_rng(0)))
    rng = np.random.default_rng(0)
    x = np.full((4, 2), 0.5)
    u = tuner.act(x, rng)
    # the walk fell: no observe; all four phases are reset; the next observation is I_0's again
    tuner.notify_reset(np.ones(4, dtype=bool))
    assert np.all(tuner.y == 0.0)
    tuner.act(x, rng)
    assert tuner.falls == 1
    assert np.any(u != 0)
    told = tuner.opt.values  # CMA-ES's current generation: the fallen candidate with the fall value
    assert told == [tuner.fall_value]


def test_hold_proposes_nothing_while_every_phase_is_inside() -> None:
    problem = _problem()
    spec = registry.get("bo")
    tuner = spec.build(spec.default_config(), BuildContext(problem, np.random.default_rng(0)))
    a = tuner.act(0.5 * problem.tolerance(), np.random.default_rng(0))
    assert np.all(a == 0.0) and tuner.holds == 1
