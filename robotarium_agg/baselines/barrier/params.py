"""Validated parameters of the barrier QP, the option names, and the speed bound they fix."""

from __future__ import annotations

import math
from dataclasses import dataclass

from ...core.errors import OptionError, ValueRangeError
from ...core.validate import as_float_array, positive
from .pairs import pair_radius

__all__ = [
    "BACKENDS",
    "PAIR_MODES",
    "POLICIES",
    "RPS_WALL_GAIN_FACTOR",
    "SOLVERS",
    "SPEED_LIMITS",
    "BarrierParams",
    "choice",
    "speed_bound",
]

#: Speed-limit polygons: ``"octagon"`` (inscribed regular octagon, as rps v2), ``"box"``
#: (``|u_x|, |u_y| <= v_max``) or ``"none"`` (no speed rows, as rps v1).
SPEED_LIMITS = ("octagon", "box", "none")
#: Fallback policies for a solve that is not ``solved`` (see :class:`SparseBarrier`).
POLICIES = ("scale_nominal", "zero", "last_good", "raise")
#: QP back ends.
SOLVERS = ("osqp", "active_set", "cvxpy", "components", "decentralized", "interior_point",
           "dense_active_set", "ldl_interior_point")
#: Compute back ends of ``solver="dense_active_set"`` (``"numba"``: :mod:`.dense_kernel`).
BACKENDS = ("numpy", "numba")
#: Pair selection: only pairs that can be active (``"sparse"``) or every pair (``"all"``, as rps).
PAIR_MODES = ("sparse", "all")
#: rps v1 and v2 use a wall gain of 0.4 * barrier_gain (v1 rps/utilities/barrier_certificates.py L141-160).
RPS_WALL_GAIN_FACTOR = 0.4


def choice(value: object, name: str, allowed: tuple[str, ...]) -> str:
    """Return ``value`` if it is one of ``allowed``, else raise :class:`OptionError` naming ``name``."""
    if not isinstance(value, str) or value not in allowed:
        raise OptionError(f"{name}: unknown option {value!r}; expected one of {list(allowed)}")
    return value


@dataclass(frozen=True, kw_only=True)
class BarrierParams:
    """Validated parameters of the barrier-certificate QP.

    Parameters
    ----------
    safety_radius : float
        ``r`` in m: the constraint keeps ``||x_i - x_j|| >= r``. rps v1 default 0.17.
    barrier_gain : float
        ``gamma`` in 1/(m^4 s) (so that ``gamma h^3`` is in m^2/s): how fast agents may approach
        the safety set. rps default 100.
    v_max : float
        Speed limit in m/s (``||u_i|| <= v_max``). Robotarium GRITSbot limit 0.2.
    speed_limit : {"octagon", "box", "none"}
        How ``||u_i|| <= v_max`` enters the QP. ``"octagon"``: the regular octagon inscribed in
        the disc (8 faces ``n_k^T u_i <= v_max cos(pi/8)``, vertices on the circle), so every
        feasible ``u_i`` has ``||u_i|| <= v_max`` and up to 7.6 % of the disc's radius is lost
        between vertices (rps v2 uses the same octagon). ``"box"``: ``|u_x|, |u_y| <= v_max``,
        which admits ``||u_i||`` up to ``sqrt(2) v_max``. ``"none"``: no speed rows, as rps v1
        (which instead pre-scales ``u_nom``); then every pair is kept.
    boundary : tuple of 4 floats or None
        Arena ``(x_min, x_max, y_min, y_max)`` in m (rps's ``boundary_points``), or None for no
        walls. Wall rows per agent and axis, as rps v1/v2:
        ``-k (x - x_min - r/2)^3 <= u_x <= k (x_max - r/2 - x)^3``, likewise for y.
    boundary_gain : float or None
        ``k`` of the wall rows, in 1/(m^2 s); None means ``0.4 * barrier_gain`` (rps).

    Raises
    ------
    ValueRangeError
        On a non-positive scalar, or an arena not wider than ``r`` in x or y (then the two
        wall rows of one axis could contradict each other).
    OptionError
        On an unknown ``speed_limit``.
    """

    safety_radius: float = 0.17
    barrier_gain: float = 100.0
    v_max: float = 0.2
    speed_limit: str = "octagon"
    boundary: tuple[float, float, float, float] | None = None
    boundary_gain: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "safety_radius", positive(self.safety_radius, "safety_radius"))
        object.__setattr__(self, "barrier_gain", positive(self.barrier_gain, "barrier_gain"))
        object.__setattr__(self, "v_max", positive(self.v_max, "v_max"))
        choice(self.speed_limit, "speed_limit", SPEED_LIMITS)
        if self.boundary is not None:
            bnd = as_float_array(self.boundary, "boundary", shape=(4,))
            x_min, x_max, y_min, y_max = (float(v) for v in bnd)
            r = self.safety_radius
            if x_max - x_min <= r or y_max - y_min <= r:
                raise ValueRangeError(
                    "boundary: expected x_max - x_min > safety_radius and y_max - y_min > "
                    f"safety_radius (else the wall rows contradict), got {tuple(bnd)} with "
                    f"safety_radius={r}")
            object.__setattr__(self, "boundary", (x_min, x_max, y_min, y_max))
            gain = (RPS_WALL_GAIN_FACTOR * self.barrier_gain if self.boundary_gain is None
                    else positive(self.boundary_gain, "boundary_gain"))
            object.__setattr__(self, "boundary_gain", gain)
        elif self.boundary_gain is not None:
            object.__setattr__(self, "boundary_gain", positive(self.boundary_gain, "boundary_gain"))

    @property
    def speed_bound(self) -> float:
        """Largest ``||u_i||`` the speed rows admit, in m/s (see :func:`speed_bound`)."""
        return speed_bound(self.v_max, self.speed_limit)

    @property
    def pair_radius(self) -> float:
        """Distance in m beyond which a pair row is implied by the speed rows (:func:`pair_radius`)."""
        return pair_radius(self.safety_radius, self.barrier_gain, self.speed_bound)


# ------------------------------------------------------------------------------------------
# Small pure pieces of the QP
# ------------------------------------------------------------------------------------------


def speed_bound(v_max: float, speed_limit: str) -> float:
    """Largest speed ``max ||u_i||`` over the speed-limit polygon, in m/s.

    Parameters
    ----------
    v_max : float
        Speed limit in m/s.
    speed_limit : {"octagon", "box", "none"}
        Polygon (see :class:`BarrierParams`).

    Returns
    -------
    float
        ``v_max`` for the inscribed octagon (its vertices lie on the circle), ``sqrt(2) v_max``
        for the box, ``inf`` for ``"none"``.
    """
    kind = choice(speed_limit, "speed_limit", SPEED_LIMITS)
    vm = positive(v_max, "v_max")
    return {"octagon": vm, "box": math.sqrt(2.0) * vm, "none": math.inf}[kind]

