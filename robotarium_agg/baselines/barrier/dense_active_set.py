"""Exact back end for small swarms: the active-set method with dense numpy linear algebra.

numpy only in the solve. The centralized barrier QP of Wang, Ames, Egerstedt 2017 (ref. [37]
of Shah & Vachhani, RA-L 2019) with one-sided rows ``C u <= d`` (m/s; :class:`PaddedRows`)::

    minimise ||u - u_nom||^2 / 2   subject to   C u <= d.

For a working set ``S`` of rows held as equalities the minimiser is the projection
``u = u_nom - C_S^T lam``, ``(C_S C_S^T + delta I) lam = C_S u_nom - d_S`` (one dense solve of
the size of ``S``). The primal-dual active-set iteration (Hintermueller, Ito, Kunisch, SIAM J.
Optim. 13(3), 2002; as :mod:`.active_set`) keeps the rows of ``S`` with ``lam >= 0`` and adds
the violated ones; it starts from the previous call's working set, which along a trajectory is
usually already right (one solve). A set is accepted only with its certificate: the KKT
(natural) residual ``max_k |min(lam_k, s_k)|`` (``s`` the slack of every row, ``lam = 0`` off
``S``) at most ``tol`` m/s. If the iteration does not settle within ``max_iter`` solves (it can
cycle on degenerate sets), Bertsekas' projected Newton on the dual
(:func:`.dual_newton.projected_newton`, which cannot cycle; sparse, per connected component)
finishes from its multipliers. The dense solves are of the working set's size: meant for swarms
up to a few hundred agents (rps's sizes), not for the dense scenes of thousands.

Every row is kept as at most two agents with a 2-vector each (a pair row's two agents), so the
matrix is never formed: ``C u`` is one gather and a row sum, ``C_S C_S^T`` is summed over the
working rows' shared agents. What does not depend on the state (the one-sided layout of a pattern) is
computed once per pattern object (:func:`layout_for`).
"""

from __future__ import annotations

import time
import weakref

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from ...core.validate import FloatArray
from .components import _spd_solve
from .constraints import Pattern
from .dual_newton import _DIVERGED, projected_newton
from .results import RawSolve

__all__ = ["DenseActiveSetBackend", "PaddedRows", "layout_for"]


class PaddedRows:
    """One-sided rows of a pattern, each as at most two agents with a 2-vector each.

    Row ``k`` is ``sum_a V[k, a] . u_{agents[k, a]}`` (``a`` = 0, 1). Rows: the ``M`` pair rows
    ``-g^T u_i + g^T u_j <= b``, then per agent its speed rows ``[G; -G] u_a <= c`` and, with
    walls, ``u_x <= hi_x, u_y <= hi_y, -u_x <= -lo_x, -u_y <= -lo_y``; a row of one agent has
    the dummy agent ``N`` (zero vector) in its second slot. Everything but the pair vectors is
    fixed per pattern.
    """

    def __init__(self, pattern: Pattern, G: FloatArray) -> None:
        n, m = pattern.n_agents, len(pattern.pairs)
        S = np.vstack([G, -G]) if len(G) else np.zeros((0, 2))
        W = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])
        per = np.vstack([S, W]) if pattern.walls else S
        k = len(per)
        self.n_agents, self.m, self.k, self.walls = n, m, k, pattern.walls
        self.n_rows = m + n * k
        agents = np.full((self.n_rows, 2), n, dtype=np.int64)
        agents[:m] = pattern.pairs
        agents[m:, 0] = np.repeat(np.arange(n), k)
        V = np.zeros((self.n_rows, 2, 2))
        V[m:, 0] = np.tile(per, (n, 1))
        self.agents, self.V_const = agents, V
        self.n_speed_rows = len(S)

    def rows(self, g: FloatArray, b: FloatArray, c: float, lo: FloatArray | None,
             hi: FloatArray | None) -> tuple[FloatArray, FloatArray]:
        """``V`` (m, 2, 2) and ``d`` (m,) of one call (pair rows from ``g``, ``b``)."""
        m, n, k = self.m, self.n_agents, self.k
        V = self.V_const.copy()
        V[:m, 0] = -g
        V[:m, 1] = g
        per = np.full((n, k), c)
        if self.walls:
            assert lo is not None and hi is not None  # internal invariant, not user input
            per[:, self.n_speed_rows:] = np.stack([hi[0], hi[1], -lo[0], -lo[1]], axis=1)
        return V, np.concatenate([b, per.ravel()])

    def lhs(self, V: FloatArray, u: FloatArray) -> FloatArray:
        """``C u`` for ``u`` (N + 1, 2) (last row: the dummy agent, zero)."""
        return np.einsum("kac,kac->k", V, u[self.agents])

    def matrix(self, V: FloatArray) -> sp.csr_matrix:
        """``C`` as a sparse (m, 2N) matrix."""
        n = self.n_agents
        rows = np.repeat(np.arange(self.n_rows), 4)
        cols = (2 * self.agents[:, :, None] + np.arange(2)).ravel()
        keep = cols < 2 * n
        return sp.csr_matrix((V.ravel()[keep], (rows[keep], cols[keep])),
                             shape=(self.n_rows, 2 * n))


_LAYOUTS: weakref.WeakKeyDictionary[Pattern, PaddedRows] = weakref.WeakKeyDictionary()


def layout_for(pattern: Pattern, G: FloatArray) -> PaddedRows:
    """The :class:`PaddedRows` of ``pattern`` (speed normals ``G``), built once per pattern."""
    rows = _LAYOUTS.get(pattern)
    if rows is None or rows.n_speed_rows != 2 * len(G):
        rows = PaddedRows(pattern, G)
        _LAYOUTS[pattern] = rows
    return rows


def _transpose_times(agents: NDArray[np.int64], V: FloatArray, lam: FloatArray,
                     n_agents: int) -> FloatArray:
    """``C_S^T lam`` as (N + 1, 2) (the dummy agent's row is junk-free: zero vectors)."""
    w = V * lam[:, None, None]  # (s, 2, 2)
    out = np.zeros((n_agents + 1, 2))
    for c in (0, 1):
        out[:, c] = np.bincount(agents.ravel(), weights=w[:, :, c].ravel(),
                                minlength=n_agents + 1)
    return out


def _project(agents: NDArray[np.int64], V: FloatArray, un: FloatArray, d: FloatArray,
             delta: float) -> FloatArray:
    """Multipliers ``(C_S C_S^T + delta I)^-1 (C_S u_nom - d_S)`` of the working rows.

    The Gram matrix is summed over the rows' shared agents (elementwise, no BLAS product:
    OpenBLAS threads on matrices of this size cost more than they save on a loaded machine).
    """
    k = len(d)
    gram = delta * np.eye(k)
    for a in (0, 1):
        for b in (0, 1):
            same = agents[:, a][:, None] == agents[:, b][None, :]
            dots = (np.multiply.outer(V[:, a, 0], V[:, b, 0])
                    + np.multiply.outer(V[:, a, 1], V[:, b, 1]))
            gram += np.where(same, dots, 0.0)
    rhs = np.einsum("kac,kac->k", V, un[agents]) - d
    try:
        out = np.linalg.solve(gram, rhs)
    except np.linalg.LinAlgError:  # singular to working precision: not certified below
        return np.zeros(k)
    return out if np.all(np.isfinite(out)) else np.zeros(k)


class DenseActiveSetBackend:
    """Warm-started active-set method, dense, certified by its KKT residual (see module).

    Parameters
    ----------
    G, c : ndarray (k, 2), float
        Two-sided speed normals and offset (m/s), :func:`.speed_rows`.
    tol : float
        KKT (natural) residual in m/s at which the answer counts as solved; also the
        violation and multiplier-sign tolerance of the active-set iteration.
    max_iter : int
        Active-set solves per call before projected Newton takes over.
    newton_max_iter : int
        Projected-Newton iterations of that fallback at most.
    delta : float
        Regularisation of ``C_S C_S^T`` (rank-deficient sets).
    """

    def __init__(self, *, G: FloatArray, c: float, tol: float, max_iter: int,
                 newton_max_iter: int, delta: float = 1e-11) -> None:
        self._G, self._c = G, c
        self.tol = tol
        self.max_iter = max_iter
        self.newton_max_iter = newton_max_iter
        self.delta = delta
        self.fallbacks = 0  # no other solver: projected Newton is counted in last_newton
        self._sign: NDArray[np.bool_] | None = None  # working set of the last call
        self._sign_pattern: Pattern | None = None
        #: KKT residual of the last call (m/s), and whether projected Newton finished it.
        self.last_kkt = float("nan")
        self.last_newton = False

    def forget(self) -> None:
        """Drop the working set carried between calls."""
        self._sign = self._sign_pattern = None

    def solve(self, pattern: Pattern, g: FloatArray, b: FloatArray, lo: FloatArray | None,
              hi: FloatArray | None, u_nom: FloatArray, rebuilt: bool) -> RawSolve:
        """Solve the QP; arguments as :meth:`.CvxpyBackend.solve` (``u_nom`` (2, N), m/s)."""
        t0 = time.perf_counter()
        rows = layout_for(pattern, self._G)
        na = pattern.n_agents
        V, d = rows.rows(g, b, self._c, lo, hi)
        if np.any(~V.any(axis=(1, 2)) & (d < 0)):  # 0 <= d < 0: coincident agents
            return RawSolve(u=None, status="infeasible", solver_status="row 0 <= d < 0 "
                            "(coincident agents)", iterations=0,
                            solve_time=time.perf_counter() - t0)
        if self._sign_pattern is pattern and self._sign is not None:
            S = np.flatnonzero(self._sign)
        else:
            S = np.zeros(0, dtype=np.int64)
        tol = self.tol
        un = np.zeros((na + 1, 2))
        un[:na] = u_nom.T
        lam = np.zeros(rows.n_rows)
        u = un
        kkt = np.inf
        it = 0
        while it < self.max_iter:
            it += 1
            lam = np.zeros(rows.n_rows)
            u = un
            if len(S):
                lam[S] = _project(rows.agents[S], V[S], un, d[S], self.delta)
                u = un - _transpose_times(rows.agents[S], V[S], lam[S], na)
            s = d - rows.lhs(V, u)
            kkt = float(np.max(np.abs(np.minimum(lam, s)), initial=0.0))
            if kkt <= tol:
                break
            in_s = np.zeros(rows.n_rows, dtype=bool)
            in_s[S] = True
            new = (in_s & (lam >= -tol)) | (~in_s & (s < -tol))
            if np.array_equal(np.flatnonzero(new), S):
                break  # settled but not certified (inconsistent or degenerate set)
            S = np.flatnonzero(new)
        u_flat = u[:na].ravel()
        self.last_newton = kkt > tol
        if self.last_newton:
            C = rows.matrix(V)
            one = np.zeros(rows.n_rows, dtype=np.int64)
            # from zero: an unsettled set's multipliers can be huge on rank-deficient rows
            lam, u_flat, res, it2, _, diverged = projected_newton(
                C, C.T.tocsr(), d, un[:na].ravel(), np.zeros(rows.n_rows), one,
                np.zeros(2 * na, dtype=np.int64), 1, tol=tol, max_iter=self.newton_max_iter,
                delta_min=1e-10, spd_solve=_spd_solve)
            it += it2
            if diverged:
                self.forget()
                return RawSolve(u=None, status="infeasible",
                                solver_status=f"projected Newton: multipliers beyond "
                                f"{_DIVERGED:g} (dual unbounded: infeasible rows)",
                                iterations=it, solve_time=time.perf_counter() - t0)
            kkt = float(res[0])
            s = d - C @ u_flat
        self.last_kkt = kkt
        self._sign = lam > np.maximum(s, 0.0)
        self._sign_pattern = pattern
        status = "solved" if kkt <= tol else "inaccurate"
        note = (f"dense active set: {it} solves{' + projected Newton' if self.last_newton else ''}"
                f", KKT residual {kkt:.2e} m/s")
        return RawSolve(u=u_flat.reshape(na, 2).T.copy(), status=status, solver_status=note,
                        iterations=it, solve_time=time.perf_counter() - t0, kkt_residual=kkt)
