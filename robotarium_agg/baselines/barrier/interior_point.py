"""Exact back end for dense scenes: a sparse primal-dual interior-point method, then a Newton polish.

numpy and scipy only. The centralized barrier QP of Wang, Ames, Egerstedt 2017 (ref. [37] of
Shah & Vachhani, RA-L 2019) with one-sided rows ``C u <= d`` (m/s)::

    minimise ||u - u_nom||^2 / 2   subject to   C u + w = d,  w >= 0

is solved by Mehrotra's predictor-corrector interior-point method (Mehrotra, SIAM J. Optim.
2(4), 1992; Nocedal and Wright, *Numerical Optimization*, 2nd ed., Alg. 16.4 for QPs) on the
optimality conditions ``u - u_nom + C^T lam = 0``, ``C u + w - d = 0``, ``lam_k w_k = mu``.
Eliminating ``lam`` and ``w``, each iteration factorizes the ``2N x 2N`` sparse SPD matrix
``I + C^T diag(lam / w) C`` once (SuperLU, symmetric minimum-degree ordering) and solves it twice
(predictor, corrector). Its pattern is fixed per pair set: each row contributes the outer
product of its (at most 4) entries, so its values are one weighted ``bincount`` per iteration.
Pair rows with ``b >= 2 V`` (``V`` the largest speed of the speed rows) are implied by the speed
rows (``|-g^T (u_i - u_j)| <= 2 V``) and left out of the iteration.

An interior-point method approaches the optimum but never reaches it: on the jammed scenes
(more active rows than velocities, degenerate rows with ``lam = w = 0``) ``min(lam_k, w_k)`` only
falls like ``sqrt(mu)``, and rows a few 1e-7 m/s from tight are told from tight ones only once
``mu`` is about 1e-15 (so the iteration runs that far, or until round-off stalls it). The answer
is then made exact by :func:`crossover`: the rows with ``lam > w`` are held as equalities by
proximal steps on the multipliers (one to five sparse solves on the dense scenes measured), and certified
by the KKT (natural) residual ``max_k |min(lam_k, s_k)|`` of at most ``tol`` m/s, reported for
every call. If that fails, Bertsekas' projected Newton on the dual
(:func:`.dual_newton.projected_newton`, per connected component of the pair graph) polishes
from the interior-point multipliers.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import NDArray

from ...core.validate import FloatArray
from .components import _Layout, _spd_solve
from .constraints import Pattern
from .dual_newton import _DIVERGED, projected_newton
from .results import RawSolve

__all__ = ["InteriorPointBackend", "interior_point"]

#: Fraction of the step to the boundary taken (Mehrotra's eta).
_TO_BOUNDARY = 0.995
#: A step shorter than this means round-off stalls the iteration.
_STALL = 1e-8


def row_entry_pairs(C: sp.csr_matrix) -> tuple[NDArray[np.int64], NDArray[np.int64],
                                               NDArray[np.int64], NDArray[np.int64],
                                               NDArray[np.int64]]:
    """Every ordered pair of stored entries ``(p, q)`` that share a row of the CSR ``C``: one
    term each of ``C^T diag(D) C``.  Returns ``(rows_of, p, q, ci, cj)``: the row of each stored
    entry, the pairs' entry indices and their column indices."""
    lens = np.diff(C.indptr)
    rows_of = np.repeat(np.arange(C.shape[0]), lens)
    parts_p, parts_q = [], []
    for ln in np.unique(lens):
        if ln == 0:
            continue
        rows = np.flatnonzero(lens == ln)
        base = C.indptr[rows]
        a, b = np.meshgrid(np.arange(ln), np.arange(ln), indexing="ij")
        parts_p.append((base[:, None] + a.ravel()[None, :]).ravel())
        parts_q.append((base[:, None] + b.ravel()[None, :]).ravel())
    p = np.concatenate(parts_p) if parts_p else np.zeros(0, dtype=np.int64)
    q = np.concatenate(parts_q) if parts_q else np.zeros(0, dtype=np.int64)
    ci, cj = C.indices[p].astype(np.int64), C.indices[q].astype(np.int64)
    return rows_of, p, q, ci, cj


class _NormalPattern:
    """Pattern of ``I + C^T diag(D) C`` for a CSR ``C``: ``values(D)`` gives its CSC data."""

    def __init__(self, C: sp.csr_matrix) -> None:
        n = C.shape[1]
        # every ordered pair of entries (p, q) of the same row: one term of the product
        rows_of, p, q, ci, cj = row_entry_pairs(C)
        diag = np.arange(n, dtype=np.int64)
        key = np.concatenate([ci * n + cj, diag * n + diag])
        uniq, inv = np.unique(key, return_inverse=True)
        self.p, self.q = p, q
        self.term_row = rows_of[p]
        self.inv = inv
        self.n_terms = len(p)
        self.nnz = len(uniq)
        self.rows = (uniq // n).astype(np.int32)
        self.cols = (uniq % n).astype(np.int32)
        # CSC (column-major: uniq sorted by ci * n + cj is row-major; the matrix is symmetric,
        # so the same arrays read as CSC of the transpose, i.e. of itself)
        self.indptr = np.zeros(n + 1, dtype=np.int32)
        np.cumsum(np.bincount(self.rows, minlength=n), out=self.indptr[1:])
        self.n = n
        self.ones = np.ones(n)

    def matrix(self, data: FloatArray, D: FloatArray) -> sp.csc_matrix:
        """``I + C^T diag(D) C`` for the CSR data ``data`` of ``C``."""
        w = D[self.term_row] * data[self.p] * data[self.q]
        vals = np.bincount(self.inv, weights=np.concatenate([w, self.ones]), minlength=self.nnz)
        # copies of the index arrays: the caller may drop zeros in place
        return sp.csc_matrix((vals, self.cols.copy(), self.indptr.copy()), shape=(self.n, self.n))


def layout_rows(lay: _Layout, data: FloatArray, lower: FloatArray, upper: FloatArray,
                t0: float) -> tuple[sp.csr_matrix, sp.csr_matrix, FloatArray, RawSolve | None]:
    """The QP's rows ``C u <= d`` of a layout (C, its transpose, d) and, where a row reads
    ``0 <= d < 0`` (coincident agents), the infeasible answer to return instead (else None);
    ``t0``: the call's start (``time.perf_counter()``) for that answer's solve time."""
    C = lay.matrix(data)
    CT = C.T.tocsr()
    d = lay.bounds(lower, upper)
    bad = None
    if np.any((np.diff(C.indptr) == 0) & (d < 0)):  # 0 <= d < 0: coincident agents
        bad = RawSolve(u=None, status="infeasible", solver_status="row 0 <= d < 0 "
                       "(coincident agents)", iterations=0, solve_time=time.perf_counter() - t0)
    return C, CT, d, bad


def interior_point(C: sp.csr_matrix, CT: sp.csr_matrix, d: FloatArray, u_nom: FloatArray,
                   normal: Callable[[FloatArray], sp.csc_matrix] | None, *, mu_tol: float = 1e-15,
                   res_tol: float = 1e-9, max_iter: int = 80,
                   factor: Callable[[FloatArray], Callable[[FloatArray], FloatArray]] | None = None,
                   start: tuple[FloatArray, FloatArray] | None = None
                   ) -> tuple[FloatArray, FloatArray, FloatArray, int, bool]:
    """Mehrotra predictor-corrector on ``min |u - u_nom|^2/2, C u <= d`` (see module docstring).

    ``normal(D)`` returns ``I + C^T diag(D) C`` (CSC), factorized by SuperLU; or ``factor(D)``
    (when given, ``normal`` is not used) factorizes it itself and returns its solve function
    (:mod:`.ldl_interior_point`: qdldl with the symbolic analysis kept). ``start = (lam, w)``
    (both > 0) replaces the default starting point ``lam = 0.1``, ``w = max(d - C u_nom, 0) +
    0.1`` (then ``u = u_nom - C^T lam``). Stops when the complementarity
    ``mu = lam^T w / m`` is below ``mu_tol``, or when the residual grows a hundredfold late in
    the iteration (round-off of the ill-conditioned late Newton systems; the previous iterate is
    returned). Returns ``(u, lam, w, iterations, converged)``; ``converged`` when ``mu`` is
    below ``mu_tol`` with the residuals below ``res_tol`` (m/s).
    """
    m = C.shape[0]
    u = u_nom.copy()
    if m == 0:
        return u, np.zeros(0), np.zeros(0), 0, True
    if start is None:
        w = np.maximum(d - C @ u, 0.0) + 0.1
        lam = np.full(m, 0.1)
    else:
        lam, w = start[0].copy(), start[1].copy()
        u = u_nom - CT @ lam
    it = 0
    converged = False
    prev: tuple[FloatArray, FloatArray, FloatArray, float] | None = None
    while it < max_iter:
        r_d = u - u_nom + CT @ lam
        r_p = C @ u + w - d
        mu = float(lam @ w) / m
        res = max(float(np.max(np.abs(r_d))), float(np.max(np.abs(r_p))))
        if mu <= mu_tol:
            converged = res <= res_tol
            break
        if prev is not None and mu < 1e-10 and res > 100.0 * max(prev[3], res_tol):
            u, lam, w = prev[0], prev[1], prev[2]  # round-off took over: the last good iterate
            break
        prev = (u, lam.copy(), w.copy(), res)
        it += 1
        D = lam / w
        if factor is not None:
            try:
                solve = factor(D)
            except (RuntimeError, ValueError):  # singular: cannot happen for I + PSD
                break
        else:
            assert normal is not None  # internal invariant, not user input
            K = normal(D)
            try:
                lu = spla.splu(K, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                               options={"SymmetricMode": True})
            except RuntimeError:  # singular: cannot happen for I + PSD, but do not hide it
                break
            solve = lu.solve
        du, dlam, dw = _direction(C, CT, solve, D, r_d, r_p, lam, w, -lam * w)
        alpha = _step(lam, dlam, w, dw, 1.0)
        mu_aff = float((lam + alpha * dlam) @ (w + alpha * dw)) / m
        sigma = (mu_aff / mu) ** 3
        du, dlam, dw = _direction(C, CT, solve, D, r_d, r_p, lam, w,
                                  -lam * w - dlam * dw + sigma * mu)
        alpha = _step(lam, dlam, w, dw, _TO_BOUNDARY)
        if not (alpha > _STALL and np.all(np.isfinite(du)) and np.all(np.isfinite(dlam))):
            break  # round-off floor reached: keep the last iterate, the polish finishes
        lam += alpha * dlam
        w += alpha * dw
        # stationarity exactly (H = I): u from the multipliers, so solve errors of the
        # ill-conditioned late iterations do not pile up in the dual residual
        u = u_nom - CT @ lam
        del du
    return u, lam, w, it, converged


def _direction(C: sp.csr_matrix, CT: sp.csr_matrix, solve: Callable[[FloatArray], FloatArray],
               D: FloatArray, r_d: FloatArray, r_p: FloatArray, lam: FloatArray, w: FloatArray,
               r_c: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Newton direction ``(du, dlam, dw)`` for complementarity target ``lam w + dlam dw = r_c``."""
    du = solve(-r_d - CT @ (D * r_p + r_c / w))
    dlam = D * (C @ du + r_p) + r_c / w
    dw = (r_c - w * dlam) / lam
    return du, dlam, dw


def _step(lam: FloatArray, dlam: FloatArray, w: FloatArray, dw: FloatArray, eta: float) -> float:
    """Largest ``alpha`` in (0, 1] keeping ``lam, w > 0`` (times ``eta``)."""
    alpha = 1.0
    neg = dlam < 0.0
    if np.any(neg):
        alpha = min(alpha, eta * float(np.min(-lam[neg] / dlam[neg])))
    neg = dw < 0.0
    if np.any(neg):
        alpha = min(alpha, eta * float(np.min(-w[neg] / dw[neg])))
    return alpha


def crossover(C: sp.csr_matrix, CT: sp.csr_matrix, d: FloatArray, u_nom: FloatArray,
              lam: FloatArray, w: FloatArray, *, tol: float, max_iter: int = 12,
              delta: float = 1e-5,
              spd_solve: Callable[[sp.csr_matrix, float, FloatArray], FloatArray] = _spd_solve,
              row_solve: Callable[[NDArray[np.int64], float, FloatArray], FloatArray] | None = None
              ) -> tuple[FloatArray, FloatArray, float, int]:
    """From an interior-point answer to the exact one: hold the rows with ``lam > w``, exactly.

    The rows ``A`` with ``lam_k > w_k`` are taken as the active set and the multipliers are
    moved towards holding them as equalities by proximal steps
    ``(C_A C_A^T + delta I) dlam = -s_A`` (``s`` the slack of ``u = u_nom - C^T lam``). On the
    jammed scenes ``A`` has more rows than velocities and, as rows a few 1e-8 m/s from tight
    are not told apart from tight ones, is slightly inconsistent: a tiny ``delta`` would turn
    that into huge multipliers, while ``delta = 1e-5`` keeps the steps bounded and lets the
    rows that do not belong turn negative. A row whose multiplier turns negative leaves ``A``,
    a violated row joins it (a primal-dual active-set step, as :mod:`.active_set`). This
    repeats until the KKT (natural) residual ``max_k |min(lam_k, s_k)|`` is at most ``tol``
    (m/s) or after ``max_iter`` solves (measured on the dense scene at N = 2000: one solve, or
    five when ``A`` was inconsistent). ``spd_solve(C_A, delta, rhs)`` solves
    ``(C_A C_A^T + delta I) x = rhs`` (default: SuperLU, :func:`.components._spd_solve`);
    ``row_solve(A, delta, rhs)``, when given, solves the same system from the row indices
    ``A`` instead (:mod:`.ldl_interior_point`).
    Returns the best ``(lam, u, residual, solves)``.
    """
    lam = np.where(lam > w, lam, 0.0)
    act = lam > 0.0
    best = (lam, u_nom - CT @ lam, np.inf)
    for it in range(max_iter + 1):
        u = u_nom - CT @ lam
        s = d - C @ u
        res = float(np.max(np.abs(np.minimum(lam, s)), initial=0.0))
        if res < best[2]:
            best = (lam, u, res)
        if res <= tol or it == max_iter:
            break
        act |= s < -tol  # a violated row joins (a degenerate row the split missed)
        rows = np.flatnonzero(act)
        if not len(rows):
            break
        lam = lam.copy()
        if row_solve is None:
            lam[rows] += spd_solve(C[rows], delta, -s[rows])
        else:
            lam[rows] += row_solve(rows, delta, -s[rows])
        neg = lam < 0.0
        lam[neg] = 0.0
        act &= ~neg
    return best[0], best[1], best[2], it


class InteriorPointBackend:
    """Interior point, then projected-Newton polish, on the centralized barrier QP (see module).

    Parameters
    ----------
    tol : float
        KKT (natural) residual in m/s at which the answer counts as solved.
    max_iter : int
        Interior-point iterations at most.
    polish_max_iter : int
        Projected-Newton iterations of the polish at most.
    v_bound : float
        Largest speed the speed rows admit, m/s (``inf`` without speed rows).
    """

    def __init__(self, *, tol: float, max_iter: int = 80, polish_max_iter: int = 200,
                 v_bound: float = float("inf"), delta: float = 1e-10) -> None:
        self.tol = tol
        self.max_iter = max_iter
        self.polish_max_iter = polish_max_iter
        self.v_bound = v_bound
        self.delta = delta
        self.fallbacks = 0  # never incremented: there is no fallback solver
        self._layout: _Layout | None = None
        self._normal: _NormalPattern | None = None
        #: KKT residual of the last call's answer (m/s), and its iterations (IPM, polish).
        self.last_kkt = float("nan")
        self.last_iterations = (0, 0)

    def forget(self) -> None:
        """Nothing is carried between calls but the per-pattern layout."""

    def solve(self, pattern: Pattern, data: FloatArray, lower: FloatArray, upper: FloatArray,
              q: FloatArray, rebuilt: bool, x0: FloatArray | None) -> RawSolve:
        """Solve the QP; same arguments as :meth:`.OsqpBackend.solve` (``x0`` unused)."""
        t0 = time.perf_counter()
        lay = self._layout
        if lay is None or lay.pattern is not pattern:
            lay = _Layout(pattern, lower, upper, False)
            self._layout = lay
            self._normal = None
        C, CT, d, bad = layout_rows(lay, data, lower, upper, t0)
        if bad is not None:
            return bad
        u_nom = -q
        # rows the iteration keeps: all but the pair rows implied by the speed rows
        keep = np.flatnonzero(~((lay.src < lay.m) & (d >= 2.0 * self.v_bound)))
        if self._normal is None:
            self._normal = _NormalPattern(C)
        normal = self._normal
        D_full = np.zeros(lay.n_rows)

        def normal_matrix(D: FloatArray) -> sp.csc_matrix:
            D_full[keep] = D
            K = normal.matrix(C.data, D_full)
            K.eliminate_zeros()  # the couplings of left-out rows
            return K

        Ck = C[keep]
        u, lam_k, w_k, it, _ = interior_point(Ck, Ck.T.tocsr(), d[keep], u_nom, normal_matrix,
                                            max_iter=self.max_iter)
        lam = np.zeros(lay.n_rows)
        lam[keep] = np.maximum(lam_k, 0.0)
        w = np.full(lay.n_rows, np.inf)
        w[keep] = w_k
        lam, u, kkt0, it_x = crossover(C, CT, d, u_nom, lam, w, tol=self.tol)
        it2, diverged = 0, False
        comp_res = np.array([kkt0])
        if kkt0 > self.tol:  # not certified: projected Newton from there
            lam, u, comp_res, it2, _, diverged = projected_newton(
                C, CT, d, u_nom, lam, lay.row_comp, lay.var_comp, lay.n_comp, tol=self.tol,
                max_iter=self.polish_max_iter, delta_min=self.delta, spd_solve=_spd_solve)
        it2 += it_x
        self.last_iterations = (it, it2)
        if diverged:
            return RawSolve(u=None, status="infeasible",
                            solver_status=f"polish: multipliers beyond {_DIVERGED:g} "
                            "(dual unbounded: infeasible rows)", iterations=it + it2,
                            solve_time=time.perf_counter() - t0)
        kkt = float(np.max(comp_res, initial=0.0))
        self.last_kkt = kkt
        n = pattern.n_agents
        status = "solved" if kkt <= self.tol else "inaccurate"
        note = (f"interior point: {it} iterations, polish {it2}, KKT residual {kkt:.2e} m/s")
        return RawSolve(u=u.reshape(n, 2).T.copy(), status=status, solver_status=note,
                        iterations=it + it2, solve_time=time.perf_counter() - t0,
                        kkt_residual=kkt)
