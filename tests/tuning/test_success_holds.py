"""Success that holds: every trial reports final_inside and held_at_end; criterion `held`; tables side by side."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from kneetune.task.success import SuccessCriterion, SuccessTracker, criteria_cycles, final_inside, held_at_end
from tests.cli.harness import run_process

STRESS = Path(__file__).resolve().parents[2] / "configs" / "tuning" / "newton" / "stress-range.toml"
IN, OUT = [True] * 4, [True, True, False, False]


def test_the_authors_rule_latches_a_phase_that_drifts_out_and_held_does_not() -> None:
    # ten updates all inside, then SWF and SWE drift out for ten: the per-phase rule (latched)
    # has succeeded at update 10; held has not, and the trial's end is outside in SWF and SWE
    history = [IN] * 8 + [OUT] * 10
    cycles = list(range(1, len(history) + 1))
    met = criteria_cycles(history, cycles, 10, 8)
    assert met["phase"] == 10 and met["held"] is None
    assert final_inside(history) == [True, True, False, False]
    assert not held_at_end(history, 10, 8)
    assert held_at_end([OUT] * 2 + [IN] * 8, 10, 8) and not held_at_end([IN] * 9 + [OUT], 10, 8)


def test_held_stops_a_trial_only_on_an_update_with_all_four_inside() -> None:
    tr = SuccessTracker(SuccessCriterion.HELD, 10, 8)
    history = [OUT, OUT] + [IN] * 7 + [OUT, IN]
    results = [tr.update(h, c) for c, h in enumerate(history, start=1)]
    assert results.index(True) == len(history) - 1  # 8 of the last 10 and the last inside


@pytest.fixture(scope="module")
def stress_run(tmp_path_factory: pytest.TempPathFactory) -> dict[str, object]:
    # a trial of FPI from stress-range.toml's draw whose authors'-rule success ends with STE outside
    root = tmp_path_factory.mktemp("stress")
    r = run_process("tune", "--config", str(STRESS), "--tuner", "fpi", "--seed", "9", "--noise", "sensor5",
                    "--trials", "1", "--out", "run", "--json", cwd=root)
    assert r.returncode == 0, r.stderr
    return {"summary": json.loads(r.stdout), "trial": json.loads((root / "run/trials/trial_0000.json").read_text())}


def test_a_success_that_ends_outside_says_so_in_the_trial_and_the_summary(stress_run: dict) -> None:
    trial, summary = stress_run["trial"], stress_run["summary"]
    assert trial["success"] and trial["tuning_cycles"] is not None
    assert set(trial["final_inside"]) == {"STF", "STE", "SWF", "SWE"}
    assert not all(trial["final_inside"].values())  # the authors' rule reported success with a phase outside
    assert trial["held_at_end"] is False
    assert summary["per_trial"][0]["final_inside"] == trial["final_inside"]
    assert summary["successes_ending_outside"] == 1 and summary["held_rate"] == 0.0


def test_criterion_held_ends_the_same_trial_inside(tmp_path: Path) -> None:
    r = run_process("tune", "--config", str(STRESS), "--tuner", "fpi", "--seed", "9", "--noise", "sensor5",
                    "--trials", "1", "--criterion", "held", "--out", "run", "--json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    trial = summary["per_trial"][0]
    assert summary["criterion"] == "held"
    if trial["success"]:
        assert all(trial["final_inside"].values()) and trial["held_at_end"]
    assert summary["successes_ending_outside"] == 0


def test_the_criterion_flag_lists_every_criterion() -> None:
    for command in ("tune", "reproduce"):
        r = run_process(command, "--help")
        text = " ".join(r.stdout.split())
        for c in SuccessCriterion:
            assert f"{c.value}:" in text, (command, c)


def test_a_capped_reproduce_says_so_and_shows_held_beside_the_authors_rule(tmp_path: Path) -> None:
    r = run_process("reproduce", "fpi-table2", "--trials", "1", "--max-cycles", "30", "--out", "t", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    text = (tmp_path / "t" / "fpi-table2.md").read_text()
    assert "| held at end | ended outside |" in text
    assert "Capped run: at most 30 gait cycles per trial (--max-cycles), the papers allow 500" in text
    assert "Capped run" in r.stdout
    doc = json.loads((tmp_path / "t" / "fpi-table2.json").read_text())
    assert all(row["max_cycles"] == 30 and row["held"] is not None for row in doc["rows"])


def test_the_trial_line_says_when_a_success_ends_outside() -> None:
    from kneetune.cli.tune import _trial_line

    s = {"trial": 1, "success": True, "tuning_cycles": 76, "resets": 0,
         "final_inside": {"STF": True, "STE": True, "SWF": False, "SWE": False}}
    assert _trial_line("", s).endswith("ends outside the tolerance in SWF, SWE")
    assert "outside" not in _trial_line("", {**s, "final_inside": dict.fromkeys(s["final_inside"], True)})
