"""The compiled network kernels (GPI, NFQCA) against the NumPy reference of tuners/networks.py.

Losses and gradients must agree to rounding at random weights; short Rprop runs
must give the same weights (Rprop moves by gradient signs, so equal signs give
equal steps); the learners must select the implementation their config names.
"""

from __future__ import annotations

import numpy as np
import pytest

from kneetune.tuners import networks
from kneetune.tuners.gpi import GPIConfig, GPILearner, improvement_objective
from kneetune.tuners.networks import MLP, OUTPUTS, fit
from kneetune.tuners.nfqca import NFQCAConfig, NFQCALearner, actor_objective
from tests.conftest import require_compiled

K, _KERNELS = networks.kernels()


@pytest.fixture
def _numba_kernels() -> None:
    require_compiled(K is not None, f"numba kernels unavailable: {_KERNELS}")


needs_numba = pytest.mark.usefixtures("_numba_kernels")


def _data(seed: int, n: int = 40) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1, 1, (n, 2))
    return x, (x * x).sum(axis=1, keepdims=True) / 3.0


@needs_numba
@pytest.mark.parametrize("output", OUTPUTS)
def test_regression_gradient_matches_the_reference(output: str) -> None:
    x, y = _data(1)
    net = MLP(2, 8, 1, np.random.default_rng(2), output=output, init=1.5)
    out, cache = net.forward(x)
    g_ref, _ = net.backward(cache, (out - y) / len(x))
    loss_ref = 0.5 * float(np.mean(np.sum((out - y) ** 2, axis=1)))
    loss, g = K.regression_loss_grad(net.params(), 8, OUTPUTS.index(output), x, y)
    assert loss == pytest.approx(loss_ref, rel=1e-12)
    np.testing.assert_allclose(g, g_ref, rtol=1e-10, atol=1e-15)


@needs_numba
@pytest.mark.parametrize("output", OUTPUTS)
def test_compiled_fit_follows_the_reference(output: str) -> None:
    x, y = _data(3)
    a, b = (MLP(2, 8, 1, np.random.default_rng(4), output=output) for _ in range(2))
    mse_ref = fit(a, x, y, epochs=60, implementation="numpy")
    mse = fit(b, x, y, epochs=60, implementation="compiled")
    assert mse == pytest.approx(mse_ref, rel=1e-9)
    np.testing.assert_allclose(b.params(), a.params(), rtol=0, atol=1e-12)
    assert mse < 0.5 * fit(MLP(2, 8, 1, np.random.default_rng(4), output=output), x, y, epochs=0,
                           implementation="compiled")


@needs_numba
def test_gpi_improvement_gradient_and_steps_match_the_reference() -> None:
    rng = np.random.default_rng(5)
    x = rng.uniform(-1, 1, (40, 2))
    theta = rng.normal(scale=0.5, size=(6, 2))
    r_x, r_u = np.array([1.0, 1.0]), np.array([0.1, 0.2, 0.1])
    actor = MLP(2, 8, 3, rng, output="bipolar")
    critic = MLP(2, 8, 1, rng)
    p0 = actor.params()
    objective = improvement_objective(actor, critic, x, theta, r_x, r_u, 0.95)
    loss_ref, g_ref = objective(p0)
    loss, g = K.gpi_actor_loss_grad(p0, 8, critic.params(), 8, x, theta, r_x, r_u, 0.95)
    assert loss == pytest.approx(loss_ref, rel=1e-12)
    np.testing.assert_allclose(g, g_ref, rtol=1e-10, atol=1e-15)
    p_ref, _, _ = networks.rprop(p0, objective, epochs=5)
    p = K.gpi_improve(p0, 8, critic.params(), 8, x, theta, r_x, r_u, 0.95, 5, networks.RPROP_STEP0,
                      networks.RPROP_STEP_MIN, networks.RPROP_STEP_MAX)
    np.testing.assert_allclose(p, p_ref, rtol=0, atol=1e-12)
    assert not np.allclose(p, p0)


@needs_numba
def test_nfqca_actor_gradient_and_steps_match_the_reference() -> None:
    rng = np.random.default_rng(6)
    s = rng.uniform(-1, 1, (40, 2))
    actor = MLP(2, 8, 3, rng, output="bipolar")
    critic = MLP(5, 8, 1, rng, output="logistic")
    p0 = actor.params()
    objective = actor_objective(actor, critic, s)
    loss_ref, g_ref = objective(p0)
    loss, g = K.nfqca_actor_loss_grad(p0, 8, 3, critic.params(), 8, s)
    assert loss == pytest.approx(loss_ref, rel=1e-12)
    np.testing.assert_allclose(g, g_ref, rtol=1e-10, atol=1e-15)
    p_ref, _, _ = networks.rprop(p0, objective, epochs=5)
    p = K.nfqca_actor(p0, 8, 3, critic.params(), 8, s, 5, networks.RPROP_STEP0, networks.RPROP_STEP_MIN,
                      networks.RPROP_STEP_MAX)
    np.testing.assert_allclose(p, p_ref, rtol=0, atol=1e-12)
    assert not np.allclose(p, p0)


@needs_numba
def test_learners_use_the_kernels_their_config_names(monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[str] = []
    for name in ("fit", "gpi_improve", "nfqca_actor"):
        original = getattr(K, name)
        monkeypatch.setattr(K, name, lambda *a, _f=original, _n=name: calls.append(_n) or _f(*a))
    rng = np.random.default_rng(7)
    for networks_impl in ("numpy", "compiled"):
        calls.clear()
        gpi = GPILearner(GPIConfig(batch_size=10, model_samples=10, networks=networks_impl), rng,
                         np.ones(2), np.ones(3))
        nfq = NFQCALearner(NFQCAConfig(pattern_size=10, update_every=10, networks=networks_impl), rng, 2.0)
        for _ in range(20):
            x = rng.uniform(-1, 1, 2)
            for lr in (gpi, nfq):
                lr.observe(x, rng.uniform(-1, 1, 3), 0.5, 0.9 * x)
        assert gpi.iteration == 2 and nfq.updates == 2
        expected = set() if networks_impl == "numpy" else {"fit", "gpi_improve", "nfqca_actor"}
        assert set(calls) == expected


def test_implementation_names_are_checked() -> None:
    assert networks.compiled_kernels("numpy") is None
    with pytest.raises(ValueError, match="'fortran'"):
        networks.compiled_kernels("fortran")
    for cls in (GPIConfig, NFQCAConfig):
        with pytest.raises(ValueError, match="networks = 'fortran'"):
            cls(networks="fortran")


def test_disabled_numba_falls_back_to_the_reference(monkeypatch: pytest.MonkeyPatch) -> None:
    numba = pytest.importorskip("numba")
    monkeypatch.setattr(numba.config, "DISABLE_JIT", True)
    module, description = networks.kernels.__wrapped__()
    assert module is None and "NumPy reference" in description and "NUMBA_DISABLE_JIT" in description
