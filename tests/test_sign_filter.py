"""The sign-only measurement filter (core/sign_filter.py): rules against hand values, the
filtered tight law against the plain one, determinism, typed errors."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from robotarium_agg.core.controller import FREE
from robotarium_agg.core.errors import GainError, ShapeError, ValueRangeError
from robotarium_agg.core.gains import TABLE_I_SIMULATION
from robotarium_agg.core.sensing import SignMeasurements
from robotarium_agg.core.sign_filter import (
    FILTER_CONFIRMED,
    FILTER_PAPER_SCALE,
    FilteredTightController,
    SignFilter,
    SignFilterState,
    check_filter,
    debounce_update,
    hold_update,
)
from robotarium_agg.core.tight_law import BLOCKED, CAUTION, TIGHT_PAPER_SCALE, TightController
from robotarium_agg.studies.robustness import RobustnessRun, simulate

G = TABLE_I_SIMULATION.replace(R_th=5.0)
#: horizon [s] of the study-method rollouts here: the no-fault runs at N = 20 reach 90 %
#: aggregation near 32 s (docs/data/robustness/results.csv), so half the study's 150 s suffices
SHORT = 75.0


def meas(theta_dot, in_fov, delta, inside=None):
    n = len(theta_dot)
    return SignMeasurements(np.array(theta_dot, dtype=np.int8), np.array(in_fov, dtype=bool),
                            np.array(delta, dtype=np.int8),
                            np.zeros(n, bool) if inside is None else np.array(inside, bool))


def test_hold_hand_values():
    # k = 2: a detection is believed for 2 more readings, with its side remembered
    age, side = np.array([3]), np.array([0], dtype=np.int8)
    seen = [True, False, False, False, True, False, True]
    delta = [-1, 0, 0, 0, 1, 0, -1]
    got = []
    for d, s in zip(seen, delta):
        fov, sd, age, side = hold_update(np.array([d]), np.array([s], dtype=np.int8), age, side, 2)
        got.append((bool(fov[0]), int(sd[0])))
    assert got == [(True, -1), (True, -1), (True, -1), (False, 0), (True, 1), (True, 1),
                   (True, -1)]
    # the age saturates at k + 1 (no overflow over a long empty stretch)
    for _ in range(5):
        _, _, age, side = hold_update(np.array([False]), np.array([0], dtype=np.int8), age, side, 2)
    assert age.tolist() == [3]
    # k = 0 is the identity
    fov, sd, _, _ = hold_update(np.array([True, False]), np.array([1, 0], dtype=np.int8),
                                np.array([0, 0]), np.array([1, 1], dtype=np.int8), 0)
    assert fov.tolist() == [True, False] and sd.tolist() == [1, 0]


def test_debounce_hand_values():
    # m = 3: the belief follows only after three consecutive differing readings
    belief, count = np.array([1], dtype=np.int8), np.array([0])
    readings = [-1, -1, 1, -1, -1, -1, 1, 1]
    got = []
    for r in readings:
        belief, count = debounce_update(np.array([r], dtype=np.int8), belief, count, 3)
        got.append(int(belief[0]))
    assert got == [1, 1, 1, 1, 1, -1, -1, -1]
    # m = 1 is the identity, for bools too
    b, _ = debounce_update(np.array([True, False]), np.array([False, False]), np.array([0, 0]), 1)
    assert b.tolist() == [True, False] and b.dtype == bool


def test_state_filters_both_cones_and_starts_from_the_first_reading():
    st = SignFilterState(SignFilter(far_hold_steps=1, near_confirm_steps=2,
                                    homing_debounce_steps=2), 2)
    far = meas([-1, 1], [True, False], [1, 0], inside=[True, False])
    near = meas([-1, 1], [False, True], [0, -1], inside=[True, False])
    f, n = st.apply(far, near)   # first reading: the beliefs are the reading
    assert f.sgn_theta_dot.tolist() == [-1, 1] and f.inside_target.tolist() == [True, False]
    assert f.in_fov.tolist() == [True, False] and n.in_fov.tolist() == [False, True]
    assert n.sgn_delta.tolist() == [0, -1]
    # one flipped homing bit, one missed far and near detection, one invented near detection
    far2 = meas([1, -1], [False, False], [0, 0], inside=[False, True])
    near2 = meas([1, -1], [True, False], [1, 0], inside=[False, True])
    f, n = st.apply(far2, near2)
    assert f.sgn_theta_dot.tolist() == [-1, 1] and f.inside_target.tolist() == [True, False]
    assert f.in_fov.tolist() == [True, False] and f.sgn_delta.tolist() == [1, 0]
    assert n.in_fov.tolist() == [False, True] and n.sgn_delta.tolist() == [0, -1]  # remembered
    # the second consecutive one is believed
    f, n = st.apply(far2, near2)
    assert f.sgn_theta_dot.tolist() == [1, -1] and f.inside_target.tolist() == [False, True]
    assert not f.in_fov.any()
    assert n.in_fov.tolist() == [True, False] and n.sgn_delta.tolist() == [1, 0]
    # reset: the next reading is taken as it is
    st.reset(np.array([0]))
    f, n = st.apply(far, near)
    assert f.sgn_theta_dot.tolist() == [-1, -1] and f.inside_target.tolist() == [True, True]
    assert n.in_fov.tolist() == [False, False]


def _random_record(rng, n):
    fov = rng.random(n) < 0.4
    return meas(np.where(rng.random(n) < 0.5, -1, 1), fov,
                np.where(fov, np.where(rng.random(n) < 0.5, -1, 1), 0), rng.random(n) < 0.5)


@pytest.mark.parametrize("params", [FILTER_PAPER_SCALE, FILTER_CONFIRMED,
                                    SignFilter(far_hold_steps=3, near_hold_steps=2,
                                               near_confirm_steps=3, homing_debounce_steps=4)],
                         ids=["paper_scale", "confirmed", "long"])
def test_every_filtered_record_passes_the_public_checks(params):
    # the filter builds its records without the constructor's checks (sign_filter.py): each
    # one, over random raw records with resets, must be one the constructor accepts unchanged
    rng = np.random.default_rng(7)
    n = 40
    st = SignFilterState(params, n)
    for k in range(300):
        if k % 50 == 25:
            st.reset(rng.choice(n, 10, replace=False))
        for rec in st.apply(_random_record(rng, n), _random_record(rng, n)):
            again = SignMeasurements(rec.sgn_theta_dot, rec.in_fov, rec.sgn_delta,
                                     rec.inside_target)
            for f in ("sgn_theta_dot", "in_fov", "sgn_delta", "inside_target"):
                np.testing.assert_array_equal(getattr(again, f), getattr(rec, f))
                assert getattr(again, f).dtype == getattr(rec, f).dtype
                assert not getattr(rec, f).flags.writeable


def test_a_single_missed_near_detection_keeps_the_agent_blocked():
    plain = TightController(G, 1, TIGHT_PAPER_SCALE)
    filt = FilteredTightController(G, 1, TIGHT_PAPER_SCALE, SignFilter(near_confirm_steps=3))
    far = meas([1], [True], [1])
    seen, missed = meas([1], [True], [-1]), meas([1], [False], [0])
    for c in (plain, filt):
        c.step(far, 0.0, seen)
        assert c.state.mode.tolist() == [BLOCKED]
    vp, _ = plain.step(far, 0.05, missed)
    vf, uf = filt.step(far, 0.05, missed)
    assert plain.state.mode.tolist() == [CAUTION] and vp[0] == pytest.approx(0.6)   # creeps
    # still BLOCKED, v = 0, turning away from the remembered right-hand neighbour (eq. 6)
    assert filt.state.mode.tolist() == [BLOCKED] and vf[0] == 0.0
    assert uf[0] == pytest.approx(G.beta + G.k)
    filt.step(far, 0.10, missed)
    assert filt.state.mode.tolist() == [BLOCKED]
    filt.step(far, 0.15, missed)   # the third consecutive miss releases it
    assert filt.state.mode.tolist() == [CAUTION]
    filt.reset()
    assert filt.state.mode.tolist() == [FREE]


def test_a_single_invented_near_detection_does_not_stop_a_homing_agent():
    filt = FilteredTightController(G, 1, TIGHT_PAPER_SCALE, SignFilter(near_confirm_steps=2))
    empty = meas([1], [False], [0])
    filt.step(empty, 0.0, empty)
    v, _ = filt.step(empty, 0.05, meas([1], [True], [1]))
    assert filt.state.mode.tolist() == [FREE] and v[0] == pytest.approx(G.v_max)
    v, _ = filt.step(empty, 0.10, empty)
    assert filt.state.mode.tolist() == [FREE] and v[0] == pytest.approx(G.v_max)
    # two in a row are believed: BLOCKED, v = 0
    filt.step(empty, 0.15, meas([1], [True], [1]))
    v, _ = filt.step(empty, 0.20, meas([1], [True], [1]))
    assert filt.state.mode.tolist() == [BLOCKED] and v[0] == 0.0


def test_near_hold_and_a_short_block_resumes_the_speed_before_it():
    f = SignFilter(near_hold_steps=1, resume_steps=3)
    filt = FilteredTightController(G, 1, TIGHT_PAPER_SCALE, f)
    plain = TightController(G, 1, TIGHT_PAPER_SCALE)
    empty, hit = meas([1], [False], [0]), meas([1], [True], [1])
    for c in (filt, plain):
        c.step(empty, 0.0, empty)                 # FREE at v_max = 2 m/s
        v, _ = c.step(empty, 0.05, hit)           # one (false) near detection: BLOCKED, v = 0
        assert c.state.mode.tolist() == [BLOCKED] and v[0] == 0.0
    v, _ = filt.step(empty, 0.10, empty)          # held one step (near_hold_steps = 1)
    assert filt.state.mode.tolist() == [BLOCKED] and v[0] == 0.0
    v, _ = filt.step(empty, 0.15, empty)          # released after 2 blocked steps <= 3: resumes
    assert filt.state.mode.tolist() == [FREE] and v[0] == pytest.approx(G.v_max)
    vp, _ = plain.step(empty, 0.10, empty)        # the plain law restarts eq. (20) from 0
    assert plain.state.mode.tolist() == [FREE] and vp[0] < 0.2 * G.v_max
    # into CAUTION (something in the far cone) there is no resume: the creep speed, as before
    filt.step(empty, 0.20, hit)
    v, _ = filt.step(hit, 0.25, empty)
    v, _ = filt.step(hit, 0.30, empty)
    assert filt.state.mode.tolist() == [CAUTION] and v[0] == pytest.approx(0.6)
    # a long spell (> resume_steps) restarts from 0
    c = FilteredTightController(G, 1, TIGHT_PAPER_SCALE, SignFilter(resume_steps=2))
    c.step(empty, 0.0, empty)
    for k in range(1, 5):
        c.step(empty, 0.05 * k, hit)
    v, _ = c.step(empty, 0.25, empty)
    assert c.state.mode.tolist() == [FREE] and v[0] < 0.2 * G.v_max


def test_hold_only_after_a_confirmed_near_detection():
    # q = 2, b = 1: an isolated near reading blocks for its own step only; a detection seen
    # twice in a row is held one step after it is missed
    st = SignFilterState(SignFilter(near_hold_steps=1, near_hold_min_streak=2), 1)
    far = meas([1], [False], [0])
    seen = [True, False, False, True, True, False, False, True, False]
    delta = [1, 0, 0, -1, -1, 0, 0, 1, 0]
    got = []
    for d, sd in zip(seen, delta):
        _, n = st.apply(far, meas([1], [d], [sd]))
        got.append((bool(n.in_fov[0]), int(n.sgn_delta[0])))
    assert got == [(True, 1), (False, 0), (False, 0), (True, -1), (True, -1), (True, -1),
                   (False, 0), (True, 1), (False, 0)]
    # q = 1 is the plain hold (every detection held)
    a = SignFilterState(SignFilter(near_hold_steps=1, near_hold_min_streak=1), 1)
    b = SignFilterState(SignFilter(near_hold_steps=1), 1)
    for d, sd in zip(seen, delta):
        na, nb = a.apply(far, meas([1], [d], [sd]))[1], b.apply(far, meas([1], [d], [sd]))[1]
        assert (na.in_fov.tolist(), na.sgn_delta.tolist()) == (nb.in_fov.tolist(),
                                                                nb.sgn_delta.tolist())
    # reset forgets the streak: a single reading after it is not held
    st.apply(far, meas([1], [True], [1]))
    st.apply(far, meas([1], [True], [1]))
    st.reset()
    st.apply(far, meas([1], [True], [1]))
    _, n = st.apply(far, meas([1], [False], [0]))
    assert not n.in_fov[0]


def test_resume_into_caution_brakes_from_the_speed_before_the_block():
    empty, hit = meas([1], [False], [0]), meas([1], [True], [1])
    out = {}
    for rc in (False, True):
        c = FilteredTightController(G, 1, TIGHT_PAPER_SCALE,
                                    SignFilter(resume_steps=3, resume_into_caution=rc))
        c.step(empty, 0.0, empty)                 # FREE at v_max = 2 m/s
        c.step(empty, 0.05, hit)                  # one near detection: BLOCKED, v = 0
        v, _ = c.step(hit, 0.10, empty)           # near clear, far occupied: CAUTION
        assert c.state.mode.tolist() == [CAUTION]
        out[rc] = v[0]
    assert out[False] == pytest.approx(0.6)       # the creep speed, as before
    assert out[True] == pytest.approx(G.v_max)    # the ramp starts from 2 m/s ...
    c = FilteredTightController(G, 1, TIGHT_PAPER_SCALE,
                                SignFilter(resume_steps=3, resume_into_caution=True))
    c.step(empty, 0.0, empty)
    c.step(empty, 0.05, hit)
    c.step(hit, 0.10, empty)
    v, _ = c.step(hit, 0.30, empty)               # ... and brakes at lam from there
    assert v[0] == pytest.approx(max(G.v_max - G.lam * 0.2, 0.6))
    # the condition it needs: d_b - d_phi > 2 v_bar dt (0.25 m > 0.2 m at dt = 0.05 s)
    check_filter(TIGHT_PAPER_SCALE, FILTER_CONFIRMED, G, 0.05)
    with pytest.raises(GainError, match="resume_into_caution"):
        check_filter(TIGHT_PAPER_SCALE, FILTER_CONFIRMED, G, 0.07)
    with pytest.raises(GainError, match="resume_into_caution"):  # the fastest in the swarm
        check_filter(TIGHT_PAPER_SCALE, FILTER_CONFIRMED,
                     G.replace(v_bar=3.0, check_inequalities=False), 0.05)
    with pytest.raises(ShapeError, match="resume_into_caution"):
        SignFilter(resume_into_caution="yes")  # type: ignore[arg-type]
    with pytest.raises(ValueRangeError, match="near_hold_min_streak"):
        SignFilter(near_hold_min_streak=0)


@pytest.mark.slow
@pytest.mark.ci_slow  # study rollouts: CI runs it in the slow subset
def test_confirmed_filter_without_fault_matches_the_plain_filter_closely():
    # no fault: invented detections are rare, so both filters aggregate alike (seed 0, N = 20)
    a = simulate(RobustnessRun("none", 0.0, "ours_confirmed", 20, 0, SHORT))
    b = simulate(RobustnessRun("none", 0.0, "ours_filtered", 20, 0, SHORT))
    assert a == simulate(RobustnessRun("none", 0.0, "ours_confirmed", 20, 0, SHORT))
    assert a["success"] == b["success"] == 1 and a["collisions"] == 0
    assert abs(a["t90_s"] - b["t90_s"]) <= 0.1 * b["t90_s"]


def test_identity_filter_is_the_plain_tight_law():
    rng = np.random.default_rng(5)
    plain = TightController(G, 6, TIGHT_PAPER_SCALE)
    filt = FilteredTightController(G, 6, TIGHT_PAPER_SCALE, SignFilter())
    for k in range(40):
        fov = rng.random(6) < 0.5
        nfov = fov & (rng.random(6) < 0.5)
        side = np.where(rng.random(6) < 0.5, 1, -1)
        th = np.where(rng.random(6) < 0.5, 1, -1)
        ins = rng.random(6) < 0.3
        far = meas(th, fov, np.where(fov, side, 0), ins)
        near = meas(th, nfov, np.where(nfov, -side, 0), ins)
        np.testing.assert_array_equal(plain.step(far, 0.05 * k, near),
                                      filt.step(far, 0.05 * k, near))


def test_bad_parameters_refused_by_name():
    with pytest.raises(ValueRangeError, match="far_hold_steps"):
        SignFilter(far_hold_steps=-1)
    with pytest.raises(ValueRangeError, match="far_hold_steps"):
        SignFilter(far_hold_steps=1.5)  # type: ignore[arg-type]
    with pytest.raises(ValueRangeError, match="near_confirm_steps"):
        SignFilter(near_confirm_steps=0)
    with pytest.raises(ValueRangeError, match="homing_debounce_steps"):
        SignFilter(homing_debounce_steps=True)  # type: ignore[arg-type]
    with pytest.raises(ShapeError, match="params"):
        SignFilterState((2, 3), 4)  # type: ignore[arg-type]
    with pytest.raises(ValueRangeError, match="dt"):
        FILTER_PAPER_SCALE.seconds(0.0)
    s = SignFilter(2, 1, 3, 4, 5).seconds(0.05)
    assert s == pytest.approx({"far_hold": 0.1, "near_hold": 0.05, "near_delay": 0.1,
                               "resume_within": 0.25, "homing_delay": 0.15})
    with pytest.raises(ValueRangeError, match="near_hold_steps"):
        SignFilter(near_hold_steps=-2)
    with pytest.raises(ValueRangeError, match="resume_steps"):
        SignFilter(resume_steps="3")  # type: ignore[arg-type]
    with pytest.raises(dataclasses.FrozenInstanceError):
        FILTER_PAPER_SCALE.far_hold_steps = 3  # type: ignore[misc]  # frozen
    # d_b - d_phi = 0.25 m > 2 v_c c dt = 0.06 c m at dt = 0.05 s holds for c <= 4 only
    FilteredTightController(G, 2, TIGHT_PAPER_SCALE, SignFilter(near_confirm_steps=4), dt=0.05)
    with pytest.raises(GainError, match="near_confirm_steps"):
        FilteredTightController(G, 2, TIGHT_PAPER_SCALE, SignFilter(near_confirm_steps=5),
                                dt=0.05)
    with pytest.raises(GainError, match="near_confirm_steps"):
        check_filter(TIGHT_PAPER_SCALE, SignFilter(near_confirm_steps=5), G, 0.05)


@pytest.mark.slow
@pytest.mark.ci_slow  # study rollouts: CI runs it in the slow subset
def test_study_method_deterministic_and_close_to_ours_without_faults():
    run = RobustnessRun("none", 0.0, "ours_filtered", 20, 0, duration=SHORT)
    a, b = simulate(run), simulate(run)
    assert a == b
    ours = simulate(RobustnessRun("none", 0.0, "ours", 20, 0, duration=SHORT))
    assert a["success"] == ours["success"] == 1 and a["collisions"] == 0
    assert a["compactness_ratio"] == pytest.approx(ours["compactness_ratio"], rel=0.25)
    assert abs(a["t90_s"] - ours["t90_s"]) <= 0.25 * ours["t90_s"]
    # and a fault run differs from the no-fault one (the filter sees the faulty bits)
    assert simulate(RobustnessRun("flip_all", 0.1, "ours_filtered", 20, 0, SHORT)) != a


def test_rps_fault_run_refuses_an_unknown_method():
    from robotarium_agg.core.errors import OptionError
    from robotarium_agg.robotarium.robustness import METHODS, RpsFaultRun, run_rps
    assert METHODS == ("paper", "ours", "ours_filtered", "ours_confirmed")
    with pytest.raises(OptionError, match="method"):
        run_rps(RpsFaultRun("none", 0.0, 0, method="magic"))


def test_rps_fault_run_takes_a_filter_only_for_the_filtered_methods():
    from robotarium_agg.core.errors import OptionError
    from robotarium_agg.core.gains import ROBOTARIUM_GTERNAL
    from robotarium_agg.robotarium.robustness import RpsFaultRun, _controller, run_rps
    with pytest.raises(OptionError, match="sign_filter"):
        run_rps(RpsFaultRun("none", 0.0, 0, method="ours", sign_filter=FILTER_CONFIRMED))
    with pytest.raises(OptionError, match="sign_filter"):
        _controller("ours_filtered", ROBOTARIUM_GTERNAL, 4, 0.033, sign_filter="q=2")
    # the override is the filter the controller uses
    own = _controller("ours_filtered", ROBOTARIUM_GTERNAL, 4, 0.033)
    over = _controller("ours_filtered", ROBOTARIUM_GTERNAL, 4, 0.033,
                       sign_filter=FILTER_CONFIRMED)
    assert own.sign_filter.params == FILTER_PAPER_SCALE
    assert over.sign_filter.params == FILTER_CONFIRMED


def test_records_of_another_size_are_refused():
    st = SignFilterState(FILTER_PAPER_SCALE, 3)
    two = meas([1, -1], [False, True], [0, 1])
    three = meas([1, -1, 1], [False, True, False], [0, 1, 0])
    with pytest.raises(ShapeError, match="meas: expected a record of 3 agents"):
        st.apply(two, three)
    with pytest.raises(ShapeError, match="near"):
        st.apply(three, two)
    with pytest.raises(ShapeError, match="near: expected SignMeasurements"):
        st.apply(three, "near")
