"""Knee-ankle prosthesis: repetitive motion generation and repetitive learning control.

Implements Li et al., "Neural-dynamics optimization and repetitive learning
control for robotic leg prostheses" (docs/kneeankle.md): the 2-DOF model (:mod:`.model`), desired foot speed sources
(:mod:`.speed`), the per-step QP (:mod:`.qp`), the VPCDNN (:mod:`.vpcdnn`,
compiled by numba through :mod:`.jit` where available) and library solvers
(:mod:`.solvers`), motion generation over a gait (:mod:`.generate`), the
repetitive learning controller with its gains (:mod:`.rlc_params`), PD
baseline and plant (:mod:`.rlc`), the Theta sweep (:mod:`.theta_sweep`), the
QP benchmark (:mod:`.bench`) and figures (:mod:`.figures`).

Conventions: SI units, radians; knee flexion positive; ankle dorsiflexion
positive (see :mod:`.model`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any


def run_qp_benchmark(out_md: Path | None, repeats: int = 5) -> dict[str, Any]:
    """Time every QP solver on the same gait's QPs (see :mod:`.bench`)."""
    from kneetune.kneeankle.bench import run_qp_benchmark as _run

    return _run(out_md, repeats=repeats)


__all__ = ["run_qp_benchmark"]
