"""The single-integrator barrier certificate: pair set with Verlet skin, back end, policies.

:class:`SparseBarrier` keeps the pair set and sparsity pattern between calls, hands the rows to
the chosen back end (:mod:`.osqp_solver`, :mod:`.active_set`, :mod:`.components`,
:mod:`.decentralized`, :mod:`.cvxpy_solver`), records
every call in a :class:`~.results.BarrierResult` and applies the named fallback policy to a
solve that is not ``solved``.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass

import numpy as np

from ...core.errors import (
    BarrierSolveError,
    BarrierWarning,
    OptionError,
    ShapeError,
    ValueRangeError,
)
from ...core.validate import FloatArray, as_float_array, positive, positive_int
from .active_set import ActiveSetBackend
from .components import ComponentNewtonBackend
from .constraints import (
    Pattern,
    build_pattern,
    constraint_violation,
    max_feasible_scale,
    pair_lhs,
    pair_rows,
    row_bounds,
    speed_rows,
    wall_bounds,
)
from .cvxpy_solver import CvxpyBackend
from .decentralized import DecentralizedBackend
from .dense_active_set import DenseActiveSetBackend
from .interior_point import InteriorPointBackend
from .ldl_interior_point import LdlInteriorPointBackend
from .osqp_solver import OsqpBackend
from .pairs import IntArray, all_pairs, candidate_pairs
from .params import BACKENDS, PAIR_MODES, POLICIES, SOLVERS, BarrierParams, choice
from .results import BarrierCounters, BarrierResult

__all__ = ["SparseBarrier"]


@dataclass
class _Cache:
    """Per-pattern state of a :class:`SparseBarrier`.

    ``x_build``: positions at the last pair search, in m; ``reset_warm``: warm-start afresh on
    the next call; ``u_prev``: the last output, in m/s.
    """

    pattern: Pattern
    x_build: FloatArray
    reset_warm: bool = False
    u_prev: FloatArray | None = None


#: All-pairs patterns shared by every SparseBarrier (they depend on N, the speed rows and the
#: walls only), most recent last; a few are kept.
_ALL_PAIRS: dict[tuple[int, bytes, bool], Pattern] = {}
_ALL_PAIRS_KEPT = 8


def _all_pairs_pattern(n: int, G: FloatArray, walls: bool) -> Pattern:
    """The pattern of every pair of ``n`` agents, built once per ``(n, G, walls)``."""
    key = (n, G.tobytes(), walls)
    pattern = _ALL_PAIRS.pop(key, None)
    if pattern is None:
        pattern = build_pattern(n, all_pairs(n), G, walls)
    _ALL_PAIRS[key] = pattern
    while len(_ALL_PAIRS) > _ALL_PAIRS_KEPT:
        del _ALL_PAIRS[next(iter(_ALL_PAIRS))]
    return pattern


class SparseBarrier:
    """Centralized single-integrator barrier certificate, sparse and warm-started.

    ``u = barrier(x, u_nom)`` returns the velocities closest to ``u_nom`` (least squares)
    that meet the pair rows of Wang et al. 2017 (exactly rps's constraint, see
    :func:`pair_rows`), the speed limit and, optionally, the arena walls. All parameters are
    keyword-only (rps v1 and v2 put ``safety_radius`` and ``barrier_gain`` in opposite orders).

    Parameters
    ----------
    safety_radius : float
        ``r`` in m (rps v1 default 0.17).
    barrier_gain : float
        ``gamma`` (rps default 100).
    v_max : float
        Speed limit in m/s (0.2).
    speed_limit : {"octagon", "box", "none"}
        See :class:`BarrierParams`. ``"none"`` reproduces rps v1's QP (then every pair is kept,
        as no pair row is implied).
    boundary : tuple (x_min, x_max, y_min, y_max) or None
        Arena walls in m, as rps's ``*_with_boundary`` (see :func:`wall_bounds`).
    boundary_gain : float or None
        Wall gain; None means ``0.4 * barrier_gain`` (rps).
    pairs : {"sparse", "all"}
        ``"sparse"``: only pairs within :func:`pair_radius` plus ``skin`` (exact, since the
        dropped rows are implied by the speed rows); ``"all"``: every pair, as rps.
    skin : float
        Verlet skin in m (>= 0). Pairs are searched within ``pair_radius + skin`` and the
        search and sparsity pattern are redone only when some agent has moved more than
        ``skin / 2`` since the last search, so every pair that can be active is in the QP. In
        between, only the matrix values and bounds are updated and the solve is warm-started.
        ``skin = 0`` searches every call and rebuilds only if the pair set changed. Default
        0.05 m: along an aggregation trajectory skins of 0, 0.02, 0.05 and 0.1 m were within
        the machine's timing noise of one another, 0.05 m had the lowest mean at N = 400.
    solver : {"osqp", "active_set", "cvxpy", "components", "decentralized", "interior_point",
              "dense_active_set", "ldl_interior_point"}
        ``"osqp"`` (default): OSQP directly, to ``eps_abs``/``eps_rel``. ``"active_set"``: a
        primal-dual active-set method warm-started from the previous call's active set (one
        sparse SPD factorization per iteration, typically 3-5 per call along a trajectory),
        which returns the QP's exact minimiser (to ``active_set_tol``). Measured along a
        compressing aggregate it was 1.8x (N = 400) to 8x (N = 2000) faster than OSQP at eps
        1e-4, but slower below N ~ 200 and in a packed, stopped swarm, whose rank-deficient
        active set makes it fall back (docs/baseline-barrier.md). When it does not settle
        within ``active_set_max_iter`` iterations it falls back to OSQP (counted in
        ``counters.solver_fallbacks``, flagged in ``last_result.solver_fallback``).
        ``"cvxpy"``: the same QP through cvxpy's parameterized (DPP) problem, for cross-checks.
        ``"components"``: projected Newton on the dual, split into the connected components of
        the pair graph (:mod:`.components`; numpy and scipy only, no fallback solver): exact to
        ``active_set_tol`` in the KKT residual (reported in ``last_result.kkt_residual``), also
        on dense, jammed scenes where the active-set method cycles. ``"decentralized"``: the
        decentralized form of Wang et al. 2017, each agent's own 2-variable QP over its
        neighbours (every pair row is split into two halves, one per agent), all agents solved
        exactly in one numpy batch by a dual active-set method (:mod:`.decentralized`; KKT
        residual reported; an infeasible agent QP makes the call ``"infeasible"``): safe for
        every centralized pair row, but not the centralized optimum.
        ``"interior_point"``: the centralized QP by a sparse interior-point method and a
        crossover (:mod:`.interior_point`; numpy and scipy, no fallback solver), exact to
        ``active_set_tol`` in the KKT residual; meant for the dense scenes of thousands of
        agents. ``"dense_active_set"``: the active-set method with dense numpy solves of the
        working set's size, warm-started, certified by its KKT residual, handing an unsettled
        iteration to the interior point (:mod:`.dense_active_set`); meant for rps-sized
        swarms (up to a few hundred agents). ``"ldl_interior_point"``: the interior point of
        ``"interior_point"`` on the rows within ``0.1 v_max`` of slack at the previous answer
        only, factorized by qdldl with its symbolic analysis kept across iterations, then the
        crossover and the KKT certificate over every row (:mod:`.ldl_interior_point`; needs
        qdldl, which comes with osqp); the same minimiser, several times faster on the dense
        scenes.
    policy : {"scale_nominal", "zero", "last_good", "raise"}
        What to return when the solve status is not ``solved`` (infeasible, inaccurate,
        iteration limit, solver error). Each case is counted in :attr:`counters` and recorded
        in :attr:`last_result`; all but ``"raise"`` also warn with :class:`BarrierWarning`.

        - ``"scale_nominal"`` (default): ``s * u_nom`` with the largest ``s`` in [0, 1] such that
          ``s * u_nom`` meets every QP row that ``u = 0`` meets (rows already violated at
          ``u = 0``, e.g. by overlapping agents, cannot be repaired by scaling). Never faster
          than ``u_nom``, and at least as safe as stopping.
        - ``"zero"``: all agents stop (what rps v2 does, there without counting).
        - ``"last_good"``: the last accepted output of this object (same N); zero if none. It
          was computed for an earlier state, so it is only safe for small time steps.
        - ``"raise"``: raise :class:`BarrierSolveError`.
    eps_abs, eps_rel : float
        OSQP absolute and relative tolerances; the rows are in m/s, so a returned ``u`` violates
        a row by at most about ``eps_abs + eps_rel * 0.4`` m/s. Default 1e-4 (1e-4 m/s is 0.05 %
        of the GRITSbot's 0.2 m/s): in a compressing aggregate most pair rows are nearly active
        and degenerate, and OSQP (ADMM) then needs hundreds to thousands of iterations for
        1e-6 (see docs/baseline-barrier.md). Use 1e-9 with ``polish=True`` for cross-checks (as the tests do).
    max_iter : int
        OSQP iteration limit (default 4000); reaching it counts as ``"inaccurate"``.
    polish : bool
        OSQP solution polishing (default False): one extra reduced KKT solve that makes the
        active constraints exact when OSQP guesses the active set right (sparse scenes, the
        cross-checks). In a compressing aggregate the guess fails and polishing only costs time.
    cvxpy_solver : str
        Solver cvxpy uses when ``solver="cvxpy"`` (default ``"CLARABEL"``, interior point).
    cvxpy_tol : float or None
        Tolerance passed to that solver (Clarabel ``tol_gap_abs``, ``tol_gap_rel``,
        ``tol_feas``; OSQP/SCS ``eps_abs``, ``eps_rel``; CVXOPT ``abstol``, ``reltol``,
        ``feastol``). None means 1e-10: Clarabel's default 1e-8 gap tolerance left solutions
        up to 1.7e-6 m/s from the exact (KKT-certified) one on a test scene.
    active_set_tol : float
        ``solver="active_set"``: row-violation and multiplier-sign tolerance in m/s (default
        1e-10). The returned ``u`` meets every QP row within it, holds its working rows as
        equalities within about 1e-11 m/s, and has multipliers >= ``-active_set_tol``. Also the
        KKT-residual tolerance of ``solver="components"`` / ``"decentralized"``.
    active_set_max_iter : int
        ``solver="active_set"``: iterations (factorizations) before falling back to OSQP
        (default 12). ``eps_abs``, ``eps_rel``, ``max_iter`` and ``polish`` then apply to that
        OSQP solve, which is followed by one exact active-set restart from OSQP's duals.
    newton_max_iter : int
        ``solver="components"`` / ``"decentralized"``: Newton iterations (factorizations) per
        call before the solve counts as ``"inaccurate"`` (default 200).
    backend : {"numpy", "numba"}
        ``"numba"`` (``solver="dense_active_set"`` only; the extra ``robotarium-agg[fast]``):
        the active-set iteration compiled (:mod:`.dense_kernel`), one call per QP. The same
        method and certificate; the floats differ from ``"numpy"`` within it. Without numba:
        :class:`~robotarium_agg.core.errors.BackendUnavailableError`.

    Attributes
    ----------
    params : BarrierParams
    last_result : BarrierResult or None
    counters : BarrierCounters

    Raises
    ------
    OptionError
        On an unknown ``speed_limit``, ``pairs``, ``solver`` or ``policy``.
    ValueRangeError
        On a bad scalar.
    ImportError
        If ``solver``'s package is missing (naming the extra ``robotarium-agg[baselines]``).
    """

    def __init__(self, *, safety_radius: float = 0.17, barrier_gain: float = 100.0,
                 v_max: float = 0.2, speed_limit: str = "octagon",
                 boundary: tuple[float, float, float, float] | None = None,
                 boundary_gain: float | None = None, pairs: str = "sparse", skin: float = 0.05,
                 solver: str = "osqp", policy: str = "scale_nominal", eps_abs: float = 1e-4,
                 eps_rel: float = 1e-4, max_iter: int = 4000, polish: bool = False,
                 cvxpy_solver: str = "CLARABEL", cvxpy_tol: float | None = None,
                 active_set_tol: float = 1e-10, active_set_max_iter: int = 12,
                 newton_max_iter: int = 200, backend: str = "numpy") -> None:
        self.params = BarrierParams(safety_radius=safety_radius, barrier_gain=barrier_gain,
                                    v_max=v_max, speed_limit=speed_limit, boundary=boundary,
                                    boundary_gain=boundary_gain)
        self.pairs_mode = choice(pairs, "pairs", PAIR_MODES)
        self.solver = choice(solver, "solver", SOLVERS)
        self.policy = choice(policy, "policy", POLICIES)
        self.skin = positive(skin, "skin", allow_zero=True)
        self.eps_abs = positive(eps_abs, "eps_abs")
        self.eps_rel = positive(eps_rel, "eps_rel", allow_zero=True)
        self.max_iter = positive_int(max_iter, "max_iter")
        if not isinstance(polish, bool):
            raise ValueRangeError(f"polish: expected a bool, got {polish!r}")
        self.polish = polish
        if not isinstance(cvxpy_solver, str):
            raise OptionError(f"cvxpy_solver: expected a solver name, got {cvxpy_solver!r}")
        self.cvxpy_solver = cvxpy_solver
        self.cvxpy_tol = None if cvxpy_tol is None else positive(cvxpy_tol, "cvxpy_tol")
        self._G, self._c = speed_rows(self.params.v_max, self.params.speed_limit)
        radius = self.params.pair_radius
        self._all = self.pairs_mode == "all" or math.isinf(radius)
        #: Pair search radius in m (``pair_radius + skin``; inf when every pair is kept).
        self.search_radius = math.inf if self._all else radius + self.skin
        self.active_set_tol = positive(active_set_tol, "active_set_tol")
        self.active_set_max_iter = positive_int(active_set_max_iter, "active_set_max_iter")
        self.newton_max_iter = positive_int(newton_max_iter, "newton_max_iter")
        self.backend = choice(backend, "backend", BACKENDS)
        if self.backend == "numba" and self.solver != "dense_active_set":
            raise OptionError(f"backend: 'numba' is available for solver='dense_active_set' "
                              f"only, got solver={self.solver!r}")
        self._backend: (OsqpBackend | ActiveSetBackend | CvxpyBackend | ComponentNewtonBackend
                        | DecentralizedBackend | InteriorPointBackend | DenseActiveSetBackend
                        | LdlInteriorPointBackend)
        if self.solver == "dense_active_set":
            self._backend = DenseActiveSetBackend(G=self._G, c=self._c,
                                                  v_bound=self.params.speed_bound,
                                                  tol=self.active_set_tol,
                                                  max_iter=self.active_set_max_iter,
                                                  newton_max_iter=self.newton_max_iter,
                                                  compiled=self.backend == "numba")
        elif self.solver == "interior_point":
            self._backend = InteriorPointBackend(tol=self.active_set_tol,
                                                 polish_max_iter=self.newton_max_iter,
                                                 v_bound=self.params.speed_bound)
        elif self.solver == "ldl_interior_point":
            self._backend = LdlInteriorPointBackend(tol=self.active_set_tol,
                                                    margin=0.1 * self.params.v_max,
                                                    polish_max_iter=self.newton_max_iter,
                                                    v_bound=self.params.speed_bound)
        elif self.solver == "components":
            self._backend = ComponentNewtonBackend(tol=self.active_set_tol,
                                                   max_iter=self.newton_max_iter)
        elif self.solver == "decentralized":
            self._backend = DecentralizedBackend(G=self._G, c=self._c,
                                                 v_bound=self.params.speed_bound,
                                                 tol=self.active_set_tol,
                                                 max_iter=self.newton_max_iter)
        elif self.solver in ("osqp", "active_set"):
            osqp_backend = OsqpBackend(eps_abs=self.eps_abs, eps_rel=self.eps_rel,
                                        max_iter=self.max_iter, polish=self.polish)
            self._backend = osqp_backend
            if self.solver == "active_set":
                self._backend = ActiveSetBackend(osqp=osqp_backend, tol=self.active_set_tol,
                                                  max_iter=self.active_set_max_iter)
        else:
            self._backend = CvxpyBackend(solver=self.cvxpy_solver, G=self._G, c=self._c,
                                          tol=1e-10 if self.cvxpy_tol is None
                                          else self.cvxpy_tol)
        self._cache: _Cache | None = None
        self._last_good: FloatArray | None = None
        self.last_result: BarrierResult | None = None
        self.counters = BarrierCounters()

    def reset(self) -> None:
        """Forget the pair set, warm start and last good output (counters are kept)."""
        self._cache = None
        self._last_good = None
        if isinstance(self._backend, (ActiveSetBackend, ComponentNewtonBackend,
                                      DenseActiveSetBackend, LdlInteriorPointBackend)):
            self._backend.forget()

    # -- pair set ---------------------------------------------------------------------------

    def _pattern_for(self, x: FloatArray) -> tuple[Pattern, bool]:
        n = x.shape[1]
        cache = self._cache
        if cache is not None and cache.pattern.n_agents == n:
            if self._all:
                return cache.pattern, False
            if self.skin > 0.0:
                disp = np.max(np.hypot(*(x - cache.x_build))) if n else 0.0
                if disp <= 0.5 * self.skin:
                    return cache.pattern, False
            else:
                pairs = candidate_pairs(x, self.search_radius)
                if np.array_equal(pairs, cache.pattern.pairs):
                    return cache.pattern, False
                return self._new_pattern(x, pairs), True
        if self._all:
            return self._new_pattern(x, None), True
        return self._new_pattern(x, candidate_pairs(x, self.search_radius)), True

    def _new_pattern(self, x: FloatArray, pairs: IntArray | None) -> Pattern:
        walls = self.params.boundary is not None
        if pairs is None:  # every pair: the pattern does not depend on the state
            pattern = _all_pairs_pattern(x.shape[1], self._G, walls)
        else:
            pattern = build_pattern(x.shape[1], pairs, self._G, walls)
        u_prev = self._cache.u_prev if self._cache is not None else None
        self._cache = _Cache(pattern=pattern, x_build=x.copy(), u_prev=u_prev)
        self.counters.rebuilds += 1
        return pattern

    # -- call -------------------------------------------------------------------------------

    def __call__(self, x: FloatArray, u_nom: FloatArray) -> FloatArray:
        """Safe velocities closest to ``u_nom``.

        Parameters
        ----------
        x : ndarray, shape (2, N)
            Positions in m (for unicycles, the projected points; see :class:`UnicycleBarrier`).
        u_nom : ndarray, shape (2, N)
            Nominal velocities in m/s. Not modified (rps v1 rescales its input in place).

        Returns
        -------
        ndarray, shape (2, N)
            Velocities in m/s. See :attr:`last_result` for the solve record.

        Raises
        ------
        ShapeError, ValueRangeError
            On a wrong shape or a NaN/inf entry, naming the argument.
        BarrierSolveError
            If the solve was not ``solved`` and ``policy="raise"``.
        """
        t0 = time.perf_counter()
        xa = as_float_array(x, "x", shape=(2, None))
        n = xa.shape[1]
        if n < 1:
            raise ShapeError(f"x: expected shape (2, N) with N >= 1, got {xa.shape}")
        un = as_float_array(u_nom, "u_nom", shape=(2, n))
        p = self.params
        pattern, rebuilt = self._pattern_for(xa)
        assert self._cache is not None  # set by _pattern_for
        g, b = pair_rows(xa, pattern.pairs, p.safety_radius, p.barrier_gain)
        lo = hi = None
        if p.boundary is not None:
            assert p.boundary_gain is not None  # set by BarrierParams
            lo, hi = wall_bounds(xa, p.boundary, p.safety_radius, p.boundary_gain)
        solver_fallback = False
        if isinstance(self._backend, (OsqpBackend, ActiveSetBackend, ComponentNewtonBackend,
                                      InteriorPointBackend, LdlInteriorPointBackend)):
            lower, upper = row_bounds(pattern, b, self._c, lo, hi)
            u_prev = self._cache.u_prev
            x0 = None
            warm = rebuilt or self._cache.reset_warm or isinstance(self._backend, ActiveSetBackend)
            if warm and u_prev is not None and u_prev.shape == un.shape:
                x0 = u_prev.T.ravel()
            before = getattr(self._backend, "fallbacks", 0)
            raw = self._backend.solve(pattern, pattern.data(g), lower, upper, -un.T.ravel(),
                                      rebuilt, x0)
            if getattr(self._backend, "fallbacks", 0) > before:
                solver_fallback = True
                self.counters.solver_fallbacks += 1
        else:
            raw = self._backend.solve(pattern, g, b, lo, hi, un, rebuilt)
        self._cache.reset_warm = False
        self.counters.calls += 1
        setattr(self.counters, raw.status, getattr(self.counters, raw.status) + 1)
        accepted = raw.status == "solved" and raw.u is not None
        solver_viol = math.nan
        if raw.u is not None and not accepted:
            solver_viol = constraint_violation(raw.u, pattern.pairs, g, b, self._G, self._c,
                                               lo, hi)
        fallback: str | None = None
        scale = math.nan
        if accepted:
            assert raw.u is not None
            u = raw.u
            self._last_good = u
        else:
            self.counters.fallbacks += 1
            self._cache.reset_warm = True
            u, fallback, scale = self._fallback(un, pattern, g, b, lo, hi)
        self._cache.u_prev = u
        lhs = pair_lhs(g, pattern.pairs, u)
        viol = constraint_violation(u, pattern.pairs, g, b, self._G, self._c, lo, hi, lhs=lhs)
        if accepted:
            solver_viol = viol
        active = int(np.count_nonzero(b - lhs <= 10.0 * self.eps_abs))
        self.last_result = BarrierResult(
            status=raw.status, solver_status=raw.solver_status, accepted=accepted,
            fallback=fallback, solve_time=raw.solve_time, wall_time=time.perf_counter() - t0,
            n_agents=n, n_candidate_pairs=len(pattern.pairs), n_active_pairs=active,
            iterations=raw.iterations, max_violation=viol, solver_max_violation=solver_viol,
            rebuilt=rebuilt, scale=scale, solver_fallback=solver_fallback,
            kkt_residual=raw.kkt_residual)
        if fallback is None:
            return u
        msg = (f"barrier QP {raw.status} (solver status {raw.solver_status!r}, N={n}, "
               f"{len(pattern.pairs)} pairs, {raw.iterations} iterations)")
        if self.policy == "raise":
            raise BarrierSolveError(msg + "; policy='raise'")
        warnings.warn(f"{msg}; applied policy {fallback!r}"
                      + (f" (scale {scale:.3g})" if fallback == "scale_nominal" else ""),
                      BarrierWarning, stacklevel=2)
        return u

    def _fallback(self, u_nom: FloatArray, pattern: Pattern, g: FloatArray, b: FloatArray,
                  lo: FloatArray | None, hi: FloatArray | None
                  ) -> tuple[FloatArray, str, float]:
        if self.policy == "scale_nominal":
            s = max_feasible_scale(u_nom, pattern.pairs, g, b, self._G, self._c, lo, hi)
            return s * u_nom, "scale_nominal", s
        if self.policy == "last_good":
            if self._last_good is not None and self._last_good.shape == u_nom.shape:
                return self._last_good.copy(), "last_good", math.nan
            return np.zeros_like(u_nom), "last_good->zero", math.nan
        # "zero", and "raise" (which raises after recording)
        return np.zeros_like(u_nom), self.policy, math.nan
