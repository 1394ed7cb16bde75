"""The ``myosuite`` engines as :class:`~kneetune.sim.simulator.Simulator` s: ``walk`` as on the other engines.

Two engines on MyoSuite's OSL model (:mod:`kneetune.sim.myosuite_backend`):

* ``myosuite``: the model walks, pelvis held to the sagittal plane, hips and
  intact leg on the recorded gait;
* ``myosuite-bench``: the test stand, pelvis fixed 1 m up, the feet
  swinging free; the FSM's load cell and its transition ankle angle replay
  the recorded gait, so the FSM runs its four phases on the hip's clock
  while the OSL knee swings under its own impedance (docs/myosuite.md).

Both walk the model's own subject, :func:`myosuite_subject` (the OSL's
default knee impedance as nominal; the ``--subject`` of a command is not
used).  Episodic walks start at the nominal heel strike: the state just
before the prosthetic heel strike that starts cycle ``LEAD_IN_CYCLES`` of a
walk at the nominal impedance.  The recorded gait is one cycle: gait
variability is not modelled (a variation other than the nominal is refused).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from kneetune.controller.prosthesis_fsm import OSL_DEFAULT_KNEE, TransitionRuleName
from kneetune.features import GaitCycle
from kneetune.impedance import Impedance, ImpedanceRange
from kneetune.sim.myosuite_backend import MyoOslWalker, OslTrace, OslWalk, _State
from kneetune.sim.results import EpisodeStart, EvaluationMode, WalkResult
from kneetune.subjects.model import Subject
from kneetune.subjects.variation import NOMINAL_GAIT, GaitVariation

#: cycles walked at the nominal impedance before the heel strike that episodic walks start from
LEAD_IN_CYCLES = 2
#: admissible knee impedance: factors of the OSL defaults (K, B) and offsets [deg] (theta_e), the same in
#: every phase; chosen wide, not from a feasibility scan
MYOSUITE_RANGE = ((0.3, 3.0, 0.3, 3.0, -15.0, 15.0),) * 4

ENGINES: tuple[str, ...] = ("myosuite", "myosuite-bench")


def myosuite_subject(engine: str = "myosuite") -> Subject:
    """The subject of MyoSuite's OSL model: the OSL's default knee impedance (nominal and intact), its range.

    The walker fields a :class:`~kneetune.subjects.model.Subject` carries (segments, hip trajectory,
    contact) are the tutorial's and unused here: the model and its gait are MyoSuite's."""
    from kneetune.subjects.presets import tutorial

    if engine not in ENGINES:
        raise ValueError(f"unknown MyoSuite engine {engine!r}; expected one of {', '.join(ENGINES)}")
    where = "on a test stand" if engine == "myosuite-bench" else "walking"
    return dataclasses.replace(
        tutorial(), name=engine, nominal_impedance=OSL_DEFAULT_KNEE, intact_impedance=OSL_DEFAULT_KNEE,
        impedance_range=ImpedanceRange.relative(OSL_DEFAULT_KNEE, MYOSUITE_RANGE),
        description=f"MyoSuite's MyoLeg with an Open-Source Leg (transfemoral right), {where}",
        control_rate_hz=1000.0,
    )


class MyoSuiteSimulator:
    """:class:`~kneetune.sim.simulator.Simulator` over :class:`~kneetune.sim.myosuite_backend.MyoOslWalker`."""

    def __init__(
        self,
        engine: str = "myosuite",
        *,
        start: EpisodeStart = EpisodeStart.HEEL_STRIKE,
        measure_intact: bool = False,
        transition_rule: TransitionRuleName = "all",
    ) -> None:
        self._subject = myosuite_subject(engine)
        self._walker = MyoOslWalker(bench=engine == "myosuite-bench", transition_rule=transition_rule)
        self._start = EpisodeStart(start)
        self._heel_strike: _State | str | None = None
        self.last_walk: OslWalk | None = None
        del measure_intact  # the intact knee is driven: it has no cycles of its own to measure

    @property
    def backend(self) -> str:
        return self._walker.name

    @property
    def subject(self) -> Subject:
        return self._subject

    @property
    def walker(self) -> MyoOslWalker:
        return self._walker

    def close(self) -> None:
        """Nothing to release (the model lives in this process)."""

    def nominal_heel_strike(self) -> _State | str:
        """The state just before the nominal heel strike, or why the nominal impedance reaches none."""
        if self._heel_strike is None:
            walk, st = self._walker.run(self._subject.nominal_impedance, cycles=LEAD_IN_CYCLES + 1,
                                        capture_heel_strike=LEAD_IN_CYCLES + 1)
            self._heel_strike = st if st is not None else (
                f"the nominal impedance reaches no heel strike to start from ({walk.fall_reason})")
        return self._heel_strike

    def walk(
        self,
        impedance: Impedance,
        *,
        cycles: int = 1,
        mode: EvaluationMode = EvaluationMode.EPISODIC,
        variation: GaitVariation | None = None,
        keep_traces: bool = False,
        schedule: Any = None,
        measure_intact: bool | None = None,
    ) -> WalkResult:
        """See :meth:`kneetune.sim.simulator.Simulator.walk` (traces: :attr:`last_walk` keeps the last one)."""
        del keep_traces, measure_intact
        if isinstance(cycles, bool) or not isinstance(cycles, int) or not 1 <= cycles <= 100_000:
            raise ValueError(f"cycles = {cycles!r} must be an integer in [1, 100000]")
        if variation is not None and variation != NOMINAL_GAIT:
            raise ValueError("the myosuite engines follow one recorded gait cycle: gait variability is not modelled")
        mode = EvaluationMode(mode)
        self._subject.impedance_range.validate(impedance)
        s = self._subject
        if mode is EvaluationMode.CONTINUOUS:
            w, _ = self._walker.run(impedance, cycles=cycles, schedule=schedule)
            self.last_walk = w
            return self._result(mode, w.cycles[:cycles], w.fell, w.fall_reason, w.wall_s)
        if schedule is not None:
            raise ValueError("an impedance schedule needs --mode continuous")
        out: list[GaitCycle] = []
        wall = 0.0
        for _ in range(cycles):
            if self._start is EpisodeStart.HEEL_STRIKE:
                st = self.nominal_heel_strike()
                if isinstance(st, str):
                    return self._result(mode, [], True, st, wall)
                w, _ = self._walker.run(impedance, cycles=1, start=st)
            else:
                w, _ = self._walker.run(impedance, cycles=s.measured_cycle + 1)
            self.last_walk = w
            wall += w.wall_s
            need = 1 if self._start is EpisodeStart.HEEL_STRIKE else s.measured_cycle + 1
            if w.fell or len(w.cycles) < need:
                return self._result(mode, out, True, w.fall_reason or "measured cycle incomplete", wall)
            out.append(w.cycles[need - 1])
        return self._result(mode, out, False, None, wall)

    def _result(self, mode: EvaluationMode, cycles: list[GaitCycle], fell: bool, reason: str | None,
                wall: float) -> WalkResult:
        return WalkResult(backend=self.backend, subject=self._subject.name, mode=mode, cycles=tuple(cycles),
                          fell=fell, fall_reason=reason, wall_s=wall)


def make_myosuite_simulator(engine: str, subject: Subject | None = None, **options: Any) -> MyoSuiteSimulator:
    """The registry's entry: ``subject`` is not used (the model has its own, :func:`myosuite_subject`)."""
    del subject
    return MyoSuiteSimulator(engine, **{k: v for k, v in options.items() if k in ("start", "measure_intact")})


def cycle_rate(walk: OslWalk) -> float:
    """Simulated gait cycles per wall-clock second of a walk."""
    return len(walk.cycles) / walk.wall_s if walk.wall_s > 0 else math.nan


__all__ = ["ENGINES", "MyoSuiteSimulator", "OslTrace", "make_myosuite_simulator", "myosuite_subject"]
