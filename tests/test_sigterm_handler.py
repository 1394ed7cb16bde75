"""SIGTERM raises KeyboardInterrupt like Ctrl-C, is held over numba's compilation like Ctrl-C, and names itself."""

from __future__ import annotations

import os
import signal
import time
from collections.abc import Iterator

import pytest

from kneetune import interrupts
from kneetune.interrupts import handle_sigterm_like_sigint, interrupted_exit_code, interrupts_deferred, stop_cause


@pytest.fixture
def sigterm_handler() -> Iterator[None]:
    old = signal.getsignal(signal.SIGTERM)
    received = list(interrupts._received)
    handle_sigterm_like_sigint()
    yield
    signal.signal(signal.SIGTERM, old)
    interrupts._received[:] = received


@pytest.mark.usefixtures("sigterm_handler")
def test_sigterm_raises_keyboard_interrupt_and_is_named() -> None:
    assert stop_cause() == "Ctrl-C" and interrupted_exit_code() == 130
    with pytest.raises(KeyboardInterrupt):
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(1)
    assert stop_cause() == "SIGTERM" and interrupted_exit_code() == 143


@pytest.mark.usefixtures("sigterm_handler")
def test_a_sigterm_in_a_deferred_block_is_raised_when_the_block_ends() -> None:
    reached = []
    with pytest.raises(KeyboardInterrupt), interrupts_deferred():
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.05)
        reached.append("end of block")
    assert reached == ["end of block"]
    assert stop_cause() == "SIGTERM"
    assert signal.getsignal(signal.SIGTERM) is interrupts._on_sigterm
