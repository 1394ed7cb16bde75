"""Running the CLI in-process (fast) with the checks the reliability tests share."""

from __future__ import annotations

import contextlib
import functools
import io
import os
import subprocess
import sys
import warnings
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from typer.main import get_command
from typer.testing import CliRunner

import kneetune
from kneetune.cli.main import app

CLI = [sys.executable, "-m", "kneetune.cli.main"]


@dataclass(frozen=True)
class Run:
    code: int
    stdout: str
    stderr: str
    exception: BaseException | None

    def lines(self) -> list[str]:
        return self.stderr.strip().splitlines()

    def describe(self) -> str:
        return f"exit {self.code}, stderr {self.stderr!r}, stdout {self.stdout[:300]!r}, exception {self.exception!r}"


@contextlib.contextmanager
def _in(cwd: Path) -> Iterator[list[warnings.WarningMessage]]:
    """Run in ``cwd``, recording the warnings Python would print (its default filters hide the others)."""
    old = os.getcwd()
    os.chdir(cwd)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            for quiet in (DeprecationWarning, PendingDeprecationWarning, ImportWarning, ResourceWarning):
                warnings.simplefilter("ignore", quiet)
            yield caught
    finally:
        os.chdir(old)


def _warning_lines(caught: list[warnings.WarningMessage]) -> str:
    return "".join(f"{w.category.__name__}: {w.message}\n" for w in caught)


def invoke(args: Sequence[str], cwd: Path, env: dict[str, str] | None = None) -> Run:
    """``kneetune ARGS`` in this process through typer's CliRunner, in ``cwd``; warnings count as stderr lines."""
    with _in(cwd) as caught:
        r = CliRunner().invoke(app, list(args), env=env)
    exc = r.exception if not isinstance(r.exception, SystemExit) else None
    return Run(r.exit_code, r.stdout, r.stderr + _warning_lines(caught), exc)


@functools.cache
def _root_command() -> Any:
    return get_command(app)


def invoke_quick(args: Sequence[str], cwd: Path) -> Run:
    """As :func:`invoke`, but reusing one click command tree (typer builds it in ~25 ms per call)."""
    out, err = io.StringIO(), io.StringIO()
    exc: BaseException | None = None
    with _in(cwd) as caught, contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = _root_command().run(list(args), "kneetune")
        except Exception as e:  # noqa: BLE001 - reported by the test
            code, exc = 1, e
    return Run(code, out.getvalue(), err.getvalue() + _warning_lines(caught), exc)


def default_sigint() -> None:
    """``preexec_fn`` of a child that is sent Ctrl-C: a child started from a background job
    inherits SIGINT ignored, and Python then keeps ignoring it; restore the default so that
    Python installs its KeyboardInterrupt handler as it does in a terminal."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)


def process_env() -> dict[str, str]:
    """The environment for a CLI process that imports this kneetune from any folder."""
    src = str(Path(kneetune.__file__).resolve().parents[1])
    return {**os.environ, "PYTHONPATH": os.pathsep.join([src, *filter(None, [os.environ.get("PYTHONPATH")])])}


def run_process(*args: str, cwd: Path | None = None, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    """``python -m kneetune.cli.main ARGS`` as a real process."""
    return subprocess.run([*CLI, *args], capture_output=True, text=True, check=False, timeout=timeout, cwd=cwd,
                          env=process_env())


def char_device(path: Path) -> Path:
    """A character device node like /dev/full at ``path`` (tests never aim at the real /dev:
    today's main would replace it); skips where mknod is not allowed."""
    import stat

    try:
        os.mknod(path, stat.S_IFCHR | 0o666, os.makedev(1, 7))
    except OSError as exc:
        pytest.skip(f"cannot create a device node here ({exc})")
    return path


def snapshot(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


def assert_one_line_usage_error(run: Run, *needles: str) -> None:
    assert run.code == 2, run.describe()
    lines = run.lines()
    assert len(lines) == 1 and lines[0].startswith("kneetune: error: "), run.describe()
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])


class WorkStarted(Exception):
    """A command reached its simulation or its solver although its arguments were bad."""


@pytest.fixture
def no_work(monkeypatch: pytest.MonkeyPatch) -> None:
    """Make the start of any real work (a walk, a QP solve, an experiment's simulator, the tuner
    timing) raise :class:`WorkStarted`."""
    from kneetune.kneeankle.solvers import LibrarySolver, QuadprogDirect
    from kneetune.kneeankle.vpcdnn import VPCDNNSolver
    from kneetune.sim.runner import WalkingSimulator

    def refuse(*args: Any, **kwargs: Any) -> Any:
        raise WorkStarted("the command started working before refusing its arguments")

    monkeypatch.setattr(WalkingSimulator, "walk", refuse)
    for cls in (VPCDNNSolver, QuadprogDirect, LibrarySolver):
        monkeypatch.setattr(cls, "solve", refuse)
    # the tuning commands: building the simulator of an experiment, timing the tuners
    from kneetune.bench import tuners as bench
    from kneetune.experiment import tune as experiment

    monkeypatch.setattr(experiment, "build_simulator", refuse)
    monkeypatch.setattr(bench, "time_tuners", refuse)
