"""Neural fitted Q iteration with continuous actions (NFQCA), one phase's learner (FPI Table III).

Hafner and Riedmiller, "Reinforcement learning in feedback control", Machine
Learning 84, 2011 (FPI paper ref. [70]); facts in
docs/protocol-facts.md.  The batch counterpart of dHDP.

Pattern set D: the phase's last ``pattern_size`` transitions (s, a, c, s')
(the FPI paper: #D at most 40 gait cycles).  Every ``update_every`` gait cycles,
``iterations`` NFQCA iterations k on D:

* critic patterns ``P_k = {((s, a), c + gamma Q_k(s', pi_k(s')))}`` (``Q_0 = 0``); the critic
  ``Q_{k+1}`` is fitted to them by batch Rprop, from new random weights
  (``reset_critic``, as in the original) until ``critic_epochs``;
* actor: minimise the mean over s in D of ``Q_{k+1}(s, pi_w(s))`` by
  back-propagating through the frozen critic into the actor's weights (Rprop).

Networks (FPI paper Section V-C): critic 5-8-1, actor 2-8-3 (bipolar outputs:
``|u| < 1``), bipolar-sigmoid hidden units with biases.  As in the original the
critic's output is a logistic unit on costs scaled into (0, 1): ``Q = Q_max
sigma(.)`` with ``Q_max = U_max / (1 - gamma)``, ``U_max`` the stage cost at the
corner of the safety box with the largest action.  Gaussian exploration
``exploration_sd`` on the action (not in the original's batch setting; the
walker is deterministic).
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
class NFQCAConfig:
    """Settings of one NFQCA learner (FPI paper Section V-C; original Hafner and Riedmiller 2011)."""

    pattern_size: int = 40
    """#D: the last transitions in the pattern set."""
    update_every: int = 10
    """Gait cycles between NFQCA updates (the first once D holds this many)."""
    iterations: int = 1
    """NFQCA iterations k per update."""
    critic_hidden: int = 8
    actor_hidden: int = 8
    discount: float = 0.95
    """gamma."""
    critic_epochs: int = 300
    """Rprop epochs of each critic fit."""
    actor_epochs: int = 100
    """Rprop epochs of each actor update."""
    reset_critic: bool = True
    """Fit each Q_{k+1} from new random weights (the original); False: warm start."""
    exploration_sd: float = 0.2
    """Gaussian exploration on the scaled action (FPI's 1 % of the impedance)."""
    init_weight: float = 0.5
    """Initial weights uniform in [-init_weight, init_weight]."""
    networks: str = "compiled"
    """Training implementation (``networks.IMPLEMENTATIONS``): "compiled" (numba kernels; the NumPy
    reference when numba is unavailable) or "numpy" (the reference).  Equal to rounding, not bitwise."""

    def __post_init__(self) -> None:
        check_implementation("NFQCA networks", self.networks)
        for name in ("pattern_size", "update_every", "iterations", "critic_hidden", "actor_hidden",
                     "critic_epochs", "actor_epochs"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= 100_000:
                raise ValueError(f"NFQCA {name} = {v!r} must be an integer in [1, 100000]")
        if self.update_every > self.pattern_size:
            raise ValueError(f"NFQCA update_every = {self.update_every} exceeds pattern_size = {self.pattern_size}")
        if not 0.0 < self.discount < 1.0:
            raise ValueError(f"NFQCA discount = {self.discount} must be in (0, 1)")
        if not (math.isfinite(self.exploration_sd) and self.exploration_sd >= 0):
            raise ValueError(f"NFQCA exploration_sd = {self.exploration_sd} must be >= 0")
        if not (math.isfinite(self.init_weight) and self.init_weight > 0):
            raise ValueError(f"NFQCA init_weight = {self.init_weight} must be > 0")

    def label(self) -> str:
        return f"nfqca-D{self.pattern_size}"


def actor_objective(actor: MLP, critic: MLP, s: Array) -> Callable[[Array], tuple[float, Array]]:
    """The actor's objective ``mean_s Q(s, pi_w(s))`` (critic scale) and its gradient in the actor's
    weights through the frozen critic (the NumPy reference; sets the actor's weights as it goes)."""
    n, n_s = s.shape

    def loss_grad(p: Array) -> tuple[float, Array]:
        actor.set_params(p)
        u, cache = actor.forward(s)
        qv, qcache = critic.forward(np.hstack([s, u]))
        _, dz = critic.backward(qcache, np.full((n, 1), 1.0 / n))
        g, _ = actor.backward(cache, dz[:, n_s:])
        return float(np.mean(qv)), g

    return loss_grad


class NFQCALearner:
    """One phase's NFQCA (implements :class:`~kneetune.tuners.base.PhaseTuner`)."""

    def __init__(self, config: NFQCAConfig, rng: np.random.Generator, u_max: float,
                 n_state: int = 2, n_action: int = 3) -> None:
        self.config = config
        self.rng = rng
        self.n_state, self.n_action = n_state, n_action
        self.q_max = u_max / (1.0 - config.discount)
        self.critic = MLP(n_state + n_action, config.critic_hidden, 1, rng, init=config.init_weight,
                          output="logistic")
        self.actor = MLP(n_state, config.actor_hidden, n_action, rng, init=config.init_weight, output="bipolar")
        self.pattern: deque[tuple[Array, Array, float, Array]] = deque(maxlen=config.pattern_size)
        self.updates = 0
        self.last_critic_error = math.nan
        self._since = 0

    def q(self, s: Array, a: Array) -> Array:
        """Q(s, a) in cost units."""
        return np.asarray(self.q_max * self.critic(np.hstack([s, a]))[:, 0], dtype=float)

    def act(self, state: Array, rng: np.random.Generator) -> Array:
        u = self.actor(np.asarray(state, dtype=float)[None, :])[0]
        if self.config.exploration_sd > 0:
            u = u + self.config.exploration_sd * rng.standard_normal(self.n_action)
        return np.asarray(u, dtype=float)

    def observe(self, state: Array, action: Array, cost: float, next_state: Array) -> None:
        self.pattern.append((np.asarray(state, dtype=float), np.asarray(action, dtype=float), float(cost),
                             np.asarray(next_state, dtype=float)))
        self._since += 1
        if self._since >= self.config.update_every:
            self._since = 0
            for _ in range(self.config.iterations):
                self._iterate()

    def notify_reset(self) -> None:
        """Transitions are stored individually: nothing to do."""

    def _iterate(self) -> None:
        cfg = self.config
        s = np.array([p[0] for p in self.pattern])
        a = np.array([p[1] for p in self.pattern])
        c = np.array([p[2] for p in self.pattern])
        sn = np.array([p[3] for p in self.pattern])
        # the pattern set P_k (Q_0 = 0: the first targets are the stage costs)
        target = c + cfg.discount * self.q(sn, self.actor(sn)) if self.updates else c.copy()
        y = np.clip(target / self.q_max, 1e-4, 1.0 - 1e-4)
        if cfg.reset_critic:
            self.critic.reset(self.rng)
        self.last_critic_error = fit(self.critic, np.hstack([s, a]), y[:, None], epochs=cfg.critic_epochs,
                                     implementation=cfg.networks)
        k = compiled_kernels(cfg.networks)
        if k is not None:
            p = k.nfqca_actor(self.actor.params(), self.actor.shape[1], self.n_action, self.critic.params(),
                              self.critic.shape[1], np.ascontiguousarray(s), cfg.actor_epochs, RPROP_STEP0,
                              RPROP_STEP_MIN, RPROP_STEP_MAX)
        else:
            p, _, _ = rprop(self.actor.params(), actor_objective(self.actor, self.critic, s), epochs=cfg.actor_epochs)
        self.actor.set_params(np.asarray(p, dtype=float))
        self.updates += 1

    def stats(self) -> dict[str, Any]:
        return {"updates": self.updates, "critic_error": self.last_critic_error}


def build(config: NFQCAConfig, ctx: BuildContext) -> PerPhaseTuner:
    """Four NFQCA learners; Q_max from the problem's stage cost at the safety-box corner."""
    rngs = [np.random.default_rng(s) for s in ctx.rng.bit_generator.seed_seq.spawn(4)]  # type: ignore[attr-defined]
    sc = ctx.problem.stage_cost
    u_max = float(sum(sc.r_x) + sum(sc.r_u))
    return PerPhaseTuner(config.label(), [NFQCALearner(config, rngs[m], u_max) for m in range(4)])


SPEC = TunerSpec(
    name="nfqca",
    summary="neural fitted Q iteration with continuous actions (Hafner & Riedmiller 2011), batch actor-critic",
    config_type=NFQCAConfig,
    build=build,
    r_x=(1.0, 1.0),
    r_u=(0.1, 0.2, 0.1),
    bench=(("nfqca", lambda c: c), ("nfqca-numpy", lambda c: dataclasses.replace(c, networks="numpy"))),
    tables=("fpi-table3",),
)
