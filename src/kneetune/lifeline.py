"""Child processes that die with the command that started them.

The leg's control and watchdog processes must never outlive the command
(the tuner process) that started them: a motor left running with nobody to
stop it is the worst failure of the hardware path.  Two mechanisms, because
either alone has a gap:

* ``prctl(PR_SET_PDEATHSIG, sig)`` (Linux): the kernel sends ``sig`` to the
  child when its parent dies, by any signal, SIGKILL included.  It is tied to
  the parent *thread*, and a parent that died before the call is missed, so
  :func:`die_with_parent` checks the parent right after setting it;
* :meth:`Lifeline.parent_alive`: the child compares ``os.getppid()`` with the
  parent's PID it was given (an orphan is re-parented to init or a
  subreaper); the control loop calls it every tick, the watchdog every poll.

The death signal may arrive while ``getppid()`` still names the parent (it
fires when the parent *thread* exits, and a killed multi-threaded parent
loses its threads one by one), so after a SIGTERM the children wait briefly
(:meth:`Lifeline.parent_gone_within`) before deciding whether the parent is
gone and the shared memory is theirs to remove.

The signal chosen is SIGTERM, not SIGKILL: the control process handles it
(safe impedance in that tick, then stop) and the watchdog outlives the
control process to take over if it does not stop.
"""

from __future__ import annotations

import ctypes
import os
import signal
import time
from collections.abc import Callable
from dataclasses import dataclass

PR_SET_PDEATHSIG = 1  #: linux/prctl.h


def set_parent_death_signal(sig: int) -> bool:
    """``prctl(PR_SET_PDEATHSIG, sig)``; False where it is not available (not Linux)."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)  # the process' own symbols, libc's among them (no library search)
        return int(libc.prctl(PR_SET_PDEATHSIG, sig, 0, 0, 0)) == 0
    except (OSError, AttributeError):
        return False


@dataclass(frozen=True)
class Lifeline:
    """The parent a child process must not outlive."""

    parent_pid: int

    def parent_alive(self) -> bool:
        return os.getppid() == self.parent_pid

    def parent_gone_within(self, timeout_s: float, alive: Callable[[], None] | None = None) -> bool:
        """Wait up to ``timeout_s`` for the parent to be gone; whether it is.

        The death signal comes when the parent *thread* exits: while the kernel is still
        taking down a killed multi-threaded parent, the child is briefly re-parented to a
        sibling thread, and ``getppid()`` still names the parent.  ``alive()`` is called while
        waiting (the control process keeps its heartbeat, so the watchdog does not take over)."""
        end = time.monotonic() + timeout_s
        while self.parent_alive():
            if time.monotonic() > end:
                return False
            if alive is not None:
                alive()
            time.sleep(0.001)
        return True


def die_with_parent(parent_pid: int, sig: int = signal.SIGTERM) -> Lifeline:
    """In a child: get ``sig`` when the parent dies; if it is already gone, get it now."""
    set_parent_death_signal(sig)
    line = Lifeline(parent_pid)
    if not line.parent_alive():
        os.kill(os.getpid(), sig)
    return line


def process_alive(pid: int) -> bool:
    """``pid`` exists and is not a zombie (a dead child its parent has not reaped yet)."""
    if pid <= 0:
        return False
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            state = f.read().rsplit(b")", 1)[1].split()[0]
        return state not in (b"Z", b"X")
    except (OSError, IndexError):
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        except PermissionError:
            return True
        return True
