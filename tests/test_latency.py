"""core/latency.py: the braking conditions under k steps of latency, against hand values."""

from __future__ import annotations

import itertools
import math

import pytest

from robotarium_agg.core.errors import GainError, OptionError, ValueRangeError
from robotarium_agg.core.gains import TABLE_I_SIMULATION, preset
from robotarium_agg.core.latency import (
    latency_steps_paper,
    latency_steps_tight,
    paper_margin,
    tight_margins,
)
from robotarium_agg.core.tight_law import TIGHT_GTERNAL, TIGHT_PAPER_SCALE, TightParams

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
