"""Small three-layer networks and batch Rprop training (for GPI and NFQCA).

``y = out(W2 [phi(W1 [z; 1]); 1])`` with bipolar-sigmoid hidden units
``phi(v) = (1 - e^-v) / (1 + e^-v) = tanh(v / 2)`` (the dHDP and FPI papers'
units) and a linear, bipolar-sigmoid (bounded actions) or logistic output.
Gradients with respect to the weights and to the input are exact
(back-propagation); :func:`rprop` is iRprop- (Igel and Huesken 2000), the batch
learning rule of Riedmiller's NFQ/NFQCA.

Two implementations of the training, selected by the learners' ``networks`` setting
(:data:`IMPLEMENTATIONS`): ``"numpy"``, this module's reference, and ``"compiled"``, the
numba kernels of :mod:`kneetune.tuners._network_kernels` (one call per training, no
NumPy call per epoch).  They agree to rounding, not bitwise (another summation
order), so a trial's outcome can differ between them; the setting is part of the
tuner's config and so of every run's record.  ``"compiled"`` falls back to the
reference when numba is missing or disabled, and :func:`kernels` says so in one line.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass
from types import ModuleType

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
OUTPUTS = ("linear", "bipolar", "logistic")
IMPLEMENTATIONS = ("compiled", "numpy")
#: iRprop- settings shared by both implementations (step0, step_min, step_max)
RPROP_STEP0, RPROP_STEP_MIN, RPROP_STEP_MAX = 0.05, 1e-8, 1.0


@functools.cache
def kernels() -> tuple[ModuleType | None, str]:
    """(the compiled kernel module, or None for the NumPy reference; a one-line description)."""
    from kneetune.jit import numba_or_reason

    numba, version = numba_or_reason()
    if numba is None:
        return None, f"NumPy reference ({version})"
    from kneetune.interrupts import interrupts_deferred
    from kneetune.tuners import _network_kernels

    with interrupts_deferred():  # a Ctrl-C during numba's compilation would be dropped
        _network_kernels.warm_up()
    return _network_kernels, f"numba {version} kernels"


def check_implementation(owner: str, implementation: str) -> None:
    """ValueError naming ``owner``'s setting unless ``implementation`` is one of :data:`IMPLEMENTATIONS`."""
    if implementation not in IMPLEMENTATIONS:
        raise ValueError(f"{owner} = {implementation!r} must be one of {', '.join(IMPLEMENTATIONS)}")


def compiled_kernels(implementation: str) -> ModuleType | None:
    """The kernel module when ``implementation`` is ``"compiled"`` and numba works, else None."""
    check_implementation("network implementation", implementation)
    return kernels()[0] if implementation == "compiled" else None


def bipolar(v: Array) -> Array:
    return np.tanh(0.5 * v)


@dataclass
class Cache:
    z1: Array  #: inputs with the bias column (N, n_in + 1)
    h: Array  #: hidden activations (N, n_hidden)
    h1: Array  #: hidden with the bias column
    y: Array  #: outputs (N, n_out)


class MLP:
    """A three-layer network ``n_in - n_hidden - n_out`` with biases."""

    def __init__(self, n_in: int, n_hidden: int, n_out: int, rng: np.random.Generator, *,
                 init: float = 0.5, output: str = "linear") -> None:
        if output not in OUTPUTS:
            raise ValueError(f"network output {output!r} is not one of {', '.join(OUTPUTS)}")
        for name, v in (("n_in", n_in), ("n_hidden", n_hidden), ("n_out", n_out)):
            if v < 1:
                raise ValueError(f"network {name} = {v} must be >= 1")
        self.shape = (n_in, n_hidden, n_out)
        self.output = output
        self.init = init
        self.w1 = rng.uniform(-init, init, (n_hidden, n_in + 1))
        self.w2 = rng.uniform(-init, init, (n_out, n_hidden + 1))

    def reset(self, rng: np.random.Generator) -> None:
        """New random weights (NFQCA trains its critic from scratch each iteration)."""
        self.w1 = rng.uniform(-self.init, self.init, self.w1.shape)
        self.w2 = rng.uniform(-self.init, self.init, self.w2.shape)

    # -- parameters as one vector ---------------------------------------------------------------
    def params(self) -> Array:
        return np.concatenate([self.w1.ravel(), self.w2.ravel()])

    def set_params(self, p: Array) -> None:
        n1 = self.w1.size
        self.w1 = p[:n1].reshape(self.w1.shape).copy()
        self.w2 = p[n1:].reshape(self.w2.shape).copy()

    # -- forward / backward ------------------------------------------------------------------------
    def forward(self, z: Array) -> tuple[Array, Cache]:
        z = np.atleast_2d(np.asarray(z, dtype=float))
        z1 = np.hstack([z, np.ones((len(z), 1))])
        h = bipolar(z1 @ self.w1.T)
        h1 = np.hstack([h, np.ones((len(z), 1))])
        v = h1 @ self.w2.T
        if self.output == "linear":
            y = v
        elif self.output == "bipolar":
            y = bipolar(v)
        else:
            y = 1.0 / (1.0 + np.exp(-v))
        return y, Cache(z1, h, h1, y)

    def __call__(self, z: Array) -> Array:
        return self.forward(z)[0]

    def backward(self, c: Cache, dy: Array) -> tuple[Array, Array]:
        """(d loss / d params, d loss / d inputs) from ``dy`` = d loss / d outputs (N, n_out)."""
        if self.output == "linear":
            dv = dy
        elif self.output == "bipolar":
            dv = dy * 0.5 * (1.0 - c.y * c.y)
        else:
            dv = dy * c.y * (1.0 - c.y)
        dw2 = dv.T @ c.h1
        dh = (dv @ self.w2[:, :-1]) * 0.5 * (1.0 - c.h * c.h)
        dw1 = dh.T @ c.z1
        dz = dh @ self.w1[:, :-1]
        return np.concatenate([dw1.ravel(), dw2.ravel()]), dz


def rprop(params: Array, loss_grad: Callable[[Array], tuple[float, Array]], *, epochs: int,
          step0: float = RPROP_STEP0, step_min: float = RPROP_STEP_MIN, step_max: float = RPROP_STEP_MAX,
          tolerance: float = 0.0) -> tuple[Array, float, int]:
    """iRprop- on a batch loss; returns (params, final loss, epochs run).  Stops early when
    the loss is at most ``tolerance``."""
    p = params.copy()
    step = np.full_like(p, step0)
    prev = np.zeros_like(p)
    loss, grad = loss_grad(p)
    for epoch in range(1, epochs + 1):
        if loss <= tolerance:
            return p, loss, epoch - 1
        sign = grad * prev
        step = np.where(sign > 0, np.minimum(step * 1.2, step_max), np.where(sign < 0, np.maximum(step * 0.5,
                                                                                               step_min), step))
        grad = np.where(sign < 0, 0.0, grad)
        p = p - np.sign(grad) * step
        prev = grad
        loss, grad = loss_grad(p)
    return p, loss, epochs


def fit(net: MLP, z: Array, y: Array, *, epochs: int, tolerance: float = 0.0,
        implementation: str = "numpy") -> float:
    """Batch least-squares regression of ``net(z)`` on ``y`` by Rprop; returns the mean squared error."""
    y = np.atleast_2d(np.asarray(y, dtype=float)).reshape(len(z), -1)
    n = len(z)
    k = compiled_kernels(implementation)
    if k is not None:
        p, half, _ = k.fit(net.params(), net.shape[1], OUTPUTS.index(net.output),
                           np.ascontiguousarray(z, dtype=float), np.ascontiguousarray(y), epochs, tolerance,
                           RPROP_STEP0, RPROP_STEP_MIN, RPROP_STEP_MAX)
        net.set_params(np.asarray(p, dtype=float))
        return 2.0 * float(half)

    def loss_grad(p: Array) -> tuple[float, Array]:
        net.set_params(p)
        out, cache = net.forward(z)
        err = out - y
        g, _ = net.backward(cache, err / n)
        return float(0.5 * np.mean(np.sum(err * err, axis=1))), g

    p, loss, _ = rprop(net.params(), loss_grad, epochs=epochs, tolerance=tolerance)
    net.set_params(p)
    return 2.0 * loss
