"""The tight sign-only law (core/tight_law.py): rules, theory against rollout, determinism."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from robotarium_agg.core.controller import FREE
from robotarium_agg.core.errors import GainError, ShapeError, ValueRangeError
from robotarium_agg.core.gains import TABLE_I_SIMULATION
from robotarium_agg.core.sensing import SignMeasurements
from robotarium_agg.core.tight_law import (
    BLOCKED,
    CAUTION,
    TIGHT_EXIT,
    TIGHT_PAPER_SCALE,
    TightController,
    TightParams,
    caution_speed,
    exit_turn,
    near_sensor,
    tight_law,
)
from robotarium_agg.sim.world import OpenPlaneWorld, SwarmSim, spawn_annulus

G = TABLE_I_SIMULATION.replace(R_th=5.0)   # v_max 2, kappa 0.6, beta 0.6, k 8.6, lam 2.1
P = TightParams(near_range=0.75, creep_speed=0.25, brake_rate=3.0)


def meas(theta_dot, in_fov, delta, inside=None):
    n = len(theta_dot)
    return SignMeasurements(np.array(theta_dot, dtype=np.int8), np.array(in_fov, dtype=bool),
                            np.array(delta, dtype=np.int8),
                            np.zeros(n, bool) if inside is None else np.array(inside, bool))


def test_rules_hand_values():
    c = TightController(G, 4, P)
    # agent 0: nothing in the cone -> FREE; 1: something at d_c only -> CAUTION;
    # 2: something within d_b -> BLOCKED; 3: BLOCKED with the neighbour on the right
    far = meas([1, -1, 1, 1], [False, True, True, True], [0, 1, 1, -1])
    near = meas([1, -1, 1, 1], [False, False, True, True], [0, 0, 1, -1])
    cmd = c.step(far, 0.0, near)
    assert c.state.mode.tolist() == [FREE, CAUTION, BLOCKED, BLOCKED]
    v, u = cmd
    # FREE: eq. (20) from v_max = v_max; u = kappa sgn(theta_dot)
    assert v[0] == pytest.approx(2.0) and u[0] == pytest.approx(0.6)
    # CAUTION at entry: v(t_e) = 2; u homing = kappa * (-1)
    assert v[1] == pytest.approx(2.0) and u[1] == pytest.approx(-0.6)
    # BLOCKED: v = 0, u = beta sgn(theta_dot) - k sgn(delta) (eq. 6)
    assert v[2] == 0.0 and u[2] == pytest.approx(0.6 - 8.6)
    assert v[3] == 0.0 and u[3] == pytest.approx(0.6 + 8.6)
    # 0.5 s later in CAUTION: 2 - 3.0 * 0.5 = 0.5; at 1 s floored at v_c
    v, _ = c.step(far, 0.5, near)
    assert v[1] == pytest.approx(0.5)
    v, _ = c.step(far, 1.0, near)
    assert v[1] == pytest.approx(0.25)
    # a BLOCKED agent whose near cone clears creeps at v_c at once (v(t_e) = 0 < v_c)
    near2 = meas([1, -1, 1, 1], [False, False, False, True], [0, 0, 0, -1])
    v, u = c.step(far, 1.1, near2)
    assert c.state.mode[2] == CAUTION and v[2] == pytest.approx(0.25) and u[2] == pytest.approx(0.6)


def test_blocked_turns_away_from_the_near_cone_closest():
    """BLOCKED steers with the near cone's sgn delta (hand values), not the far cone's."""
    c = TightController(G, 3, P)
    # agent 0: the blocking neighbour at 88 deg on the right, outside the 85 deg far cone (far
    # cone empty, sgn delta 0); agent 1: the far cone's closest is another agent on the left
    # (+1) while the near cone's is on the right (-1); agent 2: both agree (+1)
    far = meas([1, -1, 1], [False, True, True], [0, 1, 1])
    near = meas([1, -1, 1], [True, True, True], [-1, -1, 1])
    v, u = c.step(far, 0.0, near)
    assert c.state.mode.tolist() == [BLOCKED] * 3 and v.tolist() == [0.0] * 3
    # u = beta sgn(theta_dot) - k sgn(delta_near), eq. (6) with the near cone's closest
    assert u.tolist() == [pytest.approx(0.6 + 8.6), pytest.approx(-0.6 + 8.6),
                          pytest.approx(0.6 - 8.6)]


def test_tight_law_pure_hand_values():
    """The array form (what a submission copies): modes, in-place memory, speeds, turn rates."""
    mode = np.array([FREE, FREE, BLOCKED, CAUTION], dtype=np.int8)
    t_sw = np.array([0.0, 0.0, 1.0, 0.5])
    v_sw = np.array([2.0, 2.0, 0.0, 2.0])
    v_last = np.array([2.0, 1.5, 0.0, 1.0])
    out = tight_law(mode, t_sw, v_sw, v_last,
                    np.array([1, -1, 1, -1], np.int8),              # sgn theta_dot
                    np.array([False, True, False, True]),           # far in-cone bit
                    np.array([False, False, False, True]),          # in-ring bit
                    np.array([False, False, False, False]),         # near in-cone bit
                    np.array([0, 0, 0, 0], np.int8), 1.5,           # near sgn delta, t [s]
                    *(np.full(4, x) for x in (2.0, 0.6, 0.6, 8.6, 3.0, 1.0)), 0.25)
    m, t_sw2, v_sw2, v, u = out
    assert v_sw2 is v_sw
    assert m.tolist() == [FREE, CAUTION, FREE, CAUTION]
    assert t_sw2 is t_sw and t_sw.tolist() == [0.0, 1.5, 1.5, 0.5]    # entries remembered
    assert v_sw.tolist() == [2.0, 1.5, 0.0, 2.0]
    # FREE since 0 at 2 m/s: 2; CAUTION just entered at 1.5 m/s: 1.5; FREE just entered from
    # rest: eq. (20) starts at v(t_f) = 0; CAUTION since 0.5 s from 2 m/s at 3 m/s^2: floored
    # at v_c = 0.25 and capped there inside the ring anyway
    assert v.tolist() == [pytest.approx(2.0), pytest.approx(1.5), 0.0, pytest.approx(0.25)]
    assert u.tolist() == [pytest.approx(0.6), pytest.approx(-0.6), pytest.approx(0.6),
                          pytest.approx(-0.6)]


def test_side_by_side_pair_is_not_a_deadlock():
    """The deadlock of N = 200, seed 1: two agents homing side by side, 0.749 m apart.

    Both at R = 30 m head for O; each sees the other at pi/2 - d/(2R) = 89.3 deg: inside the
    near cone (pi/2, d_b = 0.75 m), outside the far one (85 deg).  Steering by the far cone's
    sgn delta (= 0) they stayed at 30.0 m for the whole run; by the near cone's they turn
    away, unlock and home as a pair (measured: 17.15 m from O after 30 s), never closer than
    d_phi.
    """
    from robotarium_agg.core.sensing import SensorModel, sense_detailed
    R, d = 30.0, 0.749
    half = math.asin(d / (2 * R))
    a = math.radians(164.0) + np.array([-half, half])
    poses = np.stack([R * np.cos(a), R * np.sin(a), a + math.pi])
    model = SensorModel.from_gains(G)
    assert not sense_detailed(poses, model).measurements.in_fov.any()
    near = sense_detailed(poses, near_sensor(model, 0.75, math.pi / 2))
    assert near.measurements.in_fov.all()
    np.testing.assert_allclose(np.abs(near.bearing), math.pi / 2 - half, atol=1e-9)
    sim = SwarmSim(G, poses, dt=0.02, controller=TightController(G, 2, TIGHT_PAPER_SCALE, dt=0.02))
    sim.run(30.0)
    r = np.hypot(sim.poses[0], sim.poses[1])
    assert (r < 20.0).all()
    assert sim.min_pair_ever >= G.d_phi


def test_ring_cap():
    c = TightController(G, 2, P)
    m = meas([1, 1], [False, False], [0, 0], inside=[True, False])
    v, _ = c.step(m, 0.0, m)
    assert v.tolist() == [pytest.approx(0.25), pytest.approx(2.0)]   # and nobody stops at R_th
    nocap = TightController(G, 2, TightParams(0.75, 0.25, ring_cap=False, brake_rate=3.0))
    v, _ = nocap.step(m, 0.0, m)
    assert v.tolist() == [pytest.approx(2.0), pytest.approx(2.0)]


def test_caution_speed_function():
    assert caution_speed(1.0, np.array([0.0]), np.array([2.0]), 1.0, 0.3)[0] == pytest.approx(1.0)
    assert caution_speed(5.0, np.array([0.0]), np.array([2.0]), 1.0, 0.3)[0] == pytest.approx(0.3)


def test_conditions_checked():
    P.check(G, 0.02)
    # the two-agent braking condition: lam > (v^2 - v_c^2) / (d_c - d_b) = 3.94 / 1.75 = 2.25
    with pytest.raises(GainError, match="brake_rate"):
        TightParams(0.75, 0.25).check(G, 0.02)                 # Table I lam = 2.1
    with pytest.raises(GainError, match="near_range"):
        TightParams(0.4, 0.25, brake_rate=3.0).check(G, 0.02)  # d_b <= d_phi
    with pytest.raises(GainError, match="near_range"):
        TightParams(0.51, 0.3, brake_rate=3.0).check(G, 0.02)  # d_b - d_phi < 2 v_c dt
    with pytest.raises(GainError, match="creep_speed"):
        TightParams(0.75, 3.0, brake_rate=3.0).check(G, 0.02)
    with pytest.raises(GainError):
        TightController(G, 3, TightParams(0.75, 0.25), dt=0.02)
    c = TightController(G, 3, P)
    m = meas([1, 1], [False, False], [0, 0])
    with pytest.raises(ShapeError, match="near"):
        c.step(meas([1, 1, 1], [0, 0, 0], [0, 0, 0]), 0.0, m)


def test_wall_theory_vs_rollout():
    """One agent homing at 2 m/s onto a wall between it and O (a line of virtual agents).

    Theory: it enters CAUTION when the wall is d_c = 2.5 m ahead, brakes at 3 m/s^2 and is at
    v_c after (v^2 - v_c^2) / (2 lam) = 0.66 m, i.e. while still 1.84 m from the wall; it stops
    (BLOCKED, v = 0) as soon as the wall is within d_b = 0.75 m, at most v_c dt past it.  So: the
    speed on the step before the first block is v_c, and the closest approach until then lies in
    (d_b - v_c dt, d_b].  Afterwards it slides along the wall; the wall's virtual agent (its
    closest point) is then abeam, at a bearing of about 90 deg: outside the paper's 85 deg cone
    (with an 85 deg near cone it came to 0.62 m) but inside the 90 deg near cone, so the closest
    approach over the whole run stays in (d_b - v_c dt, d_b] too.
    """
    from robotarium_agg.core.obstacles import ObstacleSet, Segment
    dt = 0.02
    wall = ObstacleSet([Segment((-3.0, -20.0), (-3.0, 20.0))])
    poses = np.array([[-12.0], [0.3], [0.0]])
    sim = SwarmSim(G, poses, dt=dt, obstacles=wall,
                   controller=TightController(G, 1, P, dt=dt))
    first_caution_d = None
    v_before_block = None
    v_prev = None
    d_first = math.inf
    while sim.t < 30.0:
        rec = sim.step()
        d = float(rec.detail.obstacle_distance[0])
        if v_before_block is None:
            d_first = min(d_first, d)
        if first_caution_d is None and rec.mode[0] == CAUTION:
            first_caution_d = d
        if v_before_block is None and rec.mode[0] == BLOCKED:
            v_before_block = v_prev
            assert rec.commands[0, 0] == 0.0
        v_prev = float(rec.commands[0, 0])
    assert first_caution_d is not None and 2.5 - 2.0 * dt <= first_caution_d <= 2.5
    assert v_before_block == pytest.approx(P.creep_speed)
    # the distance at the first block is measured before that step's move
    lo, hi = P.near_range - P.creep_speed * dt - 1e-9, P.near_range + 1e-9
    assert lo < d_first <= hi
    assert lo < sim.min_obstacle_ever <= hi


@pytest.mark.slow
@pytest.mark.ci_slow  # a long rollout: CI runs it in the slow subset
def test_determinism_and_tighter_than_paper():
    """Same seed -> same run; on 40 agents ours ends tighter than the paper's law."""
    from robotarium_agg.core.aggregation_metrics import compactness_ratio

    def run(law: str) -> tuple[np.ndarray, float]:
        rng = np.random.default_rng(5)
        poses = spawn_annulus(40, 15.0, 30.0, rng, min_spacing=2.5, sector=(0.0, math.pi))
        ctrl = TightController(G, 40, P, dt=0.02) if law == "ours" else None
        sim = SwarmSim(G, poses, dt=0.02, controller=ctrl)
        sim.run(40.0)
        return sim.poses, sim.min_pair_ever

    a, mp = run("ours")
    b, _ = run("ours")
    assert np.array_equal(a, b)
    assert mp >= G.d_phi
    paper, _ = run("paper")
    assert compactness_ratio(a[:2], 0.25) < 0.5 * compactness_ratio(paper[:2], 0.25)


def test_robotarium_method_ours(tmp_path):
    """The law runs on the Robotarium path (rps as installed, no drive-in) with the testbed gains."""
    pytest.importorskip("rps")
    from robotarium_agg.core.gains import ROBOTARIUM_GTERNAL
    from robotarium_agg.core.tight_law import TIGHT_GTERNAL
    from robotarium_agg.robotarium.experiment import run_experiment
    from robotarium_agg.robotarium.platform import TESTBED
    from robotarium_agg.robotarium.scenarios import make_scenario
    TIGHT_GTERNAL.check(ROBOTARIUM_GTERNAL, TESTBED.time_step)
    sc = make_scenario("ring", n=6, seed=1, gains=ROBOTARIUM_GTERNAL)
    m = run_experiment(sc, tmp_path, method="ours", duration=4.0, skip_init=True)
    assert m["method"] == "ours" and m["n"] == 6
    assert m["mean_distance_final"] < m["mean_distance_initial"]


def test_ring_hold_hand_values():
    """Ring hold: a BLOCKED agent inside R_th keeps its heading (u = 0, v = 0); outside it spins."""
    hold = TightController(G, 4, TightParams(0.75, 0.25, brake_rate=3.0, ring_hold=True))
    plain = TightController(G, 4, P)
    # 0: blocked inside the ring; 1: blocked outside; 2: free inside (creeps); 3: caution inside
    far = meas([1, 1, -1, 1], [True, True, False, True], [1, -1, 0, 1], inside=[True, False, True, True])
    near = meas([1, 1, -1, 1], [True, True, False, False], [1, -1, 0, 0],
                inside=[True, False, True, True])
    v, u = hold.step(far, 0.0, near)
    assert hold.state.mode.tolist() == [BLOCKED, BLOCKED, FREE, CAUTION]
    assert v[0] == 0.0 and u[0] == 0.0
    assert v[1] == 0.0 and u[1] == pytest.approx(0.6 + 8.6)          # eq. (6) at v = 0
    assert v[2] == pytest.approx(0.25) and u[2] == pytest.approx(-0.6)
    assert v[3] == pytest.approx(0.25) and u[3] == pytest.approx(0.6)
    v2, u2 = plain.step(far, 0.0, near)
    assert u2[0] == pytest.approx(0.6 - 8.6)                           # without it: turn away
    np.testing.assert_array_equal(v2, v)
    np.testing.assert_array_equal(u2[1:], u[1:])


def test_ring_hold_is_a_validated_bool():
    from robotarium_agg.core.errors import ValueRangeError
    with pytest.raises(ValueRangeError, match="ring_hold: expected a bool, got str 'yes'"):
        TightParams(0.75, 0.25, ring_hold="yes")  # type: ignore[arg-type]
    assert TightParams(0.75, 0.25, ring_hold=np.bool_(True)).ring_hold is True


@pytest.mark.slow
@pytest.mark.ci_slow  # a long rollout: CI runs it in the slow subset
def test_ring_hold_rest_states_theory_vs_rollout():
    """Docstring, stability point 2: with the ring hold, an agent at rest inside R_th has a
    neighbour within d_b in its near cone.  Rollout: the ring scenario on the testbed gains
    (TIGHT_GTERNAL holds), the open-plane unicycle world at the testbed step, no drive-in."""
    from robotarium_agg.core.gains import ROBOTARIUM_GTERNAL
    from robotarium_agg.core.sensing import sense
    from robotarium_agg.core.tight_law import TIGHT_GTERNAL
    from robotarium_agg.robotarium.adapter import AggregationAdapter
    from robotarium_agg.robotarium.platform import TESTBED
    from robotarium_agg.robotarium.scenarios import make_scenario

    assert TIGHT_GTERNAL.ring_hold
    sc = make_scenario("ring", seed=105, gains=ROBOTARIUM_GTERNAL)

    def rollout(params, check_rest):
        world = OpenPlaneWorld(sc.initial_poses, TESTBED.time_step)
        ctrl = TightController(sc.gains, sc.n, params, dt=TESTBED.time_step)
        ad = AggregationAdapter(world, sc.gains, sc.n, target=sc.target, obstacles=sc.obstacles,
                                enter_ring=sc.enter_ring, controller=ctrl)
        near_model = near_sensor(ad.model, params.near_range, params.near_half_angle)
        held = 0
        for _ in range(round(90.0 / TESTBED.time_step)):
            rec = ad.step()
            if check_rest:
                x = world.poses
                r = np.hypot(x[0] - sc.target[0], x[1] - sc.target[1])
                rest = ((np.abs(rec.sent[0]) < 1e-12) & (np.abs(rec.sent[1]) < 1e-12)
                        & (r < sc.gains.R_th))
                if rest.any():
                    assert sense(rec.poses, near_model).in_fov[rest].all()
                    held += int(rest.sum())
        r = np.hypot(world.poses[0] - sc.target[0], world.poses[1] - sc.target[1])
        return int((r <= sc.gains.R_th).sum()), held

    inside_hold, held = rollout(TIGHT_GTERNAL, True)
    assert held > 0                                    # the hold happened in this run
    inside_plain, _ = rollout(dataclasses.replace(TIGHT_GTERNAL, ring_hold=False), False)
    assert inside_hold > inside_plain                  # 19 against 13 of 20 at 90 s (seed 105)


def test_exit_turn_hand_values():
    k = 0.6
    u = np.array([k, -k, k, k, -k])
    steering = np.array([True, True, True, False, True])
    inside = np.array([False, False, True, False, False])
    was = np.array([True, True, True, True, False])
    left = np.zeros(5, dtype=np.int64)
    sign = np.zeros(5)
    # agents 0 and 1 leave the ring while steering: they commit to their turn's sign; 2 is
    # still inside, 3 is blocked (not steering), 4 was outside already
    u1, left, sign = exit_turn(u, steering, inside, was, left, sign, 3)
    np.testing.assert_array_equal(u1, u)
    assert left.tolist() == [2, 2, 0, 0, 0] and sign.tolist() == [1, -1, 0, 0, 0]
    # next step the delayed bits ask for the other sign: the committed ones keep theirs
    u2, left, sign = exit_turn(-u, steering, np.zeros(5, bool), np.zeros(5, bool), left, sign, 3)
    assert u2.tolist() == [k, -k, -k, -k, k]
    assert left.tolist() == [1, 1, 0, 0, 0]
    # a committed step is used up in BLOCKED too (u untouched there); then the commit is over
    blocked = np.array([False, True, True, True, True])
    u3, left, sign = exit_turn(-u, blocked, np.zeros(5, bool), np.zeros(5, bool), left, sign, 3)
    assert u3.tolist() == [-k, -k, -k, -k, k] and left.tolist() == [0, 0, 0, 0, 0]
    u4, left, _ = exit_turn(-u, steering, np.zeros(5, bool), np.zeros(5, bool), left, sign, 3)
    np.testing.assert_array_equal(u4, -u)


def test_exit_turn_off_is_the_plain_law_and_reset_forgets_it():
    rng = np.random.default_rng(3)
    n = 30
    plain, off = TightController(G, n, P), TightController(G, n, dataclasses.replace(
        P, exit_turn_steps=0))
    on = TightController(G, n, dataclasses.replace(P, exit_turn_steps=5))
    diverged = committed = False
    for step in range(200):
        fov = rng.random(n) < 0.3
        m = meas(np.where(rng.random(n) < 0.5, -1, 1), fov,
                 np.where(fov, np.where(rng.random(n) < 0.5, -1, 1), 0), rng.random(n) < 0.5)
        nf = fov & (rng.random(n) < 0.3)
        near = meas(m.sgn_theta_dot, nf, np.where(nf, np.where(rng.random(n) < 0.5, -1, 1), 0),
                    m.inside_target)
        a, b, c = (x.step(m, 0.05 * step, near) for x in (plain, off, on))
        np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(a[0], c[0])         # the exit turn never changes v
        assert np.all(np.abs(c[1]) == np.abs(a[1]))       # nor |u|
        diverged |= bool(np.any(c[1] != a[1]))
        committed |= bool(on.exit_left.any())
    assert diverged and committed
    on.reset()
    assert not on.exit_left.any() and not on.was_inside.any() and not on.exit_sign.any()


@pytest.mark.parametrize("bad", [-1, 1.5, True, "3"])
def test_exit_turn_steps_validated(bad):
    with pytest.raises(ValueRangeError, match="exit_turn_steps"):
        TightParams(near_range=0.75, creep_speed=0.6, exit_turn_steps=bad)


@pytest.mark.slow
@pytest.mark.ci_slow  # four 20 s rollouts: CI runs it in the slow subset
def test_exit_turn_methods_same_on_both_back_ends():
    # the filtered law with the exit turn, and the compiled back end (its filter kernel):
    # the same metrics as numpy (where numba's libm agrees, as for the other methods)
    pytest.importorskip("numba")
    from dataclasses import replace as _replace

    from robotarium_agg.sim import numba_path
    from robotarium_agg.studies.robustness import RobustnessRun, simulate
    if not numba_path.libm_agrees():
        pytest.skip("numba's sin/cos/exp differ from numpy's here: whole runs not compared")
    for method in ("ours_exit", "ours_filtered_exit"):
        run = RobustnessRun("latency", 2.0, method, 20, 1, 20.0)
        a, b = simulate(run), simulate(_replace(run, backend="numba"))
        assert all(a[k] == b[k] or (math.isnan(a[k]) and math.isnan(b[k])) for k in a), method


@pytest.mark.slow
@pytest.mark.ci_slow  # two 150 s rollouts: CI runs it in the slow subset
def test_exit_turn_keeps_the_agents_that_one_step_of_latency_loses():
    # docs/robustness.md, "latency": at one step of latency, N = 20, seed 0, the tight law loses
    # agents to the zigzag escape; with the exit turn every agent stays in the aggregate
    from robotarium_agg.studies.robustness import RobustnessRun, simulate
    assert TIGHT_EXIT.exit_turn_steps > 0
    plain = simulate(RobustnessRun("latency", 1.0, "ours", 20, 0, 150.0))
    exit_ = simulate(RobustnessRun("latency", 1.0, "ours_exit", 20, 0, 150.0))
    assert plain["largest_cluster_fraction"] < 0.9 and plain["final_mean_distance"] > 10.0
    assert exit_["largest_cluster_fraction"] >= 0.9 and exit_["final_mean_distance"] < 5.0
    assert exit_["collisions"] == 0 and exit_["success"] == 1
