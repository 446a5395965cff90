"""Centralized barrier certificates (Wang, Ames, Egerstedt 2017, ref. [37]) as a sparse QP.

The paper compares its sign-only aggregation law against "centralized barrier certificates
on top of a straight-line collision-agnostic nominal controller" (Shah & Vachhani, RA-L 2019,
Sec. IV-C, Fig. 7). This package is that baseline, built to be fast at the paper's swarm
sizes (200 and 400 agents) and beyond.

The problem (one QP per control step, over the stacked single-integrator velocities
``u = [u_1; ...; u_N]`` in m/s)::

    minimise    ||u - u_nom||^2
    subject to  -2 (x_i - x_j)^T (u_i - u_j) <= gamma * h_ij^3,   h_ij = ||x_i - x_j||^2 - r^2
                ||u_i|| <= v_max   (polygonal inner approximation, see ``speed_limit``)
                optional rectangular walls, as rps's ``*_with_boundary`` variants

The pair constraint is exactly the one of the Robotarium simulator ``rps`` (v1
``create_single_integrator_barrier_certificate``, and v2): the zeroing-barrier condition
``dh/dt >= -gamma h^3`` of Wang et al. 2017 for single integrators. Unlike rps, which adds one row
for *every* pair, a pair is included only when its constraint can be active (see
:func:`pair_radius`), which keeps the QP sparse: O(N) rows instead of N(N-1)/2. In the QP each
pair row is divided by ``2 ||x_i - x_j||`` (same feasible set; the residuals are then in m/s).

The QP is solved with OSQP directly (sparse CSC, built once per pair set and re-solved with
warm start), exactly with a warm-started primal-dual active-set method (``solver="active_set"``,
OSQP as counted fallback), exactly with no fallback by projected Newton on the dual, one
connected component of the pair graph at a time (``solver="components"``), the per-agent form
of Wang et al. 2017 solved exactly for all agents in one batch (``solver="decentralized"``), or
with cvxpy (parameterized, DPP) as an independent cross-check. Every call
returns a :class:`BarrierResult`; a solve that is not ``solved`` is handled by a named policy
that warns (:class:`~robotarium_agg.core.errors.BarrierWarning`) or raises
(:class:`~robotarium_agg.core.errors.BarrierSolveError`). Nothing falls back silently.

References
----------
L. Wang, A. D. Ames, M. Egerstedt, "Safety barrier certificates for collisions-free
multirobot systems," IEEE Trans. Robot. 33(3):661-674, 2017 (ref. [37] of the paper).
S. Shah, L. Vachhani, "Swarm Aggregation Without Communication and Global Positioning,"
IEEE RA-L 4(2), 2019.

Modules
-------
``params``
    :class:`BarrierParams` (validated), the option names, :func:`speed_bound`.
``pairs``
    Pair selection: the exact dropping radius :func:`pair_radius`, :func:`candidate_pairs`
    (k-d tree), :func:`all_pairs`.
``constraints``
    Pure maths of the rows (pair, speed, wall), their violation, the CSC pattern and
    :func:`barrier_constraints`.
``osqp_solver``, ``active_set``, ``components``, ``decentralized``, ``cvxpy_solver``
    The back ends (OSQP with warm start; the exact active-set method; projected Newton on the
    dual per connected component; every agent's 2-variable QP by a batched dual active-set
    method; the cvxpy check).
``dual_newton``
    The projected Newton iteration itself (numpy only), and :class:`~.dual_newton.DenseBarrier`,
    rps v2's ``create_si_barrier_certificate_with_boundary`` QP solved exactly with numpy (the
    barrier submission carries it).
``scenes``
    The dense mutual-approach scene of the benchmarks and tests.
``results``
    :class:`BarrierResult`, :class:`BarrierCounters` and the back ends' raw record.
``certificate``
    :class:`SparseBarrier`: pair set with Verlet skin, back end, fallback policies.
``unicycle``
    :class:`UnicycleBarrier` and the projection mapping.
"""

from __future__ import annotations

from .certificate import SparseBarrier
from .constraints import (
    BarrierConstraints,
    barrier_constraints,
    constraint_violation,
    pair_rows,
    speed_rows,
    wall_bounds,
)
from .constraints import pair_lhs as pair_lhs
from .pairs import IntArray as IntArray
from .pairs import all_pairs, candidate_pairs, pair_radius
from .params import PAIR_MODES as PAIR_MODES
from .params import POLICIES, SOLVERS, SPEED_LIMITS, BarrierParams, speed_bound
from .params import RPS_WALL_GAIN_FACTOR as RPS_WALL_GAIN_FACTOR
from .results import BarrierCounters, BarrierResult
from .scenes import dense_partner_scene, partner_velocity
from .unicycle import UnicycleBarrier, projected_points, si_to_uni_velocities, uni_to_si_velocities

# Also importable from here as before (not in __all__): PAIR_MODES, RPS_WALL_GAIN_FACTOR, IntArray,
# pair_lhs.
__all__ = [
    "POLICIES",
    "SOLVERS",
    "SPEED_LIMITS",
    "BarrierConstraints",
    "BarrierCounters",
    "BarrierParams",
    "BarrierResult",
    "SparseBarrier",
    "UnicycleBarrier",
    "all_pairs",
    "barrier_constraints",
    "candidate_pairs",
    "constraint_violation",
    "dense_partner_scene",
    "pair_radius",
    "pair_rows",
    "partner_velocity",
    "projected_points",
    "si_to_uni_velocities",
    "speed_bound",
    "speed_rows",
    "uni_to_si_velocities",
    "wall_bounds",
]
