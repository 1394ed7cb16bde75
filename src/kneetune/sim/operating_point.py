"""Search for a subject's nominal impedance: a clean, human-like, robust cycle.

This is how the presets' nominal impedances were found (``kneetune subject
search``).  A seeded evolution strategy (diagonal Gaussian, rank-weighted
recombination, log-space for K and B) minimises a cost over the 12
prosthetic parameters, with the intact knee using the same table:

* a fall or a broken cycle costs 1e3;
* every phase shorter than ``min_phase_s`` costs quadratically;
* peaks are pulled to a human-like profile (STF 18 deg, STE 5 deg, SWF 60 deg,
  SWE 3 deg) and phase shares of the cycle to (0.17, 0.32, 0.26, 0.25),
  after Winter's able-bodied level-walking knee (facts file);
* the second complete cycle of the same episode must agree with the first
  (repeatable in walking, not only in a fresh start);
* robustness: under ``n_perturb`` random changes of all 12 parameters at
  once (K and B by +-15 %, theta_e by +-3 deg, random signs) the cycle must
  stay clean and its peaks within 4 deg: the nominal point sits inside the
  clean region, not on its edge, so that tuners can reach it.

The result is only a candidate: the clean-cycle property is then tested on
every backend (``tests/sim/test_clean_cycle.py``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from kneetune.features import GaitCycle
from kneetune.impedance import Impedance, ImpedanceRange
from kneetune.sim.clean import clean_cycle_violations
from kneetune.sim.results import EvaluationMode
from kneetune.sim.simulator import Simulator
from kneetune.subjects.model import Subject

HUMAN_PEAKS_DEG = np.array([18.0, 5.0, 60.0, 3.0])
HUMAN_SHARES = np.array([0.17, 0.32, 0.26, 0.25])


@dataclass(frozen=True)
class SearchResult:
    impedance: Impedance
    cost: float
    evaluations: int
    history: tuple[float, ...]


def _cycle_cost(c: GaitCycle, min_phase_s: float) -> float:
    d = c.prosthetic.durations_s()
    p = np.degrees(c.prosthetic.peaks_rad())
    cost = float(np.sum(np.clip(min_phase_s - d, 0.0, None) ** 2) / 0.01**2)
    cost += float(np.sum(((p - HUMAN_PEAKS_DEG) / 5.0) ** 2))
    cost += float(np.sum(((d / d.sum() - HUMAN_SHARES) / 0.03) ** 2))
    return cost


def impedance_cost(
    sim_factory: type | object,
    subject: Subject,
    impedance: Impedance,
    rng: np.random.Generator,
    *,
    n_perturb: int = 4,
    min_phase_s: float = 0.06,
) -> float:
    """Cost of one candidate (lower is better); see the module docstring."""
    sub = replace(subject, nominal_impedance=impedance, intact_impedance=impedance,
                  impedance_range=_wide_range(impedance))
    sim: Simulator = sim_factory(sub)  # type: ignore[operator]
    res = sim.walk(impedance, cycles=2, mode=EvaluationMode.CONTINUOUS)
    if res.fell or len(res.cycles) < 2:
        return 1e3 + 100.0 * (2 - len(res.cycles))
    c0, c1 = res.cycles[0], res.cycles[1]
    cost = _cycle_cost(c0, min_phase_s) + 0.5 * _cycle_cost(c1, min_phase_s)
    base = np.degrees(c0.prosthetic.peaks_rad())
    for _ in range(n_perturb):
        signs = rng.choice([-1.0, 1.0], size=(4, 3))
        arr = impedance.to_array().copy()
        arr[:, :2] *= 1.0 + 0.15 * signs[:, :2]
        arr[:, 2] += math.radians(3.0) * signs[:, 2]
        pert = Impedance.from_array(arr)
        r = sim.walk(pert, cycles=1, mode=EvaluationMode.EPISODIC)
        if r.fell or not r.cycles:
            cost += 200.0
            continue
        c = r.cycles[0]
        if clean_cycle_violations(c.prosthetic):
            cost += 50.0
        cost += float(np.sum(np.clip(min_phase_s - c.prosthetic.durations_s(), 0, None) ** 2) / 0.01**2)
        dev = np.abs(np.degrees(c.prosthetic.peaks_rad()) - base)
        cost += float(np.sum(np.clip(dev - 4.0, 0.0, None) ** 2))
    return cost


def _wide_range(imp: Impedance) -> ImpedanceRange:
    return ImpedanceRange.around(imp, low_factor=0.01, high_factor=100.0, equilibrium_margin_rad=2.0)


def _encode(imp: Impedance) -> NDArray[np.float64]:
    a = imp.to_array().copy()
    a[:, :2] = np.log(a[:, :2])
    return a.reshape(12)


def _decode(z: NDArray[np.float64]) -> Impedance:
    a = z.reshape(4, 3).copy()
    a[:, :2] = np.exp(a[:, :2])
    return Impedance.from_array(a)


def search_operating_point(
    sim_factory: type | object,
    subject: Subject,
    *,
    start: Impedance,
    seed: int = 0,
    generations: int = 40,
    population: int = 16,
    sigma_log: float = 0.3,
    sigma_rad: float = 0.08,
    cost: Callable[..., float] | None = None,
) -> SearchResult:
    """Evolution strategy from ``start``; returns the best impedance found.  ``cost`` (same
    arguments as :func:`impedance_cost`, its default) may replace the cost."""
    impedance_cost_fn = impedance_cost if cost is None else cost
    rng = np.random.default_rng(seed)
    mean = _encode(start)
    sigma = np.tile([sigma_log, sigma_log, sigma_rad], 4)
    mu = population // 2
    w = np.log(mu + 0.5) - np.log(np.arange(1, mu + 1))
    w /= w.sum()
    best_z, best_cost = mean.copy(), impedance_cost_fn(sim_factory, subject, start, rng)
    history = [best_cost]
    evals = 1
    for _ in range(generations):
        zs = mean + sigma * rng.standard_normal((population, 12))
        costs = np.array([impedance_cost_fn(sim_factory, subject, _decode(z), rng) for z in zs])
        evals += population
        order = np.argsort(costs)
        if costs[order[0]] < best_cost:
            best_cost, best_z = float(costs[order[0]]), zs[order[0]].copy()
        elite = zs[order[:mu]]
        new_mean = w @ elite
        spread = np.sqrt(w @ (elite - mean) ** 2)
        sigma = np.clip(0.7 * sigma + 0.3 * spread, 0.01, 1.0)
        mean = new_mean
        history.append(best_cost)
    return SearchResult(_decode(best_z), best_cost, evals, tuple(history))


def describe(imp: Impedance) -> str:
    rows = []
    for name, p in zip(("STF", "STE", "SWF", "SWE"), imp.phases, strict=True):
        rows.append(f"({p.stiffness_nm_per_rad:.6g}, {p.damping_nms_per_rad:.6g}, "
                    f"{math.degrees(p.equilibrium_rad):.6g} deg)  # {name}")
    return "\n".join(rows)
