"""A small box-constrained convex quadratic program: ``min 1/2 u'Hu + g'u``, ``lo <= u <= hi``.

The Newton tuner's step (:mod:`kneetune.tuners.newton`) needs it for 12
variables at every gait cycle.  It is the primal active-set method for convex
QPs (Nocedal & Wright, *Numerical Optimization*, 2nd ed., Algorithm 16.3)
specialised to bounds: from the feasible ``u = 0`` (``lo <= 0 <= hi``), solve
the equality-constrained problem on the free variables, step to it or to the
first bound in the way (which joins the working set), and release the bound
whose multiplier is most negative once the free problem is solved.  For a
symmetric positive definite ``H`` it ends at the exact minimiser in finitely
many iterations (at most a few dozen for 12 variables).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def box_qp(h: Array, g: Array, lo: Array, hi: Array, *, max_iterations: int = 200) -> Array:
    """The minimiser of ``1/2 u'Hu + g'u`` over the box ``[lo, hi]`` (``lo <= 0 <= hi``, H SPD)."""
    hm = np.asarray(h, dtype=float)
    gv = np.asarray(g, dtype=float)
    lo_v = np.asarray(lo, dtype=float)
    hi_v = np.asarray(hi, dtype=float)
    n = gv.shape[0]
    if hm.shape != (n, n) or lo_v.shape != (n,) or hi_v.shape != (n,):
        raise ValueError(f"box_qp: H {hm.shape}, g {gv.shape}, lo {lo_v.shape}, hi {hi_v.shape} do not agree")
    if np.any(lo_v > hi_v):
        raise ValueError("box_qp: a lower bound exceeds its upper bound")
    if np.any(lo_v > 0) or np.any(hi_v < 0):
        raise ValueError("box_qp: the box must contain u = 0")
    u = np.zeros(n)
    at = np.zeros(n, dtype=np.int8)  # working set: -1 at lo, +1 at hi, 0 free
    scale = max(1.0, float(np.max(np.abs(gv))), float(np.max(np.abs(hm))))
    for _ in range(max_iterations):
        grad = hm @ u + gv
        free = at == 0
        p = np.zeros(n)
        if free.any():
            p[free] = np.linalg.solve(hm[np.ix_(free, free)], -grad[free])
        if np.max(np.abs(p)) <= 1e-12 * max(1.0, float(np.max(np.abs(u)))):
            mult = np.where(at < 0, grad, np.where(at > 0, -grad, np.inf))  # KKT multipliers of the bounds
            i = int(np.argmin(mult))
            if mult[i] >= -1e-12 * scale:
                return u
            at[i] = 0  # release the bound that most wants to move inwards
            continue
        alpha, block, side = 1.0, -1, 0
        for j in np.flatnonzero(free & (p != 0.0)):
            bound, s = (lo_v[j], -1) if p[j] < 0 else (hi_v[j], 1)
            t = (bound - u[j]) / p[j]
            if t < alpha:
                alpha, block, side = t, int(j), s
        u = u + max(alpha, 0.0) * p
        if block >= 0:
            at[block] = side
            u[block] = lo_v[block] if side < 0 else hi_v[block]
    raise ValueError(f"box_qp did not converge in {max_iterations} iterations (is H positive definite?)")
