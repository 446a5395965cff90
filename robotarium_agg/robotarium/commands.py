"""Command pipeline: unicycle commands -> wheel-feasible commands -> (optional) barrier safety net.

:class:`CommandPipeline` composes the two for :class:`~robotarium_agg.core.runner.SignOnlyPolicy`
(``pipeline=``): the controller's commands go in, what the Robotarium may receive comes out.

Everything here except :class:`BarrierSafetyNet` is pure numpy and knows nothing about ``rps``.

Differential-drive wheel map (both rps versions; ``robotarium-facts.md`` §3.1)::

    wheel_L = (2 v - l w) / (2 r)        v = r (wheel_L + wheel_R) / 2
    wheel_R = (2 v + l w) / (2 r)        w = r (wheel_R - wheel_L) / l

with ``v`` the linear speed (m/s), ``w`` the turn rate (rad/s, positive = counter-clockwise),
``r`` the wheel radius (m), ``l`` the base length (axle, m) and wheel speeds in rad/s.
The largest wheel speed magnitude is ``max(|wheel_L|, |wheel_R|) = (2|v| + l|w|) / (2r)``.

The simulator (rps v2) and the robots clip each wheel to +/-12.5 rad/s *independently*, which
bends the arc: (v, w) = (0.2, 3.0) becomes (0.1175, 1.5) with l = 0.11 (facts §3.1).
:func:`saturate_wheels` instead scales (v, w) of each robot by one factor, which keeps the arc,
never raises |v| and never flips the sign of w.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..core.errors import OptionError, ShapeError
from ..core.validate import FloatArray, as_float_array, positive
from .platform import ARENA

__all__ = [
    "BarrierSafetyNet",
    "CommandPipeline",
    "PipelineRecord",
    "SafetyNetStats",
    "saturate_commands",
    "saturate_wheels",
    "scale_to_wheels",
    "unicycle_from_wheels",
    "wheel_speeds",
]

# Relative safety margin so that wheel speeds recomputed from the scaled commands (in any
# floating-point operation order, e.g. rps's own ``_uni_to_diff``) stay <= the limit.
_MARGIN = 1e-12


def _as_pair(a: Any, b: Any, name_a: str, name_b: str) -> tuple[FloatArray, FloatArray]:
    """Validate two equally shaped finite float arrays of ndim 0 or 1."""
    a_arr = np.asarray(a)
    shape: tuple[int | None, ...] = (None,) if a_arr.ndim == 1 else ()
    if a_arr.ndim > 1:
        raise ShapeError(f"{name_a}: expected a scalar or a 1-D array (N,), got shape {a_arr.shape}")
    a_f = as_float_array(a, name_a, shape=shape)
    b_f = as_float_array(b, name_b, shape=shape)
    if a_f.shape != b_f.shape:
        raise ShapeError(f"{name_b}: expected the shape of {name_a} {a_f.shape}, got {b_f.shape}")
    return a_f, b_f


def wheel_speeds(v: Any, w: Any, *, wheel_radius: float,
                 base_length: float) -> tuple[FloatArray, FloatArray]:
    """Left and right wheel speeds of unicycle commands.

    Parameters
    ----------
    v : float or array_like, shape (N,)
        Linear speeds, m/s.
    w : float or array_like, shape (N,)
        Turn rates, rad/s (positive = counter-clockwise).
    wheel_radius : float
        Wheel radius r, m (0.016 on the Robotarium).
    base_length : float
        Distance between the wheels l, m (0.105 in rps v1, 0.11 in rps v2).

    Returns
    -------
    wheel_left, wheel_right : ndarray, shape like ``v``
        ``(2 v -/+ l w) / (2 r)``, rad/s.
    """
    v_a, w_a = _as_pair(v, w, "v", "w")
    r = positive(wheel_radius, "wheel_radius")
    l_ = positive(base_length, "base_length")
    return (2.0 * v_a - l_ * w_a) / (2.0 * r), (2.0 * v_a + l_ * w_a) / (2.0 * r)


def unicycle_from_wheels(wheel_left: Any, wheel_right: Any, *, wheel_radius: float,
                         base_length: float) -> tuple[FloatArray, FloatArray]:
    """Inverse of :func:`wheel_speeds`.

    Parameters
    ----------
    wheel_left, wheel_right : float or array_like, shape (N,)
        Wheel speeds, rad/s.
    wheel_radius : float
        Wheel radius r, m.
    base_length : float
        Distance between the wheels l, m.

    Returns
    -------
    v, w : ndarray, shape like ``wheel_left``
        ``v = r (wL + wR) / 2`` in m/s and ``w = r (wR - wL) / l`` in rad/s.
    """
    wl, wr = _as_pair(wheel_left, wheel_right, "wheel_left", "wheel_right")
    r = positive(wheel_radius, "wheel_radius")
    l_ = positive(base_length, "base_length")
    return r * (wl + wr) / 2.0, r * (wr - wl) / l_


def _peak_wheel(v: FloatArray, w: FloatArray, r: float, l_: float) -> FloatArray:
    return np.maximum(np.abs(2.0 * v - l_ * w), np.abs(2.0 * v + l_ * w)) / (2.0 * r)


def saturate_wheels(v: Any, w: Any, *, wheel_radius: float, base_length: float,
                    max_wheel_speed: float,
                    max_linear_speed: float | None = None) -> tuple[FloatArray, FloatArray]:
    """Scale each robot's (v, w) by one factor in (0, 1] so that it is wheel-feasible.

    For every robot the factor is ``s = min(1, max_wheel_speed / peak, max_linear_speed / |v|)``
    with ``peak = max(|wheel_L|, |wheel_R|)`` and ``wheel_{L,R} = (2 v -/+ l w) / (2 r)``.
    Scaling both components by the same ``s`` keeps the arc (the ratio w/v, i.e. the turning
    radius), never raises |v| or |w|, and never flips the sign of w (or of v). Commands that
    are already feasible are returned unchanged.

    Parameters
    ----------
    v : float or array_like, shape (N,)
        Linear speeds, m/s.
    w : float or array_like, shape (N,)
        Turn rates, rad/s.
    wheel_radius : float
        Wheel radius r, m (0.016 on the Robotarium).
    base_length : float
        Distance between the wheels l, m (0.105 in rps v1, 0.11 in rps v2; use the version's).
    max_wheel_speed : float
        Wheel speed limit, rad/s (12.5 on the Robotarium).
    max_linear_speed : float, optional
        Linear speed limit, m/s. Default ``max_wheel_speed * wheel_radius`` (0.2 on the
        Robotarium), which the wheel limit already implies.

    Returns
    -------
    v, w : ndarray, shape like ``v``
        Scaled commands in m/s and rad/s with ``max(|wheel_L|, |wheel_R|) <= max_wheel_speed``
        and ``|v| <= max_linear_speed``.

    Raises
    ------
    ShapeError
        ``v`` and ``w`` are not equally shaped scalars or 1-D arrays.
    ValueRangeError
        NaN/inf commands or non-positive limits.

    Examples
    --------
    The v2 example of the facts file: with l = 0.11 the right wheel of (0.2, 3.0) would turn at
    22.8 rad/s; scaling by 12.5/22.8 gives (0.1096, 1.644), the same arc (w/v = 15 rad/m).

    >>> v, w = saturate_wheels(0.2, 3.0, wheel_radius=0.016, base_length=0.11,
    ...                        max_wheel_speed=12.5)
    >>> round(float(v), 4), round(float(w), 4)
    (0.1096, 1.6438)
    """
    v_a, w_a = _as_pair(v, w, "v", "w")
    r = positive(wheel_radius, "wheel_radius")
    l_ = positive(base_length, "base_length")
    wmax = positive(max_wheel_speed, "max_wheel_speed")
    vmax = wmax * r if max_linear_speed is None else positive(max_linear_speed, "max_linear_speed")

    return scale_to_wheels(v_a, w_a, r, l_, wmax, vmax)


def scale_to_wheels(v_a: FloatArray, w_a: FloatArray, r: float, l_: float, wmax: float,
                    vmax: float) -> tuple[FloatArray, FloatArray]:
    """:func:`saturate_wheels` on validated arrays: ``v`` [m/s], ``w`` [rad/s], wheel radius
    ``r`` and base length ``l_`` [m], wheel limit ``wmax`` [rad/s], speed limit ``vmax`` [m/s]."""
    peak = _peak_wheel(v_a, w_a, r, l_)
    speed = np.abs(v_a)
    scale = np.ones_like(v_a)
    over_w = peak > wmax
    over_v = speed > vmax
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = np.where(over_w, (wmax / np.where(over_w, peak, 1.0)) * (1.0 - _MARGIN), scale)
        scale = np.minimum(scale, np.where(over_v, (vmax / np.where(over_v, speed, 1.0))
                                           * (1.0 - _MARGIN), 1.0))
    v_out, w_out = v_a * scale, w_a * scale
    # Guard against rounding in the recomputed wheel speeds (a few ulp at most).
    for _ in range(4):
        bad = (_peak_wheel(v_out, w_out, r, l_) > wmax) | (np.abs(v_out) > vmax)
        if not np.any(bad):
            break
        shrink = np.where(bad, 1.0 - 4.0 * _MARGIN, 1.0)
        v_out, w_out = v_out * shrink, w_out * shrink
    return v_out, w_out


def saturate_commands(dxu: Any, *, wheel_radius: float, base_length: float,
                      max_wheel_speed: float, max_linear_speed: float | None = None) -> FloatArray:
    """:func:`saturate_wheels` on a (2, N) command array ``[v; w]`` (m/s; rad/s).

    Returns a new (2, N) float array; the input is not modified.
    """
    arr = as_float_array(dxu, "dxu", shape=(2, None))
    v, w = saturate_wheels(arr[0], arr[1], wheel_radius=wheel_radius, base_length=base_length,
                           max_wheel_speed=max_wheel_speed, max_linear_speed=max_linear_speed)
    return np.vstack([v, w])


def _largest_wheel_sum(two_r: float, wmax: float) -> float:
    """The largest float ``s`` with ``s / two_r <= wmax`` in float64 (``_peak_wheel``'s
    quotient [rad/s] of a wheel-speed sum ``s`` [m/s] by ``2 r`` [m])."""
    s = wmax * two_r
    while s / two_r > wmax:
        s = math.nextafter(s, -math.inf)
    while math.nextafter(s, math.inf) / two_r <= wmax:
        s = math.nextafter(s, math.inf)
    return s


@dataclass(frozen=True, eq=False)
class PipelineRecord:
    """What :class:`CommandPipeline` did in one step ((2, N) arrays [m/s; rad/s])."""

    saturated: FloatArray
    sent: FloatArray
    intervened: bool


class CommandPipeline:
    """Controller commands -> :func:`saturate_wheels` -> (optional) safety net.

    A :data:`~robotarium_agg.core.runner.CommandPipeline` callable:
    ``pipeline(nominal (2, N), poses (3, N)) -> (sent, PipelineRecord)``.

    Parameters
    ----------
    platform : Platform
        Wheel radius [m], base length [m], wheel limit [rad/s] and linear speed limit [m/s].
    safety_net : callable, optional
        ``f(commands (2,N), poses (3,N)) -> commands``, given copies (e.g.
        :class:`BarrierSafetyNet`).
    intervention_tol : float
        A step counts as an intervention when the safety net changes any command by more
        than this [m/s or rad/s].
    fast : bool
        Validate the platform's limits once, here, and, for a finite (2, N) float64 command
        that is already wheel-feasible (the usual case: :func:`scale_to_wheels` would return
        it unchanged, ``x * 1.0``), skip the scaling; anything else goes through
        :func:`saturate_wheels` as with ``fast=False`` (same results, same errors).

    Attributes
    ----------
    saturated_steps : int
        Steps where the saturation changed a command (by more than 1e-12).
    interventions : int
        Steps where the safety net intervened.
    """

    def __init__(self, platform: Any, safety_net: Callable[[FloatArray, FloatArray], FloatArray]
                 | None = None, *, intervention_tol: float = 1e-3, fast: bool = True) -> None:
        self.platform = platform
        self.safety_net = safety_net
        self.intervention_tol = positive(intervention_tol, "intervention_tol", allow_zero=True)
        self.saturated_steps = 0
        self.interventions = 0
        self.fast = bool(fast)
        if self.fast:  # saturate_wheels' checks of the limits, once
            r = positive(platform.wheel_radius, "wheel_radius")
            l_ = positive(platform.base_length, "base_length")
            wmax = positive(platform.max_wheel_speed, "max_wheel_speed")
            vmax = (wmax * r if platform.max_linear_speed is None
                    else positive(platform.max_linear_speed, "max_linear_speed"))
            self._factors = np.array([[2.0], [l_]])
            self._bounds = np.array([[2.0 * vmax], [_largest_wheel_sum(2.0 * r, wmax)]])
            self.fast = bool(np.isfinite(self._bounds).all())

    def _feasible(self, nominal: Any) -> bool:
        """``nominal`` is a finite (2, N) float64 array that :func:`scale_to_wheels` returns
        unchanged: no ``|v| > vmax`` and no :func:`_peak_wheel` above ``wmax``.

        ``_peak_wheel`` is ``max(|2v - lw|, |2v + lw|) / (2r)`` and the larger of the two
        magnitudes is the rounded ``|2v| + |lw|`` bit for bit, so ``peak > wmax`` is
        ``|2v| + |lw| > s*`` with ``s*`` the largest float whose quotient by ``2r`` rounds to
        at most ``wmax`` (division is monotonic); ``|v| > vmax`` is ``|2v| > 2 vmax``
        (exact doublings).
        """
        if (type(nominal) is not np.ndarray or nominal.dtype != np.float64
                or nominal.ndim != 2 or nominal.shape[0] != 2):
            return False
        a = np.multiply(nominal, self._factors)             # [2 v; l w]
        np.abs(a, out=a)
        np.add(a[0], a[1], out=a[1])                        # [|2 v|; |2 v| + |l w|]
        # "a <= bounds" everywhere: also False for an infinite or NaN command (the bounds
        # are finite), which the scaling must see
        return np.count_nonzero(np.less_equal(a, self._bounds)) == a.size

    def __call__(self, nominal: FloatArray, poses: FloatArray) -> tuple[FloatArray, PipelineRecord]:
        if self.fast and self._feasible(nominal):
            # scale_to_wheels' scale is 1.0 everywhere and its guard loop stops at once
            saturated = nominal.copy()
        else:
            p = self.platform
            v, w = saturate_wheels(nominal[0], nominal[1], wheel_radius=p.wheel_radius,
                                   base_length=p.base_length, max_wheel_speed=p.max_wheel_speed,
                                   max_linear_speed=p.max_linear_speed)
            saturated = np.stack([v, w])
            if np.any(np.abs(saturated - nominal) > 1e-12):
                self.saturated_steps += 1
        sent = saturated
        intervened = False
        if self.safety_net is not None:
            sent = np.asarray(self.safety_net(saturated.copy(), poses.copy()), dtype=float)
            intervened = bool(np.any(np.abs(sent - saturated) > self.intervention_tol))
            self.interventions += intervened
        return sent, PipelineRecord(saturated, sent, intervened)


# ----------------------------------------------------------------------------------------------
# Optional barrier-certificate safety net (the testbed's own cvxopt barrier, through rps_compat)
# ----------------------------------------------------------------------------------------------

@dataclass
class SafetyNetStats:
    """Counters of a :class:`BarrierSafetyNet` (one per instance).

    Attributes
    ----------
    calls : int
        Number of filtered steps.
    steps_changed : int
        Steps in which at least one robot's command changed by more than the tolerance.
    commands_changed : int
        Robot-commands (robot x step) that changed by more than the tolerance.
    qp_failures : int
        Steps in which the barrier reported a QP failure (rps v2 only; it then commands zero).
    max_change : float
        Largest change seen, as the speed of the projection point, m/s.
    """

    calls: int = 0
    steps_changed: int = 0
    commands_changed: int = 0
    qp_failures: int = 0
    max_change: float = 0.0


class BarrierSafetyNet:
    """The testbed's barrier certificate as an optional safety net behind the controller.

    One call maps the unicycle commands to single-integrator velocities of points
    ``projection_distance`` ahead of each robot (the testbed's uni->si mapping), applies the
    testbed's own single-integrator barrier certificate (cvxopt QP) to those points, maps back
    with the testbed's si->uni mapping (no turn-rate cap), re-saturates with
    :func:`saturate_wheels`, and counts every step where it changed a command. All rps access
    goes through :mod:`robotarium_agg.robotarium.rps_compat`, so the net works with rps v1 and v2. It is
    off by default everywhere else in the package.

    A robot's change is measured as the speed change of its projection point,
    ``sqrt(dv**2 + (d * dw)**2)`` in m/s (the si-space norm, one unit for v and w).

    Parameters
    ----------
    kind : {"si_with_boundary", "si"}
        Which testbed barrier to apply at the projection points.
    safety_radius : float
        Minimum distance between projection points, m. Default 0.18, the single-integrator
        radius used by v2's ``create_uni_barrier_certificate_with_boundary`` defaults
        (0.12 + 2 x 0.03). Check points of the verifier (0.025 m ahead) then stay >= 0.17 m
        apart, above the 0.135 m collision distance.
    barrier_gain : float
        Barrier gain gamma of ``dh/dt >= -gamma h^3``, 1/(m^4 s) (default 150, v2's).
    projection_distance : float
        Distance d of the projection point ahead of the axle centre, m (default 0.03, v2's).
    magnitude_limit : float, optional
        Speed limit handed to the barrier, m/s. ``None`` chooses the loosest value that does
        not cut wheel-feasible commands: 0.2 in v1 (a pre-scale of the input) and
        0.2 / cos(pi/8) in v2 (whose octagon has inradius ``magnitude_limit * cos(pi/8)``).
    boundary_points : array_like, shape (4,), optional
        ``(x_min, x_max, y_min, y_max)`` in m for ``kind="si_with_boundary"``; default the arena
        ``(-1.6, 1.6, -1, 1)``.
    tolerance : float
        A robot-command counts as changed when its change exceeds this, m/s (default 0.01).
        rps v2's loose solver tolerances (reltol 1e-2) alone move outputs by a few mm/s.
    wheel_radius, base_length, max_wheel_speed : float, optional
        Re-saturation limits (m, m, rad/s); default: the installed rps version's constants.
    barrier_fn : callable, optional
        ``f(dxi (2,N), points (2,N)) -> (2,N)`` used instead of the testbed barrier (testing).
    """

    def __init__(self, *, kind: str = "si_with_boundary", safety_radius: float = 0.18,
                 barrier_gain: float = 150.0, projection_distance: float = 0.03,
                 magnitude_limit: float | None = None, boundary_points: Any = None,
                 tolerance: float = 0.01, wheel_radius: float | None = None,
                 base_length: float | None = None, max_wheel_speed: float | None = None,
                 barrier_fn: Callable[[FloatArray, FloatArray], FloatArray] | None = None) -> None:
        from . import rps_compat  # lazy: only the safety net needs rps

        if kind not in ("si", "si_with_boundary"):
            raise OptionError(f"kind: expected 'si' or 'si_with_boundary', got {kind!r}")
        self.kind = kind
        self.projection_distance = positive(projection_distance, "projection_distance")
        self.tolerance = positive(tolerance, "tolerance", allow_zero=True)
        info = rps_compat.detect()
        c = info.constants
        self.wheel_radius = c.wheel_radius if wheel_radius is None else positive(
            wheel_radius, "wheel_radius")
        self.base_length = c.base_length if base_length is None else positive(
            base_length, "base_length")
        self.max_wheel_speed = c.max_wheel_speed if max_wheel_speed is None else positive(
            max_wheel_speed, "max_wheel_speed")
        if magnitude_limit is None:
            magnitude_limit = (c.max_linear_speed if info.version == "v1"
                               else c.max_linear_speed / math.cos(math.pi / 8.0))
        self.magnitude_limit = positive(magnitude_limit, "magnitude_limit")
        self._uni_to_si = rps_compat.uni_to_si(projection_distance=self.projection_distance)
        self._si_to_uni = rps_compat.si_to_uni(projection_distance=self.projection_distance)
        self._barrier: Callable[[FloatArray, FloatArray], FloatArray]
        if barrier_fn is not None:
            self._barrier = barrier_fn
        else:
            kwargs: dict[str, Any] = {}
            if kind == "si_with_boundary":
                kwargs["boundary_points"] = (ARENA if boundary_points is None
                                             else boundary_points)
            elif boundary_points is not None:
                raise OptionError("boundary_points: only used with kind='si_with_boundary'")
            self._barrier = rps_compat.si_barrier(
                kind=kind, safety_radius=safety_radius, barrier_gain=barrier_gain,
                magnitude_limit=self.magnitude_limit, **kwargs)
        self.stats = SafetyNetStats()

    def __call__(self, dxu: Any, poses: Any) -> FloatArray:
        """Filter one step of commands.

        Parameters
        ----------
        dxu : array_like, shape (2, N)
            Unicycle commands ``[v; w]`` in m/s and rad/s (normally already wheel-feasible).
        poses : array_like, shape (3, N)
            Poses ``[x; y; theta]`` in m, m, rad.

        Returns
        -------
        ndarray, shape (2, N)
            Safe, wheel-feasible commands (a new array).
        """
        u = as_float_array(dxu, "dxu", shape=(2, None))
        x = as_float_array(poses, "poses", shape=(3, u.shape[1]))
        points = self._uni_to_si.states(x)
        dxi = self._uni_to_si.dynamics(u, x)
        dxi_safe = np.asarray(self._barrier(dxi, points), dtype=np.float64)
        if getattr(self._barrier, "last_failed", False):
            self.stats.qp_failures += 1
        back = self._si_to_uni(dxi_safe, x)
        v, w = saturate_wheels(back[0], back[1], wheel_radius=self.wheel_radius,
                               base_length=self.base_length, max_wheel_speed=self.max_wheel_speed)
        out = np.vstack([v, w])
        change = np.hypot(out[0] - u[0], self.projection_distance * (out[1] - u[1]))
        changed = int(np.count_nonzero(change > self.tolerance))
        self.stats.calls += 1
        self.stats.commands_changed += changed
        self.stats.steps_changed += int(changed > 0)
        if change.size:
            self.stats.max_change = max(self.stats.max_change, float(change.max()))
        return out

    filter = __call__

    def reset_stats(self) -> None:
        """Zero the counters."""
        self.stats = SafetyNetStats()
