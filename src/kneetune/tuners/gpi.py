"""Generalized policy iteration (GPI), one phase's learner (a baseline of FPI Table III).

Liu, Wei, Yan, "Generalized policy iteration adaptive dynamic programming for
discrete-time nonlinear systems", IEEE Trans. SMC: Systems 2015 (FPI paper ref.
[69]); facts in docs/protocol-facts.md.

Iteration i, on the states ``x_k`` of the last ``N`` transitions (the original's
``p`` sample states; the FPI paper: N up to 40 gait cycles):

* policy improvement: ``v_i(x) = argmin_u [U(x, u) + gamma V_{i-1}(F(x, u))]``,
  the actor trained on the batch states (Rprop on the mean of that bracket,
  back-propagated through the frozen critic and the model);
* value update: ``V_{i,0}(x) = U(x, v_i(x)) + gamma V_{i-1}(F(x, v_i(x)))``, then
  ``V_{i,j+1}(x) = U(x, v_i(x)) + gamma V_{i,j}(F(x, v_i(x)))`` for ``j = 0 ..
  N_i - 1``; ``V_i = V_{i,N_i}`` (``N_i + 1`` critic fits; ``N_i = 0`` is value
  iteration, ``N_i -> infinity`` policy iteration).  The first iteration keeps
  the initial actor ``v_0`` and computes its value.

Networks (FPI paper, Section V-C): critic ``V(x)`` 2-8-1 (linear output), actor
2-8-3 (bipolar outputs: ``|u| < 1``), bipolar-sigmoid hidden units with biases.

**Transition model.** A V-critic cannot improve a policy without ``F(x, u)``.
Here ``F`` is an affine least-squares fit ``x' = Theta' [x; u; 1]`` on the phase's
last ``model_samples`` transitions (default: the ``N`` of the batch itself, "a
local linear fit on the N samples"), refitted at every iteration; the actor's
gradient uses its input matrix.  Not a model network: the per-phase map is close
to linear near the target and 40 samples determine 12 coefficients, where a
network would need far more.

Deviations, documented: a discount ``gamma = 0.95`` (the original is undiscounted
from an admissible v0; on the walker's integrator-like phases a random initial
actor is rarely admissible and its undiscounted value diverges), and Gaussian
exploration ``exploration_sd`` on the action (the walker is deterministic).
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from kneetune.tuners.base import PerPhaseTuner
from kneetune.tuners.networks import (
    MLP,
    RPROP_STEP0,
    RPROP_STEP_MAX,
    RPROP_STEP_MIN,
    check_implementation,
    compiled_kernels,
    fit,
    rprop,
)
from kneetune.tuners.registry import BuildContext, TunerSpec

Array = NDArray[np.float64]


@dataclass(frozen=True)
class GPIConfig:
    """Settings of one GPI learner (FPI paper Section V-C; original Liu et al. 2015)."""

    batch_size: int = 40
    """N (the original's p): transitions per iteration, then discarded."""
    value_updates: int = 5
    """N_i: value updates per iteration after V_{i,0} (0: value iteration)."""
    critic_hidden: int = 8
    actor_hidden: int = 8
    discount: float = 0.95
    """gamma (the original: 1 from an admissible v0)."""
    exploration_sd: float = 0.2
    """Gaussian exploration on the scaled action (FPI's 1 % of the impedance)."""
    critic_epochs: int = 200
    """Rprop epochs per critic fit (warm-started from the previous critic)."""
    actor_epochs: int = 200
    """Rprop epochs per policy improvement."""
    model_samples: int = 40
    """Transitions of the affine model fit (the last ones of the phase)."""
    model_ridge: float = 1e-6
    """Ridge of the model's least squares, relative to the regressor's scale."""
    init_weight: float = 0.5
    """Initial weights uniform in [-init_weight, init_weight]."""
    networks: str = "compiled"
    """Training implementation (``networks.IMPLEMENTATIONS``): "compiled" (numba kernels; the NumPy
    reference when numba is unavailable) or "numpy" (the reference).  Equal to rounding, not bitwise."""

    def __post_init__(self) -> None:
        check_implementation("GPI networks", self.networks)
        for name in ("batch_size", "critic_hidden", "actor_hidden", "critic_epochs", "actor_epochs",
                     "model_samples"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= 100_000:
                raise ValueError(f"GPI {name} = {v!r} must be an integer in [1, 100000]")
        if isinstance(self.value_updates, bool) or not isinstance(self.value_updates, int) or \
                not 0 <= self.value_updates <= 1000:
            raise ValueError(f"GPI value_updates = {self.value_updates!r} must be an integer in [0, 1000]")
        if self.batch_size < 7:
            raise ValueError(f"GPI batch_size = {self.batch_size} must be >= 7 (the affine model has 6 rows)")
        if not 0.0 < self.discount <= 1.0:
            raise ValueError(f"GPI discount = {self.discount} must be in (0, 1]")
        for name in ("exploration_sd", "model_ridge"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"GPI {name} = {v} must be >= 0")
        if not (math.isfinite(self.init_weight) and self.init_weight > 0):
            raise ValueError(f"GPI init_weight = {self.init_weight} must be > 0")

    def label(self) -> str:
        return f"gpi-N{self.batch_size}-Ni{self.value_updates}"


def fit_affine_model(x: Array, u: Array, xn: Array, ridge: float) -> Array:
    """Theta (n_x + n_u + 1, n_x) of ``x' = Theta' [x; u; 1]`` by ridge least squares."""
    z = np.hstack([x, u, np.ones((len(x), 1))])
    scale = float(np.mean(z * z)) if z.size else 1.0
    lhs = z.T @ z + ridge * max(scale, 1e-12) * len(z) * np.eye(z.shape[1])
    return np.asarray(np.linalg.solve(lhs, z.T @ xn), dtype=float)


def improvement_objective(actor: MLP, critic: MLP, x: Array, theta: Array, r_x: Array, r_u: Array,
                          discount: float) -> Callable[[Array], tuple[float, Array]]:
    """The policy improvement's objective ``mean[U(x, a(x)) + gamma V(F(x, a(x)))]`` over the batch
    states ``x`` and its gradient in the actor's weights, through the frozen critic and the affine
    model ``theta`` (the NumPy reference; sets the actor's weights as it goes)."""
    n, n_x = x.shape
    n_u = len(r_u)
    b_in = theta[n_x:n_x + n_u]  # dF/du' (n_u, n_x)

    def loss_grad(p: Array) -> tuple[float, Array]:
        actor.set_params(p)
        u, cache = actor.forward(x)
        xn = np.hstack([x, u, np.ones((n, 1))]) @ theta
        v, vcache = critic.forward(xn)
        _, dv_dxn = critic.backward(vcache, np.ones((n, 1)))
        loss = float(np.mean((x * x) @ r_x + (u * u) @ r_u + discount * v[:, 0]))
        du = (2.0 * u * r_u + discount * dv_dxn @ b_in.T) / n
        g, _ = actor.backward(cache, du)
        return loss, g

    return loss_grad


class GPILearner:
    """One phase's GPI (implements :class:`~kneetune.tuners.base.PhaseTuner`)."""

    def __init__(self, config: GPIConfig, rng: np.random.Generator, r_x: Array, r_u: Array,
                 n_state: int = 2, n_action: int = 3) -> None:
        self.config = config
        self.r_x, self.r_u = np.array(r_x, dtype=float), np.array(r_u, dtype=float)  # contiguous (kernels)
        self.n_state, self.n_action = n_state, n_action
        self.critic = MLP(n_state, config.critic_hidden, 1, rng, init=config.init_weight)
        self.actor = MLP(n_state, config.actor_hidden, n_action, rng, init=config.init_weight, output="bipolar")
        self.iteration = 0
        self.value_fits = 0
        self.last_value_error = math.nan
        self._batch: list[tuple[Array, Array, Array]] = []
        self._model: deque[tuple[Array, Array, Array]] = deque(maxlen=config.model_samples)
        self.theta: Array | None = None

    def cost(self, x: Array, u: Array) -> Array:
        return np.asarray((x * x) @ self.r_x + (u * u) @ self.r_u, dtype=float)

    def policy(self, x: Array) -> Array:
        return self.actor(np.atleast_2d(x))

    def act(self, state: Array, rng: np.random.Generator) -> Array:
        u = self.policy(np.asarray(state, dtype=float))[0]
        if self.config.exploration_sd > 0:
            u = u + self.config.exploration_sd * rng.standard_normal(self.n_action)
        return np.asarray(u, dtype=float)

    def observe(self, state: Array, action: Array, cost: float, next_state: Array) -> None:
        del cost  # U(x, v(x)) is needed at actions not taken: computed from R_x, R_u
        item = (np.asarray(state, dtype=float), np.asarray(action, dtype=float), np.asarray(next_state, dtype=float))
        self._batch.append(item)
        self._model.append(item)
        if len(self._batch) >= self.config.batch_size:
            self._iterate()
            self._batch = []

    def notify_reset(self) -> None:
        """Transitions are stored individually: nothing to do."""

    def model(self, x: Array, u: Array) -> Array:
        """The affine model's next states (after the first iteration's fit)."""
        if self.theta is None:
            raise RuntimeError("GPI has no transition model before its first iteration")
        return np.asarray(np.hstack([x, u, np.ones((len(x), 1))]) @ self.theta, dtype=float)

    def _iterate(self) -> None:
        cfg = self.config
        x = np.array([b[0] for b in self._batch])
        mx, mu, mxn = (np.array([m[k] for m in self._model]) for k in range(3))
        self.theta = fit_affine_model(mx, mu, mxn, cfg.model_ridge)
        if self.iteration > 0:
            self._improve(x)
        u = self.policy(x)
        xn = self.model(x, u)
        c = self.cost(x, u)
        for _ in range(cfg.value_updates + 1):  # V_{i,0} .. V_{i,N_i}
            target = c + cfg.discount * self.critic(xn)[:, 0]
            self.last_value_error = fit(self.critic, x, target[:, None], epochs=cfg.critic_epochs,
                                        implementation=cfg.networks)
            self.value_fits += 1
        self.iteration += 1

    def _improve(self, x: Array) -> None:
        """Actor <- argmin mean[U(x, a(x)) + gamma V(F(x, a(x)))] over the batch states."""
        cfg = self.config
        if self.theta is None:
            raise RuntimeError("GPI has no transition model before its first iteration")
        k = compiled_kernels(cfg.networks)
        if k is not None:
            p = k.gpi_improve(self.actor.params(), self.actor.shape[1], self.critic.params(), self.critic.shape[1],
                              np.ascontiguousarray(x), np.ascontiguousarray(self.theta), self.r_x, self.r_u,
                              cfg.discount, cfg.actor_epochs, RPROP_STEP0, RPROP_STEP_MIN, RPROP_STEP_MAX)
        else:
            loss_grad = improvement_objective(self.actor, self.critic, x, self.theta, self.r_x, self.r_u,
                                              cfg.discount)
            p, _, _ = rprop(self.actor.params(), loss_grad, epochs=cfg.actor_epochs)
        self.actor.set_params(np.asarray(p, dtype=float))

    def stats(self) -> dict[str, Any]:
        return {"iterations": self.iteration, "value_fits": self.value_fits, "value_error": self.last_value_error}


def build(config: GPIConfig, ctx: BuildContext) -> PerPhaseTuner:
    """Four GPI learners with the problem's stage cost, each from its own initialisation stream."""
    rngs = [np.random.default_rng(s) for s in ctx.rng.bit_generator.seed_seq.spawn(4)]  # type: ignore[attr-defined]
    sc = ctx.problem.stage_cost
    return PerPhaseTuner(config.label(), [GPILearner(config, rngs[m], np.asarray(sc.r_x), np.asarray(sc.r_u))
                                          for m in range(4)])


SPEC = TunerSpec(
    name="gpi",
    summary="generalized policy iteration ADP (Liu, Wei, Yan 2015), V-critic and actor networks, affine model",
    config_type=GPIConfig,
    build=build,
    r_x=(1.0, 1.0),
    r_u=(0.1, 0.2, 0.1),
    bench=(("gpi", lambda c: c), ("gpi-numpy", lambda c: dataclasses.replace(c, networks="numpy"))),
    tables=("fpi-table3",),
)
