"""Varying-parameter convergent-differential neural network (VPCDNN), eqs. (17)-(26).

The network state is the primal-dual vector ``u = [theta; gamma]`` (eq. 17)
in the box ``Omega = {u : u^- <= u <= u^+}`` with ``u^+ = [zeta_ub; varpi]``
and ``u^- = [zeta_lb; -varpi]``.

The paper drives the Lagrange residual ``phi = H u - d`` (eqs. 20-21) to zero
with the varying-parameter law ``phi' = -lambda alpha^(nu t) P_Omega(phi)``
(eq. 22).  Applied literally, ``H u = d`` is only the *equality*-constrained
optimum: the bounds (16) would never be enforced.  This implementation keeps
the paper's ingredients -- the primal-dual state, the box ``Omega`` of eq. (17)
with the large dual bound ``varpi``, the projection ``P_Omega`` of eq. (23),
the varying gain ``lambda alpha^(nu t)`` -- and applies them to the residual
that *is* zero exactly at the optimum of the bounded QP (the projection
equation of the linear variational inequality equivalent to (14)-(16))::

    e(u) = P_Omega(u - (H~ u - d~)) - u,   H~ = [[W, Q^T], [-Q, 0]],  d~ = [-z; -b]
    du/dtau = lambda alpha^(nu tau) (I + H~^T) e(u)

``e(u) = 0`` iff ``u`` satisfies the KKT conditions of (14)-(16); the symmetric
part of ``H~`` is ``diag(W, 0)`` (positive semi-definite), so the network
converges globally (the Lyapunov argument of eqs. 27-31 with
``|u - u*|^2`` in place of ``|phi|^2``).

Discretisation (what runs each 10 ms control step): forward Euler in the
network's own time ``tau`` (dimensionless; an analog network runs many time
constants within one control period), warm-started from the previous step's
state as a continuously running network would be.  The Euler step is
``rho_k * |e|^2 / |(I + H~^T) e|^2`` with ``rho_k = min(dtau lambda
alpha^(nu tau_k), rho_max)``: the varying gain ramps the step up and is capped
where forward Euler would stop being a contraction (``rho < 2``).
Convergence criterion: ``max |e_i| <= tol`` (default 1e-10), i.e. the KKT
conditions hold to 1e-10; ``max_iterations`` bounds the work and a QP that
hits it is counted in ``nonconverged`` (never silent).

Implementation choices that do not change the solution: the network runs on
the Jacobi-scaled QP (``theta = D theta^``, ``D = diag(W)^-1/2``, equality row
normalised; the tolerance applies there), and each step the dual state starts
at the least-squares multiplier of the joints inside their bounds.  Steps
whose desired speed is out of reach come without an equality
(:mod:`kneetune.kneeankle.qp`); the dual state then stays at 0.

Two backends run the same kernel, :func:`network` (scalar arithmetic: for a
3-dimensional state that beats numpy's per-call overhead): ``vpcdnn`` compiles
it with numba (:mod:`kneetune.jit`; the same IEEE operations in the
same order, so the same solutions), ``vpcdnn-python`` interprets it (the
reference).  Without numba, ``vpcdnn`` falls back to the interpreted kernel and
says so (:func:`network_backend`, a one-line ``RuntimeWarning``).
"""

from __future__ import annotations

import functools
import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from kneetune.jit import Backend, jit_kernel
from kneetune.kneeankle.qp import StepQP

Vec = NDArray[np.float64]


@dataclass(frozen=True)
class VPCDNNParams:
    """Network parameters (lambda, alpha, nu from the paper; the rest chosen)."""

    lam: float = 2.0  # lambda, eq. (22)
    alpha: float = math.e  # eq. (22)
    nu: float = 1.0  # eq. (22)
    varpi: float = 1e8  # dual bound, eq. (17)
    dtau: float = 0.5  # Euler step in network time
    rho_max: float = 1.9  # cap of the normalised step (< 2 for a contraction)
    tol: float = 1e-10  # max |e_i| at convergence
    max_iterations: int = 20000
    warm_start: bool = True
    multiplier_init: bool = True

    def __post_init__(self) -> None:
        for name in ("lam", "nu", "varpi", "dtau", "tol"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name}={v} must be finite and > 0")
        if not self.alpha > 1.0:
            raise ValueError(f"alpha={self.alpha} must be > 1 (a growing gain)")
        if not 0.0 < self.rho_max < 2.0:
            raise ValueError(f"rho_max={self.rho_max} outside (0, 2)")
        if self.max_iterations < 1:
            raise ValueError(f"max_iterations={self.max_iterations} must be >= 1")


def network(
    wa: float,
    wb: float,
    wc: float,
    za: float,
    zb: float,
    qa: float,
    qb: float,
    b: float,
    equality: bool,
    la: float,
    lb1: float,
    ua: float,
    ub1: float,
    u0: float,
    u1: float,
    u2: float,
    ramp: Any,
    n_ramp: int,
    rho_max: float,
    tol: float,
    varpi: float,
    max_iterations: int,
    warm_start: bool,
    multiplier_init: bool,
) -> tuple[float, float, float, int, float]:
    """Run the network on one QP (14)-(16); returns ``(theta_0, theta_1, gamma, steps, residual)``.

    QP: ``W = [[wa, wb], [wb, wc]]``, ``z = (za, zb)``, ``Q = (qa, qb)``, ``b``
    (used only if ``equality``), box ``[la, ua] x [lb1, ub1]``.  ``(u0, u1, u2)``
    is the network state left by the previous QP (unscaled ``[theta; gamma]``,
    eq. 17).  ``ramp[k]`` for ``k < n_ramp`` are the varying gains
    ``dtau lambda alpha^(nu k dtau)`` of eq. (22), then ``rho_max``.  Scalar
    code only, so that numba compiles it as it is (module docstring).
    """
    # Diagonal (Jacobi) scaling theta = D theta^ with D = diag(W)^-1/2, and the
    # equality row normalised: an equivalent QP whose network is far better
    # conditioned (the box stays a box: zeta^ = zeta / D).
    d0s = 1.0 / math.sqrt(wa)
    d1s = 1.0 / math.sqrt(wc)
    w00 = 1.0
    w11 = 1.0
    w01 = wb * d0s * d1s
    if equality:
        q0 = qa * d0s
        q1 = qb * d1s
        qn = math.sqrt(q0 * q0 + q1 * q1)
        q0 = q0 / qn
        q1 = q1 / qn
        bs = b / qn
    else:  # no equality: the dual state stays at 0 (e_2 = 0)
        q0 = 0.0
        q1 = 0.0
        bs = 0.0
        qn = 1.0
    z0 = za * d0s
    z1 = zb * d1s
    lb0 = la / d0s
    lbs1 = lb1 / d1s
    ub0 = ua / d0s
    ubs1 = ub1 / d1s
    wv = varpi
    if warm_start:  # the previous state, in this QP's scaling
        t0 = u0 / d0s
        t1 = u1 / d1s
        g = u2 * qn
    else:
        t0 = 0.0
        t1 = 0.0
        g = 0.0
    if multiplier_init:
        # Start the dual state at the least-squares multiplier of the joints
        # that are strictly inside their bounds (stationarity on those).
        t0 = lb0 if t0 < lb0 else ub0 if t0 > ub0 else t0
        t1 = lbs1 if t1 < lbs1 else ubs1 if t1 > ubs1 else t1
        num = 0.0
        den = 0.0
        if lb0 < t0 < ub0:
            num += q0 * (w00 * t0 + w01 * t1 + z0)
            den += q0 * q0
        if lbs1 < t1 < ubs1:
            num += q1 * (w01 * t0 + w11 * t1 + z1)
            den += q1 * q1
        if den > 1e-12:
            g = -num / den
    res = math.inf
    k = max_iterations  # network steps taken (all of them unless it converges)
    for it in range(max_iterations):
        # F = H~ u - d~
        f0 = w00 * t0 + w01 * t1 + q0 * g + z0
        f1 = w01 * t0 + w11 * t1 + q1 * g + z1
        f2 = bs - q0 * t0 - q1 * t1
        # e = P_Omega(u - F) - u, eq. (23) applied to the projection equation
        a0 = t0 - f0
        a1 = t1 - f1
        a2 = g - f2
        e0 = (lb0 if a0 < lb0 else ub0 if a0 > ub0 else a0) - t0
        e1 = (lbs1 if a1 < lbs1 else ubs1 if a1 > ubs1 else a1) - t1
        e2 = (-wv if a2 < -wv else wv if a2 > wv else a2) - g
        res = max(abs(e0), abs(e1), abs(e2))
        if res <= tol:
            k = it
            break
        # (I + H~^T) e
        d0 = e0 + w00 * e0 + w01 * e1 - q0 * e2
        d1 = e1 + w01 * e0 + w11 * e1 - q1 * e2
        d2 = e2 + q0 * e0 + q1 * e1
        rho = ramp[it] if it < n_ramp else rho_max  # lambda alpha^(nu tau), capped
        step = rho * (e0 * e0 + e1 * e1 + e2 * e2) / (d0 * d0 + d1 * d1 + d2 * d2)
        t0 += step * d0
        t1 += step * d1
        g += step * d2
    return t0 * d0s, t1 * d1s, g / qn, k, res


@functools.cache
def _compiled_network() -> tuple[Callable[..., tuple[float, float, float, int, float]], Backend]:
    """:func:`network` compiled (once per process), warmed up; or the fallback, with a warning."""
    fn, backend = jit_kernel(network)
    if backend.compiled:  # compile (or load from the cache) now, not inside a timed solve
        qp = (1.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0, True, -1.0, -1.0, 1.0, 1.0)  # W = I, z = 0, theta_0 = 0
        fn(*qp, 0.0, 0.0, 0.0, np.ones(1), 1, 1.9, 1e-10, 1e8, 9, True, True)
    else:
        warnings.warn(f"kneetune: the VPCDNN runs as {backend.description}", RuntimeWarning, stacklevel=3)
    return fn, backend


def network_backend() -> Backend:
    """How ``vpcdnn`` runs on this machine (numba, or the pure-Python fallback)."""
    return _compiled_network()[1]


class VPCDNNSolver:
    """The VPCDNN as a per-step QP solver with state carried across steps.

    ``compiled=True`` (``vpcdnn``) runs :func:`network` compiled by numba, or
    interpreted where numba is unavailable (:func:`network_backend`);
    ``compiled=False`` (``vpcdnn-python``) always interprets it.
    """

    def __init__(self, params: VPCDNNParams | None = None, compiled: bool = True) -> None:
        self.params = params or VPCDNNParams()
        p = self.params
        n_ramp = 0
        gains: list[float] = []
        while n_ramp < p.max_iterations:
            rho = p.dtau * p.lam * p.alpha ** (p.nu * n_ramp * p.dtau)
            if rho >= p.rho_max:
                break
            gains.append(rho)
            n_ramp += 1
        self.name = "vpcdnn" if compiled else "vpcdnn-python"
        if compiled:
            self._network, self.backend = _compiled_network()
        else:
            self._network, self.backend = network, Backend(False, "pure Python (reference)")
        # numba gets an array (one type for any length, including 0); Python a tuple of floats
        self._ramp: Any = np.array(gains, dtype=np.float64) if self.backend.compiled else tuple(gains)
        self._n_ramp = len(gains)
        self.reset()

    def reset(self) -> None:
        self._u = (0.0, 0.0, 0.0)
        self.last_iterations = 0
        self.last_residual = math.inf
        self.nonconverged = 0

    def solve(self, qp: StepQP) -> Vec:
        p = self.params
        (wa, wb), (_, wc) = qp.W.tolist()
        za, zb = qp.z.tolist()
        qa, qb = qp.Q.tolist()
        la, lb1 = qp.lb.tolist()
        ua, ub1 = qp.ub.tolist()
        u0, u1, u2 = self._u
        t0, t1, g, k, res = self._network(
            wa, wb, wc, za, zb, qa, qb, qp.b, qp.equality, la, lb1, ua, ub1, u0, u1, u2, self._ramp, self._n_ramp,
            p.rho_max, p.tol, p.varpi, p.max_iterations, p.warm_start, p.multiplier_init,
        )
        if res > p.tol:
            self.nonconverged += 1
        self._u = (t0, t1, g)
        self.last_iterations = k
        self.last_residual = res
        return np.array([t0, t1])
