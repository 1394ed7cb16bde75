import numpy as np
import pytest

from kneetune.sim.variability import HumanVariability, draw_variation
from kneetune.subjects.variation import NOMINAL_GAIT


def test_draws_are_seeded_and_bounded():
    spec = HumanVariability()
    a = [draw_variation(np.random.default_rng(7), spec) for _ in range(2)]
    assert a[0] == a[1]
    draws = [draw_variation(rng, spec) for rng in [np.random.default_rng(0)] for _ in range(500)]
    amp = np.array([d.amplitude_scale for d in draws]) - 1.0
    assert np.abs(amp).max() <= 3 * spec.amplitude_sd + 1e-12  # clipped at 3 sd
    assert amp.std() == pytest.approx(spec.amplitude_sd, rel=0.15)


def test_zero_scale_is_the_nominal_gait_and_bad_factor_is_refused():
    assert draw_variation(np.random.default_rng(1), HumanVariability().scaled(0.0)) == NOMINAL_GAIT
    with pytest.raises(ValueError, match=r"outside \[0, 10\]"):
        HumanVariability().scaled(-1.0)
