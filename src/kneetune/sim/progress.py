"""Walking with a progress callback: the same result as one ``walk`` call, reported cycle by cycle.

``WalkingSimulator.walk`` runs all cycles in one call.  To report progress
without changing it:

* **episodic** cycles are independent fresh starts, so they are walked one
  call per cycle (identical to one call with ``cycles=N``: each call runs the
  same episode) and merged, stopping at the first fall as ``walk`` does;
* **continuous** cycles are one simulation: the progress comes from the
  impedance-schedule hook, called at each prosthetic heel strike with the
  number of complete cycles, which keeps the impedance (returns ``None``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

from kneetune.impedance import Impedance
from kneetune.sim.results import EvaluationMode, WalkResult

#: called with the number of gait cycles completed so far
OnCycle = Callable[[int], None]


def walk_with_progress(
    sim: Any,
    impedance: Impedance,
    *,
    cycles: int,
    mode: EvaluationMode,
    on_cycle: OnCycle,
    **walk_options: Any,
) -> WalkResult:
    """``sim.walk(impedance, cycles=cycles, mode=mode, **walk_options)``, calling ``on_cycle(done)``."""
    mode = EvaluationMode(mode)
    if mode is EvaluationMode.CONTINUOUS:
        if walk_options.get("schedule") is not None:
            raise ValueError("walk_with_progress uses the impedance schedule itself")

        def schedule(done: int) -> Impedance | None:
            on_cycle(min(done, cycles))
            return None

        result: WalkResult = sim.walk(impedance, cycles=cycles, mode=mode, schedule=schedule, **walk_options)
        on_cycle(len(result.cycles))
        return result
    parts: list[WalkResult] = []
    for i in range(cycles):
        part: WalkResult = sim.walk(impedance, cycles=1, mode=mode, **walk_options)
        parts.append(part)
        on_cycle(i + 1)
        if part.fell:
            break
    last = parts[-1]
    return dataclasses.replace(
        last,
        cycles=tuple(c for p in parts for c in p.cycles),
        wall_s=sum(p.wall_s for p in parts),
        cpu_s=sum(p.cpu_s for p in parts),
        traces=tuple(t for p in parts for t in p.traces),
    )
