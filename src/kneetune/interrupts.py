"""Holding Ctrl-C over a block that would drop it: numba's compilation.

llvmlite calls back into Python from C while numba compiles (its object-cache
hook).  A ``KeyboardInterrupt`` raised inside such a ctypes callback is printed
("Exception ignored on calling ctypes callback function") and dropped, so a
Ctrl-C that lands during a first compilation would be lost and the command
would walk on.  :func:`interrupts_deferred` records a SIGINT that arrives in
its block and raises ``KeyboardInterrupt`` when the block ends.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from types import FrameType


@contextlib.contextmanager
def interrupts_deferred() -> Iterator[None]:
    """Hold SIGINT (and SIGTERM) until the block ends, then raise ``KeyboardInterrupt`` if one came.

    Only in the main thread and only while Python's own handler (for SIGTERM: the
    entry point's, :func:`handle_sigterm_like_sigint`) is installed:
    a process that ignores SIGINT (the tuning workers) or handles it itself is
    left as it is.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    # SIGINT with Python's own handler, SIGTERM with the entry point's (it raises the same)
    held = [s for s, ours in ((signal.SIGINT, signal.default_int_handler), (signal.SIGTERM, _on_sigterm))
            if signal.getsignal(s) is ours]
    if not held:
        yield
        return
    received: list[int] = []

    def hold(signum: int, frame: FrameType | None) -> None:
        del frame
        received.append(signum)

    previous = {s: signal.signal(s, hold) for s in held}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    if received:
        _received.extend(s for s in received if s == signal.SIGTERM)
        raise KeyboardInterrupt


# -- SIGTERM handled like Ctrl-C ---------------------------------------------------------------
# ``timeout`` and batch schedulers stop a job with SIGTERM.  The entry point
# (:func:`kneetune.cli.main.main`) installs :func:`_on_sigterm`, which raises
# ``KeyboardInterrupt`` in the main thread as Python's own SIGINT handler does, so every
# command's Ctrl-C path (stop the workers, keep the finished trials, one line with the
# resume hint) runs for SIGTERM too.  What differs is recorded here: the line names the
# signal and the exit code is 128 + 15.

EXIT_CTRL_C = 130
EXIT_SIGTERM = 143

_received: list[int] = []  # the stop signals that reached this process, in order


def _on_sigterm(signum: int, frame: FrameType | None) -> None:
    del frame
    _received.append(signum)
    raise KeyboardInterrupt


def handle_sigterm_like_sigint() -> None:
    """Install the SIGTERM handler (main thread of the command's own process only)."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _on_sigterm)


def stop_cause() -> str:
    """What stopped the command, for its one line: ``"SIGTERM"`` or ``"Ctrl-C"``."""
    return "SIGTERM" if signal.SIGTERM in _received else "Ctrl-C"


def interrupted_exit_code() -> int:
    """143 after SIGTERM, else 130 (Ctrl-C)."""
    return EXIT_SIGTERM if signal.SIGTERM in _received else EXIT_CTRL_C
