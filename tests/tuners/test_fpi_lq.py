"""FPI on linear-quadratic problems converges to the LQR gain (solve_discrete_are).

Two problems:

* a stable 2-state, 3-input system with random restarts (the textbook check of
  policy iteration, with every Table I setting);
* the walker's per-phase integrator ``x+ = x + B_m u + w``: ``B_m`` are the
  own-phase Jacobians of the four phases of the tutorial walker on MuJoCo
  (``kneetune.tuners.oracle.measure_jacobians``, central differences of +-2
  maximum steps at the nominal impedance, scaled units), ``w`` a small process
  noise, the FPI paper's stage cost, and a trial run as the protocol runs it
  (one initial state, reset to it when the state leaves the safety box,
  actions clipped to |u_i| <= 1).  The zero initial policy without discount
  is shown to make the policy evaluation ill posed; the defaults converge.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.linalg import solve_discrete_are, solve_discrete_lyapunov

from kneetune.tuners.basis import KneeBasis15, QuadraticBasis, min_over_box
from kneetune.tuners.fpi import FPIConfig, FPILearner, SupplementalValue

RX = np.diag([1.0, 1.0])
RU = np.diag([0.1, 0.2, 0.1])

# -- a stable system with restarts ----------------------------------------------

A = np.array([[0.95, 0.10], [0.0, 0.90]])
B = np.array([[0.10, 0.0, 0.05], [0.0, 0.08, 0.02]])


def lqr_gain() -> np.ndarray:
    p = solve_discrete_are(A, B, RX, RU)
    return np.linalg.solve(RU + B.T @ p @ B, B.T @ p @ A)  # u = -K x


def run(config: FPIConfig, cycles: int, seed: int = 0) -> FPILearner:
    rng = np.random.default_rng(seed)
    learner = FPILearner(config, rng)
    x = rng.uniform(-1, 1, 2)
    for k in range(cycles):
        u = learner.act(x, rng)
        cost = float(x @ RX @ x + u @ RU @ u)
        xn = A @ x + B @ u
        learner.observe(x, u, cost, xn)
        x = xn if (k % 10) else rng.uniform(-1, 1, 2)  # restart now and then to excite
    return learner


# exploration 0.3 and no action clip: this system's states are small against its
# actions, and the check is of the algebra, not of the protocol
RESTARTS = FPIConfig(exploration_sd=0.3, action_bound=None)


@pytest.mark.parametrize("mode", ["batch", "incremental"])
def test_fpi_converges_to_lqr_gain(mode: str) -> None:
    cfg = replace(RESTARTS, mode=mode, batch_size=30, batch_size_max=30, adaptive=False)
    learner = run(cfg, 400 if mode == "batch" else 200)
    assert learner.iteration >= 5
    np.testing.assert_allclose(-learner.K.T, lqr_gain(), rtol=0.02, atol=2e-3)


def test_gradient_steps_of_eq29_also_converge() -> None:
    cfg = replace(RESTARTS, mode="incremental", policy_steps=5000, policy_lr=0.9)
    learner = run(cfg, 200)
    np.testing.assert_allclose(-learner.K.T, lqr_gain(), rtol=0.02, atol=2e-3)


def test_prioritized_replay_also_converges() -> None:
    cfg = replace(RESTARTS, mode="incremental", prioritized=True)
    learner = run(cfg, 200)
    np.testing.assert_allclose(-learner.K.T, lqr_gain(), rtol=0.02, atol=2e-3)


def test_supplemental_value_from_lq_q_function() -> None:
    cfg = replace(RESTARTS, mode="incremental")
    first = run(cfg, 200)
    value = first.value_function()
    assert value is not None
    p = solve_discrete_are(A, B, RX, RU)
    x = np.array([[0.3, -0.2], [0.5, 0.5]])
    v = SupplementalValue(value.basis, value.weights, action_bound=100.0)(x)
    np.testing.assert_allclose(v, np.einsum("ni,ij,nj->n", x, p, x), rtol=0.02)
    # a second trial with that value (alpha_i = 0.9^i) still reaches the LQR gain
    second = FPILearner(cfg, np.random.default_rng(1), supplemental=value)
    rng = np.random.default_rng(2)
    x0 = rng.uniform(-1, 1, 2)
    for k in range(300):
        u = second.act(x0, rng)
        xn = A @ x0 + B @ u
        second.observe(x0, u, float(x0 @ RX @ x0 + u @ RU @ u), xn)
        x0 = xn if (k % 10) else rng.uniform(-1, 1, 2)
    assert second.alpha() < 1e-6
    np.testing.assert_allclose(-second.K.T, lqr_gain(), rtol=0.05, atol=5e-3)


# -- the walker's per-phase integrators ------------------------------------------

# Own-phase blocks d x_m / d u_m of the tutorial walker (MuJoCo, nominal impedance,
# the oracle's measurement at commit 3dd4db9; rows: peak, duration; columns: K, B,
# theta_e; scaled units of kneetune.task.problem, step 5 % of the range width).
WALKER_B = {
    "STF": np.array([[-0.0354, -0.0224, 0.0389], [-0.1116, -0.0372, 0.1116]]),
    "STE": np.array([[-0.0526, 0.1205, 0.1681], [0.0389, 0.0, -0.0584]]),
    "SWF": np.array([[0.2634, -0.0870, 0.1532], [-0.3831, 0.0958, 0.0239]]),
    "SWE": np.array([[-0.0162, -0.0048, 0.0007], [-0.0484, 0.0, 0.0]]),
}
NOISE_SD = 1e-5  # process noise on the scaled state per cycle (the tolerance is 0.14-0.25)
CYCLES = 500  # the papers' trial length


def integrator_trial(b: np.ndarray, cfg: FPIConfig, seed: int, noise_sd: float = NOISE_SD) -> tuple[FPILearner, int]:
    """One protocol-like trial on ``x+ = x + B u + w``; returns the learner and the resets."""
    s_init, s_tuner, s_act, s_noise = np.random.SeedSequence(seed).spawn(4)
    learner = FPILearner(cfg, np.random.default_rng(s_tuner))
    act_rng, noise_rng = np.random.default_rng(s_act), np.random.default_rng(s_noise)
    # initial errors as the authors accepted them: peaks within the safety box,
    # durations within 5 % of the cycle (0.05 / 0.12 of the duration bound)
    x0 = np.random.default_rng(s_init).uniform(-1, 1, 2) * np.array([1.0, 0.42])
    x, resets = x0.copy(), 0
    for _ in range(CYCLES):
        u = np.clip(learner.act(x, act_rng), -1.0, 1.0)
        xn = x + b @ u + noise_sd * noise_rng.standard_normal(2)
        learner.observe(x, u, float(x @ RX @ x + u @ RU @ u), xn)
        if np.any(np.abs(xn) > 1.0):
            resets += 1
            learner.notify_reset()
            xn = x0.copy()
        x = xn
    return learner, resets


def walker_lqr(b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Gain G (u = G x) and value matrix P of the undiscounted LQR of x+ = x + B u."""
    p = solve_discrete_are(np.eye(2), b, RX, RU)
    return -np.linalg.solve(RU + b.T @ p @ b, b.T @ p), p


def cost_matrix(b: np.ndarray, g: np.ndarray) -> np.ndarray:
    """P_G with sum_k U(x_k, G x_k) = x_0' P_G x_0 for x+ = (I + B G) x (a stable G)."""
    a = np.eye(2) + b @ g
    return np.asarray(solve_discrete_lyapunov(a.T, RX + g.T @ RU @ g), dtype=float)


def test_zero_policy_without_discount_is_ill_posed() -> None:
    """Under h = 0 on x+ = x + B u, Q is infinite, and eq. (23) at gamma = 1 says so:
    phi_xx(x) - phi_xx(x + B u) = -(x u'B' + B u x') - B u u'B' lies in the span of
    the x u and u u columns, so the regressor X of eq. (24) has rank 12 of 15
    (Condition 1 fails); at gamma = 0.9 it has full rank."""
    rng = np.random.default_rng(0)
    basis = QuadraticBasis(2, 3)
    for b in WALKER_B.values():
        x = rng.uniform(-1, 1, (40, 2))
        u = 0.2 * rng.standard_normal((40, 3))
        xn = x + u @ b.T
        for gamma, rank in [(1.0, 12), (0.9, 15)]:
            X = basis.features(x, u) - gamma * basis.features(xn, np.zeros((40, 3)))
            sv = np.linalg.svd(X / np.linalg.norm(X, axis=0), compute_uv=False)
            assert int(np.sum(sv > 1e-9 * sv[0])) == rank


def test_zero_policy_without_discount_does_not_learn_on_the_walker_phases() -> None:
    """The same on whole trials: noise-free, Condition 1 never holds and no policy
    is ever evaluated; with noise, the fits of the infinite Q give gains far from
    the LQR gain."""
    undiscounted = FPIConfig(initial_discount=None, restart_on_indefinite=False)
    for name, b in WALKER_B.items():
        g_star, _ = walker_lqr(b)
        quiet, _ = integrator_trial(b, undiscounted, seed=0, noise_sd=0.0)
        assert quiet.iteration == 0 and quiet.n_rank_failures > 0, name
        assert np.all(quiet.K == 0), name
        noisy, _ = integrator_trial(b, undiscounted, seed=0)
        err = np.linalg.norm(noisy.K.T - g_star) / np.linalg.norm(g_star)
        assert err > 0.5, f"{name}: gain error {err:.3f}"


@pytest.mark.parametrize("mode", ["batch", "incremental"])
@pytest.mark.parametrize("phase", list(WALKER_B))
def test_defaults_converge_to_the_lqr_gain_on_the_walker_phases(mode: str, phase: str) -> None:
    """Default initial policy (zero), exploration (0.2 steps), basis (quadratic),
    discount (0.9 for h^(0), then 1); batch mode adaptive 20-40 or incremental.

    On exact data the learned gain is the LQR gain to rounding.  With the process
    noise the fits are noisy, most in the directions B hardly moves (SWE: singular
    values 0.05 and 0.005), where the cost is flat: measured over seeds 0-9 the
    largest gain error is 0.15 (SWE, batch; 0.03 elsewhere) and the closed loop's
    cost at most 1.6 % above the optimum.  The bounds below say "converged":
    within 5 % of the optimal cost, a stable closed loop, hardly any resets."""
    b = WALKER_B[phase]
    g_star, p_star = walker_lqr(b)
    for seed in range(3):
        exact, _ = integrator_trial(b, FPIConfig(mode=mode), seed, noise_sd=0.0)
        np.testing.assert_allclose(exact.K.T, g_star, rtol=1e-6, atol=1e-9)
        learner, resets = integrator_trial(b, FPIConfig(mode=mode), seed)
        g = learner.K.T
        err = np.linalg.norm(g - g_star) / np.linalg.norm(g_star)
        assert err < 0.25, f"{phase} {mode} seed {seed}: gain error {err:.3f}"
        assert np.max(np.abs(np.linalg.eigvals(np.eye(2) + b @ g))) < 1.0
        # sum of stage costs from any x_0, relative to the optimum's x_0' P x_0
        ratio = np.linalg.eigvals(np.linalg.solve(p_star, cost_matrix(b, g))).real.max()
        assert ratio < 1.05, f"{phase} {mode} seed {seed}: cost ratio {ratio:.4f}"
        assert resets < 5, f"{phase} {mode} seed {seed}: {resets} resets"


def test_random_initial_policy_is_stabilising_in_about_a_quarter_of_draws() -> None:
    """Random linear gains (the paper's random initial weights) on the walker's
    phases: I + B G is stable in about 25 % of the draws, whatever their size
    (for a small gain, trace(B G) < 0 and det(B G) > 0 each hold with probability
    1/2, and together with probability 1/4); a discounted first evaluation
    (gamma 0.9) accepts more of them."""
    rng = np.random.default_rng(0)
    cfg = FPIConfig(initial_policy="random", initial_policy_sd=0.3)
    for b in WALKER_B.values():
        gains = np.array([FPILearner(cfg, rng).K.T for _ in range(2000)])
        rho = np.abs(np.linalg.eigvals(np.eye(2)[None] + b[None] @ gains)).max(axis=1)
        assert 0.2 < np.mean(rho < 1.0) < 0.3
        assert np.mean(np.sqrt(0.9) * rho < 1.0) > 0.5


def test_knee_basis_gradient_matches_finite_difference() -> None:
    rng = np.random.default_rng(3)
    basis = KneeBasis15()
    w = rng.normal(size=15)
    x = rng.normal(size=(4, 2))
    u = rng.normal(size=(4, 3))
    g = basis.u_linear(w, x) + u @ basis.u_hessian(w)
    eps = 1e-6
    for a in range(3):
        du = np.zeros(3)
        du[a] = eps
        fd = (basis.features(x, u + du) @ w - basis.features(x, u - du) @ w) / (2 * eps)
        np.testing.assert_allclose(g[:, a], fd, rtol=1e-6, atol=1e-8)
    qb = QuadraticBasis(2, 3)
    w = rng.normal(size=qb.size)
    g = qb.u_linear(w, x) + u @ qb.u_hessian(w)
    for a in range(3):
        du = np.zeros(3)
        du[a] = eps
        fd = (qb.features(x, u + du) @ w - qb.features(x, u - du) @ w) / (2 * eps)
        np.testing.assert_allclose(g[:, a], fd, rtol=1e-6, atol=1e-8)


def test_quadratic_forms_reproduce_the_quadratic_terms() -> None:
    rng = np.random.default_rng(4)
    x = rng.normal(size=(6, 2))
    u = rng.normal(size=(6, 3))
    z = np.hstack([x, u])
    qb = QuadraticBasis(2, 3)
    w = rng.normal(size=15)
    np.testing.assert_allclose(np.einsum("ni,ij,nj->n", z, qb.quadratic_form(w), z), qb.features(x, u) @ w)
    kb = KneeBasis15()
    w[12:] = 0.0  # the knee basis' cubic terms are not part of its quadratic form
    np.testing.assert_allclose(np.einsum("ni,ij,nj->n", z, kb.quadratic_form(w), z), kb.features(x, u) @ w)


def test_min_over_box_respects_bound() -> None:
    basis = KneeBasis15()
    w = np.zeros(15)
    w[9:12] = 1.0
    w[2] = 10.0  # strong pull of u1 with x1
    u, _ = min_over_box(basis, w, np.array([[1.0, 0.0]]), 1.0)
    assert u[0, 0] == -1.0


def test_initial_policies() -> None:
    rng = np.random.default_rng(5)
    assert np.all(FPILearner(FPIConfig(), rng).K == 0)
    k = FPILearner(FPIConfig(initial_policy="random", initial_policy_sd=0.3), rng).K
    assert k.shape == (2, 3) and np.all(k != 0)
    gain = (1.0, 2.0, 3.0, 4.0, 5.0, 6.0)  # G = [[1, 2], [3, 4], [5, 6]], u = G x
    lr = FPILearner(FPIConfig(initial_policy="gain", initial_gain=gain), rng)
    np.testing.assert_allclose(lr.policy(np.array([[1.0, 0.0]]), clip=False), [[1.0, 3.0, 5.0]])


def test_config_rejects_bad_values() -> None:
    with pytest.raises(ValueError, match="mode"):
        FPIConfig(mode="online")
    with pytest.raises(ValueError, match="policy_lr"):
        FPIConfig(policy_lr=1.5)
    with pytest.raises(ValueError, match="policy_steps"):
        FPIConfig(policy_steps=0)
    with pytest.raises(ValueError, match="initial_policy"):
        FPIConfig(initial_policy="clinician")
    with pytest.raises(ValueError, match="initial_gain"):
        FPIConfig(initial_policy="gain")
    with pytest.raises(ValueError, match="initial_discount"):
        FPIConfig(initial_discount=1.5)
    with pytest.raises(ValueError, match="q_basis"):
        FPIConfig(q_basis="cubic")
