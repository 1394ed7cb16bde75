"""Exact minimisers of many small box-constrained convex QPs at once, by enumerating active sets.

``min_u u'Pu + 2 c_k'u`` over ``lb <= u <= ub`` for rows ``c_k`` (one P, many linear
terms), ``P`` symmetric positive definite, ``n`` at most 4.  Each variable is free, at
its lower or at its upper bound: ``3^n`` patterns (27 for PICE's 3 actions).  For a
pattern the free variables solve the reduced equations ``P_FF u_F = -(c_F + P_FB u_B)``;
a candidate that lies in the box is feasible, and the minimiser is the feasible
candidate of least objective, because the minimiser of a strictly convex QP is the
solution of the reduced equations of its own active set (so it is among the candidates)
and every feasible candidate's objective is at least the minimum.  One reduced
factorisation per free set (``2^n``) serves all rows, so the cost is a few vectorised
solves instead of one QP solver call per row.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

MAX_VARIABLES = 4


def enumerate_rows(p_mat: Array, c: Array, lb: Array, ub: Array, tol: Array) -> Array:
    """The kernel of :func:`box_qp_rows`, in scalar loops so that numba compiles it
    (:func:`kneetune.jit.jit_kernel`)."""
    n = p_mat.shape[0]
    rows = c.shape[0]
    patterns = 3 ** n
    state = np.zeros((patterns, n), dtype=np.int64)  # 0 free, 1 at lb, 2 at ub
    inv = np.zeros((patterns, n, n))
    for k in range(patterns):
        code = k
        for i in range(n):
            state[k, i] = code % 3
            code //= 3
        free = np.array([i for i in range(n) if state[k, i] == 0], dtype=np.int64)
        nf = free.shape[0]
        if nf > 0:
            sub = np.empty((nf, nf))
            for a in range(nf):
                for b in range(nf):
                    sub[a, b] = p_mat[free[a], free[b]]
            sub_inv = np.linalg.inv(sub)
            for a in range(nf):
                for b in range(nf):
                    inv[k, free[a], free[b]] = sub_inv[a, b]
    out = np.zeros((rows, n))
    u = np.zeros(n)
    rhs = np.zeros(n)
    for row in range(rows):
        best = np.inf
        for k in range(patterns):
            for i in range(n):
                u[i] = lb[i] if state[k, i] == 1 else (ub[i] if state[k, i] == 2 else 0.0)
            for i in range(n):
                if state[k, i] == 0:
                    acc = c[row, i]
                    for j in range(n):
                        if state[k, j] != 0:
                            acc += p_mat[i, j] * u[j]
                    rhs[i] = acc
            feasible = True
            for i in range(n):
                if state[k, i] == 0:
                    acc = 0.0
                    for j in range(n):
                        if state[k, j] == 0:
                            acc -= inv[k, i, j] * rhs[j]
                    u[i] = acc
                    if acc < lb[i] - tol[i] or acc > ub[i] + tol[i]:
                        feasible = False
            if not feasible:
                continue
            value = 0.0
            for i in range(n):
                pu = 0.0
                for j in range(n):
                    pu += p_mat[i, j] * u[j]
                value += u[i] * pu + 2.0 * c[row, i] * u[i]
            if value < best:
                best = value
                for i in range(n):
                    out[row, i] = min(max(u[i], lb[i]), ub[i])
    return out


@functools.cache
def _kernel() -> Any:
    from kneetune.jit import jit_kernel

    fn, _ = jit_kernel(enumerate_rows)
    return fn


def box_qp_rows(p_mat: Array, c: Array, lb: Array, ub: Array, *, feasibility: float = 1e-12,
                kernel: Any = None) -> Array:
    """The minimiser of ``u'Pu + 2 c_k'u`` on ``[lb, ub]`` for every row ``c_k`` of ``c`` (N, n)
    (``kernel``: the compiled :func:`enumerate_rows` by default)."""
    p_mat = np.ascontiguousarray(p_mat, dtype=float)
    c = np.ascontiguousarray(np.atleast_2d(np.asarray(c, dtype=float)))
    lb = np.ascontiguousarray(lb, dtype=float)
    ub = np.ascontiguousarray(ub, dtype=float)
    n = p_mat.shape[0]
    if not 1 <= n <= MAX_VARIABLES or p_mat.shape != (n, n) or c.shape[1] != n or lb.shape != (n,) \
            or ub.shape != (n,):
        raise ValueError(f"box_qp_rows: P {p_mat.shape}, c {c.shape}, lb {lb.shape}, ub {ub.shape} "
                         f"do not agree (at most {MAX_VARIABLES} variables)")
    if np.any(lb > ub):
        raise ValueError("box_qp_rows: a lower bound exceeds its upper bound")
    tol = feasibility * np.maximum(1.0, np.maximum(np.abs(lb), np.abs(ub)))
    return np.asarray((kernel or _kernel())(p_mat, c, lb, ub, tol), dtype=float)
