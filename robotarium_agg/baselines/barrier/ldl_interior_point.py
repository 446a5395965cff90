"""Exact back end for dense scenes: the interior point on a screened row set, factorized by qdldl.

The same centralized barrier QP as :mod:`.interior_point` (Wang, Ames, Egerstedt 2017; rows
``C u <= d`` in m/s), the same Mehrotra iteration, crossover and certificate (the KKT (natural)
residual ``max_k |min(lam_k, s_k)|`` over *every* row), with four changes that make a call
cheaper on the dense scenes:

* **Screening.** The interior point runs only on the rows whose slack at a reference velocity
  is at most ``margin`` (m/s): the previous call's answer (this object's, same number of agents),
  or on a first call the smaller of the slacks at ``u_nom`` and at ``u = 0``. The rows left out
  are not assumed inactive. If one of them is violated at the interior point's answer, the rows
  within ``margin`` of that answer join and the interior point runs again, from there; the
  crossover runs on all rows (a violated row joins its active set); the answer is certified over
  all rows, and if it is not, the rows within ``margin`` of it join and the interior point runs
  again (at most ``_ROUNDS`` runs in all; then projected Newton on the dual polishes, as in
  :mod:`.interior_point`). A left-out row that is satisfied at the answer has ``lam = 0`` and
  slack ``>= 0`` and does not change the KKT residual, so a certified answer is the minimiser of
  the full QP. On the dense scene (0.2 m grid, N = 2000) ``margin = 0.02`` m/s keeps about 5,400
  of the 27,553 rows, and the factor of the normal matrix has about 130,000 entries instead of
  320,000.
* **qdldl.** Each iteration factorizes the upper triangle of ``I + C_R^T diag(lam / w) C_R``
  with qdldl (the LDL^T of OSQP; Stellato et al.): the ordering (AMD) and symbolic analysis are
  done once per screened row set and the numeric factorization is redone in place
  (``Solver.update``) at every iteration. The crossover's ``(C_A C_A^T + delta I)`` solves use
  qdldl too, the factorization kept while the active set does not change.
* **Warm start.** The interior point starts from the previous call's multipliers (pairs
  matched by ``(i, j)`` across pair-set rebuilds) and the slacks of the previous answer, both
  shifted by ``_WARM_SHIFT * margin`` into the interior.
* **Crossover weights.** The proximal weights ``_CROSSOVER`` (1e-4, then 1e-3) instead of 1e-5,
  tried in turn from the same interior-point answer.

qdldl is imported when the back end is made (it comes with ``osqp``, in the extra
``robotarium-agg[baselines]``); if it is missing, an ``ImportError`` names the solver and the
extra (:func:`~robotarium_agg.core.optional.optional_import`, as for OSQP and cvxpy).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from ...core.optional import optional_import
from ...core.validate import FloatArray
from .components import _Layout
from .constraints import Pattern, carry_rows
from .dual_newton import _DIVERGED, projected_newton
from .interior_point import crossover, interior_point, layout_rows, row_entry_pairs
from .results import RawSolve

__all__ = ["LdlInteriorPointBackend", "UpperNormal"]

#: How many times the interior point may run per call (screened, then grown row sets).
_ROUNDS = 3
#: A warm start is the reference answer's multipliers and slacks plus this times ``margin``
#: (0.01 m/s at the default margin: 11-13 iterations instead of 19 on the dense scene at
#: N = 2000; shifts of 0.25 to 3 times the margin measured the same).
_WARM_SHIFT = 0.5
#: Proximal weights and most steps of the crossover, tried in turn from the same interior-point
#: answer until one is certified. :mod:`.interior_point` uses 1e-5 and 12 steps: on the dense
#: scene at N = 2000 (calls 4-6 of a trajectory) that wandered off (multiplier steps of 1e-2 from
#: rows 1e-8 m/s off tight) and stalled at 2e-9 m/s; 1e-4 certified every call in 4-6 steps. At
#: N = 10000 1e-4 flip-flopped between active sets for 20 steps on one call, where 1e-3 (smaller
#: steps, slower convergence) was certified in 17; 1e-2 stalled at 2e-10 m/s. The
#: factorization is kept while the active set does not change (a step then costs one solve).
_CROSSOVER = ((1e-4, 20), (1e-3, 30))


def _import_qdldl() -> Any:
    return optional_import("qdldl", extra="baselines",
                           needed_by="SparseBarrier(solver='ldl_interior_point')")


class UpperNormal:
    """The upper triangle (CSC) of ``I + C^T diag(D) C`` for a CSR ``C``, factorized by qdldl.

    The pattern is fixed by ``C``'s structure and the products of ``C``'s entries are taken once;
    :meth:`factor` computes the values (one weighted ``bincount`` over the rows' entry pairs),
    factorizes on the first call and re-factorizes numerically (same ordering and symbolic
    analysis) on later ones, and returns the solve.
    """

    def __init__(self, C: sp.csr_matrix, qdldl: Any) -> None:
        n = C.shape[1]
        rows_of, p, q, ci, cj = row_entry_pairs(C)
        up = ci <= cj  # upper triangle: row index <= column index
        p, q, ci, cj = p[up], q[up], ci[up], cj[up]
        diag = np.arange(n, dtype=np.int64)
        key = np.concatenate([cj * n + ci, diag * n + diag])  # column-major order
        uniq, inv = np.unique(key, return_inverse=True)
        self.term_row = rows_of[p]
        self.pq = C.data[p] * C.data[q]
        self.inv = inv[: len(p)]
        self.nnz = len(uniq)
        self.base = np.bincount(inv[len(p):], minlength=self.nnz).astype(np.float64)  # I
        self.indices = (uniq % n).astype(np.int32)
        self.indptr = np.zeros(n + 1, dtype=np.int32)
        np.cumsum(np.bincount(uniq // n, minlength=n), out=self.indptr[1:])
        self.n = n
        self._qdldl = qdldl
        self._solver: Any = None

    def factor(self, D: FloatArray) -> Callable[[FloatArray], FloatArray]:
        """Factorize ``I + C^T diag(D) C`` and return its solve."""
        vals = self.base + np.bincount(self.inv, weights=D[self.term_row] * self.pq,
                                       minlength=self.nnz)
        K = sp.csc_matrix((vals, self.indices, self.indptr), shape=(self.n, self.n))
        if self._solver is None:
            self._solver = self._qdldl.Solver(K, upper=True)
        else:
            self._solver.update(K, upper=True)
        solve: Callable[[FloatArray], FloatArray] = self._solver.solve
        return solve

    @property
    def factor_nnz(self) -> int:
        """Entries of the last factor ``L`` (0 before the first :meth:`factor`)."""
        return 0 if self._solver is None else int(self._solver.factors()[0].nnz)


def gram_solver(qdldl: Any) -> Callable[[sp.csr_matrix, float, FloatArray], FloatArray]:
    """``(Cf, delta, rhs) -> (Cf Cf^T + delta I)^-1 rhs`` by qdldl (the rhs if that fails).

    The last factorization is kept and reused while ``Cf`` and ``delta`` are the same (the
    crossover's proximal steps on an unchanged active set).
    """
    last: list[Any] = [None, None]  # (key arrays, solver)

    def same(Cf: sp.csr_matrix, delta: float) -> bool:
        key = last[0]
        return (key is not None and key[3] == delta and key[4] == Cf.shape
                and np.array_equal(key[0], Cf.indptr) and np.array_equal(key[1], Cf.indices)
                and np.array_equal(key[2], Cf.data))

    def solve(Cf: sp.csr_matrix, delta: float, rhs: FloatArray) -> FloatArray:
        if not same(Cf, delta):
            k = Cf.shape[0]
            G = sp.triu((Cf @ Cf.T).tocsr(), format="csc") + delta * sp.identity(k, format="csc")
            try:
                last[1] = qdldl.Solver(G.tocsc(), upper=True)
            except (RuntimeError, ValueError):  # not factorizable to working precision
                last[0] = last[1] = None
                return rhs.copy()
            last[0] = (Cf.indptr.copy(), Cf.indices.copy(), Cf.data.copy(), delta, Cf.shape)
        out = np.asarray(last[1].solve(rhs))
        return out if np.all(np.isfinite(out)) else rhs.copy()

    return solve


class _WoodburySolve:
    """``(A, delta, r) -> (C_A C_A^T + delta I)^-1 r`` for the crossover, on the interior
    point's factorization pattern when the rows ``A`` are all among its rows ``R``.

    By Woodbury, ``(C_A C_A^T + delta I)^-1 r = (r - C_A K^-1 C_A^T r / delta) / delta`` with
    ``K = I + C_A^T C_A / delta``, which is :class:`UpperNormal`'s matrix of ``C_R`` with
    ``D = 1 / delta`` on ``A`` and 0 on the rest of ``R``: a numeric re-factorization (the
    ordering and symbolic analysis of the interior point's iterations) instead of a new Gram
    matrix, its product and its ordering. Kept while ``A`` and ``delta`` do not change. Rows
    outside ``R`` (violated rows the screening left out) go to ``gram`` (:func:`gram_solver`).
    """

    def __init__(self, C: sp.csr_matrix, rows: NDArray[np.int64], normal: UpperNormal,
                 gram: Callable[[sp.csr_matrix, float, FloatArray], FloatArray]) -> None:
        self.C, self.normal, self.gram = C, normal, gram
        self.pos = np.full(C.shape[0], -1, dtype=np.int64)
        self.pos[rows] = np.arange(len(rows))
        self.Cr = C[rows]
        self._key: tuple[NDArray[np.int64], float] | None = None
        self._solve: Callable[[FloatArray], FloatArray] | None = None

    def __call__(self, A: NDArray[np.int64], delta: float, r: FloatArray) -> FloatArray:
        loc = self.pos[A]
        if np.any(loc < 0):
            return self.gram(self.C[A], delta, r)
        key = self._key
        if key is None or key[1] != delta or not np.array_equal(key[0], loc):
            D = np.zeros(self.Cr.shape[0])
            D[loc] = 1.0 / delta
            try:
                self._solve = self.normal.factor(D)
            except (RuntimeError, ValueError):  # not factorizable: the Gram matrix instead
                self._key = None
                return self.gram(self.C[A], delta, r)
            self._key = (loc.copy(), delta)
        assert self._solve is not None  # set with the key
        full = np.zeros(self.Cr.shape[0])
        full[loc] = r
        z = self._solve(self.Cr.T @ full)
        out = (r - (self.Cr @ z)[loc] / delta) / delta
        return out if np.all(np.isfinite(out)) else self.gram(self.C[A], delta, r)


class LdlInteriorPointBackend:
    """Screened interior point with qdldl, crossover, certificate (see module docstring).

    Parameters
    ----------
    tol : float
        KKT (natural) residual in m/s at which the answer counts as solved.
    margin : float
        Screening margin in m/s: the interior point sees the rows whose slack at the reference
        velocity is at most this.
    max_iter : int
        Interior-point iterations per run at most.
    polish_max_iter : int
        Projected-Newton iterations of the polish at most.
    v_bound : float
        Largest speed the speed rows admit, m/s (``inf`` without speed rows).
    """

    def __init__(self, *, tol: float, margin: float, max_iter: int = 80,
                 polish_max_iter: int = 200, v_bound: float = float("inf"),
                 delta: float = 1e-10) -> None:
        self._qdldl = _import_qdldl()
        self._gram = gram_solver(self._qdldl)
        self.tol = tol
        self.margin = margin
        self.max_iter = max_iter
        self.polish_max_iter = polish_max_iter
        self.v_bound = v_bound
        self.delta = delta
        self.fallbacks = 0  # never incremented: there is no fallback solver
        self._layout: _Layout | None = None
        self._u_prev: FloatArray | None = None
        self._lam_prev: FloatArray | None = None  # multipliers of the previous call's rows
        self._lam_layout: _Layout | None = None
        #: KKT residual of the last call's answer (m/s); its interior-point iterations (all
        #: runs), crossover and polish solves; interior-point runs; rows the first run kept.
        self.last_kkt = float("nan")
        self.last_iterations = (0, 0)
        self.last_rounds = 0
        self.last_rows = 0

    def forget(self) -> None:
        """Drop the previous answer (the screening reference and warm start of the next call)."""
        self._u_prev = self._lam_prev = self._lam_layout = None

    def _warm_lam(self, lay: _Layout) -> FloatArray | None:
        """The previous call's multipliers on the rows of ``lay`` (pairs matched by ``(i, j)``,
        the per-agent rows by position), None if there are none."""
        old, lam = self._lam_layout, self._lam_prev
        if old is None or lam is None or old.n_agents != lay.n_agents:
            return None
        if old is lay:
            return lam
        out = np.zeros(lay.n_rows)
        for sgn in (1.0, -1.0):
            sel_old = np.flatnonzero(old.sign == sgn)
            sel_new = np.flatnonzero(lay.sign == sgn)
            if not len(sel_old) or not len(sel_new):
                continue
            full = np.zeros(old.pattern.n_rows)
            full[old.src[sel_old]] = lam[sel_old]
            out[sel_new] = carry_rows(old.pattern, lay.pattern, full)[lay.src[sel_new]]
        return out

    def solve(self, pattern: Pattern, data: FloatArray, lower: FloatArray, upper: FloatArray,
              q: FloatArray, rebuilt: bool, x0: FloatArray | None) -> RawSolve:
        """Solve the QP; same arguments as :meth:`.OsqpBackend.solve` (``x0`` unused)."""
        t0 = time.perf_counter()
        lay = self._layout
        if lay is None or lay.pattern is not pattern:
            lay = _Layout(pattern, lower, upper, False)
            self._layout = lay
        C, CT, d, bad = layout_rows(lay, data, lower, upper, t0)
        if bad is not None:
            return bad
        u_nom = -q
        # rows the iteration may keep: all but the pair rows implied by the speed rows
        keep = ~((lay.src < lay.m) & (d >= 2.0 * self.v_bound))
        ref = self._u_prev
        lam_warm = None
        if ref is not None and ref.shape == u_nom.shape:
            slack = d - C @ ref
            lam_warm = self._warm_lam(lay)
        else:
            slack = np.minimum(d - C @ u_nom, d)
        theta = _WARM_SHIFT * self.margin
        work = keep & (slack <= self.margin)
        self.last_rows = int(np.count_nonzero(work))
        it_ipm = it_x = rounds = 0
        kkt = np.inf
        lam = np.zeros(lay.n_rows)
        u = u_nom.copy()
        while True:
            rounds += 1
            rows = np.flatnonzero(work)
            Cr = C[rows]
            normal = UpperNormal(Cr, self._qdldl)
            start = None
            if lam_warm is not None:  # the reference answer, pushed inside
                start = (np.maximum(lam_warm[rows], 0.0) + theta,
                         np.maximum(slack[rows], 0.0) + theta)
            u_r, lam_r, w_r, it, _ = interior_point(
                Cr, Cr.T.tocsr(), d[rows], u_nom, None, max_iter=self.max_iter,
                factor=normal.factor, start=start)
            it_ipm += it
            lam0 = np.zeros(lay.n_rows)
            lam0[rows] = np.maximum(lam_r, 0.0)
            slack = d - C @ u_r
            outside = keep & ~work
            if rounds < _ROUNDS and np.any(outside & (slack < -self.tol)):
                # a row left out is violated: run again with the rows near this answer
                work |= outside & (slack <= self.margin)
                lam_warm = lam0
                continue
            w = np.full(lay.n_rows, np.inf)
            w[rows] = w_r
            row_solve = _WoodburySolve(C, rows, normal, self._gram)
            for delta, steps in _CROSSOVER:
                lam_c, u_c, kkt_c, it_c = crossover(C, CT, d, u_nom, lam0, w, tol=self.tol,
                                                    max_iter=steps, delta=delta,
                                                    row_solve=row_solve)
                it_x += it_c
                if kkt_c < kkt:
                    lam, u, kkt = lam_c, u_c, kkt_c
                if kkt <= self.tol:
                    break
            if kkt <= self.tol or rounds >= _ROUNDS:
                break
            slack = d - C @ u
            grow = outside & (slack <= self.margin)
            if not np.any(grow):
                break
            work |= grow
            lam_warm = lam
        it2, diverged = 0, False
        comp_res = np.array([kkt])
        if kkt > self.tol:  # not certified: projected Newton from there, on every row
            lam, u, comp_res, it2, _, diverged = projected_newton(
                C, CT, d, u_nom, lam, lay.row_comp, lay.var_comp, lay.n_comp, tol=self.tol,
                max_iter=self.polish_max_iter, delta_min=self.delta, spd_solve=self._gram)
        it2 += it_x
        self.last_iterations = (it_ipm, it2)
        self.last_rounds = rounds
        if diverged:
            self.forget()
            return RawSolve(u=None, status="infeasible",
                            solver_status=f"polish: multipliers beyond {_DIVERGED:g} "
                            "(dual unbounded: infeasible rows)", iterations=it_ipm + it2,
                            solve_time=time.perf_counter() - t0)
        kkt = float(np.max(comp_res, initial=0.0))
        self.last_kkt = kkt
        self._u_prev = u.copy()
        self._lam_prev, self._lam_layout = lam, lay
        n = pattern.n_agents
        status = "solved" if kkt <= self.tol else "inaccurate"
        note = (f"screened interior point (qdldl): {self.last_rows} of {int(keep.sum())} rows, "
                f"{rounds} run(s), {it_ipm} iterations, crossover/polish {it2}, KKT residual "
                f"{kkt:.2e} m/s")
        return RawSolve(u=u.reshape(n, 2).T.copy(), status=status, solver_status=note,
                        iterations=it_ipm + it2, solve_time=time.perf_counter() - t0,
                        kkt_residual=kkt)
