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

import itertools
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
        self._order: IntArray = np.zeros(0, dtype=np.int64)
        self._p: IntArray = np.zeros(0, dtype=np.int64)
        self._q: IntArray = np.zeros(0, dtype=np.int64)
        self._ij: tuple[IntArray, IntArray] | None = None
        #: constants of the sensor model the cone kernel derives (its own cache, see
        #: ``robotarium_agg.core.sensing._listed_constants``)
        self.model_cache: tuple[Any, ...] | None = None
        #: the same for the target ring's squared bounds (``sensing._radius_bounds``)
        self.radius_cache: tuple[Any, ...] | None = None
        #: the build's cell list, ``f(xy, r, sorted_space=True) -> (order, p, q) or None``:
        #: :func:`cell_pairs`, or a compiled one with the same results
        #: (``robotarium_agg.sim.numba_path.cell_pairs``)
        self.cell_pairs: Any = cell_pairs

    def pairs(self, xy: FloatArray) -> tuple[IntArray, IntArray, float]:
        """The listed pairs for positions ``xy`` (2, N) in m, and a distance bound in m.

        Returns ``(i, j, bound)``: every pair within ``radius`` of each other is listed, and every
        pair *not* listed is farther apart than ``bound`` (``>= radius``).
        """
        order, p, q, bound = self.sorted_pairs(xy)
        if self._ij is None:
            self._ij = (order[p], order[q])
        return self._ij[0], self._ij[1], bound

    def sorted_pairs(self, xy: FloatArray) -> tuple[IntArray, IntArray, IntArray, float]:
        """:meth:`pairs` in the list's own agent order: ``(order, p, q, bound)``, the pairs
        being ``(order[p], order[q])`` with ``order[p] < order[q]``.

        ``order`` sorts the agents by cell at the last build, so that agents near each other
        are near each other in it: gathering ``x[order]`` once and then ``xs[q] - xs[p]`` is
        cache-friendly where ``x[j] - x[i]`` jumps across the arrays, and gives the same
        numbers.  The identity order (and ``p, q = i, j``) after a k-d tree build.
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
        bound = math.inf if n < 2 else self.radius + self.skin - 2.0 * disp
        return self._order, self._p, self._q, bound

    def _build(self, xy: FloatArray) -> None:
        self.builds += 1
        self._x0 = xy.copy()
        self._ij = None
        n = xy.shape[1]
        if n < 2:
            self._order = np.arange(n, dtype=np.int64)
            self._p = self._q = np.zeros(0, dtype=np.int64)
            return
        r = self.radius + self.skin
        found = self.cell_pairs(xy, r, sorted_space=True)
        if found is None:
            i, j = tree_pairs(xy, r)
            found = (np.arange(n, dtype=np.int64), i, j)
        self._order, self._p, self._q = found


#: A cell list with more cells than this per agent (a thinly spread swarm) is not built; the
#: k-d tree is used instead.
MAX_CELLS_PER_AGENT = 16

#: comparisons per block of :func:`cell_pairs` (its temporaries, a few bytes each, stay in cache)
_BLOCK = 1 << 16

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


def cell_pairs(xy: FloatArray, r: float, *, sorted_space: bool = False
               ) -> tuple[IntArray, ...] | None:
    """Pairs ``(i, j)``, ``i < j``, of positions ``xy`` (2, N) [m] within ``r`` [m], by a
    cell list; None if the grid would need more than :data:`MAX_CELLS_PER_AGENT` cells per
    agent.  ``sorted_space``: return ``(order, p, q)`` instead, the agents' cell order and
    the pairs as positions in it (``i, j = order[p], order[q]``).

    Every pair within ``r`` is returned, once, and no pair farther than ``r (1 + 1e-9)``.  The
    agents are sorted by cell (square cells of side ``r``, so that a pair within ``r`` is in
    the same or adjacent cells); each agent is compared with the agents after it in its own
    cell and with every agent of the cells at offsets (+1, 0), (-1, +1), (0, +1), (+1, +1),
    so each pair of cells is visited once.  The comparisons are generated as ragged
    expansions (``repeat`` and ``arange``) over blocks of agents, the distances computed on the
    cell-sorted coordinates.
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
    length = end - begin                                     # (N, 5)
    xs, ys = x[order], y[order]
    r2 = (r * (1 + _WIDEN)) ** 2
    # in blocks of agents with at most _BLOCK comparisons each, so that the temporaries stay
    # in cache at 10^5 agents; the pairs found are the same
    per_agent = length.sum(axis=1)
    cum = np.cumsum(per_agent)
    cuts = np.searchsorted(cum, np.arange(_BLOCK, int(cum[-1]) if n else 0, _BLOCK))
    bounds = [0, *np.unique(cuts + 1).tolist(), n]
    found_p, found_q = [], []
    for a0, a1 in itertools.pairwise(bounds):
        if a1 <= a0:
            continue
        ln = length[a0:a1].ravel()
        total = int(ln.sum())
        if total == 0:
            continue
        # ragged expansion: entry e of length L_e gives positions begin_e ... begin_e + L_e - 1
        src = np.repeat(np.arange(a0, a1, dtype=np.int32), per_agent[a0:a1])
        shift = begin[a0:a1].ravel() - (np.cumsum(ln) - ln)
        dst = np.repeat(shift.astype(np.int32), ln)
        dst += np.arange(total, dtype=np.int32)
        dx = xs[dst] - xs[src]
        dy = ys[dst] - ys[src]
        dx *= dx
        dy *= dy
        dx += dy
        keep = (dx <= r2).nonzero()[0]
        found_p.append(src[keep])
        found_q.append(dst[keep])
    if not found_p:
        none = np.zeros(0, dtype=np.int64)
        return (order, none, none) if sorted_space else (none, none)
    ps = np.concatenate(found_p).astype(np.int64)
    qs = np.concatenate(found_q).astype(np.int64)
    a, b = order[ps], order[qs]
    if not sorted_space:
        return np.minimum(a, b), np.maximum(a, b)
    swap = a > b
    return order, np.where(swap, qs, ps), np.where(swap, ps, qs)
