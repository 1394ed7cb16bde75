"""Flexible policy iteration (FPI), one phase's learner.

Gao, Si, Wen, Li, Huang, "Reinforcement learning control of robotic knee with
human-in-the-loop by flexible policy iteration", IEEE TNNLS 2021 (the FPI
paper).  Every setting of its Table I is a field of :class:`FPIConfig`:

* Setting 1, batch size: fixed ``N_b`` or adaptive (``N_b <- N_b + 5`` when
  a new policy does not lower the stage cost, from ``batch_size`` up to
  ``batch_size_max``);
* Setting 2, data: batch mode (``N <- N_b`` samples all collected under the
  policy being evaluated, then discarded) or incremental mode (``N <- N + 1``:
  every new sample joins the buffer DS of at most ``buffer_max`` samples and
  the policy is re-evaluated at every sample, once ``batch_size`` are there);
* Setting 3, prioritisation: sample weights ``lambda = 1`` or from the rank of
  the TD error (eqs. (19), (20), (25));
* Setting 4, supplemental value: ``alpha_i = 0`` or ``alpha_i = 0.9^i`` with a
  value ``V(x) = min_u Q_f(x, u)`` saved from an earlier trial (eqs. (15)-(18)).

Policy evaluation solves ``W' [phi(x_k, u_k) - gamma phi(x_{k+1}, h(x_{k+1}))]
= U(x_k, u_k) + alpha_i V(x_k)`` (eqs. (23), (17)) by weighted least squares
with a Moore-Penrose pseudo-inverse (eq. (26)) when the regressor has full
column rank (Condition 1); otherwise the learner keeps collecting.
``h(x_{k+1})`` is the linear policy without the action clip.

Basis (Section V-A): the paper prints 15 terms, ``x1^2, x1 x2, x1 u1..u3,
x2^2, x2 u1..u3, u1^2, u2^2, u3^2, x1^2 u2, x1^2 u1, x1^2 u2``: the list is
garbled (``x1^2 u2`` twice, no ``u_i u_j``).  We read it as the full
quadratic form in ``z = (x1, x2, u1, u2, u3)``, whose 15 products are as many
terms: the ``x1^2 u_i`` are then the garbled ``u1 u2, u1 u3, u2 u3``.  That is
the default (``q_basis = "quadratic"``); for a linear-quadratic problem the
Q-function lies exactly in its span, and without the ``u_i u_j`` the policy
improvement cannot represent a coupled ``B' P B``.  ``knee15`` keeps the list
as printed (the repeated term read as ``x1^2 u3``).

Policy improvement: the linear-in-parameter policy ``h(x) = K' sigma(x)``
(eq. (28)) minimises the mean of ``Q(x_k, K' sigma(x_k))`` over the evaluation
samples.  Because every basis in :mod:`kneetune.tuners.basis` is quadratic in
``u`` with a constant Hessian ``H``, that mean is quadratic in ``K``: by
default (``policy_steps = None``) its minimiser is taken, the limit of the
gradient steps of eq. (29), i.e. the greedy policy of eq. (27); with
``policy_steps = j`` the j iterates of eq. (29) are applied in closed form
(learning rate ``l`` normalised by the largest curvature).  A finite ``j``
stops short of eq. (27) along the directions the samples excite little, and
measured on the walker-like integrators that leaves a policy that is not
admissible (docs/tuning.md).

**Well-posedness on the walker** (docs/tuning.md).  Each phase's scaled state
follows roughly the integrator ``x+ = x + B u``.  The paper's problem is
undiscounted and needs an admissible ``h^(0)`` (Assumption 3, Definition 1:
stabilising, finite Q).  The zero policy is not: ``x`` stays where it is, so
its Q is infinite, and the regressor of eq. (23) at ``gamma = 1`` has rank 12
of 15 on exact data (the ``x_i x_j`` columns are combinations of the others).
A random linear gain (the paper's "random weights") stabilises the integrator
in about a quarter of the draws.  So by default:

* ``initial_policy = "zero"`` and its evaluation is discounted,
  ``initial_discount = 0.9``: then its Q is finite, ``U + gamma/(1 - gamma)
  |x + B u|^2``, and its greedy policy ``u = -(R_u + c B'B)^-1 c B' x`` with
  ``c = gamma / (1 - gamma)`` gives the closed loop ``(I + c B R_u^-1 B')^-1``,
  stable for any ``B`` of full row rank: an admissible policy found from data.
  From there on the evaluation is the paper's, undiscounted (``discount = 1``),
  and its Theorems 1-4 apply.
* ``restart_on_indefinite``: the Q of an admissible policy is positive definite
  (Lemma 1).  A fit whose quadratic form is not (the policy is not admissible,
  or the samples do not determine Q) is not used; the iteration starts again
  from ``h^(0)`` (with its discounted evaluation).  The authors' programs
  likewise re-initialise a learner that keeps failing.

Other safeguards, documented deviations from the paper:

* ``curvature_floor``: the true Q-function is at least the stage cost, whose
  u-Hessian is ``2 R_u``, so a fitted ``H`` is raised to ``H >= 2 R_u`` before
  the improvement.  ``"auto"`` (the default) takes ``diag(R_u)`` of the
  experiment's stage cost (:meth:`FPIConfig.resolve`, called by the builder);
  three numbers are used as given; ``"none"`` (None) sets no floor, and an
  indefinite ``H`` then skips the improvement (counted in ``stats``).
* ``action_bound``: the policy applied is clipped to ``|u_i| <= bound`` (the
  protocol's bounded actions); the evaluation uses the unclipped linear
  policy, whose Q is quadratic (clipping it there breaks the convergence
  even on exact data).

Exploration: the paper's "1 % of the initial impedance" (Remark 2,
Section V-A) is ``exploration_sd = 0.2`` in scaled action units when the
protocol's step is 5 % of the reference value (0.01 / 0.05).

All quantities are in the scaled units of :mod:`kneetune.tuners`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from kneetune.phases import PHASE_NAMES
from kneetune.tuners.base import PerPhaseTuner, Tuner
from kneetune.tuners.basis import LinearStateFeatures, QBasis, make_q_basis, min_over_box
from kneetune.tuners.policy import POLICY_ARTEFACT, load_policy, policy_document
from kneetune.tuners.registry import BuildContext, CliOption, TunerSpec
from kneetune.validate import check_flag, check_integer, check_number

if TYPE_CHECKING:
    from kneetune.task.cost import StageCost

Array = NDArray[np.float64]

MODES = ("batch", "incremental")
INITIAL_POLICIES = ("zero", "random", "gain")
Q_BASES = ("quadratic", "knee15")
#: the words ``curvature_floor`` accepts besides three numbers
CURVATURE_FLOOR_WORDS = ("auto", "none")
#: the FPI paper's stage-cost action weights R_u (Section V-A); a learner built on its own
#: resolves ``curvature_floor = "auto"`` with them
PAPER_R_U = (0.1, 0.2, 0.1)


def _number(where: str, value: Any) -> float:
    return check_number(where, value)


def _in_range(where: str, value: Any, low: float, high: float, *, low_open: bool = False,
              high_open: bool = False) -> None:
    check_number(where, value, low, high, low_open=low_open, high_open=high_open)


@dataclass(frozen=True)
class SupplementalValue:
    """``V(x) = max(0, min_{|u_i| <= bound} Q_f(x, u))`` from a saved Q-function (FPI Remark 1).

    Clamped at 0 so that ``V`` is non-negative (Assumption 2 asks for a
    positive definite ``V``; a fitted ``Q_f`` can dip below zero).
    """

    basis: str
    weights: tuple[float, ...]
    action_bound: float = 1.0

    def __post_init__(self) -> None:
        size = make_q_basis(self.basis).size  # ValueError naming the known bases
        if len(self.weights) != size:
            raise ValueError(f"supplemental value has {len(self.weights)} weights, basis {self.basis} needs {size}")
        for i, w in enumerate(self.weights):
            _number(f"supplemental weight [{i}]", w)
        _in_range("supplemental action_bound", self.action_bound, 0.0, 1e6, low_open=True)

    def __call__(self, x: Array) -> Array:
        basis = make_q_basis(self.basis)
        _, v = min_over_box(basis, np.asarray(self.weights), x, self.action_bound)
        return np.maximum(v, 0.0)

    def to_dict(self) -> dict[str, Any]:
        return {
            "basis": self.basis,
            "weights": list(self.weights),
            "action_bound": self.action_bound,
        }

    @classmethod
    def from_dict(cls, data: Any) -> SupplementalValue:
        """From :meth:`to_dict`'s mapping; ValueError for a missing or unknown key or a value that is
        not a number (a weight given as text is refused, not converted)."""
        if not isinstance(data, dict):
            raise ValueError(f"a phase value must be an object with basis, weights, action_bound, got {data!r}")
        unknown = sorted(set(data) - {"basis", "weights", "action_bound"})
        if unknown:
            raise ValueError(f"unknown key {unknown[0]!r}; allowed: basis, weights, action_bound")
        if "basis" not in data or "weights" not in data:
            raise ValueError("a phase value needs 'basis' and 'weights'")
        basis, weights = data["basis"], data["weights"]
        if not isinstance(basis, str):
            raise ValueError(f"basis = {basis!r} must be a string")
        if not isinstance(weights, list):
            raise ValueError(f"weights = {weights!r} must be a list of numbers")
        values = tuple(_number(f"weight [{i}]", w) for i, w in enumerate(weights))
        return cls(basis, values, _number("action_bound", data.get("action_bound", 1.0)))


@dataclass(frozen=True)
class FPIConfig:
    """Settings of one FPI learner (FPI Table I and Section V-A).

    The defaults are the paper's batch-mode setting (B)(A)(A)(A) of Table III
    with the choices that make its policy evaluation well posed on the
    walker's integrator-like phases (module docstring, docs/tuning.md).
    """

    mode: str = "batch"
    """Table I setting 2: ``batch`` (2A) or ``incremental`` (2B)."""
    batch_size: int = 20
    """Initial (or fixed) batch size N_b; in incremental mode the number of
    samples before the first evaluation."""
    adaptive: bool = True
    """Table I setting 1: adaptive batch size (1B) instead of fixed (1A)."""
    batch_size_max: int = 40
    """Upper limit of the adaptive batch size."""
    batch_increment: int = 5
    """N_b <- N_b + batch_increment when a new policy does not lower the stage cost."""
    adaptive_test_cycles: int = 1
    """Samples under a new policy whose mean stage cost is compared with the
    mean of as many last samples under the previous policy."""
    prioritized: bool = False
    """Table I setting 3: TD-error rank weights, eqs. (19)-(20) (3B)."""
    supplemental_decay: float = 0.9
    """alpha_i = supplemental_decay ** i when a supplemental value is given (4B)."""
    buffer_max: int = 100
    """Largest number of samples in the buffer DS."""
    exploration_sd: float = 0.2
    """Standard deviation of the Gaussian exploration noise on the action, in
    scaled action units (u = delta / step).  The paper adds "1 % of the initial
    impedance" (Remark 2, Section V-A); with the authors' step of 5 % of the
    reference impedance that is 0.01 / 0.05 = 0.2 steps.  (Where the protocol's
    step is larger than 5 % of the value, e.g. at a floor for a near-zero
    theta_e, 0.2 steps are more than 1 % of that value.)"""
    exploration_state_scale: float | None = None
    """If set, the exploration sd is multiplied by min(1, max_i |x_i| / scale): full
    exploration far from the target, less near it (not in the paper; None: constant)."""
    policy_lr: float = 0.5
    """Learning rate l of eq. (29), 0 < l < 1, relative to the largest curvature."""
    policy_steps: int | None = None
    """Gradient steps j of eq. (29) per policy improvement; None: the limit
    j -> infinity, i.e. the minimiser of eq. (27) over the evaluation samples'
    states (directions the samples do not span keep their old gain)."""
    initial_policy: str = "zero"
    """Initial policy h^(0): ``zero`` (u = 0: the impedance stays where it was
    set), ``random`` (weights drawn N(0, initial_policy_sd^2): the paper's
    "random weights") or ``gain`` (``initial_gain``, e.g. a known stabilising
    gain).  On the integrator x+ = x + B u the zero policy is admissible only
    for a discounted evaluation (``initial_discount`` < 1) and a random gain is
    stabilising in about a quarter of the draws (docs/tuning.md)."""
    initial_policy_sd: float = 0.3
    """Standard deviation of the random initial policy weights (``random`` only)."""
    initial_gain: tuple[float, ...] | None = None
    """The gain G of ``h^(0)(x) = G x`` (3 x 2, row-major: six numbers), ``gain`` only."""
    discount: float = 1.0
    """Discount gamma of the Bellman equation (23) (the paper: undiscounted, 1.0)."""
    initial_discount: float | None = 0.9
    """Discount of the evaluation of h^(0) (at the start and after each restart);
    None: ``discount``.  Below 1 it makes the zero policy's Q finite, and the
    greedy policy of that Q is stabilising (docs/tuning.md).  With a known
    stabilising ``initial_gain``, 1 evaluates it as the paper does."""
    restart_on_indefinite: bool = True
    """Start the policy iteration again from h^(0) when a fitted Q is not
    positive definite (FPI Lemma 1: the Q of an admissible policy is)."""
    action_bound: float | None = 1.0
    """Clip of the policy output (scaled units); None for no clip.  The policy
    evaluated in eq. (23) is the linear policy, without the clip."""
    curvature_floor: tuple[float, ...] | str | None = "auto"
    """Lower bound ``f`` of the u-curvature, ``H >= 2 diag(f)`` (K, B, theta_e):
    ``"auto"``: the stage cost's ``R_u`` (the true Q is at least U, whose u-Hessian
    is ``2 R_u``), resolved when the tuner is built; three positive numbers: that
    floor, whatever the stage cost; ``"none"`` (or None): no floor, an indefinite
    ``H`` skips the improvement."""
    curvature_floor_scale: float = 1.0
    """Multiplier of the curvature floor (1: H >= 2 R_u; larger values give
    gentler policies, a trust region on the improvement; not in the paper)."""
    q_basis: str = "quadratic"
    """Q basis: ``quadratic`` (all 15 products of (x1, x2, u1, u2, u3): our
    reading of the paper's garbled list) or ``knee15`` (the list as printed,
    its repeated term read as x1^2 u3)."""
    rank_rtol: float = 1e-9
    """Relative singular-value tolerance of the rank check (Condition 1), on the
    column-normalised regressor."""
    supplemental_file: str | None = None
    """A trial's ``_value.json`` (its final Q-functions) used as the supplemental value
    V of eqs. (15)-(18) (Remark 1; Table I setting 4B); None: none (4A)."""
    policy_file: str | None = None
    """A trained policy to start from: a trial's ``_policy.json`` artefact (each phase's
    policy weights K, eq. (28), which become h^(0), and its last Q weights, which the
    prioritised replay's TD errors use); None: ``initial_policy``."""

    def label(self) -> str:
        """Short label of the Table I settings, e.g. ``fpi-batch-20-40``."""
        parts = [self.mode]
        if self.mode == "batch":
            parts.append(f"{self.batch_size}-{self.batch_size_max}" if self.adaptive else f"{self.batch_size}")
        if self.prioritized:
            parts.append("per")
        if self.supplemental_file:
            parts.append("supp")
        return "fpi-" + "-".join(parts)

    def resolve(self, r_u: tuple[float, ...]) -> FPIConfig:
        """This config with ``curvature_floor = "auto"`` replaced by the stage cost's ``R_u``
        (what the learners use, and what a run records as its identity)."""
        if self.curvature_floor != "auto":
            return self
        return replace(self, curvature_floor=tuple(float(v) for v in r_u))

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"FPI mode {self.mode!r} is not one of {', '.join(MODES)}")
        for name in ("batch_size", "batch_size_max", "buffer_max", "adaptive_test_cycles"):
            check_integer(f"FPI {name}", getattr(self, name), 1)
        if self.policy_steps is not None:
            check_integer("FPI policy_steps", self.policy_steps, 1, 10**9)
        check_integer("FPI batch_increment", self.batch_increment, 0)
        for name in ("adaptive", "prioritized", "restart_on_indefinite"):
            check_flag(f"FPI {name}", getattr(self, name))
        if self.batch_size_max < self.batch_size:
            raise ValueError(f"FPI batch_size_max = {self.batch_size_max} is below batch_size = {self.batch_size}")
        if self.buffer_max < self.batch_size_max:
            raise ValueError(f"FPI buffer_max = {self.buffer_max} is below batch_size_max = {self.batch_size_max}")
        _in_range("FPI policy_lr", self.policy_lr, 0.0, 1.0, low_open=True, high_open=True)
        _in_range("FPI supplemental_decay", self.supplemental_decay, 0.0, 1.0, high_open=True)
        _in_range("FPI discount", self.discount, 0.0, 1.0, low_open=True)
        if self.initial_discount is not None:
            _in_range("FPI initial_discount", self.initial_discount, 0.0, 1.0, low_open=True)
        if self.initial_policy not in INITIAL_POLICIES:
            raise ValueError(f"FPI initial_policy {self.initial_policy!r} is not one of {', '.join(INITIAL_POLICIES)}")
        if self.initial_policy == "gain" and (self.initial_gain is None or len(self.initial_gain) != 6):
            raise ValueError(
                f"FPI initial_policy = 'gain' needs initial_gain of 6 numbers (G, 3 x 2 row-major), "
                f"got {self.initial_gain!r}"
            )
        for i, g in enumerate(self.initial_gain or ()):
            _in_range(f"FPI initial_gain[{i}]", g, -1e6, 1e6)
        # scaled units: an action of 1 is the largest step, so a larger sd only saturates the clip
        _in_range("FPI exploration_sd", self.exploration_sd, 0.0, 1.0)
        _in_range("FPI initial_policy_sd", self.initial_policy_sd, 0.0, 10.0)
        _in_range("FPI curvature_floor_scale", self.curvature_floor_scale, 0.0, 1e6, low_open=True)
        _in_range("FPI rank_rtol", self.rank_rtol, 0.0, 1.0, high_open=True)
        if self.exploration_state_scale is not None:
            _in_range("FPI exploration_state_scale", self.exploration_state_scale, 0.0, 1e6, low_open=True)
        if self.action_bound is not None:
            _in_range("FPI action_bound", self.action_bound, 0.0, 1e6, low_open=True)
        floor = self.curvature_floor
        if isinstance(floor, str):
            if floor not in CURVATURE_FLOOR_WORDS:
                raise ValueError(f"FPI curvature_floor = {floor!r} must be 'auto' (the stage cost's R_u), "
                                 "'none' or 3 positive numbers")
            if floor == "none":
                object.__setattr__(self, "curvature_floor", None)
        elif floor is not None:
            if not isinstance(floor, tuple) or len(floor) != 3:
                raise ValueError(f"FPI curvature_floor = {floor!r} needs 3 values (K, B, theta_e)")
            for i, v in enumerate(floor):
                _in_range(f"FPI curvature_floor[{i}]", v, 0.0, 1e6, low_open=True)
        if self.q_basis not in Q_BASES:
            raise ValueError(f"FPI q_basis {self.q_basis!r} is not one of {', '.join(Q_BASES)}")
        if self.supplemental_file is not None and (
            not isinstance(self.supplemental_file, str) or not self.supplemental_file.strip()
        ):
            raise ValueError(f"FPI supplemental_file = {self.supplemental_file!r} must be a file name")
        if self.policy_file is not None and (not isinstance(self.policy_file, str) or not self.policy_file.strip()):
            raise ValueError(f"FPI policy_file = {self.policy_file!r} must be a file name")


class FPILearner:
    """One phase's FPI learner (Algorithm 1)."""

    def __init__(
        self,
        config: FPIConfig,
        rng: np.random.Generator,
        *,
        n_state: int = 2,
        n_action: int = 3,
        supplemental: SupplementalValue | None = None,
        initial_policy: Array | None = None,
        r_u: tuple[float, ...] = PAPER_R_U,
    ) -> None:
        config = config.resolve(r_u)  # curvature_floor "auto": the stage cost's R_u (``r_u``)
        self.config = config
        self.basis: QBasis = make_q_basis(config.q_basis, n_state, n_action)
        self.sigma = LinearStateFeatures(n_state)
        self.n_state, self.n_action = n_state, n_action
        if initial_policy is not None:
            k = np.asarray(initial_policy, dtype=float)
            if k.shape != (self.sigma.size, n_action):
                raise ValueError(f"initial policy must have shape {(self.sigma.size, n_action)}, got {k.shape}")
            self.K = k.copy()
        else:
            self.K = initial_weights(config, rng, self.sigma.size, n_action)
        if config.curvature_floor is not None and len(config.curvature_floor) != n_action:
            raise ValueError(f"curvature_floor needs {n_action} values, got {len(config.curvature_floor)}")
        self.supplemental = supplemental
        self.W: Array | None = None
        self.iteration = 0  #: policy-iteration index i (completed evaluations)
        self.batch_size = config.batch_size
        self._x: list[Array] = []
        self._u: list[Array] = []
        self._c: list[float] = []
        self._xn: list[Array] = []
        self._phi: list[Array] = []  #: phi(x_k, u_k) of each stored sample (fixed once stored)
        self._since_update = 0
        self._test_costs: list[float] = []
        self._reference_cost: float | None = None
        self.n_rank_failures = 0
        self.n_curvature_clamps = 0
        self.n_skipped_improvements = 0
        self.n_batch_increases = 0
        self.n_restarts = 0
        self.K0 = self.K.copy()  #: h^(0), to which a restart returns
        self._start = 0  #: iteration at which the current run of policy iteration started

    # -- acting ------------------------------------------------------------
    def policy(self, x: Array, clip: bool = True) -> Array:
        """Greedy action ``h(x) = K' sigma(x)`` (N, n_action), clipped to the action
        bound unless ``clip`` is False."""
        u = self.sigma(x) @ self.K
        if clip and self.config.action_bound is not None:
            u = np.clip(u, -self.config.action_bound, self.config.action_bound)
        return np.asarray(u, dtype=float)

    def act(self, state: Array, rng: np.random.Generator) -> Array:
        x = np.asarray(state, dtype=float)
        u = self.policy(x[None, :])[0]
        sd = self.config.exploration_sd
        if self.config.exploration_state_scale is not None:
            sd *= min(1.0, float(np.max(np.abs(x))) / self.config.exploration_state_scale)
        if sd > 0:
            u = u + sd * rng.standard_normal(self.n_action)
        return np.asarray(u, dtype=float)

    # -- learning ----------------------------------------------------------
    def observe(self, state: Array, action: Array, cost: float, next_state: Array) -> None:
        cfg = self.config
        self._x.append(np.asarray(state, dtype=float).copy())
        self._u.append(np.asarray(action, dtype=float).copy())
        self._c.append(float(cost))
        self._xn.append(np.asarray(next_state, dtype=float).copy())
        self._phi.append(self.basis.features(self._x[-1], self._u[-1])[0])
        if len(self._x) > cfg.buffer_max:
            del self._x[0], self._u[0], self._c[0], self._xn[0], self._phi[0]
        self._since_update += 1
        if cfg.adaptive and cfg.mode == "batch" and self._reference_cost is not None:
            self._test_costs.append(float(cost))
            if len(self._test_costs) == cfg.adaptive_test_cycles:
                # Table I setting 1B: a policy that does not lower the stage cost
                # asks for more samples.
                if float(np.mean(self._test_costs)) >= self._reference_cost:
                    new = min(self.batch_size + cfg.batch_increment, cfg.batch_size_max)
                    if new > self.batch_size:
                        self.n_batch_increases += 1
                    self.batch_size = new
                self._reference_cost = None
        if cfg.mode == "batch":
            if self._since_update >= self.batch_size and len(self._x) >= self.batch_size:
                n = min(len(self._x), max(self.batch_size, self._since_update))
                if self._update(slice(len(self._x) - n, None)):
                    tail = self._c[-cfg.adaptive_test_cycles :]
                    self._reference_cost = float(np.mean(tail))
                    self._test_costs = []
                    # batch mode: no sample reuse across policies
                    self._x, self._u, self._c, self._xn, self._phi = [], [], [], [], []
                    self._since_update = 0
        else:
            if len(self._x) >= max(self.basis.size + 1, cfg.batch_size):
                if self._update(slice(None)):
                    self._since_update = 0

    def notify_reset(self) -> None:
        """Transitions are stored individually, so a broken trajectory needs nothing."""

    def _update(self, window: slice) -> bool:
        """Policy evaluation and improvement on the samples in ``window``;
        False when the evaluation was not possible (Condition 1)."""
        x = np.array(self._x[window])
        w = self._evaluate(
            x,
            np.array(self._c[window]),
            np.array(self._xn[window]),
            np.array(self._phi[window]),
            self.discount(),
        )
        if w is None:
            return False
        if self.config.restart_on_indefinite and not self._positive_definite(w):
            # FPI Lemma 1: the Q of an admissible policy is positive definite.
            # An indefinite fit means h^(i) is not admissible (its Q is not
            # finite) or the samples do not determine Q: start again from h^(0).
            self.n_restarts += 1
            self.K = self.K0.copy()
            self._start = self.iteration
            return True
        self.W = w
        self.iteration += 1
        self._improve(x)
        return True

    def discount(self) -> float:
        """Discount of the next evaluation: ``initial_discount`` for the
        evaluation of h^(0) (at the start and after a restart), else ``discount``."""
        cfg = self.config
        if cfg.initial_discount is not None and self.iteration == self._start:
            return cfg.initial_discount
        return cfg.discount

    def alpha(self) -> float:
        """Supplemental coefficient alpha_i (Table I setting 4)."""
        if self.supplemental is None:
            return 0.0
        return self.config.supplemental_decay**self.iteration

    def _positive_definite(self, w: Array) -> bool:
        """The quadratic part of the fitted Q is positive definite (FPI Lemma 1)."""
        m = self.basis.quadratic_form(w)
        return bool(np.linalg.eigvalsh(0.5 * (m + m.T)).min() > 0)

    def _evaluate(self, x: Array, c: Array, xn: Array, phi: Array, gamma: float) -> Array | None:
        cfg = self.config
        # h(x_{k+1}) of eq. (23) is the linear policy, not clipped: the clipped
        # actions actually applied are samples (x_k, u_k) like any other, and the Q
        # of a clipped policy is not in the span of a quadratic basis.
        phin = self.basis.features(xn, self.policy(xn, clip=False))
        X = phi - gamma * phin  # FPI eq. (23), rows of X^(i) in eq. (24)
        Y = c.copy()
        a = self.alpha()
        if a > 0 and self.supplemental is not None:
            Y = Y + a * self.supplemental(x)  # FPI eq. (17): U^(i) = U + alpha_i V
        if len(Y) < self.basis.size:
            self.n_rank_failures += 1
            return None
        if cfg.prioritized and self.W is not None:
            # FPI eq. (25): TD error under the previous Q and the current policy
            delta = Y + gamma * (phin @ self.W) - phi @ self.W
            order = np.argsort(-np.abs(delta), kind="stable")
            rank = np.empty(len(delta))
            rank[order] = np.arange(1, len(delta) + 1)
            lam = 1.0 / rank  # FPI eq. (19)
            lam = lam / lam.sum()  # FPI eq. (20)
        else:
            lam = np.ones(len(Y))
        # FPI eq. (26), W = (X' L X)^+ X' L Y, through one SVD of L^(1/2) X:
        # with L^(1/2) X = U S V', (X' L X)^+ = V S^-2 V' and the solution is
        # V S^-1 U' L^(1/2) Y.  Its singular values also give rank(X)
        # (Condition 1; L > 0 does not change the rank).
        # Columns are normalised first (the basis terms differ by orders of
        # magnitude: x^2 ~ 0.1, u^2 ~ 1e-3 with small exploration), so that the
        # rank test is scale-free; the solution is mapped back.
        r = np.sqrt(lam)
        xs = X * r[:, None]
        norms = np.linalg.norm(xs, axis=0)
        if np.any(norms == 0):
            self.n_rank_failures += 1
            return None
        u_, sv, vt = np.linalg.svd(xs / norms, full_matrices=False)
        if sv[-1] <= cfg.rank_rtol * sv[0]:
            self.n_rank_failures += 1
            return None
        return np.asarray((vt.T @ ((u_.T @ (r * Y)) / sv)) / norms, dtype=float)

    def _improve(self, x: Array) -> None:
        cfg = self.config
        if self.W is None:
            return
        h = self.basis.u_hessian(self.W)
        h = 0.5 * (h + h.T)
        if cfg.curvature_floor is not None:
            # the true u-Hessian is 2 (R_u + gamma B'PB) >= 2 R_u: raise the fitted
            # one to that floor, H <- F + psd(H - F) with F = 2 R_u (scaled)
            floor = np.diag(2.0 * cfg.curvature_floor_scale * np.asarray(cfg.curvature_floor, dtype=float))
            lam, vec = np.linalg.eigh(h - floor)
            if lam.min() < 0:
                self.n_curvature_clamps += 1
                h = floor + (vec * np.maximum(lam, 0.0)) @ vec.T
        elif np.linalg.eigvalsh(h).min() <= 0:
            self.n_skipped_improvements += 1
            return
        sig = self.sigma(x)
        g = self.basis.u_linear(self.W, x)
        n = len(x)
        S = sig.T @ sig / n
        C = sig.T @ g / n  # mean sigma (dQ/du at u=0)'
        # gradient of mean Q(x_k, K' sigma_k) w.r.t. K is S K H + C (FPI eq. (29))
        ls, vs = np.linalg.eigh(S)
        lh, vh = np.linalg.eigh(h)
        ls = np.maximum(ls, 0.0)
        scale = float(ls.max() * lh.max())
        if scale <= 0:
            self.n_skipped_improvements += 1
            return
        k_rot = vs.T @ self.K @ vh
        c_rot = vs.T @ C @ vh
        d = np.outer(ls, lh)
        live = d > 1e-12 * scale  # directions the samples' states span
        if cfg.policy_steps is None:
            # the limit of eq. (29): the minimiser, -C / d, where the samples determine it
            with np.errstate(divide="ignore", invalid="ignore"):
                k_rot = np.where(live, -c_rot / d, k_rot)
        else:
            lr = cfg.policy_lr / scale
            j = cfg.policy_steps
            rj = (1.0 - lr * d) ** j
            with np.errstate(divide="ignore", invalid="ignore"):
                drift = np.where(live, (1.0 - rj) / d, j * lr)
            k_rot = rj * k_rot - drift * c_rot  # j iterates of eq. (29) in closed form
        self.K = vs @ k_rot @ vh.T

    # -- reporting ---------------------------------------------------------
    def value_function(self) -> SupplementalValue | None:
        """The current Q-function as a supplemental value for a later trial (Remark 1)."""
        if self.W is None or not np.all(np.isfinite(self.W)):
            return None
        bound = self.config.action_bound if self.config.action_bound is not None else 1.0
        return SupplementalValue(self.config.q_basis, tuple(float(v) for v in self.W), bound)

    def policy_dict(self) -> dict[str, Any]:
        """The learnt policy (JSON-able): ``K`` (eq. (28)) and the last Q weights ``W``."""
        return {"K": self.K.tolist(), "W": None if self.W is None else self.W.tolist()}

    def restore(self, policy: dict[str, Any]) -> None:
        """Start from a saved policy (:meth:`policy_dict`): ``K`` becomes h^(0)."""
        try:
            k = np.asarray(policy["K"], dtype=float)
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"FPI policy needs K ({exc})") from None
        if k.shape != self.K.shape or not np.all(np.isfinite(k)):
            raise ValueError(f"FPI policy K has shape {k.shape}, this learner needs {self.K.shape}")
        self.K = k.copy()
        self.K0 = k.copy()
        w = policy.get("W")
        if w is not None:
            wa = np.asarray(w, dtype=float)
            if wa.shape == (self.basis.size,) and np.all(np.isfinite(wa)):
                self.W = wa

    def stats(self) -> dict[str, Any]:
        return {
            "policy_iterations": self.iteration,
            "rank_failures": self.n_rank_failures,
            "curvature_clamps": self.n_curvature_clamps,
            "skipped_improvements": self.n_skipped_improvements,
            "batch_size": self.batch_size,
            "restarts": self.n_restarts,
        }


def initial_weights(config: FPIConfig, rng: np.random.Generator, n_sigma: int, n_action: int) -> Array:
    """Initial policy weights K (``h^(0)(x) = K' sigma(x)``) of ``config.initial_policy``."""
    if config.initial_policy == "zero":
        return np.zeros((n_sigma, n_action))
    if config.initial_policy == "random":
        return np.asarray(config.initial_policy_sd * rng.standard_normal((n_sigma, n_action)), dtype=float)
    g = np.asarray(config.initial_gain, dtype=float)
    if g.size != n_action * n_sigma:
        raise ValueError(f"FPI initial_gain needs {n_action * n_sigma} numbers, got {g.size}")
    g = g.reshape(n_action, n_sigma)
    return np.asarray(g.T.copy(), dtype=float)


# -- registry ----------------------------------------------------------------
#: what :func:`artefacts` writes as a value file's ``tuner`` (the name of the tuner that learnt it)
VALUE_FILE_TUNERS = tuple(f"fpi-{m}" for m in MODES)


def load_supplemental(path: str) -> list[SupplementalValue | None]:
    """The four phases' supplemental values from an FPI trial's ``_value.json`` (None for a
    phase whose learner never completed a policy evaluation).

    ValueError naming the file for anything else: another tuner's file, an unknown
    key, a weight that is not a finite number, a non-positive action bound.
    """
    from kneetune.fileio import read_json

    data = read_json(path, "supplemental file")
    where = f"supplemental file {str(path)!r}"
    if not isinstance(data, dict):
        raise ValueError(f"{where} must hold a JSON object with 'tuner' and 'phases'")
    unknown = sorted(set(data) - {"tuner", "phases"})
    if unknown:
        raise ValueError(f"{where}: unknown key {unknown[0]!r}; allowed: tuner, phases")
    tuner = data.get("tuner")
    if tuner not in VALUE_FILE_TUNERS:
        raise ValueError(
            f"{where} was written by tuner {tuner!r}; a supplemental value comes from an FPI trial "
            f"({' or '.join(VALUE_FILE_TUNERS)})"
        )
    phases = data.get("phases")
    if not isinstance(phases, list) or len(phases) != 4:
        raise ValueError(f"{where} needs 4 phase value functions (or null) under 'phases'")
    out: list[SupplementalValue | None] = []
    for name, v in zip(PHASE_NAMES, phases, strict=True):
        try:
            out.append(None if v is None else SupplementalValue.from_dict(v))
        except ValueError as exc:
            raise ValueError(f"{where}, phase {name}: {exc}") from None
    return out


def check_inputs(config: FPIConfig) -> None:
    """Before any work: the supplemental value file, if the config names one, is an FPI value file,
    and the policy file, if it names one, an FPI policy."""
    if config.supplemental_file:
        load_supplemental(config.supplemental_file)
    if config.policy_file:
        probe = FPILearner(config, np.random.default_rng(0))
        for pol in load_policy(config.policy_file, "fpi"):
            probe.restore(pol)


def resolve(config: FPIConfig, stage_cost: StageCost) -> FPIConfig:
    """``curvature_floor = "auto"`` resolved against the stage cost (:meth:`FPIConfig.resolve`)."""
    return config.resolve(stage_cost.r_u)


def build(config: FPIConfig, ctx: BuildContext) -> PerPhaseTuner:
    """Four FPI learners (one per phase); a ``curvature_floor`` of ``"auto"`` is the stage cost's R_u."""
    key = f"supplemental:{config.supplemental_file}"
    supplemental = ctx.cache.get(key)
    if config.supplemental_file and supplemental is None:
        supplemental = load_supplemental(config.supplemental_file)
        ctx.cache[key] = supplemental
    cfg = resolve(config, ctx.problem.stage_cost)
    rngs = [np.random.default_rng(s) for s in ctx.rng.bit_generator.seed_seq.spawn(4)]  # type: ignore[attr-defined]
    learners = [FPILearner(cfg, rngs[m], supplemental=supplemental[m] if supplemental else None) for m in range(4)]
    if config.policy_file:
        pkey = f"fpi-policy:{config.policy_file}"
        if pkey not in ctx.cache:
            ctx.cache[pkey] = load_policy(config.policy_file, "fpi")
        for lr, pol in zip(learners, ctx.cache[pkey], strict=True):
            lr.restore(pol)
    return PerPhaseTuner(f"fpi-{cfg.mode}", learners)


def artefacts(tuner: Tuner) -> dict[str, Any]:
    """``value``: the final Q-function of each phase, a supplemental value for a later trial;
    ``policy``: each phase's policy (a ``policy_file`` for a later trial)."""
    learners = [lr for lr in getattr(tuner, "learners", ()) if isinstance(lr, FPILearner)]
    vals = [lr.value_function() for lr in learners]
    if len(vals) != 4:
        return {}
    return {"value": {"tuner": tuner.name, "phases": [v.to_dict() if v is not None else None for v in vals]},
            POLICY_ARTEFACT: policy_document("fpi", [lr.policy_dict() for lr in learners])}


SPEC = TunerSpec(
    name="fpi",
    summary="flexible policy iteration (Gao et al., TNNLS 2021), one learner per phase",
    config_type=FPIConfig,
    build=build,
    artefacts=artefacts,
    check_inputs=check_inputs,
    resolve=resolve,
    r_x=(1.0, 1.0),
    r_u=PAPER_R_U,
    bench=(("fpi-batch-adaptive", lambda c: dataclasses.replace(c, mode="batch")),
           ("fpi-incremental", lambda c: dataclasses.replace(c, mode="incremental")),
           ("fpi-incremental-per", lambda c: dataclasses.replace(c, mode="incremental", prioritized=True))),
    tables=("fpi-table3",),
    cli_options=(CliOption("--fpi-mode", "mode"), CliOption("--per", "prioritized", bool),
                 CliOption("--supplemental", "supplemental_file")),
)
