"""The clinic benchmark in BENCHMARKS.md: its section, and the short version ``kneetune bench all`` runs.

The full benchmark (100 held-out people, every tuner) is an experiment:
``kneetune bench clinic --benchmarks BENCHMARKS.md`` writes the same section from it.
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

from kneetune.experiment.clinic_bench import ClinicBenchConfig, run_clinic_bench
from kneetune.experiment.clinic_report import rows_table
from kneetune.experiment.clinic_session import WalkingConditions
from kneetune.report.benchmarks_md import section_preamble, update_section
from kneetune.subjects.population import CLINIC_BASE

#: the short version: 3 held-out people, the Newton rows, 60-cycle sessions
SHORT = ClinicBenchConfig(population=3, rows=("newton", "newton+prior"), prior_population=3,
                          walking=WalkingConditions(max_cycles=60))


def command_line(cfg: ClinicBenchConfig, workers: int) -> str:
    """The ``kneetune bench clinic`` command that runs ``cfg``."""
    w = cfg.walking
    parts = [f"kneetune bench clinic --population {cfg.population} --split {cfg.split}"]
    if cfg.seed is not None:
        parts.append(f"--seed {cfg.seed}")
    parts.append(f"--start {cfg.start} --target {cfg.target} --tuners {','.join(cfg.resolved_rows())}")
    parts.append(f"--conditions {cfg.conditions} --workers {workers}")
    if cfg.conditions == "clinic":
        parts.append(f"--walking {w.walking} --noise {w.noise} --max-cycles {w.max_cycles}")
        if w.speed_drift_per_100_cycles:
            parts.append(f"--drift {w.speed_drift_per_100_cycles:g}")
        parts.append(f"--update {w.update_protocol}")
        if w.stride_model != "persistent":
            parts.append(f"--stride-model {w.stride_model}")
    if cfg.base != CLINIC_BASE:
        parts.append(f"--base {cfg.base}")
    if cfg.newton_average != 1:
        parts.append(f"--newton-average {cfg.newton_average}")
    default = type(cfg)()
    if cfg.newton_fall_memory != default.newton_fall_memory:
        parts.append(f"--newton-fall-memory {cfg.newton_fall_memory:g}")
    if cfg.newton_full_step != default.newton_full_step:
        parts.append("--newton-full-step" if cfg.newton_full_step else "--no-newton-full-step")
    if cfg.newton_hold_on_estimate != default.newton_hold_on_estimate:
        parts.append("--newton-hold-on-estimate" if cfg.newton_hold_on_estimate else "--no-newton-hold-on-estimate")
    if cfg.newton_level_jump_gate != default.newton_level_jump_gate:
        parts.append(f"--newton-level-jump-gate {cfg.newton_level_jump_gate:g}")
    if cfg.newton_caution != default.newton_caution:
        parts.append(f"--newton-caution {cfg.newton_caution:g}")
    if cfg.conditions == "clinic" and not w.restart_on_full_reset:
        parts.append("--no-restart-on-reset")
    if "newton+prior" in cfg.resolved_rows():
        parts.append(f"--prior-population {cfg.prior_population}")
    return " ".join(parts)


def clinic_section(result: dict[str, Any], command: str) -> str:
    """BENCHMARKS.md's ``clinic`` section from a run's JSON object."""
    t = result.get("timing", {})
    w = result["walking"]
    return "\n".join([
        "## Clinic benchmark (docs/clinic-benchmark.md)",
        "",
        section_preamble(command).rstrip(),
        f"- load average (1 min) at the start / end: {t.get('load_start', float('nan')):.1f} / "
        f"{t.get('load_end', float('nan')):.1f}; sessions run now {t.get('sessions_run')} on "
        f"{t.get('workers')} {t.get('executor')} worker(s) in {t.get('wall_s', float('nan')):.0f} s "
        "(a resumed run counts only the sessions it ran)",
        f"- {result['population']} people of the {result['split']} split, start {result['start']}, target "
        f"{result['target']}, {w['walking']} walking, noise {w['noise']}, budget {w['max_cycles']} cycles, "
        "update protocol "
        f"{w.get('update_protocol', 'cycle')}, stride model {w.get('stride_model', 'white')}",
        "",
        rows_table(result),
        "",
        timing_table(result),
        "",
    ])


def timing_table(result: dict[str, Any]) -> str:
    """Per row: the sessions' summed wall time, cycles walked and walking rate, beside the baseline
    (the first person's nominal walk, timed in the same run) -- ratios, as the machine may be shared."""
    base = (result.get("timing") or {}).get("baseline") or {}
    rate0 = base.get("cycles_per_s")
    lines = [f"Baseline: {base.get('cycles', 0):.0f} continuous nominal cycles at "
             f"{rate0 or float('nan'):.1f} cycles/s (load {base.get('load', float('nan')):.1f})." if base else
             "Baseline: not measured (every session was resumed).",
             "",
             "| tuner | sessions wall [s] (sum) | cycles walked | cycles/s per session | / baseline |",
             "|---|---|---|---|---|"]
    for r in result["rows"]:
        wall, cyc = r.get("wall_s_total", 0.0), r.get("cycles_walked_total", 0)
        rate = cyc / wall if wall else float("nan")
        ratio = rate / rate0 if rate0 else float("nan")
        lines.append(f"| {r['tuner']} | {wall:.0f} | {cyc} | {rate:.1f} | {ratio:.2f} |")
    return "\n".join(lines)


def run_short_clinic(benchmarks: str | Path, workers: int = 1) -> dict[str, Any]:
    """The short version into a scratch directory; writes the ``clinic-short`` section."""
    with tempfile.TemporaryDirectory(prefix="kneetune-clinic-") as tmp:
        result = run_clinic_bench(SHORT, Path(tmp) / "clinic", workers=workers)
    section = clinic_section(result, command_line(SHORT, workers)).replace(
        "## Clinic benchmark", "## Clinic benchmark, short version", 1)
    update_section(benchmarks, "clinic-short", section)
    return result
