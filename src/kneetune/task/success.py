"""Success criteria of a tuning trial: per-phase convergence windows.

After every update each phase is *inside* (both its peak and duration errors
inside the tolerance box) or not.  Three criteria read that history
(``ProtocolConfig.success_criterion``):

* ``phase`` (default; the dHDP paper: "for each of the 4 phases, if the
  tracking error was within the tolerance bound for 8 out of 10 consecutive
  gait cycles, tracking process in this phase was considered convergent. If
  all 4 phases had converged within 500 gait cycles, the trial was a
  success"): a phase has converged once ``required`` of its last ``window``
  updates were inside (latched); the trial succeeds when all four have, and
  the tuning time is the cycle at which the last one did.
* ``simultaneous`` (the authors' programs): all four phases' windows satisfy
  the count on the same update.
* ``joint`` (kneetune's first reading): all four phases inside on the same
  update, ``required`` of the last ``window`` such updates.
* ``held``: success that holds at the end of the trial: all four phases inside
  on ``required`` of the last ``window`` updates *and* on the last update, the
  one the trial ends with.  As a stopping rule it is met on the same update as
  ``joint`` (whose count can only reach ``required`` on an update with all four
  inside); what it adds is :func:`held_at_end`, the same test on the last
  ``window`` updates of any finished trial, whatever criterion stopped it.
  ``phase`` latches: a phase that converged once and drifted out again still
  counts, so a ``phase`` success can end with phases outside the tolerance
  (:func:`final_inside` says which).

:func:`criteria_cycles` evaluates all of them on a finished record, so that a
run with one criterion also reports when the others would have been met.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from enum import StrEnum

import numpy as np
from numpy.typing import NDArray


class SuccessCriterion(StrEnum):
    PHASE = "phase"
    SIMULTANEOUS = "simultaneous"
    JOINT = "joint"
    HELD = "held"


#: what each criterion means, for the CLI's help (every criterion listed)
CRITERION_HELP = {
    SuccessCriterion.PHASE: "the authors' rule: each phase 8 of 10 updates inside once (latched)",
    SuccessCriterion.SIMULTANEOUS: "the four phases' windows met on the same update",
    SuccessCriterion.JOINT: "all four inside on the same updates, 8 of 10",
    SuccessCriterion.HELD: "all four inside on 8 of the last 10 updates and on the last, when the trial ends",
}


class SuccessTracker:
    """Feeds per-phase inside flags, one update at a time, and tells when a criterion is met."""

    def __init__(self, criterion: str, window: int, required: int) -> None:
        self.criterion = SuccessCriterion(criterion)
        if not 1 <= required <= window:
            raise ValueError(f"success requires {required} of {window} updates: need 1 <= required <= window")
        self.window = window
        self.required = required
        self._phase: list[deque[bool]] = [deque(maxlen=window) for _ in range(4)]
        self._joint: deque[bool] = deque(maxlen=window)
        #: cycle at which each phase first converged (its own window satisfied), or None
        self.converged_cycle: list[int | None] = [None] * 4
        self.success_cycle: int | None = None

    def _ok(self, flags: deque[bool]) -> bool:
        return len(flags) == self.window and sum(flags) >= self.required

    def update(self, inside: NDArray[np.bool_] | Sequence[bool], cycle: int) -> bool:
        """Record one update's per-phase inside flags (measured after ``cycle`` gait
        cycles); True when the trial's criterion is met (first time and after)."""
        flags = [bool(v) for v in inside]
        if len(flags) != 4:
            raise ValueError(f"inside flags need 4 phases, got {len(flags)}")
        for m in range(4):
            self._phase[m].append(flags[m])
            if self.converged_cycle[m] is None and self._ok(self._phase[m]):
                self.converged_cycle[m] = cycle
        self._joint.append(all(flags))
        if self.success_cycle is None:
            if self.criterion is SuccessCriterion.PHASE:
                met = all(c is not None for c in self.converged_cycle)
            elif self.criterion is SuccessCriterion.SIMULTANEOUS:
                met = all(self._ok(d) for d in self._phase)
            elif self.criterion is SuccessCriterion.HELD:
                met = self._ok(self._joint) and all(flags)
            else:
                met = self._ok(self._joint)
            if met:
                self.success_cycle = cycle
        return self.success_cycle is not None

    def converged(self) -> NDArray[np.bool_]:
        return np.array([c is not None for c in self.converged_cycle])


def criteria_cycles(
    inside: Sequence[Sequence[bool] | NDArray[np.bool_]], cycles: Sequence[int], window: int, required: int
) -> dict[str, int | None]:
    """For a recorded history (per update: 4 inside flags, and the cycle count), the
    cycle at which each criterion was first met (None: not within the history)."""
    out: dict[str, int | None] = {}
    for crit in SuccessCriterion:
        tr = SuccessTracker(crit, window, required)
        for flags, c in zip(inside, cycles, strict=True):
            if tr.update(flags, c):
                break
        out[crit.value] = tr.success_cycle
    return out


def final_inside(inside: Sequence[Sequence[bool] | NDArray[np.bool_]]) -> list[bool] | None:
    """Per phase, whether it is inside the tolerance on the trial's last update (None: no update)."""
    if len(inside) == 0:
        return None
    return [bool(v) for v in inside[-1]]


def held_at_end(inside: Sequence[Sequence[bool] | NDArray[np.bool_]], window: int, required: int) -> bool:
    """The ``held`` test on a finished history: all four phases inside on the last update and
    on ``required`` of the last ``window`` updates."""
    if len(inside) < window:
        return False
    last = [all(bool(v) for v in flags) for flags in inside[-window:]]
    return last[-1] and sum(last) >= required
