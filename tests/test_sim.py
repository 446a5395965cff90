"""The open-plane swarm simulator: exact unicycle arcs (eq. 1), seeded spawning, and theory
against rollout for Lemma 2 / Theorem 1 (section IV-A) with Table I's simulation gains."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.distance import pdist

from robotarium_agg.core.controller import ENGAGED, HOME
from robotarium_agg.core.errors import OptionError, ValueRangeError
from robotarium_agg.core.gains import TABLE_I_SIMULATION, TABLE_I_TESTBED
from robotarium_agg.core.metrics import mean_distance
from robotarium_agg.io.runlog import RunLog
from robotarium_agg.sim.world import SwarmSim, integrate_unicycle, spawn_annulus

G = TABLE_I_SIMULATION


def wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def one(x, y, a):
    return np.array([[x], [y], [a]], dtype=float)


# ------------------------------------------------------------------------------------------
# integrate_unicycle: exact arcs of eq. (1)
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("steps", [1, 7, 100])
def test_full_circle_returns_to_start(steps):
    """Constant (v, u) for 2 pi / u traces one full circle of radius v/u: back to the start."""
    p0 = np.array([[1.0, -3.0, 0.0], [2.0, 5.0, 0.0], [0.3, -2.0, 3.0]])
    v, u = np.array([1.3, 0.2, 2.0]), np.array([0.7, -2.5, 9.2])
    T = 2 * np.pi / np.abs(u)
    p = p0.copy()
    for _ in range(steps):
        p = np.hstack([integrate_unicycle(p[:, i:i + 1], v[i:i + 1], u[i:i + 1], T[i] / steps)
                       for i in range(3)])
    np.testing.assert_allclose(p[:2], p0[:2], atol=1e-9)
    np.testing.assert_allclose(wrap(p[2] - p0[2]), 0.0, atol=1e-9)


def test_half_circle_hand_value():
    """From (0,0) heading +x, v = 1, u = 1 for pi s: the opposite point of the circle (0, 2),
    heading pi (the documented range is (-pi, pi], so not -pi)."""
    p = integrate_unicycle(one(0, 0, 0), np.array([1.0]), np.array([1.0]), math.pi)
    np.testing.assert_allclose(p[:, 0], [0.0, 2.0, math.pi], atol=1e-12)


def test_straight_line_for_zero_turn_rate():
    """u = 0: a straight line, x + v dt cos(alpha), y + v dt sin(alpha)."""
    p = integrate_unicycle(one(1.0, 2.0, 0.6), np.array([2.0]), np.array([0.0]), 0.5)
    np.testing.assert_allclose(p[:, 0], [1.0 + math.cos(0.6), 2.0 + math.sin(0.6), 0.6], atol=1e-15)
    tiny = integrate_unicycle(one(1.0, 2.0, 0.6), np.array([2.0]), np.array([1e-12]), 0.5)
    np.testing.assert_allclose(tiny, p, atol=1e-12)  # continuous at u -> 0


def test_zero_speed_stays_put():
    """v = 0: the position does not move (bit for bit); a turn rate only turns."""
    p0 = one(1.25, -3.5, 0.4)
    p = integrate_unicycle(p0, np.array([0.0]), np.array([2.0]), 0.5)
    assert p[0, 0] == p0[0, 0] and p[1, 0] == p0[1, 0]
    assert p[2, 0] == pytest.approx(1.4)


@settings(max_examples=30, deadline=None)
@given(a=st.floats(-math.pi, math.pi), v=st.floats(0.0, 2.0), u=st.floats(-9.2, 9.2),
       dt=st.floats(0.01, 0.5))
def test_matches_fine_euler(a, v, u, dt):
    """Eq. (1) in Cartesian form: the exact arc equals a 20000-substep Euler integration."""
    p = integrate_unicycle(one(0.0, 0.0, a), np.array([v]), np.array([u]), dt)
    k = 20000
    h = dt / k
    alpha = a + u * h * np.arange(k)
    x, y = np.sum(v * h * np.cos(alpha)), np.sum(v * h * np.sin(alpha))
    tol = v * dt * abs(u) * dt / k + 1e-12  # Euler's global error O(h)
    assert abs(p[0, 0] - x) <= 2 * tol and abs(p[1, 0] - y) <= 2 * tol
    assert wrap(p[2, 0] - (a + u * dt)) == pytest.approx(0.0, abs=1e-12)


@settings(max_examples=100, deadline=None)
@given(x=st.floats(-10, 10), y=st.floats(-10, 10), a=st.floats(-math.pi, math.pi),
       v=st.floats(0.0, 2.0), u=st.floats(-9.2, 9.2), dt=st.floats(1e-3, 1.0))
def test_two_half_steps_equal_one_step(x, y, a, v, u, dt):
    """Exactness: integrating dt/2 twice equals dt once (no step-size dependence)."""
    p0 = one(x, y, a)
    vv, uu = np.array([v]), np.array([u])
    once = integrate_unicycle(p0, vv, uu, dt)
    twice = integrate_unicycle(integrate_unicycle(p0, vv, uu, dt / 2), vv, uu, dt / 2)
    np.testing.assert_allclose(once[:2], twice[:2], atol=1e-12)
    assert wrap(once[2, 0] - twice[2, 0]) == pytest.approx(0.0, abs=1e-12)
    assert -math.pi < once[2, 0] <= math.pi  # documented range (-pi, pi]


# ------------------------------------------------------------------------------------------
# spawn_annulus
# ------------------------------------------------------------------------------------------


def _arc_step_expression(poses, v, u, dt):
    """integrate_unicycle as the plain expression it was before working in place."""
    x, y, a = poses
    da = u * dt
    small = np.abs(da) < 1e-9
    half = 0.5 * da
    with np.errstate(invalid="ignore", divide="ignore"):
        chord = np.where(small, v * dt, v * np.sin(half) / np.where(small, 1.0, u) * 2.0)
    mid = a + half
    w = np.mod(a + da + np.pi, 2 * np.pi) - np.pi
    return np.vstack([x + chord * np.cos(mid), y + chord * np.sin(mid),
                      np.where(w == -np.pi, np.pi, w)])


def test_in_place_integrator_equals_the_expression_bit_for_bit():
    """The buffered integrator (np.mod only outside (0, 2 pi)) on random and boundary values:
    headings at +-pi, +-0, whole turns, turn rates of +-0, tiny, and a half turn per step."""
    rng = np.random.default_rng(4)
    for trial in range(60):
        n = 2000
        a = (rng.choice([np.pi, -np.pi, 0.0, -0.0, 1e-300, 7.0, -7.0, 100.0, 2 * np.pi], n)
             if trial % 2 else rng.uniform(-4 * np.pi, 4 * np.pi, n))
        p = np.vstack([rng.uniform(-50.0, 50.0, (2, n)), a])
        v = rng.choice([0.0, -0.0, 2.0, 0.7], n)
        u = rng.choice([0.0, -0.0, 1e-12, 3.2, -3.2, np.pi / 0.05, -np.pi / 0.05, 1.3], n)
        dt = float(rng.choice([0.05, 0.033, 1.0]))
        got, want = integrate_unicycle(p, v, u, dt), _arc_step_expression(p, v, u, dt)
        np.testing.assert_array_equal(got.view(np.int64), want.view(np.int64))


def test_spawn_annulus_respects_radii_sector_spacing():
    """Section IV-A setting: agents in an annulus sector around O, at least min_spacing apart."""
    p = spawn_annulus(80, 10.0, 30.0, np.random.default_rng(1), min_spacing=2.5,
                      sector=(0.0, math.pi), center=(1.0, -2.0))
    assert p.shape == (3, 80)
    rel = p[:2] - np.array([[1.0], [-2.0]])
    r = np.hypot(*rel)
    assert r.min() >= 10.0 and r.max() <= 30.0
    phi = np.arctan2(rel[1], rel[0])
    assert phi.min() >= 0.0 and phi.max() <= math.pi
    assert pdist(p[:2].T).min() >= 2.5
    assert np.all(np.abs(p[2]) <= math.pi)


def test_spawn_annulus_is_seeded():
    """One injected Generator: the same seed gives the same poses, another seed others."""
    a = spawn_annulus(30, 1.0, 5.0, np.random.default_rng(5), min_spacing=0.3)
    b = spawn_annulus(30, 1.0, 5.0, np.random.default_rng(5), min_spacing=0.3)
    c = spawn_annulus(30, 1.0, 5.0, np.random.default_rng(6), min_spacing=0.3)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_spawn_annulus_inward_heading():
    """heading='inward' points every agent at the centre."""
    p = spawn_annulus(20, 2.0, 4.0, np.random.default_rng(0), heading="inward", center=(3.0, 1.0))
    to_c = np.arctan2(1.0 - p[1], 3.0 - p[0])
    np.testing.assert_allclose(wrap(p[2] - to_c), 0.0, atol=1e-12)


def test_spawn_annulus_bad_input():
    """Impossible packing, bad radii and unknown heading options raise typed errors."""
    rng = np.random.default_rng(0)
    with pytest.raises(ValueRangeError, match="n"):
        spawn_annulus(50, 0.0, 1.0, rng, min_spacing=1.0, max_tries=5)
    with pytest.raises(ValueRangeError, match="r_min"):
        spawn_annulus(5, 3.0, 2.0, rng)
    with pytest.raises(OptionError, match="heading"):
        spawn_annulus(5, 1.0, 2.0, rng, heading="outward")


# ------------------------------------------------------------------------------------------
# Theory against rollout (Lemma 2, Theorem 1, section IV-A)
# ------------------------------------------------------------------------------------------


def test_rollout_table_i_50_agents(record_property):
    """Section IV-A with Table I's simulation gains (R_th = 5 m), 50 agents spawned 10-30 m from
    O at least d_c apart, seed 0, dt = 0.05 s, 60 s simulated:

    * aggregation: the mean distance to O falls below 60 % of its initial value (Fig. 7 metric);
    * collision avoidance (Lemma 2, eq. 14): no pair is ever closer than d_phi (every step);
    * category 1 (section IV-A): agents that reach R_th stop there, v = u = 0, and their
      position never changes afterwards;
    * Theorem 1's categories at the end (home; engaged with v = 0; still switching) sum to N.
    """
    n, seed, dt, T = 50, 0, 0.05, 60.0
    p0 = spawn_annulus(n, 10.0, 30.0, np.random.default_rng(seed), min_spacing=G.d_c)
    sim = SwarmSim(G, p0, dt=dt)
    m0 = mean_distance(p0[:2])
    min_pair = math.inf
    home_pos: dict[int, np.ndarray] = {}
    t_below = None
    for _ in range(round(T / dt)):
        rec = sim.step()
        d = float(pdist(rec.poses[:2].T).min())
        assert d == pytest.approx(rec.min_pair, rel=1e-12)
        min_pair = min(min_pair, d)
        assert d > G.d_phi, f"pair closer than d_phi = {G.d_phi} m at t = {rec.t:.2f} s: {d:.4f} m"
        for i, pos in home_pos.items():  # once HOME, never moves again
            assert rec.poses[0, i] == pos[0] and rec.poses[1, i] == pos[1]
            assert rec.mode[i] == HOME
        for i in np.flatnonzero(rec.mode == HOME):
            if int(i) not in home_pos:
                R = math.hypot(rec.poses[0, i], rec.poses[1, i])
                # it stops at the ring, within one step of travel
                assert G.R_th - G.v_max * dt <= R <= G.R_th
                home_pos[int(i)] = rec.poses[:2, i].copy()
        home = rec.mode == HOME
        np.testing.assert_array_equal(rec.commands[:, home], 0.0)
        if t_below is None and mean_distance(sim.poses[:2]) < 0.6 * m0:
            t_below = sim.t
    ratio = mean_distance(sim.poses[:2]) / m0
    cats = sim.categories()
    t_txt = "never" if t_below is None else f"{t_below:.2f}"
    print(f"\n[rollout N={n} seed={seed} dt={dt}] mean distance {m0:.2f} m -> "
          f"{mean_distance(sim.poses[:2]):.2f} m (ratio {ratio:.3f} at {T:.0f} s; first below 0.6 "
          f"at t = {t_txt} s); min pair distance {min_pair:.3f} m (d_phi = {G.d_phi} m); "
          f"categories: home = {cats['home']}, engaged with v = 0 = {cats['engaged_v0']}, "
          f"still switching = {cats['switching']} (of which free now: {cats['free']})")
    for key, value in [("mean_distance_ratio", ratio), ("t_below_60pc", t_below),
                       ("min_pair", min_pair), *cats.items()]:
        record_property(key, value)
    assert t_below is not None and t_below <= T
    assert ratio < 0.6
    assert min_pair == sim.min_pair_ever
    assert cats["home"] + cats["engaged_v0"] + cats["switching"] == n
    assert cats["home"] == len(home_pos) >= 1
    s = sim.controller.state
    assert cats["engaged_v0"] == int(np.sum((s.mode == ENGAGED) & (s.v == 0)))


def _logged_run(seed: int, n: int = 30, T: float = 15.0) -> tuple[dict[str, np.ndarray], np.ndarray]:
    p0 = spawn_annulus(n, 8.0, 20.0, np.random.default_rng(seed), min_spacing=G.d_c)
    log = RunLog(None)
    sim = SwarmSim(G, p0, dt=0.05, log=log)
    sim.run(T)
    return log.arrays(), sim.poses


def test_same_seed_identical_run():
    """Seeded reproducibility: the same seed gives a bit-identical run (every logged field)."""
    a, pa = _logged_run(11)
    b, pb = _logged_run(11)
    assert a.keys() == b.keys()
    assert a["poses"].shape == (300, 3, 30)
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    np.testing.assert_array_equal(pa, pb)


def test_different_seed_different_run():
    """Another seed spawns elsewhere and gives a different run."""
    a, _ = _logged_run(11)
    c, _ = _logged_run(12)
    assert not np.array_equal(a["poses"], c["poses"])


# ------------------------------------------------------------------------------------------
# Two robots side by side (a lead on the FoV half-angle)
# ------------------------------------------------------------------------------------------


def _side_by_side(delta_c_deg: float, dt: float, R0: float = 1.0, sep: float = 0.15,
                  T: float = 12.0) -> dict[str, float]:
    """Two robots at distance R0 from O, ``sep`` apart, each heading straight at O (their
    headings converge); Table I testbed gains (R_th = 0.3 m, d_c = 0.2 m) with delta_c."""
    g = TABLE_I_TESTBED.replace(delta_c=math.radians(delta_c_deg))
    phi = math.asin(sep / 2 / R0)
    xy = np.array([[-R0 * math.sin(phi), R0 * math.sin(phi)], [R0 * math.cos(phi)] * 2])
    p0 = np.vstack([xy, np.arctan2(-xy[1], -xy[0])])
    sim = SwarmSim(g, p0, dt=dt, sensing_method="pairs")
    out = {"min_d": math.inf, "b_min": math.inf, "b_max": -math.inf, "fov_steps": 0, "steps": 0,
           "engaged_steps": 0}
    for _ in range(round(T / dt)):
        rec = sim.step()
        p = rec.poses
        d = math.hypot(p[0, 1] - p[0, 0], p[1, 1] - p[1, 0])
        out["min_d"] = min(out["min_d"], d)
        if d <= g.d_c:  # in range: the cone angle alone decides
            for i, j in ((0, 1), (1, 0)):
                b = abs(wrap(math.atan2(p[1, j] - p[1, i], p[0, j] - p[0, i]) - p[2, i]))
                out["b_min"], out["b_max"] = min(out["b_min"], b), max(out["b_max"], b)
        out["fov_steps"] += int(rec.detail.measurements.in_fov.any())
        out["engaged_steps"] += int((rec.mode == ENGAGED).any())
        out["steps"] += 1
    out["final_d"] = math.hypot(*(sim.poses[:2, 1] - sim.poses[:2, 0]))
    out["home"] = sim.categories()["home"]
    return out


def test_side_by_side_blind_spot_85_vs_90_deg():
    """Lead for the testbed (section II-A, eq. 14): two robots 0.15 m apart at R0 = 1 m from O,
    heading at O, Table I testbed gains.  Heading radially, each sees the other at the constant
    bearing 90 deg - asin(0.075 / R0) = 85.7 deg (isosceles triangle with O), so with
    delta_c = 85 deg neither is ever in the other's cone: they close in proportionally to R
    and stop at R_th = 0.3 m about 0.15 * 0.3 / 1 = 0.045 m apart, below d_phi = 0.1 m (the
    collision-avoidance argument of eq. 14 assumes neighbours enter the cone through its range
    d_c, not side by side).  With delta_c = 90 deg they see each other at once and keep
    ~0.15 m.  Fine step dt = 0.01 s (heading chatter kappa dt = 0.26 deg < the 0.7 deg gap)."""
    r85 = _side_by_side(85.0, dt=0.01)
    r90 = _side_by_side(90.0, dt=0.01)
    print(f"\n[side by side, dt = 0.01 s] delta_c = 85 deg: min distance {r85['min_d']:.4f} m, "
          f"bearing in range {math.degrees(r85['b_min']):.2f}-{math.degrees(r85['b_max']):.2f} deg, "
          f"steps with anything in a cone {r85['fov_steps']}/{r85['steps']}, home {r85['home']}; "
          f"delta_c = 90 deg: min distance {r90['min_d']:.4f} m, final {r90['final_d']:.4f} m, "
          f"steps engaged {r90['engaged_steps']}/{r90['steps']}, home {r90['home']}")
    # 85 deg: a blind spot
    assert r85["fov_steps"] == 0
    assert math.radians(85.0) < r85["b_min"] <= r85["b_max"] < math.radians(90.0)
    assert r85["min_d"] < TABLE_I_TESTBED.d_phi
    assert r85["min_d"] == pytest.approx(0.15 * 0.3 / 1.0, rel=0.05)
    assert r85["home"] == 2
    # 90 deg: the neighbour is in the cone and the robots hold their separation
    assert r90["engaged_steps"] > 0
    assert r90["min_d"] > 0.14 > TABLE_I_TESTBED.d_phi
    assert r90["home"] == 2


def test_side_by_side_at_robotarium_step():
    """Same lead at the Robotarium's 0.033 s step: the heading chatter of the sign law
    (kappa dt = 0.85 deg) pushes the neighbour into the 85 deg cone for only a handful of steps,
    which is not enough: they still end closer than d_phi.  With 90 deg they keep > 0.14 m."""
    r85 = _side_by_side(85.0, dt=0.033)
    r90 = _side_by_side(90.0, dt=0.033)
    print(f"\n[side by side, dt = 0.033 s] delta_c = 85 deg: min distance {r85['min_d']:.4f} m "
          f"(in a cone {r85['fov_steps']}/{r85['steps']} steps); delta_c = 90 deg: min distance "
          f"{r90['min_d']:.4f} m")
    assert r85["fov_steps"] < 0.05 * r85["steps"]
    assert r85["min_d"] < TABLE_I_TESTBED.d_phi
    assert r90["min_d"] > 0.14


# ------------------------------------------------------------------------------------------
# SwarmSim API
# ------------------------------------------------------------------------------------------


def test_swarm_sim_run_and_respawn():
    """run(duration) advances round(duration/dt) steps; respawn resets the agents to FREE."""
    p0 = spawn_annulus(10, 6.0, 12.0, np.random.default_rng(2), min_spacing=G.d_c)
    sim = SwarmSim(G, p0, dt=0.1)
    seen = []
    sim.run(2.0, callback=lambda rec: seen.append(rec.t))
    assert sim.steps == 20 and sim.t == pytest.approx(2.0)
    np.testing.assert_allclose(seen, 0.1 * np.arange(20))
    new = spawn_annulus(2, 40.0, 41.0, np.random.default_rng(3))
    sim.respawn(np.array([0, 1]), new)
    np.testing.assert_array_equal(sim.poses[:, :2], new)
    assert np.all(sim.controller.state.mode[:2] == 0)
    assert sim.controller.state.t_switch[0] == pytest.approx(2.0)


def test_swarm_sim_bad_input():
    """Bad step sizes and poses raise typed errors."""
    with pytest.raises(ValueRangeError, match="dt"):
        SwarmSim(G, np.zeros((3, 2)), dt=0.0)
    with pytest.raises(ValueRangeError, match="poses"):
        SwarmSim(G, np.full((3, 2), np.nan))


def test_remove_at_target_takes_agents_out_of_the_world() -> None:
    """The 500-agent reading of section IV-A: an agent within remove_at_target of O stops and
    nobody sees it any more (it no longer blocks the path to O)."""
    from robotarium_agg.core.gains import TABLE_I_SIMULATION

    # A ahead of B on the x-axis, both heading for O; B sees A inside its cone (d = 2 < d_c).
    poses = np.array([[6.0, 8.0], [0.0, 0.0], [np.pi, np.pi]])
    sim = SwarmSim(TABLE_I_SIMULATION, poses, dt=0.05, enter_ring=True, remove_at_target=5.0)
    first = sim.step()
    assert first.detail.nearest[1] == 0
    seen_after = []
    removed_pose = None
    for _ in range(400):
        rec = sim.step()
        if sim.removed[0]:
            removed_pose = rec.poses[:, 0] if removed_pose is None else removed_pose
            seen_after.append(rec.detail.nearest[1])
            np.testing.assert_array_equal(rec.poses[:, 0], removed_pose)
            assert rec.commands[0, 0] == 0.0 and rec.commands[1, 0] == 0.0
    assert sim.removed.all(), "both agents reach O once nothing blocks the way"
    assert seen_after and 0 not in seen_after
    assert sim.categories()["removed"] == 2
    assert sim.removed_at[0] < sim.removed_at[1]
