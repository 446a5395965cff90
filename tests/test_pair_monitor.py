"""PairMonitor: the closest pair and the contacts of a moving swarm, the k-d tree's numbers.

The robustness study measures ``min_pair_m`` and ``collisions`` with it; before, with
``comparison._pair_check`` (a tree per step).  The two must agree bit for bit, step after
step, on both of its paths (every pair up to ``DENSE_MAX`` agents, a neighbour list above).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robotarium_agg.core.errors import ShapeError, ValueRangeError
from robotarium_agg.core.pair_monitor import DENSE_MAX, PairMonitor
from robotarium_agg.studies.comparison import _pair_check

D_PHI = 0.5


def _walk(rng, n, steps):
    """A jittered grid 1.5 m apart that contracts to 0.3 m: no contact at first, many at the end."""
    side = math.ceil(math.sqrt(n))
    grid = np.stack(np.divmod(np.arange(n), side)).astype(float) * 1.5
    xy = grid + rng.uniform(-0.1, 0.1, (2, n))
    for k in range(steps):
        yield xy * (1.0 - 0.8 * k / steps) + rng.normal(0.0, 0.02, (2, n))
        xy = xy + rng.normal(0.0, 0.02, (2, n))


@pytest.mark.parametrize("n", [2, 20, DENSE_MAX, DENSE_MAX + 1, 300])
def test_same_numbers_as_a_tree_per_step(n):
    rng = np.random.default_rng(n)
    mon = PairMonitor(n, D_PHI)
    saw_contacts = saw_none = 0
    for xy in _walk(rng, n, 60):
        mn_ref, pairs = _pair_check(xy, D_PHI)
        mn, contacts = mon.check(xy)
        assert mn == mn_ref  # bit for bit
        assert contacts == len(pairs)
        assert mon.contacts(xy) == len(pairs)
        saw_contacts += contacts > 0
        saw_none += contacts == 0
    assert saw_contacts and saw_none  # the walk exercised both answers


def test_thin_swarm_falls_back_to_the_tree():
    # 100 agents 50 m apart: no listed pair, the closest pair comes from the tree
    n = 100
    xy = np.stack([np.arange(n) * 50.0, np.zeros(n)])
    mon = PairMonitor(n, D_PHI)
    assert mon.check(xy) == (50.0, 0)
    assert mon.tree_calls == 1


def test_coincident_and_boundary_pairs():
    # a pair exactly d_phi apart is not a contact (strict <); coincident agents are
    n = 80
    xy = np.stack([np.arange(n) * 3.0, np.zeros(n)])
    xy[:, 1] = xy[:, 0] + [D_PHI, 0.0]
    xy[:, 3] = xy[:, 2]
    mon = PairMonitor(n, D_PHI)
    mn_ref, pairs = _pair_check(xy, D_PHI)
    assert mon.check(xy) == (mn_ref, len(pairs)) == (0.0, 1)


@settings(max_examples=30, deadline=None)
@given(st.integers(2, 150), st.integers(0, 2**32 - 1), st.floats(0.05, 3.0))
def test_random_clouds(n, seed, density):
    rng = np.random.default_rng(seed)
    xy = rng.uniform(0.0, density * math.sqrt(n), (2, n))
    mn_ref, pairs = _pair_check(xy, D_PHI)
    assert PairMonitor(n, D_PHI).check(xy) == (mn_ref, len(pairs))


@pytest.mark.parametrize(("kw", "name"), [({"n": 1}, "n"), ({"d_phi": -1.0}, "d_phi"),
                                          ({"radius": 0.1}, "radius"), ({"skin": 0.0}, "skin")])
def test_bad_arguments_are_named(kw, name):
    args = {"n": 100, "d_phi": D_PHI, **kw}
    with pytest.raises(ValueRangeError, match=name):
        PairMonitor(args.pop("n"), args.pop("d_phi"), **args)


@pytest.mark.parametrize("xy", [np.zeros((2, 99)), np.zeros((99, 2)), np.zeros((2, 100), int),
                                [[0.0] * 100, [0.0] * 100]])
def test_positions_of_the_wrong_shape_or_type_are_refused(xy):
    with pytest.raises(ShapeError, match="xy"):
        PairMonitor(100, D_PHI).check(xy)
    with pytest.raises(ShapeError, match="xy"):
        PairMonitor(100, D_PHI).contacts(xy)


def test_the_compiled_cell_search_gives_the_same_numbers():
    nb = pytest.importorskip("robotarium_agg.sim.numba_path")
    pytest.importorskip("numba")
    rng = np.random.default_rng(5)
    ref, fast = PairMonitor(300, D_PHI), PairMonitor(300, D_PHI, cell_pairs=nb.cell_pairs)
    for xy in _walk(rng, 300, 40):
        assert fast.check(xy) == ref.check(xy)
