"""The rows of the barrier QP as pure functions of the state, and their sparse assembly.

Pair rows (:func:`pair_rows`), speed rows (:func:`speed_rows`) and wall bounds
(:func:`wall_bounds`), all in m/s; their violation by a given ``u``
(:func:`constraint_violation`) and the largest feasible scaling of ``u_nom``
(:func:`max_feasible_scale`); the CSC sparsity :class:`Pattern` the solvers reuse per pair set,
and the stand-alone builder :func:`barrier_constraints` for tests and KKT checks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from ...core.errors import ShapeError, ValueRangeError
from ...core.validate import FloatArray, as_float_array
from .pairs import IntArray, all_pairs
from .params import SPEED_LIMITS, BarrierParams, choice

__all__ = [
    "BarrierConstraints",
    "Pattern",
    "barrier_constraints",
    "build_pattern",
    "carry_rows",
    "constraint_violation",
    "csr_layout",
    "max_feasible_scale",
    "pair_lhs",
    "pair_rows",
    "row_bounds",
    "speed_rows",
    "wall_bounds",
]

_COS_PI_8 = math.cos(math.pi / 8.0)
_S2 = 1.0 / math.sqrt(2.0)


def pair_rows(x: FloatArray, pairs: IntArray, safety_radius: float,
              barrier_gain: float) -> tuple[FloatArray, FloatArray]:
    """Pair rows ``-g_k^T (u_i - u_j) <= b_k`` of the barrier QP, one per pair ``k = (i, j)``.

    rps's row ``-2 e^T (u_i - u_j) <= gamma h^3`` (``e = x_i - x_j``, ``h = ||e||^2 - r^2``;
    Wang et al. 2017, ``dh/dt >= -gamma h^3``) divided by ``2 ||e||``: ``g = e/||e||`` and
    ``b = gamma h^3 / (2 ||e||)`` in m/s. For coincident agents (``e = 0``) the row is kept
    undivided, ``0 <= -gamma r^6``, which is infeasible, as in rps.

    Parameters
    ----------
    x : ndarray, shape (2, N)
        Positions in m.
    pairs : ndarray of int, shape (M, 2)
        Pair indices ``(i, j)``.
    safety_radius, barrier_gain : float
        ``r`` in m and ``gamma``.

    Returns
    -------
    g : ndarray, shape (M, 2)
        Unit directions ``(x_i - x_j)/||x_i - x_j||`` (zero for coincident agents).
    b : ndarray, shape (M,)
        Right-hand sides in m/s.
    """
    i, j = pairs[:, 0], pairs[:, 1]
    # one-dimensional gathers (x[:, i] on the (2, N) array costs about twice as much)
    x0, x1 = x[0], x[1]
    e0 = x0.take(i) - x0.take(j)
    e1 = x1.take(i) - x1.take(j)
    d2 = e0 * e0 + e1 * e1
    d = np.sqrt(d2)
    rhs = barrier_gain * (d2 - safety_radius * safety_radius) ** 3
    pos = d > 0.0
    inv = np.divide(1.0, d, out=np.zeros_like(d), where=pos)
    g = np.empty((len(d), 2))
    np.multiply(e0, inv, out=g[:, 0])
    np.multiply(e1, inv, out=g[:, 1])
    b = np.where(pos, 0.5 * rhs * inv, rhs)
    return g, b


def pair_lhs(g: FloatArray, pairs: IntArray, u: FloatArray) -> FloatArray:
    """Left sides ``-g_k^T (u_i - u_j)`` of the pair rows, in m/s, shape (M,)."""
    i, j = pairs[:, 0], pairs[:, 1]
    u0, u1 = u[0], u[1]
    du0 = u0.take(i) - u0.take(j)
    du1 = u1.take(i) - u1.take(j)
    return -(g[:, 0] * du0 + g[:, 1] * du1)


def speed_rows(v_max: float, speed_limit: str) -> tuple[FloatArray, float]:
    """Per-agent speed rows ``-c <= G u_i <= c`` (two-sided).

    Returns
    -------
    G : ndarray, shape (k, 2)
        Face normals: the octagon's 8 faces as 4 two-sided rows (normals at 0, 45, 90 and
        135 degrees), the box's 4 faces as 2, none for ``"none"``.
    c : float
        Face offset in m/s: ``v_max cos(pi/8)`` for the inscribed octagon, ``v_max`` for the box.
    """
    kind = choice(speed_limit, "speed_limit", SPEED_LIMITS)
    if kind == "octagon":
        return np.array([[1.0, 0.0], [0.0, 1.0], [_S2, _S2], [_S2, -_S2]]), v_max * _COS_PI_8
    if kind == "box":
        return np.eye(2), float(v_max)
    return np.zeros((0, 2)), math.inf


def wall_bounds(x: FloatArray, boundary: tuple[float, float, float, float], safety_radius: float,
                boundary_gain: float) -> tuple[FloatArray, FloatArray]:
    """Bounds ``lo <= u <= hi`` of the wall rows (rps v1 ``..._with_boundary``, L141-160).

    ``hi_x = k (x_max - r/2 - x)^3`` and ``lo_x = -k (x - x_min - r/2)^3``, likewise for y:
    the barrier ``dh/dt >= -k h^3`` of the wall distance ``h`` less ``r/2``.

    Returns
    -------
    lo, hi : ndarray, shape (2, N)
        In m/s.
    """
    x_min, x_max, y_min, y_max = boundary
    half = 0.5 * safety_radius
    lo = np.empty_like(x)
    hi = np.empty_like(x)
    lo[0] = -boundary_gain * (x[0] - x_min - half) ** 3
    hi[0] = boundary_gain * (x_max - half - x[0]) ** 3
    lo[1] = -boundary_gain * (x[1] - y_min - half) ** 3
    hi[1] = boundary_gain * (y_max - half - x[1]) ** 3
    return lo, hi


def constraint_violation(u: FloatArray, pairs: IntArray, g: FloatArray, b: FloatArray,
                         G: FloatArray, c: float, lo: FloatArray | None = None,
                         hi: FloatArray | None = None, *,
                         lhs: FloatArray | None = None) -> float:
    """Largest violation of the QP rows by ``u`` (2, N), in m/s; 0 if ``u`` is feasible.

    ``lhs``: ``pair_lhs(g, pairs, u)`` if the caller has it already (not recomputed).
    """
    worst = 0.0
    if len(pairs):
        left = pair_lhs(g, pairs, u) if lhs is None else lhs
        worst = max(worst, float(np.max(left - b)))
    if len(G):
        worst = max(worst, float(np.max(np.abs(G @ u)) - c))
    if lo is not None and hi is not None:
        worst = max(worst, float(np.max(lo - u)), float(np.max(u - hi)))
    return worst


def max_feasible_scale(u_nom: FloatArray, pairs: IntArray, g: FloatArray, b: FloatArray,
                        G: FloatArray, c: float, lo: FloatArray | None,
                        hi: FloatArray | None) -> float:
    """Largest ``s`` in [0, 1] with ``s u_nom`` meeting every row that ``u = 0`` meets."""
    ratios = [np.array([1.0])]
    if len(pairs):
        a = pair_lhs(g, pairs, u_nom)
        m = a > 0
        ratios.append(np.maximum(b[m], 0.0) / a[m])
    if len(G):
        a = np.abs(G @ u_nom).ravel()
        m = a > 0
        ratios.append(c / a[m])
    if lo is not None and hi is not None:
        up = u_nom > 0
        dn = u_nom < 0
        ratios.append(np.maximum(hi[up], 0.0) / u_nom[up])
        ratios.append(np.maximum(-lo[dn], 0.0) / -u_nom[dn])
    return float(min(np.min(r) for r in ratios if r.size))



@dataclass(frozen=True, eq=False)
class Pattern:
    """CSC sparsity pattern of the constraint matrix for one pair set.

    Rows: ``M`` pair rows, then ``k`` speed rows per agent (agent-major), then 2 wall rows per
    agent ``[x, y]`` (agent-major). Columns: ``u`` stacked agent-major ``[u_1x, u_1y, u_2x, ...]``
    (rps's Fortran order).
    """

    n_agents: int
    pairs: IntArray
    n_speed: int  # speed rows per agent
    walls: bool
    indices: NDArray[np.int64]
    indptr: NDArray[np.int64]
    pair_pos: NDArray[np.int64]  # positions of the 4M pair entries in CSC data
    const_data: FloatArray  # CSC data with the pair entries set to 0

    @property
    def n_rows(self) -> int:
        return len(self.pairs) + self.n_agents * (self.n_speed + (2 if self.walls else 0))

    def data(self, g: FloatArray) -> FloatArray:
        """CSC data for pair directions ``g`` (M, 2): entries ``-g`` at agent i, ``+g`` at j."""
        out = self.const_data.copy()
        out[self.pair_pos] = np.concatenate([-g, g], axis=1).ravel()
        return out

    def matrix(self, g: FloatArray) -> sp.csc_matrix:
        return sp.csc_matrix((self.data(g), self.indices, self.indptr),
                             shape=(self.n_rows, 2 * self.n_agents))


def build_pattern(n: int, pairs: IntArray, G: FloatArray, walls: bool) -> Pattern:
    """CSC sparsity pattern for ``n`` agents, the given pairs, speed normals ``G`` and walls.

    Parameters
    ----------
    n : int
        Number of agents.
    pairs : ndarray of int64, shape (M, 2)
        Pair indices ``(i, j)``, one pair row each.
    G : ndarray, shape (k, 2)
        Speed-row normals (:func:`speed_rows`), ``k`` rows per agent.
    walls : bool
        Whether the 2 wall rows per agent are present.

    Returns
    -------
    Pattern
    """
    m = len(pairs)
    i, j = pairs[:, 0], pairs[:, 1]
    rows_p = np.repeat(np.arange(m, dtype=np.int64), 4)
    cols_p = np.stack([2 * i, 2 * i + 1, 2 * j, 2 * j + 1], axis=1).ravel()
    agents = np.arange(n, dtype=np.int64)
    k = len(G)
    gr, gc = np.nonzero(G)
    rows_s = (m + k * agents[:, None] + gr[None, :]).ravel()
    cols_s = (2 * agents[:, None] + gc[None, :]).ravel()
    vals_s = np.tile(G[gr, gc], n)
    parts_r = [rows_p, rows_s]
    parts_c = [cols_p, cols_s]
    parts_v = [np.zeros(4 * m), vals_s]
    if walls:
        w0 = m + k * n
        parts_r.append(w0 + np.arange(2 * n, dtype=np.int64))
        parts_c.append(np.arange(2 * n, dtype=np.int64))
        parts_v.append(np.ones(2 * n))
    rows = np.concatenate(parts_r).astype(np.int64)
    cols = np.concatenate(parts_c).astype(np.int64)
    vals = np.concatenate(parts_v)
    order = np.lexsort((rows, cols))
    inv = np.empty_like(order)
    inv[order] = np.arange(len(order))
    indptr = np.zeros(2 * n + 1, dtype=np.int64)
    np.cumsum(np.bincount(cols, minlength=2 * n), out=indptr[1:])
    return Pattern(n_agents=n, pairs=pairs, n_speed=k, walls=walls, indices=rows[order],
                    indptr=indptr, pair_pos=inv[: 4 * m], const_data=vals[order])


def csr_layout(pattern: Pattern) -> tuple[NDArray[np.int64], NDArray[np.int32], NDArray[np.int32]]:
    """CSR form of ``pattern``: ``(perm, indices, indptr)`` with CSR data ``= csc_data[perm]``.

    Column indices are sorted within each row, so a pair row ``(i, j)`` with ``i < j`` has its
    entries in the order ``2i, 2i+1, 2j, 2j+1``.
    """
    nnz = len(pattern.indices)
    csr = sp.csc_matrix((np.arange(1, nnz + 1, dtype=np.float64), pattern.indices,
                         pattern.indptr), shape=(pattern.n_rows, 2 * pattern.n_agents)).tocsr()
    csr.sort_indices()
    return csr.data.astype(np.int64) - 1, csr.indices, csr.indptr


def carry_rows(old: Pattern, new: Pattern, values: NDArray[Any]) -> NDArray[Any]:
    """Per-row ``values`` of ``old`` carried to the rows of ``new`` (zero where there is none).

    Pair rows are matched by ``(i, j)``; the speed and wall rows, which are per agent, are
    carried by position when both patterns have the same agents, speed rows and walls.
    """
    out = np.zeros(new.n_rows, dtype=values.dtype)
    if old.n_agents != new.n_agents or len(values) != old.n_rows:
        return out
    n = new.n_agents
    m_old, m_new = len(old.pairs), len(new.pairs)
    if m_old and m_new:
        k_old = old.pairs[:, 0] * n + old.pairs[:, 1]
        k_new = new.pairs[:, 0] * n + new.pairs[:, 1]
        pos = np.minimum(np.searchsorted(k_old, k_new), m_old - 1)
        hit = k_old[pos] == k_new
        out[:m_new][hit] = values[:m_old][pos[hit]]
    if old.n_speed == new.n_speed and old.walls == new.walls:
        out[m_new:] = values[m_old:]
    return out


def row_bounds(pattern: Pattern, b: FloatArray, c: float, lo: FloatArray | None,
               hi: FloatArray | None) -> tuple[FloatArray, FloatArray]:
    """Stacked bounds ``lower <= A u <= upper`` in the row order of ``pattern``, in m/s.

    Parameters
    ----------
    pattern : Pattern
    b : ndarray, shape (M,)
        Pair right-hand sides (:func:`pair_rows`); the pair rows have no lower bound.
    c : float
        Speed face offset (:func:`speed_rows`), two-sided.
    lo, hi : ndarray, shape (2, N), or None
        Wall bounds (:func:`wall_bounds`); required when ``pattern.walls``.

    Returns
    -------
    lower, upper : ndarray, shape (pattern.n_rows,)
    """
    n, k = pattern.n_agents, pattern.n_speed
    lower = [np.full(len(b), -np.inf), np.full(k * n, -c)]
    upper = [b, np.full(k * n, c)]
    if pattern.walls:
        assert lo is not None and hi is not None  # internal invariant, not user input
        lower.append(lo.T.ravel())
        upper.append(hi.T.ravel())
    return np.concatenate(lower), np.concatenate(upper)


@dataclass(frozen=True, eq=False)
class BarrierConstraints:
    """The constraints ``lower <= A u <= upper`` of the barrier QP for one state.

    ``u`` is stacked agent-major, ``u[2 a] = u_x`` and ``u[2 a + 1] = u_y`` of agent ``a``
    (``u.T.ravel()`` of a (2, N) array). Rows: ``n_pair_rows`` pair rows (:func:`pair_rows`),
    then ``n_speed_rows`` speed rows (:func:`speed_rows`), then ``n_wall_rows`` wall rows
    (:func:`wall_bounds`). All rows are in m/s.

    Attributes
    ----------
    A : scipy.sparse.csc_matrix, shape (m, 2N)
    lower, upper : ndarray, shape (m,)
        ``-inf`` where a row has no lower bound.
    pairs : ndarray of int64, shape (M, 2)
    n_pair_rows, n_speed_rows, n_wall_rows : int
    """

    A: sp.csc_matrix
    lower: FloatArray
    upper: FloatArray
    pairs: IntArray
    n_pair_rows: int
    n_speed_rows: int
    n_wall_rows: int


def barrier_constraints(x: FloatArray, pairs: IntArray | None, params: BarrierParams
                        ) -> BarrierConstraints:
    """Constraint matrix and bounds of the barrier QP at positions ``x`` for the given pairs.

    Parameters
    ----------
    x : ndarray, shape (2, N)
        Positions in m.
    pairs : ndarray of int, shape (M, 2), or None
        Pairs to include; None means every pair (as rps).
    params : BarrierParams

    Returns
    -------
    BarrierConstraints
    """
    xa = as_float_array(x, "x", shape=(2, None))
    n = xa.shape[1]
    pr = all_pairs(n) if pairs is None else _check_pairs(pairs, n)
    G, c = speed_rows(params.v_max, params.speed_limit)
    pattern = build_pattern(n, pr, G, params.boundary is not None)
    g, b = pair_rows(xa, pr, params.safety_radius, params.barrier_gain)
    lo = hi = None
    if params.boundary is not None:
        assert params.boundary_gain is not None  # set by BarrierParams
        lo, hi = wall_bounds(xa, params.boundary, params.safety_radius, params.boundary_gain)
    lower, upper = row_bounds(pattern, b, c, lo, hi)
    return BarrierConstraints(A=pattern.matrix(g), lower=lower, upper=upper, pairs=pr,
                              n_pair_rows=len(pr), n_speed_rows=len(G) * n,
                              n_wall_rows=2 * n if lo is not None else 0)


def _check_pairs(pairs: Any, n: int) -> IntArray:
    arr = np.asarray(pairs)
    if arr.ndim != 2 or arr.shape[1] != 2 or (arr.size and not np.issubdtype(arr.dtype, np.integer)):
        raise ShapeError(f"pairs: expected an integer array of shape (M, 2), got "
                         f"{arr.shape} of dtype {arr.dtype}")
    arr = arr.astype(np.int64).reshape(-1, 2)
    if arr.size and (arr.min() < 0 or arr.max() >= n or np.any(arr[:, 0] == arr[:, 1])):
        raise ValueRangeError(f"pairs: expected distinct indices in [0, {n - 1}], got "
                              f"min {arr.min()}, max {arr.max()}")
    return arr

