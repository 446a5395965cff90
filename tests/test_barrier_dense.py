"""Tests of the dense-scene barrier solvers: the batch decentralized QPs and the interior-point method.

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


@pytest.mark.parametrize("degenerate", [False, True])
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


@pytest.mark.parametrize("solver", ["dense_active_set", "interior_point"])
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


@pytest.mark.parametrize("solver", ["decentralized", "dense_active_set", "interior_point"])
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
