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

numpy and scipy only.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .validate import positive

__all__ = ["NeighbourList"]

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
        from scipy.spatial import cKDTree  # lazily: small swarms never need it

        tree = cKDTree(np.ascontiguousarray(xy.T), balanced_tree=False, compact_nodes=False)
        p = tree.query_pairs(self.radius + self.skin, output_type="ndarray")
        self._i = np.ascontiguousarray(p[:, 0], dtype=np.int64)
        self._j = np.ascontiguousarray(p[:, 1], dtype=np.int64)
