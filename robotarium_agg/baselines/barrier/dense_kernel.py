"""The dense active-set iteration of :mod:`.dense_active_set`, compiled by numba (optional).

``SparseBarrier(solver="dense_active_set", backend="numba")`` runs the same primal-dual
active-set iteration (Hintermueller, Ito, Kunisch 2002) on the same one-sided rows
(:class:`.dense_active_set.PaddedRows`: every row at most two agents with a 2-vector each) as
the numpy back end, in one compiled call per QP instead of a dozen numpy calls per iteration:

* the Gram matrix ``C_S C_S^T + delta I`` of the working rows, summed over shared agents;
* its solve by Cholesky, or where that meets a pivot that is not positive (dependent rows,
  to working precision) by LU with partial pivoting (a zero pivot, or a non-finite answer,
  gives zero multipliers, as the numpy back end's singular solve);
* ``u = u_nom - C_S^T lam``, the slacks of every row and the KKT (natural) residual
  ``max_k |min(lam_k, s_k)|``;
* the set update: keep rows with ``lam >= -tol``, add rows violated by more than ``tol``;
  after a blow-up of the multipliers (``> blowup``, dependent rows entered together) one
  step back and from then on at most the most violated row per agent.

The iteration and its acceptance rule are those of the numpy back end; the floating-point
results are not bit-identical to it (another summation order and another LU), but an answer
counts only with its certificate (KKT residual at most ``tol`` m/s), so both return the QP's
minimiser within that certificate (``tests/test_barrier_dense_kernel.py``: the two
iterations on 600 random row sets from the same start, the same number of solves and the same
verdict; the LU fallback; the SparseBarrier answers against the interior point).  The kernels are
plain Python here and compiled on first use (numba's on-disk cache, as
:mod:`robotarium_agg.sim.numba_path`); numba is the extra ``robotarium-agg[fast]``.
"""

from __future__ import annotations

import math
from types import SimpleNamespace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ...core.validate import FloatArray

__all__ = ["active_set", "kernels"]

IntArray = NDArray[np.int64]


def _k_back_substitute(a: FloatArray, x: FloatArray, transposed: bool) -> bool:  # pragma: no cover
    """``U x = y`` in place on ``x`` (``y``), ``U`` the upper triangle of ``a`` or, with
    ``transposed``, the transpose of its lower triangle; False at a non-finite entry."""
    k = a.shape[0]
    for c in range(k - 1, -1, -1):
        acc = x[c]
        for j in range(c + 1, k):
            acc -= (a[j, c] if transposed else a[c, j]) * x[j]
        x[c] = acc / a[c, c]
        if not math.isfinite(x[c]):
            return False
    return True


def _k_lu_solve(a: FloatArray, b: FloatArray) -> tuple[FloatArray, bool]:  # pragma: no cover
    """``a x = b`` by LU with partial pivoting, in place on ``a``; ``ok`` False on a zero
    pivot or a non-finite answer."""
    k = a.shape[0]
    x = b.copy()
    for c in range(k):
        p = c
        big = abs(a[c, c])
        for r in range(c + 1, k):
            v = abs(a[r, c])
            if v > big:
                big = v
                p = r
        if not big > 0.0:
            return x, False
        if p != c:
            for j in range(k):
                t = a[c, j]
                a[c, j] = a[p, j]
                a[p, j] = t
            t = x[c]
            x[c] = x[p]
            x[p] = t
        inv = 1.0 / a[c, c]
        for r in range(c + 1, k):
            f = a[r, c] * inv
            if f != 0.0:
                for j in range(c + 1, k):
                    a[r, j] -= f * a[c, j]
                x[r] -= f * x[c]
    return x, _k_back_substitute(a, x, False)


def _k_cholesky_solve(a: FloatArray, b: FloatArray) -> tuple[FloatArray, bool]:  # pragma: no cover
    """``a x = b`` for a symmetric ``a`` by Cholesky (its lower triangle, in place); ``ok``
    False on a pivot that is not positive (``a`` not positive definite to working precision)
    or a non-finite answer."""
    k = a.shape[0]
    x = b.copy()
    for c in range(k):
        acc = a[c, c]
        for j in range(c):
            acc -= a[c, j] * a[c, j]
        if not acc > 0.0:
            return x, False
        piv = math.sqrt(acc)
        a[c, c] = piv
        inv = 1.0 / piv
        for r in range(c + 1, k):
            acc = a[r, c]
            for j in range(c):
                acc -= a[r, j] * a[c, j]
            a[r, c] = acc * inv
    for c in range(k):  # L y = b
        acc = x[c]
        for j in range(c):
            acc -= a[c, j] * x[j]
        x[c] = acc / a[c, c]
    return x, _k_back_substitute(a, x, True)  # L^T x = y


def _k_active_set(agents: IntArray, V: FloatArray, d: FloatArray, un: FloatArray,
                  start: NDArray[np.bool_], tol: float, delta: float, max_iter: int,
                  blowup: float, n_agents: int
                  ) -> tuple[FloatArray, FloatArray, FloatArray, float, int]:  # pragma: no cover
    """The iteration (module docstring) from the working set ``start`` (mask over the rows).

    ``agents`` (R, 2), ``V`` (R, 2, 2), ``d`` (R,), ``un`` (N + 1, 2) (last row: the dummy
    agent, zero).  Returns ``(lam, s, u, kkt, iterations)``: the multipliers (zero off the
    final working set), the slacks ``d - C u``, ``u`` (N + 1, 2), the KKT residual [m/s].
    """
    n_rows = d.shape[0]
    in_s = start.copy()
    lam = np.zeros(n_rows)
    s = np.zeros(n_rows)
    u = un.copy()
    kkt = np.inf
    it = 0
    cautious = False
    have_prev = False
    prev_in = np.zeros(n_rows, dtype=np.bool_)
    prev_lam = np.zeros(n_rows)
    prev_s = np.zeros(n_rows)
    rows = np.empty(n_rows, dtype=np.int64)
    best = np.empty(n_agents + 1)
    diag = np.empty(n_rows)
    while it < max_iter:
        it += 1
        k = 0
        for r in range(n_rows):
            if in_s[r]:
                rows[k] = r
                k += 1
        for r in range(n_rows):
            lam[r] = 0.0
        for a in range(n_agents + 1):
            u[a, 0] = un[a, 0]
            u[a, 1] = un[a, 1]
        lam_max = 0.0
        if k:
            g = np.empty((k, k))
            rhs = np.empty(k)
            for i in range(k):
                ri = rows[i]
                a0 = agents[ri, 0]
                a1 = agents[ri, 1]
                rhs[i] = (V[ri, 0, 0] * un[a0, 0] + V[ri, 0, 1] * un[a0, 1]
                          + V[ri, 1, 0] * un[a1, 0] + V[ri, 1, 1] * un[a1, 1]) - d[ri]
                for j in range(i, k):
                    rj = rows[j]
                    b0 = agents[rj, 0]
                    b1 = agents[rj, 1]
                    acc = 0.0
                    if a0 == b0:
                        acc += V[ri, 0, 0] * V[rj, 0, 0] + V[ri, 0, 1] * V[rj, 0, 1]
                    if a1 == b1:
                        acc += V[ri, 1, 0] * V[rj, 1, 0] + V[ri, 1, 1] * V[rj, 1, 1]
                    if a0 == b1:
                        acc += V[ri, 0, 0] * V[rj, 1, 0] + V[ri, 0, 1] * V[rj, 1, 1]
                    if a1 == b0:
                        acc += V[ri, 1, 0] * V[rj, 0, 0] + V[ri, 1, 1] * V[rj, 0, 1]
                    g[i, j] = acc
                    g[j, i] = acc
                g[i, i] += delta
            for i in range(k):
                diag[i] = g[i, i]
            x, ok = _k_cholesky_solve(g, rhs)
            if not ok:  # not positive definite to working precision (dependent rows): LU
                for i in range(k):  # of g again (Cholesky overwrote its lower triangle)
                    g[i, i] = diag[i]
                    for j in range(i):
                        g[i, j] = g[j, i]
                x, ok = _k_lu_solve(g, rhs)
            for i in range(k):
                li = x[i] if ok else 0.0
                ri = rows[i]
                lam[ri] = li
                if abs(li) > lam_max:
                    lam_max = abs(li)
                for slot in range(2):
                    a = agents[ri, slot]
                    u[a, 0] -= V[ri, slot, 0] * li
                    u[a, 1] -= V[ri, slot, 1] * li
            u[n_agents, 0] = 0.0
            u[n_agents, 1] = 0.0
        kkt = 0.0
        nan_seen = False
        for r in range(n_rows):
            a0 = agents[r, 0]
            a1 = agents[r, 1]
            s[r] = d[r] - (V[r, 0, 0] * u[a0, 0] + V[r, 0, 1] * u[a0, 1]
                           + V[r, 1, 0] * u[a1, 0] + V[r, 1, 1] * u[a1, 1])
            m = abs(min(lam[r], s[r]))
            if m > kkt:
                kkt = m
            if s[r] != s[r]:  # (min(0.0, nan) is 0.0 here, where numpy's minimum gives nan)
                nan_seen = True
        if nan_seen:  # as numpy's max: a NaN slack is never certified
            kkt = np.nan
        if kkt <= tol:
            break
        if k and lam_max > blowup:
            if cautious or not have_prev:
                break  # the iteration is lost
            cautious = True  # one step back, one row per agent from now
            for r in range(n_rows):
                in_s[r] = prev_in[r]
                lam[r] = prev_lam[r]
                s[r] = prev_s[r]
        if cautious:
            for a in range(n_agents + 1):
                best[a] = -np.inf
            for r in range(n_rows):
                if not in_s[r] and s[r] < -tol:
                    v = -s[r]
                    if v > best[agents[r, 0]]:
                        best[agents[r, 0]] = v
                    if v > best[agents[r, 1]]:
                        best[agents[r, 1]] = v
        changed = False
        for r in range(n_rows):
            prev_in[r] = in_s[r]
            prev_lam[r] = lam[r]
            prev_s[r] = s[r]
        have_prev = True
        for r in range(n_rows):
            if prev_in[r]:
                keep = lam[r] >= -tol
                if not keep:
                    in_s[r] = False
                    changed = True
            elif s[r] < -tol:
                add = True
                if cautious:
                    v = -s[r]
                    a1 = agents[r, 1]
                    add = v >= best[agents[r, 0]] and (v >= best[a1] or a1 == n_agents)
                if add:
                    in_s[r] = True
                    changed = True
        if not changed:
            break  # settled but not certified (inconsistent or degenerate set)
    return lam, s, u, kkt, it


_NAMES = ("_k_back_substitute", "_k_lu_solve", "_k_cholesky_solve", "_k_active_set")
#: LLVM may reorder the sums of the Cholesky's dot products and fuse multiply-adds (so that it
#: vectorizes them: about 3x faster at 85 working rows); numba links the helpers a kernel calls
#: into its module, so the back substitution that the Cholesky and the LU share may run so
#: too. No ``nnan``/``ninf``: the positivity and finiteness tests stay (checked in the compiled
#: IR); the answer is checked by the KKT certificate
_REASSOCIATE = {"_k_cholesky_solve": {"reassoc", "contract"}}
_compiled: SimpleNamespace | None = None


def kernels() -> SimpleNamespace:
    """The compiled kernels (each compiles, or loads from numba's cache, on first call);
    :class:`~robotarium_agg.core.errors.BackendUnavailableError` without numba."""
    global _compiled
    if _compiled is None:
        from ...sim.numba_path import require_numba

        numba = require_numba()
        g = globals()
        ns: dict[str, Any] = {}
        for name in _NAMES:  # helpers first: the later kernels resolve them as globals
            f = g[name]
            f = getattr(f, "py_func", f)
            opts: dict[str, Any] = {"cache": True, "nogil": True}
            if name in _REASSOCIATE:
                opts["fastmath"] = _REASSOCIATE[name]
            ns[name[3:]] = g[name] = numba.njit(**opts)(f)
        _compiled = SimpleNamespace(**ns)
    return _compiled


def active_set(agents: IntArray, V: FloatArray, d: FloatArray, un: FloatArray,
               start: NDArray[np.bool_], *, tol: float, delta: float, max_iter: int,
               blowup: float) -> tuple[FloatArray, FloatArray, FloatArray, float, int]:
    """:func:`_k_active_set` compiled (contiguous copies of the arrays where needed)."""
    k = kernels()
    lam, s, u, kkt, it = k.active_set(
        np.ascontiguousarray(agents, dtype=np.int64), np.ascontiguousarray(V, dtype=np.float64),
        np.ascontiguousarray(d, dtype=np.float64), np.ascontiguousarray(un, dtype=np.float64),
        np.ascontiguousarray(start, dtype=np.bool_), float(tol), float(delta), int(max_iter),
        float(blowup), int(un.shape[0] - 1))
    return lam, s, u, float(kkt), int(it)
