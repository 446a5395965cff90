"""Neighbour list with a skin (Verlet list) for the swarm's per-step cone search.

The simulator's sensing needs, every step, every pair of agents closer than the largest sensing
range ``r`` (section II-A's ``d_c``). Rebuilding a k-d tree and querying its pairs every step was
most of a step's cost. A :class:`NeighbourList` keeps the pairs within ``r + skin`` found at its
last build; as long as no agent has moved more than ``skin / 2`` since then, no pair outside the
list can have come within ``r`` (each of the two agents moved at most ``skin / 2``), so the list
still holds every pair the cone search needs. Distances are recomputed exactly every step from
the current positions, so the results are bit-identical to a fresh search (the cone kernel using it,
``robotarium_agg.core.sensing._nearest_agent_listed``, is tested against the reference k-d tree
kernel).

A build finds the pairs with a cell list (:func:`cell_pairs`: agents sorted by the square cell
of side ``radius + skin`` they are in, each cell compared with itself and four of its eight
neighbours, all in a few numpy passes) rather than a k-d tree: at 10,000 agents it is several
times quicker than ``cKDTree.query_pairs`` at the same radius.  Agents spread so thinly that
the grid would have more than :data:`MAX_CELLS_PER_AGENT` cells per agent fall back to the tree.
Either way the list holds every pair within the radius (and possibly a few a hair beyond it),
which is all the kernel needs: which pairs are listed, and in what order, does not change its
results.

numpy and scipy only.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .validate import positive

__all__ = ["MAX_CELLS_PER_AGENT", "NeighbourList", "cell_pairs"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


class NeighbourList:
    """Pairs ``(i, j)``, ``i < j``, within ``radius + skin`` at the last build (a Verlet list).

    Parameters
    ----------
    radius : float
        Distance in m within which every pair must be listed (the largest ``d_c``).
    skin : float
        Extra distance in m searched at a build; the list is rebuilt once some agent has moved
        more than ``skin / 2`` from where it was at the last build.

    Attributes
    ----------
    builds : int
        Number of searches so far (for benchmarks).
    """

    def __init__(self, radius: float, skin: float) -> None:
        self.radius = positive(radius, "radius", allow_zero=True)
        self.skin = positive(skin, "skin")
        self.builds = 0
        self._x0: FloatArray | None = None
        self._i: IntArray = np.zeros(0, dtype=np.int64)
        self._j: IntArray = np.zeros(0, dtype=np.int64)
        #: constants of the sensor model the cone kernel derives (its own cache, see
        #: ``robotarium_agg.core.sensing._listed_constants``)
        self.model_cache: tuple[Any, ...] | None = None
        #: the same for the target ring's squared bounds (``sensing._radius_bounds``)
        self.radius_cache: tuple[Any, ...] | None = None

    def pairs(self, xy: FloatArray) -> tuple[IntArray, IntArray, float]:
        """The listed pairs for positions ``xy`` (2, N) in m, and a distance bound in m.

        Returns ``(i, j, bound)``: every pair within ``radius`` of each other is listed, and every
        pair *not* listed is farther apart than ``bound`` (``>= radius``).
        """
        n = xy.shape[1]
        x0 = self._x0
        disp = math.inf
        if x0 is not None and x0.shape == xy.shape:
            dx = xy - x0
            disp = math.sqrt(float(np.max(dx[0] * dx[0] + dx[1] * dx[1], initial=0.0)))
        if not disp <= 0.5 * self.skin:
            self._build(xy)
            disp = 0.0
        if n < 2:
            return self._i, self._j, math.inf
        return self._i, self._j, self.radius + self.skin - 2.0 * disp

    def _build(self, xy: FloatArray) -> None:
        self.builds += 1
        self._x0 = xy.copy()
        if xy.shape[1] < 2:
            self._i = self._j = np.zeros(0, dtype=np.int64)
            return
        r = self.radius + self.skin
        found = cell_pairs(xy, r)
        if found is None:
            found = tree_pairs(xy, r)
        self._i, self._j = found


#: A cell list with more cells than this per agent (a thinly spread swarm) is not built; the
#: k-d tree is used instead.
MAX_CELLS_PER_AGENT = 16

#: the listed radius is widened by this fraction, so that rounding of the squared distance can
#: never drop a pair within the radius
_WIDEN = 1e-9


def tree_pairs(xy: FloatArray, r: float) -> tuple[IntArray, IntArray]:
    """Pairs ``(i, j)``, ``i < j``, of positions ``xy`` (2, N) [m] within ``r`` [m], by a
    k-d tree (``cKDTree.query_pairs``)."""
    from scipy.spatial import cKDTree  # lazily: small swarms never need it

    tree = cKDTree(np.ascontiguousarray(xy.T), balanced_tree=False, compact_nodes=False)
    p = tree.query_pairs(r * (1 + _WIDEN), output_type="ndarray")
    return (np.ascontiguousarray(p[:, 0], dtype=np.int64),
            np.ascontiguousarray(p[:, 1], dtype=np.int64))


def cell_pairs(xy: FloatArray, r: float) -> tuple[IntArray, IntArray] | None:
    """Pairs ``(i, j)``, ``i < j``, of positions ``xy`` (2, N) [m] within ``r`` [m], by a
    cell list; None if the grid would need more than :data:`MAX_CELLS_PER_AGENT` cells per
    agent.

    Every pair within ``r`` is returned, once, and no pair farther than ``r (1 + 1e-9)``.  The
    agents are sorted by cell (square cells of side ``r``, so that a pair within ``r`` is in
    the same or adjacent cells); each agent is compared with the agents after it in its own
    cell and with every agent of the cells at offsets (+1, 0), (-1, +1), (0, +1), (+1, +1),
    so each pair of cells is visited once.  The comparisons are generated as one ragged
    expansion (``repeat`` and ``arange``), the distances computed on the cell-sorted
    coordinates.
    """
    n = xy.shape[1]
    x, y = xy[0], xy[1]
    x0, y0 = float(x.min()), float(y.min())
    cx = ((x - x0) * (1.0 / r)).astype(np.int64)
    cy = ((y - y0) * (1.0 / r)).astype(np.int64)
    # one empty column on either side and an empty row on top: every neighbour key exists
    w = int(cx.max()) + 3
    h = int(cy.max()) + 2
    cells = w * h
    if cells > max(MAX_CELLS_PER_AGENT * n, 4096):
        return None
    key = cy * w + (cx + 1)
    order = np.argsort(key, kind="stable")
    ks = key[order]
    start = np.zeros(cells + 1, dtype=np.int64)
    np.cumsum(np.bincount(ks, minlength=cells), out=start[1:])
    # per agent (in cell order) five ranges of cell-sorted positions, agent-major: the agents
    # after it in its own cell, then the cells at key +1, +(w - 1), +w, +(w + 1)
    offs = np.array([0, 1, w - 1, w, w + 1], dtype=np.int64)
    nk = ks[:, None] + offs[None, :]                         # (N, 5) keys
    begin = start[nk]
    end = start[nk + 1]
    begin[:, 0] = np.arange(1, n + 1)
    length = (end - begin).ravel()
    total = int(length.sum())
    if total == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    # ragged expansion: entry e of length L_e gives positions begin_e ... begin_e + L_e - 1
    src = np.repeat(np.arange(n, dtype=np.int32), length.reshape(n, 5).sum(axis=1))
    shift = begin.ravel() - (np.cumsum(length) - length)
    dst = np.repeat(shift.astype(np.int32), length)
    dst += np.arange(total, dtype=np.int32)
    xs, ys = x[order], y[order]
    dx = xs[dst] - xs[src]
    dy = ys[dst] - ys[src]
    dx *= dx
    dy *= dy
    dx += dy
    r2 = (r * (1 + _WIDEN)) ** 2
    keep = np.flatnonzero(dx <= r2)
    a, b = order[src[keep]], order[dst[keep]]
    return np.minimum(a, b), np.maximum(a, b)
