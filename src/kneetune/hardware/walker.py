"""The leg as a :class:`~kneetune.sim.simulator.Simulator`: what the tuner process sees.

:meth:`LegWalker.walk` hands the impedance (validated against the subject's
admissible range) to the control process through the mailbox, to be applied
at the next heel strike; then it reads the control ticks from the ring until
the first gait cycle walked entirely at that impedance is complete, and
returns its :class:`~kneetune.features.KneeFeatures` computed with
:mod:`kneetune.features` from the logged samples (knee angle and FSM phase
per tick).  The impedance the device actually rendered (after the limiter
and the Dephy quantisation) is recorded per measured cycle in
:attr:`LegWalker.rendered`.  Every complete cycle the reader sees is handed
to the optional cycle logger (one Parquet file per cycle).

A real leg has no fresh start: every cycle begins where the last ended, so
the evaluation mode is always continuous, and per-cycle gait variations
(the ``human`` noise of the simulated protocol) do not exist here.  A fall
of the virtual walker inside the measured cycle is returned as ``fell``.

The ring is read by a :class:`LegSource`: the control process in another
process (:class:`~kneetune.hardware.session.ProcessSource`) or the same
control loop run in this process (:class:`~kneetune.hardware.direct.DirectLeg`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from kneetune.features import GaitCycle, KneeSignals, knee_cycle_features
from kneetune.hardware.shm import COL, S_HEEL_STRIKES, S_STARTED, Mailbox, Ring, Status
from kneetune.impedance import Impedance
from kneetune.phases import PHASES
from kneetune.sim.results import EvaluationMode, WalkResult
from kneetune.subjects.model import Subject
from kneetune.subjects.variation import GaitVariation

Array = NDArray[np.float64]


class LegStopped(RuntimeError):
    """The control loop stopped (trip, SIGINT, end of run) while a cycle was awaited."""


class LegSource(Protocol):
    """Where the tuner process finds the control loop's ring, mailbox and status."""

    ring: Ring
    mailbox: Mailbox
    status: Status

    def pump(self) -> None:
        """Let the control loop produce more rows (run ticks, or wait for them)."""
        ...

    def running(self) -> bool:
        """False once the control loop has stopped or tripped."""
        ...

    def request_stop(self) -> None: ...


@dataclass(frozen=True)
class CycleRows:
    """One complete gait cycle from the ring: columns x (samples incl. the closing heel strike)."""

    rows: Array
    cmd_id: int
    fell: bool
    index: int  #: heel strike count at the cycle's start

    def col(self, name: str) -> Array:
        return np.asarray(self.rows[COL[name]], dtype=np.float64)


@dataclass(frozen=True)
class RenderedRecord:
    """What was requested and what the device rendered in one measured cycle."""

    cmd_id: int
    requested: Impedance
    rendered: Array  #: (4, 3): per phase K, B, theta_e rendered at the phase's last tick
    commanded: Array  #: (4, 3): after the limiter, before quantisation

    def error(self) -> Array:
        return np.asarray(np.abs(self.rendered - self.requested.to_array()), dtype=np.float64)


CycleSink = Callable[[CycleRows], None]


class CycleReader:
    """Consumes the ring incrementally and cuts it into complete gait cycles (heel strike to heel strike)."""

    def __init__(self, ring: Ring, sink: CycleSink | None = None) -> None:
        self.ring = ring
        self.sink = sink
        self._pos = ring.count
        self._buf: Array | None = None  # rows since the last heel strike
        self._last_hs = -1.0
        self.last_t_s = math.nan

    def read(self) -> list[CycleRows]:
        """Complete cycles that arrived since the last call."""
        n = self.ring.count
        if n <= self._pos:
            return []
        new = self.ring.rows(self._pos, n)
        self._pos = n
        self.last_t_s = float(new[COL["t_s"], -1])
        hs = new[COL["heel_strikes"]]
        out: list[CycleRows] = []
        prev = self._last_hs if self._last_hs >= 0 else float(hs[0])
        start = 0
        for j in np.flatnonzero(np.diff(np.concatenate(([prev], hs))) > 0):
            j = int(j)
            if self._buf is not None:
                seg = np.concatenate((self._buf, new[:, start:j + 1]), axis=1)
                resets = seg[COL["plant_resets"]]
                cyc = CycleRows(seg, int(seg[COL["cmd_id"], 0]), bool(resets[-1] != resets[0]), int(prev))
                out.append(cyc)
                if self.sink is not None:
                    self.sink(cyc)
            self._buf = new[:, j:j].copy()
            start = j
            prev = float(hs[j])
        self._last_hs = prev
        if self._buf is not None:
            self._buf = np.concatenate((self._buf, new[:, start:]), axis=1)
        return out


class LegWalker:
    """:class:`~kneetune.sim.simulator.Simulator` on a leg (virtual or real); see the module docstring."""

    def __init__(
        self,
        subject: Subject,
        source: LegSource,
        *,
        backend: str,
        sink: CycleSink | None = None,
        stall_at_s: float | None = None,
        stall_heel_strikes: int = 6,
        timeout_s: float = 120.0,
    ) -> None:
        self._subject = subject
        self.source = source
        self._backend = backend
        self.reader = CycleReader(source.ring, sink)
        self._cmd = 0
        self._queue: list[CycleRows] = []
        self.rendered: list[RenderedRecord] = []
        self.cycles_walked = 0
        self.stall_at_s = stall_at_s
        self.stall_heel_strikes = stall_heel_strikes
        self.stalled = False
        self.timeout_s = timeout_s

    @property
    def backend(self) -> str:
        return self._backend

    @property
    def subject(self) -> Subject:
        return self._subject

    def rendered_impedance(self) -> Array | None:
        """:class:`~kneetune.sim.simulator.RendersImpedance`: the last measured cycle's rendered impedance."""
        if not self.rendered:
            return None
        return np.asarray(self.rendered[-1].rendered, dtype=np.float64).reshape(12).copy()

    def walk(
        self,
        impedance: Impedance,
        *,
        cycles: int = 1,
        mode: EvaluationMode = EvaluationMode.CONTINUOUS,
        variation: GaitVariation | None = None,
        keep_traces: bool = False,
    ) -> WalkResult:
        """Apply ``impedance`` at the next heel strike and measure the next ``cycles`` cycles walked at it."""
        del mode, keep_traces  # a leg walks continuously; its traces are the cycle logs
        if isinstance(cycles, bool) or not isinstance(cycles, int) or not 1 <= cycles <= 1000:
            raise ValueError(f"cycles = {cycles!r} must be an integer in [1, 1000]")
        if variation is not None:
            raise ValueError("a leg has no per-cycle gait variation: use a noise condition without 'human'")
        self._subject.impedance_range.validate(impedance)
        wall0 = time.perf_counter()
        self._collect()
        if self.stall_at_s is not None and self.reader.last_t_s >= self.stall_at_s:
            self._stall()
        self._cmd += 1
        c = self._cmd
        self.source.mailbox.post(c, impedance, cycles)
        self.source.status.a[S_STARTED] = 1  # the control loop may start walking (fast mode)
        got: list[CycleRows] = []
        deadline = time.monotonic() + self.timeout_s
        while len(got) < cycles:
            while self._queue and len(got) < cycles:
                cyc = self._queue.pop(0)
                if cyc.cmd_id == c:
                    got.append(cyc)
                    if cyc.fell:
                        break
            if got and got[-1].fell:
                break
            if len(got) >= cycles:
                break
            if not self.source.running():
                self._collect()
                if not self._queue:
                    why = getattr(self.source, "stopped_reason", None)
                    raise LegStopped("the control loop stopped while a gait cycle was awaited" + (f": {why}" if why
                                                                                                  else ""))
                continue
            if time.monotonic() > deadline:
                raise LegStopped(f"no gait cycle at the new impedance within {self.timeout_s:.0f} s")
            self.source.pump()
            self._collect()
        wall = time.perf_counter() - wall0
        fell = any(g.fell for g in got)
        out: list[GaitCycle] = []
        if not fell:
            for g in got:
                out.append(self._features(g, impedance))
        return WalkResult(
            backend=self._backend, subject=self._subject.name, mode=EvaluationMode.CONTINUOUS,
            cycles=tuple(out), fell=fell, fall_reason="the walker fell during the measured cycle" if fell else None,
            wall_s=wall,
        )

    def _collect(self) -> None:
        cyc = self.reader.read()
        self.cycles_walked += len(cyc)
        self._queue.extend(cyc)

    def _features(self, cyc: CycleRows, requested: Impedance) -> GaitCycle:
        t = cyc.col("t_s")
        phase = cyc.col("phase").astype(np.int8)
        n = len(t) - 1
        feats = knee_cycle_features(_signals(cyc), 0, n, self._subject.fsm)
        rendered = np.zeros((4, 3))
        commanded = np.zeros((4, 3))
        for m, ph in enumerate(PHASES):
            idx = np.flatnonzero(phase[:n] == ph)
            last = int(idx[-1])
            rendered[m] = (cyc.col("k_rendered")[last], cyc.col("b_rendered")[last], cyc.col("theta_e_rendered")[last])
            commanded[m] = (cyc.col("k_cmd")[last], cyc.col("b_cmd")[last], cyc.col("theta_e_cmd")[last])
        self.rendered.append(RenderedRecord(cyc.cmd_id, requested, rendered, commanded))
        load = cyc.col("load_own_n")
        other = cyc.col("load_other_n")
        return GaitCycle(
            index=cyc.index, prosthetic=feats, intact=None, heel_strikes_s=(float(t[0]), float(t[-1])),
            peak_foot_force_n=(float(np.max(load[:n])), float(np.nanmax(other[:n])) if np.any(np.isfinite(other))
                               else math.nan),
        )

    def _stall(self) -> None:
        """The injected tuner stall: a write begun and never finished, then silence.

        Keeps reading (and logging) the ring until ``stall_heel_strikes`` more
        heel strikes went by, then stops the run."""
        self.stalled = True
        self.source.mailbox.begin_torn_write(self._cmd + 1)
        start = self.source.status.a[S_HEEL_STRIKES]
        deadline = time.monotonic() + self.timeout_s
        while (self.source.running() and self.source.status.a[S_HEEL_STRIKES] < start + self.stall_heel_strikes
               and time.monotonic() < deadline):
            self.source.pump()
            self._collect()
        self.source.request_stop()
        raise LegStopped("tuner stalled (injected tuner-stall)")


def _signals(cyc: CycleRows) -> KneeSignals:
    return leg_signals(cyc.col("t_s"), cyc.col("angle_rad"), cyc.col("velocity_rad_per_s"),
                       cyc.col("phase").astype(np.int8), cyc.col("load_own_n"), cyc.col("load_other_n"))


def leg_signals(
    t_s: NDArray[np.float64],
    theta_rad: NDArray[np.float64],
    rate_rad_per_s: NDArray[np.float64],
    phase: NDArray[np.int8],
    own_load_n: NDArray[np.float64],
    other_load_n: NDArray[np.float64],
) -> KneeSignals:
    """One cycle's leg samples (heel strike to the next, both included) as the feature
    pipeline reads them.  A leg logs no FSM smoothed rate: it is recomputed with the FSM's
    filter ``s <- (s + omega) / 2`` from the cycle's first sample (started at that
    sample's rate; the start's influence halves every tick, below 1e-10 of it after the
    ~40 ticks before the first rate-gated transition).  A leg has no foot clearance: the
    strike times come from the load-cell readings (linear interpolation of the load)."""
    smooth = np.empty_like(rate_rad_per_s)
    s = float(rate_rad_per_s[0]) if len(rate_rad_per_s) else 0.0
    for k, w in enumerate(rate_rad_per_s):
        s = 0.5 * (s + float(w))
        smooth[k] = s
    return KneeSignals(t_s=t_s, theta_rad=theta_rad, rate_rad_per_s=rate_rad_per_s, smoothed_rate_rad_per_s=smooth,
                       phase=phase, own_force_n=own_load_n, other_force_n=other_load_n)

