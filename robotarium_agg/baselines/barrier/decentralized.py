"""The decentralized barrier QP of Wang, Ames, Egerstedt 2017: every agent's 2-variable QP, exactly, in one batch.

In the decentralized form (Wang et al. 2017, ref. [37] of Shah & Vachhani, RA-L 2019)
each pair row ``-g^T (u_i - u_j) <= b`` of the centralized QP (:func:`.pair_rows`, m/s) is
split into the two half-rows ``-g^T u_i <= b/2`` (agent i's) and ``g^T u_j <= b/2`` (agent j's),
whose sum implies it. Agent ``a`` then solves alone::

    minimise ||u_a - u_nom,a||^2 / 2   subject to   a_k^T u_a <= d_k,  k = 1..K_a

over its own velocity ``u_a`` (2 variables, m/s): its half-rows, its speed rows
(:func:`.speed_rows`, one-sided) and its wall rows (:func:`.wall_bounds`). The answer meets every
centralized pair row and is at least as far from ``u_nom`` as the centralized optimum.

:func:`solve_agent_qps` solves all agents' QPs at once, exactly, by the dual active-set method
of Goldfarb and Idnani (Math. Programming 27, 1983) run in lock-step over the agents with numpy:
starting from the unconstrained optimum ``u_nom,a``, each step takes the most violated row
``p`` and moves ``u_a`` along the part of ``a_p`` orthogonal to the active rows (at most two: the
variables are 2) until ``p`` holds, dropping an active row whose multiplier would turn
negative first. The dual objective rises strictly at every step, so the active set never
repeats and the method ends after a handful of steps with the exact minimiser: stationarity
``u_a = u_nom,a - sum_k lam_k a_k`` holds by construction (it is recomputed from the multipliers
at the end), the active rows hold as equalities, ``lam >= 0``, and every row holds within the
violation tolerance. Each agent's KKT (natural) residual ``max_k |min(lam_k, s_k)|`` (m/s, the
rows are unit-norm; ``s`` the slack) is returned.

Infeasible agent QPs. When the violated row ``p`` lies in the cone of the active rows' normals
(no direction reduces its violation without breaking them; e.g. two opposite half-planes that
do not meet, or a zero row ``0 <= d < 0`` of coincident agents), the agent's QP has no feasible
point (Goldfarb-Idnani's infeasibility test). That agent is flagged; :class:`DecentralizedBackend`
then reports the whole call ``"infeasible"`` with the agents' count and first index, and
:class:`~.certificate.SparseBarrier`'s policy applies to every agent, as for the centralized QP.
"""

from __future__ import annotations

import time

import numpy as np
from numpy.typing import NDArray

from ...core.errors import ShapeError, ValueRangeError
from ...core.validate import FloatArray
from .constraints import Pattern
from .results import RawSolve

__all__ = ["DecentralizedBackend", "solve_agent_qps"]

#: Per-agent outcome codes of :func:`solve_agent_qps`.
SOLVED, INFEASIBLE, UNFINISHED = 0, 1, 2
#: A row's part orthogonal to the active rows counts as zero below this fraction of its norm^2.
_PARALLEL = 1e-18


def _check_batch(ax: FloatArray, ay: FloatArray, d: FloatArray, u_nom: FloatArray) -> None:
    if d.ndim != 2:
        raise ShapeError(f"d: expected shape (N, K), got {d.shape}")
    n, k = d.shape
    for name, arr in (("ax", ax), ("ay", ay)):
        if arr.shape != (n, k):
            raise ShapeError(f"{name}: expected shape ({n}, {k}) to match d, got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueRangeError(f"{name}: expected finite entries, got NaN or inf")
    if u_nom.shape != (n, 2):
        raise ShapeError(f"u_nom: expected shape ({n}, 2), got {u_nom.shape}")
    if not np.all(np.isfinite(u_nom)):
        raise ValueRangeError("u_nom: expected finite entries, got NaN or inf")
    if np.any(np.isnan(d)) or np.any(d == -np.inf):
        raise ValueRangeError("d: expected finite entries or +inf (padding), got NaN or -inf")


def solve_agent_qps(ax: FloatArray, ay: FloatArray, d: FloatArray, u_nom: FloatArray, *,
                    tol: float = 1e-12, max_iter: int = 100
                    ) -> tuple[FloatArray, FloatArray, NDArray[np.int8], FloatArray, int]:
    """Solve ``min |u_a - u_nom,a|^2 / 2 s.t. ax[a] u_x + ay[a] u_y <= d[a]`` for every agent ``a``.

    Parameters
    ----------
    ax, ay : ndarray, shape (N, K)
        x and y components of the row normals per agent (unit norm for residuals in m/s).
        Unused slots: ``d = +inf`` (any normal).
    d : ndarray, shape (N, K)
        Right-hand sides, m/s (``+inf`` for padding).
    u_nom : ndarray, shape (N, 2)
        Nominal velocities, m/s.
    tol : float
        A row violated by at most ``tol`` (m/s) is not added to the active set.
    max_iter : int
        Lock-step iterations at most; agents not finished by then are ``UNFINISHED``.

    Returns
    -------
    u : ndarray, shape (N, 2)
        The minimisers, m/s (``u = u_nom - sum_k lam_k (ax, ay)[a, k]``; meaningless for
        infeasible agents).
    lam : ndarray, shape (N, K)
        Multipliers (>= 0, zero off the active set).
    status : ndarray of int8, shape (N,)
        ``SOLVED`` (0), ``INFEASIBLE`` (1) or ``UNFINISHED`` (2) per agent.
    kkt : ndarray, shape (N,)
        KKT (natural) residual ``max_k |min(lam_k, s_k)|`` per agent, m/s (inf if infeasible).
    iterations : int
        Lock-step iterations used.

    Raises
    ------
    ShapeError, ValueRangeError
        On inconsistent shapes or non-finite entries, naming the argument.
    """
    ax = np.asarray(ax, dtype=np.float64)
    ay = np.asarray(ay, dtype=np.float64)
    d = np.asarray(d, dtype=np.float64)
    u_nom = np.asarray(u_nom, dtype=np.float64)
    _check_batch(ax, ay, d, u_nom)
    n, k = d.shape
    fin = np.isfinite(d)
    Ax, Ay = ax, ay
    if not np.all(fin):  # padding: no contribution to u
        Ax, Ay = np.where(fin, ax, 0.0), np.where(fin, ay, 0.0)
    lam = np.zeros((n, k))
    status = np.full(n, UNFINISHED, dtype=np.int8)
    # the working agents' state, compressed to them (written back when they finish)
    idx = np.arange(n)
    ax, ay, dw = Ax, Ay, d
    ux, uy = u_nom[:, 0].copy(), u_nom[:, 1].copy()
    lw = np.zeros((n, k))
    act = np.full((n, 2), -1, dtype=np.int64)  # active slots, act[:, 0] filled first
    na = np.zeros(n, dtype=np.int64)
    pend = np.full(n, -1, dtype=np.int64)  # row being added (kept across partial steps)
    it = 0

    def drop_agents(keep: NDArray[np.bool_]) -> None:
        nonlocal idx, ax, ay, dw, ux, uy, lw, act, na, pend
        lam[idx[~keep]] = lw[~keep]
        idx, ax, ay, dw, ux, uy = idx[keep], ax[keep], ay[keep], dw[keep], ux[keep], uy[keep]
        lw, act, na, pend = lw[keep], act[keep], na[keep], pend[keep]

    while len(idx) and it < max_iter:
        it += 1
        m = len(idx)
        r_idx = np.arange(m)
        new = pend < 0
        if np.any(new):  # pick the most violated row that is not active
            rn = r_idx[new]
            if len(rn) == m:  # every agent (the first iteration): no gathers
                sm = dw - ax * ux[:, None] - ay * uy[:, None]
            else:
                sm = dw[rn] - ax[rn] * ux[rn, None] - ay[rn] * uy[rn, None]
            for c in (0, 1):
                has = act[rn, c] >= 0
                sm[np.flatnonzero(has), act[rn[has], c]] = np.inf
            p_new = np.argmin(sm, axis=1)
            done = -sm[np.arange(len(rn)), p_new] <= tol
            status[idx[rn[done]]] = SOLVED
            pend[rn] = np.where(done, -1, p_new)
            keep = pend >= 0
            if not np.all(keep):
                drop_agents(keep)
                m = len(idx)
                if not m:
                    break
                r_idx = np.arange(m)
        p = pend
        apx, apy = ax[r_idx, p], ay[r_idx, p]
        viol = apx * ux + apy * uy - dw[r_idx, p]
        # z: the part of a_p orthogonal to the active rows; r: a_p's coefficients on them
        zx, zy = apx.copy(), apy.copy()
        r = np.zeros((m, 2))
        a0 = np.maximum(act[:, 0], 0)
        a1 = np.maximum(act[:, 1], 0)
        b0x, b0y = ax[r_idx, a0], ay[r_idx, a0]
        one = na == 1
        if np.any(one):
            n1 = b0x[one] ** 2 + b0y[one] ** 2
            c1 = (b0x[one] * apx[one] + b0y[one] * apy[one]) / np.where(n1 > 0.0, n1, 1.0)
            r[one, 0] = c1
            zx[one] -= c1 * b0x[one]
            zy[one] -= c1 * b0y[one]
        two = na == 2
        if np.any(two):
            p0x, p0y = b0x[two], b0y[two]
            p1x, p1y = ax[r_idx[two], a1[two]], ay[r_idx[two], a1[two]]
            det = p0x * p1y - p0y * p1x
            det = np.where(det != 0.0, det, np.inf)  # independent by construction
            qx, qy = apx[two], apy[two]
            r[two, 0] = (qx * p1y - qy * p1x) / det
            r[two, 1] = (p0x * qy - p0y * qx) / det
            zx[two] = 0.0
            zy[two] = 0.0
        zz = zx * zx + zy * zy
        moves = zz > _PARALLEL * (apx * apx + apy * apy)
        t2 = np.where(moves, viol / np.where(moves, zz, 1.0), np.inf)
        # partial step: the first active multiplier to reach zero
        lam_a = np.stack([lw[r_idx, a0], lw[r_idx, a1]], axis=1) * (act >= 0)
        pos = (r > 0.0) & (act >= 0)
        ratio = np.where(pos, lam_a / np.where(pos, r, 1.0), np.inf)
        jdrop = np.argmin(ratio, axis=1)
        t1 = ratio[r_idx, jdrop]
        infeasible = ~np.isfinite(t1) & ~np.isfinite(t2)
        full = (t2 <= t1) & ~infeasible
        t = np.where(infeasible, 0.0, np.minimum(t1, t2))
        ux -= t * zx
        uy -= t * zy
        lam_a = np.maximum(lam_a - t[:, None] * r, 0.0)
        for c in (0, 1):
            has = act[:, c] >= 0
            lw[r_idx[has], act[has, c]] = lam_a[has, c]
        lw[r_idx, p] += t
        part = ~full & ~infeasible
        if np.any(part):  # drop the blocking row (its multiplier is now zero)
            pr = r_idx[part]
            jd = jdrop[part]
            lw[pr, act[pr, jd]] = 0.0
            act[pr, 0] = np.where(jd == 0, act[pr, 1], act[pr, 0])
            act[pr, 1] = -1
            na[pr] -= 1
        if np.any(full):
            fr = r_idx[full]
            act[fr, na[fr]] = p[fr]
            na[fr] += 1
            pend[fr] = -1
        if np.any(infeasible):
            status[idx[infeasible]] = INFEASIBLE
            drop_agents(~infeasible)
    lam[idx] = lw  # unfinished agents
    # stationarity exactly, then the residual
    ux = u_nom[:, 0] - np.sum(lam * Ax, axis=1)
    uy = u_nom[:, 1] - np.sum(lam * Ay, axis=1)
    s = np.where(fin, d - Ax * ux[:, None] - Ay * uy[:, None], np.inf)
    kkt = np.max(np.abs(np.minimum(lam, s)), axis=1, initial=0.0)
    kkt[status == INFEASIBLE] = np.inf
    return np.stack([ux, uy], axis=1), lam, status, kkt, it


class DecentralizedBackend:
    """Back end of ``SparseBarrier(solver="decentralized")``: every agent's QP by :func:`solve_agent_qps`.

    The rows per agent are laid out in padded ``(N, K)`` arrays (the sort by agent once per
    pattern): the agent's half-rows (sorted by pair), its one-sided speed rows ``[G; -G] u <= c``
    and, with walls, ``u_x <= hi_x, u_y <= hi_y, -u_x <= -lo_x, -u_y <= -lo_y``.

    Parameters
    ----------
    G : ndarray, shape (k, 2)
        Two-sided speed normals (:func:`.speed_rows`); ``c`` their offset, m/s.
    tol : float
        KKT residual in m/s at which an agent's QP counts as solved.
    max_iter : int
        Lock-step iterations of :func:`solve_agent_qps` per call.
    """

    def __init__(self, *, G: FloatArray, c: float, v_bound: float, tol: float,
                 max_iter: int) -> None:
        self._S = np.vstack([G, -G]) if len(G) else np.zeros((0, 2))
        self._c = c
        self._v_bound = v_bound
        self.tol = tol
        self.max_iter = max_iter
        self.fallbacks = 0  # never incremented: there is no fallback solver
        self._pattern: Pattern | None = None
        self._sorted: tuple[NDArray[np.int64], NDArray[np.int64], FloatArray] | None = None
        #: KKT residual of the last call's answer (max over agents), m/s.
        self.last_kkt = float("nan")
        #: Agents (components), and how many had at least one active row, last call.
        self.last_components = (0, 0)

    def _half_rows(self, pattern: Pattern) -> tuple[NDArray[np.int64], NDArray[np.int64],
                                                    FloatArray]:
        """Half-rows sorted by agent, once per pattern: (agent, pair index, sign)."""
        if self._pattern is not pattern or self._sorted is None:
            agent = pattern.pairs.ravel()  # half-row 2k: agent i of pair k; 2k + 1: agent j
            order = np.argsort(agent, kind="stable")
            self._sorted = (agent[order].astype(np.int64), (order // 2).astype(np.int64),
                            np.where(order % 2 == 0, -1.0, 1.0))
            self._pattern = pattern
        return self._sorted

    def rows(self, pattern: Pattern, g: FloatArray, b: FloatArray, lo: FloatArray | None,
             hi: FloatArray | None) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The padded per-agent rows ``(ax, ay, d)``, each (N, K), of one call (see
        :meth:`rows_and_sources`)."""
        ax, ay, d, _ = self.rows_and_sources(pattern, g, b, lo, hi, sources=False)
        return ax, ay, d

    def rows_and_sources(self, pattern: Pattern, g: FloatArray, b: FloatArray,
                         lo: FloatArray | None, hi: FloatArray | None, *, sources: bool = True
                         ) -> tuple[FloatArray, FloatArray, FloatArray, NDArray[np.int64]]:
        """The padded per-agent rows ``(ax, ay, d)``, each (N, K), and their sources.

        ``sources`` (N, K): the centralized row each slot comes from (pair ``k``, or
        ``M + a (k_s + k_w) + t`` for agent ``a``'s ``t``-th speed or wall row), -1 for padding
        (an empty array when ``sources`` is False).

        A half-row with ``b/2 >= V`` (``V`` the largest speed the speed rows admit,
        :func:`.speed_bound`) holds for every ``u_a`` that meets the speed rows (its normal has
        unit norm), so it is left out: the QP and its minimiser do not change. Padding slots
        have ``d = +inf`` and a zero normal.
        """
        n = pattern.n_agents
        agent, pair, sign = self._half_rows(pattern)
        half_b = 0.5 * b[pair]
        kept = np.flatnonzero(half_b < self._v_bound)
        agent_k = agent[kept]
        counts = np.bincount(agent_k, minlength=n)
        kp = int(counts.max(initial=0))
        ks = len(self._S)
        kw = 4 if pattern.walls else 0
        k = kp + ks + kw
        ax = np.zeros((n, k))
        ay = np.zeros((n, k))
        d = np.full((n, k), np.inf)
        start = np.cumsum(counts) - counts
        pos = agent_k * k + (np.arange(len(kept)) - start[agent_k])
        pk, sk = pair[kept], sign[kept]
        ax.reshape(-1)[pos] = sk * g[pk, 0]
        ay.reshape(-1)[pos] = sk * g[pk, 1]
        d.reshape(-1)[pos] = half_b[kept]
        src = np.zeros(0, dtype=np.int64)
        if sources:
            m, per = len(pattern.pairs), ks + kw
            src = np.full((n, k), -1, dtype=np.int64)
            src.reshape(-1)[pos] = pk
            src[:, kp:] = m + per * np.arange(n)[:, None] + np.arange(per)[None, :]
        if ks:
            ax[:, kp:kp + ks] = self._S[:, 0]
            ay[:, kp:kp + ks] = self._S[:, 1]
            d[:, kp:kp + ks] = self._c
        if kw:
            assert lo is not None and hi is not None  # internal invariant, not user input
            ax[:, kp + ks:] = [1.0, 0.0, -1.0, 0.0]
            ay[:, kp + ks:] = [0.0, 1.0, 0.0, -1.0]
            d[:, kp + ks:] = np.stack([hi[0], hi[1], -lo[0], -lo[1]], axis=1)
        return ax, ay, d, src

    def solve(self, pattern: Pattern, g: FloatArray, b: FloatArray, lo: FloatArray | None,
              hi: FloatArray | None, u_nom: FloatArray, rebuilt: bool) -> RawSolve:
        """Solve every agent's QP; arguments as :meth:`.CvxpyBackend.solve` (``u_nom`` (2, N))."""
        t0 = time.perf_counter()
        ax, ay, d = self.rows(pattern, g, b, lo, hi)
        u, lam, status, kkt, it = solve_agent_qps(ax, ay, d, u_nom.T, tol=0.01 * self.tol,
                                                  max_iter=self.max_iter)
        n = pattern.n_agents
        self.last_components = (n, int(np.count_nonzero(np.any(lam > 0.0, axis=1))))
        bad = np.flatnonzero(status == INFEASIBLE)
        if len(bad):
            self.last_kkt = float("inf")
            return RawSolve(u=None, status="infeasible",
                            solver_status=f"decentralized: {len(bad)} agent QPs infeasible "
                            f"(first: agent {int(bad[0])})", iterations=it,
                            solve_time=time.perf_counter() - t0)
        worst = float(np.max(kkt, initial=0.0))
        self.last_kkt = worst
        unfinished = int(np.count_nonzero(status == UNFINISHED))
        ok = worst <= self.tol and unfinished == 0
        note = (f"decentralized: {n} agent QPs, {it} lock-step iterations, "
                f"KKT residual {worst:.2e} m/s" + (f", {unfinished} unfinished" if unfinished
                                                    else ""))
        return RawSolve(u=u.T.copy(), status="solved" if ok else "inaccurate", solver_status=note,
                        iterations=it, solve_time=time.perf_counter() - t0, kkt_residual=worst)
