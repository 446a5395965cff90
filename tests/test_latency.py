"""core/latency.py: the braking conditions under k steps of latency, against hand values."""

from __future__ import annotations

import itertools
import math

import pytest

from robotarium_agg.core.errors import OptionError, ValueRangeError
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
    # d_c - d_phi - v^2 / lam - 2 v k dt = 2 - 4 / 2.1 - 0.2 k at dt = 0.05 s
    for k in range(4):
        assert math.isclose(paper_margin(G, 0.05, k), 2.0 - 4.0 / 2.1 - 0.2 * k)
    assert latency_steps_paper(G, 0.05) == 0          # (9) holds, but not at one step
    assert latency_steps_paper(G, 0.01) == 2          # 0.095238 m / 0.04 m a step -> 2
    assert latency_steps_paper(G, 0.001) == 23        # 0.095238 / 0.004 -> 23 steps


def test_tight_conditions_hand_values():
    # braking: d_c - d_b - (v^2 - v_c^2) / lam - 2 v k dt = 1.75 - 3.64 / 2.1 - 0.2 k
    # creep:   d_b - d_phi - 2 v_c (k + 1) dt       = 0.25 - 0.06 (k + 1)
    for k in range(5):
        b, c = tight_margins(TIGHT_PAPER_SCALE, G, 0.05, k)
        assert math.isclose(b, 1.75 - 3.64 / 2.1 - 0.2 * k)
        assert math.isclose(c, 0.25 - 0.06 * (k + 1))
    assert latency_steps_tight(TIGHT_PAPER_SCALE, G, 0.05) == 0
    # a harder brake leaves room for the latency until the creep condition binds (k + 1 < 4.17)
    hard = TightParams(near_range=0.75, creep_speed=0.6, brake_rate=6.0)
    assert latency_steps_tight(hard, G, 0.05) == 3


def test_testbed_law_and_the_boundary_case():
    g = preset("ROBOTARIUM_GTERNAL")                 # d_phi 0.21, d_c 0.3, v 0.1 m/s
    # v_c = v_max: no braking term; creep 0.02 - 0.2 (k + 1) dt binds
    assert latency_steps_tight(TIGHT_GTERNAL, g, 0.033) == 2     # 0.02 - 0.0198 > 0
    # at dt = 1/30 s the margin at k = 2 is 0 in exact arithmetic: not counted as holding
    assert abs(tight_margins(TIGHT_GTERNAL, g, 1 / 30, 2)[1]) < 1e-15
    assert latency_steps_tight(TIGHT_GTERNAL, g, 1 / 30) == 1


def test_margins_decrease_and_a_failing_condition_gives_minus_one():
    ms = [paper_margin(G, 0.05, k) for k in range(20)]
    assert all(a > b for a, b in itertools.pairwise(ms))
    weak = G.replace(lam=1.0, check_inequalities=False)   # (9) fails: 4 / 1 > 2
    assert paper_margin(weak, 0.05, 0) < 0 and latency_steps_paper(weak, 0.05) == -1
    assert latency_steps_tight(TIGHT_PAPER_SCALE, weak, 0.05) == -1


@pytest.mark.parametrize(("call", "name"), [
    (lambda: paper_margin(G, -0.05, 0), "dt"),
    (lambda: paper_margin(G, 0.05, -1), "k"),
    (lambda: paper_margin(G, 0.05, 1.5), "k"),
    (lambda: tight_margins(TIGHT_PAPER_SCALE, G, float("nan"), 0), "dt"),
])
def test_bad_arguments_are_named(call, name):
    with pytest.raises(ValueRangeError, match=name):
        call()


def test_wrong_types_are_refused():
    with pytest.raises(OptionError, match="gains"):
        paper_margin({"v_max": 2.0}, 0.05, 0)
    with pytest.raises(OptionError, match="params"):
        tight_margins(G, G, 0.05, 0)
