"""Tests of the sparse centralized barrier certificate (Wang, Ames, Egerstedt 2017, ref. [37]).

Kinds of test, each deliberate:

- reference values: the installed Robotarium simulator's v1 barrier (``rps``) on the same QP;
- cross-solver: OSQP against cvxpy (Clarabel, interior point);
- certificates: every pairwise row (all pairs, not only the sparse ones) and the speed limit
  hold, and a KKT certificate (non-negative multipliers found by NNLS on the active rows);
- exactness of the dropping radius (sparse pair set == all pairs);
- failure handling: each policy counted and warned;
- property tests (hypothesis) of invariants.
"""

from __future__ import annotations

import math
import sys
import warnings
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.optimize import nnls

from robotarium_agg.baselines.barrier import (
    BarrierParams,
    BarrierResult,
    SparseBarrier,
    UnicycleBarrier,
    all_pairs,
    barrier_constraints,
    candidate_pairs,
    pair_radius,
    pair_rows,
    projected_points,
    si_to_uni_velocities,
    speed_bound,
    uni_to_si_velocities,
)
from robotarium_agg.core.errors import (
    BarrierSolveError,
    BarrierWarning,
    OptionError,
    ShapeError,
    ValueRangeError,
)
from robotarium_agg.core.nominal import straight_line_velocity
from robotarium_agg.robotarium.platform import ARENA  # the Robotarium arena, rps boundary_points

R, GAMMA, VMAX = 0.17, 100.0, 0.2  # rps v1 defaults (create_single_integrator_barrier_certificate)
#: Scene box whose outer agents are ~0.2 m from the walls, so that wall rows bind when pushed out.
NEAR_WALLS = (-1.55, 1.55, -0.95, 0.95)
#: Tight solver settings for the cross-checks (OSQP residuals in m/s).
TIGHT: dict[str, Any] = {"eps_abs": 1e-9, "eps_rel": 1e-9, "polish": True, "max_iter": 100_000}
#: Agreement with rps v1 once cvxopt's tolerances are tightened to 1e-10 (measured <= 1.5e-7 m/s).
RPS_TOL = 1e-6
#: OSQP vs cvxpy/Clarabel (Clarabel's default gap tolerance is 1e-8).
SOLVER_TOL = 1e-6
#: The exact centralized solvers without a fallback solver, each certified by its KKT residual.
EXACT = ["components", "dense_active_set", "interior_point", "ldl_interior_point"]
#: Constraint-satisfaction tolerance in m/s (OSQP eps_abs 1e-9, rows of size <= 0.4 m/s).
FEAS_TOL = 1e-7


# ------------------------------------------------------------------------------------------
# Scenes
# ------------------------------------------------------------------------------------------


def grid_scene(n: int, rng: np.random.Generator, *, spacing: float = 0.3, jitter: float = 0.05,
               box: tuple[float, float, float, float] | None = None) -> np.ndarray:
    """``n`` agents on random cells of a jittered grid (min distance > spacing - 2 jitter)."""
    if box is None:
        cols = int(np.ceil(np.sqrt(1.6 * n)))
        rows = cols
        x0, y0 = -0.5 * spacing * (cols - 1), -0.5 * spacing * (rows - 1)
    else:
        cols = int((box[1] - box[0] - 2 * jitter) // spacing)
        rows = int((box[3] - box[2] - 2 * jitter) // spacing)
        x0 = box[0] + jitter + 0.5 * (box[1] - box[0] - 2 * jitter - spacing * (cols - 1))
        y0 = box[2] + jitter + 0.5 * (box[3] - box[2] - 2 * jitter - spacing * (rows - 1))
    assert cols * rows >= n
    cells = rng.choice(cols * rows, n, replace=False)
    x = np.vstack([x0 + spacing * (cells % cols), y0 + spacing * (cells // cols)])
    return x + rng.uniform(-jitter, jitter, x.shape)


def converging_nominal(x: np.ndarray, rng: np.random.Generator, *, noise: float = 0.05
                       ) -> np.ndarray:
    """Straight-line nominal toward the centroid plus noise, pre-scaled to <= VMAX (as rps v1)."""
    u = straight_line_velocity(x, x.mean(axis=1), v_max=VMAX) + rng.normal(0.0, noise, x.shape)
    norm = np.linalg.norm(u, axis=0)
    return u * np.minimum(1.0, VMAX / np.maximum(norm, 1e-300))


def outward_nominal(x: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Away from the centroid plus noise, pre-scaled to <= VMAX: pushes agents into the walls."""
    return -converging_nominal(x, rng, noise=0.1)


def active_wall_rows(x: np.ndarray, u: np.ndarray, params: BarrierParams,
                     tol: float = 1e-7) -> int:
    """Number of wall rows at a bound (lower or upper) for ``u``."""
    cons = barrier_constraints(x, None, params)
    k = cons.n_pair_rows + cons.n_speed_rows
    au = (cons.A @ u.T.ravel())[k:]
    return int(np.count_nonzero((au >= cons.upper[k:] - tol) | (au <= cons.lower[k:] + tol)))


def all_row_violation(x: np.ndarray, u: np.ndarray, params: BarrierParams) -> float:
    """Largest violation (m/s) of every row of the full (all-pairs) QP by ``u``."""
    cons = barrier_constraints(x, None, params)
    au = cons.A @ u.T.ravel()
    return float(max(0.0, np.max(au - cons.upper), np.max(cons.lower - au)))


def kkt_residual(x: np.ndarray, u_nom: np.ndarray, u: np.ndarray, params: BarrierParams,
                 active_tol: float = 1e-7) -> float:
    """Stationarity residual of the best non-negative multipliers on the active rows (m/s).

    With ``u`` feasible, ``u`` is the QP's minimiser iff ``u_nom - u = sum_k y_k s_k a_k``
    for some ``y >= 0`` on the active rows (``s_k = +1`` at the upper bound, -1 at the lower).
    NNLS finds the best such ``y``; its residual is 0 exactly at the optimum.
    """
    cons = barrier_constraints(x, None, params)
    au = cons.A @ u.T.ravel()
    up = np.flatnonzero(au >= cons.upper - active_tol)
    lo = np.flatnonzero(au <= cons.lower + active_tol)
    a = cons.A.toarray()
    cols = np.vstack([a[up], -a[lo]]).T if len(up) + len(lo) else np.zeros((a.shape[1], 0))
    rhs = (u_nom - u).T.ravel()
    if cols.shape[1] == 0:
        return float(np.max(np.abs(rhs)))
    _, res = nnls(cols, rhs)
    return float(res)


# ------------------------------------------------------------------------------------------
# Cross-check against the installed Robotarium simulator (v1, PyPI 0.0.0)
# ------------------------------------------------------------------------------------------


@pytest.fixture
def rps_v1_tight():
    """rps v1's barrier module, with cvxopt's options tightened for the duration of a test.

    rps sets ``cvxopt.solvers.options`` reltol and feastol to 1e-2 and maxiters to 50 on import
    (rps/utilities/barrier_certificates.py L16-20); with those, rps and the exact QP solution
    differ by ~1e-2 m/s (measured). Tightened, the two agree to <= 1.5e-7 m/s.
    """
    bc = pytest.importorskip("rps.utilities.barrier_certificates")
    if not hasattr(bc, "create_single_integrator_barrier_certificate"):
        pytest.skip("installed rps is not the v1 API")
    import cvxopt.solvers

    saved = dict(cvxopt.solvers.options)
    cvxopt.solvers.options.update(abstol=1e-10, reltol=1e-10, feastol=1e-10, maxiters=200)
    try:
        yield bc
    finally:
        cvxopt.solvers.options.clear()
        cvxopt.solvers.options.update(saved)


@pytest.mark.rps
@pytest.mark.parametrize("n", [10, 20, 50])
def test_matches_rps_v1_single_integrator(rps_v1_tight, n):
    """Same QP as rps v1: all pairs, no speed rows (rps v1 has none; it pre-scales u_nom)."""
    worst = 0.0
    for seed in range(3):
        rng = np.random.default_rng(100 * n + seed)
        x = grid_scene(n, rng)
        u_nom = converging_nominal(x, rng)
        f = rps_v1_tight.create_single_integrator_barrier_certificate(
            barrier_gain=GAMMA, safety_radius=R, magnitude_limit=VMAX)
        u_rps = f(u_nom.copy(), x)  # rps scales its argument in place
        ours = SparseBarrier(safety_radius=R, barrier_gain=GAMMA, v_max=VMAX,
                             speed_limit="none", **TIGHT)
        u = ours(x, u_nom)
        res = ours.last_result
        assert res is not None and res.status == "solved"
        assert res.n_candidate_pairs == n * (n - 1) // 2  # all pairs, as rps
        assert res.n_active_pairs > 0  # the comparison exercises active constraints
        worst = max(worst, float(np.max(np.abs(u - u_rps))))
        for solver in EXACT:  # the exact solvers on the same QP
            exact = SparseBarrier(safety_radius=R, barrier_gain=GAMMA, v_max=VMAX,
                                  speed_limit="none", solver=solver)
            u_ex = exact(x, u_nom)
            assert exact.last_result is not None and exact.last_result.kkt_residual <= 1e-10
            worst = max(worst, float(np.max(np.abs(u_ex - u_rps))))
    assert worst <= RPS_TOL


@pytest.mark.rps
@pytest.mark.parametrize("n", [10, 20, 50])
def test_matches_rps_v1_with_boundary(rps_v1_tight, n):
    """rps v1 ``..._with_boundary``: walls ``0.4 gamma (wall - r/2 - x)^3`` (L141-160)."""
    worst = 0.0
    for seed in range(3):
        rng = np.random.default_rng(7000 + 100 * n + seed)
        x = grid_scene(n, rng, spacing=0.25, jitter=0.03, box=NEAR_WALLS)
        u_nom = outward_nominal(x, rng)
        f = rps_v1_tight.create_single_integrator_barrier_certificate_with_boundary(
            barrier_gain=GAMMA, safety_radius=R, magnitude_limit=VMAX,
            boundary_points=np.array(ARENA))
        u_rps = f(u_nom.copy(), x)
        ours = SparseBarrier(safety_radius=R, barrier_gain=GAMMA, v_max=VMAX,
                             speed_limit="none", boundary=ARENA, **TIGHT)
        u = ours(x, u_nom)
        assert ours.last_result is not None and ours.last_result.status == "solved"
        assert active_wall_rows(x, u, ours.params) > 0  # the walls are exercised
        worst = max(worst, float(np.max(np.abs(u - u_rps))))
    assert worst <= RPS_TOL


@pytest.mark.rps
def test_pair_rows_are_rps_rows_divided_by_2d():
    """Our row k is rps's row ``-2 e^T (u_i - u_j) <= gamma h^3`` divided by ``2 ||e||``."""
    rng = np.random.default_rng(3)
    x = grid_scene(6, rng)
    pairs = all_pairs(6)
    g, b = pair_rows(x, pairs, R, GAMMA)
    u = rng.normal(size=(2, 6))
    for k, (i, j) in enumerate(pairs):
        e = x[:, i] - x[:, j]
        d = np.linalg.norm(e)
        h = d * d - R * R
        assert -g[k] @ (u[:, i] - u[:, j]) == pytest.approx(-2 * e @ (u[:, i] - u[:, j]) / (2 * d))
        assert b[k] == pytest.approx(GAMMA * h**3 / (2 * d))


# ------------------------------------------------------------------------------------------
# OSQP vs cvxpy, feasibility and KKT
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("speed_limit", ["octagon", "box"])
@pytest.mark.parametrize("walls", [False, True])
def test_osqp_matches_cvxpy(speed_limit, walls):
    pytest.importorskip("cvxpy")
    for seed in range(3):
        rng = np.random.default_rng(seed)
        n = int(rng.integers(5, 30))
        x = grid_scene(n, rng, spacing=0.25, jitter=0.03, box=NEAR_WALLS)
        u_nom = rng.normal(0.0, 0.2, x.shape) + outward_nominal(x, rng)
        kw = {"speed_limit": speed_limit, "boundary": ARENA if walls else None}
        u_osqp = SparseBarrier(**kw, **TIGHT)(x, u_nom)
        cv = SparseBarrier(**kw, solver="cvxpy")
        u_cvx = cv(x, u_nom)
        assert cv.last_result is not None and cv.last_result.status == "solved"
        assert np.max(np.abs(u_osqp - u_cvx)) <= SOLVER_TOL


def params_and_options(speed_limit, walls):
    """The BarrierParams and the SparseBarrier keywords of one (speed limit, walls) case."""
    boundary = ARENA if walls else None
    return (BarrierParams(speed_limit=speed_limit, boundary=boundary),
            {"speed_limit": speed_limit, "boundary": boundary})


def mixed_scenes(seed0):
    """Three seeded scenes of 5 to 39 agents near the walls, random plus outward nominal:
    (x (2, n) m, u_nom (2, n) m/s), seeds ``seed0``, ``seed0 + 1``, ``seed0 + 2``."""
    for seed in range(3):
        rng = np.random.default_rng(seed0 + seed)
        n = int(rng.integers(5, 40))
        x = grid_scene(n, rng, spacing=0.25, jitter=0.03, box=NEAR_WALLS)
        yield x, rng.normal(0.0, 0.2, x.shape) + outward_nominal(x, rng)


def near_wall_scenes():
    """Four seeded 40-agent scenes near the walls, nominal half in, half out and partly outside
    the speed polygon: (x (2, 40) m, u_nom (2, 40) m/s)."""
    for seed in range(4):
        rng = np.random.default_rng(50 + seed)
        x = grid_scene(40, rng, spacing=0.25, jitter=0.03, box=NEAR_WALLS)
        u_nom = (converging_nominal(x, rng) + outward_nominal(x, rng)) * 1.5
        u_nom[:, ::2] = -u_nom[:, ::2]
        yield x, u_nom


@pytest.mark.parametrize("speed_limit", ["octagon", "box"])
def test_output_feasible_for_every_pair_and_kkt(speed_limit):
    """Sparse QP output satisfies the *full* all-pairs QP's rows, and is its KKT point."""
    params = BarrierParams(speed_limit=speed_limit, boundary=ARENA)
    for x, u_nom in near_wall_scenes():
        bar = SparseBarrier(speed_limit=speed_limit, boundary=ARENA, **TIGHT)
        u = bar(x, u_nom)
        assert bar.last_result is not None
        assert bar.last_result.n_candidate_pairs < 40 * 39 // 2  # really sparse
        assert all_row_violation(x, u, params) <= FEAS_TOL
        assert active_wall_rows(x, u, params) > 0 and bar.last_result.n_active_pairs > 0
        bound = speed_bound(VMAX, speed_limit)
        assert np.max(np.linalg.norm(u, axis=0)) <= bound + FEAS_TOL
        assert kkt_residual(x, u_nom, u, params) <= 1e-6


def test_sparse_pair_set_equals_all_pairs():
    """Dropping pairs beyond pair_radius is exact: same solution as with every pair."""
    for seed in range(4):
        rng = np.random.default_rng(200 + seed)
        x = grid_scene(60, rng, spacing=0.3)
        u_nom = converging_nominal(x, rng) * 1.3
        sparse = SparseBarrier(pairs="sparse", skin=0.0, **TIGHT)
        full = SparseBarrier(pairs="all", **TIGHT)
        u_s, u_f = sparse(x, u_nom), full(x, u_nom)
        assert sparse.last_result is not None and full.last_result is not None
        assert sparse.last_result.n_candidate_pairs < full.last_result.n_candidate_pairs
        assert full.last_result.n_candidate_pairs == 60 * 59 // 2
        assert np.max(np.abs(u_s - u_f)) <= 1e-7


def test_pair_radius_is_the_root_of_the_redundancy_condition():
    """gamma (d^2 - r^2)^3 = 4 V d at d*; the row is not redundant just inside d*."""
    d = pair_radius(R, GAMMA, VMAX)
    assert d > R
    assert GAMMA * (d * d - R * R) ** 3 == pytest.approx(4 * VMAX * d, rel=1e-6)
    dd = 0.999 * d
    assert GAMMA * (dd * dd - R * R) ** 3 < 4 * VMAX * dd
    assert pair_radius(R, GAMMA, math.inf) == math.inf
    assert BarrierParams(speed_limit="box").pair_radius > BarrierParams().pair_radius


def test_candidate_pairs_match_brute_force():
    rng = np.random.default_rng(9)
    x = rng.uniform(-2, 2, (2, 150))
    pairs = candidate_pairs(x, 0.4)
    ref = [(i, j) for i, j in all_pairs(150) if np.linalg.norm(x[:, i] - x[:, j]) <= 0.4]
    assert [tuple(p) for p in pairs] == ref  # same set, sorted by (i, j)


def test_warm_trajectory_equals_cold_solves():
    """Re-solving along a trajectory (skin, warm start, rebuilds) matches fresh solves."""
    rng = np.random.default_rng(11)
    x = grid_scene(30, rng, spacing=0.28, jitter=0.03)
    bar = SparseBarrier(skin=0.05, **TIGHT)
    rebuilt = []
    for _ in range(40):
        u_nom = straight_line_velocity(x, np.zeros(2), v_max=VMAX)
        u = bar(x, u_nom)
        assert bar.last_result is not None
        rebuilt.append(bar.last_result.rebuilt)
        u_cold = SparseBarrier(**TIGHT)(x, u_nom)
        assert np.max(np.abs(u - u_cold)) <= 1e-7
        x = x + 0.033 * u
    assert rebuilt[0] and any(rebuilt[1:]) and not all(rebuilt)
    assert bar.counters.calls == 40 and bar.counters.solved == 40
    assert bar.counters.rebuilds == sum(rebuilt)


def test_result_record_and_input_untouched():
    rng = np.random.default_rng(4)
    x = grid_scene(12, rng)
    u_nom = converging_nominal(x, rng)
    before = u_nom.copy()
    bar = SparseBarrier(**TIGHT)
    bar(x, u_nom)
    np.testing.assert_array_equal(u_nom, before)  # rps v1 rescales in place; we do not
    res = bar.last_result
    assert isinstance(res, BarrierResult)
    assert res.accepted and res.fallback is None and res.status == "solved"
    assert res.n_agents == 12 and res.iterations > 0
    # the record carries its timings (values are machine-dependent: only their presence is checked)
    assert math.isfinite(res.solve_time) and res.solve_time >= 0 and res.wall_time >= 0
    assert 0 <= res.n_active_pairs <= res.n_candidate_pairs
    assert res.max_violation <= FEAS_TOL
    with pytest.raises(AttributeError):
        res.status = "x"  # type: ignore[misc]


def test_deterministic():
    rng = np.random.default_rng(5)
    x = grid_scene(25, rng)
    u_nom = converging_nominal(x, rng)
    np.testing.assert_array_equal(SparseBarrier()(x, u_nom), SparseBarrier()(x, u_nom))


def test_changing_number_of_agents_rebuilds():
    rng = np.random.default_rng(6)
    bar = SparseBarrier(**TIGHT)
    for n in (5, 7, 5, 1, 3):
        x = np.vstack([0.25 * np.arange(n), np.zeros(n)])
        u_nom = rng.normal(0.0, 0.2, (2, n))
        u = bar(x, u_nom)
        assert bar.last_result is not None and bar.last_result.rebuilt
        np.testing.assert_allclose(u, SparseBarrier(**TIGHT)(x, u_nom), atol=1e-8)
    assert bar.counters.rebuilds == 5 and bar.counters.solved == 5


def test_single_agent_is_speed_projection():
    u = SparseBarrier(speed_limit="box", **TIGHT)(np.zeros((2, 1)), np.array([[0.5], [-0.1]]))
    np.testing.assert_allclose(u, [[0.2], [-0.1]], atol=1e-8)


# ------------------------------------------------------------------------------------------
# Failure policies
# ------------------------------------------------------------------------------------------


def infeasible_scene() -> tuple[np.ndarray, np.ndarray]:
    """Two agents 0.05 m apart (< r): with gamma = 1e4 they must separate at
    gamma |h|^3 / (2 d) = 1.84 m/s, but the speed rows allow at most 2 v_max = 0.4 m/s."""
    x = np.array([[0.0, 0.05, 1.0], [0.0, 0.0, 1.0]])
    return x, np.zeros((2, 3))


@pytest.mark.parametrize("policy", ["scale_nominal", "zero", "last_good"])
@pytest.mark.parametrize("solver", ["osqp", "cvxpy"])
def test_infeasible_is_counted_and_warned(policy, solver):
    if solver == "cvxpy":
        pytest.importorskip("cvxpy")
    x, u_nom = infeasible_scene()
    u_nom = u_nom + 0.1
    bar = SparseBarrier(barrier_gain=1e4, policy=policy, solver=solver)
    with pytest.warns(BarrierWarning, match=policy.split("->")[0]):
        u = bar(x, u_nom)
    res = bar.last_result
    assert res is not None
    assert res.status == "infeasible" and not res.accepted
    assert bar.counters.infeasible == 1 and bar.counters.fallbacks == 1
    assert bar.counters.calls == 1 and bar.counters.solved == 0
    if policy == "zero":
        assert res.fallback == "zero"
        np.testing.assert_array_equal(u, 0.0)
    elif policy == "last_good":
        assert res.fallback == "last_good->zero"  # nothing good yet
        np.testing.assert_array_equal(u, 0.0)
    else:
        assert res.fallback == "scale_nominal"
        assert 0.0 <= res.scale <= 1.0
        np.testing.assert_allclose(u, res.scale * u_nom)


def test_raise_policy():
    x, u_nom = infeasible_scene()
    bar = SparseBarrier(barrier_gain=1e4, policy="raise")
    with warnings.catch_warnings():
        warnings.simplefilter("error", BarrierWarning)  # raise, do not warn
        with pytest.raises(BarrierSolveError, match="infeasible"):
            bar(x, u_nom)
    assert bar.counters.infeasible == 1 and bar.counters.fallbacks == 1
    assert bar.last_result is not None and bar.last_result.fallback == "raise"


def test_inaccurate_is_counted_and_warned():
    rng = np.random.default_rng(8)
    x = grid_scene(30, rng, spacing=0.25)
    u_nom = converging_nominal(x, rng)
    bar = SparseBarrier(max_iter=1, policy="zero")
    with pytest.warns(BarrierWarning, match="inaccurate"):
        u = bar(x, u_nom)
    assert bar.counters.inaccurate == 1 and bar.counters.fallbacks == 1
    assert bar.last_result is not None and bar.last_result.status == "inaccurate"
    np.testing.assert_array_equal(u, 0.0)


def test_last_good_returns_previous_output():
    x, _ = infeasible_scene()
    x_ok = x + np.array([[0.0, 0.5, 0.0], [0.0, 0.0, 0.0]])  # separated: feasible
    bar = SparseBarrier(barrier_gain=1e4, policy="last_good", **TIGHT)
    u_nom = np.full((2, 3), 0.05)
    good = bar(x_ok, u_nom)
    with pytest.warns(BarrierWarning, match="last_good"):
        u = bar(x, u_nom)
    np.testing.assert_array_equal(u, good)
    assert bar.last_result is not None and bar.last_result.fallback == "last_good"
    # recovers afterwards
    bar(x_ok, u_nom)
    assert bar.last_result is not None and bar.last_result.accepted


def test_scale_nominal_keeps_every_row_zero_keeps():
    """The fallback ``s u_nom`` meets every row that ``u = 0`` meets (here all rows)."""
    rng = np.random.default_rng(12)
    x = grid_scene(20, rng, spacing=0.25, box=NEAR_WALLS)
    u_nom = -converging_nominal(x, rng) * 2.0
    bar = SparseBarrier(max_iter=1, boundary=ARENA, policy="scale_nominal")
    with pytest.warns(BarrierWarning):
        u = bar(x, u_nom)
    res = bar.last_result
    assert res is not None and 0.0 < res.scale < 1.0
    assert all_row_violation(x, u, bar.params) <= 1e-12
    assert res.max_violation <= 1e-12


# ------------------------------------------------------------------------------------------
# Options, shapes and imports
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("kw", [{"solver": "gurobi"}, {"policy": "ignore"},
                                {"speed_limit": "circle"}, {"pairs": "some"}])
def test_unknown_options_raise(kw):
    with pytest.raises(OptionError, match=next(iter(kw))):
        SparseBarrier(**kw)


def test_unknown_keyword_raises_type_error():
    with pytest.raises(TypeError):
        SparseBarrier(magnitude_limit=0.2)  # type: ignore[call-arg]


@pytest.mark.parametrize("kw, name", [({"safety_radius": -1.0}, "safety_radius"),
                                      ({"barrier_gain": 0.0}, "barrier_gain"),
                                      ({"v_max": float("nan")}, "v_max"),
                                      ({"skin": -0.1}, "skin"),
                                      ({"boundary": (0.0, 0.1, 0.0, 1.0)}, "boundary")])
def test_bad_values_raise(kw, name):
    with pytest.raises(ValueRangeError, match=name):
        SparseBarrier(**kw)


def test_bad_shapes_and_nan_name_the_argument():
    bar = SparseBarrier()
    with pytest.raises(ShapeError, match=r"x: expected shape \(2, N\), got \(3, 4\)"):
        bar(np.zeros((3, 4)), np.zeros((2, 4)))
    with pytest.raises(ShapeError, match=r"u_nom: expected shape \(2, 4\), got \(2, 5\)"):
        bar(np.zeros((2, 4)), np.zeros((2, 5)))
    x = np.zeros((2, 2))
    x[0, 1] = np.nan
    with pytest.raises(ValueRangeError, match="x: expected finite"):
        bar(x, np.zeros((2, 2)))
    with pytest.raises(ShapeError, match="pairs"):
        barrier_constraints(np.zeros((2, 3)), np.zeros((3,), dtype=int), BarrierParams())
    with pytest.raises(ValueRangeError, match="pairs"):
        barrier_constraints(np.zeros((2, 3)), np.array([[0, 3]]), BarrierParams())


@pytest.mark.parametrize("solver, module", [("osqp", "osqp"), ("cvxpy", "cvxpy"),
                                            ("ldl_interior_point", "qdldl")])
def test_missing_solver_names_the_extra(monkeypatch, solver, module):
    monkeypatch.setitem(sys.modules, module, None)  # makes `import module` fail
    with pytest.raises(ImportError, match=r"robotarium-agg\[baselines\]"):
        SparseBarrier(solver=solver)


# ------------------------------------------------------------------------------------------
# Unicycles and the nominal controller
# ------------------------------------------------------------------------------------------


def test_projection_mapping_round_trip_and_formulas():
    rng = np.random.default_rng(21)
    poses = np.vstack([rng.uniform(-1, 1, (2, 7)), rng.uniform(-np.pi, np.pi, 7)])
    dxu = rng.normal(size=(2, 7))
    ell = 0.05
    dxi = uni_to_si_velocities(dxu, poses, ell)
    np.testing.assert_allclose(si_to_uni_velocities(dxi, poses, ell), dxu, atol=1e-12)
    # finite-difference check: the projected point moves at dxi under unicycle kinematics
    dt = 1e-7
    th = poses[2]
    nxt = poses + dt * np.vstack([dxu[0] * np.cos(th), dxu[0] * np.sin(th), dxu[1]])
    fd = (projected_points(nxt, ell) - projected_points(poses, ell)) / dt
    np.testing.assert_allclose(fd, dxi, atol=1e-5)


@pytest.mark.rps
def test_projection_mapping_matches_rps_v1():
    tr = pytest.importorskip("rps.utilities.transformations")
    if not hasattr(tr, "create_uni_to_si_dynamics"):
        pytest.skip("installed rps is not the v1 API")
    rng = np.random.default_rng(22)
    poses = np.vstack([rng.uniform(-1, 1, (2, 5)), rng.uniform(-np.pi, np.pi, 5)])
    dxi = rng.normal(0, 0.01, (2, 5))  # small enough that rps's w cap (pi) is inactive
    si_to_uni, uni_to_si_states = tr.create_si_to_uni_mapping(projection_distance=0.05)
    np.testing.assert_allclose(projected_points(poses, 0.05), uni_to_si_states(poses))
    np.testing.assert_allclose(si_to_uni_velocities(dxi, poses, 0.05), si_to_uni(dxi, poses))
    dxu = rng.normal(0, 0.1, (2, 5))
    uni_to_si = tr.create_uni_to_si_dynamics(projection_distance=0.05)
    np.testing.assert_allclose(uni_to_si_velocities(dxu, poses, 0.05), uni_to_si(dxu, poses))


def test_unicycle_barrier_keeps_projected_points_safe():
    rng = np.random.default_rng(23)
    pts = grid_scene(15, rng, spacing=0.3)
    th = rng.uniform(-np.pi, np.pi, 15)
    ell = 0.05
    poses = np.vstack([pts - ell * np.vstack([np.cos(th), np.sin(th)]), th])
    si = SparseBarrier(safety_radius=R, **TIGHT)
    uni = UnicycleBarrier(si, projection_distance=ell)
    dxu_nom = np.vstack([np.full(15, 0.2), rng.normal(0, 2.0, 15)])
    dxu = uni(poses, dxu_nom)
    assert uni.last_result is not None and uni.last_result.status == "solved"
    dxi = uni_to_si_velocities(dxu, poses, ell)
    np.testing.assert_allclose(projected_points(poses, ell), pts, atol=1e-12)
    assert all_row_violation(pts, dxi, si.params) <= FEAS_TOL
    assert np.max(np.abs(dxu[0])) <= VMAX + FEAS_TOL  # |v| <= |projected-point speed|
    with pytest.raises(OptionError):
        UnicycleBarrier(object())  # type: ignore[arg-type]


def test_straight_line_nominal():
    x = np.array([[0.0, 3.0, 0.05, 1.0], [0.0, 4.0, 0.0, 1.0]])
    u = straight_line_velocity(x, np.array([0.0, 0.0]), v_max=0.2, gain=1.0)
    np.testing.assert_array_equal(u[:, 0], 0.0)  # at the target
    np.testing.assert_allclose(u[:, 1], [-0.12, -0.16])  # v_max along -x/||x||
    np.testing.assert_allclose(u[:, 2], [-0.05, 0.0])  # gain * err inside v_max/gain
    assert np.all(np.linalg.norm(u, axis=0) <= 0.2 + 1e-15)
    per_agent = straight_line_velocity(x, x + 1.0, v_max=0.2)
    np.testing.assert_allclose(np.linalg.norm(per_agent, axis=0), 0.2)
    with pytest.raises(ShapeError, match="target"):
        straight_line_velocity(x, np.zeros(3), v_max=0.2)
    with pytest.raises(ValueRangeError, match="v_max"):
        straight_line_velocity(x, np.zeros(2), v_max=-1.0)


# ------------------------------------------------------------------------------------------
# Property tests
# ------------------------------------------------------------------------------------------


@st.composite
def scenes(draw, max_n: int = 8):
    n = draw(st.integers(2, max_n))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    spacing = draw(st.floats(0.18, 0.6))
    x = grid_scene(n, rng, spacing=spacing, jitter=0.2 * (spacing - 0.17))
    u_nom = rng.normal(0.0, draw(st.floats(0.01, 0.4)), (2, n))
    return x, u_nom


PROP = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@PROP
@given(scenes())
def test_property_feasible_and_kkt(scene):
    x, u_nom = scene
    bar = SparseBarrier(**TIGHT)
    u = bar(x, u_nom)
    assert bar.last_result is not None and bar.last_result.status == "solved"
    assert all_row_violation(x, u, bar.params) <= FEAS_TOL
    assert kkt_residual(x, u_nom, u, bar.params) <= 1e-6


@PROP
@given(scenes(), st.floats(-5, 5), st.floats(-5, 5))
def test_property_translation_invariant(scene, dx, dy):
    x, u_nom = scene
    u0 = SparseBarrier(**TIGHT)(x, u_nom)
    u1 = SparseBarrier(**TIGHT)(x + np.array([[dx], [dy]]), u_nom)
    np.testing.assert_allclose(u0, u1, atol=1e-7)


@PROP
@given(scenes(), st.randoms(use_true_random=False))
def test_property_permutation_equivariant(scene, rnd):
    x, u_nom = scene
    perm = list(range(x.shape[1]))
    rnd.shuffle(perm)
    u0 = SparseBarrier(**TIGHT)(x, u_nom)
    u1 = SparseBarrier(**TIGHT)(x[:, perm], u_nom[:, perm])
    np.testing.assert_allclose(u0[:, perm], u1, atol=1e-7)


@PROP
@given(scenes())
def test_property_minimally_invasive(scene):
    """A nominal input that already meets every row is returned unchanged."""
    x, u_nom = scene
    params = BarrierParams()
    u_small = 0.02 * u_nom / max(1.0, float(np.max(np.linalg.norm(u_nom, axis=0))))
    if all_row_violation(x, u_small, params) > 0.0:
        return
    u = SparseBarrier(**TIGHT)(x, u_small)
    np.testing.assert_allclose(u, u_small, atol=1e-8)


# ------------------------------------------------------------------------------------------
# solver="active_set": exact active-set method with a counted OSQP fallback
# ------------------------------------------------------------------------------------------

#: Active-set vs OSQP (eps 1e-9 + polish) and vs cvxpy/Clarabel (tol 1e-10), in m/s.
AS_TOL = 1e-7


@pytest.mark.parametrize("speed_limit", ["octagon", "box"])
@pytest.mark.parametrize("walls", [False, True])
def test_active_set_matches_osqp_and_cvxpy(speed_limit, walls):
    pytest.importorskip("cvxpy")
    params, kw = params_and_options(speed_limit, walls)
    for x, u_nom in mixed_scenes(300):
        act = SparseBarrier(**kw, solver="active_set")
        u_as = act(x, u_nom)
        res = act.last_result
        assert res is not None and res.status == "solved" and res.accepted
        assert res.iterations >= 1 and res.max_violation <= 1e-9
        u_osqp = SparseBarrier(**kw, **TIGHT)(x, u_nom)
        u_cvx = SparseBarrier(**kw, solver="cvxpy")(x, u_nom)
        assert np.max(np.abs(u_as - u_osqp)) <= AS_TOL
        assert np.max(np.abs(u_as - u_cvx)) <= AS_TOL
        assert all_row_violation(x, u_as, params) <= 1e-9
        assert kkt_residual(x, u_nom, u_as, params) <= 1e-6


@pytest.mark.parametrize("speed_limit", ["octagon", "box"])
def test_active_set_feasible_for_every_pair_and_kkt(speed_limit):
    """As for OSQP: the active-set output meets the full all-pairs QP and is its KKT point."""
    params = BarrierParams(speed_limit=speed_limit, boundary=ARENA)
    for x, u_nom in near_wall_scenes():
        bar = SparseBarrier(speed_limit=speed_limit, boundary=ARENA, solver="active_set")
        u = bar(x, u_nom)
        assert bar.last_result is not None and bar.last_result.status == "solved"
        assert all_row_violation(x, u, params) <= FEAS_TOL
        assert active_wall_rows(x, u, params) > 0 and bar.last_result.n_active_pairs > 0
        assert kkt_residual(x, u_nom, u, params) <= 1e-6


def test_active_set_trajectory_matches_osqp():
    """Along a compressing trajectory (warm working sets, rebuilds): equal to tight OSQP."""
    x = grid_scene(60, np.random.default_rng(31), spacing=0.28, jitter=0.03)
    bar = SparseBarrier(solver="active_set")
    params = bar.params
    worst = 0.0
    for _ in range(30):
        u_nom = straight_line_velocity(x, np.zeros(2), v_max=VMAX)
        u = bar(x, u_nom)
        res = bar.last_result
        assert res is not None and res.status == "solved"
        worst = max(worst, float(np.max(np.abs(u - SparseBarrier(**TIGHT)(x, u_nom)))))
        assert all_row_violation(x, u, params) <= FEAS_TOL
        x = x + 0.033 * u
    assert worst <= AS_TOL
    c = bar.counters
    assert c.calls == 30 and c.solved == 30 and c.rebuilds >= 2
    assert c.solver_fallbacks < 30  # most calls settle without OSQP (measured: all but the first)
    assert kkt_residual(x - 0.033 * u, u_nom, u, params) <= 1e-6


def test_active_set_fallback_is_counted():
    """With a 1-iteration limit the loop cannot settle: OSQP runs, counted and flagged."""
    rng = np.random.default_rng(8)
    x = grid_scene(30, rng, spacing=0.25)
    u_nom = converging_nominal(x, rng)
    bar = SparseBarrier(solver="active_set", active_set_max_iter=1, **TIGHT)
    u = bar(x, u_nom)
    res = bar.last_result
    assert res is not None and res.solver_fallback and res.status == "solved"
    assert "osqp" in res.solver_status
    assert bar.counters.solver_fallbacks == 1 and bar.counters.fallbacks == 0
    np.testing.assert_allclose(u, SparseBarrier(**TIGHT)(x, u_nom), atol=AS_TOL)
    ok = SparseBarrier(solver="active_set")
    ok(x, u_nom)
    assert ok.last_result is not None and not ok.last_result.solver_fallback
    assert ok.counters.solver_fallbacks == 0
    plain = SparseBarrier(**TIGHT)
    plain(x, u_nom)
    assert plain.last_result is not None and not plain.last_result.solver_fallback


def test_active_set_infeasible_goes_through_policy():
    x, u_nom = infeasible_scene()
    bar = SparseBarrier(barrier_gain=1e4, solver="active_set", policy="zero")
    with pytest.warns(BarrierWarning, match="infeasible"):
        u = bar(x, u_nom)
    assert bar.counters.infeasible == 1 and bar.counters.fallbacks == 1
    assert bar.counters.solver_fallbacks == 1
    np.testing.assert_array_equal(u, 0.0)


@pytest.mark.parametrize("kw, name", [({"active_set_tol": 0.0}, "active_set_tol"),
                                      ({"active_set_max_iter": 0}, "active_set_max_iter")])
def test_active_set_bad_values_raise(kw, name):
    with pytest.raises(ValueRangeError, match=name):
        SparseBarrier(solver="active_set", **kw)


@PROP
@given(scenes())
def test_property_active_set_feasible_kkt_and_equal(scene):
    x, u_nom = scene
    bar = SparseBarrier(solver="active_set")
    u = bar(x, u_nom)
    assert bar.last_result is not None and bar.last_result.status == "solved"
    assert all_row_violation(x, u, bar.params) <= FEAS_TOL
    assert kkt_residual(x, u_nom, u, bar.params) <= 1e-6
    np.testing.assert_allclose(u, SparseBarrier(**TIGHT)(x, u_nom), atol=AS_TOL)


# ------------------------------------------------------------------------------------------
# solver="components" / "decentralized": projected Newton on the dual, per component
# ------------------------------------------------------------------------------------------


def _kkt_ok(bar: SparseBarrier) -> BarrierResult:
    res = bar.last_result
    assert res is not None and res.status == "solved" and res.accepted
    assert not res.solver_fallback and res.kkt_residual <= bar.active_set_tol
    return res


@pytest.mark.parametrize("solver", EXACT)
@pytest.mark.parametrize("speed_limit", ["octagon", "box", "none"])
@pytest.mark.parametrize("walls", [False, True])
def test_components_matches_cvxpy(speed_limit, walls, solver):
    pytest.importorskip("cvxpy")
    params, kw = params_and_options(speed_limit, walls)
    for x, u_nom in mixed_scenes(700):
        bar = SparseBarrier(**kw, solver=solver)
        u = bar(x, u_nom)
        res = _kkt_ok(bar)
        assert res.max_violation <= 1e-9
        u_cvx = SparseBarrier(**kw, solver="cvxpy")(x, u_nom)
        assert np.max(np.abs(u - u_cvx)) <= AS_TOL
        assert all_row_violation(x, u, params) <= 1e-9
        assert kkt_residual(x, u_nom, u, params) <= 1e-6


@pytest.mark.parametrize("solver", EXACT)
def test_components_exact_on_a_dense_jammed_scene(solver):
    """On the dense mutual-approach grid (one component, as many active rows as velocities):
    equal to tight OSQP, the KKT residual reported, no fallback, along a short trajectory."""
    from robotarium_agg.baselines.barrier import dense_partner_scene, partner_velocity

    x, partner = dense_partner_scene(64, seed=3)
    bar = SparseBarrier(solver=solver)
    for _ in range(3):
        u_nom = partner_velocity(x, partner, VMAX)
        u = bar(x, u_nom)
        res = _kkt_ok(bar)
        assert res.n_active_pairs > 64  # jammed: more active pair rows than agents
        u_ref = SparseBarrier(**TIGHT)(x, u_nom)
        assert np.max(np.abs(u - u_ref)) <= AS_TOL
        assert all_row_violation(x, u, bar.params) <= 1e-9
        x = x + 0.033 * u
    assert bar.counters.solver_fallbacks == 0 and bar.counters.fallbacks == 0


@pytest.mark.parametrize("solver", EXACT)
def test_components_warm_equals_cold_and_splits_components(solver):
    x = grid_scene(80, np.random.default_rng(17), spacing=0.45, jitter=0.05)
    warm = SparseBarrier(solver=solver)
    for k in range(10):
        u_nom = straight_line_velocity(x, np.zeros(2), v_max=VMAX)
        u = warm(x, u_nom)
        _kkt_ok(warm)
        if k == 0 and solver == "components":  # spacing near the pair radius: small components
            n_comp, worked = warm._backend.last_components  # type: ignore[union-attr]
            assert 5 < n_comp < 80 and worked <= n_comp
        u_cold = SparseBarrier(solver=solver)(x, u_nom)
        assert np.max(np.abs(u - u_cold)) <= 1e-8
        x = x + 0.033 * u


def test_decentralized_is_safe_and_no_closer_than_centralized():
    """Wang et al. 2017's decentralized form: every centralized row holds (each agent takes
    half of each pair row), and it is never closer to u_nom than the centralized optimum."""
    from robotarium_agg.baselines.barrier import dense_partner_scene, partner_velocity

    for x, u_nom in [(lambda s: (s[0], partner_velocity(s[0], s[1], VMAX)))(
                         dense_partner_scene(49, seed=1)),
                     (lambda xx: (xx, converging_nominal(xx, np.random.default_rng(2))))(
                         grid_scene(50, np.random.default_rng(2), spacing=0.25))]:
        dec = SparseBarrier(solver="decentralized")
        cen = SparseBarrier(solver="components")
        u_d, u_c = dec(x, u_nom), cen(x, u_nom)
        res = _kkt_ok(dec)
        _kkt_ok(cen)
        assert res.max_violation <= 1e-9  # the centralized rows
        assert all_row_violation(x, u_d, dec.params) <= 1e-9
        gap = np.sum((u_d - u_nom) ** 2) - np.sum((u_c - u_nom) ** 2)
        assert gap >= -1e-12
        assert dec._backend.last_components[0] == x.shape[1]  # type: ignore[union-attr]


@pytest.mark.parametrize("solver", [*EXACT, "decentralized"])
def test_components_infeasible_is_counted_and_warned(solver):
    x, u_nom = infeasible_scene()
    bar = SparseBarrier(barrier_gain=1e4, policy="zero", solver=solver)
    with pytest.warns(BarrierWarning, match="zero"):
        u = bar(x, u_nom + 0.1)
    res = bar.last_result
    assert res is not None and not res.accepted and res.status in ("infeasible", "inaccurate")
    np.testing.assert_array_equal(u, 0.0)


@pytest.mark.parametrize("solver", [*EXACT, "decentralized"])
def test_components_needs_no_osqp(monkeypatch, solver):
    """numpy and scipy only (a submission may carry them)."""
    monkeypatch.setitem(sys.modules, "osqp", None)
    x = grid_scene(20, np.random.default_rng(5), spacing=0.25)
    bar = SparseBarrier(solver=solver)
    bar(x, converging_nominal(x, np.random.default_rng(6)))
    _kkt_ok(bar)


# ------------------------------------------------------------------------------------------
# DenseBarrier: rps v2's si_with_boundary QP, numpy only (the barrier submission carries it)
# ------------------------------------------------------------------------------------------

#: BarrierRunner's QP (robotarium/barrier_method.py): radius 0.18 m, gain 150, magnitude limit
#: v_max / cos(pi/8) (octagon inradius v_max = 0.1 m/s), the arena; walls at 0.4 x the gain.
DENSE = dict(safety_radius=0.18, barrier_gain=150.0, magnitude_limit=0.1 / math.cos(math.pi / 8))


def _dense_params() -> BarrierParams:
    return BarrierParams(safety_radius=0.18, barrier_gain=150.0,
                         v_max=DENSE["magnitude_limit"], speed_limit="octagon", boundary=ARENA)


def _spread(n: int, rng: np.random.Generator, gap: float = 0.185) -> np.ndarray:
    """``n`` points in the arena (0.1 m inside the walls) at least ``gap`` m apart."""
    x = np.zeros((2, 0))
    while x.shape[1] < n:
        p = rng.uniform([-1.5, -0.9], [1.5, 0.9])[:, None]
        if x.shape[1] == 0 or np.min(np.hypot(*(x - p))) > gap:
            x = np.hstack([x, p])
    return x


def test_dense_barrier_is_the_exact_minimiser_of_the_rps_v2_qp():
    """Random states: the same answer as the sparse exact solver on every pair, a KKT residual
    (NNLS on the rows of :func:`barrier_constraints`, an independent assembly) below 1e-6 m/s,
    and its own reported residual below its tolerance 1e-10 m/s."""
    from robotarium_agg.baselines.barrier.dual_newton import DenseBarrier

    rng = np.random.default_rng(11)
    params = _dense_params()
    for trial in range(40):
        n = int(rng.integers(2, 21))
        x = _spread(n, rng) if trial % 2 else grid_scene(n, rng, spacing=0.22, jitter=0.015)
        u_nom = 0.1 * rng.normal(size=(2, n)) if trial % 3 else -converging_nominal(x, rng)
        dense = DenseBarrier(**DENSE, boundary=ARENA)
        u = dense(u_nom, x)
        assert not dense.failed and dense.kkt <= 1e-10
        ref = SparseBarrier(safety_radius=0.18, barrier_gain=150.0, v_max=DENSE["magnitude_limit"],
                            boundary=ARENA, pairs="all", solver="components")(x, u_nom)
        np.testing.assert_allclose(u, ref, atol=1e-9, rtol=0)
        assert all_row_violation(x, u, params) <= 1e-9
        assert kkt_residual(x, u_nom, u, params) <= 1e-6


def test_dense_barrier_warm_trajectory_equals_cold_solves():
    from robotarium_agg.baselines.barrier.dual_newton import DenseBarrier

    rng = np.random.default_rng(3)
    x = grid_scene(20, rng, spacing=0.24, jitter=0.02)
    warm = DenseBarrier(**DENSE, boundary=ARENA)
    for _ in range(30):
        u_nom = straight_line_velocity(x, np.zeros(2), v_max=0.1)
        u = warm(u_nom, x)
        np.testing.assert_allclose(u, DenseBarrier(**DENSE, boundary=ARENA)(u_nom, x),
                                   atol=1e-9, rtol=0)
        assert warm.kkt <= 1e-10
        x = x + 0.033 * u


def test_dense_barrier_single_robot_coincident_robots_and_bad_input():
    from robotarium_agg.baselines.barrier.dual_newton import DenseBarrier

    one = DenseBarrier(**DENSE, boundary=ARENA)
    u = one(np.array([[0.3], [0.0]]), np.array([[0.0], [0.0]]))  # unlike rps v2, N = 1 solved
    np.testing.assert_allclose(u, [[0.1], [0.0]], atol=1e-10)     # the octagon's face
    two = DenseBarrier(**DENSE, boundary=ARENA)
    out = two(np.ones((2, 2)) * 0.05, np.zeros((2, 2)))           # coincident: infeasible
    assert two.failed and two.failures == 1
    np.testing.assert_array_equal(out, 0.0)                       # stopped, as rps v2 does
    with pytest.raises(ShapeError, match="dxi"):
        two(np.zeros((2, 3)), np.zeros((2, 2)))
    with pytest.raises(ValueRangeError, match="x"):
        two(np.zeros((2, 2)), np.full((2, 2), np.nan))
    with pytest.raises(ValueRangeError, match="safety_radius"):
        DenseBarrier(**{**DENSE, "safety_radius": -1.0}, boundary=ARENA)


def test_dense_barrier_needs_numpy_only():
    """What the extractor copies for it imports numpy and the standard library only."""
    from robotarium_agg.testbed.extract import extract

    ex = extract([("baselines.barrier.dual_newton", "DenseBarrier")], template_code="_.kkt")
    tops = {i.split()[1].split(".")[0] for i in ex.imports}
    assert tops <= {"numpy", "math"}, ex.imports
    ns: dict[str, Any] = {}
    exec(compile("\n".join(ex.imports) + "\n" + ex.source, "dense", "exec"), ns)
    x = grid_scene(12, np.random.default_rng(0), spacing=0.22, jitter=0.015)
    u_nom = -converging_nominal(x, np.random.default_rng(1))
    copy = ns["DenseBarrier"](**DENSE, boundary=ARENA)
    from robotarium_agg.baselines.barrier.dual_newton import DenseBarrier

    np.testing.assert_array_equal(copy(u_nom, x), DenseBarrier(**DENSE, boundary=ARENA)(u_nom, x))
