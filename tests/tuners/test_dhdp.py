"""dHDP: gradients of eqs. (16), (20) and learning on a simple tracking problem."""

from __future__ import annotations

import numpy as np
import pytest

from kneetune.tuners.dhdp import DHDPConfig, DHDPLearner

RU = np.diag([0.1, 0.1, 0.1])
B = np.array([[0.2, 0.0, 0.0], [0.0, 0.2, 0.0]])


def _trial(
    seed: int, cycles: int = 500, config: DHDPConfig | None = None, step: float = 1.0
) -> tuple[float, float, int]:
    """Integrator tracking x_{k+1} = x_k + step B u_k toward 0, reset to x_0 outside
    |x_i| <= 1; returns the mean squared error of the first 50 and last 100
    cycles and the number of resets."""
    rng = np.random.default_rng(seed)
    learner = DHDPLearner(config or DHDPConfig(), rng)
    x0 = rng.uniform(-0.6, 0.6, 2)
    x = x0.copy()
    errors: list[float] = []
    prev = None
    resets = 0
    for _ in range(cycles):
        if prev is not None:
            learner.observe(prev[0], prev[1], prev[2], x)
        if np.any(np.abs(x) > 1):
            x, prev = x0.copy(), None
            errors.append(2.0)
            resets += 1
            learner.notify_reset()
            continue
        u = np.clip(learner.act(x, rng), -1, 1)
        errors.append(float(x @ x))
        prev = (x, u, float(x @ x + u @ RU @ u))
        x = x + step * B @ u
        assert 0.01 <= learner.factor <= 1.0
    return float(np.mean(errors[:50])), float(np.mean(errors[-100:])), resets


def test_dhdp_lowers_the_tracking_cost() -> None:
    res = np.array([_trial(seed)[:2] for seed in range(20)])
    first, last = np.median(res, axis=0)
    assert last < 0.5 * first


def test_adaptive_action_magnitude_learns_without_resets() -> None:
    """The authors' adaptive action magnitude (our rule): with a step twice the
    fixed one (10 % instead of 5 % of the value) and the factor f, dHDP still
    lowers the tracking cost, and it leaves the safety box far less often than
    with the doubled step at f = 1."""
    adaptive = DHDPConfig(adaptive_action=True)
    res = [_trial(seed, config=adaptive, step=2.0) for seed in range(20)]
    first, last = np.median([r[:2] for r in res], axis=0)
    assert last < 0.5 * first
    fixed = [_trial(seed, step=2.0) for seed in range(20)]
    assert sum(r[2] for r in res) < 0.2 * sum(r[2] for r in fixed)


def test_adaptive_factor_follows_the_error() -> None:
    """f shrinks by action_factor_down when |x|^2 does not fall, grows by
    action_factor_up (to at most 1) when it falls, and stays >= action_factor_min;
    the critic sees the action in the actor's units."""
    cfg = DHDPConfig(adaptive_action=True, exploration_sd=0.0)
    lr = DHDPLearner(cfg, np.random.default_rng(0))
    s = np.array([0.5, 0.5])
    u = lr.act(s, np.random.default_rng(1))
    np.testing.assert_allclose(u, lr.actor(s)[0])  # f starts at 1
    for _ in range(100):
        lr.observe(s, lr.act(s, np.random.default_rng(1)), 0.5, s)  # no progress
    assert lr.factor == pytest.approx(cfg.action_factor_min)
    np.testing.assert_allclose(lr.act(s, np.random.default_rng(1)), cfg.action_factor_min * lr.actor(s)[0])
    lr.observe(s, lr.act(s, np.random.default_rng(1)), 0.5, 0.5 * s)  # the error fell
    assert lr.factor == pytest.approx(cfg.action_factor_min * cfg.action_factor_up)
    fixed = DHDPLearner(DHDPConfig(exploration_sd=0.0), np.random.default_rng(0))
    fixed.observe(s, fixed.act(s, np.random.default_rng(1)), 0.5, s)
    assert fixed.factor == 1.0


@pytest.mark.parametrize("activation", ["bipolar", "tanh"])
def test_actor_update_is_gradient_descent_on_half_q_squared(activation: str) -> None:
    rng = np.random.default_rng(0)
    cfg = DHDPConfig(critic_steps=0, actor_steps=1, actor_lr=1e-6, activation=activation)
    lr = DHDPLearner(cfg, rng)
    s = np.array([0.3, -0.4])

    def loss(wa2: np.ndarray) -> float:
        saved = lr.Wa2
        lr.Wa2 = wa2
        u, _ = lr.actor(s)
        q, _, _ = lr.critic(s, u)
        lr.Wa2 = saved
        return 0.5 * q * q

    w0 = lr.Wa2.copy()
    eps = 1e-6
    fd = np.zeros_like(w0)
    for idx in np.ndindex(*w0.shape):
        d = np.zeros_like(w0)
        d[idx] = eps
        fd[idx] = (loss(w0 + d) - loss(w0 - d)) / (2 * eps)
    lr.observe(s, np.zeros(3), 0.0, s)
    step = (lr.Wa2 - w0) / -cfg.actor_lr
    np.testing.assert_allclose(step, fd, rtol=1e-4, atol=1e-9)


def test_dhdp_config_validation() -> None:
    with pytest.raises(ValueError, match="discount"):
        DHDPConfig(discount=1.5)
    with pytest.raises(ValueError, match="critic_hidden"):
        DHDPConfig(critic_hidden=0)
    with pytest.raises(ValueError, match="action_factor_min"):
        DHDPConfig(action_factor_min=0.0)
    with pytest.raises(ValueError, match="action_factor_up"):
        DHDPConfig(action_factor_up=0.5)


def test_activation_readings_are_the_two_sigmoids() -> None:
    s = np.array([0.3, -0.4])
    for activation, a in (("bipolar", 0.5), ("tanh", 1.0)):
        lr = DHDPLearner(DHDPConfig(activation=activation), np.random.default_rng(1))
        u, phi_a = lr.actor(s)
        np.testing.assert_allclose(phi_a, np.tanh(a * lr.Wa1 @ s))
        np.testing.assert_allclose(u, np.tanh(a * lr.Wa2 @ phi_a))
    with pytest.raises(ValueError, match="activation"):
        DHDPConfig(activation="relu")


def test_paper_state_units_scale_what_the_networks_see() -> None:
    """``state_units = "paper"``: the learner's networks see the scaled state times its factor
    (degrees and seconds); the same weights on the unscaled input give the other reading."""
    factor = np.array([11.5, 0.22])
    cfg = DHDPConfig(state_units="paper", exploration_sd=0.0)
    lr = DHDPLearner(cfg, np.random.default_rng(2), state_factor=factor)
    ref = DHDPLearner(DHDPConfig(exploration_sd=0.0), np.random.default_rng(2))
    x = np.array([0.2, -0.1])
    np.testing.assert_allclose(lr.act(x, np.random.default_rng(0)), ref.actor(x * factor)[0])
    assert not np.allclose(lr.act(x, np.random.default_rng(0)), ref.act(x, np.random.default_rng(0)))
    with pytest.raises(ValueError, match="state_units"):
        DHDPConfig(state_units="si")
