"""The VPCDNN compiled with numba against the interpreted reference, and the fallback.

The two run the same kernel (:func:`kneetune.kneeankle.vpcdnn.network`); the
compiled one must give the same solutions (within 1e-10 rad/s; bit-identical
on x86-64) with the same number of network steps and converge on every QP
of two gaits with the residual rule ``max |e_i| <= 1e-10``.  Without numba
(or without a writable cache) nothing fails: the backend says what runs.
No timing here (that is ``kneetune bench qp``).
"""

from __future__ import annotations

import sys

import numpy as np
import pytest

from kneetune.jit import jit_kernel
from kneetune.kneeankle import vpcdnn
from kneetune.kneeankle.generate import generate_motion
from kneetune.kneeankle.qp import StepQP
from kneetune.kneeankle.solvers import make_solver
from kneetune.kneeankle.speed import default_profile
from kneetune.kneeankle.vpcdnn import VPCDNNParams, VPCDNNSolver, network_backend
from tests.conftest import require_compiled


def _gait(speed_scale: float, q0: tuple[float, float]) -> tuple[StepQP, ...]:
    return generate_motion(default_profile(speed_scale=speed_scale), "quadprog-direct", q0_rad=np.array(q0)).qps


def _run(solver: VPCDNNSolver, qps: tuple[StepQP, ...]) -> tuple[np.ndarray, list[int], list[float]]:
    solver.reset()
    sols, steps, residuals = [], [], []
    for qp in qps:
        sols.append(solver.solve(qp))
        steps.append(solver.last_iterations)
        residuals.append(solver.last_residual)
    return np.array(sols), steps, residuals


@pytest.mark.parametrize(
    ("speed_scale", "q0"),
    [(0.6, (0.3, 0.0)), (1.0, (0.0, 0.0))],  # default gait; paper start with many out-of-reach steps
    ids=["default", "paper-start"],
)
def test_compiled_network_matches_the_python_reference_on_every_qp(
    speed_scale: float, q0: tuple[float, float]
) -> None:
    require_compiled(network_backend().compiled, f"numba not available: {network_backend().description}")
    qps = _gait(speed_scale, q0)
    compiled, reference = make_solver("vpcdnn"), make_solver("vpcdnn-python")
    assert isinstance(compiled, VPCDNNSolver) and isinstance(reference, VPCDNNSolver)
    assert compiled.backend.compiled and not reference.backend.compiled
    sol_c, steps_c, res_c = _run(compiled, qps)
    sol_p, steps_p, res_p = _run(reference, qps)
    assert np.max(np.abs(sol_c - sol_p)) <= 1e-10
    assert steps_c == steps_p  # the same network, step for step
    tol = VPCDNNParams().tol
    assert max(res_c) <= tol and max(res_p) <= tol  # residual stopping rule met on every QP
    assert compiled.nonconverged == 0 and reference.nonconverged == 0


def test_compiled_network_converges_from_cold_start_like_the_reference() -> None:
    """Random bound-active QPs without warm start: same answers, same step counts."""
    from kneetune.kneeankle.model import KneeAnkleModel
    from kneetune.kneeankle.qp import QPParams, build_step_qp

    rng = np.random.default_rng(11)
    m, p = KneeAnkleModel(), QPParams()
    params = VPCDNNParams(warm_start=False)
    compiled, reference = VPCDNNSolver(params), VPCDNNSolver(params, compiled=False)
    for _ in range(40):
        q = np.array([rng.uniform(0.05, 1.8), rng.uniform(-0.7, 0.7)])
        qp = build_step_qp(m, q, np.zeros(2), float(rng.uniform(-1.5, 1.5)), p)
        np.testing.assert_allclose(compiled.solve(qp), reference.solve(qp), rtol=0, atol=1e-10)
        assert compiled.last_iterations == reference.last_iterations
    assert compiled.nonconverged == 0


def _plus_one(x: float) -> float:
    return x + 1.0


def test_without_numba_the_python_kernel_runs_and_says_so(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "numba", None)  # `import numba` raises ImportError
    fn, backend = jit_kernel(_plus_one)
    assert fn is _plus_one and not backend.compiled
    assert "numba not importable" in backend.description and "\n" not in backend.description
    # the solver's loader: one RuntimeWarning, and `vpcdnn` still solves (interpreted)
    with pytest.warns(RuntimeWarning, match="the VPCDNN runs as pure Python"):
        loaded = vpcdnn._compiled_network.__wrapped__()
    monkeypatch.setattr(vpcdnn, "_compiled_network", lambda: loaded)
    fallback = make_solver("vpcdnn")
    assert isinstance(fallback, VPCDNNSolver) and fallback.name == "vpcdnn" and not fallback.backend.compiled
    qps = _gait(0.6, (0.3, 0.0))[:30]
    np.testing.assert_array_equal(_run(fallback, qps)[0], _run(VPCDNNSolver(compiled=False), qps)[0])


def test_numba_disable_jit_is_reported_as_python(monkeypatch: pytest.MonkeyPatch) -> None:
    numba = pytest.importorskip("numba")
    monkeypatch.setattr(numba.config, "DISABLE_JIT", True)
    fn, backend = jit_kernel(_plus_one)
    assert fn is _plus_one and not backend.compiled and "NUMBA_DISABLE_JIT" in backend.description


def test_no_writable_cache_compiles_in_memory(monkeypatch: pytest.MonkeyPatch) -> None:
    """numba refuses ``cache=True`` when no cache directory is usable; compile without it."""
    caching = pytest.importorskip("numba.core.caching")
    monkeypatch.setattr(caching.CacheImpl, "_locator_classes", [])
    fn, backend = jit_kernel(_plus_one)
    assert backend.compiled and "not cached" in backend.description
    assert fn(1.5) == 2.5 and fn is not _plus_one
