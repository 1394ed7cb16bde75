"""A tuning trial as an environment: ``reset`` / ``step`` over a walking subject.

:class:`TuningEnv` owns what the papers' protocol does between two tuner
decisions (FPI Section V-A, dHDP Table I, the authors' programs):

1. the impedance ``I_k`` is walked for ``cycles_per_update`` gait cycles
   (each a measurement of the :class:`~kneetune.sim.simulator.Simulator`: a
   fresh episodic cycle by default, or a cycle on a real or virtual leg;
   with human variability each cycle walks its own gait variation) and the
   features are averaged;
2. the scaled state ``x_k`` (:mod:`kneetune.task.problem`) plus sensor
   noise is what the tuner, the success test and the safety test see;
3. **safety**: a fall resets all four phases to the trial's initial
   impedance ``I_0``; a phase outside its safety box resets that phase (or
   all four, :class:`~kneetune.task.protocol.ProtocolConfig`); the reset
   impedance is walked at once (the tuner acts on its state);
4. **success** (:mod:`kneetune.task.success`) ends the trial
   (``terminated``); ``max_cycles`` gait cycles end it too (``truncated``).

:meth:`TuningEnv.step` takes the tuner's scaled action ``u_k`` (4 x 3) for
the last observation: it is clipped to ``|u_i| <= 1`` (a non-finite
component holds that phase's impedance and is counted as a tuner failure),
scaled by ``inside_action_scale`` in phases inside their tolerance, costed
(``U_k = x_k' R_x x_k + u_k' R_u u_k``), perturbed by actuator noise,
clipped again and applied: ``I_{k+1} = clip(I_k + u_k step)`` to the
admissible range.  Nothing outside that range is ever walked (checked before
every walk).

The per-phase cost vector is returned as the cost; ``info`` holds the
action as applied (``action``), the measured consequence (``next_state``,
saturated at the safety box with ``saturate_states``), whether that
transition may be learnt from (``learn``: not after a fall), the phases
reset (``reset_phases``), the event, the impedance, and the per-phase
inside and convergence flags.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from kneetune.features import GaitCycle, KneeFeatures
from kneetune.impedance import Impedance
from kneetune.sim.simulator import Simulator
from kneetune.task.noise import NoiseModel, NoiseSpec
from kneetune.task.observation import ACTION_SHAPE, STATE_SHAPE
from kneetune.task.problem import TuningProblem
from kneetune.task.protocol import (
    EVENT_FALL,
    EVENT_OK,
    EVENT_SAFETY,
    EVENT_START,
    EVENT_SUCCESS,
    ProtocolConfig,
    ResetRule,
    TrialRecord,
)
from kneetune.task.success import SuccessTracker
from kneetune.task.targets import Target

Array = NDArray[np.float64]
Info = dict[str, Any]

_NAN4 = np.full(4, math.nan)


class TargetTask(Protocol):
    """A target measured with every update, and a goal beyond one convergence
    (the tracking scenarios of the dHDP paper, :mod:`kneetune.task.tracking`).

    Without a task the environment regulates towards ``problem.target``."""

    def begin(self) -> None:
        """A trial starts (called by :meth:`TuningEnv.reset` before the first walk)."""
        ...

    def target(self, cycles: Sequence[GaitCycle]) -> Target | None:
        """The target of the update whose measured cycles are ``cycles`` (None: it could
        not be measured; the update counts as a fall)."""
        ...

    def after_update(self, cycles_run: int, converged: bool) -> tuple[bool, bool]:
        """After each measured update (``converged``: all four phases have met the success
        window since the last restart of the windows): ``(trial succeeded, restart the
        success windows)``."""
        ...


@dataclass
class _Trial:
    """The state of the trial under way."""

    initial: Impedance
    impedance: Impedance  #: in force: the one the last observation was measured with
    noise: NoiseModel
    success: SuccessTracker
    record: TrialRecord
    obs: Array = field(default_factory=lambda: np.full(STATE_SHAPE, math.nan))
    partial_reset_last: bool = False
    done: bool = False


class TuningEnv:
    """One subject, problem, protocol and noise condition; a trial per :meth:`reset`."""

    def _reset_impedance(self, initial: Impedance, failed: Impedance | None = None) -> Impedance:
        """What a safety reset returns to: the trial's initial impedance, or the task's version of it
        where the task has one (``reset_impedance``: e.g. the footed walker's time-scaled to the pace
        walked, :meth:`kneetune.task.tracking.ScenarioTask.reset_impedance`).  ``failed``: the
        impedance just walked was itself a reset's and needs a reset again (the task may then
        return another one that it knows to be safe)."""
        at = getattr(self.task, "reset_impedance", None)
        return initial if at is None else self.problem.impedance_range.clip(at(initial, failed))

    def _note_safe(self, impedance: Impedance) -> None:
        """Tell the task (if it keeps them) that ``impedance`` walked an update without a fall and
        inside the safety box."""
        note = getattr(self.task, "note_safe", None)
        if note is not None:
            note(impedance)

    def __init__(
        self,
        sim: Simulator,
        problem: TuningProblem,
        protocol: ProtocolConfig | None = None,
        noise: NoiseSpec | None = None,
        task: TargetTask | None = None,
    ) -> None:
        self.sim = sim
        self.problem = problem
        self.protocol = protocol or ProtocolConfig()
        self.noise_spec = noise or NoiseSpec()
        self.task = task
        self._trial: _Trial | None = None

    # -- public API --------------------------------------------------------
    @property
    def trial(self) -> _Trial:
        if self._trial is None:
            raise RuntimeError("no trial: call reset() first")
        return self._trial

    @property
    def record(self) -> TrialRecord:
        """The current (or last) trial's record."""
        return self.trial.record

    @property
    def impedance(self) -> Impedance:
        """The impedance now in force (the one the last observation was measured with)."""
        return self.trial.impedance

    def reset(
        self, *, initial: Impedance, seed: int | np.random.SeedSequence | None = None
    ) -> tuple[Array, Info]:
        """Start a trial at ``initial`` (validated against the admissible range); ``seed``
        seeds the noise.  Walks ``initial`` and returns its observed state (4, 2)."""
        self.problem.impedance_range.validate(initial)
        p = self.protocol
        self._trial = _Trial(
            initial=initial,
            impedance=initial,
            noise=NoiseModel(self.noise_spec, self.problem.tolerance(), np.random.default_rng(seed)),
            success=SuccessTracker(p.success_criterion, p.success_window, p.success_required),
            record=TrialRecord(initial_impedance=initial, criterion=p.success_criterion),
        )
        if self.task is not None:
            self.task.begin()
        return self._observe(self._trial, EVENT_START)

    def step(self, action: Array) -> tuple[Array, Array, bool, bool, Info]:
        """Apply the tuner's scaled action (4, 3) for the last observation, walk, observe.

        Returns ``(obs, cost, terminated, truncated, info)``; ``cost`` is the stage
        cost per phase (4,) of the last observation and the applied action.
        """
        t = self.trial
        if t.done:
            raise RuntimeError("the trial is over: call reset() to start a new one")
        problem, rec = self.problem, t.record
        u = np.array(action, dtype=float)
        if u.shape != ACTION_SHAPE:
            raise ValueError(f"action must have shape {ACTION_SHAPE}, got {u.shape}")
        bad = ~np.all(np.isfinite(u), axis=1)
        if bad.any():
            rec.tuner_failures += 1
            u[bad] = 0.0  # a tuner failure holds that phase's impedance
        u = problem.clip_action(u)
        if self.protocol.inside_action_scale != 1.0:
            u[problem.inside_tolerance(t.obs)] *= self.protocol.inside_action_scale
        x = t.obs
        cost = problem.cost(x, u)
        rec.action[-1] = u
        rec.cost[-1] = cost
        t.impedance = problem.apply(t.impedance, problem.clip_action(t.noise.actuator(u)))
        nxt, info = self._observe(t, EVENT_OK)
        info["action"] = u
        info["cost_terms"] = {
            "state": (x * x) @ np.asarray(problem.stage_cost.r_x),
            "action": (u * u) @ np.asarray(problem.stage_cost.r_u),
        }
        return nxt, cost, bool(info["terminated"]), bool(info["truncated"]), info

    # -- internals ---------------------------------------------------------
    def _observe(self, t: _Trial, event: str) -> tuple[Array, Info]:
        """Walk the impedance in force and record the update, then apply safety resets
        (the reset impedance is walked at once, as often as needed) and the success
        test; returns the observation the tuner acts on next."""
        problem, p, rec = self.problem, self.protocol, t.record
        info: Info = {"terminated": False, "truncated": False}
        all_reset = np.zeros(4, dtype=bool)
        first = True
        walked_reset = False  # the impedance in force is the one the last reset returned to
        while True:
            x, fell = self._measure_update(t, event)
            if first:
                # the measured consequence of the last action: what the tuner learns from
                info["next_state"] = np.clip(x, -1.0, 1.0) if p.saturate_states else x.copy()
                info["learn"] = not fell
                first = False
            reset = np.zeros(4, dtype=bool)
            if fell:
                reset[:] = True
                rec.falls += 1
                rec.event[-1] = EVENT_FALL
            else:
                violating = ~problem.inside_safety(x)
                if violating.any():
                    escalate = p.reset == ResetRule.ALL or (p.reset_escalation and t.partial_reset_last)
                    reset = np.ones(4, dtype=bool) if escalate else violating
                    rec.event[-1] = EVENT_SAFETY
            rec.reset_phases[-1] = reset
            met = t.success.update(rec.phase_inside[-1], rec.cycles_run)
            if self.task is not None:
                met, restart = self.task.after_update(rec.cycles_run, met)
                if restart:
                    t.success = SuccessTracker(p.success_criterion, p.success_window, p.success_required)
            if met:
                rec.success = True
                rec.tuning_cycles = t.success.success_cycle if self.task is None else rec.cycles_run
                rec.event[-1] = EVENT_SUCCESS
                info["terminated"] = True
                break
            budget = rec.cycles_run + p.cycles_per_update <= p.max_cycles
            if not reset.any():
                t.partial_reset_last = False
                self._note_safe(t.impedance)
                info["truncated"] = not budget
                break
            rec.resets += 1
            rec.phase_resets += reset.astype(np.int64)
            all_reset |= reset
            arr = t.impedance.to_array()
            back = self._reset_impedance(t.initial, t.impedance if walked_reset else None)
            arr[reset] = back.to_array()[reset]
            t.impedance = Impedance.from_array(arr)
            walked_reset = True
            t.partial_reset_last = not reset.all()
            if not fell:
                hears = getattr(self.sim, "notify_safety_reset", None)
                if callable(hears):  # kneetune.sim.simulator.HearsResets
                    hears(reset.copy())
            if not budget:
                info["truncated"] = True
                break
            event = EVENT_OK  # the reset impedance is walked at once
        rec.phase_converged_cycle = list(t.success.converged_cycle)
        t.obs = x
        t.done = bool(info["terminated"] or info["truncated"])
        info.update({
            "reset_phases": all_reset,
            "event": rec.event[-1],
            "impedance": t.impedance.to_vector(),
            "cycles": rec.cycles_run,
            "inside": rec.phase_inside[-1].copy(),
            "converged": t.success.converged(),
            "phase_converged_cycle": list(t.success.converged_cycle),
            "done": t.done,
        })
        if rec.rendered_impedance:  # a leg: what the device rendered in the last measured update
            info["rendered_impedance"] = rec.rendered_impedance[-1].copy()
        return x, info

    def _measure_update(self, t: _Trial, event: str) -> tuple[Array, bool]:
        """Walk the impedance in force and record one update; (observed state (4, 2), fell)."""
        problem, rec = self.problem, t.record
        imp = t.impedance
        problem.impedance_range.validate(imp)  # invariant: never walk outside the range
        n = self.protocol.cycles_per_update
        peaks, durs, fell, profile, target = _measure(self.sim, problem, imp, n, t.noise, self.task)
        rec.cycles_run += n
        rec.cycle.append(rec.cycles_run)
        rec.impedance.append(imp.to_vector())
        rendered = getattr(self.sim, "rendered_impedance", None)
        if callable(rendered):
            got = rendered()
            rec.rendered_impedance.append(np.full(12, math.nan) if got is None or fell
                                          else np.asarray(got, dtype=float))
        rec.event.append(event)
        rec.action.append(np.full(ACTION_SHAPE, math.nan))
        rec.cost.append(np.full(4, math.nan))
        rec.reset_phases.append(np.zeros(4, dtype=bool))
        if self.task is not None:
            rec.target_peak_rad.append(_NAN4.copy() if target is None else target.peaks())
            rec.target_duration_s.append(_NAN4.copy() if target is None else target.durations())
        if fell:
            x = np.full(STATE_SHAPE, math.nan)
            rec.peak_error_rad.append(_NAN4.copy())
            rec.duration_error_frac.append(_NAN4.copy())
            rec.state.append(x)
            rec.phase_inside.append(np.zeros(4, dtype=bool))
            rec.inside.append(False)
            return x, True
        dp, dd = problem.errors(peaks, durs, target)
        x = np.asarray(t.noise.sensor(problem.scale_state(dp, dd)), dtype=float)
        inside = problem.inside_tolerance(x)
        rec.peak_error_rad.append(np.asarray(dp, dtype=float))
        rec.duration_error_frac.append(np.asarray(dd, dtype=float))
        rec.state.append(x)
        rec.phase_inside.append(inside)
        rec.inside.append(bool(inside.all()))
        if rec.initial_profile_rad is None:
            rec.initial_profile_rad = profile
            rec.initial_target_profile_rad = _profile(target)
        rec.final_profile_rad = profile
        rec.final_target_profile_rad = _profile(target)
        rec.final_impedance = imp
        return x, False


def _profile(target: Target | None) -> Array | None:
    if target is None or target.profile_rad is None:
        return None
    return np.asarray(target.profile_rad, dtype=float)


def _measure(
    sim: Simulator, problem: TuningProblem, imp: Impedance, n: int, noise: NoiseModel,
    task: TargetTask | None = None,
) -> tuple[Array, Array, bool, Array | None, Target | None]:
    """Mean peaks and durations over ``n`` measured cycles; ``fell`` if any fell;
    with a task, the update's target (None without one: ``problem.target``)."""
    if noise.spec.human is None:
        results = [sim.walk(imp, cycles=n)]
    else:
        results = [sim.walk(imp, cycles=1, variation=noise.variation()) for _ in range(n)]
    walked: list[GaitCycle] = []
    for res in results:
        if res.fell or not res.cycles:
            return _NAN4, _NAN4, True, None, None
        walked.extend(res.cycles[:n])
    if len(walked) < n:
        return _NAN4, _NAN4, True, None, None
    target = None
    if task is not None:
        target = task.target(walked)
        if target is None:
            return _NAN4, _NAN4, True, None, None
    cycles: list[KneeFeatures] = [c.prosthetic for c in walked]
    feats = [problem.features_of(c) for c in cycles]
    peaks = np.mean([f[0] for f in feats], axis=0)
    durs = np.mean([f[1] for f in feats], axis=0)
    profile = np.mean([c.profile_rad for c in cycles], axis=0)
    return peaks, durs, False, profile, target
