"""The tuning and virtual-leg benchmarks on other subjects: own sections, figures side by side (no physics)."""

from __future__ import annotations

from pathlib import Path

import pytest

from kneetune.bench.tuners import side_by_side, tuning_section_name, write_tuning_section
from kneetune.cli.tune import parse_bench_subjects
from kneetune.experiment.config import ExperimentConfig


def _row(key: str, successes: int, cycles: float | None) -> dict[str, object]:
    return {"key": key, "label": key.split("-")[0], "noise": "none", "success_rate": successes / 10,
            "successes": successes, "trials": 10, "success_ci95": (0.5, 1.0), "tuning_cycles_mean": cycles,
            "tuning_cycles_ci95": None if cycles is None else (cycles - 2, cycles + 2), "resets_mean": 0.25,
            "paper": None, "criterion": "phase", "held": None, "ended_outside": None, "max_cycles": 500}


def _doc(subject: str, rows: list[dict[str, object]]) -> dict[str, object]:
    return {"table": "fpi-table3", "subject": subject, "backend": "mujoco", "trials": 10, "seed": 0, "rows": rows}


def test_the_default_subjects_keep_the_tuning_section_and_others_get_their_own() -> None:
    assert tuning_section_name(("tutorial", "adult-compass")) == "tuning"  # the walkers it was measured on
    assert tuning_section_name(("tutorial", "adult")) == "tuning-tutorial-adult"
    assert tuning_section_name(("adult-compass", "adult-foot")) == "tuning-adult-compass-adult-foot"


def test_side_by_side_puts_each_subjects_row_in_the_same_line() -> None:
    before = _doc("adult-compass", [_row("fpi-none", 9, 97.0), _row("newton-none", 10, 12.0)])
    after = _doc("adult-foot", [_row("newton-none", 10, 15.0), _row("fpi-none", 7, None)])
    lines = side_by_side([before, after]).splitlines()
    assert lines[0].count("adult-compass:") == 3 and lines[0].count("adult-foot:") == 3
    fpi = next(line for line in lines if line.startswith("| fpi |"))
    assert "90 % (9/10)" in fpi and "97 [95, 99]" in fpi and "70 % (7/10)" in fpi and fpi.endswith("| - | 0.2 |")
    newton = next(line for line in lines if line.startswith("| newton |"))
    assert "12 [10, 14]" in newton and "15 [13, 17]" in newton


def test_the_side_by_side_section_is_written_beside_the_default_one(tmp_path: Path) -> None:
    out = tmp_path / "BENCHMARKS.md"
    out.write_text("# Benchmarks\n\n<!-- bench:tuning -->\nold figures\n<!-- /bench:tuning -->\n")
    docs = [_doc("adult-compass", [_row("fpi-none", 9, 97.0)]), _doc("adult-foot", [_row("fpi-none", 7, 120.0)])]
    write_tuning_section(out, docs, "kneetune bench tuning --subjects adult-compass,adult-foot", ExperimentConfig(),
                         ("adult-compass", "adult-foot"))
    text = out.read_text()
    assert "old figures" in text  # the default section is kept
    assert "<!-- bench:tuning-adult-compass-adult-foot -->" in text and "### Side by side" in text
    assert "(adult-compass, adult-foot)" in text


@pytest.mark.parametrize(("text", "needle"), [("adult,child", "'child' is not one of"),
                                              ("adult,adult", "names a subject twice")])
def test_bench_subjects_are_checked(text: str, needle: str) -> None:
    with pytest.raises(ValueError, match=needle):
        parse_bench_subjects(text)
    assert parse_bench_subjects("adult-compass,adult-foot") == ("adult-compass", "adult-foot")


def test_the_virtual_leg_sections_are_per_subject_at_the_subjects_rate() -> None:
    from kneetune.hardware.bench import leg_section, leg_section_name

    assert leg_section_name("leg", "adult-compass") == "leg"
    assert leg_section_name("leg-faults", "adult-compass") == "leg-faults"
    assert leg_section_name("leg", "adult") == "leg-adult"
    assert leg_section_name("leg", "adult-foot") == "leg-adult-foot"
    row = {"with_tuner": True, "ticks": 9000, "rate_hz_mean": 899.0, "period_p99_ms": 1.3, "period_max_ms": 3.0,
           "late_ticks": 2, "compute_us_mean": 300.0, "compute_us_p99": 600.0, "rate_target_hz": 900.0,
           "load_1min": 1.5}
    text = leg_section([row], [], [], "kneetune bench leg --subject adult-foot", "adult-foot")
    assert "900 Hz +-1 %, p99 <= 4 ms, no trip: met" in text and ": adult-foot" in text.splitlines()[0]
    assert "load average (1 min)" in text and "`leg-faults-adult-foot`" in text
    slow = dict(row, rate_hz_mean=880.0)
    assert "MISSED" in leg_section([slow], [], [], "c", "adult-foot")
    tripped = dict(row, watchdog_trips=[{"t_s": 2.2, "source": "watchdog"}], ran_s=2.2)
    assert "MISSED" in leg_section([tripped], [], [], "c", "adult-foot")  # a row the watchdog ended early
