"""numba kernels for the small networks of GPI and NFQCA: forward, backward and iRprop- in scalar loops.

Imported only through :func:`kneetune.tuners.networks.kernels`, which falls back to
the NumPy reference (:class:`~kneetune.tuners.networks.MLP`, :func:`~kneetune.tuners.networks.rprop`)
when numba is missing or disabled.  Each kernel runs a whole Rprop training (all
epochs) in one call, which is where the reference spends its time: a dozen small
NumPy calls per epoch on 40 samples.

The arithmetic is the reference's (the same network ``y = out(W2 [phi(W1 [z; 1]); 1])``,
the same loss, gradient and iRprop- rule) up to rounding: sums run in another order
than BLAS, and the bipolar unit ``phi(v) = tanh(v / 2)`` is evaluated as
``2 / (1 + e^-v) - 1`` (one ``exp``, half the cost of ``tanh``; both are exact to
about 1e-16 absolute).  So the two agree to rounding, not bitwise: Rprop moves by
the sign of each gradient component, so the trajectories are equal until a
component within rounding of zero changes sign.  Parameters are one flat vector
``[W1.ravel(), W2.ravel()]`` (row-major), as ``MLP.params()``.  Output kinds: 0 linear,
1 bipolar, 2 logistic (``networks.OUTPUTS``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from kneetune.jit import njit_cached


def _njit(fn: Callable[..., Any]) -> Any:
    """``numba.njit`` cached on disk, or in memory when no cache location is writable."""
    return njit_cached(fn)[0]


@_njit
def _forward(w1: Any, w2: Any, kind: int, z: Any, h: Any, y: Any) -> None:
    """Hidden activations ``h`` (N, H) and outputs ``y`` (N, n_out) of inputs ``z`` (N, n_in)."""
    n, n_in = z.shape
    n_hidden = w1.shape[0]
    n_out = w2.shape[0]
    for i in range(n):
        for j in range(n_hidden):
            v = w1[j, n_in]
            for k in range(n_in):
                v += z[i, k] * w1[j, k]
            h[i, j] = 2.0 / (1.0 + np.exp(-v)) - 1.0
        for o in range(n_out):
            v = w2[o, n_hidden]
            for j in range(n_hidden):
                v += h[i, j] * w2[o, j]
            if kind == 0:
                y[i, o] = v
            elif kind == 1:
                y[i, o] = 2.0 / (1.0 + np.exp(-v)) - 1.0
            else:
                y[i, o] = 1.0 / (1.0 + np.exp(-v))


@_njit
def _backward(w1: Any, w2: Any, kind: int, z: Any, h: Any, y: Any, dy: Any, gw1: Any, gw2: Any,
              dz: Any, params: bool, inputs: bool) -> None:
    """Back-propagation of ``dy`` = d loss / d outputs: weight gradients into ``gw1``, ``gw2`` (when
    ``params``) and input gradients into ``dz`` (when ``inputs``)."""
    n, n_in = z.shape
    n_hidden = w1.shape[0]
    n_out = w2.shape[0]
    if params:
        gw1[:, :] = 0.0
        gw2[:, :] = 0.0
    dv = np.empty(n_out)
    dh = np.empty(n_hidden)
    for i in range(n):
        for o in range(n_out):
            if kind == 0:
                dv[o] = dy[i, o]
            elif kind == 1:
                dv[o] = dy[i, o] * 0.5 * (1.0 - y[i, o] * y[i, o])
            else:
                dv[o] = dy[i, o] * y[i, o] * (1.0 - y[i, o])
            if params:
                for j in range(n_hidden):
                    gw2[o, j] += dv[o] * h[i, j]
                gw2[o, n_hidden] += dv[o]
        for j in range(n_hidden):
            s = 0.0
            for o in range(n_out):
                s += dv[o] * w2[o, j]
            dh[j] = s * 0.5 * (1.0 - h[i, j] * h[i, j])
            if params:
                for k in range(n_in):
                    gw1[j, k] += dh[j] * z[i, k]
                gw1[j, n_in] += dh[j]
        if inputs:
            for k in range(n_in):
                s = 0.0
                for j in range(n_hidden):
                    s += dh[j] * w1[j, k]
                dz[i, k] = s


@_njit
def _rprop_step(p: Any, grad: Any, prev: Any, step: Any, step_min: float, step_max: float) -> None:
    """One iRprop- update of ``p`` in place (``prev`` and ``step`` carried between epochs)."""
    for t in range(p.shape[0]):
        sign = grad[t] * prev[t]
        g = grad[t]
        if sign > 0:
            step[t] = min(step[t] * 1.2, step_max)
        elif sign < 0:
            step[t] = max(step[t] * 0.5, step_min)
            g = 0.0
        if g > 0:
            p[t] -= step[t]
        elif g < 0:
            p[t] += step[t]
        prev[t] = g


@_njit
def _regression_loss(p: Any, n_hidden: int, kind: int, z: Any, target: Any, h: Any, y: Any, dy: Any,
                     grad: Any, dz: Any) -> Any:
    n, n_in = z.shape
    n_out = target.shape[1]
    n1 = n_hidden * (n_in + 1)
    w1 = p[:n1].reshape((n_hidden, n_in + 1))
    w2 = p[n1:].reshape((n_out, n_hidden + 1))
    _forward(w1, w2, kind, z, h, y)
    total = 0.0
    for i in range(n):
        row = 0.0
        for o in range(n_out):
            e = y[i, o] - target[i, o]
            row += e * e
            dy[i, o] = e / n
        total += row
    _backward(w1, w2, kind, z, h, y, dy, grad[:n1].reshape((n_hidden, n_in + 1)),
              grad[n1:].reshape((n_out, n_hidden + 1)), dz, True, False)
    return 0.5 * (total / n)


@_njit
def regression_loss_grad(p: Any, n_hidden: int, kind: int, z: Any, target: Any) -> tuple[float, Any]:
    """(half the mean squared error, gradient) of the network ``p`` on (z, target) (for checks)."""
    n, n_in = z.shape
    grad = np.empty_like(p)
    loss = _regression_loss(p, n_hidden, kind, z, target, np.empty((n, n_hidden)), np.empty(target.shape),
                            np.empty(target.shape), grad, np.empty((n, n_in)))
    return loss, grad


@_njit
def fit(p0: Any, n_hidden: int, kind: int, z: Any, target: Any, epochs: int, tolerance: float, step0: float,
        step_min: float, step_max: float) -> tuple[Any, float, int]:
    """Rprop least squares of the network ``p0`` (``n_hidden`` units, output ``kind``) on (z, target):
    (params, half the mean squared error, epochs run), as ``networks.fit`` with ``networks.rprop``."""
    n, n_in = z.shape
    p = p0.copy()
    grad = np.empty_like(p)
    prev = np.zeros_like(p)
    step = np.full_like(p, step0)
    h = np.empty((n, n_hidden))
    y = np.empty(target.shape)
    dy = np.empty(target.shape)
    dz = np.empty((n, n_in))
    loss = _regression_loss(p, n_hidden, kind, z, target, h, y, dy, grad, dz)
    for epoch in range(1, epochs + 1):
        if loss <= tolerance:
            return p, loss, epoch - 1
        _rprop_step(p, grad, prev, step, step_min, step_max)
        loss = _regression_loss(p, n_hidden, kind, z, target, h, y, dy, grad, dz)
    return p, loss, epochs


@_njit
def _gpi_actor_loss(pa: Any, ha_n: int, w1c: Any, w2c: Any, x: Any, theta: Any, r_x: Any, r_u: Any,
                    discount: float, buf: Any, grad: Any) -> Any:
    """mean[U(x, a(x)) + gamma V(F(x, a(x)))] and its gradient in the actor's weights (GPI's improvement)."""
    n, n_x = x.shape
    n_u = r_u.shape[0]
    hu, u, xn, hv, v, ones, dvdx, du, dummy = buf
    n1 = ha_n * (n_x + 1)
    w1a = pa[:n1].reshape((ha_n, n_x + 1))
    w2a = pa[n1:].reshape((n_u, ha_n + 1))
    _forward(w1a, w2a, 1, x, hu, u)
    for i in range(n):  # the affine model x' = Theta' [x; u; 1]
        for s in range(n_x):
            acc = theta[n_x + n_u, s]
            for k in range(n_x):
                acc += x[i, k] * theta[k, s]
            for a in range(n_u):
                acc += u[i, a] * theta[n_x + a, s]
            xn[i, s] = acc
    _forward(w1c, w2c, 0, xn, hv, v)
    _backward(w1c, w2c, 0, xn, hv, v, ones, dummy, dummy, dvdx, False, True)
    total = 0.0
    for i in range(n):
        c = 0.0
        for k in range(n_x):
            c += x[i, k] * x[i, k] * r_x[k]
        for a in range(n_u):
            c += u[i, a] * u[i, a] * r_u[a]
        total += c + discount * v[i, 0]
        for a in range(n_u):
            acc = 0.0
            for s in range(n_x):
                acc += dvdx[i, s] * theta[n_x + a, s]
            du[i, a] = (2.0 * u[i, a] * r_u[a] + discount * acc) / n
    _backward(w1a, w2a, 1, x, hu, u, du, grad[:n1].reshape((ha_n, n_x + 1)),
              grad[n1:].reshape((n_u, ha_n + 1)), dummy, True, False)
    return total / n


@_njit
def _gpi_buffers(n: int, n_x: int, n_u: int, actor_hidden: int, critic_hidden: int) -> Any:
    return (np.empty((n, actor_hidden)), np.empty((n, n_u)), np.empty((n, n_x)), np.empty((n, critic_hidden)),
            np.empty((n, 1)), np.ones((n, 1)), np.empty((n, n_x)), np.empty((n, n_u)), np.empty((1, 1)))


@_njit
def gpi_actor_loss_grad(pa: Any, actor_hidden: int, pc: Any, critic_hidden: int, x: Any, theta: Any, r_x: Any,
                        r_u: Any, discount: float) -> tuple[float, Any]:
    """(loss, gradient) of GPI's improvement objective at the actor weights ``pa`` (for checks)."""
    n, n_x = x.shape
    n1 = critic_hidden * (n_x + 1)
    grad = np.empty_like(pa)
    buf = _gpi_buffers(n, n_x, r_u.shape[0], actor_hidden, critic_hidden)
    loss = _gpi_actor_loss(pa, actor_hidden, pc[:n1].reshape((critic_hidden, n_x + 1)),
                           pc[n1:].reshape((1, critic_hidden + 1)), x, theta, r_x, r_u, discount, buf, grad)
    return loss, grad


@_njit
def gpi_improve(pa0: Any, actor_hidden: int, pc: Any, critic_hidden: int, x: Any, theta: Any, r_x: Any,
                r_u: Any, discount: float, epochs: int, step0: float, step_min: float,
                step_max: float) -> Any:
    """GPI's policy improvement by Rprop (``GPILearner._improve``): the actor's new weights."""
    n, n_x = x.shape
    n_u = r_u.shape[0]
    n1 = critic_hidden * (n_x + 1)
    w1c = pc[:n1].reshape((critic_hidden, n_x + 1))
    w2c = pc[n1:].reshape((1, critic_hidden + 1))
    buf = _gpi_buffers(n, n_x, n_u, actor_hidden, critic_hidden)
    p = pa0.copy()
    grad = np.empty_like(p)
    prev = np.zeros_like(p)
    step = np.full_like(p, step0)
    loss = _gpi_actor_loss(p, actor_hidden, w1c, w2c, x, theta, r_x, r_u, discount, buf, grad)
    for _ in range(epochs):
        if loss <= 0.0:  # the reference's rprop with tolerance 0
            return p
        _rprop_step(p, grad, prev, step, step_min, step_max)
        loss = _gpi_actor_loss(p, actor_hidden, w1c, w2c, x, theta, r_x, r_u, discount, buf, grad)
    return p


@_njit
def _nfqca_actor_loss(pa: Any, ha_n: int, n_u: int, w1c: Any, w2c: Any, s: Any, buf: Any, grad: Any) -> Any:
    """mean Q(s, pi(s)) (critic scale) and its gradient in the actor's weights (NFQCA's actor step)."""
    n, n_s = s.shape
    hu, u, su, hq, q, dq, dsu, dummy = buf
    n1 = ha_n * (n_s + 1)
    w1a = pa[:n1].reshape((ha_n, n_s + 1))
    w2a = pa[n1:].reshape((n_u, ha_n + 1))
    _forward(w1a, w2a, 1, s, hu, u)
    for i in range(n):
        for k in range(n_s):
            su[i, k] = s[i, k]
        for a in range(n_u):
            su[i, n_s + a] = u[i, a]
    _forward(w1c, w2c, 2, su, hq, q)
    _backward(w1c, w2c, 2, su, hq, q, dq, dummy, dummy, dsu, False, True)
    total = 0.0
    for i in range(n):
        total += q[i, 0]
    _backward(w1a, w2a, 1, s, hu, u, dsu[:, n_s:], grad[:n1].reshape((ha_n, n_s + 1)),
              grad[n1:].reshape((n_u, ha_n + 1)), dummy, True, False)
    return total / n


@_njit
def _nfqca_buffers(n: int, n_s: int, n_u: int, actor_hidden: int, critic_hidden: int) -> Any:
    return (np.empty((n, actor_hidden)), np.empty((n, n_u)), np.empty((n, n_s + n_u)), np.empty((n, critic_hidden)),
            np.empty((n, 1)), np.full((n, 1), 1.0 / n), np.empty((n, n_s + n_u)), np.empty((1, 1)))


@_njit
def nfqca_actor_loss_grad(pa: Any, actor_hidden: int, n_u: int, pc: Any, critic_hidden: int,
                          s: Any) -> tuple[float, Any]:
    """(loss, gradient) of NFQCA's actor objective at the actor weights ``pa`` (for checks)."""
    n, n_s = s.shape
    n1 = critic_hidden * (n_s + n_u + 1)
    grad = np.empty_like(pa)
    buf = _nfqca_buffers(n, n_s, n_u, actor_hidden, critic_hidden)
    loss = _nfqca_actor_loss(pa, actor_hidden, n_u, pc[:n1].reshape((critic_hidden, n_s + n_u + 1)),
                             pc[n1:].reshape((1, critic_hidden + 1)), s, buf, grad)
    return loss, grad


@_njit
def nfqca_actor(pa0: Any, actor_hidden: int, n_u: int, pc: Any, critic_hidden: int, s: Any, epochs: int,
                step0: float, step_min: float, step_max: float) -> Any:
    """NFQCA's actor update by Rprop through the frozen critic (``NFQCALearner._iterate``): new weights."""
    n, n_s = s.shape
    n1 = critic_hidden * (n_s + n_u + 1)
    w1c = pc[:n1].reshape((critic_hidden, n_s + n_u + 1))
    w2c = pc[n1:].reshape((1, critic_hidden + 1))
    buf = _nfqca_buffers(n, n_s, n_u, actor_hidden, critic_hidden)
    p = pa0.copy()
    grad = np.empty_like(p)
    prev = np.zeros_like(p)
    step = np.full_like(p, step0)
    loss = _nfqca_actor_loss(p, actor_hidden, n_u, w1c, w2c, s, buf, grad)
    for _ in range(epochs):
        if loss <= 0.0:  # never: a logistic critic is positive (the reference's tolerance 0)
            return p
        _rprop_step(p, grad, prev, step, step_min, step_max)
        loss = _nfqca_actor_loss(p, actor_hidden, n_u, w1c, w2c, s, buf, grad)
    return p


def warm_up() -> None:
    """Compile (or load from numba's cache) every kernel for the argument types the learners pass
    (C-contiguous float64 arrays, Python ints and floats), so that a learner's first update does
    not compile: :func:`kneetune.tuners.networks.kernels` calls it with Ctrl-C held
    (:mod:`kneetune.interrupts`)."""
    z = np.zeros((2, 2))
    critic = np.zeros(2 * 3 + 3)  # 2-2-1
    actor = np.zeros(2 * 3 + 3 * 3)  # 2-2-3
    fit(critic, 2, 0, z, np.zeros((2, 1)), 1, 0.0, 0.05, 1e-8, 1.0)
    gpi_improve(actor, 2, critic, 2, z, np.zeros((6, 2)), np.ones(2), np.ones(3), 0.9, 1, 0.05, 1e-8, 1.0)
    nfqca_actor(actor, 2, 3, np.zeros(2 * 6 + 3), 2, z, 1, 0.05, 1e-8, 1.0)
