"""The progress bar: drawn with an ETA on a terminal, never with --json or into a pipe."""

from __future__ import annotations

import io
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from kneetune.cli.progress import progress_bar, show_progress
from tests.cli.harness import invoke


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_shown_only_on_a_terminal_without_json() -> None:
    assert show_progress(False, _Terminal()) is True
    assert show_progress(True, _Terminal()) is False
    assert show_progress(False, io.StringIO()) is False


def test_bar_shows_count_unit_and_eta() -> None:
    term = _Terminal()
    with progress_bar("walking", 10, enabled=True, unit="cycles", stream=term, transient=False) as update:
        for i in range(1, 11):
            update(i, status="ok")
    out = term.getvalue()
    assert "walking" in out and "10/10" in out and "cycles" in out and "ETA" in out


def test_disabled_bar_prints_nothing() -> None:
    term = io.StringIO()
    with progress_bar("walking", 3, enabled=False, stream=term) as update:
        update(1)
    assert term.getvalue() == ""


def test_walk_into_a_pipe_has_no_bar(tmp_path: Path) -> None:
    run = invoke(["walk", "--cycles", "2"], tmp_path)
    assert run.code == 0, run.describe()
    assert run.stderr == ""


def test_counting_bar_starts_at_the_first_report_with_its_total() -> None:
    from kneetune.cli.progress import counting_bar

    term = _Terminal()
    with counting_bar("tuning", enabled=True, unit="trials", stream=term, transient=False) as report:
        assert term.getvalue() == ""  # nothing before the command's checks are done
        report(2, 5)  # a resumed run: two trials were finished before
        report(5, 5)
    out = term.getvalue()
    assert "tuning" in out and "5/5" in out and "trials" in out and "ETA" in out
    quiet = _Terminal()
    with counting_bar("tuning", enabled=False, stream=quiet) as report:
        report(1, 2)
    assert quiet.getvalue() == ""


def test_tune_reports_progress_to_the_bar(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """On a terminal the bar gets (finished, total) from the run; in a pipe only the trial lines appear."""
    from kneetune.cli import progress
    from kneetune.cli import tune as tune_cli
    from tests.tuning.fakes import fake_factory

    monkeypatch.setattr(tune_cli, "simulator_factory", lambda backend: fake_factory)
    args = ["tune", "--trials", "2", "--max-cycles", "20", "--out", "run"]
    piped = invoke(args, tmp_path)
    assert piped.code == 0, piped.describe()
    assert [line.split(":")[0] for line in piped.lines()] == ["trial   0", "trial   1"]
    reports: list[tuple[int, int]] = []

    @contextmanager
    def recording(label: str, *, enabled: bool, unit: str = "", **kw: object) -> Iterator[object]:
        assert enabled and unit == "trials"
        yield lambda finished, total: reports.append((finished, total))

    monkeypatch.setattr(progress, "show_progress", lambda json_out, stream=None: not json_out)
    monkeypatch.setattr(progress, "counting_bar", recording)
    more = invoke(["tune", "--trials", "3", "--max-cycles", "20", "--out", "run"], tmp_path)  # resumes 2 of 3
    assert more.code == 0, more.describe()
    assert reports == [(2, 3), (3, 3)]
