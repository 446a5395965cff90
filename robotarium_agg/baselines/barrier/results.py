"""Records of barrier-certificate calls: the public result and counters, the solvers' raw record."""

from __future__ import annotations

import math
from dataclasses import dataclass

from ...core.validate import FloatArray

__all__ = ["BarrierCounters", "BarrierResult", "RawSolve"]


@dataclass(frozen=True, slots=True)
class BarrierResult:
    """Record of one barrier-certificate call.

    Attributes
    ----------
    status : str
        ``"solved"``, ``"inaccurate"`` (solved-inaccurate, iteration or time limit),
        ``"infeasible"`` (primal infeasible) or ``"failed"`` (anything else, solver error).
    solver_status : str
        The solver's own status string.
    accepted : bool
        True if the solver's solution was returned; False if ``fallback`` was applied.
    fallback : str or None
        The policy applied (``"scale_nominal"``, ``"zero"``, ``"last_good"``, or
        ``"last_good->zero"`` when there was no earlier good output), None if accepted.
    solve_time : float
        Time reported by the solver in s (OSQP ``run_time``: setup or update, solve and
        polish; cvxpy ``solver_stats.solve_time``; the active-set loop's own wall time).
    wall_time : float
        Time of the whole call in s, including pair search and assembly.
    n_agents : int
    n_candidate_pairs : int
        Pair rows in the QP (all pairs within the pair radius plus the skin).
    n_active_pairs : int
        Pair rows of the returned solution with slack <= 10 * eps_abs (m/s).
    iterations : int
        Solver iterations (-1 if not reported). For ``solver="active_set"``: active-set
        iterations, i.e. sparse factorizations (plus OSQP's iterations after a fallback).
    max_violation : float
        Largest violation of the QP rows by the returned ``u``, in m/s.
    solver_max_violation : float
        The same for the solver's raw solution (NaN if it gave none).
    rebuilt : bool
        True if the pair set and sparsity pattern were rebuilt in this call.
    scale : float
        The factor ``s`` of the ``"scale_nominal"`` fallback (NaN otherwise).
    solver_fallback : bool
        ``solver="active_set"`` only: True if the active-set loop did not settle within its
        iteration limit and OSQP was run (then ``iterations`` counts both; see
        :class:`SparseBarrier`). Always False for the other solvers.
    kkt_residual : float
        ``solver="components"``, ``"decentralized"``, ``"interior_point"`` and
        ``"dense_active_set"``: the KKT (natural) residual
        ``max_k |min(lam_k, s_k)|`` of the solver's answer, in m/s (NaN for the other solvers).
    """

    status: str
    solver_status: str
    accepted: bool
    fallback: str | None
    solve_time: float
    wall_time: float
    n_agents: int
    n_candidate_pairs: int
    n_active_pairs: int
    iterations: int
    max_violation: float
    solver_max_violation: float
    rebuilt: bool
    scale: float = math.nan
    solver_fallback: bool = False
    kkt_residual: float = math.nan


@dataclass(slots=True)
class BarrierCounters:
    """Running counts of a :class:`SparseBarrier` (one increment per call or rebuild)."""

    calls: int = 0
    solved: int = 0
    inaccurate: int = 0
    infeasible: int = 0
    failed: int = 0
    fallbacks: int = 0
    rebuilds: int = 0
    #: Calls of ``solver="active_set"`` whose active-set loop did not settle, so OSQP was run.
    solver_fallbacks: int = 0


@dataclass(frozen=True)
class RawSolve:
    """What a back end returns for one solve, before policies and bookkeeping.

    Attributes
    ----------
    u : ndarray, shape (2, N), or None
        The solver's velocities in m/s (None if it gave none or a non-finite one).
    status : str
        ``"solved"``, ``"inaccurate"``, ``"infeasible"`` or ``"failed"`` (see
        :class:`BarrierResult`).
    solver_status : str
        The solver's own status string.
    iterations : int
        Solver iterations (-1 if not reported).
    solve_time : float
        Solver time in s.
    kkt_residual : float
        KKT residual in m/s where the back end reports one (NaN otherwise).
    """

    u: FloatArray | None
    status: str
    solver_status: str
    iterations: int
    solve_time: float
    kkt_residual: float = math.nan

