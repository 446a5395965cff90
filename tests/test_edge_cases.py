"""Library edge cases: each is handled or refused with a clear message."""

from __future__ import annotations

import numpy as np
import pytest

from robotarium_agg.core.errors import GainError, ShapeError, ValueRangeError
from robotarium_agg.core.gains import TABLE_I_SIMULATION as G
from robotarium_agg.core.obstacles import Circle, ObstacleSet, Polyline, Segment, polygon
from robotarium_agg.core.sensing import SensorModel, sense
from robotarium_agg.sim.world import SwarmSim, spawn_annulus


def test_empty_swarm_steps_and_reports_nothing():
    sim = SwarmSim(G, np.zeros((3, 0)))
    rec = sim.step()
    assert rec.poses.shape == (3, 0) and rec.commands.shape == (2, 0)
    assert sim.min_pair_ever == np.inf


def test_single_agent_moves_towards_the_target():
    sim = SwarmSim(G, np.array([[20.0], [0.0], [np.pi]]))
    for _ in range(20):
        sim.step()
    assert np.hypot(*sim.poses[:2, 0]) < 20.0


def test_zero_length_segment_is_a_point_obstacle():
    """A zero-length segment is handled: its virtual agent is the point itself."""
    pos = np.array([[3.0, 1.0, 1.0], [4.0, 1.0, -2.0]])
    pts, d = ObstacleSet([Segment((1.0, 1.0), (1.0, 1.0))]).virtual_agents(pos)
    np.testing.assert_allclose(pts[:, :, 0], np.tile([[1.0], [1.0]], (1, 3)))
    np.testing.assert_allclose(d[:, 0], np.hypot(pos[0] - 1.0, pos[1] - 1.0))


def test_zero_area_polygon_is_its_outline():
    """Collinear vertices (closed, zero area) are handled as the segment they span."""
    pos = np.array([[1.0, 5.0], [3.0, -1.0]])
    flat = ObstacleSet([polygon([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])]).virtual_agents(pos)[1]
    seg = ObstacleSet([Segment((0.0, 0.0), (2.0, 0.0))]).virtual_agents(pos)[1]
    np.testing.assert_allclose(flat, seg)


@pytest.mark.parametrize("make, needle", [
    (lambda: polygon([[0, 0], [1, 0]]), "at least 3 vertices"),
    (lambda: Polyline(np.array([[0.0, 0.0]])), "at least 2 vertices"),
    (lambda: Polyline(np.array([[0.0, np.nan], [1.0, 0.0]])), "finite"),
    (lambda: Circle((0.0, 0.0), 0.0), "radius: expected a finite number > 0"),
])
def test_degenerate_obstacles_are_refused(make, needle):
    with pytest.raises((ShapeError, ValueRangeError), match=needle):
        make()


@pytest.mark.parametrize("obstacles", [
    [Segment((5.0, -5.0), (5.0, 5.0))],
    (Segment((5.0, -5.0), (5.0, 5.0)),),
    Segment((5.0, -5.0), (5.0, 5.0)),
])
def test_obstacles_as_a_list_tuple_or_single(obstacles):
    poses = spawn_annulus(6, 20.0, 30.0, np.random.default_rng(0))
    ref = SwarmSim(G, poses, obstacles=ObstacleSet([Segment((5.0, -5.0), (5.0, 5.0))]))
    sim = SwarmSim(G, poses, obstacles=obstacles)
    for _ in range(5):
        a, b = ref.step(), sim.step()
        np.testing.assert_array_equal(a.commands, b.commands)
    m = SensorModel.from_gains(G)
    np.testing.assert_array_equal(sense(poses, m, obstacles).in_fov,
                                  sense(poses, m, ref.obstacles).in_fov)


def test_obstacles_of_the_wrong_kind():
    with pytest.raises(ShapeError, match="obstacles: expected an ObstacleSet"):
        SwarmSim(G, np.zeros((3, 1)), obstacles={"circle": 1})
    with pytest.raises(ShapeError, match=r"obstacles\[1\]: expected a Polyline or Circle"):
        SwarmSim(G, np.zeros((3, 1)), obstacles=[Circle((0, 0), 1.0), "wall"])


@pytest.mark.parametrize("value", [np.float32(2.0), np.float64(2.0), np.int64(2), 2])
def test_numpy_scalar_gains_are_accepted_as_floats(value):
    g = G.replace(v_max=value)
    assert type(g.v_max) is float and g.v_max == 2.0
    assert g == G  # the same gain set as the plain float


@pytest.mark.parametrize("value", ["2.0", True, np.True_, None, [2.0], np.nan, -1.0, 0.0])
def test_bad_gain_values_are_refused(value):
    with pytest.raises(ValueRangeError, match="v_max: expected"):
        G.replace(v_max=value)


@pytest.mark.parametrize("d_c", [0.5, 0.3])
def test_d_c_not_above_d_phi_has_a_plain_message(d_c):
    with pytest.raises(GainError) as ei:
        G.replace(d_c=d_c)
    msg = str(ei.value)
    assert "d_c: expected" in msg and "d_phi = 0.5 m" in msg and f"d_c = {d_c} m" in msg
    assert "> inf" not in msg and ei.value.equation == "9"


def test_spawn_zero_agents():
    assert spawn_annulus(0, 30.0, 60.0, np.random.default_rng(0)).shape == (3, 0)
