"""The simulator's optional numba back end (robotarium_agg/sim/numba_path.py) against the numpy path.

The first tests run without numba (the typed error, the default path untouched); the others
skip cleanly when numba is not installed (CI installs it through the ``dev`` extra).

Identity: the neighbour list's build, the sensing records and the law's commands must equal
the numpy path's bit for bit everywhere.  The poses go through ``sin``/``cos`` and the law
through ``exp``: where numba's C-library functions give numpy's values (``libm_agrees()``,
true on this project's x86-64 machines) whole runs must be bit-identical; elsewhere one step
from the same state must give poses within ``POSE_RTOL`` and the same everything else.
"""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
from sensing_cases import sensing_case  # tests/sensing_cases.py, on sys.path as pytest runs tests/

from robotarium_agg.core import neighbours, sensing
from robotarium_agg.core.controller import SwarmController
from robotarium_agg.core.errors import BackendUnavailableError, OptionError
from robotarium_agg.core.fastpath import FusedLaw
from robotarium_agg.core.gains import TABLE_I_SIMULATION as G
from robotarium_agg.core.neighbours import NeighbourList
from robotarium_agg.sim import numba_path
from robotarium_agg.sim.world import SwarmSim, integrate_unicycle, spawn_annulus

# ---- without numba ---------------------------------------------------------------------------


def test_asking_for_numba_without_it_raises_a_typed_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "numba", None)           # import numba -> ImportError
    monkeypatch.setattr(numba_path, "_compiled", None)
    poses = spawn_annulus(200, 0.0, 20.0, np.random.default_rng(0), min_spacing=1.0)
    with pytest.raises(BackendUnavailableError, match=r"backend: 'numba' needs numba.*"
                                                      r"robotarium-agg\[fast\]"):
        SwarmSim(G, poses, sensing_method="kdtree", backend="numba")
    assert issubclass(BackendUnavailableError, ImportError)
    # the default back end does not need it
    SwarmSim(G, poses, sensing_method="kdtree").step()


def test_backend_is_validated():
    poses = spawn_annulus(20, 0.0, 5.0, np.random.default_rng(0))
    with pytest.raises(OptionError, match="backend: expected one of"):
        SwarmSim(G, poses, backend="cuda")


def test_the_default_back_end_never_imports_numba():
    code = ("import sys, numpy as np\n"
            "from robotarium_agg.core.gains import TABLE_I_SIMULATION as G\n"
            "from robotarium_agg.sim.world import SwarmSim, spawn_annulus\n"
            "p = spawn_annulus(300, 0.0, 30.0, np.random.default_rng(0), min_spacing=1.0)\n"
            "sim = SwarmSim(G, p, sensing_method='kdtree')\n"
            "[sim.step() for _ in range(3)]\n"
            "assert sim.backend == 'numpy' and sim.compiled == {}\n"
            "assert 'numba' not in sys.modules, 'numba imported'\n")
    subprocess.run([sys.executable, "-c", code], check=True)


# ---- with numba ----------------------------------------------------------------------------

@pytest.fixture(scope="module")
def nb():
    pytest.importorskip("numba")
    numba_path.warm_up()
    return numba_path


@pytest.fixture(scope="module")
def libm(nb):
    return nb.libm_agrees()


def _records_equal(a, b, what):
    np.testing.assert_array_equal(a.poses, b.poses, err_msg=f"{what}: poses")
    np.testing.assert_array_equal(a.commands, b.commands, err_msg=f"{what}: commands")
    np.testing.assert_array_equal(a.mode, b.mode, err_msg=f"{what}: mode")
    assert a.min_pair == b.min_pair or (math.isnan(a.min_pair) and math.isnan(b.min_pair)), what
    _details_equal(a.detail, b.detail, what)


def _details_equal(got, want, what):
    for name in ("nearest", "nearest_obstacle", "distance", "bearing", "theta", "R",
                 "obstacle_distance"):
        g, w = getattr(got, name), getattr(want, name)
        assert g.dtype == w.dtype and g.shape == w.shape, f"{what}: {name}"
        gv = g.view(np.int64) if g.dtype == np.float64 else g
        wv = w.view(np.int64) if w.dtype == np.float64 else w
        np.testing.assert_array_equal(gv, wv, err_msg=f"{what}: {name}")
    for name in ("sgn_theta_dot", "in_fov", "sgn_delta", "inside_target"):
        g, w = getattr(got.measurements, name), getattr(want.measurements, name)
        assert g.dtype == w.dtype, f"{what}: {name}"
        np.testing.assert_array_equal(g, w, err_msg=f"{what}: {name}")
    # the public constructor's validation accepts the record
    m = got.measurements
    sensing.SignMeasurements(sgn_theta_dot=m.sgn_theta_dot, in_fov=m.in_fov,
                             sgn_delta=m.sgn_delta, inside_target=m.inside_target)


@pytest.mark.parametrize("layout", ["random", "grid", "line", "clustered"])
def test_compiled_cell_list_gives_the_numpy_arrays(nb, layout):
    """The same (order, p, q) arrays element for element, and the same None for a thin
    spread."""
    rng = np.random.default_rng(["random", "grid", "line", "clustered"].index(layout) + 20)
    for _ in range(6):
        n = int(rng.integers(2, 3000 if layout in ("random", "line") else 600))
        r = float(rng.choice([0.5, 1.0, 2.5, 4.0]))
        if layout == "random":
            xy = rng.uniform(-30.0, 30.0, (2, n))
        elif layout == "grid":
            xy = np.round(rng.uniform(-10.0, 10.0, (2, n)) / r) * r
        elif layout == "line":
            xy = np.vstack([rng.uniform(-50.0, 50.0, n), np.full(n, -0.0)])
        else:
            xy = rng.normal(0.0, 0.1, (2, n)).round(1) + rng.integers(0, 3, (2, n)) * 7.0
        want = neighbours.cell_pairs(xy, r, sorted_space=True)
        got = nb.cell_pairs(xy, r)
        if want is None:                   # too many cells per agent: both decline
            assert got is None
            continue
        assert got is not None
        for g, w in zip(got, want, strict=True):
            assert g.dtype == w.dtype
            np.testing.assert_array_equal(g, w)
        gi, gj = nb.cell_pairs(xy, r, sorted_space=False)  # type: ignore[misc]
        wi, wj = neighbours.cell_pairs(xy, r)
        np.testing.assert_array_equal(np.sort(gi * n + gj), np.sort(wi * n + wj))
    thin = np.array([[0.0, 0.5, 1e6], [0.0, 0.0, 1e6]])
    assert nb.cell_pairs(thin, 1.0) is None




@pytest.mark.parametrize("band", [None, "cross", "cone"])
@pytest.mark.parametrize("case", ["random", "ties"])
def test_compiled_sensing_equals_the_numpy_path_bit_for_bit(nb, case, band, monkeypatch):
    """ListedSensor against sense_prepared with the same neighbour list (and against the k-d
    tree reference), every field, on random states and on states full of exact ties, with
    per-agent models; band="cross" sends every agent's three signs through the reference's
    formulas, band="cone" every step to the numpy path (a cone candidate in the band)."""
    if band == "cross":
        monkeypatch.setattr(sensing, "_CROSS_BAND", 1.0)
    elif band == "cone":
        monkeypatch.setattr(sensing, "_COS_BAND", 1.0)
    rng = np.random.default_rng(15 if case == "random" else 16)
    for trial in range(6):
        p, model = sensing_case(rng, case, trial)
        n = p.shape[1]
        prep = sensing.prepare(model, n)
        sensor = nb.ListedSensor(prep, NeighbourList(prep.d_c_max, 1.0))
        sensor.neighbours.cell_pairs = nb.cell_pairs
        plain = NeighbourList(prep.d_c_max, 1.0)
        for step in range(3):
            for min_pair in (True, False):
                got, got_mp = sensor.sense(p, min_pair)
                want, want_mp = sensing.sense_prepared(p, prep, method="kdtree",
                                                       min_pair=min_pair, neighbours=plain)
                what = f"{case} band={band} trial {trial} step {step}"
                _details_equal(got, want, what)
                assert got_mp == want_mp or (math.isnan(got_mp) and math.isnan(want_mp)), what
            ref, _ = sensing.sense_prepared(p, prep, method="kdtree", min_pair=True)
            _details_equal(got, ref, f"{case} trial {trial} step {step} against the tree")
            p = p.copy()
            p[:2] += rng.normal(0.0, 0.05, (2, n))
        if band == "cone":
            assert sensor.fallbacks > 0
    if band is None and case == "random":
        assert sensor.fallbacks == 0


def test_compiled_sensing_hands_unwrapped_headings_to_numpy(nb):
    rng = np.random.default_rng(18)
    n = 300
    p = np.vstack([rng.uniform(-20.0, 20.0, (2, n)), rng.uniform(-1e5, 1e5, n)])
    prep = sensing.prepare(sensing.SensorModel(d_c=2.5, delta_c=1.0, R_th=5.0), n)
    sensor = nb.ListedSensor(prep, NeighbourList(2.5, 1.0))
    got, _ = sensor.sense(p, True)
    assert sensor.fallbacks == 1
    _details_equal(got, sensing.sense_prepared(p, prep, method="kdtree")[0], "unwrapped")


def _integrate_cases(rng):
    n = 4000
    a = rng.uniform(-math.pi, math.pi, n)
    a[:8] = [math.pi, -math.pi + 1e-16, -0.0, 0.0, math.pi - 1e-17, 3.0, -3.0, 1e-300]
    x, y = rng.uniform(-100, 100, (2, n))
    v = rng.uniform(0.0, 2.0, n)
    v[::7] = 0.0
    # a few turn rates (the law's), then many (the table of sin(u dt / 2) overflows), zero
    # and signed zeros, tiny ones (|u dt| < 1e-9), large ones (wraps)
    u = rng.choice([-2.0, -0.5, 0.5, 2.0, 1.5, -1.5, 0.0, -0.0], n)
    u[n // 2:] = rng.uniform(-40.0, 40.0, n - n // 2)
    u[n // 2:n // 2 + 50] = rng.uniform(-1e-8, 1e-8, 50)
    u[n // 2 + 50:n // 2 + 60] = [1e-9, -1e-9, 2e-8, -2e-8, 1e3, -1e3, 1e5, -1e5, 5e-324, 0.0]
    return np.vstack([x, y, a]), v, u


def test_compiled_integrator_equals_the_numpy_arcs(nb, libm):
    rng = np.random.default_rng(19)
    poses, v, u = _integrate_cases(rng)
    for dt in (0.05, 0.033, 1.0):
        want = integrate_unicycle(poses, v, u, dt)
        got = nb.integrate(poses, v, u, dt)
        # the heading takes no transcendental function: identical on every machine
        np.testing.assert_array_equal(got[2].view(np.int64), want[2].view(np.int64))
        if libm:
            np.testing.assert_array_equal(got.view(np.int64), want.view(np.int64))
        else:
            np.testing.assert_allclose(got[:2], want[:2], rtol=nb.POSE_RTOL, atol=1e-300)


@pytest.mark.parametrize("recovery", ["eq20", "authors"])
@pytest.mark.parametrize("enter_ring", [False, True])
@pytest.mark.parametrize("per_agent", [False, True])
def test_compiled_law_equals_the_fused_law(nb, libm, recovery, enter_ring, per_agent):
    rng = np.random.default_rng(21)
    n = 500
    gains = ([G.replace(kappa=float(k), lam=float(lam)) for k, lam in
              zip(rng.uniform(0.9, 1.1, n) * G.kappa, rng.uniform(1.0, 1.5, n) * G.lam, strict=True)]
             if per_agent else G)
    a = SwarmController(gains, n, enter_ring=enter_ring, speed_recovery=recovery)
    b = SwarmController(gains, n, enter_ring=enter_ring, speed_recovery=recovery)
    fa, fb = FusedLaw(a), nb.Law(b)
    t = 0.0
    for step in range(40):
        in_fov = rng.random(n) < 0.5
        meas = sensing.SignMeasurements(
            sgn_theta_dot=rng.choice([-1, 1], n).astype(np.int8), in_fov=in_fov,
            sgn_delta=np.where(in_fov, rng.choice([-1, 1], n), 0).astype(np.int8),
            inside_target=rng.random(n) < 0.2)
        ca, cb = fa.step(meas, t), fb.step(meas, t)
        for name in ("mode", "t_switch", "v_switch", "v"):
            ga, gb = getattr(a.state, name), getattr(b.state, name)
            if libm or name == "mode":
                np.testing.assert_array_equal(gb, ga, err_msg=f"step {step}: {name}")
            else:
                np.testing.assert_allclose(gb, ga, rtol=nb.POSE_RTOL)
        if libm:
            np.testing.assert_array_equal(cb.view(np.int64), ca.view(np.int64))
        np.testing.assert_array_equal(cb[1], ca[1])        # turn rates: no exp
        t += float(rng.choice([0.05, 0.0, 0.2]))
    with pytest.raises(Exception, match="t: expected a finite time"):
        fb.step(meas, t - 1.0)


def _states():
    return {"spawn": spawn_annulus(2000, 60.0, 145.0, np.random.default_rng(3),
                                   min_spacing=G.d_c, sector=(0.0, math.pi)),
            "packed": spawn_annulus(2000, 0.0, math.sqrt(2000 * 5.5 / math.pi),
                                    np.random.default_rng(4), min_spacing=1.8, max_tries=2000)}


@pytest.mark.parametrize("state", ["spawn", "packed"])
def test_one_compiled_step_from_the_same_state_matches(nb, state):
    """On every machine: one step from the same state gives the same signs, modes, commands'
    turn rates and record fields, and poses within POSE_RTOL."""
    poses = _states()[state]
    a = SwarmSim(G, poses, sensing_method="kdtree")
    b = SwarmSim(G, poses, sensing_method="kdtree", backend="numba")
    assert b.compiled == {"neighbours": True, "sensing": True, "near_sensing": False, "law": True,
                          "filter": False, "world": True}
    for _ in range(30):
        ra, rb = a.step(), b.step()
        _details_equal(rb.detail, ra.detail, state)
        np.testing.assert_array_equal(rb.mode, ra.mode)
        np.testing.assert_allclose(b.poses, a.poses, rtol=nb.POSE_RTOL, atol=1e-300)
        b.poses = a.poses                 # the next step again from the same state


@pytest.mark.parametrize("state", ["spawn", "packed"])
def test_whole_compiled_runs_are_bit_identical(nb, libm, state):
    if not libm:
        pytest.skip("numba's sin/cos/exp differ from numpy's on this machine: runs are "
                    "compared step by step (test_one_compiled_step_from_the_same_state_matches)")
    poses = _states()[state]
    a = SwarmSim(G, poses, sensing_method="kdtree")
    b = SwarmSim(G, poses, sensing_method="kdtree", backend="numba")
    for k in range(150):
        _records_equal(b.step(), a.step(), f"{state} step {k}")
    assert b.policy.neighbours.builds == a.policy.neighbours.builds


def test_compiled_runs_where_a_piece_does_not_apply(nb, libm):
    """Obstacles (numpy sensing), agents leaving the world (numpy sensing and law while
    removed), fast=False (no fused law), the authors' recovery and a pose transform: still
    the numpy path's records."""
    if not libm:
        pytest.skip("whole runs are compared only where numba's libm agrees with numpy")
    from robotarium_agg.core.obstacles import ObstacleSet, Segment

    poses = spawn_annulus(400, 5.0, 35.0, np.random.default_rng(7), min_spacing=1.0)
    cases = [dict(obstacles=ObstacleSet([Segment((0.0, -8.0), (0.0, 8.0))])),
             dict(remove_at_target=6.0), dict(fast=False), dict(speed_recovery="authors"),
             dict(pose_transform=lambda p, t: p + 1e-3 * np.sin(t + p))]
    for kw in cases:
        a = SwarmSim(G, poses, sensing_method="kdtree", **kw)
        b = SwarmSim(G, poses, sensing_method="kdtree", backend="numba", **kw)
        if "obstacles" in kw:
            assert not b.compiled["sensing"]
        if "fast" in kw:
            assert not b.compiled["law"]
        for k in range(120):
            _records_equal(b.step(), a.step(), f"{sorted(kw)} step {k}")
        if "remove_at_target" in kw:
            assert b.removed.any()
            np.testing.assert_array_equal(b.removed, a.removed)


def test_heading_cache_is_accurate_and_dropped_where_poses_change(nb, libm):
    """The integrator's angle-addition cos/sin of the new headings are within 1e-15 of
    numpy's; agents moved between steps (a respawn, an in-place edit of sim.poses) get cos
    and sin computed again, and the records stay the numpy path's."""
    poses = _states()["packed"]
    a = SwarmSim(G, poses, sensing_method="kdtree")
    b = SwarmSim(G, poses, sensing_method="kdtree", backend="numba")
    rng = np.random.default_rng(23)
    headings = b.policy.listed_sensor.headings
    for k in range(60):
        if k % 10 == 5:
            idx = rng.choice(b.n, 50, replace=False)
            new = spawn_annulus(50, 40.0, 60.0, rng, min_spacing=1.0)
            a.respawn(idx, new)
            b.respawn(idx, new)
        if k % 10 == 7:
            for sim in (a, b):
                sim.poses[2, :30] = sim.poses[2, :30] + 0.25   # in place: the cache must notice
        ra, rb = a.step(), b.step()
        if libm:
            _records_equal(rb, ra, f"step {k}")
        else:
            _details_equal(rb.detail, ra.detail, f"step {k}")
            b.poses = a.poses
        np.testing.assert_array_equal(headings.alpha, b.poses[2])
        np.testing.assert_allclose(headings.cs, [np.cos(b.poses[2]), np.sin(b.poses[2])],
                                   rtol=0, atol=2e-15)


def test_warm_up_reports_seconds(nb):
    assert nb.warm_up() >= 0.0
    assert isinstance(nb.libm_agrees(), bool)


def _filter_record(rng, n, p_fov):
    from robotarium_agg.core.sensing import SignMeasurements
    fov = rng.random(n) < p_fov
    return SignMeasurements(np.where(rng.random(n) < 0.5, -1, 1).astype(np.int8), fov,
                            np.where(fov, np.where(rng.random(n) < 0.5, -1, 1), 0).astype(np.int8),
                            rng.random(n) < 0.5)


@pytest.mark.parametrize("params", ["paper_scale", "confirmed", "long"])
def test_compiled_sign_filter_equals_the_numpy_filter(nb, params):
    from robotarium_agg.core.sign_filter import (
        FILTER_CONFIRMED,
        FILTER_PAPER_SCALE,
        SignFilter,
        SignFilterState,
    )
    p = {"paper_scale": FILTER_PAPER_SCALE, "confirmed": FILTER_CONFIRMED,
         "long": SignFilter(far_hold_steps=3, near_hold_steps=2, near_confirm_steps=3,
                            homing_debounce_steps=4, near_hold_min_streak=3)}[params]
    rng = np.random.default_rng(11)
    n = 60
    ref, fast = SignFilterState(p, n), SignFilterState(p, n)
    fast.kernel = nb.filter_apply
    names = ("fresh", "far_age", "far_side", "near_side", "near_age", "near_hold_side",
             "near_streak", "near_last_streak", "near", "theta", "ring")
    for k in range(240):
        if k % 97 == 50:
            idx = rng.choice(n, 15, replace=False)
            ref.reset(idx)
            fast.reset(idx)
        # bursts: bits that stay for a while, so holds, streaks and debounces all fire
        p_fov = 0.9 if (k // 20) % 2 else 0.1
        far, near = _filter_record(rng, n, p_fov), _filter_record(rng, n, p_fov)
        for a, b in zip(ref.apply(far, near), fast.apply(far, near), strict=True):
            for f in ("sgn_theta_dot", "in_fov", "sgn_delta", "inside_target"):
                x, y = getattr(a, f), getattr(b, f)
                assert x.dtype == y.dtype and not y.flags.writeable, f
                np.testing.assert_array_equal(x, y, err_msg=f"step {k}: {f}")
        for name in names:
            np.testing.assert_array_equal(getattr(ref, name), getattr(fast, name),
                                          err_msg=f"step {k}: state {name}")
        for c in ("theta", "ring", "near"):
            np.testing.assert_array_equal(ref.count[c], fast.count[c], err_msg=f"count {c}")


@pytest.mark.slow
@pytest.mark.ci_slow  # four 20 s rollouts at N = 200: CI runs it in the slow subset
def test_install_plugs_the_compiled_filter_into_the_study_methods(nb, libm, monkeypatch):
    if not libm:
        pytest.skip("numba's sin/cos/exp differ from numpy's on this machine: whole runs are "
                    "not compared")
    from dataclasses import replace

    from robotarium_agg.studies.robustness import RobustnessRun, simulate
    calls = []
    real = nb.filter_apply

    def counted(state, meas, near):
        calls.append(1)
        return real(state, meas, near)

    monkeypatch.setattr(nb, "filter_apply", counted)
    for method in ("ours_filtered", "ours_confirmed"):
        run = RobustnessRun("flip_all", 0.05, method, 200, 2, 20.0)
        a = simulate(run)
        before = len(calls)
        b = simulate(replace(run, backend="numba"))
        assert len(calls) - before == 400          # every step of the numba run went through it
        assert a.keys() == b.keys()
        for key in a:
            assert a[key] == b[key] or (math.isnan(a[key]) and math.isnan(b[key])), key


def test_compiled_filter_refuses_records_of_another_size(nb):
    from robotarium_agg.core.errors import ShapeError
    from robotarium_agg.core.sign_filter import FILTER_PAPER_SCALE, SignFilterState
    rng = np.random.default_rng(0)
    st = SignFilterState(FILTER_PAPER_SCALE, 3)
    with pytest.raises(ShapeError, match="3 agents"):
        nb.filter_apply(st, _filter_record(rng, 2, 0.5), _filter_record(rng, 3, 0.5))
    with pytest.raises(ShapeError, match="3 agents"):
        nb.filter_apply(st, _filter_record(rng, 3, 0.5), _filter_record(rng, 4, 0.5))
