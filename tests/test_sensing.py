"""Sign-only sensing (sections II-A, II-D, II-E; Figs. 1-3).

An agent measures sgn(theta_dot_i), whether something is in its FoV cone C_i (d_ij <= d_c and
|delta_ij| <= delta_c), sgn(delta_ij) of the *closest* agent or virtual agent in the cone, and
whether it is inside the target ring R_th.  Hand-built geometries check the figures; property
tests check invariances and the agreement of the two search methods.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from robotarium_agg.core.errors import MeasurementError, OptionError, ShapeError, ValueRangeError
from robotarium_agg.core.gains import TABLE_I_SIMULATION
from robotarium_agg.core.obstacles import Circle, ObstacleSet, Polyline, Segment
from robotarium_agg.core.sensing import (
    SensorModel,
    SignMeasurements,
    prepare,
    sense,
    sense_active,
    sense_detailed,
    sense_prepared,
    sgn,
)
from robotarium_agg.sim.world import integrate_unicycle

G = TABLE_I_SIMULATION  # d_c = 2.5 m, delta_c = 85 deg, R_th = 5 m
MODEL = SensorModel.from_gains(G)
FIELDS = ("sgn_theta_dot", "in_fov", "sgn_delta", "inside_target")


def poses(*rows):
    """(3, N) pose array from (x, y, alpha) triples."""
    return np.array(rows, dtype=float).T


def wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


def assert_same_measurements(a: SignMeasurements, b: SignMeasurements, mask=None):
    for f in FIELDS:
        x, y = getattr(a, f), getattr(b, f)
        if mask is not None:
            x, y = x[mask], y[mask]
        np.testing.assert_array_equal(x, y, err_msg=f)


# ------------------------------------------------------------------------------------------
# sgn and sgn(theta_dot)
# ------------------------------------------------------------------------------------------


def test_sgn_of_zero_is_plus_one():
    """Section II-D: sgn(x) is 1 for x >= 0 and -1 otherwise (so sgn(0) = +1, also for -0.0)."""
    out = sgn(np.array([0.0, -0.0, 1e-300, -1e-300, 3.0, -3.0]))
    np.testing.assert_array_equal(out, [1, 1, 1, -1, 1, -1])
    assert out.dtype == np.int8


@settings(max_examples=200, deadline=None)
@given(
    r=st.floats(0.5, 10.0),
    phi=st.floats(-math.pi, math.pi),
    alpha=st.floats(-math.pi, math.pi),
    v=st.floats(0.1, 2.0),
    u=st.floats(-3.0, 3.0),
    ox=st.floats(-3.0, 3.0),
    oy=st.floats(-3.0, 3.0),
)
def test_sgn_theta_dot_matches_finite_difference(r, phi, alpha, v, u, ox, oy):
    """Eq. (1): R theta_dot = v sin(alpha - theta).  For v > 0 the measured sgn(theta_dot) is the
    sign of the bearing rate of a moving agent, by finite difference over an exact arc step."""
    assume(abs(math.sin(alpha - phi)) > 0.05)
    p0 = poses((ox + r * math.cos(phi), oy + r * math.sin(phi), alpha))
    model = SensorModel(d_c=1.0, delta_c=1.0, R_th=0.1, target=(ox, oy))
    m = sense(p0, model)
    h = 1e-7
    p1 = integrate_unicycle(p0, np.array([v]), np.array([u]), h)
    th0 = math.atan2(p0[1, 0] - oy, p0[0, 0] - ox)
    th1 = math.atan2(p1[1, 0] - oy, p1[0, 0] - ox)
    rate = wrap(th1 - th0) / h
    assert rate != 0.0
    assert m.sgn_theta_dot[0] == (1 if rate > 0 else -1)
    assert rate == pytest.approx(v * math.sin(alpha - phi) / r, rel=1e-3)


def test_sgn_theta_dot_hand_values():
    """Agent at (5, 0) (theta = 0): heading +y circles counter-clockwise (theta_dot > 0), heading
    -y clockwise; heading straight at O gives sin(pi) ~ 0: the paper's sgn takes +1 at 0."""
    p = poses((5, 0, math.pi / 2), (5, 0, -math.pi / 2), (0, 5, 0.0), (0, 5, math.pi))
    m = sense(p, MODEL)
    # (0,5): theta = pi/2; heading +x gives sin(-pi/2) < 0, heading -x sin(pi/2) > 0
    np.testing.assert_array_equal(m.sgn_theta_dot, [1, -1, -1, 1])
    at_zero = sense(poses((5, 0, 0.0)), MODEL)  # alpha - theta = 0: sin = 0 -> +1
    assert at_zero.sgn_theta_dot[0] == 1


def test_agent_exactly_at_o():
    """An agent at O has theta = atan2(0, 0) = 0 and is inside the target ring (section II-E)."""
    d = sense_detailed(poses((0, 0, 1.0), (0, 0, -1.0)), SensorModel(d_c=1, delta_c=1, R_th=0.5))
    np.testing.assert_array_equal(d.theta, [0.0, 0.0])
    np.testing.assert_array_equal(d.R, [0.0, 0.0])
    np.testing.assert_array_equal(d.measurements.sgn_theta_dot, [1, -1])  # sgn(sin(alpha))
    np.testing.assert_array_equal(d.measurements.inside_target, [True, True])


def test_inside_target_ring_is_inclusive():
    """Section II-E: inside means R_i <= R_th (an agent on the ring is inside)."""
    m = sense(poses((5, 0, 0), (-5, 0, 0), (5 + 1e-12, 0, 0), (0, -4.99, 0)), MODEL)
    np.testing.assert_array_equal(m.inside_target, [True, True, False, True])


# ------------------------------------------------------------------------------------------
# Figures 2 and 3
# ------------------------------------------------------------------------------------------


def test_fig2_geometry():
    """Fig. 2: j in C_i is detected by i; i (behind j) is not detected by j; k detects neither
    and is detected by neither (k within range of i but outside both cones)."""
    i, j, k = 0, 1, 2
    p = poses((0.0, 0.0, 0.0),           # i heading +x
              (1.5, 0.5, 0.0),           # j ahead-left of i, heading +x
              (-0.5, -2.0, -math.pi / 2))  # k behind-right of i, heading away
    d = sense_detailed(p, MODEL)
    m = d.measurements
    assert m.in_fov[i] and d.nearest[i] == j
    assert d.distance[i] == pytest.approx(math.hypot(1.5, 0.5))
    assert d.bearing[i] == pytest.approx(math.atan2(0.5, 1.5))
    assert not m.in_fov[j] and d.nearest[j] == -1
    assert not m.in_fov[k] and d.nearest[k] == -1
    assert math.hypot(0.5, 2.0) < G.d_c  # k is in range of i: only the cone angle hides it
    np.testing.assert_array_equal(m.sgn_delta, [1, 0, 0])


@pytest.mark.parametrize("alpha_i", [0.0, 1.0, -2.5, math.pi])
@pytest.mark.parametrize("sgn_td_agent", ["cw", "ccw"])
def test_fig3_left_neighbour_turns_right(alpha_i, sgn_td_agent):
    """Fig. 3 / eq. (6): a neighbour on the left gives sgn(delta) = +1, so u = beta sgn(theta_dot)
    - k sgn(delta) < 0 (k > beta): the agent turns right, away, and the bearing grows."""
    from robotarium_agg.core.controller import engaged_turn_rate

    # agent i 20 m from O, circling it counter-clockwise (theta_dot > 0) or clockwise;
    # j 1 m away, 40 deg to the left of i's heading
    side = 1.0 if sgn_td_agent == "ccw" else -1.0
    xi = np.array([20.0 * math.cos(alpha_i - side * math.pi / 2),
                   20.0 * math.sin(alpha_i - side * math.pi / 2)])
    b = math.radians(40)
    xj = xi + np.array([math.cos(alpha_i + b), math.sin(alpha_i + b)])
    p = poses((xi[0], xi[1], alpha_i), (xj[0], xj[1], alpha_i + math.pi))
    d = sense_detailed(p, MODEL)
    m = d.measurements
    assert m.sgn_theta_dot[0] == side
    assert m.in_fov[0] and m.sgn_delta[0] == 1
    u = engaged_turn_rate(m.sgn_theta_dot, m.sgn_delta, G.beta, G.k)[0]
    assert u == pytest.approx(G.beta * m.sgn_theta_dot[0] - G.k)
    assert u < 0
    p1 = p.copy()
    p1[:, :1] = integrate_unicycle(p[:, :1], np.array([1.0]), np.array([u]), 0.01)
    assert abs(sense_detailed(p1, MODEL).bearing[0]) > abs(d.bearing[0])


def test_right_neighbour_gives_minus_one():
    """A neighbour on the right (clockwise of the heading) has delta < 0: sgn(delta) = -1."""
    m = sense(poses((0, 0, math.pi / 2), (0.5, 1.0, 0.0)), MODEL)
    assert m.in_fov[0] and m.sgn_delta[0] == -1


def test_dead_ahead_neighbour_is_plus_one():
    """delta = 0 exactly (dead ahead): sgn(0) = +1, so the agent turns right (section II-D)."""
    m = sense(poses((0, 0, 0), (1, 0, 0)), MODEL)
    assert m.sgn_delta[0] == 1


# ------------------------------------------------------------------------------------------
# Nearest in the cone, edges, coincident agents
# ------------------------------------------------------------------------------------------


def test_nearest_in_cone_is_chosen():
    """Section III-B: j = argmin_{rho in C_i} d_i rho.  A nearer agent outside the cone (behind)
    is ignored; of two agents inside, the nearer one (here on the right) decides sgn(delta)."""
    p = poses((0, 0, 0),
              (-0.3, 0.0, 0),  # nearest overall, behind: outside the cone
              (1.0, -0.5, 0),  # inside, right, d = 1.118
              (0.5, 1.5, 0))   # inside, left, d = 1.58
    d = sense_detailed(p, MODEL)
    assert d.nearest[0] == 2
    assert d.distance[0] == pytest.approx(math.hypot(1.0, 0.5))
    assert d.measurements.sgn_delta[0] == -1


def test_nearer_agent_beyond_range_or_angle_ignored():
    """An agent just outside the cone angle (86 deg) but nearer than one inside is ignored."""
    b = math.radians(86)
    p = poses((0, 0, 0), (0.2 * math.cos(b), 0.2 * math.sin(b), 0), (2.0, -0.1, 0))
    d = sense_detailed(p, MODEL)
    assert d.nearest[0] == 2 and d.measurements.sgn_delta[0] == -1


@pytest.mark.parametrize("alpha", [0.0, 0.7, -2.0, math.pi])
@pytest.mark.parametrize("side", [1.0, -1.0])
def test_cone_edges_inclusive(alpha, side):
    """Section II-A: j is detected iff d_ij <= d_c and |delta_ij| <= delta_c, both inclusive.
    At exactly d_c dead ahead and exactly delta_c (0.5 m away) it counts; 1e-9 beyond, not."""
    dc, delta = G.d_c, G.delta_c

    def seen(r, b):
        p = poses((1.0, 2.0, alpha), (1.0 + r * math.cos(alpha + b), 2.0 + r * math.sin(alpha + b), 0))
        return bool(sense(p, MODEL, method="pairs").in_fov[0])

    assert seen(dc - 1e-9, 0.0)
    assert seen(0.5, side * delta)
    assert not seen(dc + 1e-9, 0.0)
    assert not seen(0.5, side * (delta + 1e-9))
    assert not seen(dc + 1e-9, side * delta)


def test_range_edge_exact():
    """d_ij == d_c exactly (an axis-aligned placement, no rounding): detected (inclusive)."""
    d = sense_detailed(poses((0.0, 0.0, 0.0), (2.5, 0.0, 0.0)), MODEL)
    assert d.distance[0] == 2.5 and d.measurements.in_fov[0]
    m = sense(poses((0.0, 0.0, math.pi / 2), (0.0, 2.5000000000000004, 0)), MODEL)
    assert not m.in_fov[0]  # one ulp beyond d_c


def test_coincident_agents_see_each_other():
    """Two agents at the same point: d = 0, delta taken as 0, so both are engaged with sgn +1."""
    d = sense_detailed(poses((1, 1, 0.3), (1, 1, -2.0)), MODEL)
    np.testing.assert_array_equal(d.measurements.in_fov, [True, True])
    np.testing.assert_array_equal(d.measurements.sgn_delta, [1, 1])
    np.testing.assert_array_equal(d.distance, [0.0, 0.0])
    np.testing.assert_array_equal(d.nearest, [1, 0])


def test_distance_tie_goes_to_lowest_index():
    """Two neighbours at exactly the same distance: the lower index is chosen (documented rule)."""
    p = poses((0, 0, 0), (1, 1, 0), (1, -1, 0))
    for method in ("pairs", "kdtree"):
        d = sense_detailed(p, MODEL, method=method)
        assert d.nearest[0] == 1 and d.measurements.sgn_delta[0] == 1


def test_single_and_no_agent():
    """One agent sees nothing; zero agents give empty measurements."""
    m = sense(poses((3, 4, 0)), MODEL)
    assert m.n == 1 and not m.in_fov[0] and m.sgn_delta[0] == 0
    m0 = sense(np.zeros((3, 0)), MODEL)
    assert m0.n == 0


# ------------------------------------------------------------------------------------------
# Obstacles as virtual agents
# ------------------------------------------------------------------------------------------


def test_virtual_agent_closer_than_agents_is_chosen():
    """Section II-D: a wall ahead at 1 m (virtual agent at (1, 0)) is closer than agent j at 2 m."""
    wall = ObstacleSet([Segment((1.0, -1.0), (1.0, 3.0))])
    p = poses((0, 0, 0), (1.9, -0.5, 0))
    d = sense_detailed(p, MODEL, wall)
    assert d.nearest_obstacle[0] == 0 and d.nearest[0] == -1
    assert d.distance[0] == pytest.approx(1.0)
    assert d.measurements.sgn_delta[0] == 1  # dead ahead: sgn(0) = +1
    assert d.obstacle_distance[0] == pytest.approx(1.0)


def test_virtual_agent_on_the_left_turns_right():
    """A wall to the front-left: its virtual agent has delta > 0, so sgn(delta) = +1 (Fig. 3)."""
    wall = ObstacleSet([Segment((-5.0, 1.0), (5.0, 1.0))])  # y = 1, agent heading 45 deg
    d = sense_detailed(poses((0, 0, math.pi / 4)), MODEL, wall)
    assert d.measurements.in_fov[0]
    assert d.bearing[0] == pytest.approx(math.pi / 4)  # foot at (0, 1): 90 - 45 deg
    assert d.measurements.sgn_delta[0] == 1


def test_virtual_agent_outside_cone_is_ignored():
    """A wall behind the agent (closer than j) is outside C_i: j decides."""
    wall = ObstacleSet([Segment((-0.5, -1.0), (-0.5, 1.0))])
    p = poses((0, 0, 0), (2.0, -0.5, 0))
    d = sense_detailed(p, MODEL, wall)
    assert d.nearest[0] == 1 and d.nearest_obstacle[0] == -1
    assert d.measurements.sgn_delta[0] == -1
    assert d.obstacle_distance[0] == pytest.approx(0.5)  # ground truth still knows the wall


def test_virtual_agent_beyond_range_is_ignored():
    """A circle whose nearest point is beyond d_c is not in the FoV."""
    obs = ObstacleSet([Circle(np.array([4.0, 0.0]), 1.0)])  # nearest point 3 m > 2.5 m
    assert not sense(poses((0, 0, 0)), MODEL, obs).in_fov[0]
    assert sense(poses((0.6, 0, 0)), MODEL, obs).in_fov[0]  # 2.4 m


def test_agent_and_virtual_agent_tie_goes_to_agent():
    """Equal distance to an agent and a virtual agent: the agent is chosen (documented rule)."""
    wall = ObstacleSet([Segment((1.0, 0.5), (1.0, 3.0))])  # nearest point (1, 0.5): left
    p = poses((0, 0, 0), (1.0, -0.5, 0))  # same distance, on the right
    d = sense_detailed(p, MODEL, wall)
    assert d.nearest[0] == 1 and d.measurements.sgn_delta[0] == -1


# ------------------------------------------------------------------------------------------
# A brute-force reference, and the robustness of each agent's measurement
# ------------------------------------------------------------------------------------------


def _candidates(p, i, obstacles):
    """(distance, bearing, kind, index) of every other agent and virtual agent seen from i."""
    out = []
    x, y, a = p[:, i]
    for j in range(p.shape[1]):
        if j == i:
            continue
        dx, dy = p[0, j] - x, p[1, j] - y
        d = math.hypot(dx, dy)
        out.append((d, 0.0 if d == 0 else wrap(math.atan2(dy, dx) - a), 0, j))
    if obstacles is not None and len(obstacles):
        q, od = obstacles.virtual_agents(p[:2, i:i + 1])
        for m in range(len(obstacles)):
            d = float(od[0, m])
            b = 0.0 if d == 0 else wrap(math.atan2(q[1, 0, m] - y, q[0, 0, m] - x) - a)
            out.append((d, b, 1, m))
    return out


def reference_sense(p, d_c, delta_c, r_th, target, obstacles=None, eps=1e-7):
    """Loop-per-agent reference of sections II-D/II-E, plus a mask of agents whose measurement
    is at least ``eps`` away from every decision boundary (range, cone edge, sgn flips, ties)."""
    n = p.shape[1]
    out = {f: np.zeros(n, dtype=np.int8 if f.startswith("sgn") else bool) for f in FIELDS}
    robust = np.ones(n, dtype=bool)
    for i in range(n):
        x, y, a = p[:, i]
        rx, ry = x - target[0], y - target[1]
        R, th = math.hypot(rx, ry), math.atan2(ry, rx)
        s = math.sin(a - th)
        out["sgn_theta_dot"][i] = 1 if s >= 0 else -1
        out["inside_target"][i] = R <= r_th
        if abs(s) < eps or abs(R - r_th) < eps or R < eps:
            robust[i] = False
        cands = _candidates(p, i, obstacles)
        # an agent (almost) at a circle's centre: the closest boundary point's direction is
        # ill-conditioned, so a rigid motion's rounding may move it anywhere on the circle
        for o in (obstacles.obstacles if obstacles is not None else ()):
            if isinstance(o, Circle) and math.hypot(x - o.center[0], y - o.center[1]) < eps:
                robust[i] = False
        inside = []
        for d, b, kind, idx in cands:
            if 0 < d < eps or abs(d - d_c) < eps or abs(abs(b) - delta_c) < eps:
                robust[i] = False
            if d <= d_c and abs(b) <= delta_c + 1e-12:
                inside.append((d, kind, idx, b))
        inside.sort()
        out["in_fov"][i] = bool(inside)
        if inside:
            d0, _, _, b0 = inside[0]
            out["sgn_delta"][i] = 1 if b0 >= 0 else -1
            if d0 > 0 and abs(b0) < eps:
                robust[i] = False
            if len(inside) > 1 and inside[1][0] - d0 < eps:
                robust[i] = False
    return out, robust


# ------------------------------------------------------------------------------------------
# Scene strategies
# ------------------------------------------------------------------------------------------

coord = st.floats(-4.0, 4.0, allow_nan=False)
angle = st.floats(-math.pi, math.pi, allow_nan=False)


@st.composite
def sensor_models(draw):
    return SensorModel(d_c=draw(st.floats(0.5, 3.0)), delta_c=draw(st.floats(0.2, math.pi)),
                       R_th=draw(st.floats(0.2, 4.0)), target=(draw(coord), draw(coord)))


@st.composite
def obstacle_sets(draw):
    obs = []
    for _ in range(draw(st.integers(0, 2))):
        if draw(st.booleans()):
            obs.append(Circle(np.array([draw(coord), draw(coord)]), draw(st.floats(0.1, 1.5))))
        else:
            k = draw(st.integers(2, 4))
            pts = np.array([[draw(coord), draw(coord)] for _ in range(k)])
            obs.append(Polyline(pts, closed=k >= 3 and draw(st.booleans())))
    return ObstacleSet(obs)


@st.composite
def scenes(draw, max_n=12):
    n = draw(st.integers(1, max_n))
    xy = [(draw(coord), draw(coord), draw(angle)) for _ in range(n)]
    return np.array(xy, dtype=float).T


def _transform_obstacles(obs, rot, t):
    out = []
    for o in obs:
        if isinstance(o, Circle):
            out.append(Circle(rot @ o.center + t, o.radius))
        else:
            out.append(Polyline(o.points @ rot.T + t, closed=o.closed))
    return ObstacleSet(out)


# ------------------------------------------------------------------------------------------
# Property tests
# ------------------------------------------------------------------------------------------


@settings(max_examples=150, deadline=None)
@given(p=scenes(), model=sensor_models(), obs=obstacle_sets(), phi=angle,
       tx=st.floats(-50, 50), ty=st.floats(-50, 50))
def test_invariant_under_rigid_motion(p, model, obs, phi, tx, ty):
    """Sections II-D/E: every measurement is relative (to the heading, to O, to neighbours), so
    rotating and translating the whole scene -- agents, obstacles AND the target O together --
    leaves all four fields unchanged (compared on agents not within 1e-7 of a decision edge)."""
    c, s = math.cos(phi), math.sin(phi)
    rot = np.array([[c, -s], [s, c]])
    t = np.array([tx, ty])
    q = p.copy()
    q[:2] = rot @ p[:2] + t[:, None]
    q[2] = p[2] + phi
    target2 = tuple(rot @ np.asarray(model.target) + t)
    model2 = dataclasses.replace(model, target=target2)
    obs2 = _transform_obstacles(obs, rot, t)
    _, robust = reference_sense(p, model.d_c, model.delta_c, model.R_th, model.target, obs)
    _, robust2 = reference_sense(q, model.d_c, model.delta_c, model.R_th, target2, obs2)
    mask = robust & robust2
    assume(mask.any())
    assert_same_measurements(sense(p, model, obs), sense(q, model2, obs2), mask)


@settings(max_examples=150, deadline=None)
@given(p=scenes(), model=sensor_models(), obs=obstacle_sets(), data=st.data())
def test_permutation_equivariance(p, model, obs, data):
    """Agents are anonymous (no identities, no communication): relabelling them permutes the
    measurements the same way.  Only exact distance ties (lowest-index rule) may differ."""
    n = p.shape[1]
    perm = np.array(data.draw(st.permutations(range(n))))
    a = sense_detailed(p, model, obs)
    b = sense_detailed(p[:, perm], model, obs)
    for f in ("sgn_theta_dot", "in_fov", "inside_target"):
        np.testing.assert_array_equal(getattr(b.measurements, f), getattr(a.measurements, f)[perm])
    np.testing.assert_array_equal(b.distance, a.distance[perm])
    inv = np.argsort(perm)
    tie = np.zeros(n, dtype=bool)
    for i in range(n):
        ds = [d for d, b_, *_ in _candidates(p, i, obs) if d <= model.d_c
              and abs(b_) <= model.delta_c + 1e-12]
        tie[i] = len(ds) > 1 and sorted(ds)[0] == sorted(ds)[1]
    ok = ~tie[perm]
    np.testing.assert_array_equal(b.measurements.sgn_delta[ok], a.measurements.sgn_delta[perm][ok])
    expect = np.where(a.nearest[perm] >= 0, inv[np.maximum(a.nearest[perm], 0)], -1)
    np.testing.assert_array_equal(b.nearest[ok], expect[ok])


@settings(max_examples=150, deadline=None)
@given(p=scenes(), model=sensor_models(), obs=obstacle_sets())
def test_matches_loop_reference(p, model, obs):
    """Vectorized over N: sensing all agents in one call equals a loop over agents implementing
    section II-D literally (compared on agents away from decision edges)."""
    ref, robust = reference_sense(p, model.d_c, model.delta_c, model.R_th, model.target, obs)
    m = sense(p, model, obs)
    for f in FIELDS:
        np.testing.assert_array_equal(getattr(m, f)[robust], ref[f][robust], err_msg=f)


@st.composite
def edge_scenes(draw):
    """Scenes with ties and agents placed exactly at / one hair around the range and cone edges."""
    d_c = draw(st.sampled_from([2.5, 1.0, 0.2, draw(st.floats(0.3, 3.0))]))
    delta_c = draw(st.sampled_from([math.radians(85), math.pi / 2, math.pi, draw(st.floats(0.2, 3.0))]))
    n0 = draw(st.integers(1, 8))
    grid = st.integers(-8, 8).map(lambda k: 0.25 * k)  # on a grid: exact distance ties
    base = [(draw(grid), draw(grid), draw(st.sampled_from([0.0, math.pi / 2, math.pi, -math.pi / 2])
                                         if draw(st.booleans()) else angle)) for _ in range(n0)]
    rows = list(base)
    tweak = st.sampled_from([0.0, 1e-15, -1e-15, 1e-12, -1e-12, 1e-9, -1e-9])
    for _ in range(draw(st.integers(0, 14))):
        x, y, a = rows[draw(st.integers(0, len(rows) - 1))]
        r = draw(st.sampled_from([d_c, 0.5 * d_c, draw(st.floats(0.0, d_c))])) * (1 + draw(tweak))
        b = draw(st.sampled_from([1.0, -1.0])) * draw(st.sampled_from([delta_c, 0.0, 0.5 * delta_c]))
        b = b + draw(tweak)
        rows.append((x + r * math.cos(a + b), y + r * math.sin(a + b), draw(angle)))
    if draw(st.booleans()):
        rows.append(rows[0])  # a coincident agent
    model = SensorModel(d_c=d_c, delta_c=delta_c, R_th=1.0)
    return np.array(rows, dtype=float).T, model


@settings(max_examples=150, deadline=None)
@given(scene=edge_scenes(), obs=obstacle_sets())
def test_kdtree_equals_pairs(scene, obs):
    """The cKDTree search and the all-pairs search give identical results (same nearest index,
    distance and bearing, bit for bit), including exact ties and agents on the range boundary
    and the cone edge."""
    p, model = scene
    a = sense_detailed(p, model, obs, method="pairs")
    b = sense_detailed(p, model, obs, method="kdtree")
    assert_same_measurements(a.measurements, b.measurements)
    np.testing.assert_array_equal(a.nearest, b.nearest)
    np.testing.assert_array_equal(a.nearest_obstacle, b.nearest_obstacle)
    np.testing.assert_array_equal(a.distance, b.distance)
    np.testing.assert_array_equal(a.bearing, b.bearing)


def test_kdtree_equals_pairs_large_random():
    """400 agents (the paper's scale), per-agent cones: both methods agree exactly."""
    rng = np.random.default_rng(7)
    n = 400
    p = np.vstack([rng.uniform(-20, 20, (2, n)), rng.uniform(-np.pi, np.pi, n)])
    model = SensorModel(d_c=rng.uniform(1.0, 3.0, n), delta_c=rng.uniform(0.5, 1.6, n), R_th=5.0)
    a = sense_detailed(p, model, method="pairs")
    b = sense_detailed(p, model, method="kdtree")
    assert_same_measurements(a.measurements, b.measurements)
    np.testing.assert_array_equal(a.nearest, b.nearest)
    assert a.measurements.in_fov.sum() > 50  # the scene exercises the cones
    auto = sense(p, model)  # "auto" uses the tree above 150 agents
    assert_same_measurements(a.measurements, auto)


def test_per_agent_cones():
    """d_c, delta_c and R_th may differ per agent (heterogeneous swarm)."""
    p = poses((0, 0, 0), (1.0, 0.0, math.pi))
    model = SensorModel(d_c=np.array([0.5, 2.0]), delta_c=np.array([1.0, 1.0]),
                        R_th=np.array([0.1, 2.0]))
    m = sense(p, model)
    np.testing.assert_array_equal(m.in_fov, [False, True])
    np.testing.assert_array_equal(m.inside_target, [True, True])
    gl = [G, G.replace(d_c=1.5, lam=2.1 * 4)]
    assert SensorModel.from_gains(gl).d_c.tolist() == [2.5, 1.5]


# ------------------------------------------------------------------------------------------
# The record itself, and bad input
# ------------------------------------------------------------------------------------------


def test_sign_measurements_has_exactly_the_papers_fields():
    """Section II-D/II-E: the only things an agent knows; no pose, distance or bearing value."""
    assert [f.name for f in dataclasses.fields(SignMeasurements)] == list(FIELDS)


def test_measurement_arrays_are_read_only_and_unaliased():
    """The record is immutable: its arrays cannot be written, and changing the caller's input
    arrays afterwards does not change it."""
    src = {"sgn_theta_dot": np.array([1, -1], np.int8), "in_fov": np.array([True, False]),
           "sgn_delta": np.array([1, 0], np.int8), "inside_target": np.array([False, False])}
    m = SignMeasurements(**src)
    for f in FIELDS:
        with pytest.raises(ValueError):
            getattr(m, f)[0] = 0
    src["sgn_theta_dot"][0] = -1  # the caller's array is still theirs to write ...
    assert m.sgn_theta_dot[0] == 1  # ... and the record does not see the change
    base = np.array([True, True, False])
    m2 = SignMeasurements(sgn_theta_dot=np.ones(2, np.int8), in_fov=base[:2],
                          sgn_delta=np.ones(2, np.int8), inside_target=np.zeros(2, bool))
    base[0] = False  # writing through a base array must not reach the record
    assert m2.in_fov[0]
    sensed = sense(poses((0, 0, 0), (1, 0, 0)), MODEL)
    with pytest.raises(ValueError):
        sensed.in_fov[0] = False


def _record(n: int = 3, **changes: object) -> dict[str, object]:
    """A valid record (agent 0 sees something on its left), with some fields replaced."""
    rec: dict[str, object] = {
        "sgn_theta_dot": np.array([1, -1, 1][:n] + [1] * max(0, n - 3), np.int8),
        "in_fov": np.array([True, False, False][:n] + [False] * max(0, n - 3)),
        "sgn_delta": np.array([1, 0, 0][:n] + [0] * max(0, n - 3), np.int8),
        "inside_target": np.zeros(n, bool)}
    rec.update(changes)
    return rec


@pytest.mark.parametrize(("field", "value", "expected", "got"), [
    # the example: a float sign would make eq. (6) turn at -3.2 k rad/s
    ("sgn_delta", np.array([3.2, 0.0, 0.0]), "an integer array of signs", "dtype float64"),
    ("sgn_theta_dot", np.array([1.0, -1.0, 1.0]), "an integer array of signs", "dtype float64"),
    ("sgn_theta_dot", np.array([1, 0, 1]), "+1 or -1 for every agent", "0 at agent 1"),
    ("sgn_theta_dot", np.array([1, -1, 2], np.int8), "+1 or -1", "2 at agent 2"),
    ("sgn_theta_dot", np.array([257, 1, 1]), "+1 or -1", "257 at agent 0"),  # int8 would wrap
    ("sgn_theta_dot", np.array([-128, 1, 1], np.int8), "+1 or -1", "-128 at agent 0"),
    ("sgn_delta", np.array([0, 0, 0], np.int8), "+1 or -1 where in_fov, 0 where not",
     "0 at agent 0"),
    ("sgn_delta", np.array([1, -1, 0], np.int8), "0 where not", "-1 at agent 1"),
    ("in_fov", np.array([1, 0, 0]), "a bool array", "dtype int64"),
    ("inside_target", np.array([0.0, 0.0, 0.0]), "a bool array", "dtype float64"),
    ("inside_target", np.zeros(4, bool), "shape (3,) like sgn_theta_dot", "shape (4,)"),
    ("sgn_theta_dot", np.ones((3, 1), np.int8), "shape (N,)", "shape (3, 1)"),
    ("in_fov", "yes", "a bool array", "dtype <U3"),
])
def test_sign_record_refuses_what_is_not_a_sign_record(field, value, expected, got) -> None:
    """Section II-D: signs are +/-1 (``sgn(delta)`` 0 where nothing is in the cone, as sensed),
    bits are bool, all (N,); anything else is refused, naming field, expectation and value."""
    with pytest.raises(MeasurementError) as info:
        SignMeasurements(**_record(**{field: value}))
    e = info.value
    assert (e.field, isinstance(e, ValueError)) == (field, True)
    assert expected in e.expected and got in e.got
    assert str(e).startswith(f"{field}: expected {e.expected}, got {e.got}")


def test_sign_record_takes_any_integer_signs_and_stores_int8() -> None:
    m = SignMeasurements(**_record(sgn_theta_dot=[1, -1, 1], sgn_delta=np.array([-1, 0, 0])))
    assert m.sgn_theta_dot.dtype == m.sgn_delta.dtype == np.int8
    assert m.sgn_delta.tolist() == [-1, 0, 0]


_SIGNS = st.sampled_from([-1, 1])


@st.composite
def _valid_records(draw: st.DrawFn) -> dict[str, np.ndarray]:
    n = draw(st.integers(0, 40))
    fov = np.array(draw(st.lists(st.booleans(), min_size=n, max_size=n)), dtype=bool)
    side = np.array(draw(st.lists(_SIGNS, min_size=n, max_size=n)), dtype=np.int64)
    dtype = draw(st.sampled_from([np.int8, np.int16, np.int64]))
    return {"sgn_theta_dot": np.array(draw(st.lists(_SIGNS, min_size=n, max_size=n)), dtype),
            "in_fov": fov, "sgn_delta": np.where(fov, side, 0).astype(dtype),
            "inside_target": np.array(draw(st.lists(st.booleans(), min_size=n, max_size=n)),
                                      dtype=bool)}


@settings(max_examples=60, deadline=None)
@given(p=scenes(), model=sensor_models(), obs=obstacle_sets(), data=st.data())
def test_sensed_records_pass_the_public_validation(p, model, obs, data):
    """The sensing builds its records through the unchecked internal path
    (``SignMeasurements._trusted``); every one of them, with or without removed agents
    (:func:`sense_active`), must pass the public constructor's checks unchanged and be frozen."""
    n = p.shape[1]
    prep = prepare(model, n)
    active = np.array(data.draw(st.lists(st.booleans(), min_size=n, max_size=n)), dtype=bool)
    for d in (sense_prepared(p, prep, obs)[0], sense_active(p, prep, active, obs)[0]):
        m = d.measurements
        again = SignMeasurements(**{f: np.array(getattr(m, f)) for f in FIELDS})
        assert_same_measurements(m, again)
        for f in FIELDS:
            assert not getattr(m, f).flags.writeable
            assert getattr(m, f).dtype == getattr(again, f).dtype


@settings(max_examples=150, deadline=None)
@given(rec=_valid_records())
def test_every_sign_record_is_accepted_and_stored_as_int8_and_bool(rec) -> None:
    m = SignMeasurements(**rec)
    for f in FIELDS:
        got = getattr(m, f)
        assert got.dtype == (np.bool_ if f in ("in_fov", "inside_target") else np.int8)
        np.testing.assert_array_equal(got, rec[f])
        assert not got.flags.writeable


@settings(max_examples=200, deadline=None)
@given(rec=_valid_records(), data=st.data())
def test_any_bad_value_is_refused_naming_its_field(rec, data) -> None:
    """Corrupt one entry of one sign field (a value outside the allowed set, int or float):
    always refused with the field's name."""
    n = len(rec["in_fov"])
    assume(n > 0)
    field = data.draw(st.sampled_from(["sgn_theta_dot", "sgn_delta"]))
    i = data.draw(st.integers(0, n - 1))
    allowed = {-1, 1} if field == "sgn_theta_dot" or rec["in_fov"][i] else {0}
    bad = data.draw(st.one_of(
        st.integers(-1000, 1000).filter(lambda v: v not in allowed),
        st.floats(allow_nan=True, allow_infinity=True)))
    arr = rec[field].astype(np.float64 if isinstance(bad, float) else np.int64)
    arr[i] = bad
    with pytest.raises(MeasurementError) as info:
        SignMeasurements(**dict(rec, **{field: arr}))
    assert info.value.field == field


@settings(max_examples=100, deadline=None)
@given(rec=_valid_records(), extra=st.integers(1, 3), data=st.data())
def test_unequal_lengths_are_refused(rec, extra, data) -> None:
    field = data.draw(st.sampled_from(FIELDS[1:]))
    longer = np.concatenate([rec[field], rec[field][:1].repeat(extra)
                             if len(rec[field]) else np.zeros(extra, rec[field].dtype)])
    with pytest.raises(MeasurementError, match=rf"^{field}: expected shape \("):
        SignMeasurements(**dict(rec, **{field: longer}))


@pytest.mark.parametrize(
    ("bad", "err"),
    [
        (np.zeros((2, 3)), ShapeError),
        (np.zeros(3), ShapeError),
        (np.zeros((3, 2, 1)), ShapeError),
        ("poses", ShapeError),
        (np.array([[0.0, 1.0], [0.0, float("nan")], [0.0, 0.0]]), ValueRangeError),
        (np.array([[0.0, 1.0], [0.0, 0.0], [0.0, float("inf")]]), ValueRangeError),
    ],
)
def test_bad_poses(bad, err):
    """Wrong shapes and NaN/inf poses raise typed errors naming ``poses``."""
    with pytest.raises(err, match="poses"):
        sense(bad, MODEL)


def test_unknown_method():
    """An unknown search method is refused (never silently replaced), naming ``method``."""
    with pytest.raises(OptionError, match="method"):
        sense(poses((0, 0, 0)), MODEL, method="brute")


def test_bad_model():
    """Sensor-model parameters: per-agent arrays must have N entries, values positive, delta_c <= pi."""
    p = poses((0, 0, 0), (1, 0, 0))
    with pytest.raises(ShapeError, match="d_c"):
        sense(p, SensorModel(d_c=np.array([1.0, 1.0, 1.0]), delta_c=1.0, R_th=1.0))
    with pytest.raises(ValueRangeError, match="d_c"):
        sense(p, SensorModel(d_c=-1.0, delta_c=1.0, R_th=1.0))
    with pytest.raises(ValueRangeError, match="R_th"):
        sense(p, SensorModel(d_c=1.0, delta_c=1.0, R_th=np.array([1.0, 0.0])))
    with pytest.raises(ValueRangeError, match="delta_c"):
        sense(p, SensorModel(d_c=1.0, delta_c=4.0, R_th=1.0))
    with pytest.raises(ShapeError, match="target"):
        sense(p, SensorModel(d_c=1.0, delta_c=1.0, R_th=1.0, target=(0.0, 0.0, 0.0)))  # type: ignore[arg-type]
