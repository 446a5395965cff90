"""Sign-only sensing: what the paper lets an agent measure, and nothing else (sections II-D, II-E).

From the global poses (which only the *world* knows: rps, the swarm simulator), compute for every
agent ``i``

* ``sgn(theta_dot_i)``, the sign of the rate of its bearing ``theta_i`` from the target O.
  From eq. (1), ``R_i theta_dot_i = v_i sin(alpha_i - theta_i)``, so we use
  ``sgn(sin(alpha_i - theta_i))``: the same sign whenever the agent moves, and still defined
  when it is stopped.  ``sgn(0) = +1`` as in the paper ("1 for theta_dot >= 0").
* whether some agent or virtual agent lies inside its field-of-view cone ``C_i``:
  ``d_ij <= d_c`` and ``|delta_ij| <= delta_c`` (section II-A; both edges inclusive);
* ``sgn(delta_ij)`` of the *closest* such one (section III-B, ``j = argmin_{rho in C_i} d_i rho``);
* whether it is inside the target ring, ``R_i <= R_th`` (section II-E).

These four fields make up :class:`SignMeasurements`, the controller's only input.

Bearing convention
------------------
``alpha_i`` is the heading (rps's ``theta`` row of the pose, counter-clockwise from +x).
``theta_i = atan2(y_i - O_y, x_i - O_x)`` is the agent's polar angle about O.
``delta_ij = wrap(atan2(y_j - y_i, x_j - x_i) - alpha_i)`` in (-pi, pi]: positive when ``j`` is
to the agent's **left** (counter-clockwise of the heading).  With ``u = ... - k sgn(delta_ij)``
(eq. 6) an agent with its neighbour on the left turns right, away from it (Fig. 3).

Edge cases: two coincident agents see each other dead ahead (``d = 0``, ``delta = 0``); an agent
exactly at O has ``theta = 0``; ties in distance go to the lowest index, agents before obstacles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import MeasurementError, OptionError, ShapeError, ValueRangeError
from .neighbours import NeighbourList
from .obstacles import ObstacleSet, as_obstacle_set, edge_virtual_agents
from .validate import as_float_array, as_poses, positive

__all__ = [
    "PreparedSensor",
    "SensingDetail",
    "SensorModel",
    "SignMeasurements",
    "edge_signs",
    "prepare",
    "sense",
    "sense_detailed",
    "sense_prepared",
    "sgn",
    "sign_kernel",
    "with_measurements",
]

FloatArray = NDArray[np.float64]
_EDGE_TOL = 1e-12  # rad: a bearing within this of delta_c counts as on the (inclusive) edge
#: Half-width of the band around cos(delta_c) within which the listed kernel's cone test falls
#: back to the exact bearing: far above the ~1e-15 rounding of either computation.
_COS_BAND = 1e-9
_FIELDS = ("sgn_theta_dot", "in_fov", "sgn_delta", "inside_target")
#: sgn by table: index 0 (False) -1, 1 (True) +1
_SGN_PM = np.array([-1, 1], dtype=np.int8)
_BIT_FIELDS = frozenset({"in_fov", "inside_target"})


def sgn(x: FloatArray) -> NDArray[np.int8]:
    """The paper's signum: +1 for ``x >= 0``, -1 otherwise (section II-D)."""
    return np.where(np.asarray(x) >= 0, 1, -1).astype(np.int8)


def _where(mask: NDArray[np.bool_]) -> NDArray[np.intp]:
    """``np.flatnonzero`` of a 1-D mask, without its wrapper's overhead."""
    return mask.nonzero()[0]


def _wrap(a: FloatArray) -> FloatArray:
    """Wrap angles to (-pi, pi] [rad]."""
    w = np.mod(a + np.pi, 2 * np.pi) - np.pi
    return np.where(w == -np.pi, np.pi, w)


def _readonly(a: NDArray, dtype: type) -> NDArray:  # type: ignore[type-arg]
    # a copy: freezing the caller's array (or a view of it) in place would both lock their
    # array and leave the record writable through the base
    a = np.array(a, dtype=dtype, order="C", copy=True)
    a.setflags(write=False)
    return a


def _first_bad(ok: NDArray[np.bool_], values: NDArray) -> str:  # type: ignore[type-arg]
    i = int(np.argmin(ok))
    return f"{values[i].item()!r} at agent {i} ({int(np.count_nonzero(~ok))} of {ok.size} bad)"


@dataclass(frozen=True, eq=False)
class SignMeasurements:
    """Everything an agent may know (sections II-D and II-E); the controller's only input.

    All arrays have shape (N,) and are read-only copies of what was given.  The record enforces
    itself at construction (vectorised checks, a few microseconds per field): the sign fields
    must be integer arrays (stored as int8) and the bits bool arrays, all of the same shape
    (N,); ``sgn_theta_dot`` must be +/-1 everywhere, and ``sgn_delta`` +/-1 where ``in_fov`` and
    0 elsewhere.  Anything else raises :class:`~robotarium_agg.core.errors.MeasurementError`
    naming the field, what was expected and what was given (a float such as ``sgn_delta = 3.2``
    would otherwise make eq. (6) turn at ``-3.2 k`` rad/s).

    Attributes
    ----------
    sgn_theta_dot : int8 array of +/-1
        ``sgn(theta_dot_i)`` via ``sgn(sin(alpha_i - theta_i))``.
    in_fov : bool array
        Some agent or virtual agent is inside the FoV cone.
    sgn_delta : int8 array of +/-1, 0 where ``in_fov`` is False
        ``sgn(delta_ij)`` of the closest agent or virtual agent in the cone.
    inside_target : bool array
        ``R_i <= R_th``.
    """

    sgn_theta_dot: NDArray[np.int8]
    in_fov: NDArray[np.bool_]
    sgn_delta: NDArray[np.int8]
    inside_target: NDArray[np.bool_]

    def __post_init__(self) -> None:
        given = []
        n = -1
        for name in _FIELDS:
            a = np.asarray(getattr(self, name))
            bit = name in _BIT_FIELDS
            if (a.dtype.kind != "b") if bit else (a.dtype.kind not in "iu"):
                raise MeasurementError(name, "a bool array" if bit else
                                       "an integer array of signs (int8)", f"dtype {a.dtype}")
            if a.ndim != 1 or (n >= 0 and a.shape[0] != n):
                raise MeasurementError(name, "shape (N,)" if n < 0 else
                                       f"shape ({n},) like sgn_theta_dot", f"shape {a.shape}")
            n = a.shape[0]
            given.append(a)
        td, in_fov, sd, _ = given
        # values are checked before the int8 cast (which would wrap, e.g., 257 to 1);
        # count_nonzero rather than .all(): several times cheaper on (N,) arrays
        if np.count_nonzero(np.abs(td) != 1):
            raise MeasurementError("sgn_theta_dot", "+1 or -1 for every agent",
                                   _first_bad(np.abs(td) == 1, td))
        # +/-1 where something is in the cone, 0 where not
        if np.count_nonzero(np.abs(sd) != in_fov):
            raise MeasurementError("sgn_delta", "+1 or -1 where in_fov, 0 where not",
                                   _first_bad(np.abs(sd) == in_fov, sd))
        for name, a in zip(_FIELDS, given):
            object.__setattr__(self, name,
                               _readonly(a, np.bool_ if name in _BIT_FIELDS else np.int8))

    @classmethod
    def _trusted(cls, sgn_theta_dot: NDArray[np.int8], in_fov: NDArray[np.bool_],
                 sgn_delta: NDArray[np.int8], inside_target: NDArray[np.bool_]
                 ) -> SignMeasurements:
        """Internal fast path of the sensing functions of this module: no checks, no copies.

        Only for arrays the caller has just built and hands over (nobody else holds them):
        int8 signs from :func:`sgn`, bool bits, all (N,), ``sgn_delta`` 0 exactly where
        ``in_fov`` is False.  The arrays are frozen in place.  Why: the checks and copies of
        the public constructor cost about 35-60 us per record (``bench``-style timeit, N = 50
        to 10,000), some 3 % of a simulator step at N = 50, paid once or twice per step;
        ``tests/test_sensing.py`` checks that every sensed record passes the public
        constructor's validation.
        """
        sgn_theta_dot.setflags(write=False)
        in_fov.setflags(write=False)
        sgn_delta.setflags(write=False)
        inside_target.setflags(write=False)
        rec = object.__new__(cls)
        rec.__dict__.update(sgn_theta_dot=sgn_theta_dot, in_fov=in_fov, sgn_delta=sgn_delta,
                            inside_target=inside_target)
        return rec

    @property
    def n(self) -> int:
        """Number of agents."""
        return int(self.in_fov.shape[0])


@dataclass(frozen=True, eq=False)
class SensingDetail:
    """Ground truth behind a :class:`SignMeasurements`, for logs, metrics and tests only.

    The controller never receives this.  ``nearest`` is the index of the closest agent in the cone
    (``-1`` if none or if it is a virtual agent), ``nearest_obstacle`` the obstacle index of a
    virtual agent (``-1`` otherwise); ``distance`` [m] and ``bearing`` [rad] are NaN where nothing
    is in the cone.  ``theta`` [rad] and ``R`` [m] are the polar coordinates about O.
    ``obstacle_distance`` [m] is the distance to the closest obstacle, in the cone or not
    (``inf`` without obstacles).  A record from the neighbour-list path (the simulator's
    default) computes ``bearing``, ``theta`` and ``R`` on first read, with the same values
    (:func:`_sense_listed_signs`).
    """

    measurements: SignMeasurements
    nearest: NDArray[np.int64]
    nearest_obstacle: NDArray[np.int64]
    distance: FloatArray
    bearing: FloatArray
    theta: FloatArray
    R: FloatArray
    obstacle_distance: FloatArray

    @classmethod
    def _trusted(cls, measurements: SignMeasurements, nearest: NDArray[np.int64],
                 nearest_obstacle: NDArray[np.int64], distance: FloatArray,
                 bearing: FloatArray, theta: FloatArray, R: FloatArray,
                 obstacle_distance: FloatArray) -> SensingDetail:
        """Internal fast path (the fused sensor's): the same record as the constructor, built
        without its per-field frozen-dataclass ``__setattr__`` calls."""
        rec = object.__new__(cls)
        rec.__dict__.update(measurements=measurements, nearest=nearest,
                            nearest_obstacle=nearest_obstacle, distance=distance,
                            bearing=bearing, theta=theta, R=R,
                            obstacle_distance=obstacle_distance)
        return rec


@dataclass(frozen=True, kw_only=True)
class SensorModel:
    """Field-of-view cone and target ring shared by a sensing call.

    Parameters
    ----------
    d_c : float or (N,) array
        Sensing range [m].
    delta_c : float or (N,) array
        Cone half-angle [rad], at most pi.
    R_th : float or (N,) array
        Target ring radius [m].
    target : (2,) array
        Position of O [m].
    """

    d_c: float | FloatArray
    delta_c: float | FloatArray
    R_th: float | FloatArray
    target: tuple[float, float] = (0.0, 0.0)

    @classmethod
    def from_gains(cls, gains: object, target: tuple[float, float] = (0.0, 0.0)) -> SensorModel:
        """Build from one :class:`~robotarium_agg.core.gains.Gains` or a sequence of them (per agent)."""
        from .gains import Gains
        if isinstance(gains, Gains):
            return cls(d_c=gains.d_c, delta_c=gains.delta_c, R_th=gains.R_th, target=target)
        gl = list(gains)  # type: ignore[call-overload]
        return cls(d_c=np.array([g.d_c for g in gl]), delta_c=np.array([g.delta_c for g in gl]),
                   R_th=np.array([g.R_th for g in gl]), target=target)


def sense(poses: FloatArray, model: SensorModel | PreparedSensor,
          obstacles: ObstacleSet | None = None, *, method: str = "auto") -> SignMeasurements:
    """Sign measurements of every agent (sections II-D, II-E).

    Parameters
    ----------
    poses : (3, N) array
        ``[x; y; alpha]`` in m, m, rad (rps convention: the third row is the heading).
    model : SensorModel or PreparedSensor
        Cone and target ring (a :class:`PreparedSensor` skips the per-call broadcasting).
    obstacles : ObstacleSet, optional
        Static obstacles; each contributes one virtual agent per agent.
    method : {"auto", "pairs", "kdtree"}
        ``"pairs"``: all pairs in row blocks of at most ``2**22`` entries (O(N^2) time, bounded
        memory); ``"kdtree"``: ``scipy.spatial.cKDTree`` neighbours within ``max(d_c)``;
        ``"auto"`` picks the tree above 150 agents.  Both give identical results.
    """
    return sense_detailed(poses, model, obstacles, method=method).measurements


def sense_detailed(poses: FloatArray, model: SensorModel | PreparedSensor,
                   obstacles: ObstacleSet | None = None, *, method: str = "auto") -> SensingDetail:
    """Like :func:`sense`, also returning the ground truth behind each measurement."""
    p = as_poses(poses)
    prep = model if isinstance(model, PreparedSensor) else prepare(model, p.shape[1])
    if prep.n != p.shape[1]:
        raise ShapeError(f"model: expected a PreparedSensor for {p.shape[1]} agents, got one for "
                         f"{prep.n}")
    return sense_prepared(p, prep, as_obstacle_set(obstacles), method=method)[0]


@dataclass(frozen=True, eq=False)
class PreparedSensor:
    """A :class:`SensorModel` validated and broadcast once for ``n`` agents.

    The simulator senses thousands of times with the same model; building this once avoids
    re-validating and re-broadcasting per step.  Arrays are (N,) and read-only: ``d_c`` [m],
    ``delta_c`` [rad], ``R_th`` [m]; ``target`` (2,) [m]; ``d_c_max`` [m].
    """

    n: int
    d_c: FloatArray
    delta_c: FloatArray
    R_th: FloatArray
    target: FloatArray
    d_c_max: float


def prepare(model: SensorModel, n: int) -> PreparedSensor:
    """Validate ``model`` and broadcast its per-agent values to ``n`` agents.

    Raises :class:`~robotarium_agg.core.errors.ValueRangeError` on non-positive values or a half-angle
    above pi rad, :class:`~robotarium_agg.core.errors.ShapeError` on arrays of the wrong length.
    """
    if not isinstance(model, SensorModel):
        raise ShapeError(f"model: expected SensorModel, got {type(model).__name__}")
    d_c = _per_agent(model.d_c, n, "d_c")
    delta_c = _per_agent(model.delta_c, n, "delta_c")
    r_th = _per_agent(model.R_th, n, "R_th")
    if np.any(delta_c > math.pi):
        raise ValueRangeError(f"delta_c: expected a half-angle <= pi rad, got max {delta_c.max()}")
    target = as_float_array(model.target, "target", shape=(2,)).copy()
    for a in (d_c, delta_c, r_th, target):
        a.setflags(write=False)
    return PreparedSensor(n=n, d_c=d_c, delta_c=delta_c, R_th=r_th, target=target,
                          d_c_max=float(d_c.max()) if n else 0.0)


def sense_prepared(p: FloatArray, prep: PreparedSensor, obstacles: ObstacleSet | None = None, *,
                   method: str = "auto", min_pair: bool = False,
                   neighbours: NeighbourList | None = None) -> tuple[SensingDetail, float]:
    """The per-step fast path behind :func:`sense_detailed` (no validation of ``p``).

    Parameters
    ----------
    p : (3, N) float64 array
        Poses [m, m, rad], already validated (finite, right shape).
    prep : PreparedSensor
        From :func:`prepare`, for the same N.
    obstacles : ObstacleSet, optional
    method : {"auto", "pairs", "kdtree"}
    min_pair : bool
        Also return the smallest distance between any two agents [m] (``inf`` below two agents),
        computed from the same neighbour search (the tree's pairs, or the all-pairs matrix) so
        that it costs almost nothing.  Distances are ``sqrt(dx**2 + dy**2)``, bit-identical to
        :func:`robotarium_agg.core.metrics.nearest_neighbour_distance` (cKDTree).
    neighbours : NeighbourList, optional
        With ``method="kdtree"`` (or ``"auto"`` above 150 agents): take the pairs from this
        list, kept across calls (radius ``>= max(d_c)``), instead of a new tree per call.
        Bit-identical results.

    Returns
    -------
    detail : SensingDetail
    min_pair : float
        NaN unless ``min_pair`` is True.
    """
    n = p.shape[1]
    if method not in ("auto", "pairs", "kdtree"):
        raise OptionError(f"method: expected one of 'auto', 'pairs', 'kdtree', got {method!r}")
    d_c, delta_c = prep.d_c, prep.delta_c
    xy, alpha = p[:2], p[2]
    if method == "auto":
        method = "kdtree" if n > 150 else "pairs"
    if method == "pairs":
        a_idx, a_dist, a_bear, mp = _nearest_agent_pairs(xy, alpha, d_c, delta_c,
                                                         min_pair=min_pair)
    elif neighbours is not None:
        if neighbours.radius < prep.d_c_max:
            raise ValueRangeError(f"neighbours: expected a list of radius >= max(d_c) = "
                                  f"{prep.d_c_max} m, got {neighbours.radius} m")
        if (obstacles is None or len(obstacles) == 0) and n > 0 and (
                max(float(alpha.max()), -float(alpha.min())) <= _CROSS_ALPHA_MAX):
            return _sense_listed_signs(xy, alpha, prep, neighbours, min_pair)
        a_idx, a_dist, a_bear, mp = _nearest_agent_listed(xy, alpha, d_c, delta_c, neighbours,
                                                          min_pair=min_pair)
    else:
        a_idx, a_dist, a_bear, mp = _nearest_agent_kdtree(xy, alpha, d_c, delta_c, prep.d_c_max,
                                                          min_pair=min_pair)
    vpts = vdist = None
    if obstacles is not None and len(obstacles) > 0 and n > 0:
        vpts, vdist = obstacles.virtual_agents(xy, alpha)                # (2,N,M), (N,M)
    (sgn_td, in_fov, sgn_d, inside, a_idx, o_idx, a_dist, a_bear, theta, R,
     obst_dist) = sign_kernel(xy, alpha, d_c, delta_c, prep.R_th, prep.target, a_idx, a_dist,
                              a_bear, vpts, vdist)
    meas = SignMeasurements._trusted(sgn_td, in_fov, sgn_d, inside)
    detail = SensingDetail(measurements=meas, nearest=a_idx, nearest_obstacle=o_idx,
                           distance=np.where(in_fov, a_dist, np.nan),
                           bearing=np.where(in_fov, a_bear, np.nan), theta=theta, R=R,
                           obstacle_distance=obst_dist)
    return detail, mp


#: Relative band of the sign tests through cross products (:func:`_sense_listed_signs`): a
#: sine within it of 0 (or a squared radius within it of R_th^2) is decided by the reference's
#: own formula; far above the ~1e-15 rounding of either side.
_CROSS_BAND = 1e-9
#: An absolute floor of that band [m], so that subnormal offsets are decided exactly too.
_CROSS_FLOOR = 1e-300
#: Largest |heading| [rad] for the cross-product signs: the reference rounds ``alpha - theta``
#: to ~ulp(|alpha|) (1.8e-12 rad at 1e4 rad), which must stay far inside the band.
_CROSS_ALPHA_MAX = 1e4


class _LazyDetail(SensingDetail):
    """A :class:`SensingDetail` whose ``bearing``, ``theta`` and ``R`` are computed on first
    read, from the operands the sensing kept (``_operands``: bit for bit the eager record's
    values).  The controller never reads them; a log or a metric that does pays for them
    then."""

    def __getattr__(self, name: str) -> Any:
        ops = self.__dict__.get("_operands")
        if ops is None or name not in ("bearing", "theta", "R"):
            raise AttributeError(name)
        n, s, ex, ey, ed, alpha_s, rel = ops
        if name == "bearing":
            value = np.full(n, np.nan)
            value[s] = _chosen_bearing(ex, ey, ed, alpha_s)
        elif name == "theta":
            value = np.arctan2(rel[1], rel[0])
        else:
            value = np.hypot(rel[0], rel[1])
        self.__dict__[name] = value
        return value


def with_measurements(detail: SensingDetail, meas: SignMeasurements) -> SensingDetail:
    """``detail`` with its ``measurements`` replaced by ``meas`` (e.g. after a fault model).

    A lazy record stays lazy: its ``bearing``, ``theta`` and ``R`` are not computed by the copy
    (``dataclasses.replace`` would read, and so compute, every field).
    """
    if isinstance(detail, _LazyDetail):
        new = object.__new__(_LazyDetail)
        new.__dict__.update(detail.__dict__)
        new.__dict__["measurements"] = meas
        return new
    from dataclasses import replace
    return replace(detail, measurements=meas)


def _radius_bounds(prep: PreparedSensor, neighbours: NeighbourList) -> tuple[FloatArray,
                                                                            FloatArray]:
    """``(R_th (1 - band))^2`` and ``(R_th (1 + band))^2`` [m^2] per agent, kept on
    ``neighbours`` for this model (-1 and inf where R_th is too small for squares)."""
    c = neighbours.radius_cache
    if c is not None and c[0] is prep.R_th:
        return c[1], c[2]
    r = prep.R_th
    ok = r >= 1e-100
    lo2 = np.where(ok, (r * (1 - _CROSS_BAND)) ** 2, -1.0)
    hi2 = np.where(ok, (r * (1 + _CROSS_BAND)) ** 2, np.inf)
    if not r.flags.writeable:
        neighbours.radius_cache = (r, lo2, hi2)
    return lo2, hi2


def _sense_listed_signs(xy: FloatArray, alpha: FloatArray, prep: PreparedSensor,
                        neighbours: NeighbourList, min_pair: bool) -> tuple[SensingDetail, float]:
    """:func:`sense_prepared` with a neighbour list and no obstacles, the signs through cross
    products: the same record bit for bit, with ``bearing``, ``theta`` and ``R`` computed only
    when read (:class:`_LazyDetail`).

    With ``h = (cos alpha, sin alpha)``, the offset ``e`` of the chosen neighbour at distance
    ``d`` and ``r`` the offset from the target:

    * ``sgn(delta)``: ``sin(delta) d = h x e = cos(alpha) e_y - sin(alpha) e_x``;
    * ``sgn(theta_dot)`` = ``sgn(sin(alpha - theta))``, and ``sin(alpha - theta) |r| =
      r_x sin(alpha) - r_y cos(alpha)``;
    * ``R <= R_th`` from ``r_x^2 + r_y^2`` against ``R_th^2 (1 -/+ band)^2``.

    Each is decided this way only outside a relative band of :data:`_CROSS_BAND` around the
    tie (a sine of 0, i.e. a bearing of 0 or pi, or a radius of R_th), far above the
    ~1e-15 rounding of either computation; inside it, by the reference's formula (``atan2``,
    the wrap, ``sin``, ``hypot``) on those agents.  So every sign and bit is the reference's.
    The ``cos(alpha)`` and ``sin(alpha)`` serve the cone test too.
    """
    n = xy.shape[1]
    ca, sa = np.cos(alpha), np.sin(alpha)
    idx, dist, s, ex, ey, ed, mp = _listed_choice(xy, alpha, prep.d_c, prep.delta_c, neighbours,
                                                  min_pair=min_pair, cos_sin=(ca, sa))
    in_fov = np.isfinite(dist)
    sgn_d = np.zeros(n, dtype=np.int8)
    alpha_s = alpha[s]
    if len(s):
        cr = ca[s] * ey - sa[s] * ex                      # d sin(delta)
        pos = cr > 0
        unsure = _where(np.abs(cr) <= _CROSS_BAND * ed + _CROSS_FLOOR)
        if len(unsure):
            pos[unsure] = _chosen_bearing(ex[unsure], ey[unsure], ed[unsure],
                                          alpha_s[unsure]) >= 0
        sgn_d[s] = _SGN_PM.take(pos.view(np.uint8))
    rel = xy - prep.target[:, None]
    rx, ry = rel[0], rel[1]
    ct = rx * sa - ry * ca                                # |r| sin(alpha - theta)
    pos_t = ct >= 0
    unsure = _where(np.abs(ct) <= _CROSS_BAND * (np.abs(rx) + np.abs(ry))
                            + _CROSS_FLOOR)
    if len(unsure):
        pos_t[unsure] = np.sin(alpha[unsure] - np.arctan2(ry[unsure], rx[unsure])) >= 0
    sgn_td = _SGN_PM.take(pos_t.view(np.uint8))
    lo2, hi2 = _radius_bounds(prep, neighbours)
    r2 = rx * rx + ry * ry
    inside = r2 <= lo2
    unsure = _where((r2 > lo2) & (r2 <= hi2))
    if len(unsure):
        inside[unsure] = np.hypot(rx[unsure], ry[unsure]) <= prep.R_th[unsure]
    meas = SignMeasurements._trusted(sgn_td, in_fov, sgn_d, inside)
    detail = object.__new__(_LazyDetail)
    detail.__dict__.update(measurements=meas, nearest=idx,
                           nearest_obstacle=np.full(n, -1, dtype=np.int64),
                           distance=np.where(in_fov, dist, np.nan),
                           obstacle_distance=np.full(n, np.inf),
                           _operands=(n, s, ex, ey, ed, alpha_s, rel))
    return detail, mp


def sign_kernel(xy: FloatArray, alpha: FloatArray, d_c: FloatArray, delta_c: FloatArray,
                r_th: FloatArray, target: FloatArray, a_idx: NDArray[np.int64],
                a_dist: FloatArray, a_bear: FloatArray, vpts: FloatArray | None,
                vdist: FloatArray | None) -> tuple[Any, ...]:
    """The four sign measurements from the closest agent in each cone and the virtual agents.

    ``xy`` (2, N) [m], ``alpha`` (N,) [rad]; ``d_c``, ``delta_c``, ``r_th`` (N,) [m, rad, m];
    ``target`` (2,) [m]; ``a_idx``, ``a_dist``, ``a_bear`` the closest agent in each cone
    (index or -1, distance [m] or inf, bearing [rad]); ``vpts`` (2, N, M), ``vdist`` (N, M)
    the virtual agents (None without obstacles). A virtual agent closer than the agent wins
    (ties go to the agent). Returns ``(sgn_theta_dot, in_fov, sgn_delta, inside_target,
    nearest, nearest_obstacle, distance, bearing, theta, R, obstacle_distance)``.
    """
    n = xy.shape[1]
    rel = xy - target[:, None]
    R = np.hypot(rel[0], rel[1])
    theta = np.arctan2(rel[1], rel[0])  # atan2(0, 0) = 0: an agent at O has theta = 0
    sgn_td = sgn(np.sin(alpha - theta))
    inside = R <= r_th
    o_idx = np.full(n, -1, dtype=np.int64)
    obst_dist = np.full(n, np.inf)
    if vpts is not None and vdist is not None:
        pts, od = vpts, vdist
        obst_dist = od.min(axis=1)
        ob = _wrap(np.arctan2(pts[1] - xy[1][:, None], pts[0] - xy[0][:, None]) - alpha[:, None])
        # coincident, or dead ahead up to rounding (an agent at a circle's centre): bearing 0
        ob = np.where((od == 0) | (np.abs(ob) <= _EDGE_TOL), 0.0, ob)
        ok = (od <= d_c[:, None]) & (np.abs(ob) <= delta_c[:, None] + _EDGE_TOL)
        odm = np.where(ok, od, np.inf)
        best = np.argmin(odm, axis=1)
        rows = np.arange(n)
        bd = odm[rows, best]
        closer = bd < a_dist  # ties go to the agent
        o_idx = np.where(closer, best, -1)
        a_idx = np.where(closer, -1, a_idx)
        a_bear = np.where(closer, ob[rows, best], a_bear)
        a_dist = np.where(closer, bd, a_dist)
    in_fov = np.isfinite(a_dist)
    sgn_d = np.where(in_fov, sgn(a_bear), 0).astype(np.int8)  # a_bear is NaN only off in_fov
    return (sgn_td, in_fov, sgn_d, inside, a_idx, o_idx, a_dist, a_bear, theta, R, obst_dist)


def edge_signs(poses: FloatArray, d_c: FloatArray, delta_c: FloatArray, r_th: FloatArray,
               target: FloatArray, seg_a: FloatArray, seg_b: FloatArray,
               seg_owner: NDArray[np.int64], m: int) -> tuple[Any, ...]:
    """:func:`sense` for polyline obstacles given as edge arrays, all pairs, plain arrays.

    ``poses`` (3, N) [m, m, rad]; ``d_c``, ``delta_c``, ``r_th`` (N,); ``target`` (2,);
    the edges as :meth:`~robotarium_agg.core.obstacles.ObstacleSet.edge_arrays` gives them,
    ``m`` obstacles. Returns ``(sgn_theta_dot, in_fov, sgn_delta, inside_target)``, the
    arrays of :class:`SignMeasurements` (what a submission file uses, without validation).
    """
    xy, alpha = poses[:2], poses[2]
    a_idx, a_dist, a_bear, _ = _nearest_agent_pairs(xy, alpha, d_c, delta_c)
    vpts = vdist = None
    if m > 0 and xy.shape[1] > 0:
        vpts, vdist = edge_virtual_agents(xy, seg_a, seg_b, seg_owner, m)
    return sign_kernel(xy, alpha, d_c, delta_c, r_th, target, a_idx, a_dist, a_bear, vpts,
                       vdist)[:4]


def sense_active(p: FloatArray, prep: PreparedSensor, active: NDArray[np.bool_],
                 obstacles: ObstacleSet | None = None, *, method: str = "auto",
                 min_pair: bool = False) -> tuple[SensingDetail, float]:
    """:func:`sense_prepared` for a world from which some agents have been removed.

    Agents with ``active[i] == False`` are not in the world: nobody sees them, and they measure
    nothing (``in_fov`` False, ``sgn_delta`` 0, ``inside_target`` True, distances NaN).  Indices in
    ``nearest`` refer to the full swarm.
    """
    idx = np.flatnonzero(active)
    n = p.shape[1]
    if len(idx) == n:
        return sense_prepared(p, prep, obstacles, method=method, min_pair=min_pair)
    sub = PreparedSensor(n=len(idx), d_c=prep.d_c[idx], delta_c=prep.delta_c[idx],
                         R_th=prep.R_th[idx], target=prep.target,
                         d_c_max=float(prep.d_c[idx].max()) if len(idx) else 0.0)
    d, mp = sense_prepared(np.ascontiguousarray(p[:, idx]), sub, obstacles, method=method,
                           min_pair=min_pair)
    m = d.measurements

    def full(values: NDArray, fill: object) -> NDArray:  # type: ignore[type-arg]
        out = np.full(n, fill, dtype=values.dtype)
        out[idx] = values
        return out

    nearest = full(np.where(d.nearest >= 0, idx[np.maximum(d.nearest, 0)], -1), -1)
    rel = p[:2] - prep.target[:, None]
    meas = SignMeasurements._trusted(full(m.sgn_theta_dot, 1), full(m.in_fov, False),
                                     full(m.sgn_delta, 0), full(m.inside_target, True))
    detail = SensingDetail(measurements=meas, nearest=nearest,
                           nearest_obstacle=full(d.nearest_obstacle, -1),
                           distance=full(d.distance, np.nan), bearing=full(d.bearing, np.nan),
                           theta=np.arctan2(rel[1], rel[0]), R=np.hypot(rel[0], rel[1]),
                           obstacle_distance=full(d.obstacle_distance, np.inf))
    return detail, mp


def _per_agent(value: float | FloatArray, n: int, name: str) -> FloatArray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        positive(float(arr), name)
        return np.full(n, float(arr))
    arr = as_float_array(arr, name, shape=(n,))
    if np.any(arr <= 0):
        raise ValueRangeError(f"{name}: expected values > 0, got min {arr.min()}")
    return arr.copy()


#: Largest all-pairs block (rows x N entries) that ``_nearest_agent_pairs`` builds at once.
PAIRS_BLOCK_ENTRIES = 1 << 22

_NearestResult = tuple[NDArray[np.int64], FloatArray, FloatArray, float]


def _nearest_agent_pairs(xy: FloatArray, alpha: FloatArray, d_c: FloatArray,
                         delta_c: FloatArray, *, min_pair: bool = False) -> _NearestResult:
    """Closest agent inside each cone, all pairs: (index or -1, distance or inf, bearing, min pair).

    Rows are processed in blocks of at most :data:`PAIRS_BLOCK_ENTRIES` entries, so memory stays
    bounded at any N; the result does not depend on the block size (each row is independent).
    """
    n = xy.shape[1]
    mp = math.inf if min_pair else math.nan
    if n == 0:
        return np.zeros(0, np.int64), np.zeros(0), np.zeros(0), mp
    idx = np.empty(n, dtype=np.int64)
    best = np.empty(n)
    bear = np.empty(n)
    rows_per_block = max(1, PAIRS_BLOCK_ENTRIES // n)
    for r0 in range(0, n, rows_per_block):
        r1 = min(n, r0 + rows_per_block)
        rr = np.arange(r1 - r0)
        dx = xy[0][None, :] - xy[0][r0:r1, None]        # dx[i, j] = x_j - x_i
        dy = xy[1][None, :] - xy[1][r0:r1, None]
        d = np.sqrt(dx * dx + dy * dy)
        bearing = _wrap(np.arctan2(dy, dx) - alpha[r0:r1, None])
        bearing = np.where(d == 0, 0.0, bearing)
        ok = (d <= d_c[r0:r1, None]) & (np.abs(bearing) <= delta_c[r0:r1, None] + _EDGE_TOL)
        ok[rr, rr + r0] = False
        if min_pair and n > 1:
            d[rr, rr + r0] = np.inf
            mp = min(mp, float(d.min()))
        dm = np.where(ok, d, np.inf)
        j = np.argmin(dm, axis=1)  # first minimum: ties go to the lowest index
        b = dm[rr, j]
        found = np.isfinite(b)
        idx[r0:r1] = np.where(found, j, -1)
        best[r0:r1] = b
        bear[r0:r1] = np.where(found, bearing[rr, j], np.nan)
    return idx, best, bear, mp


def _nearest_agent_kdtree(xy: FloatArray, alpha: FloatArray, d_c: FloatArray,
                          delta_c: FloatArray, d_c_max: float | None = None, *,
                          min_pair: bool = False) -> _NearestResult:
    """Same as :func:`_nearest_agent_pairs` with a cKDTree over pairs within ``max(d_c)``.

    One tree per call serves both the cone search and (``min_pair``) the smallest pair distance.
    """
    from scipy.spatial import cKDTree

    n = xy.shape[1]
    idx = np.full(n, -1, dtype=np.int64)
    dist = np.full(n, np.inf)
    bear = np.full(n, np.nan)
    mp = math.nan
    if n < 2:
        return idx, dist, bear, (math.inf if min_pair else mp)
    pts = np.ascontiguousarray(xy.T)
    tree = cKDTree(pts, balanced_tree=False, compact_nodes=False)
    r = float(d_c.max()) if d_c_max is None else d_c_max
    # a hair wider than d_c so the tree never drops a pair our own distance keeps
    pairs = tree.query_pairs(r * (1 + 1e-9) + 1e-12, output_type="ndarray")
    if min_pair and len(pairs) == 0:
        mp = float(tree.query(pts, k=2)[0][:, 1].min())
    if len(pairs) == 0:
        return idx, dist, bear, mp
    i, j = pairs[:, 0], pairs[:, 1]
    dx1 = xy[0, j] - xy[0, i]
    dy1 = xy[1, j] - xy[1, i]
    d1 = np.sqrt(dx1 * dx1 + dy1 * dy1)
    if min_pair:
        mp = float(d1.min())  # every pair farther than r is farther than all of these
    src = np.concatenate([i, j])
    dst = np.concatenate([j, i])
    d = np.concatenate([d1, d1])
    # the reverse differences are computed, not negated: x - x is +0.0 both ways, and
    # atan2(+0.0, -1) = pi but atan2(-0.0, -1) = -pi
    dx = np.concatenate([dx1, xy[0, i] - xy[0, j]])
    dy = np.concatenate([dy1, xy[1, i] - xy[1, j]])
    b = _wrap(np.arctan2(dy, dx) - alpha[src])
    b = np.where(d == 0, 0.0, b)
    ok = (d <= d_c[src]) & (np.abs(b) <= delta_c[src] + _EDGE_TOL)
    _closest_per_source(src[ok], dst[ok], d[ok], b[ok], idx, dist, bear)
    return idx, dist, bear, mp


def _closest_per_source(src: NDArray[np.int64], dst: NDArray[np.int64], d: FloatArray,
                        b: FloatArray, idx: NDArray[np.int64], dist: FloatArray,
                        bear: FloatArray) -> None:
    """Per source agent, the directed pair of smallest distance, ties to the lowest ``dst``.

    O(P), no sort; fills ``idx``, ``dist`` and ``bear`` (initialised to -1, inf, NaN) in place.
    """
    sel = _closest(src, dst, d, dist, len(idx))
    s = src[sel]
    idx[s], bear[s] = dst[sel], b[sel]


def _closest(src: NDArray[np.int64], dst: NDArray[np.int64], d: FloatArray, dist: FloatArray,
             n: int) -> NDArray[np.bool_]:
    """Mask of the directed pairs that are their source's closest (ties: lowest ``dst``).

    ``dist`` (N,), initialised to inf, receives each source's smallest distance in place.
    """
    if len(src) == 0:
        return np.zeros(0, dtype=bool)
    np.minimum.at(dist, src, d)
    cand = d == dist[src]
    lowest = np.full(n, n, dtype=np.int64)
    np.minimum.at(lowest, src[cand], dst[cand])
    return cand & (dst == lowest[src])


def _listed_constants(d_c: FloatArray, delta_c: FloatArray,
                      neighbours: NeighbourList) -> tuple[Any, ...]:
    """``max(d_c)`` [m], whether ``d_c`` is uniform, and the cone's bounds on ``cos(delta)``,
    ``cos(delta_c + tol) + band`` and ``cos(delta_c + tol) - band`` (floats if ``delta_c`` is
    uniform, else (N,) arrays): computed once per model and kept on ``neighbours`` while the
    model's arrays are read-only (a :class:`PreparedSensor`'s are), the same values as
    computing them per call."""
    c = neighbours.model_cache
    if c is not None and c[0] is d_c and c[1] is delta_c:
        return c[2:]
    d_c_max = float(d_c.max())
    cos_edge = np.cos(delta_c + _EDGE_TOL)
    lo: float | FloatArray = cos_edge + _COS_BAND
    hi: float | FloatArray = cos_edge - _COS_BAND
    if len(delta_c) and bool(delta_c.min() == delta_c.max()):
        lo, hi = float(cos_edge[0] + _COS_BAND), float(cos_edge[0] - _COS_BAND)
    out = (d_c_max, bool(d_c.min() == d_c_max), lo, hi)
    if not (d_c.flags.writeable or delta_c.flags.writeable):
        neighbours.model_cache = (d_c, delta_c, *out)
    return out


def _nearest_agent_listed(xy: FloatArray, alpha: FloatArray, d_c: FloatArray,
                          delta_c: FloatArray, neighbours: NeighbourList, *,
                          min_pair: bool = False) -> _NearestResult:
    """:func:`_nearest_agent_kdtree` from a :class:`~robotarium_agg.core.neighbours.NeighbourList`.

    Bit-identical results: the same distances ``sqrt(dx**2 + dy**2)`` (``dx = x_j - x_i``,
    ``i < j``) and bearings, element by element, on a superset of the same pairs (listed pairs
    beyond ``d_c`` fail the distance test). Bearings are computed only for the neighbour each
    agent chose (:func:`_listed_choice`), and the list is reused across steps (no tree per step).
    """
    n = xy.shape[1]
    idx, dist, s_sel, ex, ey, ed, mp = _listed_choice(xy, alpha, d_c, delta_c, neighbours,
                                                       min_pair=min_pair)
    bear = np.full(n, np.nan)
    bear[s_sel] = _chosen_bearing(ex, ey, ed, alpha[s_sel])
    return idx, dist, bear, mp


def _chosen_bearing(ex: FloatArray, ey: FloatArray, ed: FloatArray,
                    alpha: FloatArray) -> FloatArray:
    """The reference's bearing [rad] of offsets ``(ex, ey)`` at distances ``ed`` [m] seen from
    headings ``alpha`` [rad]: ``wrap(atan2(ey, ex) - alpha)``, 0 for a coincident agent."""
    return np.where(ed == 0, 0.0, _wrap(np.arctan2(ey, ex) - alpha))


_ListedChoice = tuple[NDArray[np.int64], FloatArray, NDArray[np.int64], FloatArray, FloatArray,
                      FloatArray, float]


def _listed_choice(xy: FloatArray, alpha: FloatArray, d_c: FloatArray, delta_c: FloatArray,
                   neighbours: NeighbourList, *, min_pair: bool = False,
                   cos_sin: tuple[FloatArray, FloatArray] | None = None) -> _ListedChoice:
    """The closest agent in each cone from the neighbour list, before any bearing is computed.

    Returns ``(idx, dist, s, ex, ey, ed, min_pair)``: ``idx`` (N,) the chosen agent or -1 and
    ``dist`` (N,) its distance [m] or inf, as :func:`_nearest_agent_kdtree`; ``s`` the agents
    that chose one and ``ex``, ``ey``, ``ed`` the offset [m] of the chosen from each and its
    distance [m] (the reference's operands, bit for bit).  ``cos_sin``: ``cos(alpha)`` and
    ``sin(alpha)`` if the caller has them (any accurate values: the cone test has a band).
    """
    n = xy.shape[1]
    idx = np.full(n, -1, dtype=np.int64)
    dist = np.full(n, np.inf)
    none = np.zeros(0, dtype=np.int64)
    empty = np.zeros(0)
    if n < 2:
        return idx, dist, none, empty, empty, empty, (math.inf if min_pair else math.nan)
    # the pairs as positions (p, q) in the list's cell order: the same operands as
    # x[j] - x[i] (i, j = order[p], order[q], i < j), gathered with far fewer cache misses
    order, p, q, bound = neighbours.sorted_pairs(xy)
    xs, ys = xy[0].take(order), xy[1].take(order)
    d_c_max, uniform, lo, hi = _listed_constants(d_c, delta_c, neighbours)
    mp = math.nan
    d1 = dx1 = dy1 = np.zeros(0)
    if len(p):
        dx1 = xs.take(q)
        dx1 -= xs.take(p)
        dy1 = ys.take(q)
        dy1 -= ys.take(p)
        d1 = np.sqrt(dx1 * dx1 + dy1 * dy1)
        if min_pair:
            mp = float(d1.min())
    if min_pair and not (len(p) and mp <= bound):
        # the closest pair may be unlisted: as the reference kernel, ask a tree
        from scipy.spatial import cKDTree

        pts = np.ascontiguousarray(xy.T)
        mp = float(cKDTree(pts, balanced_tree=False,
                           compact_nodes=False).query(pts, k=2)[0][:, 1].min())
    # pairs within the largest range first, then each direction within its source's range
    near = _where(d1 <= d_c_max)
    if not len(near):
        return idx, dist, none, empty, empty, empty, mp
    p, q, d1, dx1, dy1 = p[near], q[near], d1[near], dx1[near], dy1[near]
    ca, sa = (np.cos(alpha), np.sin(alpha)) if cos_sin is None else cos_sin
    cas, sas = ca.take(order), sa.take(order)
    if not uniform:
        d_cs = d_c.take(order)
    if not isinstance(lo, float):
        lo, hi = lo.take(order), hi.take(order)
    # each direction's candidates as (source, distance, entry): entry e < m is near pair e
    # seen from p (offset x_q - x_p), e >= m pair e - m seen from q (offset 0.0 - that,
    # the reverse difference x_p - x_q bit for bit, signed zero included: x - x is +0.0 both
    # ways, and atan2(+0.0, -1) = pi but atan2(-0.0, -1) = -pi)
    m = len(p)
    parts = []
    for src, sign, offset in ((p, 1.0, 0), (q, -1.0, m)):
        ent = None
        dd = d1
        if not uniform:
            ent = _where(d1 <= d_cs.take(src))
            src, dd = src[ent], d1[ent]
        ddx, ddy = (dx1, dy1) if ent is None else (dx1[ent], dy1[ent])
        # cone test |delta| <= delta_c + tol through cos(delta) d = e . heading against
        # (cos(delta_c + tol) +/- band) d, decided by the reference's exact bearing only
        # within _COS_BAND of the edge (where the rounding of either could matter), so the
        # decision is the reference's; d = 0 (a coincident agent, bearing 0) is inside.
        # sign * (e . h) is the reversed offset's dot product exactly (a negation)
        c = ddx * cas.take(src)
        c += ddy * sas.take(src)
        if sign < 0:
            np.negative(c, out=c)
        if isinstance(lo, float):
            inside = c >= lo * dd
            unsure = _where(c > hi * dd)
        else:
            inside = c >= lo.take(src) * dd
            unsure = _where(c > hi.take(src) * dd)
        unsure = unsure[~inside[unsure]]
        if len(unsure):
            su = order[src[unsure]]
            if sign < 0:
                bu = _wrap(np.arctan2(0.0 - ddy[unsure], 0.0 - ddx[unsure]) - alpha[su])
            else:
                bu = _wrap(np.arctan2(ddy[unsure], ddx[unsure]) - alpha[su])
            inside[unsure] = np.abs(bu) <= delta_c[su] + _EDGE_TOL
        ok = _where(inside)
        e = ok if ent is None else ent[ok]
        parts.append((src[ok], dd[ok], e + offset if offset else e))
    src, dd, ent = (np.concatenate([p0, p1]) for p0, p1 in zip(*parts, strict=True))
    sel = _closest_entries(src, dd, ent, n, order, p, q, m)
    e = ent[sel]
    rev = e >= m
    k = np.where(rev, e - m, e)
    ex, ey = dx1[k], dy1[k]
    if np.count_nonzero(rev):
        ex[rev] = 0.0 - ex[rev]
        ey[rev] = 0.0 - ey[rev]
    s_sel = order[src[sel]]
    idx[s_sel] = order[np.where(rev, p[k], q[k])]
    ed = dd[sel]
    dist[s_sel] = ed
    return idx, dist, s_sel, ex, ey, ed, mp


def _closest_entries(src: NDArray[np.int64], d: FloatArray, ent: NDArray[np.int64], n: int,
                     order: NDArray[np.int64], p: NDArray[np.int64], q: NDArray[np.int64],
                     m: int) -> NDArray[np.int64]:
    """:func:`_closest` for :func:`_listed_choice`'s entries (sources as positions in
    ``order``, entry ``e`` the near pair ``e`` seen from ``p`` or, ``e >= m``, pair ``e - m``
    seen from ``q``): the entries that are their source's closest, ties to the lowest agent
    index (indices into ``src``)."""
    if len(src) == 0:
        return np.zeros(0, dtype=np.int64)
    best = np.full(n, np.inf)
    np.minimum.at(best, src, d)
    cand = _where(d == best.take(src))
    cs, ce = src[cand], ent[cand]
    crev = ce >= m
    cd = order.take(np.where(crev, p.take(ce - m, mode="clip"), q.take(ce, mode="clip")))
    lowest = np.full(n, n, dtype=np.int64)
    np.minimum.at(lowest, cs, cd)
    return cand[cd == lowest.take(cs)]
