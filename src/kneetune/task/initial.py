"""Random feasible initial impedances of a run's trials (drawn from seeded generators).

Two rules (``InitialConfig.rule``):

* ``relative`` (default; the authors' programs): each parameter is the
  reference impedance's value times ``1 + U(-spread, spread)`` (spread 0.1),
  clipped to the admissible range; the draw is kept when the subject walks
  and every peak error is within ``1.5 x [7, 5, 6, 4]`` deg (STF, STE, SWF,
  SWE) and every duration error within 5 % of the target gait cycle.
* ``range`` (kneetune's first reading): uniform in ``reference +- spread *
  width / 2`` (``width`` = the admissible range of each parameter), kept when
  the subject walks, every phase is inside the safety bound and at least one
  phase is outside the tolerance.

The reference impedance (the subject's nominal one) only centres the draw;
the tuner never sees it.  :func:`initial_table` draws the table of a run:
trial ``i`` uses its own stream, which depends only on the run seed and
``i``, and the draws are judged on the noise-free nominal gait, so every
tuner and noise condition of a run seed starts trial ``i`` from the same
impedance (paired comparisons).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from enum import StrEnum
from typing import Any

import numpy as np

from kneetune.features import KneeFeatures
from kneetune.impedance import Impedance
from kneetune.sim.simulator import Simulator
from kneetune.task.problem import TuningProblem
from kneetune.validate import check_flag, check_integer, check_number


class InitialRule(StrEnum):
    RELATIVE = "relative"
    RANGE = "range"


@dataclass(frozen=True)
class InitialConfig:
    """How a trial's initial impedance is drawn and accepted."""

    rule: str = "relative"
    """``relative``: reference x (1 + U(-spread, spread)) (the authors); ``range``:
    reference +- spread x range width / 2 (kneetune's first reading)."""
    spread: float = 0.1
    """Relative spread (``relative``) or fraction of the range width (``range``)."""
    accept_peak_deg: tuple[float, float, float, float] = (10.5, 7.5, 9.0, 6.0)
    """``relative``: largest |peak error| accepted per phase [deg] (1.5 x [7, 5, 6, 4])."""
    accept_duration_frac: float = 0.05
    """``relative``: largest |duration error| accepted, a fraction of the target gait cycle."""
    require_outside_tolerance: bool = True
    """Also require at least one phase outside its tolerance (the trial has something
    to tune; not in the authors' rule: with it off, a draw that starts inside every
    tolerance 'succeeds' after the first success window without any tuning)."""
    max_attempts: int = 500
    """Draws tried per trial before giving up (ValueError)."""

    def __post_init__(self) -> None:
        if self.rule not in tuple(InitialRule):
            raise ValueError(f"initial rule {self.rule!r} is not one of {', '.join(InitialRule)}")
        check_number("initial spread", self.spread, 0.0, 2.0, low_open=True)
        if len(self.accept_peak_deg) != 4:
            raise ValueError(f"initial accept_peak_deg = {self.accept_peak_deg} needs 4 values (STF, STE, SWF, SWE)")
        for i, v in enumerate(self.accept_peak_deg):
            check_number(f"initial accept_peak_deg[{i}]", v, 0.0, 180.0, low_open=True)
        check_number("initial accept_duration_frac", self.accept_duration_frac, 0.0, 1.0, low_open=True)
        check_flag("initial require_outside_tolerance", self.require_outside_tolerance)
        check_integer("initial max_attempts", self.max_attempts, 1)


@dataclass(frozen=True)
class InitialDraw:
    impedance: Impedance
    attempts: int  #: candidates walked, including the accepted one
    features: KneeFeatures

    def to_dict(self) -> dict[str, Any]:
        return {"attempts": self.attempts, "impedance": self.impedance.to_dict(),
                "vector": [float(v) for v in self.impedance.to_vector()]}


def acceptable(problem: TuningProblem, config: InitialConfig, features: KneeFeatures) -> bool:
    """Whether a walked candidate's features pass the rule's acceptance test."""
    if config.rule == InitialRule.RELATIVE:
        peaks, durs = problem.features_of(features)
        dp = np.degrees(np.abs(peaks - problem.target.peaks()))
        dd = np.abs(durs - problem.target.durations()) / problem.target.cycle_duration_s()
        ok = bool(np.all(dp <= np.asarray(config.accept_peak_deg)) and np.all(dd <= config.accept_duration_frac))
    else:
        ok = bool(problem.inside_safety(problem.scale_state(*problem.errors_of(features))).all())
    if ok and config.require_outside_tolerance:
        ok = not bool(problem.inside_tolerance(problem.scale_state(*problem.errors_of(features))).all())
    return ok


def draw_initial(
    sim: Simulator,
    problem: TuningProblem,
    rng: np.random.Generator,
    config: InitialConfig | None = None,
    *,
    reference: Impedance | None = None,
) -> InitialDraw:
    """Seeded rejection sampling of a feasible initial impedance.

    ValueError if none of ``config.max_attempts`` candidates is feasible.
    """
    cfg = config or InitialConfig()
    box = problem.impedance_range
    centre = (reference or sim.subject.nominal_impedance).to_array()
    lo_r, hi_r = box.low(), box.high()
    if cfg.rule == InitialRule.RELATIVE:
        low, high = centre * (1 - cfg.spread), centre * (1 + cfg.spread)
        low, high = np.minimum(low, high), np.maximum(low, high)
    else:
        half = 0.5 * cfg.spread * box.width()
        low, high = centre - half, centre + half
    low, high = np.maximum(low, lo_r), np.minimum(high, hi_r)
    for attempt in range(1, cfg.max_attempts + 1):
        cand = Impedance.from_array(rng.uniform(low, high))
        res = sim.walk(cand, cycles=1)
        if res.fell or not res.cycles:
            continue
        feats = res.cycles[0].prosthetic
        if acceptable(problem, cfg, feats):
            return InitialDraw(cand, attempt, feats)
    raise ValueError(_no_draw_reason(sim, problem, cfg, Impedance.from_array(centre)))


def _no_draw_reason(sim: Simulator, problem: TuningProblem, cfg: InitialConfig, centre: Impedance) -> str:
    """Why no draw was feasible: the target itself out of reach of the draws (the reference
    impedance, their centre, walks too far from it), or a spread too wide for it."""
    head = f"no feasible initial impedance in {cfg.max_attempts} draws (rule {cfg.rule}, spread {cfg.spread})"
    res = sim.walk(centre, cycles=1)
    if res.fell or not res.cycles:
        return f"{head}: the reference impedance the draws are centred on does not walk (the walker falls)"
    feats = res.cycles[0].prosthetic
    if acceptable(problem, cfg, feats):
        return f"{head}; the reference impedance itself is feasible: lower the initial spread"
    peaks, durs = problem.features_of(feats)
    target = problem.target
    off_deg = np.degrees(peaks - target.peaks())
    names = ("STF", "STE", "SWF", "SWE")
    excess = np.abs(off_deg) / np.asarray(cfg.accept_peak_deg)
    if excess.max() >= 1.0 or cfg.rule != InitialRule.RELATIVE:
        m = int(np.argmax(excess))
        what = (f"a {names[m]} peak of {np.degrees(peaks[m]):.1f} deg against the target's "
                f"{np.degrees(target.peaks()[m]):.1f} deg ({off_deg[m]:+.1f} deg)")
    else:
        off_s = durs - target.durations()
        m = int(np.argmax(np.abs(off_s)))
        what = (f"a {names[m]} duration of {durs[m]:.3f} s against the target's {target.durations()[m]:.3f} s "
                f"({off_s[m]:+.3f} s)")
    return (
        f"the target ({target.source}) is out of reach of the initial draws: the reference impedance they are "
        f"centred on walks {what}, and no draw around it is accepted "
        f"({cfg.max_attempts} tried, rule {cfg.rule}); give a target this subject can walk near (for example "
        "one measured with kneetune walk) or check its units and phase order"
    )


def initial_table(
    sim: Simulator,
    problem: TuningProblem,
    config: InitialConfig,
    streams: Sequence[np.random.SeedSequence],
) -> list[InitialDraw]:
    """One initial draw per trial, trial ``i`` from its own stream ``streams[i]``."""
    return [draw_initial(sim, problem, np.random.default_rng(s), config) for s in streams]
