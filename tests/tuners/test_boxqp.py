"""The box-constrained QP of the Newton step: KKT conditions on random problems."""

from __future__ import annotations

import numpy as np
import pytest

from kneetune.tuners.boxqp import box_qp


@pytest.mark.parametrize("seed", range(20))
def test_box_qp_meets_the_kkt_conditions(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = 12
    a = rng.normal(size=(8, n))
    h = a.T @ a + 0.05 * np.eye(n)
    g = rng.normal(scale=3.0, size=n)
    lo, hi = -rng.uniform(0.2, 1.0, n), rng.uniform(0.2, 1.0, n)
    u = box_qp(h, g, lo, hi)
    grad = h @ u + g
    assert np.all(u >= lo - 1e-12) and np.all(u <= hi + 1e-12)
    free = (u > lo + 1e-9) & (u < hi - 1e-9)
    assert np.allclose(grad[free], 0.0, atol=1e-6)
    assert np.all(grad[np.isclose(u, lo)] >= -1e-6)  # pushing outwards at a lower bound
    assert np.all(grad[np.isclose(u, hi)] <= 1e-6)
    # no feasible random point does better
    f = 0.5 * u @ h @ u + g @ u
    cand = rng.uniform(lo, hi, size=(2000, n))
    fc = 0.5 * np.einsum("ki,ij,kj->k", cand, h, cand) + cand @ g
    assert f <= fc.min() + 1e-9


def test_an_interior_minimiser_is_the_newton_step() -> None:
    h = np.diag([2.0, 4.0])
    g = np.array([-1.0, 2.0])
    assert np.allclose(box_qp(h, g, -np.ones(2), np.ones(2)), [0.5, -0.5])


def test_bad_shapes_and_bounds_are_refused() -> None:
    with pytest.raises(ValueError, match="do not agree"):
        box_qp(np.eye(3), np.zeros(2), -np.ones(2), np.ones(2))
    with pytest.raises(ValueError, match="lower bound exceeds"):
        box_qp(np.eye(2), np.zeros(2), np.ones(2), -np.ones(2))
