"""Projected Newton on the barrier QP's dual, numpy only, and the dense exact rps v2 barrier.

The barrier QP (Wang, Ames, Egerstedt 2017, ref. [37] of Shah & Vachhani, RA-L 2019) with the
identity Hessian, written with one-sided rows ``C u <= d`` (a two-sided row
``lo <= a^T u <= hi`` gives ``a^T u <= hi`` and ``-a^T u <= -lo``)::

    minimise ||u - u_nom||^2 / 2   subject to   C u <= d

has the dual ``min_{lam >= 0} D(lam) = ||u(lam)||^2 / 2 + d^T lam`` with
``u(lam) = u_nom - C^T lam``, whose gradient is the slack ``s = d - C u(lam)``. The KKT conditions
are ``lam >= 0``, ``s >= 0``, ``lam_k s_k = 0`` (stationarity holds by construction of ``u``);
their *natural residual* ``max_k |min(lam_k, s_k)|`` (m/s, the rows are unit-norm) is 0 exactly at
the optimum, and ``u`` (unique) is then within that residual of feasible.

Bertsekas' projected Newton method (SIAM J. Control Optim. 20(2), 1982) solves the dual: rows
with ``lam_k <= eps`` and ``s_k > 0`` are held at the bound, the other (free) rows take the
Newton step of ``(C_F C_F^T + delta I) p_F = s_F``, and an Armijo search along the projection arc
``P(lam - alpha p)`` guarantees descent, so a degenerate or rank-deficient active set cannot make
it cycle. Once the active set is identified a full step solves the quadratic exactly.

:func:`projected_newton` is that iteration for any ``C`` that supports ``@`` and row selection
(a numpy array here, a scipy CSR matrix in :mod:`.components`), with the Newton solve passed in.
:class:`DenseBarrier` is the dense front end a one-file Robotarium submission carries (numpy
only): the QP of rps v2's ``create_si_barrier_certificate_with_boundary`` (every pair, the
octagon speed rows, the four walls), solved exactly and warm-started along a trajectory.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ...core.validate import FloatArray, as_float_array, positive
from .constraints import pair_rows, speed_rows, wall_bounds
from .pairs import all_pairs
from .params import RPS_WALL_GAIN_FACTOR

__all__ = ["DenseBarrier", "dense_spd_solve", "projected_newton"]

#: Armijo constant and backtracking factor of the projection-arc search.
_ARMIJO, _BACKTRACK = 1e-4, 0.5
#: Backtracking halvings before a component's step is taken as it is.
_MAX_HALVINGS = 40
#: A multiplier beyond this (m/s) means the dual is unbounded, i.e. the QP is infeasible.
_DIVERGED = 1e8
#: Proximal weight at the start of a call, and its Levenberg-Marquardt change factor.
_DELTA0, _LM_FACTOR = 1e-1, 3.0


def dense_spd_solve(Cf: FloatArray, delta: float, rhs: FloatArray) -> FloatArray:
    """``(Cf Cf^T + delta I)^-1 rhs`` for a dense ``Cf`` (gradient step if singular)."""
    H = Cf @ Cf.T + delta * np.eye(len(rhs))
    try:
        out = np.linalg.solve(H, rhs)
    except np.linalg.LinAlgError:  # singular to working precision
        return rhs.copy()
    return out if np.all(np.isfinite(out)) else rhs.copy()


def projected_newton(C: Any, CT: Any, d: FloatArray, u_nom: FloatArray, lam: FloatArray,
                     row_comp: NDArray[np.int64], var_comp: NDArray[np.int64], n_comp: int, *,
                     tol: float, max_iter: int, delta_min: float,
                     spd_solve: Callable[[Any, float, FloatArray], FloatArray]
                     ) -> tuple[FloatArray, FloatArray, FloatArray, int, NDArray[np.bool_], bool]:
    """Solve ``min ||u - u_nom||^2 / 2, C u <= d`` from the multipliers ``lam`` (see module).

    Parameters
    ----------
    C, CT : (m, n) and (n, m) arrays or CSR matrices
        The one-sided rows and their transpose (unit-norm rows: residuals in m/s).
    d : ndarray, shape (m,)
        Right-hand sides, m/s.
    u_nom : ndarray, shape (n,)
        Nominal velocities, stacked, m/s.
    lam : ndarray, shape (m,)
        Starting multipliers (>= 0), e.g. the previous call's.
    row_comp, var_comp : ndarray of int
        Component label of every row and of every entry of ``u``; ``n_comp`` labels. Each
        component has its own step length and stopping test (one component: all zeros).
    tol : float
        KKT (natural) residual in m/s at which a component is solved.
    max_iter : int
        Newton iterations (factorizations) at most.
    delta_min : float
        Smallest proximal weight: each Newton step minimises ``D(lam) + delta |lam - lam_k|^2/2``
        (Rockafellar 1976), whose matrix ``C_F C_F^T + delta I`` stays positive definite.
    spd_solve : callable
        ``spd_solve(C_F, delta, rhs)`` -> ``(C_F C_F^T + delta I)^-1 rhs``.

    Returns
    -------
    lam, u : ndarray
        Final multipliers and velocities (m/s).
    comp_res : ndarray, shape (n_comp,)
        KKT residual per component, m/s.
    iterations : int
    touched : ndarray of bool, shape (n_comp,)
        Components that took at least one Newton step.
    diverged : bool
        A multiplier passed ``_DIVERGED``: the dual is unbounded, the QP infeasible.
    """
    u = u_nom - CT @ lam
    s = d - C @ u
    rc = row_comp
    touched = np.zeros(n_comp, dtype=bool)
    it = 0
    delta = _DELTA0
    res = np.abs(np.minimum(lam, s))
    comp_res = np.zeros(n_comp)
    np.maximum.at(comp_res, rc, res)
    while True:
        work = comp_res > tol
        if not np.any(work) or it >= max_iter:
            break
        it += 1
        touched |= work
        row_work = work[rc]
        eps = np.minimum(comp_res[rc], 1e-3)
        bind = (lam <= eps) & (s > 0)
        free = np.flatnonzero(row_work & ~bind)
        held = np.flatnonzero(row_work & bind)
        p = np.zeros(len(lam))
        if len(free):
            p[free] = spd_solve(C[free], delta, s[free])
        p[held] = s[held]
        lam, u, s, full = _search(C, CT, rc, var_comp, n_comp, lam, s, p, free, held, work,
                                  u_nom, d, delta)
        # Levenberg-Marquardt rule for the proximal weight: smaller after full steps
        delta = max(delta_min, delta / _LM_FACTOR) if full else min(1.0, _LM_FACTOR * delta)
        res = np.abs(np.minimum(lam, s))
        comp_res[:] = 0.0
        np.maximum.at(comp_res, rc, res)
        if float(np.max(lam, initial=0.0)) > _DIVERGED:
            return lam, u, comp_res, it, touched, True
    return lam, u, comp_res, it, touched, False


def _search(C: Any, CT: Any, rc: NDArray[np.int64], vc: NDArray[np.int64], nc: int,
            lam: FloatArray, s: FloatArray, p: FloatArray, free: NDArray[np.int64],
            held: NDArray[np.int64], work: NDArray[np.bool_], u_nom: FloatArray, d: FloatArray,
            delta: float) -> tuple[FloatArray, FloatArray, FloatArray, bool]:
    """Armijo search along ``P(lam - alpha p)``, one step length per component.

    Returns the new ``lam``, ``u``, slack and whether every component took its full step.
    """
    alpha = np.where(work, 1.0, 0.0)
    done = ~work
    new_lam = lam.copy()
    full_steps = True
    for _ in range(_MAX_HALVINGS):
        a_row = alpha[rc]
        trial = np.where(done[rc], new_lam, np.maximum(lam - a_row * p, 0.0))
        step = trial - lam
        dv = CT @ step  # u changes by -dv
        # D(lam + step) - D(lam) = s^T step + |C^T step|^2 / 2, plus the proximal term
        # delta |step|^2 / 2 centred at lam, per component
        change = (np.bincount(rc, weights=s * step + 0.5 * delta * step * step, minlength=nc)
                  + 0.5 * np.bincount(vc, weights=dv * dv, minlength=nc))
        pred = np.zeros(len(lam))
        pred[free] = a_row[free] * s[free] * p[free]
        pred[held] = s[held] * (lam[held] - trial[held])
        predicted = np.bincount(rc, weights=pred, minlength=nc)
        ok = ~done & (-change >= _ARMIJO * predicted)
        new_lam = np.where(ok[rc], trial, new_lam)
        done |= ok
        if np.all(done):
            break
        full_steps = False
        alpha = np.where(done, alpha, _BACKTRACK * alpha)
    else:  # take the last (tiny) trial for components that never passed
        new_lam = np.where(done[rc], new_lam, trial)
    u_new = u_nom - CT @ new_lam
    return new_lam, u_new, d - C @ u_new, full_steps


class DenseBarrier:
    """rps v2's ``create_si_barrier_certificate_with_boundary`` QP, solved exactly with numpy.

    ``barrier(dxi, x)`` returns the velocities closest to ``dxi`` (least squares) that meet,
    at positions ``x``, the rows of rps v2 2.1.0 (``rps/utilities/barrier_certificates.py``,
    ``create_si_barrier_certificate_with_boundary``): for *every* pair the Wang et al. 2017 row
    ``-2 e^T (u_i - u_j) <= gamma h^3`` (here divided by ``2 |e|``, :func:`.pair_rows`), the
    octagon ``n_k^T u_i <= magnitude_limit cos(pi/8)`` (:func:`.speed_rows`) and the four walls
    ``dh/dt >= -0.4 gamma h^3`` of ``h`` = wall distance less ``r/2`` (:func:`.wall_bounds`).
    Dividing rows by positive numbers changes neither the feasible set nor the minimiser.

    Solved by :func:`projected_newton` (one component, dense) to a KKT residual of ``tol`` m/s,
    warm-started from the previous call's multipliers (the rows keep their order while N does).
    Unlike rps, whose cvxopt settings (``reltol = feastol = 1e-2``, 50 iterations) leave up to
    about 1e-2 m/s of error, the answer is the QP's exact minimiser within ``tol``; unlike rps
    v2, one robot (N = 1) still gets its speed and wall rows.

    Parameters
    ----------
    safety_radius : float
        ``r``, m, between the points ``x``.
    barrier_gain : float
        ``gamma``; the walls use ``0.4 gamma`` (:data:`.RPS_WALL_GAIN_FACTOR`, as rps).
    magnitude_limit : float
        rps's ``magnitude_limit``, m/s: the octagon's vertices; faces at ``cos(pi/8)`` of it.
    boundary : (x_min, x_max, y_min, y_max)
        Arena walls, m.
    tol : float
        KKT residual at which the QP counts as solved, m/s.
    max_iter : int
        Newton iterations per call.

    Attributes
    ----------
    kkt : float
        KKT residual of the last call's answer, m/s (``nan`` before the first call).
    iterations : int
        Newton iterations of the last call.
    failed : bool
        The last QP was infeasible or not solved within ``max_iter``: the robots were stopped
        (zero velocities, as rps v2 does on a QP failure). ``failures`` counts such calls.
    """

    def __init__(self, *, safety_radius: float, barrier_gain: float, magnitude_limit: float,
                 boundary: tuple[float, float, float, float], tol: float = 1e-10,
                 max_iter: int = 200) -> None:
        self.safety_radius = positive(safety_radius, "safety_radius")
        self.barrier_gain = positive(barrier_gain, "barrier_gain")
        self.G, self.c = speed_rows(positive(magnitude_limit, "magnitude_limit"), "octagon")
        x_min, x_max, y_min, y_max = (float(b) for b in boundary)
        self.boundary = (x_min, x_max, y_min, y_max)
        self.tol = positive(tol, "tol")
        self.max_iter = int(max_iter)
        self.kkt = float("nan")
        self.iterations = 0
        self.failed = False
        self.failures = 0
        self._lam: FloatArray | None = None
        self._fixed: tuple[int, Any, FloatArray] | None = None

    def rows(self, x: FloatArray) -> tuple[FloatArray, FloatArray]:
        """One-sided rows ``C u <= d`` at positions ``x`` (2, N), ``u`` stacked agent-major
        (``[u_1x, u_1y, u_2x, ...]``, rps's order): pairs, then 8 speed and 4 wall rows per
        agent."""
        n = x.shape[1]
        if self._fixed is None or self._fixed[0] != n:
            # what does not depend on x: the pairs, the speed and wall rows
            eye = np.eye(n)
            walls = np.kron(eye, np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]]))
            self._fixed = (n, all_pairs(n), np.vstack([np.kron(eye, np.vstack([self.G, -self.G])),
                                                       walls]))
        _, pairs, fixed = self._fixed
        g, b = pair_rows(x, pairs, self.safety_radius, self.barrier_gain)
        lo, hi = wall_bounds(x, self.boundary, self.safety_radius,
                             RPS_WALL_GAIN_FACTOR * self.barrier_gain)
        P = np.zeros((len(pairs), 2 * n))
        k = np.arange(len(pairs))
        xy = np.array([0, 1], dtype=np.intp)  # the x and y column of an agent
        P[k[:, None], 2 * pairs[:, :1].astype(np.intp) + xy] = -g
        P[k[:, None], 2 * pairs[:, 1:].astype(np.intp) + xy] = g
        d = np.concatenate([b, np.full(8 * n, self.c), np.stack([hi[0], hi[1], -lo[0], -lo[1]],
                                                                 axis=1).ravel()])
        return np.vstack([P, fixed]), d

    def __call__(self, dxi: FloatArray, x: FloatArray) -> FloatArray:
        """Safe velocities (2, N), m/s, closest to ``dxi`` (2, N) at positions ``x`` (2, N), m."""
        xa = as_float_array(x, "x", shape=(2, None))
        n = xa.shape[1]
        u_nom = as_float_array(dxi, "dxi", shape=(2, n)).T.ravel()
        C, d = self.rows(xa)
        self.iterations, self.kkt, diverged = 0, float("inf"), True
        if not np.any((d < 0) & ~C.any(axis=1)):  # 0 <= d < 0: coincident robots
            lam = self._lam if self._lam is not None and len(self._lam) == len(d) else np.zeros(
                len(d))
            lam, u, res, self.iterations, _, diverged = projected_newton(
                C, C.T, d, u_nom, lam, np.zeros(len(d), dtype=np.int64),
                np.zeros(2 * n, dtype=np.int64), 1, tol=self.tol, max_iter=self.max_iter,
                delta_min=1e-10, spd_solve=dense_spd_solve)
            self.kkt = float(res[0])
        self.failed = diverged or not self.kkt <= self.tol
        if self.failed:  # infeasible (unbounded dual) or not solved within max_iter
            self.failures += 1
            self._lam = None
            return np.zeros((2, n))
        self._lam = lam
        return u.reshape(n, 2).T.copy()
