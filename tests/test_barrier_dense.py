"""Tests of the dense-scene barrier solvers: the batch decentralized QPs and the interior-point methods.

Kinds of test, each deliberate:

- reference values: every agent's 2-variable QP against brute-force enumeration of its candidate
  active sets (the unconstrained point, every single-line projection, every vertex), and against
  cvxpy (Clarabel) at tight tolerances;
- degenerate and infeasible instances: duplicated, parallel and anti-parallel rows, zero rows;
- certificates: the reported KKT residual, feasibility of every centralized row;
- determinism and bad input (typed errors naming the argument).
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from robotarium_agg.baselines.barrier import (
    SparseBarrier,
    dense_partner_scene,
    partner_velocity,
)
from robotarium_agg.baselines.barrier.components import ComponentNewtonBackend
from robotarium_agg.baselines.barrier.decentralized import (
    INFEASIBLE,
    SOLVED,
    solve_agent_qps,
)
from robotarium_agg.core.errors import BarrierWarning, ShapeError, ValueRangeError

VMAX = 0.2


def brute_force(ax: np.ndarray, ay: np.ndarray, d: np.ndarray, u0: np.ndarray,
                feas_tol: float = 1e-9) -> np.ndarray | None:
    """One agent's QP by enumeration: the least-cost feasible candidate, None if there is none."""
    rows = np.flatnonzero(np.isfinite(d))
    A = np.stack([ax[rows], ay[rows]], axis=1)
    dd = d[rows]
    cands = [u0]
    for k in range(len(rows)):
        nk = A[k] @ A[k]
        if nk > 0:
            cands.append(u0 - max(A[k] @ u0 - dd[k], 0.0) / nk * A[k])
    for k, m in itertools.combinations(range(len(rows)), 2):
        M = np.stack([A[k], A[m]])
        if abs(np.linalg.det(M)) > 1e-12:
            cands.append(np.linalg.solve(M, [dd[k], dd[m]]))
    best = None
    for c in cands:
        if np.all(A @ c - dd <= feas_tol) and (best is None or
                                               np.sum((c - u0) ** 2) < np.sum((best - u0) ** 2)):
            best = c
    return best


def random_batch(n: int, k: int, rng: np.random.Generator, degenerate: bool, d_min: float = -0.15
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``n`` agent QPs with ``k`` random unit rows plus the 8 octagon rows, some padded.

    Offsets in ``[d_min, 0.3]`` m/s; ``d_min >= 0`` makes every QP feasible (``u = 0``)."""
    ang = rng.uniform(0, 2 * np.pi, (n, k))
    ax, ay = np.cos(ang), np.sin(ang)
    d = rng.uniform(d_min, 0.3, (n, k))
    if degenerate:
        third = n // 3
        # duplicated rows and parallel rows with another offset
        ax[:third, 1], ay[:third, 1], d[:third, 1] = ax[:third, 0], ay[:third, 0], d[:third, 0]
        ax[:third, 2], ay[:third, 2] = ax[:third, 0], ay[:third, 0]
        # anti-parallel rows (a strip, empty when d_0 + d_3 < 0), and zero rows
        ax[third:2 * third, 3], ay[third:2 * third, 3] = -ax[third:2 * third, 0], -ay[third:2 * third, 0]
        zero = slice(2 * third, 2 * third + third // 2)
        ax[zero, 4], ay[zero, 4] = 0.0, 0.0
        d[zero, 4] = rng.uniform(-0.1, 0.1, third // 2)
    d[rng.random((n, k)) < 0.2] = np.inf  # padding
    oct_ang = np.arange(8) * np.pi / 4
    c = VMAX * np.cos(np.pi / 8)
    ax = np.hstack([ax, np.tile(np.cos(oct_ang), (n, 1))])
    ay = np.hstack([ay, np.tile(np.sin(oct_ang), (n, 1))])
    d = np.hstack([d, np.full((n, 8), c)])
    ax[~np.isfinite(d)] = 0.0
    ay[~np.isfinite(d)] = 0.0
    u0 = rng.uniform(-0.4, 0.4, (n, 2))
    return ax, ay, d, u0


@pytest.mark.parametrize("degenerate", [
    # both enumerations are CI's slow subset (default suite budget); the cvxpy comparison
    # below stays in the default suite
    pytest.param(False, marks=[pytest.mark.slow, pytest.mark.ci_slow]),
    pytest.param(True, marks=[pytest.mark.slow, pytest.mark.ci_slow])])
def test_agent_qps_equal_brute_force_enumeration(degenerate):
    rng = np.random.default_rng(11 if degenerate else 10)
    ax, ay, d, u0 = random_batch(400, 6, rng, degenerate)
    u, lam, status, kkt, _ = solve_agent_qps(ax, ay, d, u0)
    n_inf = 0
    for a in range(len(u0)):
        ref = brute_force(ax[a], ay[a], d[a], u0[a])
        if ref is None:
            n_inf += 1
            assert status[a] == INFEASIBLE, a
            continue
        assert status[a] == SOLVED, a
        assert np.max(np.abs(u[a] - ref)) <= 1e-9, a
        assert kkt[a] <= 1e-10
        fin = np.isfinite(d[a])
        assert np.all(ax[a, fin] * u[a, 0] + ay[a, fin] * u[a, 1] - d[a, fin] <= 1e-12)
        assert np.all(lam[a] >= 0.0) and np.all(lam[a, ~fin] == 0.0)
        # stationarity: u = u0 - sum lam a
        np.testing.assert_allclose(u[a], u0[a] - np.array([lam[a] @ ax[a], lam[a] @ ay[a]]),
                                   atol=1e-15)
    # both kinds occur (the empty strips and negative zero rows among the degenerate ones)
    assert 10 < n_inf < len(u0) // 2


def test_agent_qps_equal_cvxpy():
    cp = pytest.importorskip("cvxpy")
    rng = np.random.default_rng(12)
    ax, ay, d, u0 = random_batch(40, 10, rng, degenerate=False, d_min=0.0)
    u, _, status, kkt, _ = solve_agent_qps(ax, ay, d, u0)
    assert np.all(status == SOLVED) and np.max(kkt) <= 1e-10
    for a in range(len(u0)):
        fin = np.isfinite(d[a])
        v = cp.Variable(2)
        A = np.stack([ax[a, fin], ay[a, fin]], axis=1)
        cp.Problem(cp.Minimize(cp.sum_squares(v - u0[a])), [A @ v <= d[a, fin]]).solve(
            solver="CLARABEL", tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
        assert np.max(np.abs(u[a] - v.value)) <= 1e-7


def test_agent_qps_deterministic_and_input_untouched():
    rng = np.random.default_rng(13)
    ax, ay, d, u0 = random_batch(200, 8, rng, degenerate=True)
    copies = [a.copy() for a in (ax, ay, d, u0)]
    first = solve_agent_qps(ax, ay, d, u0)
    second = solve_agent_qps(ax, ay, d, u0)
    for a, b in zip(first[:4], second[:4], strict=True):
        np.testing.assert_array_equal(a, b)
    for a, b in zip((ax, ay, d, u0), copies, strict=True):
        np.testing.assert_array_equal(a, b)


def test_agent_qps_bad_input_names_the_argument():
    ax = np.zeros((3, 4))
    d = np.ones((3, 4))
    u0 = np.zeros((3, 2))
    with pytest.raises(ShapeError, match="ay"):
        solve_agent_qps(ax, np.zeros((3, 5)), d, u0)
    with pytest.raises(ShapeError, match="u_nom"):
        solve_agent_qps(ax, ax, d, np.zeros((2, 3)))
    with pytest.raises(ShapeError, match="d"):
        solve_agent_qps(ax, ax, np.ones(4), u0)
    bad = ax.copy()
    bad[0, 0] = np.nan
    with pytest.raises(ValueRangeError, match="ax"):
        solve_agent_qps(bad, ax, d, u0)
    with pytest.raises(ValueRangeError, match="d"):
        solve_agent_qps(ax, ax, np.full((3, 4), -np.inf), u0)
    with pytest.raises(ValueRangeError, match="u_nom"):
        solve_agent_qps(ax, ax, d, np.full((3, 2), np.inf))


def _old_decentralized() -> SparseBarrier:
    """The previous decentralized solver (projected Newton on split pair rows), as reference."""
    bar = SparseBarrier(solver="components")
    bar._backend = ComponentNewtonBackend(tol=1e-10, max_iter=200, split_pairs=True)
    return bar


@pytest.mark.parametrize("walls", [False, True])
def test_decentralized_equals_projected_newton_on_dense_scene(walls):
    """The batch solver and projected Newton on the split rows solve the same QPs: same answer."""
    x, partner = dense_partner_scene(100, seed=4)
    kw = {"boundary": (-0.15, 2.0, -0.15, 2.0)} if walls else {}
    new = SparseBarrier(solver="decentralized", **kw)
    old = _old_decentralized() if not walls else None
    if walls:
        old = SparseBarrier(solver="components", **kw)
        old._backend = ComponentNewtonBackend(tol=1e-10, max_iter=200, split_pairs=True)
    assert old is not None
    for _ in range(3):
        u_nom = partner_velocity(x, partner, VMAX)
        u = new(x, u_nom)
        u_old = old(x, u_nom)
        res = new.last_result
        assert res is not None and res.accepted and res.kkt_residual <= 1e-10
        assert res.max_violation <= 1e-12  # every centralized row
        assert np.max(np.abs(u - u_old)) <= 1e-8
        x = x + 0.033 * u


def test_decentralized_coincident_agents_are_infeasible():
    x = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])
    bar = SparseBarrier(solver="decentralized", policy="zero")
    with pytest.warns(BarrierWarning, match="infeasible"):
        u = bar(x, np.full((2, 3), 0.1))
    res = bar.last_result
    assert res is not None and res.status == "infeasible" and "agent 0" in res.solver_status
    np.testing.assert_array_equal(u, 0.0)


# ------------------------------------------------------------------------------------------
# The exact centralized solvers: dense active set (small swarms), interior point (dense scenes)
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("solver", ["dense_active_set", "interior_point", "ldl_interior_point"])
def test_exact_solvers_equal_components_on_dense_scene(solver):
    """Same QP, same exact minimiser as projected Newton, KKT residual reported, no fallback."""
    x, partner = dense_partner_scene(144, seed=6)
    bar = SparseBarrier(solver=solver)
    ref = SparseBarrier(solver="components")
    for _ in range(3):
        u_nom = partner_velocity(x, partner, VMAX)
        u = bar(x, u_nom)
        u_ref = ref(x, u_nom)
        res = bar.last_result
        assert res is not None and res.status == "solved" and res.accepted
        assert res.kkt_residual <= 1e-10 and res.max_violation <= 1e-10
        assert not res.solver_fallback
        assert np.max(np.abs(u - u_ref)) <= 1e-8
        x = x + 0.033 * u
    assert bar.counters.fallbacks == 0


@pytest.mark.parametrize("solver", ["decentralized", "dense_active_set", "interior_point",
                                    "ldl_interior_point"])
def test_new_solvers_deterministic_and_name_bad_input(solver):
    x, partner = dense_partner_scene(30, seed=2)
    u_nom = partner_velocity(x, partner, VMAX)
    np.testing.assert_array_equal(SparseBarrier(solver=solver)(x, u_nom),
                                  SparseBarrier(solver=solver)(x, u_nom))
    bar = SparseBarrier(solver=solver)
    with pytest.raises(ShapeError, match="u_nom"):
        bar(x, u_nom[:, :5])
    bad = x.copy()
    bad[0, 3] = np.nan
    with pytest.raises(ValueRangeError, match="x"):
        bar(bad, u_nom)


# ------------------------------------------------------------------------------------------
# The screened interior point factorized by qdldl (solver="ldl_interior_point")
# ------------------------------------------------------------------------------------------


def _certified(bar: SparseBarrier, tol: float = 1e-10):
    res = bar.last_result
    assert res is not None and res.status == "solved" and res.accepted
    assert res.kkt_residual <= tol and res.max_violation <= tol
    assert not res.solver_fallback
    return res


def test_ldl_equals_interior_point_along_a_medium_dense_trajectory():
    """N = 400 dense grid: the same minimiser as interior_point (within 1e-8 m/s; both are
    certified to 1e-10 m/s in the KKT residual), and the warm calls keep a fraction of the rows."""
    pytest.importorskip("qdldl")
    x, partner = dense_partner_scene(400, seed=4)
    ldl = SparseBarrier(solver="ldl_interior_point")
    ref = SparseBarrier(solver="interior_point")
    for k in range(4):
        u_nom = partner_velocity(x, partner, VMAX)
        u = ldl(x, u_nom)
        _certified(ldl)
        u_ref = ref(x, u_nom)
        _certified(ref)
        assert np.max(np.abs(u - u_ref)) <= 1e-8
        be = ldl._backend
        if k > 0:  # screened by the previous answer: well under half of the rows
            assert be.last_rows < 0.5 * be._layout.n_rows  # type: ignore[union-attr]
        x = x + 0.033 * u
    assert ldl.counters.fallbacks == 0


def test_ldl_rows_left_out_that_turn_active_are_taken_back():
    """A warm call whose nominal velocities are reversed: the previous answer's slacks screen out
    rows that the new optimum needs. The answer is still the minimiser (against projected Newton
    and cvxpy), certified over every row, with the interior point run again or the crossover
    taking the rows in."""
    pytest.importorskip("qdldl")
    x, partner = dense_partner_scene(100, seed=5)
    u_nom = partner_velocity(x, partner, VMAX)
    bar = SparseBarrier(solver="ldl_interior_point")
    bar(x, u_nom)
    _certified(bar)
    rng = np.random.default_rng(0)
    for u2 in (-u_nom, VMAX * rng.standard_normal(u_nom.shape)):
        u = bar(x, u2)
        _certified(bar)
        assert bar._backend.last_rows > 0  # type: ignore[union-attr]
        u_ref = SparseBarrier(solver="components")(x, u2)
        assert np.max(np.abs(u - u_ref)) <= 1e-8
    pytest.importorskip("cvxpy")
    u_cvx = SparseBarrier(solver="cvxpy")(x, u2)
    assert np.max(np.abs(u - u_cvx)) <= 1e-6


def test_ldl_grows_the_row_set_when_a_left_out_row_is_violated():
    """Force the growth path: screen with a tiny margin, so the first run misses rows."""
    pytest.importorskip("qdldl")
    x, partner = dense_partner_scene(64, seed=7)
    u_nom = partner_velocity(x, partner, VMAX)
    bar = SparseBarrier(solver="ldl_interior_point")
    bar._backend.margin = 1e-6  # type: ignore[union-attr]
    u = bar(x, u_nom)
    _certified(bar)
    assert bar._backend.last_rounds >= 2  # type: ignore[union-attr]
    u_ref = SparseBarrier(solver="components")(x, u_nom)
    assert np.max(np.abs(u - u_ref)) <= 1e-8


def test_ldl_no_active_rows_and_speed_rows_only():
    """Agents 2 m apart: with slow nominals no row is near (nothing screened in; u = u_nom
    exactly), with fast ones only the speed rows act (each u_i the octagon projection)."""
    pytest.importorskip("qdldl")
    n = 9
    x = np.vstack([2.0 * (np.arange(n) % 3), 2.0 * (np.arange(n) // 3)]).astype(float)
    rng = np.random.default_rng(3)
    slow = 0.01 * rng.standard_normal((2, n))
    bar = SparseBarrier(solver="ldl_interior_point")
    np.testing.assert_array_equal(bar(x, slow), slow)
    _certified(bar)
    assert bar._backend.last_rows == 0  # type: ignore[union-attr]
    fast = 1.0 * rng.standard_normal((2, n))
    u = bar(x, fast)
    _certified(bar)
    u_ref = SparseBarrier(solver="components")(x, fast)
    assert np.max(np.abs(u - u_ref)) <= 1e-9


def test_ldl_nearly_coincident_cluster_and_coincident_agents():
    """A hexagonal cluster 0.5 mm beyond the safety distance (every row nearly tight, many
    degenerate), random nominals: the minimiser. Two coincident agents: infeasible, policy."""
    pytest.importorskip("qdldl")
    r = 0.17
    pts = [(0.0, 0.0)]
    for ring in (1, 2):
        for k in range(6 * ring):
            a = 2 * np.pi * k / (6 * ring)
            pts.append(((r + 5e-4) * ring * np.cos(a), (r + 5e-4) * ring * np.sin(a)))
    x = np.array(pts).T
    rng = np.random.default_rng(11)
    u_nom = VMAX * rng.standard_normal(x.shape)
    bar = SparseBarrier(solver="ldl_interior_point")
    u = bar(x, u_nom)
    _certified(bar)
    u_ref = SparseBarrier(solver="components")(x, u_nom)
    assert np.max(np.abs(u - u_ref)) <= 1e-8
    xc = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])
    bad = SparseBarrier(solver="ldl_interior_point", policy="zero")
    with pytest.warns(BarrierWarning, match="zero"):
        out = bad(xc, np.ones((2, 3)) * 0.05)
    res = bad.last_result
    assert res is not None and res.status == "infeasible" and not res.accepted
    np.testing.assert_array_equal(out, 0.0)


@pytest.mark.slow
@pytest.mark.ci_slow  # a long rollout: CI's slow subset (default suite budget)
def test_ldl_warm_start_carried_across_pair_set_rebuilds():
    """skin = 0: the pair set is rebuilt whenever it changes; the multipliers are carried by
    pair (i, j). Every call equals a fresh object's answer (1e-8 m/s), and reset() makes the
    next answer bit-identical to a fresh object's."""
    pytest.importorskip("qdldl")
    from robotarium_agg.core.nominal import straight_line_velocity

    x, _ = dense_partner_scene(81, seed=8, pitch=0.3)
    x = x - x.mean(axis=1, keepdims=True)  # a 0.3 m grid converging on its centre
    warm = SparseBarrier(solver="ldl_interior_point", skin=0.0)
    rebuilt = 0
    for _ in range(8):
        u_nom = straight_line_velocity(x, np.zeros(2), v_max=VMAX)
        u = warm(x, u_nom)
        res = _certified(warm)
        rebuilt += res.rebuilt
        u_cold = SparseBarrier(solver="ldl_interior_point")(x, u_nom)
        assert np.max(np.abs(u - u_cold)) <= 1e-8
        x = x + 0.033 * u
    assert rebuilt >= 2  # the first call and at least one change of the pair set
    warm.reset()
    np.testing.assert_array_equal(warm(x, u_nom),
                                  SparseBarrier(solver="ldl_interior_point", skin=0.0)(x, u_nom))


def test_upper_normal_factor_and_gram_solver_equal_dense_solves():
    """The qdldl pieces against numpy: ``I + C^T diag(D) C`` (first factorization and numeric
    re-factorization with the same pattern), and ``(C C^T + delta I)`` (kept while C is the
    same, rebuilt when it changes)."""
    qdldl = pytest.importorskip("qdldl")
    import scipy.sparse as sp

    from robotarium_agg.baselines.barrier.ldl_interior_point import UpperNormal, gram_solver

    rng = np.random.default_rng(9)
    C = sp.random(60, 30, density=0.1, random_state=rng, format="csr")
    C.data = rng.standard_normal(C.nnz)
    Cd = C.toarray()
    normal = UpperNormal(C, qdldl)
    rhs = rng.standard_normal(30)
    for _ in range(3):
        D = np.exp(rng.uniform(-8, 8, 60))
        K = np.eye(30) + Cd.T @ (D[:, None] * Cd)
        x = normal.factor(D)(rhs)
        np.testing.assert_allclose(K @ x, rhs, atol=1e-9 * np.linalg.norm(K, 2))
    gram = gram_solver(qdldl)
    b = rng.standard_normal(60)
    for delta in (1e-4, 1e-4, 1e-2):
        y = gram(C, delta, b)
        np.testing.assert_allclose((Cd @ Cd.T + delta * np.eye(60)) @ y, b, atol=1e-8)
    C2 = C.copy()
    C2.data = C2.data * 2.0
    y2 = gram(C2, 1e-2, b)
    np.testing.assert_allclose((4 * Cd @ Cd.T + 1e-2 * np.eye(60)) @ y2, b, atol=1e-8)
