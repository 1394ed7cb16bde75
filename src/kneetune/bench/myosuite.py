"""MyoSuite's OSL model beside kneetune's MuJoCo walker: cycles per second in one run, and tuning runs.

The throughput rows are measured in the same process one after another, so
their ratio holds on a loaded machine (the load average is reported beside
them).  The tuning rows are read from run directories of ``kneetune tune``
(30 trials each, the authors' protocol), which are experiments, not quick
benchmarks.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kneetune.report.benchmarks_md import section_preamble, update_section

SECTION = "myosuite"
#: the cycle budget of the issue's tuning target
TARGET_CYCLES = 40


@dataclass(frozen=True)
class RateRow:
    engine: str
    cycles: int
    fell: bool
    wall_s: float

    @property
    def cycles_per_s(self) -> float:
        return self.cycles / self.wall_s if self.wall_s > 0 else math.nan


@dataclass(frozen=True)
class TuneRow:
    run: str
    tuner: str
    backend: str
    subject: str
    trials: int
    success_rate: float
    within_target: float  #: fraction of trials that succeeded within TARGET_CYCLES cycles
    cycles_mean: float
    cycles_sd: float
    max_cycles: int


def measure_rates(cycles: int) -> list[RateRow]:
    """Continuous walks at the nominal impedance: the MuJoCo tutorial walker, the myosuite stand and walker."""
    from kneetune.sim.myosuite_sim import MyoSuiteSimulator
    from kneetune.sim.registry import make_simulator
    from kneetune.sim.results import EvaluationMode
    from kneetune.subjects import make_subject

    rows: list[RateRow] = []
    subj = make_subject("tutorial")
    sim = make_simulator("mujoco", subj)
    sim.walk(subj.nominal_impedance, cycles=2, mode=EvaluationMode.CONTINUOUS)  # compile and warm up
    r = sim.walk(subj.nominal_impedance, cycles=cycles, mode=EvaluationMode.CONTINUOUS)
    rows.append(RateRow(f"mujoco tutorial walker ({sim.loop} loop)", len(r.cycles), r.fell, r.wall_s))
    for engine in ("myosuite-bench", "myosuite"):
        ms = MyoSuiteSimulator(engine)
        r = ms.walk(ms.subject.nominal_impedance, cycles=cycles, mode=EvaluationMode.CONTINUOUS)
        rows.append(RateRow(engine, len(r.cycles), r.fell, r.wall_s))
    return rows


def read_tune_run(run_dir: str | Path) -> TuneRow:
    """Success and tuning cycles of a finished ``kneetune tune`` run directory."""
    d = Path(run_dir)
    summary = json.loads((d / "summary.json").read_text())
    config = json.loads((d / "config.json").read_text())
    trials = [json.loads(p.read_text()) for p in sorted((d / "trials").glob("trial_[0-9][0-9][0-9][0-9].json"))]
    if not trials:
        raise ValueError(f"{d}: no finished trials")
    ok = [t for t in trials if t["success"]]
    cyc = np.array([t["tuning_cycles"] for t in ok], dtype=float)
    max_cycles = int(config.get("protocol", {}).get("max_cycles", 0)) if isinstance(config, dict) else 0
    return TuneRow(
        run=d.name, tuner=str(summary["tuner"]), backend=str(summary["backend"]), subject=str(summary["subject"]),
        trials=len(trials), success_rate=len(ok) / len(trials),
        within_target=float(np.sum(cyc <= TARGET_CYCLES)) / len(trials),
        cycles_mean=float(cyc.mean()) if cyc.size else math.nan, cycles_sd=float(cyc.std()) if cyc.size else math.nan,
        max_cycles=max_cycles,
    )


def cross_checks() -> list[tuple[str, int, int, bool, float]]:
    """(trace, samples, transitions, phases equal, max torque difference) of kneetune's FSM (rule ``any``)
    against MyoSuite's controller on the four recorded traces of :mod:`kneetune.sim.myosuite_fsm`."""
    from kneetune.sim import myosuite_fsm as xc

    traces = [xc.sample_gait_trace(), xc.walker_trace("tutorial"), xc.myosuite_env_trace(seed=0),
              xc.myosuite_env_trace(seed=1, reset_type="random"), xc.myosuite_env_trace(seed=2, reset_type="osl_init")]
    out = []
    for tr in traces:
        c = xc.cross_check(tr, rule="any")
        out.append((tr.name, c.samples, c.transitions, c.phases_equal, c.max_torque_diff_nm))
    return out


def format_section(command: str, rates: list[RateRow], tunes: list[TuneRow],
                   checks: list[tuple[str, int, int, bool, float]] | None = None) -> str:
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan
    lines = ["## MyoSuite OSL model beside the MuJoCo walker", "", section_preamble(command).rstrip(),
             f"- load average (1 min) at the end: {load:.1f} (shared machine: compare the ratios, not the rates)", ""]
    if checks:
        lines += ["FSM cross-check, kneetune's `OslImpedanceController` (`transition_rule = \"any\"`) against "
                  "MyoSuite's `MyoOSLController`, default gains:", "",
                  "| trace | samples | transitions | phases equal | max torque difference [N m] |",
                  "|---|---|---|---|---|"]
        for name, n, k, eq, diff in checks:
            lines.append(f"| {name} | {n} | {k} | {'yes' if eq else 'NO'} | {diff:.3g} |")
        lines.append("")
    if rates:
        base = rates[0].cycles_per_s
        lines += ["Continuous walking at the nominal impedance, measured one after another in this run:", "",
                  "| engine | cycles | fell | wall [s] | cycles/s | x the MuJoCo walker |", "|---|---|---|---|---|---|"]
        for r in rates:
            lines.append(f"| {r.engine} | {r.cycles} | {'yes' if r.fell else 'no'} | {r.wall_s:.1f} | "
                         f"{r.cycles_per_s:.2f} | {r.cycles_per_s / base:.3f} |")
        lines.append("")
    if tunes:
        lines += ["Tuning, the authors' protocol, noise-free, 30 trials, seed 0 (`kneetune tune --backend B --tuner T "
                  "--trials 30 --seed 0`; targets: each plant's own nominal features):", "",
                  f"| tuner | backend | subject | trials | success | success within {TARGET_CYCLES} cycles | "
                  "tuning cycles (successful) | max cycles |", "|---|---|---|---|---|---|---|---|"]
        for t in tunes:
            lines.append(f"| {t.tuner} | {t.backend} | {t.subject} | {t.trials} | {100 * t.success_rate:.0f} % | "
                         f"{100 * t.within_target:.0f} % | {t.cycles_mean:.1f} +- {t.cycles_sd:.1f} | {t.max_cycles} |")
    return "\n".join(lines) + "\n"


def run_myosuite_benchmark(out: str | Path, *, cycles: int, runs: list[Path], command: str) -> str:
    checks = cross_checks()
    rates = measure_rates(cycles) if cycles > 0 else []
    tunes = [read_tune_run(r) for r in runs]
    body = format_section(command, rates, tunes, checks)
    update_section(out, SECTION, body)
    return body
