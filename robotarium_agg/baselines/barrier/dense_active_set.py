"""Exact back end for small swarms: the active-set method with dense numpy linear algebra.

numpy only in the solve. The centralized barrier QP of Wang, Ames, Egerstedt 2017 (ref. [37]
of Shah & Vachhani, RA-L 2019) with one-sided rows ``C u <= d`` (m/s; :class:`PaddedRows`)::

    minimise ||u - u_nom||^2 / 2   subject to   C u <= d.

For a working set ``S`` of rows held as equalities the minimiser is the projection
``u = u_nom - C_S^T lam``, ``(C_S C_S^T + delta I) lam = C_S u_nom - d_S`` (one dense solve of
the size of ``S``). The primal-dual active-set iteration (Hintermueller, Ito, Kunisch, SIAM J.
Optim. 13(3), 2002; as :mod:`.active_set`) keeps the rows of ``S`` with ``lam >= 0`` and adds
the violated ones. It starts from the previous call's working set (pairs matched by
``(i, j)``), which along a trajectory is usually already right (one solve); a first call starts
from the rows active in the decentralized form (:mod:`.decentralized`, at most two independent
rows per agent), which is close and cannot make the first solve singular. A set is accepted
only with its certificate: the KKT (natural) residual ``max_k |min(lam_k, s_k)|`` (``s`` the
slack of every row, ``lam = 0`` off ``S``) at most ``tol`` m/s. If the iteration does not settle
within ``max_iter`` solves (it can cycle on degenerate sets, and its multipliers blow up when
rows that depend on one another enter together), the interior-point method of
:mod:`.interior_point` (which cannot cycle) solves the QP instead, with its own certificate. The
dense solves are of the working set's size: meant for swarms up to a few hundred agents (rps's
sizes), not for the dense scenes of thousands.

Every row is kept as at most two agents with a 2-vector each (a pair row's two agents), so the
matrix is never formed: ``C u`` is one gather and a row sum, ``C_S C_S^T`` is summed over the
working rows' shared agents. What does not depend on the state (the one-sided layout of a pattern) is
computed once per pattern object (:func:`layout_for`).
"""

from __future__ import annotations

import time
import weakref

import numpy as np
from numpy.typing import NDArray

from ...core.validate import FloatArray
from .constraints import Pattern, carry_rows, row_bounds
from .decentralized import DecentralizedBackend, solve_agent_qps
from .interior_point import InteriorPointBackend
from .results import RawSolve

__all__ = ["DenseActiveSetBackend", "PaddedRows", "layout_for"]

#: Multipliers beyond this (m/s; they are velocities) mean a dependent working set.
_BLOWUP = 1e3
#: The compiled iteration (``compiled=True``) may take this many times ``max_iter`` solves
#: before the interior point takes over: they cost microseconds, and a cold call starts from
#: the empty set. Measured on rps's scene along 31 calls (``bench/bench_barrier.py``'s
#: trajectory), cold: at N = 100, 7-15 solves, where 12 handed 18 of 31 calls to the
#: interior point; at N = 200, 6-25.
_COMPILED_ITER = 4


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


_LAYOUTS: weakref.WeakKeyDictionary[Pattern, PaddedRows] = weakref.WeakKeyDictionary()


def layout_for(pattern: Pattern, G: FloatArray) -> PaddedRows:
    """The :class:`PaddedRows` of ``pattern`` (speed normals ``G``), built once per pattern."""
    rows = _LAYOUTS.get(pattern)
    if rows is None or rows.n_speed_rows != 2 * len(G):
        rows = PaddedRows(pattern, G)
        _LAYOUTS[pattern] = rows
    return rows


def _most_violated(agents: NDArray[np.int64], add: NDArray[np.int64], viol: FloatArray,
                   n_agents: int) -> NDArray[np.int64]:
    """The rows of ``add`` that are the most violated at each of their agents (the dummy agent
    ``n_agents`` of one-agent rows does not compete)."""
    best = np.full(n_agents + 1, -np.inf)
    ag = agents[add]
    np.maximum.at(best, ag[:, 0], viol)
    np.maximum.at(best, ag[:, 1], viol)
    ok = (viol >= best[ag[:, 0]]) & ((viol >= best[ag[:, 1]]) | (ag[:, 1] == n_agents))
    return add[ok]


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

    The Gram matrix is summed over the rows' shared agents (products of k x 2 blocks, not the
    k x 2N product, whose OpenBLAS threads cost milliseconds on a loaded machine).
    """
    k = len(d)
    a0, a1 = agents[:, 0], agents[:, 1]
    v0, v1 = V[:, 0], V[:, 1]
    # slot pairs (0, 0), (1, 1), (0, 1); (1, 0) is the transpose of (0, 1). The products have
    # an inner dimension of 2, below OpenBLAS's threading threshold.
    cross = np.where(a0[:, None] == a1[None, :], v0 @ v1.T, 0.0)
    gram = (np.where(a0[:, None] == a0[None, :], v0 @ v0.T, 0.0)
            + np.where(a1[:, None] == a1[None, :], v1 @ v1.T, 0.0) + cross + cross.T)
    gram.flat[:: k + 1] += delta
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
    v_bound : float
        Largest speed the speed rows admit, m/s (:func:`.speed_bound`; for the interior point).
    tol : float
        KKT (natural) residual in m/s at which the answer counts as solved; also the
        violation and multiplier-sign tolerance of the active-set iteration.
    max_iter : int
        Active-set solves per call before the interior point takes over.
    newton_max_iter : int
        Polish iterations of the interior-point method that takes over (:mod:`.interior_point`).
    delta : float
        Regularisation of ``C_S C_S^T`` (rank-deficient sets).
    compiled : bool
        Run the iteration compiled (:mod:`.dense_kernel`, numba): the same method, certified
        alike, not bit-identical; a cold call starts from the empty working set, and up to
        ``4 max_iter`` solves are taken before the interior point.
    """

    def __init__(self, *, G: FloatArray, c: float, v_bound: float, tol: float, max_iter: int,
                 newton_max_iter: int, delta: float = 1e-11, compiled: bool = False) -> None:
        self._G, self._c = G, c
        self._ipm = InteriorPointBackend(tol=tol, polish_max_iter=newton_max_iter,
                                         v_bound=v_bound)
        self._dec = DecentralizedBackend(G=G, c=c, v_bound=v_bound, tol=tol, max_iter=100)
        self.tol = tol
        self.max_iter = max_iter
        self.newton_max_iter = newton_max_iter
        self.delta = delta
        self.compiled = compiled
        if compiled:  # fail now, with the extra's name, not at the first call
            from .dense_kernel import kernels
            kernels()
        self.fallbacks = 0  # the interior point is part of the method: see last_ipm
        self._sign: NDArray[np.bool_] | None = None  # working set of the last call
        self._sign_pattern: Pattern | None = None
        #: KKT residual of the last call (m/s), and whether the interior point solved it.
        self.last_kkt = float("nan")
        self.last_ipm = False

    def forget(self) -> None:
        """Drop the working set carried between calls."""
        self._sign = self._sign_pattern = None

    def _warm_set(self, pattern: Pattern, rows: PaddedRows) -> NDArray[np.int64] | None:
        """The last call's working set carried to ``pattern`` (pairs matched by ``(i, j)``,
        the per-agent rows by position), None if there is none."""
        old, sign = self._sign_pattern, self._sign
        if old is None or sign is None or old.n_agents != pattern.n_agents:
            return None
        if old is pattern:
            return np.flatnonzero(sign)
        m_old = len(old.pairs)
        if len(sign) - m_old != rows.n_rows - rows.m:  # other speed or wall rows
            return None
        full = np.zeros(old.n_rows, dtype=bool)
        full[:m_old] = sign[:m_old]
        pairs = carry_rows(old, pattern, full)[: rows.m]
        return np.flatnonzero(np.concatenate([pairs, sign[m_old:]]))

    def _iterate(self, rows: PaddedRows, V: FloatArray, d: FloatArray, un: FloatArray,
                 S: NDArray[np.int64]) -> tuple[FloatArray, FloatArray, FloatArray, float, int]:
        """The active-set iteration (module docstring) from the working set ``S``, in numpy;
        returns ``(lam, s, u, kkt, iterations)`` (``u`` (N + 1, 2), ``s`` the slacks)."""
        tol = self.tol
        na = rows.n_agents
        lam = np.zeros(rows.n_rows)
        u = un
        kkt = np.inf
        it = 0
        cautious = False
        S_prev: tuple[NDArray[np.int64], FloatArray, FloatArray] | None = None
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
            if len(S) and float(np.max(np.abs(lam[S]))) > _BLOWUP:
                if cautious or S_prev is None:
                    break  # the iteration is lost
                # dependent rows entered together: back one step, one row per agent from now
                cautious = True
                S, lam, s = S_prev
            in_s = np.zeros(rows.n_rows, dtype=bool)
            in_s[S] = True
            new = in_s & (lam >= -tol)
            add = np.flatnonzero(~in_s & (s < -tol))
            if cautious:
                add = _most_violated(rows.agents, add, -s[add], na)
            new[add] = True
            S_prev = (S, lam, s)
            if np.array_equal(np.flatnonzero(new), S):
                break  # settled but not certified (inconsistent or degenerate set)
            S = np.flatnonzero(new)
        return lam, s, u, kkt, it

    def solve(self, pattern: Pattern, g: FloatArray, b: FloatArray, lo: FloatArray | None,
              hi: FloatArray | None, u_nom: FloatArray, rebuilt: bool) -> RawSolve:
        """Solve the QP; arguments as :meth:`.CvxpyBackend.solve` (``u_nom`` (2, N), m/s)."""
        t0 = time.perf_counter()
        rows = layout_for(pattern, self._G)
        na = pattern.n_agents
        V, d = rows.rows(g, b, self._c, lo, hi)
        # a zero row with d < 0 (0 <= d < 0): coincident agents; only a pair row can be zero
        # (the speed and wall rows have fixed non-zero normals), so g tells it (M x 2, not
        # the R x 2 x 2 of V)
        if np.any(~g.any(axis=1) & (b < 0)):
            return RawSolve(u=None, status="infeasible", solver_status="row 0 <= d < 0 "
                            "(coincident agents)", iterations=0,
                            solve_time=time.perf_counter() - t0)
        S = self._warm_set(pattern, rows)
        if S is None and self.compiled:
            # cold, compiled: from the empty set (its iterations cost microseconds; the
            # decentralized start below costs about a millisecond of numpy calls)
            S = np.zeros(0, dtype=np.int64)
        if S is None:  # cold: the rows active in the decentralized form (independent per agent)
            ax, ay, dd, src = self._dec.rows_and_sources(pattern, g, b, lo, hi)
            _, lam_d, _, _, _ = solve_agent_qps(ax, ay, dd, u_nom.T)
            S = np.unique(src[(lam_d > 0.0) & (src >= 0)])
        tol = self.tol
        un = np.zeros((na + 1, 2))
        un[:na] = u_nom.T
        if self.compiled:
            from . import dense_kernel
            start = np.zeros(rows.n_rows, dtype=bool)
            start[S] = True
            lam, s, u, kkt, it = dense_kernel.active_set(
                rows.agents, V, d, un, start, tol=tol, delta=self.delta,
                max_iter=_COMPILED_ITER * self.max_iter, blowup=_BLOWUP)
        else:
            lam, s, u, kkt, it = self._iterate(rows, V, d, un, S)
        u_flat = u[:na].ravel()
        self.last_ipm = kkt > tol
        if self.last_ipm:  # the interior-point method finishes (it cannot cycle)
            lower, upper = row_bounds(pattern, b, self._c, lo, hi)
            raw = self._ipm.solve(pattern, pattern.data(g), lower, upper, -u_nom.T.ravel(),
                                  rebuilt, None)
            self.forget()
            if raw.u is not None:  # its tight rows: the next call's working set
                ue = np.zeros((na + 1, 2))
                ue[:na] = raw.u.T
                self._sign = d - rows.lhs(V, ue) <= tol
                self._sign_pattern = pattern
            if raw.u is None or not raw.kkt_residual <= tol:
                return RawSolve(u=raw.u, status=raw.status,
                                solver_status=f"dense active set unsettled after {it} solves; "
                                + raw.solver_status, iterations=it + raw.iterations,
                                solve_time=time.perf_counter() - t0,
                                kkt_residual=raw.kkt_residual)
            self.last_kkt = raw.kkt_residual
            return RawSolve(u=raw.u, status="solved",
                            solver_status=f"dense active set unsettled after {it} solves; "
                            + raw.solver_status, iterations=it + raw.iterations,
                            solve_time=time.perf_counter() - t0, kkt_residual=raw.kkt_residual)
        self.last_kkt = kkt
        self._sign = lam > np.maximum(s, 0.0)
        self._sign_pattern = pattern
        status = "solved" if kkt <= tol else "inaccurate"
        note = f"dense active set: {it} solves, KKT residual {kkt:.2e} m/s"
        return RawSolve(u=u_flat.reshape(na, 2).T.copy(), status=status, solver_status=note,
                        iterations=it, solve_time=time.perf_counter() - t0, kkt_residual=kkt)
