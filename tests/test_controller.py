"""The switched controller (section III): laws (2), (6), (20), mode switching, and the Lyapunov
functions (4), (10), (11).  Hand-computed values from Table I's simulation row
(v_max = 2, kappa = beta = 0.6, k = 8.6, lam = 2.1)."""

from __future__ import annotations

import inspect
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robotarium_agg.core.controller import (
    ENGAGED,
    FREE,
    HOME,
    SwarmController,
    engaged_speed,
    engaged_turn_rate,
    free_speed,
    free_turn_rate,
)
from robotarium_agg.core.errors import ShapeError, ValueRangeError
from robotarium_agg.core.gains import TABLE_I_SIMULATION, TABLE_I_TESTBED
from robotarium_agg.core.metrics import engaged_lyapunov, free_lyapunov, lyapunov
from robotarium_agg.core.sensing import SensorModel, SignMeasurements, sense, sense_detailed

G = TABLE_I_SIMULATION


def meas(sgn_td, in_fov, sgn_delta, inside=None):
    """A SignMeasurements from plain lists."""
    n = len(sgn_td)
    return SignMeasurements(sgn_theta_dot=np.array(sgn_td, np.int8), in_fov=np.array(in_fov, bool),
                            sgn_delta=np.array(sgn_delta, np.int8),
                            inside_target=np.zeros(n, bool) if inside is None else np.array(inside, bool))


# ------------------------------------------------------------------------------------------
# The laws, hand-computed
# ------------------------------------------------------------------------------------------


def test_free_turn_rate_eq2():
    """Eq. (2): u = kappa sgn(theta_dot); kappa = 0.6 gives +/-0.6 rad/s."""
    u = free_turn_rate(np.array([1, -1], np.int8), 0.6)
    np.testing.assert_allclose(u, [0.6, -0.6])
    np.testing.assert_allclose(free_turn_rate(np.array([1, 1], np.int8), np.array([0.6, 0.45])),
                               [0.6, 0.45])


@pytest.mark.parametrize(
    ("s_td", "s_d", "u"),
    [(1, 1, 0.6 - 8.6), (1, -1, 0.6 + 8.6), (-1, 1, -0.6 - 8.6), (-1, -1, -0.6 + 8.6)],
)
def test_engaged_turn_rate_eq6(s_td, s_d, u):
    """Eq. (6): u = beta sgn(theta_dot) - k sgn(delta): -8.0, 9.2, -9.2, 8.0 rad/s."""
    out = engaged_turn_rate(np.array([s_td], np.int8), np.array([s_d], np.int8), 0.6, 8.6)
    assert out[0] == pytest.approx(u)


@pytest.mark.parametrize(("dt", "v"), [(0.0, 2.0), (0.5, 2.0 - 0.5 * 2.1), (0.9, 2.0 - 0.9 * 2.1),
                                       (2.0 / 2.1, 0.0), (1.0, 0.0), (100.0, 0.0)])
def test_engaged_speed_eq6(dt, v):
    """Eq. (6): v = max(v(t_e) - (t - t_e) lam, 0), v(t_e) = 2, lam = 2.1: 0.95 m/s at 0.5 s,
    clamped at 0 from 2/2.1 = 0.952 s on (never negative, v >= 0 in section II-A)."""
    out = engaged_speed(3.0 + dt, np.array([3.0]), np.array([2.0]), 2.1)
    assert out[0] == pytest.approx(v, abs=1e-12)
    assert out[0] >= 0.0


def test_free_speed_eq20():
    """Eq. (20) with v_p = v_bar = 2, v(t_f) = 0.5: v(t_f) = 0.5 (continuous at t_f),
    v(t_f + ln 2) = 2 - 1.5/2 = 1.25, and v -> v_max = 2."""
    t_f, v_f = np.array([1.0]), np.array([0.5])
    assert free_speed(1.0, t_f, v_f, 2.0)[0] == pytest.approx(0.5)
    assert free_speed(1.0 + math.log(2.0), t_f, v_f, 2.0)[0] == pytest.approx(1.25)
    assert free_speed(1.0 + 50.0, t_f, v_f, 2.0)[0] == pytest.approx(2.0)
    # the paper's form, v_p (1 - (v_bar - v(t_f)) / v_bar e^{-(t - t_f)})
    t = 1.7
    paper = 2.0 * (1 - (2.0 - 0.5) / 2.0 * math.exp(-(t - 1.0)))
    assert free_speed(t, t_f, v_f, 2.0)[0] == pytest.approx(paper)
    assert free_speed(1.0 + 0.7, t_f, v_f, 2.0, rate=2.0)[0] == pytest.approx(2 - 1.5 * math.exp(-1.4))


@settings(max_examples=100, deadline=None)
@given(v_f=st.floats(0.0, 2.0), dts=st.lists(st.floats(0.0, 20.0), min_size=2, max_size=6))
def test_free_speed_monotone_to_v_max(v_f, dts):
    """Remark 1: eq. (20) regains speed monotonically and never exceeds v_max = v_bar_i."""
    ts = np.sort(np.array(dts))
    v = np.array([free_speed(t, np.array([0.0]), np.array([v_f]), 2.0)[0] for t in ts])
    assert np.all(np.diff(v) >= -1e-15)
    assert np.all(v <= 2.0 + 1e-15) and np.all(v >= v_f - 1e-15)


# ------------------------------------------------------------------------------------------
# Mode switching and memory (t_e, v(t_e), t_f, v(t_f))
# ------------------------------------------------------------------------------------------


def test_free_to_engaged_records_t_e_and_v_te():
    """Eq. (6): on entering the engaged subsystem at t_e, the agent remembers t_e and v(t_e), then
    decelerates at lam; on leaving at t_f, eq. (20) starts from v(t_f)."""
    c = SwarmController(G, 1)
    free = meas([1], [False], [0])
    eng = meas([1], [True], [1])
    cmd = c.step(free, 0.0)
    assert c.state.mode[0] == FREE
    np.testing.assert_allclose(cmd[:, 0], [2.0, 0.6])
    cmd = c.step(eng, 0.2)  # enters engaged: t_e = 0.2, v(t_e) = 2.0
    assert c.state.mode[0] == ENGAGED
    assert c.state.t_switch[0] == 0.2 and c.state.v_switch[0] == 2.0
    np.testing.assert_allclose(cmd[:, 0], [2.0, 0.6 - 8.6])
    cmd = c.step(eng, 0.6)
    np.testing.assert_allclose(cmd[:, 0], [2.0 - 0.4 * 2.1, 0.6 - 8.6])
    assert c.state.t_switch[0] == 0.2  # no re-entry while engaged
    v_tf = cmd[0, 0]
    cmd = c.step(free, 0.8)  # leaves: t_f = 0.8, v(t_f) = last speed
    assert c.state.mode[0] == FREE
    assert c.state.t_switch[0] == 0.8 and c.state.v_switch[0] == pytest.approx(v_tf)
    assert cmd[0, 0] == pytest.approx(v_tf)  # eq. (20) is continuous at t_f
    cmd = c.step(free, 0.8 + math.log(2.0))
    assert cmd[0, 0] == pytest.approx(2.0 - (2.0 - v_tf) / 2)
    cmd = c.step(eng, 5.0)  # re-enters engaged with the recovered speed
    assert c.state.t_switch[0] == 5.0
    assert c.state.v_switch[0] == pytest.approx(2.0 - (2.0 - v_tf) / 2)


def test_engaged_speed_reaches_zero_and_turns_on():
    """Category 2 of Theorem 1: an agent engaged long enough has v = 0 and u != 0."""
    c = SwarmController(G, 1)
    eng = meas([-1], [True], [1])
    c.step(eng, 0.0)
    cmd = c.step(eng, 1.0)
    assert cmd[0, 0] == 0.0
    assert cmd[1, 0] == pytest.approx(-0.6 - 8.6)


def test_home_stops_and_enter_ring_keeps_moving():
    """Section IV-A: an agent inside R_th stops, v = u = 0 (category 1).  With enter_ring=True
    (the 500-agent run) it keeps following the switched law."""
    m = meas([1, -1], [False, True], [0, 1], inside=[True, True])
    c = SwarmController(G, 2)
    cmd = c.step(m, 0.0)
    np.testing.assert_array_equal(cmd, np.zeros((2, 2)))
    np.testing.assert_array_equal(c.state.mode, [HOME, HOME])
    cmd = c.step(m, 5.0)
    np.testing.assert_array_equal(cmd, np.zeros((2, 2)))
    c2 = SwarmController(G, 2, enter_ring=True)
    cmd2 = c2.step(m, 0.0)
    np.testing.assert_allclose(cmd2, [[2.0, 2.0], [0.6, -0.6 - 8.6]])
    np.testing.assert_array_equal(c2.state.mode, [FREE, ENGAGED])


def test_home_from_engaged_records_switch():
    """Entering HOME from ENGAGED is a switch like any other (time and speed recorded)."""
    c = SwarmController(G, 1)
    c.step(meas([1], [True], [1]), 0.0)
    c.step(meas([1], [True], [1], inside=[True]), 0.3)
    assert c.state.mode[0] == HOME and c.state.t_switch[0] == 0.3
    assert c.state.v[0] == 0.0


def test_heterogeneous_gains():
    """Per-agent gains (a heterogeneous swarm): each agent uses its own kappa, beta, k, lam, v_max."""
    slow = TABLE_I_SIMULATION.replace(v_max=1.0, kappa=0.3, beta=0.3, k=9.0, lam=3.0, v_bar=2.0)
    c = SwarmController([G, slow], 2)
    np.testing.assert_array_equal(c.gains.v_max, [2.0, 1.0])
    cmd = c.step(meas([1, 1], [False, False], [0, 0]), 0.0)
    np.testing.assert_allclose(cmd, [[2.0, 1.0], [0.6, 0.3]])
    cmd = c.step(meas([1, 1], [True, True], [-1, -1]), 0.1)
    cmd = c.step(meas([1, 1], [True, True], [-1, -1]), 0.3)
    np.testing.assert_allclose(cmd, [[2.0 - 0.2 * 2.1, 1.0 - 0.2 * 3.0], [0.6 + 8.6, 0.3 + 9.0]])
    with pytest.raises(ShapeError, match="gains"):
        SwarmController([G, slow], 3)


def test_initial_speed_and_reset():
    """v0 sets the initial speed (validated); reset() returns agents to a fresh FREE state."""
    c = SwarmController(G, 2, v0=0.0)
    cmd = c.step(meas([1, 1], [False, False], [0, 0]), 0.0)
    np.testing.assert_allclose(cmd[0], [0.0, 0.0])
    cmd = c.step(meas([1, 1], [False, False], [0, 0]), math.log(2.0))
    np.testing.assert_allclose(cmd[0], [1.0, 1.0])  # eq. (20) from 0
    c.step(meas([1, 1], [True, True], [1, 1]), 2.0)
    c.reset(np.array([1]), t=2.0)
    np.testing.assert_array_equal(c.state.mode, [ENGAGED, FREE])
    assert c.state.v[1] == 2.0
    with pytest.raises(ValueRangeError, match="v0"):
        SwarmController(G, 2, v0=3.0)


def test_time_must_not_go_back():
    """Memory of t_e makes the law time-dependent: time going backwards is refused."""
    c = SwarmController(G, 1)
    c.step(meas([1], [False], [0]), 1.0)
    c.step(meas([1], [False], [0]), 1.0)  # equal is fine
    with pytest.raises(ValueRangeError, match="t"):
        c.step(meas([1], [False], [0]), 0.5)
    with pytest.raises(ValueRangeError, match="t"):
        c.step(meas([1], [False], [0]), float("nan"))


# ------------------------------------------------------------------------------------------
# The controller sees only the sign record (no communication, no global positioning)
# ------------------------------------------------------------------------------------------


def test_step_signature_is_meas_and_t_only():
    """Section II-E: the only inputs are the measurements of section II-D and time."""
    params = list(inspect.signature(SwarmController.step).parameters)
    assert params == ["self", "meas", "t"]


@pytest.mark.parametrize("bad", [np.zeros((3, 2)), np.zeros((2, 2)), [[1, 1]], None])
def test_step_refuses_poses(bad):
    """Passing a pose array (or anything but SignMeasurements) raises ShapeError."""
    c = SwarmController(G, 2)
    with pytest.raises(ShapeError, match="meas"):
        c.step(bad, 0.0)  # type: ignore[arg-type]


def test_step_refuses_wrong_n():
    """Measurements of the wrong number of agents are refused."""
    with pytest.raises(ShapeError, match="meas"):
        SwarmController(G, 3).step(meas([1], [False], [0]), 0.0)


def test_same_signs_from_different_worlds_give_same_commands():
    """Two different worlds (different positions, distances, bearings, distances to O) that
    yield the same SignMeasurements produce bit-identical command sequences."""
    model = SensorModel.from_gains(G)
    # world A: neighbour 0.94 m ahead-right, agents 20 m from O; world B: 2.4 m away at 80 deg
    # to the right, agents 50 m from O on the other side, rotated
    a = np.array([[20.0, 20.5], [0.0, 0.8], [math.pi / 2 + 0.1, 0.0]])
    phi = math.radians(-80)
    b0 = np.array([-50.0, -3.0, -math.pi / 2 + 0.2])
    b = np.array([[b0[0], b0[0] + 2.4 * math.cos(b0[2] + phi)],
                  [b0[1], b0[1] + 2.4 * math.sin(b0[2] + phi)], [b0[2], 2.5]])
    da, db = sense_detailed(a, model), sense_detailed(b, model)
    assert not np.allclose(da.distance, db.distance, equal_nan=True)
    assert not np.allclose(da.R, db.R)
    for f in ("sgn_theta_dot", "in_fov", "sgn_delta", "inside_target"):
        np.testing.assert_array_equal(getattr(da.measurements, f), getattr(db.measurements, f))
    assert da.measurements.in_fov[0]  # the scene is not trivial
    ca, cb = SwarmController(G, 2), SwarmController(G, 2)
    for t in (0.0, 0.1, 0.35, 1.0):
        np.testing.assert_array_equal(ca.step(da.measurements, t), cb.step(db.measurements, t))


def test_controller_does_not_write_measurements():
    """The measurement arrays handed to the controller are read-only."""
    m = sense(np.array([[0.0, 1.0], [0.0, 0.0], [0.0, 0.0]]), SensorModel.from_gains(G))
    for f in ("sgn_theta_dot", "in_fov", "sgn_delta", "inside_target"):
        assert not getattr(m, f).flags.writeable
    before = [getattr(m, f).copy() for f in ("sgn_theta_dot", "in_fov", "sgn_delta")]
    SwarmController(G, 2).step(m, 0.0)
    for arr, f in zip(before, ("sgn_theta_dot", "in_fov", "sgn_delta")):
        np.testing.assert_array_equal(getattr(m, f), arr)


# ------------------------------------------------------------------------------------------
# Lyapunov functions (4), (10), (11)
# ------------------------------------------------------------------------------------------


def test_free_lyapunov_eq4():
    """Eq. (4): V_f = 1 + cos(alpha - theta): 0 heading straight at O, 2 straight away, 1 across."""
    theta = 0.3
    v = free_lyapunov(np.array([theta + math.pi, theta, theta + math.pi / 2]), np.full(3, theta))
    np.testing.assert_allclose(v, [0.0, 2.0, 1.0], atol=1e-15)


def test_engaged_lyapunov_eqs_10_11():
    """Eqs. (10)-(11): V_e = 1 + cos(alpha - theta) + gamma (cos(delta) - cos(delta_c)).
    With alpha - theta = pi/2, delta = 0, delta_c = 85 deg, gamma = 2: 1 + 2 (1 - cos 85 deg)."""
    dc = math.radians(85)
    v = engaged_lyapunov(np.array([math.pi / 2]), np.array([0.0]), np.array([0.0]), dc, gamma=2.0)
    assert v[0] == pytest.approx(1.0 + 2.0 * (1.0 - math.cos(dc)))
    # V_rep = 0 on the cone edge: V_e = V_f there (Theorem 1 proof, step (ii))
    for d in (dc, -dc):
        ve = engaged_lyapunov(np.array([1.0]), np.array([0.2]), np.array([d]), dc, gamma=3.0)
        assert ve[0] == pytest.approx(free_lyapunov(np.array([1.0]), np.array([0.2]))[0])
    # V_rep > 0 inside the cone (cos decreasing on [0, pi/2]), so V_e > V_f
    ve = engaged_lyapunov(np.array([1.0]), np.array([0.2]), np.array([0.5]), dc, gamma=1.5)
    assert ve[0] > free_lyapunov(np.array([1.0]), np.array([0.2]))[0]


@pytest.mark.parametrize("gamma", [1.0, 0.5, 0.0, -1.0, float("nan")])
def test_gamma_at_most_one_refused(gamma):
    """Eq. (19) needs gamma > 1 (the paper's (10) says gamma > 0; the proof needs more)."""
    with pytest.raises(ValueRangeError, match="gamma"):
        engaged_lyapunov(np.array([0.0]), np.array([0.0]), np.array([0.0]), 1.0, gamma=gamma)


def test_lyapunov_selects_by_mode():
    """The active function: V_e for engaged agents, V_f otherwise (section III-C)."""
    mode = np.array([FREE, ENGAGED, HOME], np.int8)
    a, th, d = np.array([0.0, 0.0, 0.0]), np.zeros(3), np.array([np.nan, 0.2, np.nan])
    v = lyapunov(mode, a, th, d, math.radians(85), gamma=2.0)
    np.testing.assert_allclose(v[[0, 2]], [2.0, 2.0])
    assert v[1] == pytest.approx(2.0 + 2.0 * (math.cos(0.2) - math.cos(math.radians(85))))


def test_testbed_gains_in_controller():
    """Testbed row: free u = +/-0.45, engaged u in {-3.45, -2.55, 2.55, 3.45} rad/s."""
    c = SwarmController(TABLE_I_TESTBED, 4)
    c.step(meas([1, -1, 1, -1], [False] * 4, [0] * 4), 0.0)
    cmd = c.step(meas([1, 1, -1, -1], [True] * 4, [1, -1, 1, -1]), 0.1)
    np.testing.assert_allclose(cmd[1], [0.45 - 3.0, 0.45 + 3.0, -0.45 - 3.0, -0.45 + 3.0])
    np.testing.assert_allclose(cmd[0], [0.1] * 4)


def test_heterogeneous_swarm_requires_the_swarms_v_bar() -> None:
    """Remark 2: (8), (9) use v_bar = max_i v_max_i; a slow agent whose gains ignore it is refused."""
    from robotarium_agg.core.errors import GainError
    from robotarium_agg.core.gains import TABLE_I_SIMULATION

    fast = TABLE_I_SIMULATION
    slow_unaware = fast.replace(v_max=1.0)  # v_bar defaults to its own 1.0 m/s < 2.0 m/s
    with pytest.raises(GainError, match="Remark 2") as info:
        SwarmController([fast, slow_unaware], 2)
    assert info.value.required == 2.0 and info.value.given == 1.0
    slow_aware = fast.replace(v_max=1.0, v_bar=2.0)
    ctrl = SwarmController([fast, slow_aware], 2)
    assert list(ctrl.gains.v_max) == [2.0, 1.0]


def test_authors_speed_recovery_hand_values():
    """The authors' code: v <- 0.2 v + 0.8 v_bar once per 0.05 s step."""
    from robotarium_agg.core.controller import authors_free_speed
    assert authors_free_speed(np.array([0.0]), 2.0, 0.05)[0] == pytest.approx(1.6)
    assert authors_free_speed(np.array([0.0]), 2.0, 0.10)[0] == pytest.approx(1.92)
    assert authors_free_speed(np.array([1.0]), 2.0, 0.05)[0] == pytest.approx(1.8)


def test_authors_speed_recovery_in_the_controller():
    from robotarium_agg.core.errors import OptionError
    from robotarium_agg.core.sensing import SignMeasurements
    g = TABLE_I_SIMULATION
    with pytest.raises(OptionError, match="speed_recovery"):
        SwarmController(g, 1, speed_recovery="fast")

    def m(in_fov: bool) -> SignMeasurements:
        return SignMeasurements(np.array([1], np.int8), np.array([in_fov]),
                                np.array([1 if in_fov else 0], np.int8), np.array([False]))

    for law, expect in (("eq20", 2.0 - 2.0 * np.exp(-0.05)), ("authors", 1.6)):
        c = SwarmController(g, 1, speed_recovery=law)
        c.step(m(True), 0.0)
        v = 2.0
        t = 0.0
        while v > 0.0:            # brake to rest in the engaged mode (eq. 6)
            t += 0.05
            v = float(c.step(m(True), t)[0, 0])
        t += 0.05
        assert float(c.step(m(False), t)[0, 0]) == pytest.approx(0.0 if law == "eq20" else 1.6)
        t += 0.05
        assert float(c.step(m(False), t)[0, 0]) == pytest.approx(expect if law == "eq20"
                                                                 else 1.92)
