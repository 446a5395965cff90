"""The compiled dense active set (``SparseBarrier(solver="dense_active_set", backend="numba")``).

Claims tested: on rps's QP and on this package's default QP (octagon speed rows, walls), on
dense jammed scenes and along trajectories, it returns the minimiser the numpy back end and
the interior point return (within 1e-8 m/s; every answer certified to 1e-10 m/s in the KKT
residual), cold and warm; its LU solve against numpy's on random and singular systems; the
typed errors (the option outside the dense active set, numba missing).
"""

from __future__ import annotations

import numpy as np
import pytest

from robotarium_agg.baselines.barrier import (
    SparseBarrier,
    dense_partner_scene,
    partner_velocity,
)
from robotarium_agg.core.errors import BackendUnavailableError, OptionError
from robotarium_agg.core.nominal import straight_line_velocity

pytest.importorskip("numba")

from robotarium_agg.baselines.barrier import dense_kernel

VMAX = 0.2


def _grid(n: int, seed: int, spacing: float = 0.3) -> np.ndarray:
    rng = np.random.default_rng(seed)
    cols = int(np.ceil(np.sqrt(n)))
    idx = np.arange(n)
    x = np.vstack([(idx % cols) * spacing, (idx // cols) * spacing]).astype(float)
    return x - x.mean(axis=1, keepdims=True) + rng.uniform(-0.03, 0.03, x.shape)


def _certified(bar: SparseBarrier) -> None:
    res = bar.last_result
    assert res is not None and res.status == "solved" and res.accepted
    assert res.kkt_residual <= 1e-10 and res.max_violation <= 1e-10


@pytest.mark.parametrize("kw", [dict(speed_limit="none", safety_radius=0.12, barrier_gain=100.0),
                                dict(),
                                dict(boundary=(-1.6, 1.6, -1.0, 1.0))])
@pytest.mark.parametrize("n", [10, 50])
def test_compiled_equals_numpy_and_interior_point_along_a_trajectory(kw, n):
    x = _grid(n, seed=n)
    fast = SparseBarrier(solver="dense_active_set", backend="numba", v_max=VMAX, **kw)
    plain = SparseBarrier(solver="dense_active_set", v_max=VMAX, **kw)
    ref = SparseBarrier(solver="interior_point", v_max=VMAX, **kw)
    for _ in range(12):
        u_nom = straight_line_velocity(x, np.zeros(2), v_max=VMAX)
        u = fast(x, u_nom)
        _certified(fast)
        np.testing.assert_allclose(u, plain(x, u_nom), rtol=0, atol=1e-8)
        np.testing.assert_allclose(u, ref(x, u_nom), rtol=0, atol=1e-8)
        cold = SparseBarrier(solver="dense_active_set", backend="numba", v_max=VMAX, **kw)
        np.testing.assert_allclose(cold(x, u_nom), u, rtol=0, atol=1e-8)
        _certified(cold)
        x = x + 0.033 * u


def test_compiled_on_a_dense_jammed_scene_is_certified_and_exact():
    """Mutual approach on a 0.2 m grid: dependent working sets (blow-ups, the cautious
    steps) or the interior point's hand-over; the answer is the interior point's."""
    x, partner = dense_partner_scene(144, seed=6)
    fast = SparseBarrier(solver="dense_active_set", backend="numba")
    ref = SparseBarrier(solver="interior_point")
    for _ in range(4):
        u_nom = partner_velocity(x, partner, VMAX)
        u = fast(x, u_nom)
        _certified(fast)
        np.testing.assert_allclose(u, ref(x, u_nom), rtol=0, atol=1e-8)
        x = x + 0.033 * u


def test_compiled_is_deterministic() -> None:
    x = _grid(40, seed=3)
    u_nom = straight_line_velocity(x, np.zeros(2), v_max=VMAX)
    a = SparseBarrier(solver="dense_active_set", backend="numba")(x, u_nom)
    b = SparseBarrier(solver="dense_active_set", backend="numba")(x, u_nom)
    np.testing.assert_array_equal(a, b)


def test_lu_and_cholesky_solves_against_numpy_and_on_singular_systems() -> None:
    rng = np.random.default_rng(0)
    k = dense_kernel.kernels()
    for size in (1, 2, 7, 40):
        a = rng.normal(size=(size, size)) + size * np.eye(size)
        b = rng.normal(size=size)
        x, ok = k.lu_solve(a.copy(), b)
        assert ok
        np.testing.assert_allclose(x, np.linalg.solve(a, b), rtol=1e-12, atol=1e-12)
    for size in (1, 3, 40):
        m = rng.normal(size=(size, size))
        a = m @ m.T + 1e-3 * np.eye(size)
        b = rng.normal(size=size)
        x, ok = k.cholesky_solve(a.copy(), b)
        assert ok
        np.testing.assert_allclose(x, np.linalg.solve(a, b), rtol=1e-9, atol=1e-9)
    x, ok = k.cholesky_solve(np.array([[1.0, 2.0], [2.0, 4.0]]), np.ones(2))  # PSD, singular
    assert not ok
    x, ok = k.cholesky_solve(np.array([[1.0, 0.0], [0.0, -1.0]]), np.ones(2))  # indefinite
    assert not ok
    x, ok = k.lu_solve(np.zeros((3, 3)), np.ones(3))
    assert not ok
    x, ok = k.lu_solve(np.array([[1.0, 2.0], [2.0, 4.0]]), np.ones(2))  # rank 1: zero pivot
    assert not ok


def test_numba_backend_only_for_the_dense_active_set() -> None:
    with pytest.raises(OptionError, match="backend"):
        SparseBarrier(solver="osqp", backend="numba")
    with pytest.raises(OptionError, match="backend"):
        SparseBarrier(solver="dense_active_set", backend="cuda")


def test_missing_numba_is_a_typed_error(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    from robotarium_agg.sim import numba_path

    def missing() -> None:
        raise BackendUnavailableError("backend: 'numba' needs numba")

    monkeypatch.setattr(numba_path, "require_numba", missing)
    monkeypatch.setattr(dense_kernel, "_compiled", None)
    with pytest.raises(BackendUnavailableError, match="numba"):
        SparseBarrier(solver="dense_active_set", backend="numba")


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_coincident_agents_are_infeasible_for_both_back_ends(backend: str) -> None:
    from robotarium_agg.core.errors import BarrierWarning

    x = _grid(12, seed=1)
    x[:, 5] = x[:, 4]  # rps's row 0 <= -gamma r^6: no velocity satisfies it
    u_nom = straight_line_velocity(x, np.zeros(2), v_max=VMAX)
    bar = SparseBarrier(solver="dense_active_set", backend=backend)
    with pytest.warns(BarrierWarning, match="infeasible"):
        bar(x, u_nom)
    assert bar.last_result is not None and bar.last_result.status == "infeasible"
