"""The MuJoCo walker's hip reference: what a restore fills, and that it walks the same."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from kneetune.sim.continuous import make_continuous_simulator
from kneetune.sim.registry import make_physics
from kneetune.subjects.model import HipTrajectory
from kneetune.subjects.presets import make_subject
from kneetune.subjects.variation import NOMINAL_GAIT, GaitVariation

pytest.importorskip("mujoco")

SLOW = GaitVariation(period_scale=1.02, amplitude_scale=1.02)


def _walk(physics, ticks: int, t0: float, dt: float) -> tuple[float, ...]:
    obs = None
    for k in range(1, ticks + 1):
        obs = physics.advance(t0 + k * dt, 1.0, -1.0)
    assert obs is not None
    return dataclasses.astuple(obs)


def test_restore_after_pace_changes_fills_only_the_rows_ahead(monkeypatch: pytest.MonkeyPatch) -> None:
    """A walk that changes its pace every cycle restores at ever later steps; the rows each
    restore computes must not grow with the walk (they did: every restore filled them from 0)."""
    subject = make_subject("adult-compass")
    sizes: list[int] = []
    original = HipTrajectory.angles_and_rates

    def counting(self, t_s, left, variation):  # type: ignore[no-untyped-def]
        sizes.append(len(t_s))
        return original(self, t_s, left, variation)

    monkeypatch.setattr(HipTrajectory, "angles_and_rates", counting)
    sim = make_continuous_simulator("mujoco", subject)
    rng = np.random.default_rng(0)
    per_walk = []
    for _ in range(12):
        x = float(rng.normal(0.0, 0.01))
        sim.set_pace(GaitVariation(period_scale=1.0 + x, amplitude_scale=1.0 + x))
        sizes.clear()
        res = sim.walk(subject.nominal_impedance, cycles=1)
        assert not res.fell
        per_walk.append(max(sizes, default=0))
    steps_walked = sim.physics.step_count  # type: ignore[attr-defined]
    assert steps_walked > 3 * per_walk[0]  # the late restores are well past the first rows
    # the late walks compute no more rows than the first ones
    assert max(per_walk[6:]) <= max(per_walk[:3])


def test_restore_to_an_earlier_step_walks_as_a_fresh_walker() -> None:
    """Restoring before the rows that were filled (a restore at a later step under another
    pace, then one at an earlier step) fills them again: the walk is bit for bit that of a
    walker restored there directly."""
    subject = make_subject("adult-compass")
    dt = 1.0 / subject.control_rate_hz
    a = make_physics("mujoco", subject)
    a.reset(NOMINAL_GAIT)
    _walk(a, 150, 0.0, dt)
    early = a.snapshot()
    _walk(a, 300, 150 * dt, dt)
    late = a.snapshot()
    a.restore(dataclasses.replace(late, variation=SLOW))  # rows from the late step on
    _walk(a, 30, 450 * dt, dt)
    early_slow = dataclasses.replace(early, variation=SLOW)
    a.restore(early_slow)
    got = _walk(a, 200, 150 * dt, dt)

    b = make_physics("mujoco", subject)
    b.reset(NOMINAL_GAIT)
    b.restore(early_slow)
    want = _walk(b, 200, 150 * dt, dt)
    assert got == want
