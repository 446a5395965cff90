"""Tests of the Gazi & Passino baseline (ref. [11]) and of the shared single-integrator runner.

GP03 = V. Gazi and K. M. Passino, "Stability analysis of swarms", IEEE TAC 48(4), 2003:
model x_i' = sum_{j != i} g(x_i - x_j), g(y) = -y (a - b exp(-||y||^2/c)), b > a > 0.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from robotarium_agg.baselines.gazi_passino import (
    GaziPassinoParams,
    cohesion_bound,
    euler_step_bound,
    gazi_passino_field,
    gazi_passino_g,
    gazi_passino_velocity,
    pair_spacing,
)
from robotarium_agg.baselines.single_integrator import (
    TargetAttraction,
    collision_count,
    mean_distance_to_target,
    min_pairwise_distance,
    rollout,
    saturate_speed,
)
from robotarium_agg.core.errors import ShapeError, ValueRangeError

PURE = {"max_speed": None, "target": None}   # GP03 exactly: no target term, no saturation

positions = st.integers(2, 12).flatmap(
    lambda n: hnp.arrays(np.float64, (2, n), elements=st.floats(-40.0, 40.0)))
gp_params = st.builds(
    lambda a, ratio, c: GaziPassinoParams(a=a, b=a * ratio, c=c, **PURE),
    st.floats(0.2, 3.0), st.floats(1.2, 30.0), st.floats(0.1, 5.0))


def naive_velocity(x: np.ndarray, p: GaziPassinoParams) -> np.ndarray:
    """Double loop over GP03 (1)-(2), the reference for the vectorized field."""
    n = x.shape[1]
    v = np.zeros_like(x)
    for i in range(n):
        for j in range(n):
            if j != i:
                y = x[:, i] - x[:, j]
                v[:, i] += -y * (p.a - p.b * math.exp(-(y @ y) / p.c))
    return v


# ------------------------------------------------------------------ validation

@pytest.mark.parametrize(("kw", "name"), [
    ({"a": 0.0, "b": 2.0, "c": 1.0}, "a"),
    ({"a": -1.0, "b": 2.0, "c": 1.0}, "a"),
    ({"a": 1.0, "b": 2.0, "c": 0.0}, "c"),
    ({"a": 1.0, "b": 2.0, "c": float("nan")}, "c"),
    ({"a": 1.0, "b": 2.0, "c": 1.0, "max_speed": 0.0}, "max_speed"),
])
def test_nonpositive_parameters_raise_naming_the_argument(kw, name):
    """GP03 (2) needs a > 0, c > 0; the peak speed must be positive."""
    with pytest.raises(ValueRangeError, match=rf"^{name}: expected .*> 0, got"):
        GaziPassinoParams(**kw)


@pytest.mark.parametrize("b", [1.0, 0.5])
def test_b_not_above_a_raises_with_expected_and_given(b):
    """GP03 (2) requires b > a (repulsion dominates at short range)."""
    with pytest.raises(ValueRangeError) as err:
        GaziPassinoParams(a=1.0, b=b, c=1.0)
    msg = str(err.value)
    assert msg.startswith("b: expected b > a > 0")
    assert f"b={b!r}" in msg and "a=1.0" in msg


def test_target_term_validation():
    """The added target term: k_t > 0, finite 2-vector O, positive saturation."""
    with pytest.raises(ValueRangeError, match=r"^gain"):
        TargetAttraction(gain=0.0)
    with pytest.raises(ShapeError, match=r"^target"):
        TargetAttraction(target=(1.0, 2.0, 3.0))  # type: ignore[arg-type]
    with pytest.raises(ValueRangeError, match=r"^max_speed"):
        TargetAttraction(max_speed=-1.0)


def test_params_are_frozen_and_keyword_only():
    p = GaziPassinoParams(a=1.0, b=2.0, c=1.0)
    with pytest.raises(AttributeError):
        p.a = 3.0  # type: ignore[misc]
    with pytest.raises(TypeError):
        GaziPassinoParams(1.0, 2.0, 1.0)  # type: ignore[misc]


def test_bad_positions_raise_shape_error():
    p = GaziPassinoParams(a=1.0, b=2.0, c=1.0)
    with pytest.raises(ShapeError, match=r"^x: expected shape \(2, N\)"):
        gazi_passino_velocity(np.zeros((3, 4)), p)


# ------------------------------------------------------------------ reference values

def test_constants_reference_values():
    """GP03 Theorem 1 radius eps = (b/a) sqrt(c/2) e^{-1/2}; g's zero ||y|| = sqrt(c ln(b/a))."""
    p = GaziPassinoParams(a=1.0, b=10.0, c=1.0)
    assert cohesion_bound(p) == pytest.approx(10.0 * math.sqrt(0.5) * math.exp(-0.5))
    assert cohesion_bound(p) == pytest.approx(4.2888194248)
    assert pair_spacing(p) == pytest.approx(math.sqrt(math.log(10.0)))
    # g vanishes at the balance distance, repels inside, attracts outside (GP03 (2))
    d = pair_spacing(p)
    g = gazi_passino_g(np.array([[0.5 * d, d, 2.0 * d], [0.0, 0.0, 0.0]]), p)
    assert g[0, 0] > 0 and abs(g[0, 1]) < 1e-12 and g[0, 2] < 0


@settings(max_examples=40, deadline=None)
@given(x=positions, p=gp_params)
def test_vectorized_field_matches_double_loop_and_chunking(x, p):
    """The blocked all-pairs sum equals GP03 (1) summed pair by pair, for any block size."""
    ref = naive_velocity(x, p)
    scale = 1.0 + np.abs(ref).max()
    for chunk in (None, 1, 3):
        v = gazi_passino_velocity(x, p, chunk_size=chunk)
        np.testing.assert_allclose(v, ref, atol=1e-10 * scale, rtol=0)


@settings(max_examples=50, deadline=None)
@given(y=hnp.arrays(np.float64, (2, 5), elements=st.floats(-20.0, 20.0)), p=gp_params)
def test_g_is_odd(y, p):
    """GP03 (2): g(-y) = -g(y), the property behind the stationary centroid."""
    np.testing.assert_allclose(gazi_passino_g(-y, p), -gazi_passino_g(y, p), rtol=0, atol=0)


def test_n2000_is_practical_and_block_independent():
    """N = 2000 (beyond the paper's 400) runs blocked; block size does not change the result."""
    rng = np.random.default_rng(7)
    x = rng.uniform(-100.0, 100.0, (2, 2000))
    p = GaziPassinoParams(a=0.01, b=0.2, c=4.0, **PURE)
    v1 = gazi_passino_velocity(x, p)
    v2 = gazi_passino_velocity(x, p, chunk_size=333)
    assert v1.shape == (2, 2000)
    np.testing.assert_allclose(v1, v2, rtol=1e-12, atol=1e-12)


# ------------------------------------------------------------------ GP03 claims

@settings(max_examples=50, deadline=None)
@given(x=positions, p=gp_params)
def test_velocities_sum_to_zero_centroid_stationary(x, p):
    """GP03: the centroid is stationary, sum_i x_i' = sum_{i != j} g(x_i - x_j) = 0 (g odd)."""
    v = gazi_passino_velocity(x, p)
    scale = 1.0 + np.abs(v).max()
    np.testing.assert_allclose(v.sum(axis=1), 0.0, atol=1e-11 * scale * x.shape[1])


def _pure_rollout(seed: int, n: int, p: GaziPassinoParams, steps: int, spread: float = 30.0):
    rng = np.random.default_rng(seed)
    x0 = rng.uniform(-spread, spread, (2, n))
    dt = 0.5 * euler_step_bound(p, n)
    return x0, rollout(gazi_passino_field(p), x0, dt, steps, record_every=100)


def test_rollout_centroid_invariant_and_agents_end_in_theorem_ball():
    """GP03 Theorem 1: every agent converges into B_eps(xbar), eps = (b/a) sqrt(c/2) e^{-1/2};
    the centroid xbar stays where it started (Euler keeps it: the velocities sum to zero)."""
    p = GaziPassinoParams(a=1.0, b=10.0, c=1.0, **PURE)
    eps = cohesion_bound(p)                                       # 4.289 m
    x0, r = _pure_rollout(seed=1, n=25, p=p, steps=3000)          # t = 6.9 s
    xbar0 = x0.mean(axis=1)
    drift = np.abs(r.positions.mean(axis=2) - xbar0).max()
    assert drift < 1e-12 * 30.0 * 25
    radius = np.hypot(*(r.positions - xbar0[None, :, None]).transpose(1, 0, 2)).max(axis=1)
    assert radius[0] > 5 * eps                                    # starts far outside the ball
    assert radius[-1] <= eps                                      # ends inside (1.12 m seen)
    assert radius[-1] <= (25 - 1) / 25 * eps                      # the (N-1)/N-sharpened form


@pytest.mark.slow
@pytest.mark.ci_slow  # a long rollout: CI's slow subset (default suite budget)
@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(2, 15), p=gp_params)
def test_theorem_ball_for_random_swarms(seed, n, p):
    """GP03 Theorem 1 for random parameters, sizes and initial spreads (up to 10 eps)."""
    eps = cohesion_bound(p)
    rng = np.random.default_rng(seed)
    x0 = rng.uniform(-10 * eps, 10 * eps, (2, n))
    dt = 0.5 * euler_step_bound(p, n)
    # GP03's contraction rate is a N; run 30 / (a N) s
    steps = math.ceil(30.0 / (p.a * n) / dt)
    r = rollout(gazi_passino_field(p), x0, dt, steps, record_every=steps)
    xbar = x0.mean(axis=1)
    assert np.hypot(*(r.final - xbar[:, None])).max() <= eps


def test_two_agents_settle_at_the_zero_of_g():
    """GP03 (2): two agents balance where a = b exp(-d^2/c), d = sqrt(c ln(b/a))."""
    p = GaziPassinoParams(a=1.0, b=10.0, c=1.0, **PURE)
    for d0 in (0.1, 4.0):
        x0 = np.array([[0.0, d0], [0.0, 0.0]])
        r = rollout(gazi_passino_field(p), x0, 0.5 * euler_step_bound(p, 2), 2000,
                    record_every=2000)
        d = float(np.hypot(*(r.final[:, 0] - r.final[:, 1])))
        assert d == pytest.approx(pair_spacing(p), abs=1e-9)


@settings(max_examples=25, deadline=None)
@given(x=positions, p=gp_params)
def test_euler_step_bound_dominates_jacobian_spectrum(x, p):
    """euler_step_bound: 2/dt bounds the spectral radius of the field's Jacobian (finite
    differences), so dt * |lambda| <= 2 for every mode."""
    n = x.shape[1]
    h = 1e-6
    flat = x.reshape(-1)
    jac = np.empty((2 * n, 2 * n))
    for k in range(2 * n):
        e = np.zeros_like(flat)
        e[k] = h
        jac[:, k] = (gazi_passino_velocity((flat + e).reshape(2, n), p)
                     - gazi_passino_velocity((flat - e).reshape(2, n), p)).reshape(-1) / (2 * h)
    rho = np.abs(np.linalg.eigvals(jac)).max()
    assert rho <= 2.0 / euler_step_bound(p, n) * (1 + 1e-6) + 1e-6


# ------------------------------------------------------------------ with the target term

def test_linear_target_term_moves_centroid_geometrically_to_target():
    """With v_t = -k_t (x_i - O) and no saturation, the pair terms still cancel, so Euler gives
    xbar_{k+1} - O = (1 - k_t dt)(xbar_k - O) exactly; and x_i - xbar obeys GP03's cohesion
    argument plus -k_t (x_i - xbar), so every agent ends within eps of O."""
    o = np.array([5.0, -3.0])
    p = GaziPassinoParams(a=1.0, b=10.0, c=1.0, max_speed=None,
                          target=TargetAttraction(target=(5.0, -3.0), gain=2.0, max_speed=None))
    rng = np.random.default_rng(3)
    x0 = rng.uniform(-30.0, 30.0, (2, 20)) + np.array([[40.0], [60.0]])
    dt = 0.5 * euler_step_bound(p, 20)
    r = rollout(gazi_passino_field(p), x0, dt, 4000, record_every=1)
    err = r.positions.mean(axis=2) - o                            # (T, 2)
    predicted = (1 - 2.0 * dt) ** r.steps[:, None] * (x0.mean(axis=1) - o)
    np.testing.assert_allclose(err, predicted, atol=1e-10 * np.abs(err[0]).max())
    assert np.hypot(*(r.final - o[:, None])).max() <= cohesion_bound(p)


@pytest.mark.slow
@pytest.mark.ci_slow  # a long rollout: CI's slow subset (default suite budget)
def test_saturated_swarm_aggregates_around_target():
    """With the saturated target term and v_max = 2 m/s (Table I), the swarm contracts
    (GP03 cohesion) and its centroid reaches O: at an unsaturated equilibrium
    sum_i v_i = -k_t N (xbar - O) = 0."""
    p = GaziPassinoParams(a=1.0, b=10.0, c=1.0, max_speed=2.0, target=TargetAttraction())
    rng = np.random.default_rng(4)
    x0 = rng.uniform(-5.0, 5.0, (2, 20)) + np.array([[10.0], [15.0]])
    dt = 0.5 * euler_step_bound(p, 20)
    r = rollout(gazi_passino_field(p), x0, dt, 8000)                         # 23 s
    step = np.hypot(*np.diff(r.positions, axis=0).transpose(1, 0, 2))         # per Euler step
    assert step.max() <= 2.0 * dt * (1 + 1e-9)
    d = mean_distance_to_target(r.positions)
    assert d[0] > 15.0 and d[-1] < 1.5
    assert np.hypot(*r.final.mean(axis=1)) < 1e-3
    assert np.hypot(*r.final).max() <= cohesion_bound(p)


@pytest.mark.ci_slow
@pytest.mark.slow
def test_saturated_swarm_from_paper_spawn_aggregates():
    """Section IV-A spawn (upper half-plane, 70-90 m from O), 40 agents, v_max = 2 m/s."""
    p = GaziPassinoParams(a=1.0, b=10.0, c=1.0)
    rng = np.random.default_rng(2)
    ang, rad = rng.uniform(0, np.pi, 40), rng.uniform(70.0, 90.0, 40)
    x0 = np.vstack([rad * np.cos(ang), rad * np.sin(ang)])
    dt = 0.5 * euler_step_bound(p, 40)
    r = rollout(gazi_passino_field(p), x0, dt, 80000, record_every=4000)   # 114 s
    d = mean_distance_to_target(r.positions)
    assert d[0] > 75.0 and d[-1] < 1.5
    assert np.hypot(*r.final.mean(axis=1)) < 1e-3


@settings(max_examples=50, deadline=None)
@given(x=positions, vmax=st.floats(0.05, 5.0))
def test_speed_never_exceeds_peak_speed(x, vmax):
    """Saturation at the common peak speed (section IV-C: consistent peak velocities)."""
    p = GaziPassinoParams(a=1.0, b=10.0, c=1.0, max_speed=vmax)
    v = gazi_passino_velocity(x, p)
    assert np.hypot(*v).max() <= vmax * (1 + 1e-12)


# ------------------------------------------------------------------ shared runner and metrics

def test_rollout_is_explicit_euler_with_recorded_frames():
    """rollout: x_{k+1} = x_k + dt v(x_k), frames at multiples of record_every plus the last."""
    def field(x):
        return -x                                                  # x' = -x
    x0 = np.array([[1.0, -2.0], [0.5, 3.0]])
    r = rollout(field, x0, 0.1, 7, record_every=3)
    np.testing.assert_array_equal(r.steps, [0, 3, 6, 7])
    np.testing.assert_allclose(r.times, [0.0, 0.3, 0.6, 0.7])
    np.testing.assert_allclose(r.positions, 0.9 ** r.steps[:, None, None] * x0, rtol=1e-14)
    assert r.positions.shape == (4, 2, 2)
    np.testing.assert_array_equal(x0, [[1.0, -2.0], [0.5, 3.0]])   # input untouched


def test_rollout_checks_field_output():
    with pytest.raises(ShapeError, match="velocity_fn output at step 0"):
        rollout(lambda x: x[:, :1], np.zeros((2, 3)), 0.1, 2)
    with pytest.raises(ValueRangeError, match="velocity_fn output at step 1"):
        rollout(lambda x: np.where(x > 0.05, np.nan, 1.0), np.zeros((2, 3)), 0.1, 3)
    with pytest.raises(ValueRangeError, match=r"^dt"):
        rollout(lambda x: x, np.zeros((2, 3)), 0.0, 3)
    with pytest.raises(ValueRangeError, match=r"^record_every"):
        rollout(lambda x: x, np.zeros((2, 3)), 0.1, 3, record_every=0)


@settings(max_examples=40, deadline=None)
@given(frames=st.integers(1, 3).flatmap(lambda t: st.integers(2, 15).flatmap(
    lambda n: hnp.arrays(np.float64, (t, 2, n),
                         elements=st.floats(-5.0, 5.0, allow_subnormal=False)))),
    r=st.floats(0.01, 3.0))
def test_metrics_match_brute_force(frames, r):
    """cKDTree metrics equal the O(N^2) definitions: mean ||x_i - O||, min_{i<j} d_ij and
    #{i<j : d_ij <= d_phi} (the complement of the safety condition d_ij > d_phi, (14))."""
    diff = frames[:, :, :, None] - frames[:, :, None, :]
    dist = np.hypot(diff[:, 0], diff[:, 1])
    iu = np.triu_indices(frames.shape[2], k=1)
    pair = dist[:, iu[0], iu[1]]
    np.testing.assert_allclose(min_pairwise_distance(frames), pair.min(axis=1), atol=1e-12)
    # cKDTree compares squared distances: allow rounding for pairs within 1e-9 m of d_phi
    count = collision_count(frames, r)
    assert np.all((pair < r - 1e-9).sum(axis=1) <= count)
    assert np.all(count <= (pair <= r + 1e-9).sum(axis=1))
    np.testing.assert_allclose(mean_distance_to_target(frames, (1.0, -1.0)),
                               np.hypot(frames[:, 0] - 1.0, frames[:, 1] + 1.0).mean(axis=1))
    # a single (2, N) frame gives scalars
    assert isinstance(collision_count(frames[0], r), int)
    assert isinstance(min_pairwise_distance(frames[0]), float)


def test_saturate_speed_keeps_direction():
    v = np.array([[3.0, 0.1, 0.0], [4.0, 0.0, 0.0]])
    s = saturate_speed(v, 1.0)
    np.testing.assert_allclose(s, [[0.6, 0.1, 0.0], [0.8, 0.0, 0.0]])
