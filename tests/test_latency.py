"""core/latency.py: the braking conditions under k steps of latency, against hand values."""

from __future__ import annotations

import dataclasses
import itertools
import math

import pytest

from robotarium_agg.core.errors import GainError, OptionError, ValueRangeError
from robotarium_agg.core.gains import TABLE_I_SIMULATION, preset
from robotarium_agg.core.latency import (
    brake_rate_for_latency,
    lam_for_latency,
    latency_steps_paper,
    latency_steps_tight,
    latency_tolerant,
    paper_margin,
    tight_margins,
)
from robotarium_agg.core.tight_law import (
    TIGHT_EXIT,
    TIGHT_GTERNAL,
    TIGHT_LATENCY2,
    TIGHT_PAPER_SCALE,
    TightParams,
)

G = TABLE_I_SIMULATION   # v_max 2, lam 2.1, d_c 2.5, d_phi 0.5


def test_paper_condition_9_hand_values():
    # continuous: d_c - d_phi - v^2/lam - 2 v k dt = 2 - 4/2.1 - 0.2 k at dt = 0.05 s
    # sampled:    ... - 2 v (k + 1) dt - v dt       = 2 - 4/2.1 - 0.2 (k + 1) - 0.1
    for k in range(4):
        assert math.isclose(paper_margin(G, 0.05, k, sampled=False), 2.0 - 4.0 / 2.1 - 0.2 * k)
        assert math.isclose(paper_margin(G, 0.05, k), 2.0 - 4.0 / 2.1 - 0.2 * (k + 1) - 0.1)
    assert latency_steps_paper(G, 0.05, sampled=False) == 0   # (9) itself, not one step more
    assert latency_steps_paper(G, 0.05) == -1                 # sampled: not even without delay
    assert latency_steps_paper(G, 0.01, sampled=False) == 2   # 0.095238 m / 0.04 m a step
    assert latency_steps_paper(G, 1e-6, sampled=False) == 23809   # closed form, no cap


def test_tight_conditions_hand_values():
    # braking: d_c - d_b - (v^2 - v_c^2)/lam - 2 v k' dt [- (v - v_c) dt]; creep:
    # d_b - d_phi - 2 v_c (k + 1) dt, at dt = 0.05 s
    for k in range(5):
        b, c = tight_margins(TIGHT_PAPER_SCALE, G, 0.05, k, sampled=False)
        assert math.isclose(b, 1.75 - 3.64 / 2.1 - 0.2 * k)
        assert math.isclose(c, 0.25 - 0.06 * (k + 1))
        bs, cs = tight_margins(TIGHT_PAPER_SCALE, G, 0.05, k)
        assert math.isclose(bs, 1.75 - 3.64 / 2.1 - 0.2 * (k + 1) - 1.4 * 0.05)
        assert cs == c
    assert latency_steps_tight(TIGHT_PAPER_SCALE, G, 0.05, sampled=False) == 0
    assert latency_steps_tight(TIGHT_PAPER_SCALE, G, 0.05) == -1
    # a harder brake leaves room for the latency until the creep condition binds (k + 1 < 4.17)
    hard = TightParams(near_range=0.75, creep_speed=0.6, brake_rate=6.0)
    assert latency_steps_tight(hard, G, 0.05, sampled=False) == 3
    assert latency_steps_tight(hard, G, 0.05) == 3


def test_testbed_law_and_the_boundary_case():
    g = preset("ROBOTARIUM_GTERNAL")                 # d_phi 0.21, d_c 0.3, v 0.1 m/s
    # v_c = v_max: no braking term; creep 0.02 - 0.2 (k + 1) dt binds
    assert latency_steps_tight(TIGHT_GTERNAL, g, 0.033) == 2     # 0.02 - 0.0198 > 0
    # at dt = 1/30 s the slack at k = 2 is 0 in exact arithmetic: not counted as holding
    assert abs(tight_margins(TIGHT_GTERNAL, g, 1 / 30, 2)[1]) < 1e-15
    assert latency_steps_tight(TIGHT_GTERNAL, g, 1 / 30) == 1
    # (9) for the paper's law there: continuous 0.09 - 0.1/1.4 ... up to 2, sampled up to 1
    assert latency_steps_paper(g, 0.033, sampled=False) == 2
    assert latency_steps_paper(g, 0.033) == 1


@pytest.mark.parametrize("sampled", [True, False])
def test_the_count_is_the_last_k_with_a_positive_slack(sampled):
    for dt in (0.001, 0.01, 0.033, 0.05):
        for g in (G, preset("ROBOTARIUM_GTERNAL"), preset("TABLE_I_TESTBED")):
            k = latency_steps_paper(g, dt, sampled=sampled)
            if k >= 0:
                assert paper_margin(g, dt, k, sampled=sampled) > 0
            assert paper_margin(g, dt, k + 1, sampled=sampled) <= 1e-12
    ms = [paper_margin(G, 0.05, k) for k in range(20)]
    assert all(a > b for a, b in itertools.pairwise(ms))


def test_a_failing_condition_gives_minus_one():
    weak = G.replace(lam=1.0, check_inequalities=False)   # (9) fails: 4 / 1 > 2
    assert paper_margin(weak, 0.05, 0, sampled=False) < 0
    assert latency_steps_paper(weak, 0.05, sampled=False) == -1
    assert latency_steps_tight(TIGHT_PAPER_SCALE, weak, 0.05, sampled=False) == -1


@pytest.mark.parametrize(("call", "name"), [
    (lambda: paper_margin(G, -0.05, 0), "dt"),
    (lambda: paper_margin(G, 0.05, -1), "k"),
    (lambda: paper_margin(G, 0.05, 1.5), "k"),
    (lambda: tight_margins(TIGHT_PAPER_SCALE, G, float("nan"), 0), "dt"),
])
def test_bad_arguments_are_named(call, name):
    with pytest.raises(ValueRangeError, match=name):
        call()


def test_wrong_types_and_impossible_params_are_refused():
    with pytest.raises(OptionError, match="gains"):
        paper_margin({"v_max": 2.0}, 0.05, 0)
    with pytest.raises(OptionError, match="params"):
        tight_margins(G, G, 0.05, 0)
    # what TightParams.check refuses before its inequalities: no margin is reported
    with pytest.raises(GainError, match="creep_speed"):
        latency_steps_tight(TightParams(near_range=0.75, creep_speed=2.5), G, 0.05)
    with pytest.raises(GainError, match="near_range"):
        latency_steps_tight(TightParams(near_range=3.0, creep_speed=0.6), G, 0.05)


# ------------------------------------------------------------------ designing for a latency

def test_brake_rate_for_latency_hand_values():
    # (v_bar^2 - v_c^2) = 4 - 0.36 = 3.64; d_c - d_b = 1.75 m
    # sampled, k = 2: 1.75 - 2 * 2 * 3 * 0.05 - (2 - 0.6) * 0.05 = 1.08 m
    assert brake_rate_for_latency(TIGHT_PAPER_SCALE, G, 0.05, 2) == pytest.approx(3.64 / 1.08)
    # continuous, k = 2: 1.75 - 2 * 2 * 2 * 0.05 = 1.35 m
    assert brake_rate_for_latency(TIGHT_PAPER_SCALE, G, 0.05, 2,
                                  sampled=False) == pytest.approx(3.64 / 1.35)
    # at exactly that rate the braking slack is zero
    p = TightParams(near_range=0.75, creep_speed=0.6,
                    brake_rate=brake_rate_for_latency(TIGHT_PAPER_SCALE, G, 0.05, 2))
    assert tight_margins(p, G, 0.05, 2)[0] == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("sampled", [True, False])
@pytest.mark.parametrize("k", [0, 1, 2, 3])
def test_latency_tolerant_meets_both_conditions_at_k(k, sampled):
    p = latency_tolerant(TIGHT_PAPER_SCALE, G, 0.05, k, sampled=sampled)
    braking, creep = tight_margins(p, G, 0.05, k, sampled=sampled)
    assert braking > 0 and creep > 0
    assert latency_steps_tight(p, G, 0.05, sampled=sampled) >= k
    # only the brake rate changed, and it is headroom x the zero-slack rate (or the gains' lam)
    assert dataclasses.replace(p, brake_rate=None) == TIGHT_PAPER_SCALE
    need = brake_rate_for_latency(TIGHT_PAPER_SCALE, G, 0.05, k, sampled=sampled)
    assert p.brake_rate == pytest.approx(max(G.lam, 1.05 * need))


def test_latency_tolerant_keeps_a_rate_that_is_already_enough():
    hard = TightParams(near_range=0.75, creep_speed=0.6, brake_rate=50.0)
    assert latency_tolerant(hard, G, 0.05, 2) == hard


def test_latency_tolerant_refuses_what_no_brake_rate_can_mend():
    # creep: 2 v_c (k + 1) dt = 0.3 m > d_b - d_phi = 0.25 m at k = 4, whatever the rate
    with pytest.raises(GainError, match="creep_speed") as e:
        latency_tolerant(TIGHT_PAPER_SCALE, G, 0.05, 4)
    assert e.value.equation == "tight"
    # the delay alone closes d_c - d_b = 1.75 m: 2 * 2 * 9 * 0.05 + 0.07 = 1.87 m at k = 8
    with pytest.raises(GainError, match="no brake rate"):
        brake_rate_for_latency(TIGHT_PAPER_SCALE, G, 0.05, 8)
    for bad in (1.0, 0.5):
        with pytest.raises(ValueRangeError, match="headroom"):
            latency_tolerant(TIGHT_PAPER_SCALE, G, 0.05, 1, headroom=bad)
    with pytest.raises(ValueRangeError, match="k"):
        brake_rate_for_latency(TIGHT_PAPER_SCALE, G, 0.05, -1)
    with pytest.raises(OptionError, match="params"):
        latency_tolerant(G, G, 0.05, 1)


def test_the_latency2_preset_is_the_design_for_two_steps():
    assert latency_steps_tight(TIGHT_LATENCY2, G, 0.05) == 2
    assert latency_steps_tight(TIGHT_PAPER_SCALE, G, 0.05) == -1
    assert TIGHT_LATENCY2.brake_rate >= latency_tolerant(TIGHT_PAPER_SCALE, G, 0.05, 2).brake_rate
    # TIGHT_EXIT (the exit turn) with the brake rate, nothing else
    assert dataclasses.replace(TIGHT_LATENCY2, brake_rate=None) == TIGHT_EXIT
    TIGHT_LATENCY2.check(G, 0.05)   # and the law's own conditions (k = 0, continuous)


def test_lam_for_latency_hand_values():
    # (9): v_bar^2 = 4, d_c - d_phi = 2 m; sampled k = 2: 2 - 2 * 2 * 3 * 0.05 - 2 * 0.05 = 1.3 m
    assert lam_for_latency(G, 0.05, 2) == pytest.approx(4 / 1.3)
    assert lam_for_latency(G, 0.05, 2, sampled=False) == pytest.approx(4 / 1.6)
    at = dataclasses.replace(G, lam=lam_for_latency(G, 0.05, 2))
    assert paper_margin(at, 0.05, 2) == pytest.approx(0.0, abs=1e-12)
    above = dataclasses.replace(G, lam=1.01 * lam_for_latency(G, 0.05, 2))
    assert latency_steps_paper(above, 0.05) == 2
    with pytest.raises(GainError, match="no brake rate") as e:
        lam_for_latency(G, 0.05, 9)          # 2 * 2 * 10 * 0.05 + 0.1 = 2.1 m > 2 m
    assert e.value.equation == "9"
    with pytest.raises(ValueRangeError, match="dt"):
        lam_for_latency(G, 0.0, 1)


def test_latency_design_refuses_what_would_not_hold_or_overflow():
    # headroom so close to 1 that the slack is rounding noise: refused, not returned
    with pytest.raises(GainError, match="headroom"):
        latency_tolerant(TIGHT_PAPER_SCALE, G, 0.05, 2, headroom=1 + 1e-15)
    with pytest.raises(ValueRangeError, match="headroom"):
        latency_tolerant(TIGHT_PAPER_SCALE, G, 0.05, 2, headroom=1e308)
    for call in (lambda: lam_for_latency(G, 0.05, 10**400),
                 lambda: paper_margin(G, 0.05, 10**13)):
        with pytest.raises(ValueRangeError, match="k"):
            call()
    for bad in (None, "no", 1):
        with pytest.raises(ValueRangeError, match="sampled"):
            lam_for_latency(G, 0.05, 2, sampled=bad)
    # v_bar <= v_c: the law never brakes, so every rate meets the braking condition
    slow = dataclasses.replace(G, v_max=0.6)
    assert brake_rate_for_latency(TIGHT_PAPER_SCALE, slow, 0.05, 0) == 0.0
