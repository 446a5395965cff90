"""Tests of the Leccese et al. baseline (ref. [14]).

L13 = A. Leccese et al., ICRA 2013. Implemented description (see docs/baselines-potential.md):
f(d) = (a + b) exp(-d^2/c) - a along (x_i - x_j)/d for neighbours with d <= R, 1/d weights
normalized to sum to one, plus the target term, saturated at v_max (actuator saturation);
a = 3, b = 20, c = 55 as in the seed paper's reimplementation.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from robotarium_agg.baselines.leccese import (
    LecceseParams,
    equilibrium_spacing,
    leccese_f,
    leccese_field,
    leccese_velocity,
)
from robotarium_agg.baselines.single_integrator import (
    TargetAttraction,
    collision_count,
    mean_distance_to_target,
    rollout,
)
from robotarium_agg.core.errors import ShapeError, ValueRangeError

A, B, C = 3.0, 20.0, 55.0
D_STAR = math.sqrt(C * math.log((A + B) / A))                 # 10.584 m

positions = st.integers(1, 25).flatmap(
    lambda n: hnp.arrays(np.float64, (2, n), elements=st.floats(-60.0, 60.0)))


def naive_velocity(x, p, obstacle_points=None, agents=None):
    """Pair-by-pair evaluation of the documented law, the reference for the cKDTree version
    (for the listed ``agents`` only, all agents by default)."""
    n = x.shape[1]
    u = np.zeros_like(x)
    agents = range(n) if agents is None else agents

    def f(d):
        return (p.a + p.b) * math.exp(-d * d / p.c) - p.a

    for i in agents:
        num, den = np.zeros(2), 0.0
        for j in range(n):
            y = x[:, i] - x[:, j]
            d = math.hypot(*y)
            if j != i and 1e-12 < d <= p.radius:
                num += (1 / d) * f(d) * y / d
                den += 1 / d
        if den > 0:
            u[:, i] += num / den
        if obstacle_points is not None:
            num, den = np.zeros(2), 0.0
            for q in obstacle_points[i]:
                y = x[:, i] - q
                d = math.hypot(*y)
                if np.isfinite(d) and 1e-12 < d <= p.radius:
                    num += (1 / d) * max(f(d), 0.0) * y / d
                    den += 1 / d
            if den > 0:
                u[:, i] += num / den
        if p.target is not None:
            t = -p.target.gain * (x[:, i] - np.asarray(p.target.target))
            s = math.hypot(*t)
            if p.target.max_speed is not None and s > p.target.max_speed:
                t *= p.target.max_speed / s
            u[:, i] += t
    u = u[:, list(agents)]
    if p.max_speed is not None:
        s = np.hypot(*u)
        over = s > p.max_speed
        u[:, over] *= p.max_speed / s[over]
    return u


# ------------------------------------------------------------------ validation

@pytest.mark.parametrize("name", ["radius", "a", "b", "c", "max_speed"])
@pytest.mark.parametrize("bad", [0.0, -1.0, float("inf")])
def test_nonpositive_parameters_raise_naming_the_argument(name, bad):
    kw = {"radius": 20.0, name: bad}
    with pytest.raises(ValueRangeError, match=rf"^{name}: expected a finite number > 0, got"):
        LecceseParams(**kw)


def test_radius_is_required_and_defaults_are_the_seed_reimplementation():
    with pytest.raises(TypeError):
        LecceseParams()  # type: ignore[call-arg]
    p = LecceseParams(radius=20.0)
    assert (p.a, p.b, p.c, p.max_speed) == (3.0, 20.0, 55.0, 2.0)


def test_obstacle_points_shape_is_checked():
    p = LecceseParams(radius=20.0)
    x = np.zeros((2, 3))
    with pytest.raises(ShapeError, match=r"^obstacle_points"):
        leccese_velocity(x, p, obstacle_points=np.zeros((2, 1, 2)))
    with pytest.raises(ShapeError, match="one entry per agent"):
        leccese_velocity(x, p, obstacle_points=[np.zeros((1, 2))])
    with pytest.raises(ShapeError, match=r"^obstacle_points\[1\]"):
        leccese_velocity(x, p, obstacle_points=[np.zeros((1, 2)), np.zeros((1, 3)), []])


# ------------------------------------------------------------------ f and reference values

def test_f_reference_values_and_zero_crossing():
    """f(0) = b, f -> -a, f(d*) = 0 at d* = sqrt(c ln((a+b)/a)) = 10.584 m for (3, 20, 55);
    repulsive (f > 0) below d*, attractive (f < 0) above."""
    p = LecceseParams(radius=20.0)
    assert equilibrium_spacing(p) == pytest.approx(D_STAR)
    assert D_STAR == pytest.approx(10.58435194, abs=1e-8)
    f = leccese_f(np.array([0.0, D_STAR, 0.5 * D_STAR, 2.0 * D_STAR, 1e3]), p)
    assert f[0] == pytest.approx(B)
    assert abs(f[1]) < 1e-12
    assert f[2] > 0 > f[3]
    assert f[4] == pytest.approx(-A)


@settings(max_examples=60, deadline=None)
@given(x=positions, radius=st.floats(1.0, 40.0), target=st.booleans(),
       vmax=st.none() | st.floats(0.1, 5.0))
def test_vectorized_field_matches_pairwise_reference(x, radius, target, vmax):
    """The cKDTree/bincount field equals the documented law evaluated pair by pair."""
    p = LecceseParams(radius=radius, max_speed=vmax,
                      target=TargetAttraction(gain=0.3) if target else None)
    np.testing.assert_allclose(leccese_velocity(x, p), naive_velocity(x, p),
                               rtol=1e-9, atol=1e-9)


def test_weights_are_normalized_inverse_distances():
    """An agent between a neighbour at 2 m (repelling) and one at 15 m (attracting): the
    contributions average with weights (1/2, 1/15)/(1/2 + 1/15)."""
    p = LecceseParams(radius=20.0, max_speed=None, target=None)
    x = np.array([[0.0, -2.0, 15.0], [0.0, 0.0, 0.0]])
    w1, w2 = (1 / 2) / (1 / 2 + 1 / 15), (1 / 15) / (1 / 2 + 1 / 15)
    f2, f15 = leccese_f(np.array([2.0, 15.0]), p)
    v = leccese_velocity(x, p)
    assert v[0, 0] == pytest.approx(w1 * f2 * (+1.0) + w2 * f15 * (-1.0))
    assert v[1, 0] == pytest.approx(0.0)


# ------------------------------------------------------------------ claims

@pytest.mark.parametrize("d0", [
    1.0, 19.9,
    # the middle distances: CI's slow subset (default suite budget)
    *(pytest.param(d, marks=[pytest.mark.slow, pytest.mark.ci_slow]) for d in (5.0, 15.0))])
def test_two_agents_converge_to_zero_crossing(d0):
    """f(d*) = 0 with f' < 0 there: d* is the (stable) equilibrium spacing of two agents.
    From both sides (repulsion below, attraction above), with saturation on, no target term."""
    p = LecceseParams(radius=20.0, target=None)
    x0 = np.array([[0.0, d0], [0.0, 0.0]])
    r = rollout(leccese_field(p), x0, 0.01, 3000, record_every=3000)      # 30 s
    d = float(np.hypot(*(r.final[:, 1] - r.final[:, 0])))
    assert d == pytest.approx(D_STAR, abs=1e-8)


@settings(max_examples=80, deadline=None)
@given(x=positions, radius=st.floats(1.0, 40.0), vmax=st.floats(0.05, 5.0),
       target=st.booleans())
def test_speed_never_exceeds_saturation(x, radius, vmax, target):
    """Actuator saturation (L13): ||v_i|| <= v_max for every configuration."""
    p = LecceseParams(radius=radius, max_speed=vmax, target=TargetAttraction() if target else None)
    assert np.hypot(*leccese_velocity(x, p)).max() <= vmax * (1 + 1e-12)


def test_no_interaction_beyond_radius():
    """Metric neighbourhood (L13, 'local interaction'): at d > R an agent feels nothing,
    at d <= R it does (f(R) < 0 for R = 20 m > d*, so it is pulled in)."""
    p = LecceseParams(radius=20.0, target=None)
    outside = leccese_velocity(np.array([[0.0, 20.0 * (1 + 1e-9)], [0.0, 0.0]]), p)
    np.testing.assert_array_equal(outside, 0.0)
    inside = leccese_velocity(np.array([[0.0, 20.0 * (1 - 1e-9)], [0.0, 0.0]]), p)
    assert inside[0, 0] > 0 and inside[0, 1] < 0                 # attracted towards each other


@settings(max_examples=50, deadline=None)
@given(x=positions, radius=st.floats(1.0, 30.0), angle=st.floats(0.0, 2 * math.pi))
def test_agent_beyond_everyones_radius_changes_nothing(x, radius, angle):
    """Adding an agent farther than R from every agent leaves all velocities unchanged, and it
    feels no interaction itself."""
    p = LecceseParams(radius=radius, target=None)
    far = np.array([[math.cos(angle)], [math.sin(angle)]]) * (60.0 * math.sqrt(2) + radius + 1.0)
    v = leccese_velocity(x, p)
    v_with = leccese_velocity(np.hstack([x, far]), p)
    np.testing.assert_allclose(v_with[:, :-1], v, rtol=1e-12, atol=1e-12)  # pair order differs
    np.testing.assert_array_equal(v_with[:, -1], 0.0)


def test_swarm_aggregates_with_target_term():
    """With the target term, 40 agents spawned 70-90 m from O on the upper half-plane (the
    paper's section IV-A set-up) aggregate around O: mean distance 80.4 m -> about 7.1 m,
    centroid within 0.1 m of O, motion settled. The bounded repulsion (f(0) = b) kept every
    pair beyond d_phi = 0.5 m (Table I) here (2.05 m seen); that is not a guarantee of L13's
    averaged law: the aggregate's size hardly grows with N, see docs/baselines-potential.md."""
    p = LecceseParams(radius=25.0)
    rng = np.random.default_rng(2)
    ang, rad = rng.uniform(0, np.pi, 40), rng.uniform(70.0, 90.0, 40)
    x0 = np.vstack([rad * np.cos(ang), rad * np.sin(ang)])
    r = rollout(leccese_field(p), x0, 0.05, 2000, record_every=100)         # 100 s
    d = mean_distance_to_target(r.positions)
    assert d[0] > 75.0 and d[-1] < 0.15 * d[0]
    assert np.all(np.diff(d) < 1e-3)                              # never moves away on average
    assert np.hypot(*r.final.mean(axis=1)) < 0.1
    assert np.hypot(*leccese_velocity(r.final, p)).max() < 0.1
    assert np.all(collision_count(r.positions, 0.5) == 0)


@pytest.mark.slow
def test_paper_scale_swarm_aggregates():
    """Fig. 7 scale (section IV-C): 400 agents spawned 70-90 m from O aggregate around O at
    the common peak speed (2 m/s, Table I): mean distance 79.5 m -> about 7.1 m."""
    p = LecceseParams(radius=25.0)
    rng = np.random.default_rng(5)
    ang, rad = rng.uniform(0, np.pi, 400), rng.uniform(70.0, 90.0, 400)
    x0 = np.vstack([rad * np.cos(ang), rad * np.sin(ang)])
    r = rollout(leccese_field(p), x0, 0.05, 2000)                           # 100 s
    d = mean_distance_to_target(r.positions)
    assert d[0] > 75.0 and d[-1] < 0.15 * d[0]
    assert abs(d[-1] - d[-201]) < 0.01 * d[-1]                    # settled over the last 10 s
    assert np.hypot(*r.final.mean(axis=1)) < 0.1
    step = np.hypot(*np.diff(r.positions, axis=0).transpose(1, 0, 2))
    assert step.max() <= 2.0 * 0.05 * (1 + 1e-9)


def test_n2000_neighbour_query_matches_reference_sample():
    """N = 2000 through cKDTree: 25 sampled agents' velocities equal the pairwise reference
    over all 2000 agents."""
    rng = np.random.default_rng(11)
    x = rng.uniform(-150.0, 150.0, (2, 2000))
    p = LecceseParams(radius=15.0, max_speed=None, target=None)   # unsaturated: sharper check
    v = leccese_velocity(x, p)
    sample = rng.choice(2000, size=25, replace=False)
    np.testing.assert_allclose(v[:, sample], naive_velocity(x, p, agents=sample),
                               rtol=1e-9, atol=1e-9)
    assert v.shape == (2, 2000) and np.count_nonzero(np.hypot(*v)) > 1000


# ------------------------------------------------------------------ obstacles

@pytest.mark.slow
@pytest.mark.ci_slow  # a long rollout: CI's slow subset (default suite budget)
def test_obstacle_stand_off_balances_the_target_pull():
    """A point obstacle between an agent and O: the agent stops where the repulsive f equals
    the saturated target pull v_t = 2 m/s, i.e. at d = sqrt(c ln((a+b)/(a+v_t))) = 9.16 m."""
    p = LecceseParams(radius=20.0)
    obstacle = np.array([[[0.0, 20.0]]])                            # (N=1, K=1, 2)
    r = rollout(leccese_field(p, obstacles=lambda x: obstacle), np.array([[0.0], [45.0]]),
                0.01, 6000, record_every=6000)
    d_eq = math.sqrt(C * math.log((A + B) / (A + 2.0)))
    assert d_eq == pytest.approx(9.1615, abs=1e-4)
    assert float(r.final[1, 0]) - 20.0 == pytest.approx(d_eq, abs=1e-6)


def test_obstacles_never_attract_and_respect_radius():
    """Obstacles use the repulsive branch max(f, 0) only, within the same radius R."""
    p = LecceseParams(radius=20.0, target=None)
    x = np.zeros((2, 1))
    for d, expect_push in [(5.0, True), (15.0, False), (25.0, False)]:   # d* = 10.58 m
        v = leccese_velocity(x, p, obstacle_points=np.array([[[d, 0.0]]]))
        assert (v[0, 0] < 0) == expect_push and v[0, 0] <= 0.0
        assert v[1, 0] == 0.0


def test_obstacle_list_input_equals_padded_array():
    """Ragged per-agent lists and a NaN-padded (N, K, 2) array mean the same."""
    p = LecceseParams(radius=20.0, max_speed=None)
    x = np.array([[0.0, 10.0, -5.0], [0.0, 0.0, 7.0]])
    pts = [np.array([[1.0, 1.0], [-3.0, 0.5]]), np.array([[12.0, -2.0]]), np.empty((0, 2))]
    arr = np.full((3, 2, 2), np.nan)
    arr[0] = pts[0]
    arr[1, 0] = pts[1][0]
    v_list = leccese_velocity(x, p, obstacle_points=pts)
    v_arr = leccese_velocity(x, p, obstacle_points=arr)
    np.testing.assert_allclose(v_list, v_arr, rtol=0, atol=0)
    np.testing.assert_allclose(v_list, naive_velocity(x, p, arr), rtol=1e-12, atol=1e-12)
