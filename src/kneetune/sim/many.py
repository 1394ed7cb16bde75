"""Many walkers at once: several impedances evaluated in threads, one walker each.

Tuners that propose several impedances at once (a CMA-ES population, parallel
trials) evaluate them with :meth:`ManyWalkers.evaluate_many`.  Each thread
owns one :class:`~kneetune.sim.runner.WalkingSimulator` (on MuJoCo: its own
``MjModel`` and ``MjData``); all share the heel-strike start states
(computed once, in the calling thread, before the work is handed out).  The
compiled loop (:mod:`kneetune.sim.compiled`) releases the GIL while it
steps, so the threads run on separate cores; the Python loop holds the GIL
and gains nothing from threads (``ManyWalkers.loop`` says which runs).

Results are those of serial evaluation, bit for bit, in the order of the
impedances: an evaluation depends only on its impedance, its gait variation
and the start state, not on the walker that runs it or on what that walker
ran before (``tests/sim/test_many.py``).
"""

from __future__ import annotations

import queue
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from types import TracebackType

from kneetune.impedance import Impedance
from kneetune.sim.registry import make_simulator
from kneetune.sim.results import EpisodeStart, EvaluationMode, WalkResult
from kneetune.sim.runner import LoopChoice, WalkingSimulator
from kneetune.subjects.model import Subject
from kneetune.subjects.variation import NOMINAL_GAIT, GaitVariation

#: most walker threads one evaluator runs
MAX_THREADS = 64


class ManyWalkers:
    """``threads`` walkers of ``subject`` on ``backend`` evaluating impedances in parallel.

    ``start``, ``measure_intact`` and ``loop`` are those of
    :class:`~kneetune.sim.runner.WalkingSimulator` (``measure_intact``
    defaults to False: tuners read the prosthetic knee).  Use as a context
    manager, or call :meth:`close`.
    """

    def __init__(
        self,
        subject: Subject,
        *,
        threads: int = 2,
        backend: str = "mujoco",
        start: EpisodeStart = EpisodeStart.HEEL_STRIKE,
        measure_intact: bool = False,
        loop: LoopChoice = "auto",
    ) -> None:
        if isinstance(threads, bool) or not isinstance(threads, int) or not 1 <= threads <= MAX_THREADS:
            raise ValueError(f"threads = {threads!r} must be an integer in [1, {MAX_THREADS}]")
        self._subject = subject
        self._sims: list[WalkingSimulator] = [
            make_simulator(backend, subject, start=start, measure_intact=measure_intact, loop=loop)
            for _ in range(threads)
        ]
        for sim in self._sims[1:]:
            sim.share_starts(self._sims[0])
        self._free: queue.SimpleQueue[WalkingSimulator] = queue.SimpleQueue()
        for sim in self._sims:
            self._free.put(sim)
        self._pool = ThreadPoolExecutor(max_workers=threads, thread_name_prefix="kneetune-walker")

    @property
    def threads(self) -> int:
        return len(self._sims)

    @property
    def loop(self) -> LoopChoice:
        """The per-tick loop the walkers run (``compiled`` releases the GIL, ``python`` does not)."""
        return self._sims[0].loop

    @property
    def subject(self) -> Subject:
        return self._subject

    def _walk(
        self, impedance: Impedance, variation: GaitVariation | None, cycles: int, mode: EvaluationMode,
        keep_traces: bool,
    ) -> WalkResult:
        sim = self._free.get()
        try:
            return sim.walk(impedance, cycles=cycles, mode=mode, variation=variation, keep_traces=keep_traces)
        finally:
            self._free.put(sim)

    def evaluate_many(
        self,
        impedances: Sequence[Impedance],
        *,
        cycles: int = 1,
        mode: EvaluationMode = EvaluationMode.EPISODIC,
        variation: GaitVariation | None | Sequence[GaitVariation | None] = None,
        keep_traces: bool = False,
    ) -> list[WalkResult]:
        """``[sim.walk(imp, cycles=cycles, mode=mode, variation=v) for imp, v in ...]``, in parallel.

        ``variation`` is one gait variation for all, or one per impedance.
        Every impedance is validated before any walk (ValueError naming the
        first bad one and its index).
        """
        imps = list(impedances)
        if isinstance(variation, GaitVariation) or variation is None:
            variations: list[GaitVariation | None] = [variation] * len(imps)
        else:
            variations = list(variation)
            if len(variations) != len(imps):
                raise ValueError(f"{len(variations)} gait variations for {len(imps)} impedances: give one or one each")
        mode = EvaluationMode(mode)
        if isinstance(cycles, bool) or not isinstance(cycles, int) or not 1 <= cycles <= 100_000:
            raise ValueError(f"cycles = {cycles!r} must be an integer in [1, 100000]")
        for k, imp in enumerate(imps):
            try:
                self._subject.impedance_range.validate(imp)
            except ValueError as exc:
                raise ValueError(f"impedance {k}: {exc}") from None
        first = self._sims[0]
        if mode is EvaluationMode.EPISODIC and first.start is EpisodeStart.HEEL_STRIKE:
            for v in dict.fromkeys(NOMINAL_GAIT if v is None else v for v in variations):
                first.prepare_start(v)  # once, here, not in every thread
        futures = [
            self._pool.submit(self._walk, imp, v, cycles, mode, keep_traces)
            for imp, v in zip(imps, variations, strict=True)
        ]
        return [f.result() for f in futures]

    def close(self) -> None:
        self._pool.shutdown(wait=True)
        for sim in self._sims:
            sim.close()

    def __enter__(self) -> ManyWalkers:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()
