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
    """Hold SIGINT until the block ends, then raise ``KeyboardInterrupt`` if one came.

    Only in the main thread and only while Python's own handler is installed:
    a process that ignores SIGINT (the tuning workers) or handles it itself is
    left as it is.
    """
    if (threading.current_thread() is not threading.main_thread()
            or signal.getsignal(signal.SIGINT) is not signal.default_int_handler):
        yield
        return
    received: list[int] = []

    def hold(signum: int, frame: FrameType | None) -> None:
        del frame
        received.append(signum)

    previous = signal.signal(signal.SIGINT, hold)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if received:
        raise KeyboardInterrupt
