"""One FPI trial on the MuJoCo walker (the first trial of run seed 0, not a chosen one) reaches the target.

A smoke test that the whole chain (simulator with the heel-strike start,
reachable target, initial table, environment, FPI from the registry) learns
on the real walker; the statistics are in BENCHMARKS.md (``kneetune bench
tuning``, ``kneetune reproduce fpi-table3``).
"""

from __future__ import annotations

from dataclasses import replace

from tests.conftest import require_backend


def test_fpi_trial_on_the_walker_reaches_the_target_and_lowers_the_error() -> None:
    require_backend("mujoco")
    from kneetune.cli.tune import simulator_factory
    from kneetune.experiment.config import ExperimentConfig
    from kneetune.experiment.tune import build_problem, build_simulator, draw_initial_table, run_one

    cfg = ExperimentConfig(tuner="fpi", subject="tutorial", backend="mujoco", seed=0, trials=1)
    cfg = replace(cfg, protocol=replace(cfg.protocol, max_cycles=250))
    sim = build_simulator(cfg, simulator_factory("mujoco"))
    problem = build_problem(cfg, sim)
    draw = draw_initial_table(cfg, sim, problem, [0])[0]
    out = run_one(cfg, 0, sim, problem, draw)
    p0, _ = out.record.rms_errors("initial")
    p1, _ = out.record.rms_errors("final")
    assert out.record.success, f"no success in {out.record.cycles_run} cycles (peak RMS {p0:.2f} -> {p1:.2f} deg)"
    assert all(c is not None for c in out.record.phase_converged_cycle), out.record.phase_converged_cycle
    assert p1 < 0.5 * p0, f"peak RMS {p0:.2f} -> {p1:.2f} deg in {out.record.cycles_run} cycles"
    for imp in out.record.impedance:
        sim.subject.impedance_range.validate(type(draw.impedance).from_vector(imp))
