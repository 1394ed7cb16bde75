"""A joint data-driven Newton tuner: a learnt model of how the 8 features respond to the 12 parameters.

The per-phase learners of the papers (FPI, dHDP) see one phase's 2 states and
move that phase's 3 parameters; but the measured cycle is a chain (the cycle
starts at heel strike, each phase starts where the last one ended) and the
hip clock fixes the cycle time, so a phase's features move as much with the
earlier phases' parameters as with its own (docs/tuning.md).  This tuner
keeps one model of the whole response and takes constrained Gauss-Newton
steps on it (kneetune's own design; no paper equation numbers).

**Units.**  States in tolerance units ``z = x / tol`` (8,): a phase is inside
when ``|z_i| <= 1`` for both its components; actions ``u`` (12,) in the
protocol's scaled units (1 = one maximum step).  The model is the local
Jacobian ``G = dz/du`` (8 x 12): the impedance is the running sum of the
actions (FPI eq. (3)), so ``z_{k+1} = z_k + G u_k + noise``.

**Model** (:class:`ResponseModel`).  Recursive least squares with forgetting
on the measured transitions ``(u_k, z_{k+1} - z_k)`` only (never the
reference impedance or a measured Jacobian).  The rows are grouped by phase;
with ``structure = "causal"`` (default) phase ``m``'s two rows regress on the
parameters of phases ``0..m`` only (a cycle measured from heel strike cannot
depend on a later phase's impedance: 3 + 6 + 9 + 12 unknowns per row pair
instead of 4 x 12), ``"joint"`` uses all 12 for every row, and ``"phase"``
only the phase's own 3 (the papers' per-phase structure, for comparison).
Each group keeps a coefficient estimate ``Theta_g`` (2 x d) and a shared
matrix ``P_g`` (d x d); ``sigma2 P_g`` is the posterior covariance of a row's
coefficients, where ``sigma2`` (per row) is the variance of the normalised
innovation, a running estimate.  Forgetting ``lambda`` divides ``P`` only
while its trace is below the prior's (no wind-up while the tuner holds).

**Step.**  With the state estimate ``zh`` (below), the step minimises the
expected next cost under the model's posterior,
``E |zh + G u|^2 + mu |u|^2 = |zh + Theta u|^2 + u' (mu I + kappa sum_r sigma2_r P_r) u``
over the trust region ``|u_i| <= 1`` (the action bound) by a box-constrained
QP (:mod:`kneetune.tuners.boxqp`), and takes ``gain`` of it: a direction the
data have not determined is damped by its own uncertainty, a well identified
one is not.  The step is shortened (halved, up to ``shorten_max`` times) while
its predicted state, plus ``safety_sigmas`` predicted standard deviations,
leaves ``safety_fraction`` of the safety box in a component that it makes
worse (the protocol resets a phase that leaves its safety box).  The box is the
problem's own (:meth:`~kneetune.task.problem.TuningProblem.safety_box`): the
clinic benchmark widens the papers' box around its factory start, and a test
against the papers' box there shortened nearly every step to nothing (336
halvings in 49 steps, one clinic session).

**Exploration.**  Random-sign dither on every parameter, ``dither_initial``
maximum steps for the first ``identify_cycles`` updates (identification),
then ``dither``, scaled per parameter by the model's remaining uncertainty
along it (``sqrt(P_jj / P0)``, at least ``dither_floor`` of it).  The dither
is part of the step, so it is shortened with it and stays inside the safety box.

**Noise.**  A per-component Kalman filter estimates the noise-free state:
``zh- = zh + Theta u`` with the model's predicted variance, corrected by the
measurement with measurement variance ``sigma2 / 2`` (an innovation of a
difference of two measurements); an innovation beyond ``gate`` standard
deviations (model error) or a reset re-starts the filter at the
measurement.  Noise-free, the estimate is the measurement.

**Hold.**  While every phase is inside its tolerance (as measured: the
success test's view) there is no dither, and no step unless some component of
the estimate is beyond ``hold_deadband`` of its tolerance.

**Level jumps** (``level_jump_gate`` > 0, level model; off by default).  When
the target moves in steps (the tracking problem's terrain switches,
docs/tracking.md) the state's level jumps while its response to the
parameters stays: an innovation beyond ``level_jump_gate`` standard
deviations in a phase's rows is taken as a jump of that phase's level: its
intercept is set to the measurement (its prior variance restored) and its
slopes, the Jacobian, are kept, instead of letting the forgetting RLS spread
the jump over the slopes and re-learn the level over ``1 / (1 - lambda)``
updates.

**Falls** (``fall_memory`` > 0).  A fall is not a measurement (the walk restarts from standing
and the session resets all four phases to the initial impedance), so the model learns nothing
from it, and with the same model the tuner walks the same path back into the same fall: in the
clinic benchmark 7 of 10 traced Newton sessions fell, most of them again and again at the same
distance from the factory start (``scripts/clinic_newton_trace.py``; docs/clinic-benchmark.md).
With ``fall_memory`` the tuner remembers each fall's offset ``s_f`` (the impedance in force plus
the step that led to it: a reset of all four phases that no measurement followed) and keeps every
later offset within the half-space ``s . d_f <= fall_memory |s_f|``, ``d_f = s_f / |s_f|``: the
step is projected onto those half-spaces, so it may slide along them towards the target.

**Boundary steps** (``full_boundary_step``).  ``gain`` damps the Newton step against overshoot;
far from the target the QP's step is clipped by the action bound, and damping it too spends 1 /
``gain`` updates per bound's travel for nothing.  With ``full_boundary_step`` the QP is solved over
``|u_i| <= 1 / gain`` and then scaled by ``gain``: an interior step is damped as before, a clipped
one reaches the bound.  With ``trust_region`` the bound itself adapts to the model's last
prediction (halved, to 1/8 at least, after a miss by more than 2 tolerances; doubled, to 1 at
most, after one within 1): the features are not smooth everywhere (the STE/SWF boundary jumps
between two near-equal minima, the STE peak saturates), and a linear model steps on past such a
jump.  ``ratio_trust_region`` adapts it by Levenberg-Marquardt's rule instead: by the share of the
cost reduction the model promised that the step delivered.  Neither is on in the clinic benchmark:
on its training people both held success for as many or fewer (docs/clinic-benchmark.md, "Seventh
version").

**Hold on the estimate** (``hold_on_estimate``).  The hold rule is entered when the measurement is
inside; under the clinic's noise a 4-cycle mean at the right impedance is all inside for about 65 %
of the updates, and every other update brought the dither and a step back.  With
``hold_on_estimate`` the rule is also entered while the model's estimate is inside.

**Prior.**  ``prior_file``: a JSON written by ``kneetune pretrain --tuner
newton --population N`` (:mod:`kneetune.experiment.prior`): per group the
population's mean ``Theta`` and coefficient covariance, and the population's
innovation variance; the trial starts from it (and the configured
``prior_dither``) instead of the uninformed model.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from enum import StrEnum
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from kneetune.task.observation import N_ACTION, N_PHASES, N_STATE
from kneetune.tuners.boxqp import box_qp
from kneetune.tuners.registry import BuildContext, TunerSpec
from kneetune.validate import check_flag

if TYPE_CHECKING:
    from kneetune.tuners.base import Tuner

Array = NDArray[np.float64]

N_Z = N_PHASES * N_STATE  # 8 states
N_U = N_PHASES * N_ACTION  # 12 parameters
MODEL_FORMAT = "kneetune-newton-model-1"
MODELS = ("level", "difference")


class Structure(StrEnum):
    CAUSAL = "causal"  #: phase m's rows on the parameters of phases 0..m (default)
    JOINT = "joint"  #: every row on all 12 parameters
    PHASE = "phase"  #: phase m's rows on its own 3 parameters (the papers' per-phase structure)


def group_params(structure: str) -> list[list[int]]:
    """For each phase, the indices (into the 12 parameters) its two rows regress on."""
    s = Structure(structure)
    if s is Structure.CAUSAL:
        return [list(range(N_ACTION * (m + 1))) for m in range(N_PHASES)]
    if s is Structure.JOINT:
        return [list(range(N_U)) for _ in range(N_PHASES)]
    return [list(range(N_ACTION * m, N_ACTION * (m + 1))) for m in range(N_PHASES)]


@dataclass(frozen=True)
class NewtonConfig:
    """Settings of the Newton tuner (the TOML table ``[newton]``); see the module docstring."""

    structure: str = "causal"
    """Which parameters each phase's features are regressed on: ``causal``, ``joint`` or ``phase``."""
    model: str = "level"
    """``level``: regress the state on the impedance offset (with an intercept); ``difference``:
    the state change on the action (see the module docstring)."""
    intercept_sd: float = 10.0
    """Level model: prior sd of the intercept (the initial state) [tolerance units]."""
    forgetting: float = 0.95
    """RLS forgetting factor lambda (1 = none)."""
    prior_sd: float = 3.0
    """Uninformed prior: sd of a Jacobian entry [tolerance per maximum step]."""
    noise_sd: float = 0.1
    """Initial innovation sd [tolerance units] (then estimated)."""
    noise_sd_floor: float = 0.02
    """Lowest innovation sd the estimate may reach [tolerance units]."""
    noise_memory: float = 0.9
    """Exponential memory of the innovation-variance estimate."""
    gain: float = 0.7
    """Fraction of the Gauss-Newton step taken."""
    damping: float = 0.05
    """mu: Levenberg damping on |u|^2 [tolerance^2 per step^2]."""
    caution: float = 1.0
    """kappa: weight of the model's uncertainty in the expected cost (0 = certainty equivalence)."""
    identify_cycles: int = 4
    """Updates with the identification dither."""
    dither_initial: float = 0.5
    """Dither amplitude during identification [maximum steps]."""
    dither: float = 0.15
    """Dither amplitude afterwards [maximum steps], times the uncertainty factor."""
    dither_floor: float = 0.3
    """Smallest uncertainty factor of the dither (1: the dither does not shrink)."""
    hold: bool = True
    """Hold (no dither, no step within the deadband) while every phase is inside its tolerance."""
    hold_deadband: float = 0.5
    """While holding, step only if a state estimate is beyond this fraction of its tolerance."""
    hold_on_estimate: bool = False
    """Hold also while the model's estimate of the state is inside the tolerance in every phase,
    not only while the measurement is: near the target a noisy measurement outside the tolerance
    (at the oracle's impedance a 4-cycle mean of the clinic is all inside for about 65 % of the
    updates) otherwise brings the dither back and walks the tuner off the target."""
    filter: bool = True
    """Estimate the noise-free state with the model (Kalman filter); off: use the measurement."""
    gate: float = 3.0
    """Innovations beyond this many standard deviations restart the filter at the measurement."""
    safety_fraction: float = 0.8
    """A step's predicted state must stay within this fraction of the safety box."""
    safety_sigmas: float = 2.0
    """Predicted standard deviations added to the predicted state in the safety test."""
    shorten_max: int = 6
    """Halvings of a step whose predicted state leaves the safety box."""
    level_jump_gate: float = 0.0
    """Level model: an innovation beyond this many standard deviations in a phase's rows is a jump
    of that phase's level (a new target): its intercept is re-identified, its slopes kept
    (module docstring); 0: off."""
    average_cycles: int = 1
    """Level model: hold the impedance for this many updates and regress on the mean of their
    measured states (a clinic's averaged strides; 1: every update is used as it comes).  A
    measurement of one update is one gait cycle under a per-cycle protocol, so with 4 the model
    learns from 4-cycle means, as PICE's human protocol does for the whole session."""
    fall_memory: float = 0.0
    """After a fall (a reset of all four phases with no measurement of the step that led to it),
    keep the impedance short of where it fell: every later offset ``s`` must satisfy
    ``s . d <= fall_memory * |s_fall|`` along the fall's direction ``d = s_fall / |s_fall|`` from
    the initial impedance (the reset returns there), the step projected onto those half-spaces
    (module docstring, "Falls"); 0: off, the tuner walks the same path into the same fall."""
    trust_region: bool = False
    """Adapt the step bound to how well the model predicted the last step: halve it (down to 1/8
    of the action bound) when the measured state missed the prediction by more than 2 tolerances
    in some component, double it (up to the bound) when it came within 1 (module docstring,
    "Boundary steps"); False: the bound is always the action bound."""
    ratio_trust_region: bool = False
    """Adapt the step bound to how much of the cost reduction the model promised the last step
    delivered (Levenberg-Marquardt's rule): with ``rho = (J_before - J_now) / (J_before -
    J_predicted)``, ``J = |z|^2`` on the state estimate, halve the bound (down to 1/8 of the action
    bound) when ``rho < 0.25``, double it (up to the bound) when ``rho > 0.75`` (module docstring,
    "Boundary steps"); False: as ``trust_region`` says."""
    full_boundary_step: bool = False
    """Take a step bounded by the trust region whole: the QP is solved over ``|u_i| <= 1 / gain``
    and then scaled by ``gain``, so ``gain`` damps the Newton step but a step that the action bound
    clips reaches it (False: every step at most ``gain`` of the bound)."""
    prior_file: str | None = None
    """A population prior (``kneetune pretrain --tuner newton``); None: the uninformed model."""
    prior_dither: float = 0.05
    """With a prior: dither amplitude [maximum steps] (the identification is the prior's)."""
    prior_identify_cycles: int = 0
    """With a prior: updates with the identification dither."""
    prior_trials_per_subject: int = 3
    """``kneetune pretrain``: noise-free tuning trials per population subject."""
    prior_floor_sd: float = 0.1
    """``kneetune pretrain``: sd added to every prior slope [tolerance per maximum step]."""

    def __post_init__(self) -> None:
        if self.model not in MODELS:
            raise ValueError(f"newton model {self.model!r} is not one of {', '.join(MODELS)}")
        if self.structure not in tuple(Structure):
            raise ValueError(f"newton structure {self.structure!r} is not one of {', '.join(Structure)}")
        _check_range("forgetting", self.forgetting, 0.5, 1.0)
        _check_range("noise_memory", self.noise_memory, 0.0, 0.999)
        _check_range("gain", self.gain, 0.01, 1.0)
        _check_range("damping", self.damping, 0.0, 100.0)
        _check_range("caution", self.caution, 0.0, 100.0)
        _check_range("dither_initial", self.dither_initial, 0.0, 1.0)
        _check_range("dither", self.dither, 0.0, 1.0)
        _check_range("prior_dither", self.prior_dither, 0.0, 1.0)
        _check_range("dither_floor", self.dither_floor, 0.0, 1.0)
        _check_range("hold_deadband", self.hold_deadband, 0.0, 1.0)
        _check_range("safety_fraction", self.safety_fraction, 0.05, 1.0)
        _check_range("safety_sigmas", self.safety_sigmas, 0.0, 10.0)
        if not (math.isfinite(self.fall_memory) and (self.fall_memory == 0 or 0.05 <= self.fall_memory <= 1.0)):
            raise ValueError(f"newton fall_memory = {self.fall_memory} must be 0 (off) or in [0.05, 1]")
        check_flag("newton hold_on_estimate", self.hold_on_estimate)
        check_flag("newton trust_region", self.trust_region)
        check_flag("newton ratio_trust_region", self.ratio_trust_region)
        if self.trust_region and self.ratio_trust_region:
            raise ValueError("newton trust_region and ratio_trust_region are two rules for one step bound: "
                             "choose one")
        check_flag("newton full_boundary_step", self.full_boundary_step)
        _check_range("gate", self.gate, 0.5, 100.0)
        if not (math.isfinite(self.level_jump_gate) and (self.level_jump_gate == 0 or
                                                         1.0 <= self.level_jump_gate <= 100.0)):
            raise ValueError(f"newton level_jump_gate = {self.level_jump_gate} must be 0 (off) or in [1, 100]")
        if self.level_jump_gate and self.model != "level":
            raise ValueError("newton level_jump_gate applies to model = 'level' only")
        for name in ("prior_sd", "noise_sd", "noise_sd_floor", "intercept_sd"):
            v = getattr(self, name)
            if not (math.isfinite(v) and 0 < v <= 1000):
                raise ValueError(f"newton {name} = {v} must be in (0, 1000]")
        _check_range("prior_floor_sd", self.prior_floor_sd, 1e-6, 100.0)
        if isinstance(self.prior_trials_per_subject, bool) or not isinstance(self.prior_trials_per_subject, int) \
                or not 1 <= self.prior_trials_per_subject <= 1000:
            raise ValueError(f"newton prior_trials_per_subject = {self.prior_trials_per_subject!r} must be an "
                             "integer in [1, 1000]")
        if isinstance(self.average_cycles, bool) or not isinstance(self.average_cycles, int) \
                or not 1 <= self.average_cycles <= 20:
            raise ValueError(f"newton average_cycles = {self.average_cycles!r} must be an integer in [1, 20]")
        if self.average_cycles > 1 and self.model != "level":
            raise ValueError("newton average_cycles > 1 applies to model = 'level' only")
        for name in ("identify_cycles", "prior_identify_cycles", "shorten_max"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= 1000:
                raise ValueError(f"newton {name} = {v!r} must be an integer in [0, 1000]")

    def label(self) -> str:
        parts = ["newton"]
        if self.structure != Structure.CAUSAL:
            parts.append(self.structure)
        if self.model != "level":
            parts.append(self.model)
        if self.prior_file:
            parts.append("prior")
        if self.average_cycles > 1:
            parts.append(f"avg{self.average_cycles}")
        return "-".join(parts)


def _check_range(name: str, v: float, lo: float, hi: float) -> None:
    if not (math.isfinite(v) and lo <= v <= hi):
        raise ValueError(f"newton {name} = {v} must be in [{lo:g}, {hi:g}]")


class ResponseModel:
    """The grouped RLS model (see the module docstring).

    ``intercept = False`` (the ``difference`` model): the regressor is the action ``u`` and
    the target the state change ``dz``.  ``intercept = True`` (the ``level`` model): the
    regressor is ``(1, s)``, ``s`` the impedance's offset from the trial's initial one in
    maximum steps, and the target the state ``z`` itself.
    """

    def __init__(self, structure: str, prior_sd: float, noise_sd: float, forgetting: float,
                 noise_memory: float, noise_sd_floor: float, *, intercept: bool = False,
                 intercept_sd: float = 10.0, jump_gate: float = 0.0) -> None:
        self.structure = Structure(structure)
        self.params = group_params(structure)
        self.intercept = intercept
        off = 1 if intercept else 0
        #: per group, the columns of the full regressor it uses
        self.cols = [np.array(([0] if intercept else []) + [off + j for j in idx]) for idx in self.params]
        self._idx = [np.array(idx) for idx in self.params]
        self._mesh = [np.ix_(idx, idx) for idx in self.params]
        self._cache: dict[str, Array] = {}
        self.forgetting = forgetting
        self.noise_memory = noise_memory
        self.sigma2_floor = noise_sd_floor**2
        self.sigma2 = np.full(N_Z, noise_sd**2)
        p0 = (prior_sd / noise_sd) ** 2
        self.theta = [np.zeros((N_STATE, len(c))) for c in self.cols]
        self.p = []
        for c in self.cols:
            d = np.full(len(c), p0)
            if intercept:
                d[0] = (intercept_sd / noise_sd) ** 2
            self.p.append(np.diag(d))
        self.p_cap = [float(np.trace(p)) for p in self.p]
        self.p0_diag = [np.diag(p).copy() for p in self.p]
        self.updates = 0
        self.jump_gate = jump_gate if intercept else 0.0
        self.jumps = 0  #: level jumps detected (``jump_gate``)

    # -- prediction ----------------------------------------------------------
    def _slope(self, m: int) -> tuple[Array, Array]:
        """Group ``m``'s slope coefficients (2 x d) and their P block (d x d)."""
        if self.intercept:
            return self.theta[m][:, 1:], self.p[m][1:, 1:]
        return self.theta[m], self.p[m]

    def jacobian(self) -> Array:
        """The estimate of ``G`` (8 x 12), zero outside each group's parameters."""
        g = self._cache.get("jacobian")
        if g is None:
            g = np.zeros((N_Z, N_U))
            for m, idx in enumerate(self._idx):
                g[2 * m:2 * m + 2, idx] = self._slope(m)[0]
            self._cache["jacobian"] = g
        return g

    def level(self, s: Array) -> tuple[Array, Array]:
        """(8,) fitted state at offset ``s`` (level model) and its variance."""
        r = np.concatenate(([1.0], s))
        z = np.empty(N_Z)
        var = np.empty(N_Z)
        for m, c in enumerate(self.cols):
            rg = r[c]
            z[2 * m:2 * m + 2] = self.theta[m] @ rg
            q = float(rg @ self.p[m] @ rg)
            var[2 * m:2 * m + 2] = self.sigma2[2 * m:2 * m + 2] * q
        return z, var

    def uncertainty(self) -> Array:
        """``sum_r sigma2_r P_r`` (slopes) embedded in 12 x 12: ``u' (.) u`` is the summed
        predicted variance of ``G u`` over the 8 rows."""
        out = self._cache.get("uncertainty")
        if out is None:
            out = np.zeros((N_U, N_U))
            for m, mesh in enumerate(self._mesh):
                out[mesh] += (self.sigma2[2 * m] + self.sigma2[2 * m + 1]) * self._slope(m)[1]
            self._cache["uncertainty"] = out
        return out

    def predicted_var(self, u: Array) -> Array:
        """(8,) variance of each row of ``G u`` under the posterior."""
        q = np.empty(N_Z)
        for m, idx in enumerate(self._idx):
            ug = u[idx]
            q[2 * m:2 * m + 2] = ug @ self._slope(m)[1] @ ug
        return np.asarray(self.sigma2 * q, dtype=float)

    def uncertainty_factor(self) -> Array:
        """(12,) per parameter: sqrt(P_jj / P0_jj) of its slope, averaged over the groups that use it."""
        out = self._cache.get("factor")
        if out is None:
            acc = np.zeros(N_U)
            cnt = np.zeros(N_U)
            off = 1 if self.intercept else 0
            for m, idx in enumerate(self._idx):
                ratio = np.diag(self.p[m])[off:] / self.p0_diag[m][off:]
                acc[idx] += np.sqrt(np.clip(ratio, 0.0, 1.0))
                cnt[idx] += 1
            out = np.asarray(np.where(cnt > 0, acc / np.maximum(cnt, 1), 1.0), dtype=float)
            self._cache["factor"] = out
        return out

    # -- learning ------------------------------------------------------------
    def update(self, regressor: Array, target: Array) -> None:
        """One RLS step: ``regressor`` is ``u`` (12,) and ``target`` ``dz`` (difference model),
        or ``(1, s)`` (13,) and ``z`` (level model)."""
        lam = self.forgetting
        mem = self.noise_memory
        for m, c in enumerate(self.cols):
            ug = regressor[c]
            p = self.p[m]
            pu = p @ ug
            upu = float(ug @ pu)
            k = pu / (lam + upu)
            e = target[2 * m:2 * m + 2] - self.theta[m] @ ug
            if self.jump_gate and np.any(e * e > self.jump_gate**2 * self.sigma2[2 * m:2 * m + 2] * (1.0 + upu)):
                self._level_jump(m, e)
                continue
            self.theta[m] += e[:, None] * k[None, :]
            # normalised innovation variance (per row), floored
            s2 = mem * self.sigma2[2 * m:2 * m + 2] + (1.0 - mem) * (e * e / (1.0 + upu))
            self.sigma2[2 * m:2 * m + 2] = np.maximum(s2, self.sigma2_floor)
            p = p - k[:, None] * pu[None, :]
            p = 0.5 * (p + p.T)
            if p.trace() < self.p_cap[m] * lam:
                p *= 1.0 / lam  # forgetting, without wind-up beyond the prior
            self.p[m] = p
        self.updates += 1
        self._cache.clear()

    def _level_jump(self, m: int, e: Array) -> None:
        """Group ``m``'s level jumped by ``e``: move its intercept there, restore the intercept's
        prior variance (uncorrelated with the slopes), keep the slopes and their covariance."""
        self.theta[m][:, 0] += e
        p = self.p[m].copy()
        p[0, :] = 0.0
        p[:, 0] = 0.0
        p[0, 0] = self.p0_diag[m][0]
        self.p[m] = p
        self.jumps += 1

    # -- artefact ------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return {
            "format": MODEL_FORMAT,
            "units": "state: tolerance units (x / tol); action: maximum steps",
            "structure": self.structure.value,
            "updates": self.updates,
            "jacobian": self.jacobian().tolist(),
            "sigma2": self.sigma2.tolist(),
            "groups": [
                {"params": idx, "intercept": self.intercept, "theta": th.tolist(), "P": p.tolist()}
                for idx, th, p in zip(self.params, self.theta, self.p, strict=True)
            ],
        }

    def load_prior(self, prior: ModelPrior) -> None:
        """Start from a population prior (mean coefficients, coefficient covariance)."""
        if prior.structure != self.structure:
            raise ValueError(f"prior structure {prior.structure.value!r} differs from the tuner's "
                             f"{self.structure.value!r}")
        self.sigma2 = np.maximum(prior.sigma2.copy(), self.sigma2_floor)
        off = 1 if self.intercept else 0
        for m in range(N_PHASES):
            self.theta[m][:, off:] = prior.theta[m]
            s2 = 0.5 * (self.sigma2[2 * m] + self.sigma2[2 * m + 1])
            p = np.zeros_like(self.p[m])
            if off:
                p[0, 0] = self.p[m][0, 0]  # the intercept (the trial's own initial state) stays uninformed
            p[off:, off:] = prior.covariance[m] / s2
            self.p[m] = p
            self.p_cap[m] = float(np.trace(self.p[m]))
            self.p0_diag[m] = np.maximum(np.diag(self.p[m]).copy(), 1e-12)
        self._cache.clear()


@dataclass(frozen=True)
class ModelPrior:
    """A population prior over the response model (written by :mod:`kneetune.experiment.prior`)."""

    structure: Structure
    theta: list[Array]  #: per group, mean coefficients (2 x d)
    covariance: list[Array]  #: per group, coefficient covariance (d x d) [tolerance^2 per step^2]
    sigma2: Array  #: (8,) innovation variance [tolerance^2]

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": "kneetune-newton-prior-1",
            "structure": self.structure.value,
            "groups": [{"theta": t.tolist(), "covariance": c.tolist()}
                       for t, c in zip(self.theta, self.covariance, strict=True)],
            "sigma2": self.sigma2.tolist(),
        }

    @staticmethod
    def from_dict(data: Any, source: str = "prior") -> ModelPrior:
        """Parse and check a prior document; ValueError naming ``source`` otherwise."""
        if not isinstance(data, dict) or data.get("format") != "kneetune-newton-prior-1":
            raise ValueError(f"{source} is not a kneetune Newton prior (format kneetune-newton-prior-1)")
        try:
            structure = Structure(data["structure"])
            params = group_params(structure.value)
            groups = data["groups"]
            if len(groups) != N_PHASES:
                raise ValueError(f"needs {N_PHASES} groups, has {len(groups)}")
            theta = [np.asarray(g["theta"], dtype=float) for g in groups]
            cov = [np.asarray(g["covariance"], dtype=float) for g in groups]
            sigma2 = np.asarray(data["sigma2"], dtype=float)
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"{source} is malformed: {exc}") from None
        for m, idx in enumerate(params):
            d = len(idx)
            if theta[m].shape != (N_STATE, d) or cov[m].shape != (d, d):
                raise ValueError(f"{source}: group {m} needs theta 2 x {d} and covariance {d} x {d}")
            if not (np.all(np.isfinite(theta[m])) and np.all(np.isfinite(cov[m]))):
                raise ValueError(f"{source}: group {m} has non-finite values")
            if np.min(np.linalg.eigvalsh(0.5 * (cov[m] + cov[m].T))) <= 0:
                raise ValueError(f"{source}: group {m} covariance is not positive definite")
        if sigma2.shape != (N_Z,) or not np.all(np.isfinite(sigma2)) or np.any(sigma2 <= 0):
            raise ValueError(f"{source}: sigma2 needs 8 positive values")
        return ModelPrior(structure, theta, cov, sigma2)


def load_prior(path: str) -> ModelPrior:
    from kneetune.fileio import read_json

    return ModelPrior.from_dict(read_json(path, "Newton prior file"), f"Newton prior file {path!r}")


class NewtonTuner:
    """The joint Newton tuner (a :class:`~kneetune.tuners.base.Tuner`)."""

    def __init__(self, config: NewtonConfig, tolerance: Array, prior: ModelPrior | None = None, *,
                 offset_bounds: tuple[Array, Array] | None = None, safety_box: Array | None = None) -> None:
        tol = np.asarray(tolerance, dtype=float)
        if tol.shape != (N_PHASES, N_STATE) or np.any(tol <= 0):
            raise ValueError(f"tolerance must be 4 x 2 positive values, got {tol!r}")
        c = config
        self.name = c.label()
        self.config = c
        self.tol = tol.reshape(N_Z)
        #: the problem's safety box in tolerance units (default the papers' |x| <= 1): a step that
        #: leaves it resets the phase, so the step test must use the box the session resets on
        box = np.ones((N_PHASES, N_STATE)) if safety_box is None else np.asarray(safety_box, dtype=float)
        if box.shape != (N_PHASES, N_STATE) or np.any(box <= 0):
            raise ValueError(f"safety_box must be 4 x 2 positive values, got {box!r}")
        self.safety_z = box.reshape(N_Z) / self.tol
        self.level = c.model == "level"
        self.model = ResponseModel(c.structure, c.prior_sd, c.noise_sd, c.forgetting, c.noise_memory,
                                   c.noise_sd_floor, intercept=self.level, intercept_sd=c.intercept_sd,
                                   jump_gate=c.level_jump_gate)
        self.s = np.zeros(N_U)  #: level model: impedance offset from the initial one [maximum steps]
        #: the admissible range as offsets from the initial impedance (the environment clips there), if known
        lo, hi = offset_bounds if offset_bounds is not None else (np.full(N_U, -np.inf), np.full(N_U, np.inf))
        self.s_lo: Array = np.asarray(lo, dtype=float)
        self.s_hi: Array = np.asarray(hi, dtype=float)
        self.has_prior = prior is not None
        if prior is not None:
            self.model.load_prior(prior)
        self.identify = c.prior_identify_cycles if prior is not None else c.identify_cycles
        self.dither_late = c.prior_dither if prior is not None else c.dither
        self.zh: Array | None = None  #: state estimate [tolerance units]
        self.ph = np.zeros(N_Z)  #: its variance
        self.pred: Array | None = None  #: the filter's prediction for the next measurement
        self.pred_var = np.zeros(N_Z)
        self.restart = True
        self.steps = 0
        self.holds = 0
        self.shortened = 0
        self.filter_restarts = 0
        self.averaging: list[Array] = []  #: measured states of the updates held so far (average_cycles)
        #: per act(): the fraction of the step kept by the safety test (1: whole, 0: cut to nothing),
        #: None for a hold or an averaging update
        self.step_scales: list[float | None] = []
        self.last_u: Array | None = None  #: the last action commanded, until its measurement is observed
        #: falls remembered (fall_memory): per fall, the unit direction from the initial impedance and
        #: the largest offset allowed along it
        self.fall_dirs: list[Array] = []
        self.fall_limits: list[float] = []
        self.radius = 1.0  #: the step bound [maximum steps] (trust_region)
        #: a trust-region rule: the model's prediction of the next measured state, and the cost
        #: ``|z|^2`` of the estimate the step was taken from
        self.tr_pred: Array | None = None
        self.tr_cost_before = 0.0

    # -- Tuner protocol ------------------------------------------------------
    def act(self, states: Array, rng: np.random.Generator) -> Array:
        c = self.config
        self.last_u = np.zeros(N_U)  # a hold walks the impedance in force
        z = np.asarray(states, dtype=float).reshape(N_Z) / self.tol
        if not np.all(np.isfinite(z)):
            return np.zeros((N_PHASES, N_ACTION))
        if c.average_cycles > 1:
            self.averaging.append(z)
            if len(self.averaging) < c.average_cycles:
                self.step_scales.append(None)
                return np.zeros((N_PHASES, N_ACTION))  # hold: the same impedance, one more measurement
            z = np.mean(self.averaging, axis=0)
            self.averaging = []
        pred, self.tr_pred = self.tr_pred, None
        if c.trust_region and pred is not None:
            miss = float(np.max(np.abs(z - pred)))
            self._resize_radius(shrink=miss > 2.0, grow=miss < 1.0)
        if self.level:
            self.model.update(np.concatenate(([1.0], self.s)), z)
            zh = self.model.level(self.s)[0]
        else:
            zh = self._estimate(z)
        if c.ratio_trust_region and pred is not None:
            before, promised = self.tr_cost_before, float(pred @ pred)
            if before - promised > 1e-9:
                rho = (before - float(zh @ zh)) / (before - promised)
                self._resize_radius(shrink=rho < 0.25, grow=rho > 0.75)
        inside = np.all(np.abs(z.reshape(N_PHASES, N_STATE)) <= 1.0, axis=1)
        holding = c.hold and (bool(inside.all()) or (c.hold_on_estimate and bool(np.all(np.abs(zh) <= 1.0))))
        if holding and bool(np.all(np.abs(zh) <= c.hold_deadband)):
            self.holds += 1
            self.step_scales.append(None)
            self.pred, self.pred_var = zh.copy(), np.zeros(N_Z)
            return np.zeros((N_PHASES, N_ACTION))
        u = self._newton_step(zh)
        if not holding:
            u = u + self._dither(rng)
        u = np.clip(u, -1.0, 1.0)
        u = self._shorten(zh, u)
        u = self._avoid_falls(u)
        self.steps += 1
        self.last_u = u.copy()
        if c.trust_region or c.ratio_trust_region:
            self.tr_pred = zh + self.model.jacobian() @ u
            self.tr_cost_before = float(zh @ zh)
        return u.reshape(N_PHASES, N_ACTION)

    def observe(self, states: Array, actions: Array, costs: Array, next_states: Array) -> None:
        del costs
        z = np.asarray(states, dtype=float).reshape(N_Z) / self.tol
        zn = np.asarray(next_states, dtype=float).reshape(N_Z) / self.tol
        u = np.asarray(actions, dtype=float).reshape(N_U)
        self.last_u = None  # the step was walked and measured: not a fall
        if not np.all(np.isfinite(u)):
            return
        if self.level:
            self.s = np.clip(self.s + u, self.s_lo, self.s_hi)  # FPI eq. (3), clipped to the range
            return
        if not (np.all(np.isfinite(z)) and np.all(np.isfinite(zn))):
            return
        self.model.update(u, zn - z)
        if self.zh is not None:
            self.pred = self.zh + self.model.jacobian() @ u
            self.pred_var = self.ph + self.model.predicted_var(u)

    def notify_reset(self, phases: NDArray[np.bool_]) -> None:
        reset = np.asarray(phases, dtype=bool).reshape(N_PHASES)
        if self.config.fall_memory and self.level and reset.all() and self.last_u is not None:
            self._remember_fall(np.clip(self.s + self.last_u, self.s_lo, self.s_hi))
        self.last_u = None
        mask = np.repeat(reset, N_ACTION)
        self.s[mask] = 0.0  # those phases are back at the initial impedance
        self.restart = True  # the impedance jumped back: the state estimate starts again
        self.tr_pred = None
        self.averaging = []  # the held measurements were of the impedance before the reset

    def stats(self) -> dict[str, Any]:
        return {
            "model_updates": self.model.updates,
            "steps": self.steps,
            "holds": self.holds,
            "shortened_steps": self.shortened,
            "filter_restarts": self.filter_restarts,
            "step_scales": list(self.step_scales),
            **({"radius": self.radius} if self.config.trust_region or self.config.ratio_trust_region else {}),
            **({"falls_remembered": len(self.fall_dirs)} if self.config.fall_memory else {}),
            "noise_sd_tol": [float(v) for v in np.sqrt(self.model.sigma2)],
            "prior": self.has_prior,
            **({"level_jumps": self.model.jumps} if self.config.level_jump_gate else {}),
        }

    # -- internals -----------------------------------------------------------
    def _estimate(self, z: Array) -> Array:
        """The filtered state (Kalman filter on the model's prediction), or the measurement."""
        r = 0.5 * self.model.sigma2  # measurement noise: half the innovation of a difference
        if not self.config.filter or self.restart or self.zh is None or self.pred is None:
            self.zh, self.ph = z.copy(), r.copy()
            self.restart = False
            self.pred = None
            return self.zh
        prior_var = self.pred_var + 1e-6
        nu = z - self.pred
        if np.any(nu * nu > self.config.gate**2 * (prior_var + r)):
            self.filter_restarts += 1
            self.zh, self.ph = z.copy(), r.copy()
        else:
            k = prior_var / (prior_var + r)
            self.zh = self.pred + k * nu
            self.ph = (1.0 - k) * prior_var
        self.pred = None
        return self.zh

    def _newton_step(self, zh: Array) -> Array:
        """The cautious damped Gauss-Newton step over the trust region |u_i| <= 1."""
        c = self.config
        g = self.model.jacobian()
        h = g.T @ g + c.damping * np.eye(N_U) + c.caution * self.model.uncertainty() + 1e-9 * np.eye(N_U)
        grad = g.T @ zh
        bound = np.full(N_U, self.radius) / (c.gain if c.full_boundary_step else 1.0)
        u = box_qp(h, grad, -bound, bound)
        return np.asarray(c.gain * u, dtype=float)

    def _dither(self, rng: np.random.Generator) -> Array:
        c = self.config
        signs = rng.choice((-1.0, 1.0), size=N_U)
        if self.model.updates < self.identify:
            return np.asarray(c.dither_initial * signs, dtype=float)
        factor = np.maximum(self.model.uncertainty_factor(), c.dither_floor)
        return np.asarray(self.dither_late * factor * signs, dtype=float)

    def _shorten(self, zh: Array, u: Array) -> Array:
        """Halve the step while its predicted state leaves the safety margin where it makes it worse."""
        c = self.config
        limit = c.safety_fraction * self.safety_z
        du = self.model.jacobian() @ u
        sd = c.safety_sigmas * np.sqrt(self.model.predicted_var(u))
        a_zh = np.abs(zh)
        scale = 1.0
        for _ in range(c.shorten_max + 1):
            a_pred = np.abs(zh + scale * du)
            worse = (a_pred + scale * sd > limit) & (a_pred > a_zh)
            if not worse.any():
                self.step_scales.append(scale)
                return u if scale == 1.0 else scale * u
            scale *= 0.5
            self.shortened += 1
        self.step_scales.append(0.0)
        return np.zeros(N_U)

    def _resize_radius(self, *, shrink: bool, grow: bool) -> None:
        """A trust-region rule's verdict on the last step: halve the step bound (to 1/8 of the
        action bound at least) or double it (to the action bound at most)."""
        if shrink:
            self.radius = max(self.radius * 0.5, 0.125)
        elif grow:
            self.radius = min(self.radius * 2.0, 1.0)

    def _remember_fall(self, s_fall: Array) -> None:
        """A fall at offset ``s_fall``: from now on stay within ``fall_memory`` of its distance
        along its direction (a fall at the initial impedance itself teaches nothing)."""
        norm = float(np.linalg.norm(s_fall))
        if norm < 1e-9:
            return
        self.fall_dirs.append(s_fall / norm)
        self.fall_limits.append(self.config.fall_memory * norm)

    def _avoid_falls(self, u: Array) -> Array:
        """Project the step so that the next offset keeps short of every remembered fall
        (cyclic projections onto the half-spaces ``s . d <= limit``; a few sweeps)."""
        if not self.fall_dirs:
            return u
        nxt = self.s + u
        for _ in range(5):
            moved = False
            for d, lim in zip(self.fall_dirs, self.fall_limits, strict=True):
                over = float(nxt @ d) - lim
                if over > 1e-12:
                    nxt = nxt - over * d
                    moved = True
            if not moved:
                break
        return np.asarray(np.clip(nxt - self.s, -1.0, 1.0), dtype=float)


def build(config: NewtonConfig, ctx: BuildContext) -> Tuner:
    prior = None
    if config.prior_file:
        key = f"newton-prior:{config.prior_file}"
        if key not in ctx.cache:
            ctx.cache[key] = load_prior(config.prior_file)
        prior = ctx.cache[key]
    bounds = None
    if ctx.initial is not None:
        step = ctx.problem.max_step().reshape(N_U)
        i0 = ctx.initial.to_array().reshape(N_U)
        r = ctx.problem.impedance_range
        bounds = ((r.low().reshape(N_U) - i0) / step, (r.high().reshape(N_U) - i0) / step)
    return NewtonTuner(config, ctx.problem.tolerance(), prior, offset_bounds=bounds,
                       safety_box=ctx.problem.safety_box())


def artefacts(tuner: Tuner) -> dict[str, Any]:
    if not isinstance(tuner, NewtonTuner):
        return {}
    return {"model": tuner.model.to_dict()}


SPEC = TunerSpec(
    name="newton",
    summary="joint data-driven Newton tuner: RLS model of the 8 features' response to the 12 parameters, "
            "cautious Gauss-Newton steps inside the safety box (optional population prior)",
    config_type=NewtonConfig,
    build=build,
    artefacts=artefacts,
    r_x=(1.0, 1.0),
    r_u=(0.1, 0.2, 0.1),
    pretrain="kneetune.experiment.prior:pretrain_prior",  # runs tuning trials on a population of subjects
    bench=(("newton", lambda c: c), ("newton-joint", lambda c: dataclasses.replace(c, structure="joint")),
           ("newton-phase", lambda c: dataclasses.replace(c, structure="phase"))),
    tables=("fpi-table3",),
)
