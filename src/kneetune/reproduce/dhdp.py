"""``kneetune reproduce dhdp-table3``: the dHDP paper's Table III, every scenario and stage, every tuner.

For each registered tuner (references included) and each scenario (level,
terrain, pace): a training row (``trials`` trials) and a testing row (every
trial from one of up to 10 trained policies of the training row's
successful trials, ``trials / 10`` new trials per policy, so about as many
trials as in training: the paper's 10 x 30 is ``kneetune track --policies
DIR --trials 30``; a tuner that carries no policy runs fresh trials), each a
tracking run
(:mod:`kneetune.experiment.track`) in its own directory, resumable.  Each row
gives its success rate with a 95 % Wilson interval and its mean tuning steps
with a 95 % Student-t interval, beside the paper's figures; the figures are
Fig. 4 (one trial per row: profiles and tracking errors with tolerance bands
and switches) and Fig. 5 (RMS errors before and after, per row).

``dhdp-table3`` walks continuously (as the dHDP paper's walker does); ``dhdp-table3-episodic``
restarts every update from the nominal heel strike (the paper's per-cycle
simulations), the comparison of docs/tracking.md.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

from kneetune.experiment.config import ExperimentConfig
from kneetune.experiment.stats import mean_interval, wilson_interval
from kneetune.experiment.track import run_tracking
from kneetune.experiment.track_plot import plot_rms, plot_tracking_trial
from kneetune.experiment.tune import ProgressReport, SimulatorFactory
from kneetune.fileio import json_safe
from kneetune.report.atomic import write_text_atomic
from kneetune.reproduce.common import pct, tag_trials
from kneetune.reproduce.spec import OnTrial, TableSpec
from kneetune.runs import Run
from kneetune.task.tracking import Scenario, Stage, TrackingConfig
from kneetune.tuners import registry

TRACK_TABLES = ("dhdp-table3", "dhdp-table3-episodic")


@dataclass(frozen=True)
class PaperRow:
    """A row of the dHDP paper's Table III (success rate, tuning steps mean +- sd) and its RMS errors."""

    success_rate: float
    steps_mean: float
    steps_sd: float
    rms_peak_rad: tuple[float, float] | None = None  #: (initial, final), Section V
    rms_duration_pct: tuple[float, float] | None = None

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"success_rate": self.success_rate, "tuning_steps_mean": self.steps_mean,
                               "tuning_steps_std": self.steps_sd}
        if self.rms_peak_rad:
            out["rms_peak_error_rad_initial"], out["rms_peak_error_rad_final"] = self.rms_peak_rad
        if self.rms_duration_pct:
            out["rms_duration_error_pct_initial"], out["rms_duration_error_pct_final"] = self.rms_duration_pct
        return out


#: the dHDP paper, Table III and Section V (RMS errors are given for training only)
DHDP_TABLE3: dict[tuple[str, str], PaperRow] = {
    ("level", "train"): PaperRow(1.0, 64.6, 84.72, (0.0588, 0.0131), (1.96, 0.69)),
    ("level", "test"): PaperRow(1.0, 36.30, 57.22),
    ("terrain", "train"): PaperRow(0.97, 55.76, 55.18, (0.0581, 0.0124), (1.82, 0.66)),
    ("terrain", "test"): PaperRow(1.0, 19.16, 15.23),
    ("pace", "train"): PaperRow(0.8, 52.46, 32.75, (0.0573, 0.0103), (1.90, 0.92)),
    ("pace", "test"): PaperRow(0.92, 42.75, 37.87),
}


def test_trials_per_policy(trials: int, policies: int) -> int:
    """New trials per trained policy in a table's testing row: ``trials / policies`` (at least 1),
    so that a testing row has about as many trials as a training row (the paper ran 10 x 30;
    ``kneetune track --policies DIR --trials 30`` runs that)."""
    return max(1, trials // policies)


def table_tuners() -> tuple[str, ...]:
    """Every registered tuner, in registration order."""
    return registry.names()


def row_result(tuner: str, scenario: str, stage: str, summary: dict[str, Any], run_dir: Path) -> dict[str, Any]:
    n = int(summary["trials"])
    per = summary["per_trial"]
    steps = [float(t["tuning_steps"]) for t in per if t["success"]]
    lo, hi = wilson_interval(len(steps), n)
    ci = mean_interval(steps)
    paper = DHDP_TABLE3.get((scenario, stage)) if tuner == "dhdp" else None
    return {
        "tuner": tuner, "scenario": scenario, "stage": stage, "trials": n, "successes": len(steps),
        "success_rate": len(steps) / n, "success_ci95": [lo, hi],
        "tuning_steps_mean": summary["tuning_steps_mean"], "tuning_steps_std": summary["tuning_steps_std"],
        "tuning_steps_ci95": list(ci) if ci else None,
        "resets_mean": sum(t["resets"] for t in per) / n,
        "falls_mean": sum(t["walker_falls"] for t in per) / n,
        **{k: summary[k] for k in ("rms_peak_error_rad_initial", "rms_peak_error_rad_final",
                                   "rms_duration_error_pct_initial", "rms_duration_error_pct_final")},
        "paper": paper.to_dict() if paper else None,
        "run_dir": str(run_dir),
    }


def _skipped(tuner: str, scenario: str, why: str) -> dict[str, Any]:
    return {"tuner": tuner, "scenario": scenario, "stage": Stage.TEST.value, "trials": 0, "skipped": why,
            "paper": (DHDP_TABLE3[(scenario, "test")].to_dict() if tuner == "dhdp" else None)}


def check_track_table(table: str, base: ExperimentConfig, out_dir: str | Path,
                      what: str = "output directory") -> int:
    """Before any work: the table name, every row's directory (absent or writable) and every
    tuner's config; returns the trials of its training rows and of testing rows of the same size."""
    from kneetune.report.atomic import check_output_dir

    if table not in TRACK_TABLES:
        raise ValueError(f"table {table!r} is not one of {', '.join(TRACK_TABLES)}")
    if base.noise == "human":
        raise ValueError("noise 'human' has no meaning in a continuous walk (no per-cycle gait variation)")
    out = Path(out_dir)
    rows = 0
    for tuner in table_tuners():
        registry.get(tuner).default_config()
        for scenario in tuple(Scenario):
            for stage in tuple(Stage):
                run_dir = out / f"{tuner}-{scenario}-{stage}"
                check_output_dir(run_dir, what, files=("config.json", "summary.json", "scenario.json"))
                rows += 1
    return rows * base.trials


def track_table_finished(out_dir: str | Path) -> int:
    """Trials finished in a tracking table's directory (every row, counted on disk)."""
    out = Path(out_dir)
    return sum(len(row.trials()) for row in Run(out).rows() if row.path.match("*-*-*"))


def run_track_table(
    table: str,
    base: ExperimentConfig,
    out_dir: str | Path,
    *,
    tuners: tuple[str, ...] | None = None,
    scenarios: tuple[str, ...] = tuple(Scenario),
    contact: str = "tracking",
    on_trial: Callable[[str, dict[str, Any]], None] | None = None,
    on_progress: Callable[[int, int], None] | None = None,
    total: int | None = None,
) -> dict[str, Any]:
    """Run (or resume) every row and write ``<table>.md``, ``.json``, the Fig. 5 PNG and one Fig. 4 PNG per row.

    ``on_progress(finished, total)`` counts finished trials against ``total`` (an estimate:
    the testing rows' size depends on the training rows' successes).  ``contact``: the walker's
    (:attr:`~kneetune.task.tracking.TrackingConfig.contact`; the subject's tracking contact)."""
    from kneetune.sim.continuous import make_continuous_simulator

    if table not in TRACK_TABLES:
        raise ValueError(f"table {table!r} is not one of {', '.join(TRACK_TABLES)}")
    walk = "episodic" if table.endswith("episodic") else "continuous"
    out = Path(out_dir)
    factory = partial(make_continuous_simulator, base.backend)
    rows: list[dict[str, Any]] = []
    figures: list[str] = []
    expected = total if total is not None else check_track_table(table, base, out)
    progress_call = on_progress
    trial_call = on_trial

    def counted(tag: str, summary: dict[str, Any]) -> None:
        if trial_call is not None:
            trial_call(tag, summary)
        if progress_call is not None:
            done = track_table_finished(out)
            progress_call(done, max(expected, done))

    for tuner in tuners or table_tuners():
        cfg = dataclasses.replace(base, tuner=tuner)
        for scenario in scenarios:
            train_dir = out / f"{tuner}-{scenario}-train"
            tc = TrackingConfig(scenario=scenario, stage=Stage.TRAIN.value, walk=walk, contact=contact)
            summary = run_tracking(cfg, tc, train_dir, factory,
                                   on_trial=tag_trials(counted, f"{tuner} {scenario} train"))
            rows.append(row_result(tuner, scenario, "train", summary, train_dir))
            figures.append(str(_figure(train_dir, summary, out / f"{table}-fig4-{tuner}-{scenario}-train.png")))
            if not any(t["success"] for t in summary["per_trial"]):
                rows.append(_skipped(tuner, scenario, "no successful training trial to take a policy from"))
                continue
            test_dir = out / f"{tuner}-{scenario}-test"
            tc = dataclasses.replace(tc, stage=Stage.TEST.value)
            per_policy = dataclasses.replace(cfg, trials=test_trials_per_policy(cfg.trials, tc.policies))
            summary = run_tracking(per_policy, tc, test_dir, factory, policies_dir=train_dir,
                                   on_trial=tag_trials(counted, f"{tuner} {scenario} test"))
            rows.append(row_result(tuner, scenario, "test", summary, test_dir))
            figures.append(str(_figure(test_dir, summary, out / f"{table}-fig4-{tuner}-{scenario}-test.png")))
    subject = base.subject if base.mass_kg is None and base.height_m is None else (
        f"{base.subject} {base.mass_kg} kg {base.height_m} m")
    doc = {
        "table": table, "walk": walk, "contact": contact, "subject": subject, "backend": base.backend,
        "trials": base.trials,
        "seed": base.seed, "rows": rows, "markdown": str(out / f"{table}.md"), "figure": str(out / f"{table}.png"),
        "fig4": figures,
    }
    write_text_atomic(out / f"{table}.md", markdown(doc))
    plot_rms([r for r in rows if not r.get("skipped")], out / f"{table}.png",
             f"{table}: RMS tracking errors, {subject}, {base.backend} ({walk}, {contact} contact)")
    write_text_atomic(out / f"{table}.json", json.dumps(json_safe(doc), indent=1))
    return doc


def _figure(run_dir: Path, summary: dict[str, Any], path: Path) -> Path:
    """Fig. 4 of a row: its first successful trial (else trial 0)."""
    ok = [t["trial"] for t in summary["per_trial"] if t["success"]]
    return plot_tracking_trial(run_dir, int(ok[0]) if ok else 0, path)


def markdown(doc: dict[str, Any]) -> str:
    """The table as Markdown, the paper's figures beside ours."""
    lines = [
        f"### {doc['table']}: {doc['subject']}, {doc['backend']}, {doc['walk']} walking on the "
        f"{doc.get('contact', 'preset')} contact, {doc['trials']} trials "
        f"per row (testing: per trained policy), seed {doc['seed']}",
        "",
        "| tuner | scenario | stage | success [95 % CI] | paper | tuning steps, mean +- sd [95 % CI] | paper | "
        "RMS peak error [rad] initial -> final | paper | RMS duration error [%] | paper | resets/trial | "
        "falls/trial |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in doc["rows"]:
        p = r.get("paper")
        p_ok = "" if p is None else pct(p["success_rate"])
        p_st = "" if p is None else f"{p['tuning_steps_mean']:.1f} +- {p['tuning_steps_std']:.1f}"
        p_rp = "" if p is None or "rms_peak_error_rad_initial" not in p else (
            f"{p['rms_peak_error_rad_initial']:.4f} -> {p['rms_peak_error_rad_final']:.4f}")
        p_rd = "" if p is None or "rms_duration_error_pct_initial" not in p else (
            f"{p['rms_duration_error_pct_initial']:.2f} -> {p['rms_duration_error_pct_final']:.2f}")
        if r.get("skipped"):
            lines.append(f"| {r['tuner']} | {r['scenario']} | test | not run: {r['skipped']} | {p_ok} | | {p_st} "
                         f"| | {p_rp} | | {p_rd} | | |")
            continue
        lo, hi = r["success_ci95"]
        ok = f"{pct(r['success_rate'])} ({r['successes']}/{r['trials']}) [{pct(lo)}, {pct(hi)}]"
        m, sd, ci = r["tuning_steps_mean"], r["tuning_steps_std"], r["tuning_steps_ci95"]
        st = "-" if m is None else f"{m:.1f} +- {sd:.1f}" + (f" [{ci[0]:.1f}, {ci[1]:.1f}]" if ci else "")
        rp = _arrow(r["rms_peak_error_rad_initial"], r["rms_peak_error_rad_final"], 4)
        rd = _arrow(r["rms_duration_error_pct_initial"], r["rms_duration_error_pct_final"], 2)
        lines.append(f"| {r['tuner']} | {r['scenario']} | {r['stage']} | {ok} | {p_ok} | {st} | {p_st} | {rp} | "
                     f"{p_rp} | {rd} | {p_rd} | {r['resets_mean']:.1f} | {r['falls_mean']:.2f} |")
    lines += ["", "Tuning steps: gait cycles until success divided by the trackings the scenario asks for "
              "(level 1, terrain 3, pace 4); over successful trials.  RMS errors: over the four phases, "
              "first update (initial) and last ten updates (final), mean over trials.", ""]
    return "\n".join(lines) + "\n"


def _arrow(a: float | None, b: float | None, digits: int) -> str:
    if a is None or b is None:
        return "-"
    return f"{a:.{digits}f} -> {b:.{digits}f}"



def _table_check(table: str, base: ExperimentConfig, out: Path, what: str, tuners: tuple[str, ...] | None) -> int:
    del tuners
    return check_track_table(table, base, out, what)


def _table_finished(table: str, base: ExperimentConfig, out: Path, tuners: tuple[str, ...] | None) -> int:
    del table, base, tuners
    return track_table_finished(out)


def _table_run(table: str, base: ExperimentConfig, out: Path, factory: SimulatorFactory, *, total: int,
         on_trial: OnTrial = None, on_progress: ProgressReport | None = None,
         tuners: tuple[str, ...] | None = None, criterion: str | None = None) -> dict[str, Any]:
    # the tracking tables walk continuously: their own simulators, not the factory's
    del factory, tuners, criterion  # no --criterion here (TableSpec.criteria is False)
    return run_track_table(table, base, out, on_trial=on_trial, on_progress=on_progress, total=total)


SPECS = tuple(TableSpec(name, "dhdp", _table_check, _table_finished, _table_run, markdown) for name in TRACK_TABLES)
