"""The Fig. 7 comparison (Shah & Vachhani, RA-L 2019, section IV-C) at reduced size.

30 agents, 40 s, the config's dt = 0.02 s and Table I simulation gains (v_max = 2 m/s,
d_phi = 0.5 m): all four methods start from identical positions, all aggregate, the paper's
controller and the barrier certificate keep every pair at >= d_phi at every step, and the
Gazi-Passino collision count is reported (not asserted zero: [11] has no collision avoidance).
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest

from robotarium_agg.baselines.gazi_passino import gazi_passino_velocity
from robotarium_agg.baselines.leccese import leccese_velocity
from robotarium_agg.core.errors import OptionError, ValueRangeError
from robotarium_agg.core.sensing import SensorModel, sense
from robotarium_agg.studies.comparison import (
    INFORMATION,
    METHODS,
    ComparisonSpec,
    MethodRun,
    _pair_check,
    arrival_times,
    information_table_markdown,
    initial_poses,
    run_comparison,
    run_method,
    series_dict,
    summarize_run,
)

pytest.importorskip("osqp")

SMALL = {
    "gains": "TABLE_I_SIMULATION", "gain_overrides": {"R_th": 5.0}, "dt": 0.02, "duration": 40.0,
    "spawn": {"r_min": 20.0, "r_max": 35.0, "sector_deg": [0.0, 180.0], "min_spacing": 2.5},
    "record_every": 5,
}
SEED = 7


@pytest.fixture(scope="module")
def small() -> tuple[ComparisonSpec, np.ndarray, dict[str, MethodRun]]:
    spec = ComparisonSpec.from_dict(SMALL, n=30)
    poses0, runs = run_comparison(spec, SEED)
    return spec, poses0, runs


def test_spec_uses_common_speed_and_safety_distance():
    spec = ComparisonSpec.from_dict(SMALL, n=30)
    assert spec.v_max == 2.0 and spec.d_phi == 0.5  # Table I, simulation
    gp = spec.gazi_passino.params(spec.v_max, spec.target)
    le = spec.leccese.params(spec.v_max, spec.target)
    assert gp.max_speed == le.max_speed == gp.target.max_speed == le.target.max_speed == 2.0


@pytest.mark.slow
@pytest.mark.ci_slow  # four methods rolled out: CI runs it in the slow subset
def test_all_methods_start_from_identical_initial_conditions(small):
    spec, poses0, runs = small
    again = initial_poses(spec, np.random.default_rng(SEED))
    np.testing.assert_array_equal(poses0, again)
    r0 = np.hypot(poses0[0], poses0[1]).astype(np.float32)
    for m in METHODS:
        np.testing.assert_array_equal(runs[m].distances[0], r0)
        assert runs[m].times[0] == 0.0 and runs[m].times[-1] == pytest.approx(spec.duration)
    # spawn as documented: >= d_c apart, inside the half-annulus
    assert _pair_check(poses0[:2], 2.5)[0] >= 2.5 - 1e-12
    assert np.all((r0 >= 20.0 - 1e-6) & (r0 <= 35.0 + 1e-6)) and np.all(poses0[1] >= -1e-9)


@pytest.mark.slow
@pytest.mark.ci_slow  # four methods rolled out: CI runs it in the slow subset
@pytest.mark.parametrize("method", METHODS)
def test_each_method_aggregates(small, method):
    _, _, runs = small
    d = runs[method].mean_distance
    print(f"\n[{method}] mean distance {d[0]:.2f} -> {d[-1]:.2f} m")
    assert d[-1] < 0.5 * d[0]


@pytest.mark.slow
@pytest.mark.ci_slow  # four methods rolled out: CI runs it in the slow subset
@pytest.mark.parametrize("method", ["sign_only", "barrier"])
def test_no_pair_below_d_phi_at_any_step(small, method):
    """run_method checks every step (not only the samples): the overall minimum is over steps."""
    spec, _, runs = small
    r = runs[method]
    print(f"\n[{method}] min pair over all steps {r.min_pair_overall:.4f} m")
    assert r.min_pair_overall >= spec.d_phi
    assert r.collision_pair_steps == 0 and r.distinct_colliding_pairs == 0
    assert r.first_collision_time is None
    assert np.all(r.collisions == 0)
    assert r.min_pair_overall == pytest.approx(float(np.min(r.min_pair)))


@pytest.mark.slow
@pytest.mark.ci_slow  # four methods rolled out: CI runs it in the slow subset
def test_barrier_solved_every_step(small):
    _, _, runs = small
    c = runs["barrier"].info["barrier_counters"]
    assert c["calls"] == round(40.0 / 0.02) and c["fallbacks"] == 0


@pytest.mark.slow
@pytest.mark.ci_slow  # four methods rolled out: CI runs it in the slow subset
def test_gazi_passino_sparse_swarm_keeps_its_distance(small):
    """N = 30 spawned 20-35 m out: [11] keeps every pair apart. Measured (seed 7): 0 pair-steps
    below d_phi, closest pair 1.017 m (``python -m pytest -m "slow and ci_slow"
    tests/test_comparison.py``)."""
    spec, _, runs = small
    s = summarize_run(runs["gazi_passino"], spec)
    assert s["collision_pair_steps"] == 0 and s["distinct_colliding_pairs"] == 0
    assert 0.95 <= s["min_pair_distance"] <= 1.10


@pytest.mark.ci_slow
@pytest.mark.slow
def test_gazi_passino_dense_swarm_collides():
    """[11] has no collision avoidance: at N = 60 it packs pairs below d_phi = 0.5 m. Measured
    (seed 7, 60 s, dt = 0.02 s): 8056 pair-steps, 6 distinct pairs, closest pair 0.074 m."""
    spec = ComparisonSpec.from_dict({**SMALL, "duration": 60.0}, n=60)
    p0 = initial_poses(spec, np.random.default_rng(SEED))
    s = summarize_run(run_method("gazi_passino", spec, p0), spec)
    assert 4000 <= s["collision_pair_steps"] <= 16000
    assert 3 <= s["distinct_colliding_pairs"] <= 12
    assert s["min_pair_distance"] < 0.2


@pytest.mark.slow
@pytest.mark.ci_slow  # four methods rolled out: CI runs it in the slow subset
@pytest.mark.parametrize("method", ["barrier", "gazi_passino", "leccese"])
def test_single_integrators_respect_the_common_peak_speed(small, method):
    _, _, runs = small
    assert runs[method].info["max_speed"] <= 2.0 * (1 + 1e-9)


def test_pair_check_matches_brute_force():
    rng = np.random.default_rng(0)
    for _ in range(20):
        x = rng.uniform(0, 4, (2, 40))
        x[:, 5] = x[:, 6]  # a merged pair
        mn, pairs = _pair_check(x, 0.5)
        d = {(i, j): math.hypot(*(x[:, i] - x[:, j])) for i, j in itertools.combinations(range(40), 2)}
        assert mn == pytest.approx(min(d.values()), abs=1e-12)
        assert {tuple(p) for p in pairs.tolist()} == {k for k, v in d.items() if v < 0.5}


@pytest.mark.slow
@pytest.mark.ci_slow  # four methods rolled out: CI runs it in the slow subset
def test_summary_counts_and_times(small):
    spec, _, runs = small
    for m in METHODS:
        s = summarize_run(runs[m], spec)
        arr = arrival_times(runs[m], spec.arrive_band)
        assert s["t_arrive_50"] <= s["t_arrive_90"] <= spec.duration + 1e-9
        assert s["t_arrive_50"] == np.sort(arr)[14]  # ceil(0.5 * 30) = 15th arrival
        if s["t_home_50"] is not None and s["t_home_90"] is not None:
            assert s["t_home_50"] <= s["t_home_90"]
        series = series_dict(runs[m])
        assert len(series["t"]) == len(series["mean_distance"]) == len(runs[m].times)


@pytest.mark.slow
@pytest.mark.ci_slow  # four methods rolled out: CI runs it in the slow subset
def test_same_seed_same_numbers():
    spec = ComparisonSpec.from_dict({**SMALL, "duration": 6.0}, n=12)
    a = run_comparison(spec, 3)[1]
    b = run_comparison(spec, 3)[1]
    for m in METHODS:
        sa, sb = summarize_run(a[m], spec), summarize_run(b[m], spec)
        sa.pop("wall_time"), sb.pop("wall_time")
        for k in [k for k in sa if k.startswith("barrier_call_ms")]:
            sa.pop(k), sb.pop(k)
        assert sa == sb
        np.testing.assert_array_equal(a[m].final_positions, b[m].final_positions)


def test_information_table():
    """Section IV-C: [11] uses global poses (communication), [14] neighbours' relative poses,
    [37] is centralized over every agent's pose, the paper's controller signs only."""
    so, ba, gp, le = (INFORMATION[m] for m in METHODS)
    assert so.signs_only and not (so.global_poses or so.neighbour_relative_poses
                                  or so.own_position_to_target or so.communication
                                  or so.centralized)
    assert ba.global_poses and ba.centralized and not ba.signs_only
    assert gp.global_poses and gp.communication and not gp.centralized and not gp.signs_only
    assert le.neighbour_relative_poses and not le.global_poses and not le.signs_only
    assert [m for m in METHODS if INFORMATION[m].signs_only] == ["sign_only"]
    md = information_table_markdown()
    assert md.count("\n") == 1 + len(METHODS)
    # docs/comparison.md shows this table as generated, row for row
    doc = (Path(__file__).resolve().parents[1] / "docs" / "comparison.md").read_text()
    for line in md.splitlines():
        assert line in doc, line


def test_information_table_matches_behaviour():
    """What the table claims, checked on the velocity fields: moving one agent 200 m away
    changes agent 0's Gazi-Passino velocity (global poses of all agents), but not Leccese's
    (neighbours within its radius only) nor the signs-only controller's sensing (d_c)."""
    spec = ComparisonSpec.from_dict(SMALL, n=6)
    x = np.array([[0.0, 3.0, 0.0, -3.0, 20.0, 40.0], [10.0, 10.0, 13.0, 10.0, 10.0, 10.0]])
    far = x.copy()
    far[:, 5] = (240.0, 10.0)
    gp = spec.gazi_passino.params(spec.v_max, spec.target)
    le = spec.leccese.params(spec.v_max, spec.target)
    assert not np.allclose(gazi_passino_velocity(x, gp)[:, 0], gazi_passino_velocity(far, gp)[:, 0])
    np.testing.assert_array_equal(leccese_velocity(x, le)[:, 0], leccese_velocity(far, le)[:, 0])
    model = SensorModel.from_gains(spec.gains)
    poses = np.vstack([x, np.zeros(6)])
    poses_far = np.vstack([far, np.zeros(6)])
    a, b = sense(poses, model), sense(poses_far, model)
    for f in ("sgn_theta_dot", "in_fov", "sgn_delta", "inside_target"):
        assert getattr(a, f)[0] == getattr(b, f)[0], f


def test_bad_options_raise():
    with pytest.raises(OptionError, match="unknown option"):
        ComparisonSpec.from_dict({**SMALL, "dtt": 0.1}, n=10)
    with pytest.raises(OptionError, match="unknown option"):
        ComparisonSpec.from_dict({**SMALL, "leccese": {"radius": 20.0, "rad": 1}}, n=10)
    with pytest.raises(OptionError, match="gains"):
        ComparisonSpec.from_dict({**SMALL, "gains": "TABLE_II"}, n=10)
    spec = ComparisonSpec.from_dict(SMALL, n=10)
    with pytest.raises(OptionError, match="method"):
        run_method("potential", spec, np.zeros((3, 10)))
    with pytest.raises(ValueRangeError, match="poses0"):
        run_method("barrier", spec, np.zeros((3, 9)))
    with pytest.raises(ValueRangeError, match="dt"):
        ComparisonSpec.from_dict({**SMALL, "dt": -1.0}, n=10)
