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
    cold_handed_over = 0
    for k in range(12):
        u_nom = straight_line_velocity(x, np.zeros(2), v_max=VMAX)
        u = fast(x, u_nom)
        _certified(fast)
        # certified by the kernel itself, not by the interior point it hands over to
        assert not fast._backend.last_ipm, f"call {k}"
        np.testing.assert_allclose(u, plain(x, u_nom), rtol=0, atol=1e-8)
        np.testing.assert_allclose(u, ref(x, u_nom), rtol=0, atol=1e-8)
        cold = SparseBarrier(solver="dense_active_set", backend="numba", v_max=VMAX, **kw)
        np.testing.assert_allclose(cold(x, u_nom), u, rtol=0, atol=1e-8)
        _certified(cold)
        cold_handed_over += cold._backend.last_ipm
        x = x + 0.033 * u
    # cold, from the empty set: rps's QP always on its own; with octagon rows at N = 50, 2 of 12
    # calls went to the interior point when this was written
    assert cold_handed_over <= (0 if kw.get("speed_limit") == "none" else 3)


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


def _random_rows(rng: np.random.Generator, n: int, m: int, per: int, dependent: bool,
                 scale: float = 1.0) -> tuple[np.ndarray, ...]:
    """Rows as :class:`PaddedRows` lays them out: ``m`` random pair rows, ``per`` rows per
    agent, the dummy agent ``n``; ``dependent`` repeats row 0 as row 1 (another ``d``)."""
    pairs = [tuple(sorted(rng.choice(n, 2, replace=False))) for _ in range(m)]
    R = m + n * per
    agents = np.full((R, 2), n, dtype=np.int64)
    if m:
        agents[:m] = pairs
    agents[m:, 0] = np.repeat(np.arange(n), per)
    V = np.zeros((R, 2, 2))
    g = rng.normal(size=(m, 2))
    V[:m, 0], V[:m, 1] = -g, g
    V[m:, 0] = rng.normal(size=(n * per, 2))
    if dependent and m >= 2:
        V[1], agents[1] = V[0], agents[0]
    un = np.zeros((n + 1, 2))
    un[:n] = rng.normal(size=(n, 2))
    return agents, scale * V, 0.5 * rng.normal(size=R), un


def _numpy_iteration(agents, V, d, un, start, tol, max_iter):  # type: ignore[no-untyped-def]
    from types import SimpleNamespace

    from robotarium_agg.baselines.barrier.dense_active_set import DenseActiveSetBackend

    rows = SimpleNamespace(agents=agents, n_rows=len(d), n_agents=un.shape[0] - 1,
                           lhs=lambda V, u: np.einsum("kac,kac->k", V, u[agents]))
    be = DenseActiveSetBackend(G=np.zeros((0, 2)), c=np.inf, v_bound=np.inf, tol=tol,
                               max_iter=max_iter, newton_max_iter=10)
    return be._iterate(rows, V, d, un, np.flatnonzero(start))  # type: ignore[arg-type]


def test_kernel_runs_the_numpy_iteration_on_random_problems(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """From the same working set: the same number of solves, the same verdict, the same
    minimiser where both certify; the cautious steps (after a blow-up) are reached."""
    from robotarium_agg.baselines.barrier import dense_active_set as das

    cautious = [0]
    most_violated = das._most_violated

    def counted(*a):  # type: ignore[no-untyped-def]
        cautious[0] += 1
        return most_violated(*a)

    monkeypatch.setattr(das, "_most_violated", counted)
    k = dense_kernel.kernels()
    rng = np.random.default_rng(5)
    compared = 0
    for _ in range(600):
        n = int(rng.integers(2, 6))
        agents, V, d, un = _random_rows(rng, n, int(rng.integers(0, 6)), int(rng.integers(0, 4)),
                                        bool(rng.random() < 0.3))
        if not len(d):
            continue
        start = rng.random(len(d)) < rng.choice([0.0, 0.3, 0.7])
        tol, max_iter = float(rng.choice([1e-10, 1e-3])), int(rng.integers(1, 15))
        lam1, _, u1, kkt1, it1 = _numpy_iteration(agents, V, d, un, start, tol, max_iter)
        lam2, _, u2, kkt2, it2 = k.active_set(agents, V, d, un, start.copy(), tol, 1e-11,
                                               max_iter, das._BLOWUP, n)
        assert it1 == it2 and (kkt1 <= tol) == (kkt2 <= tol)
        if kkt1 <= tol and max(np.abs(lam1).max(initial=0), np.abs(lam2).max(initial=0)) < 1e3:
            np.testing.assert_allclose(u2, u1, rtol=0, atol=1e-9)
            compared += 1
    assert compared > 200 and cautious[0] > 20


def test_kernel_falls_back_to_lu_on_dependent_rows_and_matches_numpy() -> None:
    """Large, duplicated rows: the Gram matrix is singular to working precision (delta is
    lost), the Cholesky meets a pivot that is not positive and the LU answers, as numpy."""
    from robotarium_agg.baselines.barrier import dense_active_set as das

    k = dense_kernel.kernels()
    rng = np.random.default_rng(2)
    agents, V, d, un = _random_rows(rng, 3, 3, 0, True, scale=1e6)
    start = np.ones(len(d), dtype=bool)
    g = np.array([[np.sum(V[i] * V[j]) if tuple(agents[i]) == tuple(agents[j]) else 0.0
                   for j in range(2)] for i in range(2)]) + 1e-11 * np.eye(2)
    assert not k.cholesky_solve(g.copy(), np.ones(2))[1]    # rows 0 and 1: not positive
    lam1, s1, u1, kkt1, it1 = _numpy_iteration(agents, V, d, un, start, 1e-10, 12)
    lam2, s2, u2, kkt2, it2 = k.active_set(agents, V, d, un, start, 1e-10, 1e-11, 12,
                                           das._BLOWUP, 3)
    assert it1 == it2 and (kkt1 <= 1e-10) == (kkt2 <= 1e-10)
    # the same working set at the end: the same rows held (multipliers > 0) and violated
    np.testing.assert_array_equal(lam2 > 0, lam1 > 0)
    np.testing.assert_array_equal(s2 < -1e-10, s1 < -1e-10)
    np.testing.assert_allclose(u2, u1, rtol=1e-6, atol=1e-9)


def test_kernel_never_certifies_a_nan_slack() -> None:
    from robotarium_agg.baselines.barrier import dense_active_set as das

    k = dense_kernel.kernels()
    agents = np.array([[0, 1], [0, 1], [0, 1]], dtype=np.int64)
    V = np.zeros((3, 2, 2))
    V[:, 0, 0], V[:, 1, 0] = -1.0, 1.0
    d = np.array([1.0, np.nan, 1.0])
    un = np.zeros((3, 2))
    kkt = k.active_set(agents, V, d, un, np.zeros(3, dtype=bool), 1e-10, 1e-11, 5,
                       das._BLOWUP, 2)[3]
    assert np.isnan(kkt)
