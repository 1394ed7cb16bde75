"""Benchmark of PICE's offline training (Algorithm 1): wall time on 135 samples per phase.

The issue's target is offline training on 135 samples in at most 0.5 s (the
PICE paper took 10 s, Section V-D1).  :func:`time_offline` trains the four
phases on

* ``synthetic``: 135 samples per phase of a random stable linear system
  ``x' = 0.9 x + B u + noise`` in the paper's units (x uniform in the unit
  box at each of 9 restarts, Gaussian behaviour ``u ~ N(0, 0.5^2)`` clipped to
  the box), once with the compiled iteration (21) and once with the same
  function in pure Python (the baseline measured in the same run);
* each dataset file given (``kneetune data collect``), compiled kernel only,
  cut to its first ``samples`` samples per phase.

Each row is the best of ``repeats`` trainings (numba's compilation happens
in a warm-up training first), with the policy iterations, the converged
phases and the steps of eq. (21), for each policy evaluation asked for
(``paper``: eq. (21); ``regularised``: the least projected Bellman error by ADMM, with its
own QP solver, :class:`~kneetune.tuners.pice.PICEConfig`; the Python-kernel baseline
is the paper's).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from kneetune.report.benchmarks_md import section_preamble, update_section
from kneetune.task.observation import N_ACTION
from kneetune.tuners import pice
from kneetune.tuners.pice import PICEConfig


@dataclass(frozen=True)
class OfflineTiming:
    source: str  #: "synthetic" or the dataset file
    kernel: str  #: "compiled" or "python"
    samples_per_phase: int
    best_s: float  #: best wall time of one four-phase training [s]
    iterations: tuple[int, ...]  #: policy iterations per phase
    converged: tuple[bool, ...]  #: ||r^(i) - r^(i-1)|| <= epsilon_a per phase
    inner_steps: int  #: steps of eq. (21) (regularised: ADMM iterations), all phases
    evaluation: str = "paper"  #: the policy evaluation (``pice.evaluation``)


def synthetic_samples(samples: int, seed: int) -> list[tuple[Any, Any, Any, Any]]:
    """(x, u, g, x') per phase in the paper's units from a random stable linear system."""
    if isinstance(samples, bool) or not isinstance(samples, int) or not 3 <= samples <= 100_000:
        raise ValueError(f"samples = {samples!r} must be an integer in [3, 100000]")
    rng = np.random.default_rng(seed)
    cfg = PICEConfig()
    out = []
    for _ in range(4):
        b = rng.normal(scale=0.3, size=(2, 3))
        xs, us, xn = [], [], []
        x = rng.uniform(-1, 1, 2)
        for n in range(samples):
            if n % 15 == 0:
                x = rng.uniform(-1, 1, 2)
            u = np.clip(rng.normal(scale=0.5, size=3), -1, 1)
            nxt = 0.9 * x + b @ u + rng.normal(scale=0.02, size=2)
            xs.append(x)
            us.append(u)
            xn.append(nxt)
            x = nxt
        xa, ua = np.array(xs), np.array(us)
        out.append((xa, ua, cfg.stage_cost(xa, ua), np.array(xn)))
    return out


def _train(phases: list[tuple[Any, Any, Any, Any]], cfg: PICEConfig, seed: int,
           kernel: Any) -> tuple[float, list[pice.OfflineResult]]:
    rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(4)]
    box = np.ones(N_ACTION)
    t0 = time.perf_counter()
    res = [pice.offline_pice(x, u, g, xn, cfg, pice.initial_matrix(cfg, rngs[m]), -box, box, kernel)
           for m, (x, u, g, xn) in enumerate(phases)]
    return time.perf_counter() - t0, res


def _row(source: str, kernel_name: str, phases: list[tuple[Any, Any, Any, Any]], cfg: PICEConfig, seed: int,
         kernel: Any, repeats: int) -> OfflineTiming:
    _train(phases, cfg, seed, kernel)  # warm-up: numba compiles (or loads its cache)
    best = float("inf")
    res: list[pice.OfflineResult] = []
    for _ in range(repeats):
        t, res = _train(phases, cfg, seed, kernel)
        best = min(best, t)
    return OfflineTiming(source, kernel_name, min(len(p[2]) for p in phases), best,
                         tuple(r.iterations for r in res), tuple(r.converged for r in res),
                         sum(r.inner_iterations for r in res), cfg.evaluation)


def time_offline(samples: int = 135, repeats: int = 3, seed: int = 0,
                 data_files: Sequence[str | Path] = (), python_baseline: bool = True,
                 evaluations: Sequence[str] = ("paper",)) -> list[OfflineTiming]:
    """Time Algorithm 1 on ``samples`` samples per phase with each of ``evaluations`` (module docstring)."""
    if isinstance(repeats, bool) or not isinstance(repeats, int) or not 1 <= repeats <= 100:
        raise ValueError(f"repeats = {repeats!r} must be an integer in [1, 100]")
    if not evaluations:
        raise ValueError("give at least one evaluation (paper, regularised)")
    configs = [PICEConfig(evaluation=e) for e in dict.fromkeys(evaluations)]
    compiled = pice._iterate21()
    synthetic = synthetic_samples(samples, seed)
    datasets: list[tuple[str, list[tuple[Any, Any, Any, Any]]]] = []
    if data_files:
        from kneetune.task.dataset import read_datasets

        for f in data_files:
            data = read_datasets([f])
            phases = []
            for m in range(4):
                x, u, g, xn = pice.offline_samples(data.phase(m), m, configs[0])
                phases.append((x[:samples], u[:samples], g[:samples], xn[:samples]))
            datasets.append((str(f), phases))
    rows = []
    for cfg in configs:
        rows.append(_row("synthetic", "compiled", synthetic, cfg, seed, compiled, repeats))
        if python_baseline and cfg.evaluation == "paper":
            rows.append(_row("synthetic", "python", synthetic, cfg, seed, pice.iterate21, repeats))
        rows += [_row(name, "compiled", phases, cfg, seed, compiled, repeats) for name, phases in datasets]
    return rows


def offline_section(rows: list[OfflineTiming], command: str,
                    load: tuple[float, float] | None = None) -> str:
    """The BENCHMARKS.md section; ``load``: the 1-minute load average at the start and end."""
    lines = [
        "## PICE offline training (Algorithm 1)",
        "",
        section_preamble(command)
        + ("" if load is None else f"- load average (1 min) at the start / end: {load[0]:.1f} / {load[1]:.1f} "
           "(timings under load are not comparable across runs; the rows of one run are)\n"),
        "One training = Algorithm 1 on the four phases (policy iteration until ||r(i) - r(i-1)|| <= 1e-4, "
        "at most 100 iterations; eq. (21) at most 200 steps per evaluation), best of the repeats. "
        "Target: 135 samples in at most 0.5 s (the paper: 10 s).",
        "",
        "| data | evaluation | kernel | samples per phase | best wall [s] | policy iterations per phase "
        "| phases converged | inner steps ((21) or ADMM) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(f"| {r.source} | {r.evaluation} | {r.kernel} | {r.samples_per_phase} | {r.best_s:.3f} | "
                     f"{', '.join(map(str, r.iterations))} | {sum(r.converged)}/4 | {r.inner_steps} |")
    return "\n".join(lines) + "\n"


def write_offline_section(path: str | Path, rows: list[OfflineTiming], command: str,
                          load: tuple[float, float] | None = None) -> Path:
    return update_section(path, "pice-offline", offline_section(rows, command, load))
