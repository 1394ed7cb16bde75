"""PICE: its pieces against known answers, Algorithms 1 and 2 on a linear-quadratic problem.

The LQ problem is FPI's stable 2-state, 3-input system (tests/tuners/test_fpi_lq.py)
with PICE's stage cost and discount: its optimal Q is the quadratic form of

    H* = [[R_s + a A'PA, a A'PB], [a B'PA, R_a + a B'PB]],

P the discounted Riccati solution (scipy.linalg.solve_discrete_are on sqrt(a) A,
sqrt(a) B), and its policy u = -K x with K = a (R_a + a B'PB)^-1 B'PA.  States
and actions are kept small enough that the box |u| <= 1 is inactive at the
optimum, so the optimal Q lies in PICE's function class.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import solve_discrete_are
from scipy.optimize import minimize

from kneetune.experiment.config import ExperimentConfig, load_config
from kneetune.tuners.pice import (
    BASIS,
    PhaseUnits,
    PICEConfig,
    PICELearner,
    dykstra,
    early_stop,
    evaluate_policy,
    greedy_actions,
    initial_matrix,
    load_policy,
    next_pairs,
    offline_pice,
    phase_units,
    pice_experiment,
    policy_document,
    project_ball,
    project_psd,
    sample_equation,
)

A = np.array([[0.95, 0.10], [0.0, 0.90]])
B = np.array([[0.10, 0.0, 0.05], [0.0, 0.08, 0.02]])
CFG = PICEConfig()
RS, RA, AL = np.diag(CFG.r_s), np.diag(CFG.r_a), CFG.discount
BOX = np.ones(3)


def lq_answer() -> tuple[np.ndarray, np.ndarray]:
    """(H*, K*) of the discounted LQ problem."""
    p = solve_discrete_are(math.sqrt(AL) * A, math.sqrt(AL) * B, RS, RA)
    k = AL * np.linalg.solve(RA + AL * B.T @ p @ B, B.T @ p @ A)
    h = np.block([[RS + AL * A.T @ p @ A, AL * A.T @ p @ B], [AL * B.T @ p @ A, RA + AL * B.T @ p @ B]])
    return h, k


def gain(h: np.ndarray) -> np.ndarray:
    return np.asarray(np.linalg.solve(h[2:, 2:], h[2:, :2]))


def lq_samples(n: int, seed: int) -> tuple[np.ndarray, ...]:
    """n transitions of a Gaussian behaviour (sd 0.3) from states in +-0.1."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(-0.1, 0.1, (n, 2))
    u = np.clip(0.3 * rng.standard_normal((n, 3)), -1, 1)
    xn = x @ A.T + u @ B.T
    return x, u, CFG.stage_cost(x, u), xn


# -- the pieces ----------------------------------------------------------------------------------
def test_svec_basis_is_the_quadratic_form_and_an_isometry() -> None:
    rng = np.random.default_rng(0)
    m = rng.standard_normal((5, 5))
    h = m + m.T
    r = BASIS.vector(h)
    assert BASIS.size == 15
    np.testing.assert_allclose(BASIS.matrix(r), h)
    assert math.isclose(float(np.linalg.norm(r)), float(np.linalg.norm(h)), rel_tol=1e-12)
    x, u = rng.standard_normal((7, 2)), rng.standard_normal((7, 3))
    z = np.hstack([x, u])
    np.testing.assert_allclose(BASIS.features(x, u) @ r, np.einsum("ni,ij,nj->n", z, h, z))


def test_dykstra_projects_onto_psd_cone_and_ball() -> None:
    """For a cone and a ball centred at its apex the projection onto the intersection is
    the ball projection of the cone projection (the known answer Dykstra must reach)."""
    rng = np.random.default_rng(1)
    for radius in (100.0, 3.0):
        for _ in range(20):
            m = rng.standard_normal((5, 5))
            r = BASIS.vector(4 * (m + m.T))
            p, cycles = dykstra(r, radius)
            np.testing.assert_allclose(p, project_ball(project_psd(r), radius), atol=1e-10)
            assert np.linalg.eigvalsh(BASIS.matrix(p)).min() >= -1e-10
            assert np.linalg.norm(p) <= radius * (1 + 1e-12)
            assert cycles >= 1
            # the variational characterisation of a projection: (r - p)'(y - p) <= 0 for y in E
            for _ in range(5):
                w = rng.standard_normal((5, 5))
                y = project_ball(BASIS.vector(w @ w.T), radius)
                assert (r - p) @ (y - p) <= 1e-9
    inside = BASIS.vector(np.diag([1.0, 2.0, 0.5, 0.1, 0.3]))
    q, cycles = dykstra(inside, 100.0)
    assert cycles == 0 and np.array_equal(q, inside)


def test_greedy_actions_solve_the_box_qp() -> None:
    rng = np.random.default_rng(2)
    for _ in range(10):
        w = rng.standard_normal((5, 5))
        h = w @ w.T / 5
        x = 3 * rng.standard_normal((6, 2))
        lb, ub = -np.array([1.0, 0.5, 1.0]), np.array([1.0, 0.5, 1.0])
        u, _ = greedy_actions(h, x, lb, ub)
        assert np.all(u >= lb - 1e-9) and np.all(u <= ub + 1e-9)
        for k in range(len(x)):

            def q(v: np.ndarray, xk: np.ndarray = x[k], hk: np.ndarray = h) -> float:
                z = np.concatenate([xk, v])
                return float(z @ hk @ z)

            ref = minimize(q, np.zeros(3), bounds=list(zip(lb, ub, strict=True)), method="L-BFGS-B", tol=1e-12)
            assert q(u[k]) <= ref.fun + 1e-7
    # inside the box: the unconstrained minimiser -H_uu^-1 H_ux x
    h = np.diag([1.0, 1.0, 2.0, 2.0, 2.0])
    h[2, 0] = h[0, 2] = 0.2
    u, solved = greedy_actions(h, np.array([[1.0, 0.0]]), -BOX, BOX)
    assert solved == 0
    np.testing.assert_allclose(u, [[-0.1, 0.0, 0.0]], atol=1e-9)


def test_importance_ratio_is_one_at_the_targets_next_actions() -> None:
    h, _ = lq_answer()
    x = np.random.default_rng(3).uniform(-0.1, 0.1, (9, 2))
    u, ratio, _ = next_pairs(h, x, -BOX, BOX)
    np.testing.assert_array_equal(ratio, np.ones(9))
    np.testing.assert_allclose(u, -x @ lq_answer()[1].T, atol=1e-9)


def test_the_optimal_q_is_a_fixed_point_of_the_iteration() -> None:
    """Eq. (21) at H* does not move: H* solves the projected Bellman equation (15)."""
    h, _ = lq_answer()
    x, u, g, xn = lq_samples(60, 4)
    un, ratio, _ = next_pairs(h, xn, -BOX, BOX)
    a, b = sample_equation(BASIS.features(x, u), BASIS.features(xn, un), g, ratio, AL)
    r = BASIS.vector(h)
    np.testing.assert_allclose(a @ r, b, atol=1e-12)
    for start in ("lstd", "previous"):
        ev = evaluate_policy(a, b, r, dataclasses.replace(CFG, evaluation_start=start))
        np.testing.assert_allclose(ev.r, r, atol=1e-8)
        assert ev.converged


# -- Algorithm 1 (offline) -------------------------------------------------------------------------
@pytest.mark.parametrize("initial", ["random", "zero"])
@pytest.mark.parametrize("n", [45, 135])
def test_offline_pice_converges_to_the_lq_optimum(initial: str, n: int) -> None:
    h_star, k_star = lq_answer()
    cfg = dataclasses.replace(CFG, initial_policy=initial)
    for seed in range(3):
        x, u, g, xn = lq_samples(n, seed)
        res = offline_pice(x, u, g, xn, cfg, initial_matrix(cfg, np.random.default_rng(seed)), -BOX, BOX)
        assert res.converged and res.iterations <= 10, (seed, res.r_changes)
        assert res.r_changes[-1] <= cfg.offline_tolerance
        np.testing.assert_allclose(res.h, h_star, atol=1e-6)
        np.testing.assert_allclose(gain(res.h), k_star, atol=1e-6)


def test_offline_pice_keeps_every_q_in_the_constraint_set() -> None:
    """Big behaviour actions saturate the target policies (|u| = 1), whose Q is not quadratic:
    every evaluated Q stays PSD and inside the ball (what the constraint is for)."""
    rng = np.random.default_rng(5)
    x = rng.uniform(-1, 1, (80, 2))
    u = rng.uniform(-1, 1, (80, 3))
    xn = x @ A.T + u @ B.T
    cfg = dataclasses.replace(CFG, offline_max_iterations=8)
    res = offline_pice(x, u, cfg.stage_cost(x, u), xn, cfg, initial_matrix(cfg, rng), -BOX, BOX)
    assert np.linalg.eigvalsh(res.h).min() >= -1e-10
    assert np.linalg.norm(res.h) <= cfg.ball_radius + 1e-9


# -- Algorithm 2 (online) ---------------------------------------------------------------------------
def online_lq(cfg: PICEConfig, seed: int, steps: int = 600) -> PICELearner:
    rng = np.random.default_rng(seed)
    lr = PICELearner(cfg, PhaseUnits(np.ones(2), np.ones(3)), initial_matrix(cfg, rng))
    x = rng.uniform(-0.1, 0.1, 2)
    for k in range(steps):
        u = lr.act(x, rng)
        xn = A @ x + B @ u
        lr.observe(x, u, float("nan"), xn)  # the learner computes its own stage cost
        assert len(lr._g) < cfg.batch_size  # the buffer is emptied after each batch
        x = xn if k % 10 else rng.uniform(-0.1, 0.1, 2)
    return lr


def test_online_pice_converges_to_the_lq_optimum() -> None:
    """From the zero-output policy, batches of 30 on-policy samples (Gaussian exploration
    sd 0.3), no early stopping.  (From random policies 9 of 10 seeds reach the optimum, and
    with the paper's batch of 15, as many samples as weights, 6-8 of 10: docs/pice.md.)"""
    _, k_star = lq_answer()
    cfg = dataclasses.replace(CFG, batch_size=30, exploration_sd=0.3, early_stopping=False, initial_policy="zero")
    for seed in range(5):
        lr = online_lq(cfg, seed)
        assert lr.policy_updates == 600 // 30
        np.testing.assert_allclose(gain(lr.h), k_star, atol=1e-5)


def test_early_stopping_tests() -> None:
    cfg = CFG
    rng = np.random.default_rng(6)
    assert early_stop(np.full(15, 0.01), False, cfg) == "cost"
    falling = np.linspace(1.0, 0.5, 15) + 0.01 * rng.standard_normal(15)
    assert early_stop(falling, False, cfg) == "slope"
    assert early_stop(falling, True, cfg) is None  # a reset in the batch: no slope test
    assert early_stop(np.linspace(0.5, 1.0, 15), False, cfg) is None
    assert early_stop(0.5 + 0.2 * rng.standard_normal(15), False, cfg) is None


def test_early_stopped_learner_deploys_its_policy_and_reactivates() -> None:
    cfg = dataclasses.replace(CFG, exploration_sd=0.5)
    lr = PICELearner(cfg, PhaseUnits(np.ones(2), np.ones(3)), np.diag([1.0, 0.5, 0.01, 0.01, 0.01]))
    rng = np.random.default_rng(7)
    small = np.array([0.01, 0.0])
    for _ in range(15):
        lr.observe(small, np.zeros(3), 0.0, small)
    assert not lr.active and lr.stop_reason == "cost" and lr.policy_updates == 0
    acts = {tuple(lr.act(np.array([0.3, 0.1]), rng)) for _ in range(3)}
    assert acts == {(0.0, 0.0, 0.0)}  # greedy, no exploration
    big = np.array([0.9, 0.4])
    for _ in range(15):
        lr.observe(big, np.zeros(3), 0.0, big)  # the cost is high and not falling
    assert lr.active and lr.reactivations == 1 and lr.policy_updates == 1


def test_offline_only_learner_never_updates() -> None:
    cfg = dataclasses.replace(CFG, online_training=False)
    lr = PICELearner(cfg, PhaseUnits(np.ones(2), np.ones(3)), initial_matrix(cfg, np.random.default_rng(0)),
                     active=False)
    h0 = lr.h.copy()
    for _ in range(60):
        lr.observe(np.array([0.9, 0.4]), np.zeros(3), 0.0, np.array([0.9, 0.4]))
    assert lr.policy_updates == 0 and np.array_equal(lr.h, h0)


# -- units, protocol, files ---------------------------------------------------------------------------
def test_units_restate_the_papers_scaling() -> None:
    """x_paper = (peak error / 8 deg, duration error as a fraction of the cycle / 0.24);
    theta_e in 0.5 deg (SWF 1 deg), K and B in protocol steps."""
    cfg = PICEConfig()
    scale = np.array([[math.radians(12.0), 0.24]] * 4)
    step = np.array([[2.0, 0.5, math.radians(0.25)]] * 4)
    units = phase_units(cfg, scale, np.full(4, 1.1), 1.1, step)
    np.testing.assert_allclose(units[0].state, [12 / 8, 1.0])
    np.testing.assert_allclose(units[0].action, [1.0, 1.0, 2.0])
    np.testing.assert_allclose(units[2].action, [1.0, 1.0, 4.0])
    lb, ub = units[2].bounds()
    np.testing.assert_allclose(ub, [1.0, 1.0, 0.25])  # |u_protocol| <= 1 as well
    # a duration relative to the phase's own duration (0.2 s) is restated against the cycle
    per_phase = phase_units(cfg, scale, np.full(4, 0.2), 1.0, step)
    np.testing.assert_allclose(per_phase[0].state[1], 0.24 * 0.2 / 1.0 / 0.24)
    # the early-stopping threshold is the cost of the largest tolerated errors
    assert math.isclose(float(cfg.stage_cost(np.array([1.5 / 8, 0.03 / 0.24]), np.zeros(3))[0]), 0.043, abs_tol=5e-4)


def test_shipped_pice_config_is_the_papers_protocol() -> None:
    shipped = load_config(Path(__file__).resolve().parents[2] / "configs" / "tuning" / "pice.toml")
    built = pice_experiment(ExperimentConfig(tuner="pice"))
    assert shipped.protocol == built.protocol and shipped.bounds == built.bounds
    assert shipped.protocol.cycles_per_update == 4 and shipped.protocol.max_cycles == 540
    assert math.isclose(math.degrees(shipped.bounds.safety_peak_rad[0]), 12.0, rel_tol=1e-4)
    assert shipped.settings("pice") == PICEConfig()


def test_policy_files_are_checked(tmp_path: Path) -> None:
    h, _ = lq_answer()
    good = tmp_path / "good.json"
    good.write_text(json.dumps(policy_document(CFG, [h] * 4)))
    assert len(load_policy(str(good), CFG)) == 4
    cases = {
        "other": ({"format": "x"}, "is not a"),
        "three": (policy_document(CFG, [h] * 3), "needs 4 phases"),
        "units": (policy_document(dataclasses.replace(CFG, peak_scale_deg=5.0), [h] * 4), "other units"),
        "indefinite": (policy_document(CFG, [h, h, h, -h]), "not positive semidefinite"),
        "shape": (policy_document(CFG, [np.eye(4)] * 4), "5 x 5"),
    }
    for name, (doc, needle) in cases.items():
        p = tmp_path / f"{name}.json"
        p.write_text(json.dumps(doc))
        with pytest.raises(ValueError, match=needle):
            load_policy(str(p), CFG)


@pytest.mark.parametrize(
    ("field", "value"),
    [("discount", 1.0), ("batch_size", 2), ("evaluation_start", "lsq"), ("initial_policy", "clinician"),
     ("theta_e_unit_deg", (0.5, 0.5, 1.0)), ("exploration_sd", -0.1), ("ball_radius", 0.0),
     ("early_stop_level", 0.2), ("r_s", (1.0, float("nan")))],
)
def test_config_rejects_bad_values(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=field):
        PICEConfig(**{field: value})  # type: ignore[arg-type]


def test_compiled_iteration_is_eq21_with_dykstra() -> None:
    """The (numba-compiled) kernel of eq. (21) equals the iteration written with dykstra()."""
    from kneetune.tuners.pice import _iterate21

    rng = np.random.default_rng(8)
    m = rng.standard_normal((15, 15))
    a = m @ m.T / 15 + 0.1 * rng.standard_normal((15, 15))
    b = rng.standard_normal(15)
    r0 = BASIS.vector(np.eye(5))
    for radius in (100.0, 2.0):
        r = r0.copy()
        for j in range(1, 41):
            r, _ = dykstra(r - (0.3 / j) * (a @ r - b), radius)
        out, steps = _iterate21()(a, b, r0, 0.3, radius, 40, 0.0, *BASIS.arrays())
        assert steps == 41
        np.testing.assert_allclose(out, r, atol=1e-10)
