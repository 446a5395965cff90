"""The neighbour list (Verlet list with a skin) and the cone kernel that uses it.

Its results must be bit-identical to the reference k-d tree kernel, which builds a tree every
call: the same distances, bearings, nearest neighbours and minimum pair distance.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from sensing_cases import sensing_case  # tests/sensing_cases.py, on sys.path as pytest runs tests/

from robotarium_agg.core import neighbours, sensing
from robotarium_agg.core.errors import ValueRangeError
from robotarium_agg.core.gains import TABLE_I_SIMULATION as G
from robotarium_agg.core.neighbours import NeighbourList
from robotarium_agg.sim.world import SwarmSim, spawn_annulus


def _both(xy, alpha, d_c, delta_c, nl, min_pair=True):
    ref = sensing._nearest_agent_kdtree(xy, alpha, d_c, delta_c, float(d_c.max()),
                                        min_pair=min_pair)
    new = sensing._nearest_agent_listed(xy, alpha, d_c, delta_c, nl, min_pair=min_pair)
    return ref, new


def _assert_same(ref, new):
    for a, b in zip(ref[:3], new[:3], strict=True):
        np.testing.assert_array_equal(a, b)
    assert (math.isnan(ref[3]) and math.isnan(new[3])) or ref[3] == new[3]


@pytest.mark.parametrize("uniform", [True, False])
def test_listed_kernel_bit_identical_along_random_walks(uniform):
    rng = np.random.default_rng(4)
    for _ in range(6):
        n = int(rng.integers(2, 400))
        xy = rng.uniform(0.0, math.sqrt(n) * 1.5, (2, n))
        alpha = rng.uniform(-math.pi, math.pi, n)
        d_c = np.full(n, 2.5) if uniform else rng.uniform(1.0, 2.5, n)
        delta_c = np.full(n, math.radians(85.0)) if uniform else rng.uniform(0.1, math.pi, n)
        nl = NeighbourList(float(d_c.max()), 0.8)
        for _ in range(25):  # moves of up to 0.1 m per step: rebuilds now and then
            _assert_same(*_both(xy, alpha, d_c, delta_c, nl))
            xy = xy + rng.uniform(-0.1, 0.1, xy.shape)
            alpha = np.mod(alpha + rng.normal(0, 0.3, n) + math.pi, 2 * math.pi) - math.pi
        assert 1 <= nl.builds < 25


def test_listed_kernel_edge_cases():
    """Coincident agents, bearings exactly on the cone edge, agents on a line (signed zeros),
    no neighbour in range, fewer than two agents."""
    d_c = np.full(5, 1.0)
    delta_c = np.full(5, math.pi / 2)
    xy = np.array([[0.0, 0.0, 1.0, 0.0, -1.0], [0.0, 0.0, 0.0, 1.0, 0.0]])
    for alpha in (np.zeros(5), np.full(5, math.pi / 2), np.full(5, math.pi), np.full(5, -math.pi)):
        _assert_same(*_both(xy, alpha, d_c, delta_c, NeighbourList(1.0, 0.5)))
    far = xy * 10.0
    _assert_same(*_both(far, np.zeros(5), d_c, delta_c, NeighbourList(1.0, 0.5)))
    one = np.zeros((2, 1))
    _assert_same(*_both(one, np.zeros(1), d_c[:1], delta_c[:1], NeighbourList(1.0, 0.5)))


def test_listed_min_pair_when_no_pair_is_listed():
    """The closest pair beyond radius + skin: the kernel asks a tree, as the reference does."""
    xy = np.array([[0.0, 10.0, 25.0], [0.0, 0.0, 0.0]])
    ref, new = _both(xy, np.zeros(3), np.full(3, 2.5), np.full(3, 1.0), NeighbourList(2.5, 1.0))
    _assert_same(ref, new)
    assert new[3] == 10.0


def test_sense_prepared_refuses_a_too_small_list():
    prep = sensing.prepare(sensing.SensorModel.from_gains(G), 200)
    poses = np.vstack([np.random.default_rng(0).uniform(0, 50, (2, 200)), np.zeros(200)])
    with pytest.raises(ValueRangeError, match="neighbours"):
        sensing.sense_prepared(poses, prep, method="kdtree", neighbours=NeighbourList(1.0, 0.5))


@pytest.mark.parametrize("state", ["spawn", "packed"])
def test_swarm_sim_with_the_list_replays_the_reference_bit_for_bit(state):
    rng = np.random.default_rng(11)
    if state == "spawn":
        poses = spawn_annulus(400, 20.0, 60.0, rng, min_spacing=2.5, sector=(0.0, math.pi))
    else:
        poses = spawn_annulus(400, 0.0, 26.0, rng, min_spacing=1.8)
    ref = SwarmSim(G, poses, sensing_method="kdtree", neighbour_skin=None)
    cur = SwarmSim(G, poses, sensing_method="kdtree")
    for _ in range(150):
        a, b = ref.step(), cur.step()
        np.testing.assert_array_equal(a.poses, b.poses)
        np.testing.assert_array_equal(a.commands, b.commands)
        np.testing.assert_array_equal(a.detail.nearest, b.detail.nearest)
        np.testing.assert_array_equal(a.detail.bearing, b.detail.bearing)
        assert a.min_pair == b.min_pair
    assert cur.policy.neighbours is not None and 1 < cur.policy.neighbours.builds < 150


def test_neighbour_skin_is_validated():
    poses = np.zeros((3, 2))
    poses[0, 1] = 5.0
    with pytest.raises(ValueRangeError, match="neighbour_skin"):
        SwarmSim(G, poses, neighbour_skin=-1.0)


@pytest.mark.parametrize("turns", [0.0, 1.0, 40.0])
def test_listed_kernel_bit_identical_with_unwrapped_headings(turns):
    """Headings on the cone's edges (a grid of positions, headings at multiples of 45 deg),
    with and without whole turns added, against the k-d tree kernel."""
    rng = np.random.default_rng(9)
    n = 300
    xy = np.round(rng.uniform(0.0, 20.0, (2, n)) * 4) / 4        # a grid: offsets at 45 deg
    alpha = np.round(rng.uniform(-math.pi, math.pi, n) / (math.pi / 4)) * (math.pi / 4)
    alpha = alpha + 2 * math.pi * turns
    for delta in (math.pi / 4, math.pi / 2, math.radians(85.0)):
        d_c, delta_c = np.full(n, 2.5), np.full(n, delta)
        _assert_same(*_both(xy, alpha, d_c, delta_c, NeighbourList(2.5, 1.0)))


# --- the cell list ------------------------------------------------------------------------------


@pytest.mark.parametrize("layout", ["random", "grid", "line", "clustered"])
def test_cell_pairs_are_the_tree_pairs(layout):
    """The cell list finds exactly the k-d tree's pairs (each once, i < j), on random points,
    a grid with pairs at exactly the radius, points on one line and coincident clusters."""
    rng = np.random.default_rng(["random", "grid", "line", "clustered"].index(layout))
    for _ in range(6):
        n = int(rng.integers(2, 3000 if layout in ("random", "line") else 600))
        r = float(rng.choice([0.5, 1.0, 2.5]))
        if layout == "random":
            xy = rng.uniform(-30.0, 30.0, (2, n))
        elif layout == "grid":
            xy = np.round(rng.uniform(-10.0, 10.0, (2, n)) / r) * r   # offsets of r, r sqrt 2
        elif layout == "line":
            xy = np.vstack([rng.uniform(-50.0, 50.0, n), np.full(n, -0.0)])
        else:
            xy = rng.normal(0.0, 0.1, (2, n)).round(1) + rng.integers(0, 3, (2, n)) * 7.0
        got = neighbours.cell_pairs(xy, r)
        assert got is not None
        gi, gj = got
        assert np.all(gi < gj)
        ti, tj = neighbours.tree_pairs(xy, r)
        np.testing.assert_array_equal(np.sort(gi * n + gj), np.sort(ti * n + tj))


def test_cell_pairs_decline_a_thin_spread_and_the_list_falls_back_to_the_tree():
    xy = np.array([[0.0, 0.5, 1e6], [0.0, 0.0, 1e6]])
    assert neighbours.cell_pairs(xy, 1.0) is None
    nl = NeighbourList(1.0, 0.5)
    i, j, _ = nl.pairs(xy)
    assert (i.tolist(), j.tolist()) == ([0], [1])


# --- the signs through cross products (sense_prepared with a neighbour list) -----------------




def _assert_same_detail(got, want, what):
    for name in ("nearest", "nearest_obstacle", "distance", "bearing", "theta", "R",
                 "obstacle_distance"):
        g, w = getattr(got, name), getattr(want, name)
        assert g.dtype == w.dtype and g.shape == w.shape, f"{what}: {name}"
        gv = g.view(np.int64) if g.dtype == np.float64 else g
        wv = w.view(np.int64) if w.dtype == np.float64 else w
        np.testing.assert_array_equal(gv, wv, err_msg=f"{what}: {name}")
    for name in ("sgn_theta_dot", "in_fov", "sgn_delta", "inside_target"):
        np.testing.assert_array_equal(getattr(got.measurements, name),
                                      getattr(want.measurements, name), err_msg=f"{what}: {name}")


@pytest.mark.parametrize("band", [None, 1.0])
@pytest.mark.parametrize("case", ["random", "ties"])
def test_listed_signs_equal_the_reference_bit_for_bit(case, band, monkeypatch):
    """sense_prepared with a neighbour list (signs through cross products, bearing, theta and R
    read lazily) against the reference (a k-d tree, every field computed), on a large random
    set and on states full of exact ties; band=1.0 sends every agent through the exact
    fallback."""
    if band is not None:
        monkeypatch.setattr(sensing, "_CROSS_BAND", band)
    rng = np.random.default_rng(5 if case == "random" else 6)
    for trial in range(8):
        p, model = sensing_case(rng, case, trial)
        n = p.shape[1]
        prep = sensing.prepare(model, n)
        nl = NeighbourList(prep.d_c_max, 1.0)
        for step in range(3):
            got, got_mp = sensing.sense_prepared(p, prep, method="kdtree", min_pair=True,
                                                 neighbours=nl)
            assert isinstance(got, sensing._LazyDetail)
            want, want_mp = sensing.sense_prepared(p, prep, method="kdtree", min_pair=True)
            _assert_same_detail(got, want, f"{case} trial {trial} step {step}")
            assert got_mp == want_mp
            p = p.copy()
            p[:2] += rng.normal(0.0, 0.05, (2, n))


def test_listed_signs_fall_back_for_unwrapped_headings_and_obstacles():
    from robotarium_agg.core.obstacles import ObstacleSet, Segment
    rng = np.random.default_rng(8)
    n = 300
    p = np.vstack([rng.uniform(-20.0, 20.0, (2, n)), rng.uniform(-1e5, 1e5, n)])
    prep = sensing.prepare(sensing.SensorModel(d_c=2.5, delta_c=1.0, R_th=5.0), n)
    got, _ = sensing.sense_prepared(p, prep, method="kdtree", neighbours=NeighbourList(2.5, 1.0))
    assert not isinstance(got, sensing._LazyDetail)
    _assert_same_detail(got, sensing.sense_prepared(p, prep, method="kdtree")[0], "unwrapped")
    p[2] = rng.uniform(-math.pi, math.pi, n)
    obs = ObstacleSet([Segment((0.0, -5.0), (0.0, 5.0))])
    got, _ = sensing.sense_prepared(p, prep, obs, method="kdtree",
                                    neighbours=NeighbourList(2.5, 1.0))
    assert not isinstance(got, sensing._LazyDetail)
    _assert_same_detail(got, sensing.sense_prepared(p, prep, obs, method="kdtree")[0], "obstacles")


def test_lazy_detail_reads_replaces_and_pickles_like_the_eager_one():
    import dataclasses
    import pickle
    rng = np.random.default_rng(3)
    n = 400
    p = np.vstack([rng.uniform(-20.0, 20.0, (2, n)), rng.uniform(-math.pi, math.pi, n)])
    prep = sensing.prepare(sensing.SensorModel(d_c=2.5, delta_c=1.0, R_th=5.0), n)
    want, _ = sensing.sense_prepared(p, prep, method="kdtree")
    for how in ("pickle", "replace"):
        got, _ = sensing.sense_prepared(p, prep, method="kdtree",
                                        neighbours=NeighbourList(2.5, 1.0))
        if how == "pickle":
            got = pickle.loads(pickle.dumps(got))
        else:
            got = dataclasses.replace(got, nearest=got.nearest.copy())
        _assert_same_detail(got, want, how)
    with pytest.raises(AttributeError):
        _ = got.no_such_field
