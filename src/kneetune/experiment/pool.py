"""The one local process pool of the experiments: workers that die with their driver, and a stop that kills them.

Ctrl-C reaches the driver only (the workers ignore SIGINT); the driver then
cancels the queued trials and kills the running ones (a running trial is lost,
not written), and the caller raises ``RunInterrupted`` with the trials kept.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
from collections.abc import Callable, Generator, Iterator
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from typing import Any, TypeVar

from kneetune.lifeline import process_alive, set_parent_death_signal

D = TypeVar("D")
R = TypeVar("R")


_WATCH_INTERVAL_S = 0.25


def _watch_driver(parent: int, driver: int) -> None:
    """Exit this worker as soon as the driver is gone (reparented, or no such process)."""
    while True:
        if os.getppid() != parent or not process_alive(driver):
            os._exit(1)
        threading.Event().wait(_WATCH_INTERVAL_S)


def die_with_driver(driver: int) -> None:
    """Make this worker process end when process ``driver`` ends, and leave Ctrl-C to the driver.

    SIGINT and SIGTERM are ignored (a terminal, or ``timeout``, sends them to the
    whole process group; the driver stops the workers itself); on Linux the kernel kills the worker
    when its parent dies (``PR_SET_PDEATHSIG``); everywhere, a daemon thread
    exits the worker when it is reparented or the driver no longer exists.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT, signal.SIGTERM})
    parent = os.getppid()
    set_parent_death_signal(int(signal.SIGKILL))
    if not process_alive(driver) or (parent == driver and os.getppid() != driver):
        os._exit(1)  # the driver died before the lines above
    threading.Thread(target=_watch_driver, args=(parent, driver), name="kneetune-driver-watch", daemon=True).start()


@contextlib.contextmanager
def _sigint_blocked() -> Iterator[None]:
    """Block SIGINT and SIGTERM while workers are started, so that none starts with Python's
    handler (they inherit the mask and unblock it after ignoring both); a signal meanwhile is
    delivered when the block ends."""
    if not hasattr(signal, "pthread_sigmask") or threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _stop_pool(pool: ProcessPoolExecutor, futures: dict[Future[Any], int]) -> None:
    """Cancel the queued trials and kill the workers now (a running trial is lost, not written)."""
    for fut in futures:
        fut.cancel()
    kill = getattr(pool, "kill_workers", None)  # Python >= 3.14
    processes = [] if callable(kill) else list(getattr(pool, "_processes", {}).values())
    manager = getattr(pool, "_executor_manager_thread", None)  # shutdown() forgets it
    pool.shutdown(wait=False, cancel_futures=True)
    if callable(kill):
        kill()
    for p in processes:
        with contextlib.suppress(OSError, ValueError, AttributeError):
            p.kill()  # SIGKILL: a trial inside MuJoCo's C code ends at once
    for p in processes:
        with contextlib.suppress(OSError, ValueError, AttributeError, AssertionError):
            p.join(timeout=2.0)
    if isinstance(manager, threading.Thread):
        # let the pool's thread finish closing its pipes now: at exit, Python's hook would
        # otherwise write to a pipe that thread is closing (16 lines of "Exception ignored ...
        # Bad file descriptor" after the command's one-line error)
        manager.join(timeout=5.0)


def _pool_init(driver: int, initializer: Callable[..., None], initargs: tuple[Any, ...]) -> None:
    die_with_driver(driver)
    initializer(*initargs)


def run_in_processes(workers: int, initializer: Callable[..., None], initargs: tuple[Any, ...],
                     worker: Callable[[int, D], R], todo: dict[int, D]) -> Generator[tuple[int, R], None, None]:
    """``(index, worker(index, item))`` for every item of ``todo``, as they finish, on ``workers``
    processes that each ran ``initializer(*initargs)`` first (module-level callables: they are
    pickled).  If the caller stops early (Ctrl-C, an error, or it stops reading), the queued
    items are cancelled and the workers killed."""
    pool = ProcessPoolExecutor(max_workers=workers, initializer=_pool_init,
                               initargs=(os.getpid(), initializer, initargs))
    futures: dict[Future[R], int] = {}
    completed = False
    try:
        with _sigint_blocked():
            futures = {pool.submit(worker, i, item): i for i, item in todo.items()}
        for fut in as_completed(futures):
            yield futures[fut], fut.result()
        completed = True
    finally:
        if completed:
            pool.shutdown(wait=True)
        else:  # Ctrl-C, an error, or the driver stopped reading
            _stop_pool(pool, futures)
