"""Walking-simulation throughput per backend and preset, measured in one run.

MuJoCo figures (the simulation loop of ``WalkingSimulator.walk``, model
building and the one-time heel-strike lead-in excluded; the best of
``repeats`` runs, in wall time and in the thread's CPU time):

* **continuous**: prosthetic gait cycles per second, N consecutive cycles in
  one run (the FSM controllers, the hip servo reference, the trace rows);
* **episodic**: evaluations per second from the nominal heel strike, one
  measured cycle each, as tuning runs them (``measure_intact=False``), and
  with the intact knee's cycle (``measure_intact=True``, as ``kneetune
  walk`` reports it); each over a fixed population of impedances near the
  nominal;
* **many walkers**: :class:`~kneetune.sim.many.ManyWalkers` with one walker
  per core evaluating the same population, aggregate evaluations per second
  of wall time, beside the serial evaluation of that population;
* **Python loop**: the same continuous and episodic figures with the
  reference implementation (``loop="python"``);
* **physics only** (the ceiling, same run): ``mujoco.rollout`` replaying the
  continuous run's per-step controls (hip servo references and held knee
  torques) open loop from the same initial state; the replay reaches the
  continuous run's final state bit for bit, so it is the same physics work
  without any controller.

OpenSim: continuous and episodic rates (one run each, it is slow) and the
MuJoCo / OpenSim ratio of the continuous rates.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kneetune.impedance import Impedance
from kneetune.report.benchmarks_md import section_preamble, update_section
from kneetune.sim.compare import DURATION_TOLERANCE_FRAC, PEAK_TOLERANCE_DEG, EngineComparison, compare_engines
from kneetune.sim.registry import backend_available, make_simulator
from kneetune.sim.results import EvaluationMode, WalkResult
from kneetune.sim.runner import WalkingSimulator
from kneetune.subjects import Subject, make_subject
from kneetune.subjects.variation import NOMINAL_GAIT

CONT = EvaluationMode.CONTINUOUS


@dataclass(frozen=True)
class Rate:
    """A throughput, best of several runs: per second of wall time and of CPU time."""

    wall_per_s: float
    cpu_per_s: float

    def cell(self) -> str:
        return f"{self.wall_per_s:.0f} ({self.cpu_per_s:.0f})"


@dataclass(frozen=True)
class WalkBenchRow:
    backend: str
    subject: str
    loop: str  #: how the loop ran (the compiled loop's description, or why Python)
    continuous_cycles_per_s: float  #: wall, best of repeats
    episodic_cycles_per_s: float  #: heel-strike start, no intact wait (tuning); wall, best of repeats
    physics_only_cycles_per_s: float  #: MuJoCo: mujoco.rollout; OpenSim: nan
    cycles: int
    continuous_cpu_cycles_per_s: float = float("nan")
    episodic_cpu_per_s: float = float("nan")
    episodic_intact_per_s: float = float("nan")
    episodic_intact_cpu_per_s: float = float("nan")
    physics_only_cpu_cycles_per_s: float = float("nan")
    python_continuous_cycles_per_s: float = float("nan")
    python_continuous_cpu_cycles_per_s: float = float("nan")
    python_episodic_per_s: float = float("nan")
    python_episodic_cpu_per_s: float = float("nan")
    many_threads: int = 0
    many_per_s: float = float("nan")  #: aggregate evaluations per second of wall time
    many_serial_per_s: float = float("nan")  #: the same population evaluated serially, same run
    #: process CPU seconds per wall second while the walkers ran (> 1: the threads ran at once)
    many_cpu_per_wall: float = float("nan")
    replay_identical: bool | None = None  #: the rollout reached the continuous run's final state exactly
    evaluations: int = 0


def population(subject: Subject, n: int, seed: int = 0) -> list[Impedance]:
    """``n`` impedances near the nominal (each parameter x U(0.95, 1.05), clipped to the box)."""
    rng = np.random.default_rng(seed)
    nom = subject.nominal_impedance.to_array()
    lo, hi = subject.impedance_range.low(), subject.impedance_range.high()
    return [Impedance.from_array(np.clip(nom * rng.uniform(0.95, 1.05, nom.shape), lo, hi)) for _ in range(n)]


def _best(runs: int, fn: Callable[[], tuple[float, float, float]]) -> Rate:
    """``fn() -> (count, wall_s, cpu_s)``; the best rate of ``runs`` calls in each clock."""
    wall = cpu = 0.0
    for _ in range(runs):
        n, w, c = fn()
        wall = max(wall, n / w if w > 0 else 0.0)
        cpu = max(cpu, n / c if c > 0 else 0.0)
    return Rate(wall, cpu)


def _episodic(sim: WalkingSimulator, imps: list[Impedance], *, intact: bool) -> tuple[float, float, float]:
    wall = cpu = 0.0
    n = 0
    for imp in imps:
        r = sim.walk(imp, measure_intact=intact)
        wall += r.wall_s
        cpu += r.cpu_s
        n += len(r.cycles)
    return n, wall, cpu


def _continuous(sim: WalkingSimulator, subject: Subject, n: int) -> tuple[float, float, float]:
    r = sim.walk(subject.nominal_impedance, cycles=n, mode=CONT)
    return len(r.cycles), r.wall_s, r.cpu_s


def _mujoco_replay(sim: WalkingSimulator, subject: Subject, run: WalkResult, repeats: int) -> tuple[Rate, bool]:
    """``mujoco.rollout`` of the continuous run's per-step controls from its initial state."""
    import mujoco
    from mujoco import rollout

    from kneetune.sim.mujoco_backend import MujocoPhysics

    phys = sim.physics
    if not isinstance(phys, MujocoPhysics):
        raise ValueError(f"the rollout ceiling needs a MuJoCo simulator, not {phys.name}")
    m, d = phys.model, phys.data
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    final = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, final, spec)
    n_steps = phys.step_count
    tr = run.traces[0]
    dt, dtp = 1.0 / subject.control_rate_hz, float(m.opt.timestep)
    ends = np.rint((tr.t_s + dt) / dtp).astype(np.int64)  # the loop's step count after each tick
    per_tick = np.diff(np.concatenate(([0], ends)))
    if phys.reference_start != 0:
        raise ValueError("the rollout ceiling replays a walk from its reset; this one restored another pace")
    ref, _ = phys.hip_reference()
    ctrl = np.zeros((1, n_steps, m.nu))
    ctrl[0, :, 0:2] = ref[:n_steps]
    ctrl[0, :, 2:4] = np.repeat(tr.torque_nm, per_tick, axis=0)[:n_steps]
    phys.reset(NOMINAL_GAIT)
    initial = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, initial, spec)
    states = np.empty((1, n_steps, len(initial)))
    sensors = np.empty((1, n_steps, m.nsensordata))
    cycles = len(run.cycles) * (n_steps / float(ends[-1])) if ends[-1] else 0.0

    def once() -> tuple[float, float, float]:
        w0, c0 = time.perf_counter(), time.thread_time()
        rollout.rollout(m, d, initial[None], ctrl, state=states, sensordata=sensors)
        return cycles, time.perf_counter() - w0, time.thread_time() - c0

    rate = _best(repeats, once)
    return rate, bool(np.array_equal(states[0, -1], final))


def bench_mujoco(subject_name: str, *, cycles: int, evaluations: int, repeats: int,
                 threads: int) -> WalkBenchRow:
    from kneetune.sim.compiled import compiled_backend
    from kneetune.sim.many import ManyWalkers

    s = make_subject(subject_name)
    sim = make_simulator("mujoco", s, measure_intact=False)
    py = make_simulator("mujoco", s, measure_intact=False, loop="python")
    loop = compiled_backend().description if sim.loop == "compiled" else f"python: {compiled_backend().description}"
    imps = population(s, evaluations)
    for x in (sim, py):
        x.walk(s.nominal_impedance)  # warm-up: the heel-strike lead-in, caches
    cont = _best(repeats, lambda: _continuous(sim, s, cycles))
    run = sim.walk(s.nominal_impedance, cycles=cycles, mode=CONT, keep_traces=True)
    # the rollout replays the hips' and knees' controls; a footed walker's ankle torques are not in
    # its traces, so its replay would walk with unpowered ankles: no ceiling for it
    ceiling, identical = (_mujoco_replay(sim, s, run, repeats) if s.foot is None
                          else (Rate(float("nan"), float("nan")), None))
    epi = _best(repeats, lambda: _episodic(sim, imps, intact=False))
    epi_intact = _best(repeats, lambda: _episodic(sim, imps, intact=True))
    n_py = max(1, cycles // 4)
    py_cont = _best(repeats, lambda: _continuous(py, s, n_py))
    py_epi = _best(repeats, lambda: _episodic(py, imps[: max(1, evaluations // 4)], intact=False))

    def serial() -> tuple[float, float, float]:
        w0, c0 = time.perf_counter(), time.thread_time()
        n = sum(len(sim.walk(imp).cycles) for imp in imps)
        return n, time.perf_counter() - w0, time.thread_time() - c0

    ser = _best(repeats, serial)
    with ManyWalkers(s, threads=threads) as many:
        many.evaluate_many(imps[:threads])  # warm-up: the heel-strike start, the threads

        concurrency: list[float] = []

        def parallel() -> tuple[float, float, float]:
            w0, c0 = time.perf_counter(), time.process_time()
            n = sum(len(r.cycles) for r in many.evaluate_many(imps))
            w = time.perf_counter() - w0
            concurrency.append((time.process_time() - c0) / w)
            return n, w, w

        par = _best(repeats, parallel)
    return WalkBenchRow(
        backend="mujoco", subject=subject_name, loop=loop,
        continuous_cycles_per_s=cont.wall_per_s, continuous_cpu_cycles_per_s=cont.cpu_per_s,
        episodic_cycles_per_s=epi.wall_per_s, episodic_cpu_per_s=epi.cpu_per_s,
        episodic_intact_per_s=epi_intact.wall_per_s, episodic_intact_cpu_per_s=epi_intact.cpu_per_s,
        physics_only_cycles_per_s=ceiling.wall_per_s, physics_only_cpu_cycles_per_s=ceiling.cpu_per_s,
        python_continuous_cycles_per_s=py_cont.wall_per_s, python_continuous_cpu_cycles_per_s=py_cont.cpu_per_s,
        python_episodic_per_s=py_epi.wall_per_s, python_episodic_cpu_per_s=py_epi.cpu_per_s,
        many_threads=threads, many_per_s=par.wall_per_s, many_serial_per_s=ser.wall_per_s,
        many_cpu_per_wall=max(concurrency),
        replay_identical=identical, cycles=cycles, evaluations=evaluations,
    )


def bench_opensim(subject_name: str, *, cycles: int) -> WalkBenchRow:
    s = make_subject(subject_name)
    sim = make_simulator("opensim", s, measure_intact=False)
    sim.walk(s.nominal_impedance)  # warm-up and the heel-strike lead-in
    cont = _best(1, lambda: _continuous(sim, s, cycles))
    epi = _best(1, lambda: _episodic(sim, population(s, max(1, cycles // 4)), intact=False))
    return WalkBenchRow(
        backend="opensim", subject=subject_name, loop="python",
        continuous_cycles_per_s=cont.wall_per_s, continuous_cpu_cycles_per_s=cont.cpu_per_s,
        episodic_cycles_per_s=epi.wall_per_s, episodic_cpu_per_s=epi.cpu_per_s,
        physics_only_cycles_per_s=float("nan"), cycles=cycles, evaluations=max(1, cycles // 4),
    )


def bench_walk(
    backends: tuple[str, ...], subjects: tuple[str, ...], cycles: dict[str, int], *,
    evaluations: int = 100, repeats: int = 3, threads: int | None = None,
) -> list[WalkBenchRow]:
    rows = []
    n_threads = threads if threads is not None else max(1, min(os.cpu_count() or 1, 8))
    for backend in backends:
        if not backend_available(backend):
            continue
        for name in subjects:
            if backend == "mujoco":
                rows.append(bench_mujoco(name, cycles=cycles[backend], evaluations=evaluations, repeats=repeats,
                                         threads=n_threads))
            else:
                rows.append(bench_opensim(name, cycles=cycles[backend]))
    return rows


#: the presets the walking benchmark measures: the papers' walker, the point-footed adult (the default
#: adult before the footed one: the baseline the footed walker's speed is compared with) and the
#: default, footed adult
WALK_SUBJECTS: tuple[str, ...] = ("tutorial", "adult-compass", "adult")

#: the walking-speed targets (one core, per preset)
TARGET_CONTINUOUS = 250.0
TARGET_EPISODIC = 200.0
TARGET_OPENSIM_RATIO = 25.0


def _share(rate: float, ceiling: float) -> str:
    return "-" if not math.isfinite(ceiling) else f"{100 * rate / ceiling:.0f} %"


def _ceiling(r: WalkBenchRow) -> str:
    if not math.isfinite(r.physics_only_cycles_per_s):
        return "-"
    return f"{r.physics_only_cycles_per_s:.0f} ({r.physics_only_cpu_cycles_per_s:.0f})"


def _load() -> str:
    try:
        one, five, fifteen = os.getloadavg()
    except OSError:
        return "unknown"
    return f"{one:.1f} / {five:.1f} / {fifteen:.1f}"


def markdown(rows: list[WalkBenchRow], command: str, load_before: str, load_after: str) -> str:
    mj = [r for r in rows if r.backend == "mujoco"]
    osim = {r.subject: r for r in rows if r.backend == "opensim"}
    lines = [
        "## Walking simulation throughput",
        "",
        section_preamble(command),
        f"Machine load (1 / 5 / 15 min load average, {os.cpu_count()} cores): {load_before} before, "
        f"{load_after} after: the machine is shared, so every MuJoCo figure is the best of several runs,",
        "given per second of wall time and, in parentheses, per second of the simulating thread's CPU time",
        "(what one free core gives; under load the wall figures are lower).",
        "",
    ]
    if mj:
        r0 = mj[0]
        lines += [
            f"MuJoCo, one core: loop `{r0.loop}`. Continuous: {r0.cycles} consecutive cycles at the nominal",
            f"impedance; episodic: {r0.evaluations} evaluations of impedances near the nominal, each one cycle from",
            "the nominal heel strike (tuning's setting: no wait for the intact knee's cycle; the intact column",
            "waits for it); Python loop: the reference implementation on a quarter of the work; ceiling:",
            "`mujoco.rollout` replaying the continuous run's per-step controls open loop (the physics alone;",
            "`replay exact`: it reached the continuous run's final state bit for bit). Simulation loop only:",
            "model building, the one-time heel-strike lead-in and the feature extraction are excluded.",
            "",
            "| subject | continuous cycles/s | of ceiling | Python loop cycles/s | speed-up | episodic evaluations/s "
            "| with intact cycle | Python loop evaluations/s | ceiling cycles/s (rollout) | replay exact |",
            "|---|---:|---:|---:|---:|---:|---:|---:|---:|---|",
        ]
        for r in mj:
            lines.append(
                f"| {r.subject} | {r.continuous_cycles_per_s:.0f} ({r.continuous_cpu_cycles_per_s:.0f}) "
                f"| {_share(r.continuous_cpu_cycles_per_s, r.physics_only_cpu_cycles_per_s)} "
                f"| {r.python_continuous_cycles_per_s:.0f} ({r.python_continuous_cpu_cycles_per_s:.0f}) "
                f"| x{r.continuous_cpu_cycles_per_s / r.python_continuous_cpu_cycles_per_s:.2f} "
                f"| {r.episodic_cycles_per_s:.0f} ({r.episodic_cpu_per_s:.0f}) "
                f"| {r.episodic_intact_per_s:.0f} ({r.episodic_intact_cpu_per_s:.0f}) "
                f"| {r.python_episodic_per_s:.0f} ({r.python_episodic_cpu_per_s:.0f}) "
                f"| {_ceiling(r)} "
                f"| {'n/a (ankles)' if r.replay_identical is None else 'yes' if r.replay_identical else 'no'} |"
            )
        lines += [
            "",
            f"Many walkers (`ManyWalkers.evaluate_many`, {r0.many_threads} threads, one MjData each, the compiled loop",
            "releasing the GIL): aggregate evaluations per second of wall time over the same population,",
            "beside its serial evaluation in the same run; *CPU / wall*: process CPU seconds per wall second",
            "while the walkers ran (above 1: the threads stepped at the same time; at most the thread count).",
            "On a machine whose cores are busy with other work the gain is bounded by the cores left free.",
            "",
            "| subject | threads | many walkers evaluations/s | serial evaluations/s | gain | CPU / wall |",
            "|---|---:|---:|---:|---:|---:|",
        ]
        for r in mj:
            lines.append(f"| {r.subject} | {r.many_threads} | {r.many_per_s:.0f} | {r.many_serial_per_s:.0f} "
                         f"| x{r.many_per_s / r.many_serial_per_s:.2f} | {r.many_cpu_per_wall:.2f} |")
    if osim:
        lines += [
            "",
            "OpenSim (one run each; episodic from the heel strike without the intact cycle) and the MuJoCo /",
            "OpenSim ratio of the continuous rates (CPU time):",
            "",
            "| subject | OpenSim continuous cycles/s | OpenSim episodic evaluations/s | MuJoCo / OpenSim | N |",
            "|---|---:|---:|---:|---:|",
        ]
        by = {r.subject: r for r in mj}
        for name, o in osim.items():
            ratio = (f"x{by[name].continuous_cpu_cycles_per_s / o.continuous_cpu_cycles_per_s:.0f}"
                     if name in by else "-")
            lines.append(f"| {name} | {o.continuous_cycles_per_s:.1f} ({o.continuous_cpu_cycles_per_s:.1f}) "
                         f"| {o.episodic_cycles_per_s:.1f} ({o.episodic_cpu_per_s:.1f}) | {ratio} | {o.cycles} |")
    if mj:
        lines += ["", "Targets of the walking simulation (one core, CPU-time figures):", ""]
        for r in mj:
            os_row = osim.get(r.subject)
            parts = [
                f"continuous {r.continuous_cpu_cycles_per_s:.0f} cycles/s (target >= {TARGET_CONTINUOUS:.0f})",
                f"episodic {r.episodic_cpu_per_s:.0f} evaluations/s (target >= {TARGET_EPISODIC:.0f})",
            ]
            if os_row is not None:
                parts.append(f"{r.continuous_cpu_cycles_per_s / os_row.continuous_cpu_cycles_per_s:.0f}x OpenSim "
                             f"(target >= {TARGET_OPENSIM_RATIO:.0f}x)")
            lines.append(f"- {r.subject}: " + "; ".join(parts) + ".")
    return "\n".join(lines)


def run_walk_benchmark(out_md: Path | None, *, quick: bool = False) -> list[WalkBenchRow]:
    cycles = {"mujoco": 40 if quick else 200, "opensim": 3 if quick else 12}
    load_before = _load()
    rows = bench_walk(("mujoco", "opensim"), WALK_SUBJECTS, cycles,
                      evaluations=20 if quick else 100, repeats=1 if quick else 5)
    if out_md is not None:
        command = "kneetune bench walk" + (" --quick" if quick else "")
        update_section(out_md, "walk", markdown(rows, command, load_before, _load()))
    return rows


def run_engine_comparison(out_md: Path | None) -> list[EngineComparison]:
    """Per-phase features of MuJoCo and OpenSim at each preset's nominal impedance."""
    rows = [compare_engines(make_subject(name)) for name in WALK_SUBJECTS]
    if out_md is not None:
        lines = [
            "## Cross-engine agreement (MuJoCo vs OpenSim)",
            "",
            section_preamble("kneetune bench engines"),
            "One episodic cycle per engine at the preset's nominal impedance (prosthetic knee,",
            "flexion positive). The conformance test (`tests/sim/test_cross_engine.py`) allows",
            f"{PEAK_TOLERANCE_DEG:g} deg on peaks and {100 * DURATION_TOLERANCE_FRAC:g} % on durations.",
            "",
            "| subject | phase | MuJoCo peak [deg] | OpenSim peak [deg] | diff | MuJoCo [ms] | OpenSim [ms] | diff |",
            "|---|---|---:|---:|---:|---:|---:|---:|",
        ]
        for r in rows:
            lines += r.markdown_rows()
        lines.append("")
        lines.append("Cycle durations [s]: " + ", ".join(
            f"{r.subject} {r.cycle_s[0]:.3f} (MuJoCo) / {r.cycle_s[1]:.3f} (OpenSim)" for r in rows))
        update_section(out_md, "engines", "\n".join(lines))
    return rows
