"""Direct heuristic dynamic programming (dHDP), one phase's learner.

Wu, Yao, Si, Huang, "Robotic knee tracking control to mimic the intact human
knee profile based on actor-critic reinforcement learning", IEEE/CAA JAS 2022
(the dHDP paper), Section II-C and IV-B; after Si and Wang (2001).

* Critic (eq. (13)): ``Q(s, u) = W_c2 phi(W_c1 z)`` with ``z = [s, u]``,
  ``critic_hidden`` (8) hidden units, linear output.
* Actor (eq. (17)): ``u = phi(W_a2 phi(W_a1 s))``, ``actor_hidden`` (6)
  hidden units, bounded outputs (``|u_i| < 1``: the scaled action bound).
* ``phi`` is the bipolar sigmoid ``(1 - e^-v) / (1 + e^-v) = tanh(v / 2)``,
  whose derivative ``(1 - phi^2) / 2`` is the factor that appears in the
  paper's update rules (16) and (20) (the paper calls it a hyperbolic tangent).
* Critic error (eq. (14)): ``e_c = gamma Q(s_k, u_k) - [Q(s_{k-1}, u_{k-1}) -
  U_{k-1}]``; gradient step on ``e_c^2 / 2`` through ``Q(s_k, u_k)``
  (eqs. (15), (16)).
* Actor error (eq. (18)): ``e_a = Q(s_k, u_k)`` (the desired cost-to-go is
  0); gradient step on ``e_a^2 / 2`` back-propagated through the critic into
  the actor (eqs. (19), (20)).
* Learning rates 0.1 (Section IV-B).  Discount ``gamma = 0.95``: the paper's
  Q-function (11) is discounted but the value used is not printed; 0.95 is
  the usual choice for dHDP (Si and Wang) and keeps ``Q`` bounded by
  ``U_max / (1 - gamma) = 20 U_max``.
* Exploration: Gaussian noise on the action with standard deviation
  ``exploration_sd`` (scaled units; the paper's 1 % of the maximum action).
* Adaptive action magnitude (``adaptive_action``, off by default; our rule,
  the papers do not print the authors'): the output is multiplied by a factor
  ``f`` in [0.01, 1] that grows after a cycle whose error fell and shrinks
  otherwise (:attr:`DHDPLearner.factor`); with a protocol step of 10 % of the
  reference value it spans the authors' 0.1 %-10 %.

Each call of :meth:`DHDPLearner.observe` (one gait cycle) performs
``critic_steps`` critic steps then ``actor_steps`` actor steps (1 and 1: "the
actor-critic network was updated every gait cycle").  ``Q(s_{k-1},
u_{k-1})`` is re-evaluated with the current weights.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from kneetune.tuners.base import PerPhaseTuner, Tuner
from kneetune.tuners.policy import POLICY_ARTEFACT, load_policy, policy_document
from kneetune.tuners.registry import BuildContext, TableRow, TunerSpec
from kneetune.validate import check_flag, check_integer, check_number

Array = NDArray[np.float64]


def bipolar(v: Array) -> Array:
    """``(1 - e^-v) / (1 + e^-v)``; derivative ``(1 - phi^2) / 2``."""
    return np.tanh(0.5 * v)


#: activation -> (input scale a of phi = tanh(a v), so that phi' = a (1 - phi^2))
ACTIVATIONS = {"bipolar": 0.5, "tanh": 1.0}
STATE_UNITS = ("scaled", "paper")


@dataclass(frozen=True)
class DHDPConfig:
    """Settings of one dHDP learner (dHDP paper, Section IV-B)."""

    critic_hidden: int = 8
    """Hidden units of the critic (bipolar sigmoid), linear output."""
    actor_hidden: int = 6
    """Hidden units of the actor (bipolar sigmoid), bipolar-sigmoid outputs."""
    critic_lr: float = 0.1
    """Critic learning rate l_c of eq. (16)."""
    actor_lr: float = 0.1
    """Actor learning rate l_a of eq. (20)."""
    discount: float = 0.95
    """Discount gamma of eqs. (11), (14)."""
    critic_steps: int = 1
    """Critic gradient steps per gait cycle."""
    actor_steps: int = 1
    """Actor gradient steps per gait cycle."""
    init_weight: float = 0.5
    """Initial weights uniform in [-init_weight, init_weight]."""
    exploration_sd: float = 0.01
    """Gaussian exploration noise on the action (scaled units)."""
    adaptive_action: bool = False
    """Multiply the action by a factor f in [action_factor_min, 1] adapted per
    phase (:meth:`DHDPLearner.factor`): our rule for the authors' adaptive
    action magnitude, "starting at 10 %, adapted between 0.1 % and 10 %" of the
    target impedance (the papers do not print the rule).  Run it with a
    protocol step of 10 % of the reference value, so that f spans 0.1 %-10 %."""
    action_factor_min: float = 0.01
    """Smallest factor f (0.01: 0.1 % of the value with a 10 % step)."""
    action_factor_up: float = 1.1
    """f <- min(1, f * up) after a cycle in which the squared state error fell."""
    action_factor_down: float = 0.9
    """f <- max(action_factor_min, f * down) after a cycle in which it did not."""
    policy_file: str | None = None
    """A trained policy to start from: a trial's ``_policy.json`` artefact (the four phases'
    actor weights, the dHDP paper's testing stage: "applied those control policies (i.e.,
    the actor network weights) as initial controller parameter settings"); None: random."""
    policy_critic: bool = False
    """With ``policy_file``: also start from its critic weights (the paper keeps only the actor)."""
    state_units: str = "scaled"
    """What the networks see as the state: ``scaled`` (the protocol's error / safety bound, the
    authors' programs) or ``paper`` (eq. (5)'s printed units: peak error in degrees, duration
    error in seconds of the target's gait cycle); the stage cost is the problem's either way."""
    activation: str = "bipolar"
    """Hidden and output units: ``bipolar`` (``tanh(v / 2)``, whose derivative ``(1 - phi^2) / 2``
    is the factor printed in eqs. (16) and (20)) or ``tanh`` (``tanh(v)``, the paper's words
    "hyperbolic tangent", with its own derivative ``1 - phi^2``): the paper's two readings."""

    def __post_init__(self) -> None:
        for name in ("critic_hidden", "actor_hidden"):
            check_integer(f"dHDP {name}", getattr(self, name), 1, 1000)
        for name in ("critic_steps", "actor_steps"):
            check_integer(f"dHDP {name}", getattr(self, name), 0, 1000)
        for name in ("critic_lr", "actor_lr"):
            check_number(f"dHDP {name}", getattr(self, name), 0.0, 1.0, low_open=True)
        check_number("dHDP discount", self.discount, 0.0, 1.0, low_open=True)
        # the bipolar sigmoids saturate beyond a few units; the scaled action is bounded by 1
        check_number("dHDP init_weight", self.init_weight, 0.0, 10.0, low_open=True)
        check_number("dHDP exploration_sd", self.exploration_sd, 0.0, 1.0)
        check_flag("dHDP adaptive_action", self.adaptive_action)
        check_number("dHDP action_factor_min", self.action_factor_min, 0.0, 1.0, low_open=True)
        check_number("dHDP action_factor_up", self.action_factor_up, 1.0, 100.0)
        check_number("dHDP action_factor_down", self.action_factor_down, 0.0, 1.0, low_open=True)
        check_flag("dHDP policy_critic", self.policy_critic)
        if self.state_units not in STATE_UNITS:
            raise ValueError(f"dHDP state_units {self.state_units!r} is not one of {', '.join(STATE_UNITS)}")
        if self.activation not in ACTIVATIONS:
            raise ValueError(f"dHDP activation {self.activation!r} is not one of {', '.join(ACTIVATIONS)}")
        if self.policy_file is not None and (not isinstance(self.policy_file, str) or not self.policy_file.strip()):
            raise ValueError(f"dHDP policy_file = {self.policy_file!r} must be a file name")


class DHDPLearner:
    """One phase's dHDP actor-critic."""

    def __init__(self, config: DHDPConfig, rng: np.random.Generator, *, n_state: int = 2, n_action: int = 3,
                 state_factor: Array | None = None) -> None:
        self.config = config
        self.n_state, self.n_action = n_state, n_action
        w = config.init_weight
        nz = n_state + n_action
        self.Wc1 = rng.uniform(-w, w, (config.critic_hidden, nz))
        self.Wc2 = rng.uniform(-w, w, config.critic_hidden)
        self.Wa1 = rng.uniform(-w, w, (config.actor_hidden, n_state))
        self.Wa2 = rng.uniform(-w, w, (n_action, config.actor_hidden))
        self.n_updates = 0
        self._factor = 1.0
        self._acted_factor = 1.0  #: the factor of the last action returned by act
        self.last_critic_error = math.nan
        self.last_actor_error = math.nan
        self._a = ACTIVATIONS[config.activation]  #: phi(v) = tanh(a v), phi' = a (1 - phi^2)
        #: the networks' state = the protocol's scaled state times this (None: as given)
        self._state_factor = None if state_factor is None else np.asarray(state_factor, dtype=float)

    def _input(self, state: Array) -> Array:
        s = np.asarray(state, dtype=float)
        return s if self._state_factor is None else np.asarray(s * self._state_factor, dtype=float)

    # -- networks ----------------------------------------------------------
    def actor(self, s: Array) -> tuple[Array, Array]:
        """``(u, phi_a)`` of eq. (17)."""
        phi_a = np.tanh(self._a * (self.Wa1 @ s))
        return np.tanh(self._a * (self.Wa2 @ phi_a)), phi_a

    def critic(self, s: Array, u: Array) -> tuple[float, Array, Array]:
        """``(Q, phi_c, z)`` of eq. (13)."""
        z = np.concatenate([s, u])
        phi_c = np.tanh(self._a * (self.Wc1 @ z))
        return float(self.Wc2 @ phi_c), phi_c, z

    def act(self, state: Array, rng: np.random.Generator) -> Array:
        u, _ = self.actor(self._input(state))
        if self.config.exploration_sd > 0:
            u = u + self.config.exploration_sd * rng.standard_normal(self.n_action)
        self._acted_factor = self.factor
        return np.asarray(self.factor * u, dtype=float)

    @property
    def factor(self) -> float:
        """The factor f on the actor's output (always 1 unless ``adaptive_action``).

        Our rule for the authors' adaptive action magnitude: f starts at 1 (a 10 %
        step); after each observed cycle it grows by ``action_factor_up`` if the
        squared scaled error |x|^2 (the stage cost's state part with R = I) fell
        over that cycle, and shrinks by ``action_factor_down`` if not, within
        [``action_factor_min``, 1] (a "bold driver" step-size rule).  Steps stay
        large while the error keeps falling and become small where it stops
        falling: near the target, or while the policy is wrong.
        """
        return self._factor

    # -- learning ----------------------------------------------------------
    def observe(self, state: Array, action: Array, cost: float, next_state: Array) -> None:
        cfg = self.config
        s_prev = self._input(state)
        # the critic sees actions in the actor's units (before the factor f)
        u_prev = np.asarray(action, dtype=float) / self._acted_factor
        s = self._input(next_state)
        if cfg.adaptive_action:
            x, x_prev = np.asarray(next_state, dtype=float), np.asarray(state, dtype=float)  # scaled
            if float(x @ x) < float(x_prev @ x_prev):
                self._factor = min(1.0, self._factor * cfg.action_factor_up)
            else:
                self._factor = max(cfg.action_factor_min, self._factor * cfg.action_factor_down)
        g = cfg.discount
        for _ in range(cfg.critic_steps):
            u, _ = self.actor(s)
            q, phi_c, z = self.critic(s, u)
            q_prev, _, _ = self.critic(s_prev, u_prev)
            e_c = g * q - (q_prev - cost)  # dHDP eq. (14)
            # dHDP eq. (16)
            d_hidden = self.Wc2 * self._a * (1.0 - phi_c**2)
            dWc2 = -cfg.critic_lr * g * e_c * phi_c
            dWc1 = -cfg.critic_lr * g * e_c * np.outer(d_hidden, z)
            self.Wc2 = self.Wc2 + dWc2  # eq. (15)
            self.Wc1 = self.Wc1 + dWc1
            self.last_critic_error = e_c
        for _ in range(cfg.actor_steps):
            u, phi_a = self.actor(s)
            q, phi_c, _ = self.critic(s, u)
            e_a = q  # dHDP eq. (18)
            wcu = self.Wc1[:, self.n_state :]
            dq_du = (self.Wc2 * self._a * (1.0 - phi_c**2)) @ wcu  # [W_c2 (1 - phi_c^2)/2 W_cu]
            back = dq_du * self._a * (1.0 - u**2)  # through the output unit
            dWa2 = -cfg.actor_lr * e_a * np.outer(back, phi_a)  # dHDP eq. (20)
            dWa1 = -cfg.actor_lr * e_a * np.outer((self.Wa2.T @ back) * self._a * (1.0 - phi_a**2), s)
            self.Wa2 = self.Wa2 + dWa2  # eq. (19)
            self.Wa1 = self.Wa1 + dWa1
            self.last_actor_error = e_a
        self.n_updates += 1

    def notify_reset(self) -> None:
        """Weights are kept across resets (dHDP paper, Table I)."""

    def policy(self) -> dict[str, Any]:
        """The learnt weights (JSON-able): actor ``Wa1``, ``Wa2``, critic ``Wc1``, ``Wc2``."""
        return {"Wa1": self.Wa1.tolist(), "Wa2": self.Wa2.tolist(), "Wc1": self.Wc1.tolist(),
                "Wc2": self.Wc2.tolist(), "action_factor": self._factor}

    def restore(self, policy: dict[str, Any], *, critic: bool = False) -> None:
        """Start from saved weights (:meth:`policy`): the actor's, and the critic's if ``critic``."""
        names = ("Wa1", "Wa2", "Wc1", "Wc2") if critic else ("Wa1", "Wa2")
        for name in names:
            old = getattr(self, name)
            try:
                new = np.asarray(policy[name], dtype=float)
            except (KeyError, TypeError, ValueError) as exc:
                raise ValueError(f"dHDP policy needs {name} ({exc})") from None
            if new.shape != old.shape or not np.all(np.isfinite(new)):
                raise ValueError(f"dHDP policy {name} has shape {new.shape}, this learner needs {old.shape}")
            setattr(self, name, new)

    def stats(self) -> dict[str, Any]:
        return {
            "updates": self.n_updates,
            "critic_error": self.last_critic_error,
            "actor_error": self.last_actor_error,
            "action_factor": self._factor,
        }


# -- registry ----------------------------------------------------------------
def build(config: DHDPConfig, ctx: BuildContext) -> PerPhaseTuner:
    """Four dHDP actor-critics (one per phase), each from its own initialisation stream;
    with ``policy_file``, started from its trained weights."""
    rngs = [np.random.default_rng(s) for s in ctx.rng.bit_generator.seed_seq.spawn(4)]  # type: ignore[attr-defined]
    factors: list[Array | None] = [None] * 4
    if config.state_units == "paper":
        problem = ctx.problem
        scale = problem.state_scale()  # (4, 2): rad, fraction of duration_divisor()
        seconds = problem.duration_divisor()
        factors = [np.array([math.degrees(scale[m, 0]), scale[m, 1] * seconds[m]]) for m in range(4)]
    learners = [DHDPLearner(config, rngs[m], state_factor=factors[m]) for m in range(4)]
    if config.policy_file:
        key = f"dhdp-policy:{config.policy_file}"
        if key not in ctx.cache:
            ctx.cache[key] = load_policy(config.policy_file, "dhdp")
        for lr, pol in zip(learners, ctx.cache[key], strict=True):
            lr.restore(pol, critic=config.policy_critic)
    return PerPhaseTuner("dhdp", learners)


def check_inputs(config: DHDPConfig) -> None:
    """Before any work: the policy file, if the config names one, holds four dHDP phases of this shape."""
    if config.policy_file:
        probe = DHDPLearner(config, np.random.default_rng(0))
        for pol in load_policy(config.policy_file, "dhdp"):
            probe.restore(pol, critic=config.policy_critic)


def artefacts(tuner: Tuner) -> dict[str, Any]:
    """``policy``: the four phases' weights (a ``policy_file`` for a later trial)."""
    learners = [lr for lr in getattr(tuner, "learners", ()) if isinstance(lr, DHDPLearner)]
    if len(learners) != 4:
        return {}
    return {POLICY_ARTEFACT: policy_document("dhdp", [lr.policy() for lr in learners])}


def adaptive_action_row(c: Any) -> Any:
    """The FPI paper's Table III row of dHDP with the authors' adaptive action magnitude (an experiment
    config -> config): a 10 % step scaled by f in [0.01, 1]."""
    c = c.with_settings("dhdp", dataclasses.replace(c.settings("dhdp"), adaptive_action=True))
    return dataclasses.replace(c, step=dataclasses.replace(c.step, basis="reference", fraction=0.10))


SPEC = TunerSpec(
    name="dhdp",
    summary="direct heuristic dynamic programming actor-critic (Wu et al., JAS 2022; Wen et al. 2017)",
    config_type=DHDPConfig,
    build=build,
    artefacts=artefacts,
    check_inputs=check_inputs,
    r_x=(1.0, 1.0),
    r_u=(0.1, 0.1, 0.1),
    bench=(("dhdp", lambda c: c),),
    tables=("fpi-table3",),
    table_rows=(TableRow("fpi-table3", "dhdp-none-adaptive", "none", "dhdp (adaptive action)", adaptive_action_row),),
)
