"""The closest pair of agents and the pairs in contact, step after step, on the true positions.

A study measures two things of the true poses at every step: the smallest pair distance (the
run's ``min_pair_m``) and, when it is below the contact distance ``d_phi``, how many pairs are
closer than ``d_phi`` (its ``collisions``).  A k-d tree per step
(``robotarium_agg.studies.comparison._pair_check``) costs more than the rest of a step at
N = 800.  :class:`PairMonitor` keeps a neighbour list with a skin
(:class:`~robotarium_agg.core.neighbours.NeighbourList`) over the true positions instead, and
recomputes every listed pair's distance exactly each step, so its numbers are those of the tree
bit for bit:

* the closest pair: ``sqrt(min(dx^2 + dy^2))`` over the listed pairs, the arithmetic of
  ``cKDTree.query`` (two squares summed, one correctly rounded ``sqrt``, which is monotone).
  A list holds every pair within its ``bound``; when the closest listed pair is farther than
  that (a thinly spread swarm, or none listed) the tree is asked, as ``_pair_check`` does;
* the pairs in contact: those with ``hypot(dx, dy) < d_phi``, the strict test
  ``_pair_check`` applies to the tree's ``query_pairs(d_phi)``.  The list's radius is at
  least ``d_phi``, so every such pair is listed.

Up to :data:`DENSE_MAX` agents every pair is compared (no list).  "Bit for bit" is the
tests' finding on this platform (scipy's distance sums two squares and takes one ``sqrt``, as
here; a build that fused the multiply-adds could differ in the last bit).  numpy and scipy
only.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import ShapeError, ValueRangeError
from .neighbours import NeighbourList
from .validate import positive, positive_int

__all__ = ["DENSE_MAX", "PairMonitor"]

FloatArray = NDArray[np.float64]

#: Up to this many agents the monitor compares every pair (190 pairs at N = 20).
DENSE_MAX = 64


def _tree_min_pair(xy: FloatArray) -> float:
    from scipy.spatial import cKDTree

    pts = np.ascontiguousarray(xy.T)
    return float(cKDTree(pts).query(pts, k=2)[0][:, 1].min())


class PairMonitor:
    """Closest pair and contacts of ``n`` agents, for positions that move a little each step.

    Parameters
    ----------
    n : int
        Number of agents (>= 2).
    d_phi : float
        Contact distance [m]: a pair closer than this is a collision.
    radius : float, optional
        Radius of the neighbour list [m], at least ``d_phi`` (default ``2 d_phi``).
    skin : float, optional
        Skin of the list [m] (default ``radius``): rebuilt once an agent moved ``skin / 2``.
    cell_pairs : callable, optional
        The list's cell search (:attr:`NeighbourList.cell_pairs`), e.g. the compiled one of
        :mod:`robotarium_agg.sim.numba_path`; same results.

    Attributes
    ----------
    tree_calls : int
        Closest-pair queries the list could not answer (a k-d tree was built).
    """

    def __init__(self, n: int, d_phi: float, *, radius: float | None = None,
                 skin: float | None = None, cell_pairs: Any = None) -> None:
        self.n = positive_int(n, "n", minimum=2)
        self.d_phi = positive(d_phi, "d_phi")
        r = 2.0 * self.d_phi if radius is None else positive(radius, "radius")
        if r < self.d_phi:
            raise ValueRangeError(f"radius: expected at least d_phi = {self.d_phi} m, got {r} m")
        self.tree_calls = 0
        self._nb: NeighbourList | None = None
        self._iu: tuple[NDArray[np.intp], NDArray[np.intp]] | None = None
        if self.n <= DENSE_MAX:
            self._iu = np.triu_indices(self.n, 1)
        else:
            self._nb = NeighbourList(r, r if skin is None else positive(skin, "skin"))
            if cell_pairs is not None:
                self._nb.cell_pairs = cell_pairs

    def _deltas(self, xy: FloatArray) -> tuple[FloatArray, FloatArray, float]:
        """Coordinate differences of the listed (or all) pairs, and the list's bound [m]."""
        x, y = xy[0], xy[1]
        if self._iu is not None:
            i, j = self._iu
            return x[j] - x[i], y[j] - y[i], math.inf
        assert self._nb is not None
        order, p, q, bound = self._nb.sorted_pairs(xy)
        xs, ys = x[order], y[order]
        return xs[q] - xs[p], ys[q] - ys[p], bound

    def check(self, xy: FloatArray) -> tuple[float, int]:
        """``(closest pair distance [m], number of pairs closer than d_phi)`` for positions
        ``xy`` (2, N) [m]; the numbers of ``_pair_check(xy, d_phi)`` (its ``len(pairs)``)."""
        if not (isinstance(xy, np.ndarray) and xy.shape == (2, self.n) and xy.dtype.kind == "f"):
            got = (f"{type(xy).__name__}" if not isinstance(xy, np.ndarray)
                   else f"shape {xy.shape}, dtype {xy.dtype}")
            raise ShapeError(f"xy: expected a float array of shape (2, {self.n}) [m], got {got}")
        dx, dy, bound = self._deltas(xy)
        if dx.size:
            d2 = dx * dx + dy * dy
            mn = math.sqrt(float(d2.min()))
        else:
            d2, mn = dx, math.inf
        if not mn <= bound:
            self.tree_calls += 1
            mn = _tree_min_pair(xy)
        if mn >= self.d_phi:
            return mn, 0
        # a prefilter on the squares, then the strict test on hypot, as _pair_check
        near = (d2 <= self.d_phi * self.d_phi * (1.0 + 1e-9)).nonzero()[0]
        return mn, int(np.count_nonzero(np.hypot(dx[near], dy[near]) < self.d_phi))

    def contacts(self, xy: FloatArray) -> int:
        """Number of pairs closer than ``d_phi`` for positions ``xy`` (2, N) [m]."""
        return self.check(xy)[1]
