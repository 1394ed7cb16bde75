"""GPI and NFQCA on the LQ problem of test_fpi_lq.py (known answer: the discounted LQR).

The networks approximate a quadratic value and a linear policy on the sampled
region, so the check is on the learned actor's discounted cost from 20 start
states, relative to the optimum ``x0' P x0`` (the zero policy's ratio is 2.38):
"converged" means most of that gap closed and a stable closed loop.  The FPI
paper's settings (N, #D = 40) are data-starved on this problem (the 5-8-1 critic
has 57 weights): docs/pice.md reports them; the validation uses more samples
(GPI N = 200, as the FPI paper found GPI needed; NFQCA #D = 1000).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.linalg import solve_discrete_are

from kneetune.tuners.gpi import GPIConfig, GPILearner, fit_affine_model
from kneetune.tuners.networks import MLP, fit
from kneetune.tuners.nfqca import NFQCAConfig, NFQCALearner

A = np.array([[0.95, 0.10], [0.0, 0.90]])
B = np.array([[0.10, 0.0, 0.05], [0.0, 0.08, 0.02]])
RX = np.diag([1.0, 1.0])
RU = np.diag([0.1, 0.2, 0.1])
GAMMA = 0.95


def lqr() -> tuple[np.ndarray, np.ndarray]:
    p = solve_discrete_are(np.sqrt(GAMMA) * A, np.sqrt(GAMMA) * B, RX, RU)
    return GAMMA * np.linalg.solve(RU + GAMMA * B.T @ p @ B, B.T @ p @ A), p


def cost_ratio(actor: MLP) -> float:
    _, p = lqr()
    x0s = np.random.default_rng(99).uniform(-0.5, 0.5, (20, 2))
    total = 0.0
    for x0 in x0s:
        x = x0.copy()
        for k in range(200):
            u = actor(x[None])[0]
            total += GAMMA**k * float(x @ RX @ x + u @ RU @ u)
            x = A @ x + B @ u
    return total / float(sum(x @ p @ x for x in x0s))


def run(learner: GPILearner | NFQCALearner, seed: int, cycles: int) -> None:
    rng = np.random.default_rng(seed + 100)
    x = rng.uniform(-0.5, 0.5, 2)
    for k in range(cycles):
        u = np.clip(learner.act(x, rng), -1, 1)
        xn = A @ x + B @ u
        learner.observe(x, u, float(x @ RX @ x + u @ RU @ u), xn)
        x = xn if k % 10 else rng.uniform(-0.5, 0.5, 2)


def gpi(seed: int, **kw: object) -> GPILearner:
    cfg = dataclasses.replace(GPIConfig(batch_size=200, model_samples=200), **kw)  # type: ignore[arg-type]
    lr = GPILearner(cfg, np.random.default_rng(seed), np.diag(RX), np.diag(RU))
    run(lr, seed, 2000)
    return lr


def nfqca(seed: int) -> NFQCALearner:
    cfg = NFQCAConfig(pattern_size=1000, update_every=100, iterations=5, exploration_sd=0.5, critic_epochs=500)
    lr = NFQCALearner(cfg, np.random.default_rng(seed), float(RX.trace() + RU.trace()))
    run(lr, seed, 2000)
    return lr


@pytest.mark.parametrize("networks", ["compiled", "numpy"])
def test_gpi_reaches_the_lq_optimum(networks: str) -> None:
    lr = gpi(0, networks=networks)
    assert lr.iteration == 10 and lr.value_fits == 10 * (lr.config.value_updates + 1)
    assert cost_ratio(lr.actor) < 1.1


def test_nfqca_reaches_the_lq_optimum() -> None:
    lr = nfqca(0)
    assert lr.updates == 2000 // 100 * 5
    assert cost_ratio(lr.actor) < 1.25


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2])
def test_more_seeds(seed: int) -> None:
    assert cost_ratio(gpi(seed).actor) < 1.1
    assert cost_ratio(nfqca(seed).actor) < 1.25


def test_gpi_value_iteration_special_case() -> None:
    """N_i = 0 is value iteration: one critic fit per iteration."""
    lr = gpi(0, value_updates=0, batch_size=50, model_samples=50)
    assert lr.value_fits == lr.iteration == 40


def test_affine_model_recovers_a_linear_system() -> None:
    rng = np.random.default_rng(1)
    x = rng.uniform(-1, 1, (40, 2))
    u = rng.uniform(-1, 1, (40, 3))
    theta = fit_affine_model(x, u, x @ A.T + u @ B.T + 0.01, ridge=0.0)
    np.testing.assert_allclose(theta[:2].T, A, atol=1e-10)
    np.testing.assert_allclose(theta[2:5].T, B, atol=1e-10)
    np.testing.assert_allclose(theta[5], [0.01, 0.01], atol=1e-10)


def test_rprop_fits_a_smooth_function() -> None:
    rng = np.random.default_rng(2)
    x = rng.uniform(-1, 1, (60, 2))
    y = (x * x).sum(axis=1, keepdims=True)
    variance = float(np.var(y))
    assert fit(MLP(2, 8, 1, np.random.default_rng(3)), x, y, epochs=1) > 0.1 * variance
    assert fit(MLP(2, 8, 1, np.random.default_rng(3)), x, y, epochs=1000) < 0.05 * variance


@pytest.mark.parametrize(
    ("cls", "field", "value"),
    [(GPIConfig, "batch_size", 3), (GPIConfig, "value_updates", -1), (GPIConfig, "discount", 0.0),
     (NFQCAConfig, "update_every", 50), (NFQCAConfig, "discount", 1.0), (NFQCAConfig, "exploration_sd", -1.0)],
)
def test_configs_reject_bad_values(cls: type, field: str, value: object) -> None:
    with pytest.raises(ValueError, match=field):
        cls(**{field: value})
