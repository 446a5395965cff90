"""Aggregation quality metrics used across the swarm-robotics literature.

All functions are pure (numpy/scipy only, Python 3.10), take positions as a (2, N) array in m and
are shared by the compactness study, the robustness study and the Robotarium path.

**Second moment** (Gauci et al., IJRR 2014, "Self-organized aggregation without computation",
their compactness measure)::

    u = sum_i |p_i - p_bar|^2 / (4 r^2)                                     [dimensionless]

with ``r`` the robot radius (``d_phi / 2`` at paper scale), so ``u`` is the second moment in units
of the squared robot diameter ``s = 2 r``.

**Packing lower bound** ``u_min(N)``.  The discs of radius ``r`` around the agents must not
overlap for ``u`` to be a packing, so centres are at least ``s = 2 r`` apart.  Graham & Sloane
("Penny-packing and two-dimensional codes", Discrete Comput. Geom. 5, 1990) give the asymptote
``U ~ sqrt(3) N^2 / (4 pi)`` (in units of ``s^2``) and tables of best known packings, but no
bound that holds for every N.  We use the larger of two bounds that do hold for every N:

1. *Area bound.*  The N disjoint discs cover area ``N pi r^2``.  Among all plane sets of a given
   area the disc about the centroid ``c`` has the least polar moment, so
   ``sum_i int_{disc_i} |x - c|^2 dA >= (N pi r^2)^2 / (2 pi)``.  The parallel-axis theorem
   gives the left side as ``pi r^2 sum_i |p_i - c|^2 + N pi r^4 / 2``, hence
   ``sum_i |p_i - c|^2 >= r^2 (N^2 - N) / 2`` and ``u >= N (N - 1) / 8``.
2. *Groemer bound.*  Groemer's inequality (H. Groemer, "Über die Einlagerung von Kreisen in
   einen konvexen Bereich", Math. Z. 73, 1960): a convex set of area A and perimeter P contains
   at most ``2 A / sqrt(3) + P / 2 + 1`` points at mutual distance >= 1.  Applied to the disc of
   radius ``rho`` about the centroid (unit ``s``): at most ``n(rho) = 2 pi rho^2 / sqrt(3) + pi rho
   + 1`` agents lie within ``rho`` of ``c``.  So the k-th closest agent is at least ``rho_k`` away,
   ``rho_k`` the root of ``n(rho) = k``, and ``u >= sum_k rho_k^2``.  It tends to the
   hexagonal-packing asymptote ``sqrt(3) N^2 / (4 pi)`` as N grows.

The area bound is the larger up to N of about 700, the Groemer bound beyond.  At N = 2, 3, 7 the
optimal packings have u = 0.5, 1, 6 and the bound is 0.25, 0.75, 5.25.  A hexagonal-lattice disc
packing scores a ratio of 1.11 at N = 200, 1.08 at 800, 1.04 at 3000 and 1.02 at 10 000
(tests/test_aggregation_metrics.py): the bound is rigorous, and at most about 10 % below the
best packings.

**Compactness ratio** ``u / u_min(N) >= 1`` (1 only for a perfect packing).

**Largest-cluster fraction**: the fraction of agents in the largest connected component of the
graph joining agents at most ``d_link`` m apart (the sensing range ``d_c`` by default in the
studies).

**t90**: the first sample time at which a compactness series has covered 90 % of its change from
its first to its last value, ``c(t) <= c_end + 0.1 (c_0 - c_end)``.

**Success** (Gauci et al.'s trial criterion plus safety): the largest cluster holds at least
90 % of the agents and no pair was ever closer than ``d_phi``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .errors import ShapeError, ValueRangeError
from .validate import as_float_array, positive, positive_int

__all__ = [
    "AggregationSummary",
    "compactness_ratio",
    "largest_cluster_fraction",
    "packing_second_moment_bound",
    "second_moment",
    "success",
    "summarize",
    "time_to_fraction",
]

FloatArray = NDArray[np.float64]
SUCCESS_CLUSTER_FRACTION = 0.9


def second_moment(positions: FloatArray, radius: float) -> float:
    """``u = sum_i |p_i - p_bar|^2 / (4 r^2)`` (Gauci et al. 2014), dimensionless.

    ``positions`` (2, N) in m, ``radius`` the robot radius r in m.
    """
    p = as_float_array(positions, "positions", shape=(2, None))
    r = positive(radius, "radius")
    if p.shape[1] == 0:
        return 0.0
    c = p.mean(axis=1, keepdims=True)
    return float(np.sum((p - c) ** 2) / (4.0 * r * r))


def _groemer_bound(n: int) -> float:
    a, b = 2.0 * math.pi / math.sqrt(3.0), math.pi
    k = np.arange(1, n + 1, dtype=float)
    c = 1.0 - k                                  # a rho^2 + b rho + (1 - k) = 0
    rho = (-b + np.sqrt(b * b - 4.0 * a * c)) / (2.0 * a)
    return float(np.sum(rho * rho))


def packing_second_moment_bound(n: int) -> float:
    """Lower bound on ``u`` for ``n`` non-overlapping equal discs (module docstring).

    ``max(n (n - 1) / 8, Groemer bound)``; 0 for ``n <= 1``.  Dimensionless (units of ``(2r)^2``).
    """
    n = positive_int(n, "n", minimum=0)
    if n <= 1:
        return 0.0
    return max(n * (n - 1) / 8.0, _groemer_bound(n))


def compactness_ratio(positions: FloatArray, radius: float) -> float:
    """``second_moment / packing_second_moment_bound(N)``: >= 1 for any packing, 1 is perfect.

    Needs N >= 2.  ``positions`` (2, N) in m, ``radius`` in m.  Positions closer than ``2 r`` are
    not a packing; the ratio is still computed (and may fall below 1).
    """
    p = as_float_array(positions, "positions", shape=(2, None))
    if p.shape[1] < 2:
        raise ShapeError(f"positions: expected at least 2 agents, got {p.shape[1]}")
    return second_moment(p, radius) / packing_second_moment_bound(p.shape[1])


def largest_cluster_fraction(positions: FloatArray, d_link: float) -> float:
    """Fraction of agents in the largest group connected by links of length <= ``d_link`` m."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree
    p = as_float_array(positions, "positions", shape=(2, None))
    d = positive(d_link, "d_link")
    n = p.shape[1]
    if n == 0:
        raise ShapeError("positions: expected at least 1 agent, got 0")
    pairs = cKDTree(p.T).query_pairs(d, output_type="ndarray")
    g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, labels = connected_components(g, directed=False)
    return float(np.bincount(labels).max() / n)


def time_to_fraction(t: FloatArray, values: FloatArray, fraction: float = 0.9) -> float:
    """First time [s] a series has covered ``fraction`` of its change from first to last value.

    Works for falling (compactness) and rising series: the first ``t[k]`` with
    ``|values[k] - values[0]| >= fraction |values[-1] - values[0]|``.  ``t[0]`` if the series
    does not change.  ``t``, ``values``: (T,) arrays.
    """
    tt = as_float_array(t, "t", shape=(None,))
    vv = as_float_array(values, "values", shape=(len(tt),))
    if len(tt) == 0:
        raise ShapeError("t: expected at least one sample, got 0")
    if not 0.0 < fraction <= 1.0:
        raise ValueRangeError(f"fraction: expected a number in (0, 1], got {fraction!r}")
    total = vv[-1] - vv[0]
    if total == 0.0:
        return float(tt[0])
    covered = (vv - vv[0]) / total
    return float(tt[int(np.argmax(covered >= fraction * (1.0 - 1e-12)))])


def success(largest_cluster: float, min_pair: float, d_phi: float) -> bool:
    """Largest cluster >= 90 % of the agents and no pair ever below ``d_phi`` m."""
    return bool(largest_cluster >= SUCCESS_CLUSTER_FRACTION and min_pair >= d_phi)


@dataclass(frozen=True)
class AggregationSummary:
    """The end-of-run metrics of one run (one row of a study's results)."""

    compactness_ratio: float
    largest_cluster_fraction: float
    t90_s: float
    min_pair_m: float
    success: bool


def summarize(t: FloatArray, ratios: FloatArray, final_positions: FloatArray, *,
              d_link: float, d_phi: float, min_pair: float) -> AggregationSummary:
    """One run's summary from its compactness-ratio series ``ratios`` sampled at ``t`` [s].

    ``final_positions`` (2, N) m; ``min_pair`` the smallest pair distance over the run [m].
    """
    r = as_float_array(ratios, "ratios", shape=(None,))
    lcf = largest_cluster_fraction(final_positions, d_link)
    return AggregationSummary(compactness_ratio=float(r[-1]), largest_cluster_fraction=lcf,
                              t90_s=time_to_fraction(t, r), min_pair_m=float(min_pair),
                              success=success(lcf, min_pair, d_phi))
