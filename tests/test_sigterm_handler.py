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


def test_a_ctrl_c_during_an_optional_import_is_held_until_the_import_ends(monkeypatch: pytest.MonkeyPatch) -> None:
    # a KeyboardInterrupt inside a binary module's initialisation becomes "ImportError: initialization
    # failed", which used to be reported as a broken install (exit 2) instead of Ctrl-C (130)
    import importlib
    import types

    from kneetune import extras

    finished = []

    def slow_import(name: str) -> types.ModuleType:
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.05)  # Python runs the handler here
        finished.append(name)
        return types.ModuleType(name)

    monkeypatch.setattr(importlib, "import_module", slow_import)
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            extras.import_optional("somebinary", extra=None, needed_for="a test")
    finally:
        signal.signal(signal.SIGINT, old)
    assert finished == ["somebinary"]
