"""Prosthesis-only transition rule: the FSM reads only the prosthesis' own sensors.

The papers' FSM (:class:`~kneetune.controller.fsm.TwoFootRule`) needs the
other foot's load for STF -> STE (other foot off) and STE -> SWF (other foot
strikes).  An Open-Source Leg has a load cell on the prosthesis only, so its
controllers switch on the prosthesis' own axial load, as a fraction of body
weight, together with the knee angle and velocity:

* STF -> STE: knee flexed past ``stance_flexion_min_rad``, flexion stopped
  (rate and its smoothed value <= ``rate_threshold_rad_per_s``) and the own
  foot carries at least ``loaded_fraction`` of body weight (single support:
  the other foot is off the ground);
* STE -> SWF: the own load fell below ``unloading_fraction`` of body weight
  (weight transfer to the other foot after its heel strike);
* SWF -> SWE: as the papers (flexed past ``swing_flexion_min_rad``, flexion
  stopped);
* SWE -> STF: own load above ``heel_strike_fraction`` of body weight.

The default fractions come from the walkers' own-foot load at the two-foot
FSM's transitions (both presets, nominal impedance, docs/hardware.md
"Prosthesis-only sensing"): in stance the prosthesis carries 0.7-1.3 body
weight with single-tick dips to 0.4 (contact chatter; the walkers have
almost no double support, the other foot is off at the heel strike); at the
other foot's heel strike its load drops within one or two ticks to 0-0.4
body weight; at its own heel strike it jumps from 0 to over 20 body weights.
So 0.3, 0.2 and 0.05 body weight put the transitions on or next to the
papers' FSM's ticks with margin for a real load cell's noise.
Flexion positive, radians, loads in N (own-foot load = -Fz of the OSL load cell).

The Open-Source Leg's own walking FSM (knee and ankle, switching on the load
cell, the ankle angle and the knee angle and rate) is :class:`OslImpedanceController`
with :class:`OslRule`; its ``transition_rule`` (``all``, the Open-Source Leg's
example; ``any``, MyoSuite's controller) is described in docs/myosuite.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal, get_args

from kneetune.controller.fsm import leaves_swing_flexion
from kneetune.impedance import Impedance, PhaseImpedance
from kneetune.phases import FsmThresholds, Phase


@dataclass(frozen=True)
class ProsthesisThresholds:
    """Thresholds of the prosthesis-only rule; loads as fractions of body weight."""

    body_weight_n: float
    """Body weight of the user [N] (mass x 9.81)."""
    stance_flexion_min_rad: float = math.radians(5.0)
    swing_flexion_min_rad: float = math.radians(10.0)
    rate_threshold_rad_per_s: float = 0.08
    loaded_fraction: float = 0.30
    """STF -> STE needs at least this fraction of body weight on the prosthesis."""
    unloading_fraction: float = 0.20
    """STE -> SWF when the prosthesis' load falls below this fraction of body weight."""
    heel_strike_fraction: float = 0.05
    """SWE -> STF when the prosthesis' load rises above this fraction of body weight."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.body_weight_n) and self.body_weight_n > 0):
            raise ValueError(f"body_weight_n = {self.body_weight_n} must be a positive number of newtons")
        for name in ("loaded_fraction", "unloading_fraction", "heel_strike_fraction"):
            v = getattr(self, name)
            if not (math.isfinite(v) and 0.0 < v < 2.0):
                raise ValueError(f"prosthesis FSM {name} = {v} must be in (0, 2) (fraction of body weight)")
        if self.heel_strike_fraction >= self.unloading_fraction:
            raise ValueError(
                f"heel_strike_fraction = {self.heel_strike_fraction} must be below "
                f"unloading_fraction = {self.unloading_fraction}"
            )

    @classmethod
    def for_body(cls, mass_kg: float, base: FsmThresholds | None = None, **fractions: float) -> ProsthesisThresholds:
        """Thresholds for a user of ``mass_kg``, angles and rate from ``base`` (the papers' defaults)."""
        b = base or FsmThresholds()
        return cls(
            body_weight_n=9.80665 * mass_kg,
            stance_flexion_min_rad=b.stance_flexion_min_rad,
            swing_flexion_min_rad=b.swing_flexion_min_rad,
            rate_threshold_rad_per_s=b.rate_threshold_rad_per_s,
            **fractions,
        )


class ProsthesisOnlyRule:
    """:class:`~kneetune.controller.fsm.TransitionRule` on the prosthesis' own sensors only.

    ``other_n`` is ignored: the rule never reads the other foot.
    """

    def __init__(self, thresholds: ProsthesisThresholds) -> None:
        t = thresholds
        self.thresholds = t
        self._loaded = t.loaded_fraction * t.body_weight_n
        self._unloaded = t.unloading_fraction * t.body_weight_n
        self._strike = t.heel_strike_fraction * t.body_weight_n
        self._swing = FsmThresholds(
            swing_flexion_min_rad=t.swing_flexion_min_rad, rate_threshold_rad_per_s=t.rate_threshold_rad_per_s
        )

    def leaves(
        self, phase: int, knee_rad: float, rate: float, smooth: float, own_n: float, other_n: float
    ) -> bool:
        del other_n
        t = self.thresholds
        if phase == 0:
            return (
                knee_rad > t.stance_flexion_min_rad
                and rate <= t.rate_threshold_rad_per_s
                and smooth <= t.rate_threshold_rad_per_s
                and own_n >= self._loaded
            )
        if phase == 1:
            return own_n < self._unloaded
        if phase == 2:
            return leaves_swing_flexion(self._swing, knee_rad, rate, smooth)
        return own_n > self._strike


# --- the Open-Source Leg's walking FSM (knee and ankle, load cell and joint encoders) ---------------------------

#: how a transition with two conditions fires: ``all`` needs both (the Open-Source Leg's walking example),
#: ``any`` needs one (MyoSuite's ``State.check_transition``)
TransitionRuleName = Literal["all", "any"]
TRANSITION_RULES: tuple[str, ...] = get_args(TransitionRuleName)


@dataclass(frozen=True)
class OslThresholds:
    """Transition thresholds of the Open-Source Leg's 4-phase walking FSM (early stance, late stance,
    early swing, late swing = STF, STE, SWF, SWE); loads as fractions of body weight.

    Defaults: the opensourceleg walking example, which MyoSuite's ``MyoOSLController`` copies
    (docs/myosuite.md).  ``transition_rule`` decides the two transitions with two conditions
    (STF -> STE: load and ankle angle; SWF -> SWE: knee angle and knee rate): ``all`` (default, the
    example) needs both, ``any`` (MyoSuite) either.  SWE -> STF fires on either condition under both
    rules, as in the example and in MyoSuite; STE -> SWF has one condition.  All comparisons are
    strict, as in both.
    """

    body_weight_n: float
    """Body weight [N] the load fractions refer to (MyoSuite: model mass x 9.81)."""
    stance_load_fraction: float = 0.25
    """STF -> STE: load above this fraction of body weight ..."""
    stance_ankle_rad: float = math.radians(6.0)
    """... and/or ankle dorsiflexed past this angle."""
    unloading_fraction: float = 0.15
    """STE -> SWF: load below this fraction of body weight."""
    swing_knee_rad: float = math.radians(50.0)
    """SWF -> SWE: knee flexed past this angle ..."""
    swing_knee_rate_rad_per_s: float = math.radians(3.0)
    """... and/or knee rate below this (flexion slowing to a stop)."""
    heel_strike_fraction: float = 0.40
    """SWE -> STF: load above this fraction of body weight ..."""
    heel_strike_knee_rad: float = math.radians(30.0)
    """... or knee extended below this angle."""
    transition_rule: TransitionRuleName = "all"

    def __post_init__(self) -> None:
        if not (math.isfinite(self.body_weight_n) and self.body_weight_n > 0):
            raise ValueError(f"body_weight_n = {self.body_weight_n} must be a positive number of newtons")
        if self.transition_rule not in TRANSITION_RULES:
            raise ValueError(f"transition_rule = {self.transition_rule!r} must be one of {', '.join(TRANSITION_RULES)}")
        for name in ("stance_load_fraction", "unloading_fraction", "heel_strike_fraction"):
            v = getattr(self, name)
            if not (math.isfinite(v) and 0.0 < v < 2.0):
                raise ValueError(f"OSL FSM {name} = {v} must be in (0, 2) (fraction of body weight)")
        for name in ("stance_ankle_rad", "swing_knee_rad", "swing_knee_rate_rad_per_s", "heel_strike_knee_rad"):
            v = getattr(self, name)
            if not math.isfinite(v):
                raise ValueError(f"OSL FSM {name} = {v} is not finite")

    @classmethod
    def for_mass(cls, mass_kg: float, *, gravity_m_per_s2: float = 9.81, **fields: Any) -> OslThresholds:
        """Thresholds for a user of ``mass_kg`` (MyoSuite's g = 9.81 by default)."""
        return cls(body_weight_n=gravity_m_per_s2 * mass_kg, **fields)


class OslRule:
    """When the Open-Source Leg's walking FSM leaves a phase (pure predicate over one sample)."""

    def __init__(self, thresholds: OslThresholds) -> None:
        t = thresholds
        self.thresholds = t
        self._any = t.transition_rule == "any"
        self._stance_load = t.stance_load_fraction * t.body_weight_n
        self._unload = t.unloading_fraction * t.body_weight_n
        self._strike_load = t.heel_strike_fraction * t.body_weight_n

    def leaves(self, phase: int, knee_rad: float, knee_rate: float, ankle_rad: float, load_n: float) -> bool:
        t = self.thresholds
        if phase == 0:
            a, b = load_n > self._stance_load, ankle_rad > t.stance_ankle_rad
            return (a or b) if self._any else (a and b)
        if phase == 1:
            return load_n < self._unload
        if phase == 2:
            a, b = knee_rad > t.swing_knee_rad, knee_rate < t.swing_knee_rate_rad_per_s
            return (a or b) if self._any else (a and b)
        return load_n > self._strike_load or knee_rad < t.heel_strike_knee_rad


#: MyoSuite's OSL actuator peaks (gear x control range: 49.4 x 2.88, 58.4 x 2.88) [N m]
OSL_KNEE_PEAK_NM = 142.272
OSL_ANKLE_PEAK_NM = 168.192


class OslImpedanceController:
    """The Open-Source Leg's knee-and-ankle FSM impedance controller.

    One :meth:`update` per control tick (the caller keeps the clock): at most one transition, then both
    joints' torques ``-(K (theta - theta_e) + B omega)`` with the new phase's gains, clipped to the
    actuator peaks.  The knee's impedance is the one being tuned (:meth:`set_knee_impedance`, from the
    next update); the ankle's is fixed.  Angles flexion/dorsiflexion positive [rad], load = axial
    compression of the prosthesis' load cell [N].
    """

    def __init__(
        self,
        knee: Impedance,
        ankle: Impedance,
        thresholds: OslThresholds,
        *,
        initial_phase: Phase = Phase.STF,
        knee_peak_nm: float = OSL_KNEE_PEAK_NM,
        ankle_peak_nm: float = OSL_ANKLE_PEAK_NM,
    ) -> None:
        for name, v in (("knee_peak_nm", knee_peak_nm), ("ankle_peak_nm", ankle_peak_nm)):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} = {v} must be a positive number of N m")
        self.rule = OslRule(thresholds)
        self._knee = _gains(knee)
        self._ankle = _gains(ankle)
        self._pending: tuple[tuple[float, float, float], ...] | None = None
        self._peaks = (knee_peak_nm, ankle_peak_nm)
        self._initial = int(initial_phase)
        self.reset()

    def reset(self, phase: Phase | None = None) -> None:
        self._phase = self._initial if phase is None else int(phase)
        self._torques = (0.0, 0.0)
        self._transitioned = False

    @property
    def phase_index(self) -> int:
        return self._phase

    @property
    def phase(self) -> Phase:
        return Phase(self._phase)

    @property
    def transitioned(self) -> bool:
        """Whether the last update changed phase."""
        return self._transitioned

    @property
    def torques_nm(self) -> tuple[float, float]:
        """(knee, ankle) torques of the last update [N m]."""
        return self._torques

    def set_knee_impedance(self, impedance: Impedance) -> None:
        """Use ``impedance`` for the knee from the next update on (validated by the caller)."""
        self._pending = _gains(impedance)

    def update(
        self, knee_rad: float, knee_rate: float, ankle_rad: float, ankle_rate: float, load_n: float,
        *, transition_ankle_rad: float | None = None,
    ) -> tuple[float, float]:
        """(knee, ankle) torque commands [N m] for this tick's sensor readings.

        ``transition_ankle_rad``: the ankle angle the transition rule reads, where it is not the
        joint's own (a test stand that replays a recorded gait to the FSM)."""
        if self._pending is not None:
            self._knee, self._pending = self._pending, None
        p = self._phase
        rule_ankle = ankle_rad if transition_ankle_rad is None else transition_ankle_rad
        leave = self.rule.leaves(p, knee_rad, knee_rate, rule_ankle, load_n)
        if leave:
            p = (p + 1) % 4
            self._phase = p
        self._transitioned = leave
        tk = _clipped(self._knee[p], knee_rad, knee_rate, self._peaks[0])
        ta = _clipped(self._ankle[p], ankle_rad, ankle_rate, self._peaks[1])
        if not (math.isfinite(tk) and math.isfinite(ta)):
            raise ValueError(
                f"non-finite OSL torque (knee {knee_rad}, {knee_rate}; ankle {ankle_rad}, {ankle_rate}): "
                "the sensor readings are not finite"
            )
        self._torques = (tk, ta)
        return self._torques


def _gains(impedance: Impedance) -> tuple[tuple[float, float, float], ...]:
    return tuple((p.stiffness_nm_per_rad, p.damping_nms_per_rad, p.equilibrium_rad) for p in impedance.phases)


def _clipped(gains: tuple[float, float, float], theta: float, omega: float, peak: float) -> float:
    k, b, eq = gains
    torque = -(k * (theta - eq) + b * omega)
    return peak if torque > peak else (-peak if torque < -peak else torque)


def _deg_rows(rows: tuple[tuple[float, float, float], ...]) -> Impedance:
    return Impedance(tuple(PhaseImpedance(k, b, math.radians(d)) for k, b, d in rows))  # type: ignore[arg-type]


#: the opensourceleg walking example's knee impedance, which MyoSuite's OSL controller uses by default
#: (K [N m/rad], B [N m s/rad], theta_e [deg] in STF, STE, SWF, SWE)
OSL_DEFAULT_KNEE = _deg_rows(((99.372, 3.180, 5.0), (99.372, 1.272, 8.0), (39.749, 0.063, 60.0), (15.899, 3.816, 5.0)))
#: the same for the ankle (dorsiflexion positive)
OSL_DEFAULT_ANKLE = _deg_rows(((19.874, 0.0, -2.0), (79.498, 0.063, -20.0), (7.949, 0.0, 25.0), (7.949, 0.0, 15.0)))
