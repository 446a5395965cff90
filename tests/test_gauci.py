"""Gauci et al.'s baseline (baselines/gauci.py) against hand values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robotarium_agg.baselines.gauci import (
    EPUCK,
    GauciParams,
    GauciSim,
    gauci_commands,
    line_of_sight,
    resolve_contacts,
)
from robotarium_agg.core.errors import ValueRangeError


def test_commands_reproduce_the_epuck_constants():
    """x* = (-0.7, -1, 1, -1) on the e-puck: omega_0 = -0.753 rad/s, R = 14.45 cm, omega_1 = -5.02."""
    p = GauciParams(radius=EPUCK["radius"], wheel_separation=EPUCK["wheel_separation"],
                    wheel_speed=EPUCK["wheel_speed"])
    v, w = gauci_commands(np.array([False, True]), p)
    assert v[0] == pytest.approx(-0.85 * 0.128)
    assert w[0] == pytest.approx(-0.3 * 0.128 / 0.051)
    assert w[0] == pytest.approx(-0.753, abs=1e-3)
    assert abs(v[0] / w[0]) == pytest.approx(0.1445, abs=1e-4)
    assert v[1] == 0.0 and w[1] == pytest.approx(-5.02, abs=1e-2)


def test_paper_scale():
    p = GauciParams.paper_scale(d_phi=0.5, v_max=2.0)
    assert p.radius == 0.25
    assert p.wheel_separation == pytest.approx(0.25 * 0.051 / 0.037)
    v, w = gauci_commands(np.array([False]), p)
    assert v[0] == pytest.approx(-1.7)
    # rates scale by (speed scale) / (length scale) = (2 / 0.128) / (0.25 / 0.037)
    assert w[0] == pytest.approx(-0.3 * 0.128 / 0.051 * (2 / 0.128) / (0.25 / 0.037))
    with pytest.raises(ValueRangeError, match="wheels"):
        GauciParams(0.25, 0.3, 2.0, wheels=(0.0, 0.0, 2.0, 0.0))


def test_line_of_sight_hand_geometry():
    # agent 0 at O facing +x; agent 1 at (5, 0.2) (hit: perp 0.2 <= r); agent 2 at (-5, 0) behind
    # agent 3 at (3, 0.3) facing -x (the ray from it passes 0.3 from agent 0: a miss at r = 0.25)
    poses = np.array([[0.0, 5.0, -5.0, 3.0], [0.0, 0.2, 0.0, 0.3],
                      [0.0, math.pi / 2, 0.0, math.pi]])
    seen = line_of_sight(poses, 0.25)
    assert seen.tolist() == [True, False, True, False]
    # with a range: the ray meets the disc's near edge at along - sqrt(r^2 - perp^2):
    # agent 0 -> 1: 5 - 0.15 = 4.85 m; agent 2 -> 0: 5 - 0.25 = 4.75 m
    assert line_of_sight(poses, 0.25, sensor_range=4.9).tolist() == [True, False, True, False]
    assert line_of_sight(poses, 0.25, sensor_range=4.8).tolist() == [False, False, True, False]
    assert not line_of_sight(poses, 0.25, sensor_range=4.7).any()
    assert line_of_sight(poses, 0.25, sensor_range=100.0).tolist() == seen.tolist()
    rng = np.random.default_rng(2)
    p = np.vstack([rng.uniform(-20, 20, (2, 300)), rng.uniform(-math.pi, math.pi, 300)])
    assert np.array_equal(line_of_sight(p, 0.25), line_of_sight(p, 0.25, sensor_range=1e3))
    assert np.array_equal(line_of_sight(p, 0.25), line_of_sight(p, 0.25, block=7))


def test_resolve_contacts():
    x, sweeps = resolve_contacts(np.array([[0.0, 0.3], [0.0, 0.0]]), 0.25)
    assert x[0].tolist() == pytest.approx([-0.1, 0.4], abs=1e-5)   # half the overlap each
    assert sweeps == 1
    rng = np.random.default_rng(0)
    x, sweeps = resolve_contacts(rng.uniform(0, 4, (2, 30)), 0.25)
    assert sweeps < 50
    from robotarium_agg.core.metrics import min_pair_distance
    assert min_pair_distance(x) >= 0.5 - 1e-6


@pytest.mark.slow
@pytest.mark.ci_slow  # a long rollout: CI runs it in the slow subset
def test_sim_deterministic_and_no_overlap():
    rng = np.random.default_rng(4)
    poses = np.vstack([rng.uniform(-5, 5, (2, 20)), rng.uniform(-math.pi, math.pi, 20)])
    poses[:2], _ = resolve_contacts(poses[:2], 0.25)
    p = GauciParams.paper_scale(0.5, 2.0)
    a, b = GauciSim(poses, p, 0.02), GauciSim(poses, p, 0.02)
    from robotarium_agg.core.aggregation_metrics import second_moment
    u0 = second_moment(poses[:2], 0.25)
    for _ in range(500):
        a.step()
        b.step()
    assert np.array_equal(a.poses, b.poses)
    from robotarium_agg.core.metrics import min_pair_distance
    assert min_pair_distance(a.poses[:2]) >= 0.5 - 1e-3   # touching, <= 1 mm residual overlap
    assert second_moment(a.poses[:2], 0.25) < u0      # it aggregates (10 s)
