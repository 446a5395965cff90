"""Exact back end for dense scenes: projected Newton on the dual, one connected component at a time.

numpy and scipy only (no OSQP), so a Robotarium submission can carry it.

The barrier QP of :class:`~.certificate.SparseBarrier` (Wang, Ames, Egerstedt 2017) with one-sided
rows ``C u <= d``, solved by projected Newton on its dual (Bertsekas 1982;
:func:`~.dual_newton.projected_newton`, which also documents the maths). Warm-started from the
previous call's multipliers (pairs matched by ``(i, j)``), a trajectory needs one to three
factorizations per call; a degenerate or rank-deficient active set (a jammed grid has about as
many active rows as velocities, with loops) cannot make it cycle, unlike the primal-dual
active-set iteration of :mod:`.active_set`.

Pair rows couple only the two agents of a pair, so ``D`` is a sum over the connected components
of the pair graph: each component has its own residual, its own step length and its own stopping
test, a component that already meets the tolerance is not touched again, and the Newton matrix is
block diagonal over the components still working (one sparse factorization of them all).

``split_pairs=True`` gives the decentralized form of Wang et al. 2017: each pair row
``-g^T (u_i - u_j) <= b`` is replaced by the two rows ``-g^T u_i <= b/2`` (agent i's) and
``g^T u_j <= b/2`` (agent j's), whose sum implies it. Every agent then solves its own small QP
over its neighbours' rows (components are single agents); the result meets every centralized
pair row, and is at least as far from ``u_nom`` as the centralized optimum. ``SparseBarrier``'s
``solver="decentralized"`` solves the same per-agent QPs in one batch with :mod:`.decentralized`;
this form is kept as its reference.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import NDArray
from scipy.sparse.csgraph import connected_components

from ...core.validate import FloatArray
from .constraints import Pattern, carry_rows, csr_layout
from .dual_newton import _DIVERGED, projected_newton
from .results import RawSolve

__all__ = ["ComponentNewtonBackend"]

def _spd_solve(Cf: sp.csr_matrix, delta: float, rhs: FloatArray) -> FloatArray:
    """``(Cf Cf^T + delta I)^-1 rhs`` by one sparse factorization (gradient step if singular)."""
    H = (Cf @ Cf.T).tocsc() + delta * sp.identity(Cf.shape[0], format="csc")
    try:
        lu = spla.splu(H, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                       options={"SymmetricMode": True})
        out = lu.solve(rhs)
    except RuntimeError:  # singular to working precision
        return rhs.copy()
    return out if np.all(np.isfinite(out)) else rhs.copy()


class _Layout:
    """One-sided rows ``C u <= d`` for one pattern: CSR structure, sources, agents, components."""

    def __init__(self, pattern: Pattern, lower: FloatArray, upper: FloatArray,
                 split_pairs: bool) -> None:
        n, m = pattern.n_agents, len(pattern.pairs)
        perm, indices, indptr = csr_layout(pattern)
        n_rows = pattern.n_rows
        # agent of each row of A (pair rows: both agents; the first one for the component label)
        k, w = pattern.n_speed, 2 if pattern.walls else 0
        agents = np.arange(n, dtype=np.int64)
        row_agent = np.concatenate([pattern.pairs[:, 0], np.repeat(agents, k),
                                    np.repeat(agents, w)]).astype(np.int64)
        lengths = np.diff(indptr)
        src_rows: list[NDArray[np.int64]] = []  # per one-sided row: the A row it comes from
        signs: list[FloatArray] = []
        entries: list[NDArray[np.int64]] = []  # CSR entries of A (positions) per one-sided row
        ptr: list[NDArray[np.int64]] = []
        if split_pairs and m:
            # pair row k's CSR entries are [2i, 2i+1, 2j, 2j+1] (i < j): agent i's half, then j's
            start = indptr[:m]
            ent = (start[:, None] + np.arange(4)[None, :]).ravel()
            src = np.repeat(np.arange(m, dtype=np.int64), 2)
            src_rows.append(src)
            signs.append(np.ones(2 * m))
            entries.append(ent)
            ptr.append(np.full(2 * m, 2, dtype=np.int64))
            row_agent_one = pattern.pairs.ravel().astype(np.int64)
            first = m
        else:
            row_agent_one = np.zeros(0, dtype=np.int64)
            first = 0
        rest = np.arange(first, n_rows, dtype=np.int64)
        up = rest[np.isfinite(upper[rest])]
        lo = rest[np.isfinite(lower[rest])]
        for rows, sgn in ((up, 1.0), (lo, -1.0)):
            src_rows.append(rows)
            signs.append(np.full(len(rows), sgn))
            starts, lens = indptr[rows], lengths[rows]
            entries.append(np.repeat(starts - np.cumsum(lens) + lens, lens)
                           + np.arange(int(lens.sum()), dtype=np.int64))
            ptr.append(lens.astype(np.int64))
        self.src = np.concatenate(src_rows)
        self.sign = np.concatenate(signs)
        ent_all = np.concatenate(entries)
        self.half = np.zeros(len(self.src), dtype=bool)
        self.half[: len(row_agent_one)] = True
        self.data_src = perm[ent_all]  # CSC data positions feeding C's CSR data
        self.data_sign = np.repeat(self.sign, np.concatenate(ptr))
        self.indices = indices[ent_all]
        self.indptr = np.concatenate([[0], np.cumsum(np.concatenate(ptr))]).astype(np.int64)
        self.n_rows = len(self.src)
        self.n_agents = n
        agent_of_row = np.concatenate([row_agent_one, row_agent[self.src[len(row_agent_one):]]])
        if split_pairs or m == 0:
            labels = agents
            n_comp = n
        else:
            graph = sp.csr_matrix((np.ones(m), (pattern.pairs[:, 0], pattern.pairs[:, 1])),
                                  shape=(n, n))
            n_comp, labels = connected_components(graph, directed=False)
            labels = labels.astype(np.int64)
        self.n_comp = int(n_comp)
        self.agent_comp = labels
        self.row_comp = labels[agent_of_row]
        self.var_comp = np.repeat(labels, 2)  # of the stacked u entries
        self.pattern = pattern
        self.split = split_pairs
        self.m = m

    def matrix(self, data: FloatArray) -> sp.csr_matrix:
        return sp.csr_matrix((data[self.data_src] * self.data_sign, self.indices, self.indptr),
                             shape=(self.n_rows, 2 * self.n_agents))

    def bounds(self, lower: FloatArray, upper: FloatArray) -> FloatArray:
        d = np.where(self.sign > 0, upper[self.src], -lower[self.src])
        if self.split:
            d[self.half] *= 0.5
        return d


class ComponentNewtonBackend:
    """Projected Newton on the barrier QP's dual, per connected component (see module docstring).

    Parameters
    ----------
    tol : float
        KKT (natural) residual in m/s at which a component is solved.
    max_iter : int
        Newton iterations (factorizations) before the call is reported ``"inaccurate"``.
    split_pairs : bool
        The decentralized form (one small QP per agent over its neighbours).
    delta : float
        Proximal weight: each Newton step minimises ``D(lam) + delta |lam - lam_k|^2 / 2``
        around the current ``lam_k`` (a proximal-point step, Rockafellar 1976), whose Newton
        matrix ``C_F C_F^T + delta I`` stays positive definite on rank-deficient free sets and
        whose line search then accepts full steps; ``D`` still decreases at every step.
    """

    def __init__(self, *, tol: float, max_iter: int, split_pairs: bool = False,
                 delta: float = 1e-10) -> None:
        self.tol = tol
        self.max_iter = max_iter
        self.split_pairs = split_pairs
        self.delta = delta
        self.fallbacks = 0  # never incremented: there is no fallback solver
        self._layout: _Layout | None = None
        self._lam: FloatArray | None = None
        self._lam_layout: _Layout | None = None
        #: KKT residual of the last call's answer, in m/s.
        self.last_kkt = float("nan")
        #: Components and how many of them needed at least one Newton step, last call.
        self.last_components = (0, 0)

    def forget(self) -> None:
        """Drop the multipliers carried between calls."""
        self._lam = self._lam_layout = None

    def _warm(self, lay: _Layout) -> FloatArray:
        old, lam = self._lam_layout, self._lam
        if old is None or lam is None or old.n_agents != lay.n_agents:
            return np.zeros(lay.n_rows)
        if old is lay:
            return lam.copy()
        # carry per (source row of A, sign, half) through the A-row map of the two patterns
        out = np.zeros(lay.n_rows)
        for sgn in (1.0, -1.0):
            for half in (False, True) if lay.split else (False,):
                for part in (0, 1) if half else (0,):
                    sel_old = np.flatnonzero((old.sign == sgn) & (old.half == half))
                    sel_new = np.flatnonzero((lay.sign == sgn) & (lay.half == half))
                    if half:
                        sel_old, sel_new = sel_old[part::2], sel_new[part::2]
                    if not len(sel_old) or not len(sel_new):
                        continue
                    full = np.zeros(old.pattern.n_rows)
                    full[old.src[sel_old]] = lam[sel_old]
                    moved = carry_rows(old.pattern, lay.pattern, full)
                    out[sel_new] = moved[lay.src[sel_new]]
        return np.maximum(out, 0.0)

    def solve(self, pattern: Pattern, data: FloatArray, lower: FloatArray, upper: FloatArray,
              q: FloatArray, rebuilt: bool, x0: FloatArray | None) -> RawSolve:
        """Solve the QP; same arguments as :meth:`.OsqpBackend.solve` (``x0`` unused)."""
        t0 = time.perf_counter()
        lay = self._layout
        if lay is None or lay.pattern is not pattern:
            lay = _Layout(pattern, lower, upper, self.split_pairs)
            self._layout = lay
        C = lay.matrix(data)
        CT = C.T.tocsr()
        d = lay.bounds(lower, upper)
        u_nom = -q
        lam = self._warm(lay)
        bad = (np.diff(C.indptr) == 0) & (d < 0)  # 0 <= d < 0: coincident agents
        if np.any(bad):
            return RawSolve(u=None, status="infeasible", solver_status="row 0 <= d < 0 "
                            "(coincident agents)", iterations=0,
                            solve_time=time.perf_counter() - t0)
        lam, u, comp_res, it, touched, diverged = projected_newton(
            C, CT, d, u_nom, lam, lay.row_comp, lay.var_comp, lay.n_comp, tol=self.tol,
            max_iter=self.max_iter, delta_min=self.delta, spd_solve=_spd_solve)
        if diverged:
            # the dual is unbounded below along a ray: the QP has no feasible point
            return RawSolve(u=None, status="infeasible",
                            solver_status=f"projected Newton: multipliers beyond {_DIVERGED:g} "
                            "(dual unbounded: infeasible rows)", iterations=it,
                            solve_time=time.perf_counter() - t0)
        tol, nc = self.tol, lay.n_comp
        kkt = float(np.max(comp_res, initial=0.0))
        self.last_kkt = kkt
        self.last_components = (nc, int(np.count_nonzero(touched)))
        self._lam, self._lam_layout = lam, lay
        n = pattern.n_agents
        status = "solved" if kkt <= tol else "inaccurate"
        note = (f"projected Newton: {nc} components, {int(np.count_nonzero(touched))} worked, "
                f"KKT residual {kkt:.2e} m/s")
        return RawSolve(u=u.reshape(n, 2).T.copy(), status=status, solver_status=note,
                        iterations=it, solve_time=time.perf_counter() - t0, kkt_residual=kkt)
