"""A stopped worker pool leaves nothing for Python's exit hook to trip over."""

from __future__ import annotations

import time
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures import process as futures_process

from kneetune.experiment.pool import _stop_pool


def test_stopping_the_pool_waits_for_its_thread_so_exit_prints_nothing() -> None:
    # Python's exit hook (concurrent.futures.process._python_exit) wakes every pool thread it
    # knows; one still closing its pipe then fails with "Bad file descriptor" (seen after a
    # full disk stopped `tune --workers 2`: one line of error, then 16 of traceback)
    for _ in range(3):
        pool = ProcessPoolExecutor(max_workers=2)
        futures = {pool.submit(time.sleep, 30): i for i in range(4)}
        time.sleep(0.3)
        _stop_pool(pool, futures)
        assert not any(t.is_alive() for t in list(futures_process._threads_wakeups))
