"""The real-time pacer (on a fake clock) and the outer watchdog process (no SDK: the virtual registers)."""

from __future__ import annotations

import multiprocessing
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from kneetune.hardware.control import RealtimePacer
from kneetune.hardware.dephy import DephyUnits
from kneetune.hardware.plant import (
    MODE_IMPEDANCE,
    OWNER_CONTROL,
    OWNER_WATCHDOG,
    REG_B_UNITS,
    REG_K_UNITS,
    REG_MODE,
    REG_N,
    REG_OWNER,
    REG_POS_COUNTS,
)
from kneetune.hardware.shm import (
    EVENT_WATCHDOG,
    S_DUE,
    S_HEARTBEAT,
    S_LAST_GOOD,
    S_STATE,
    S_WALL,
    STATE_RUNNING,
    STATE_STOPPED,
    Status,
    block,
)
from kneetune.hardware.supervisor import Trip
from kneetune.hardware.watchdog import WatchdogSpec, watchdog_main

RATE = 300.0
DT = 1.0 / RATE


class FakeClock:
    def __init__(self) -> None:
        self.now = 100.0
        self.sleeps: list[float] = []

    def __call__(self) -> float:
        return self.now

    def sleep(self, s: float) -> None:
        self.sleeps.append(s)
        self.now += s


def test_the_pacer_sleeps_to_absolute_deadlines_and_a_late_tick_does_not_shift_the_grid() -> None:
    clock = FakeClock()
    pacer = RealtimePacer(RATE, clock=clock, sleep=clock.sleep)
    pacer.start()
    t0 = clock.now
    work = [0.001, 0.001, 0.012, 0.001, 0.001, 0.001, 0.001, 0.001, 0.001]  # tick 2 overruns by 2.6 periods
    starts, out = [], []
    for k, w in enumerate(work):
        out.append(pacer.wait(k))
        starts.append(clock.now)
        clock.now += w
    late = [ms for ms, _ in out]
    periods = [p for _, p in out]
    # tick k starts at its deadline t0 + k DT, or at once when the previous tick ran past it
    prev_end = t0
    for k, w in enumerate(work):
        want = max(t0 + k * DT, prev_end)
        assert starts[k] == pytest.approx(want, abs=1e-12), k
        assert late[k] == pytest.approx((want - (t0 + k * DT)) * 1e3, abs=1e-9), k
        prev_end = want + w
    assert late[3] == pytest.approx((2 * DT + 0.012 - 3 * DT) * 1e3)  # 8.67 ms late, started at once
    assert periods[3] == pytest.approx(0.012) and periods[1] == pytest.approx(DT)
    # back on the original grid (a late tick does not shift it): tick 7 sleeps to t0 + 7 DT
    assert late[7] == 0.0 and starts[7] == pytest.approx(t0 + 7 * DT)
    assert all(s > 0 for s in clock.sleeps)  # it sleeps (no busy wait), never a negative time


def _session(tmp_path: Path) -> tuple[Status, object]:
    status = Status.shared(tmp_path, create=True)
    registers = block(tmp_path, "registers", REG_N, create=True)
    registers[REG_MODE] = MODE_IMPEDANCE
    registers[REG_OWNER] = OWNER_CONTROL
    return status, registers


def _spec(tmp_path: Path, pid: int, timeout_ticks: int = 90) -> WatchdogSpec:
    """The watchdog's deadline is wall time in seconds (the session gives it 2.5 control periods); here
    ``timeout_ticks`` periods, robust to a loaded machine.  Paced (its reaction is counted on the loop's grid),
    no parent to watch (``parent_pid=0``: the test process is no command whose death it must outlive)."""
    return WatchdogSpec(str(tmp_path), RATE, deadline_s=timeout_ticks * DT, control_pid=pid,
                        safe_stiffness_nm_per_rad=99.37, safe_damping_nms_per_rad=3.18, gear_ratio=41.5,
                        virtual=True, paced=True, parent_pid=0)


@pytest.fixture
def victim():
    """A stand-in control process (the watchdog kills it with SIGKILL)."""
    proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"])
    yield proc
    if proc.poll() is None:
        proc.kill()
    proc.wait(10)


def test_the_watchdog_takes_the_device_and_kills_a_control_process_that_stops_ticking(tmp_path: Path,
                                                                                       victim) -> None:
    status, registers = _session(tmp_path)
    st = status.a
    st[S_STATE] = STATE_RUNNING
    st[S_LAST_GOOD] = 0.42
    st[S_HEARTBEAT] = 1000
    st[S_WALL] = st[S_DUE] = time.monotonic()
    ctx = multiprocessing.get_context("spawn")
    wd = ctx.Process(target=watchdog_main, args=(_spec(tmp_path, victim.pid),), daemon=True)
    wd.start()
    try:
        # while the heartbeat comes (every period), the watchdog leaves the device to the control process
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            # as the control loop does: the tick's due time on the grid, the count, then its wall time
            st[S_DUE] = time.monotonic()
            st[S_HEARTBEAT] += 1
            st[S_WALL] = float(st[S_DUE])
            time.sleep(DT)
        assert registers[REG_OWNER] == OWNER_CONTROL and victim.poll() is None and wd.is_alive()
        assert status.events() == []
        # the heartbeat stops: after its timeout (90 periods here, 0.3 s, robust to load) it takes over
        beat = int(st[S_HEARTBEAT])
        wd.join(10.0)
        assert not wd.is_alive() and wd.exitcode == 0
        assert victim.wait(10.0) == -signal.SIGKILL
    finally:
        if wd.is_alive():
            wd.kill()
    u = DephyUnits(41.5)
    assert registers[REG_OWNER] == OWNER_WATCHDOG and registers[REG_MODE] == MODE_IMPEDANCE
    assert u.stiffness_of(int(registers[REG_K_UNITS])) == pytest.approx(99.37, abs=u.stiffness_quantum_nm_per_rad)
    assert u.damping_of(int(registers[REG_B_UNITS])) == pytest.approx(3.18, abs=u.damping_quantum_nms_per_rad)
    assert u.position_of(int(registers[REG_POS_COUNTS])) == pytest.approx(0.42, abs=u.position_quantum_rad)
    assert st[S_STATE] == STATE_STOPPED
    (kind, t_s, reason, fault_tick, safe_tick, wall_ms), = status.events()
    assert (kind, reason, fault_tick) == (EVENT_WATCHDOG, int(Trip.WATCHDOG), beat)
    assert t_s == pytest.approx(beat * DT)
    # the wall time from the last tick to the safe state: past its deadline (0.3 s), well before the join's 10 s
    assert 90 * DT * 1e3 < wall_ms < 10e3
    # the reaction in periods of the grid: the ticks due from one period after the last tick's due time (here its
    # wall time) up to the safe state, ceil((wall - DT) / DT): at least the deadline's 90 periods less that one
    reaction = safe_tick - fault_tick
    assert reaction >= 89
    assert 0.0 <= reaction - (wall_ms * 1e-3 - DT) / DT + 1e-6 < 1.0 + 2e-6


def test_the_watchdog_leaves_a_stopped_session_alone(tmp_path: Path, victim) -> None:
    status, registers = _session(tmp_path)
    st = status.a
    st[S_STATE] = STATE_RUNNING
    st[S_WALL] = time.monotonic()
    ctx = multiprocessing.get_context("spawn")
    wd = ctx.Process(target=watchdog_main, args=(_spec(tmp_path, victim.pid),), daemon=True)
    st[S_STATE] = STATE_STOPPED  # the control process stopped cleanly before the watchdog looked
    wd.start()
    wd.join(30.0)
    assert wd.exitcode == 0
    assert victim.poll() is None and registers[REG_OWNER] == OWNER_CONTROL and status.events() == []
