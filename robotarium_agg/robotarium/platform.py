"""The Robotarium platform's facts, each defined once.

* the arena, :data:`ARENA`, and what counts as outside it (:func:`outside_arena`);
* the robots' constants as modelled by the two rps versions, :class:`Platform`:
  :data:`GTERNAL` (rps v2, GitHub 2.x, what the testbed runs) and :data:`GRITSBOT_V1`
  (rps v1, PyPI 0.0.0);
* the collision rule of rps v2 and the testbed's verifier (points 0.025 m ahead of the axle
  centres at most 0.135 m apart): :func:`check_points`, :func:`check_distances`,
  :func:`min_check_distance`, :func:`collision_pair_count`;
* the testbed's limits, :data:`TESTBED`, and the spacing v2's drive-in needs,
  :data:`DRIVE_IN_SPACING`;
* gains checked against a platform's limits, :func:`check_platform`.

Sources: ``robotarium-facts.md`` (§1.2, §3, §4, §6) and the rps sources cited there.
Units: m, rad, s.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from ..core.gains import Condition, GainReport, Gains

__all__ = [
    "ARENA",
    "DRIVE_IN_SPACING",
    "GRITSBOT_V1",
    "GTERNAL",
    "TESTBED",
    "TIME_STEP",
    "Platform",
    "TestbedLimits",
    "check_distances",
    "check_platform",
    "check_points",
    "collision_pair_count",
    "min_check_distance",
    "outside_arena",
]

FloatArray = NDArray[np.float64]

#: The arena as (x_min, x_max, y_min, y_max) [m], the same in rps v1 and v2 (v1 stores it as
#: [x, y, w, h]) and on the testbed.
ARENA: tuple[float, float, float, float] = (-1.6, 1.6, -1.0, 1.0)

#: One simulator / testbed iteration [s] (facts §3.1).
TIME_STEP = 0.033

#: Minimum distance between initial positions [m]: rps v2's drive-in (which the testbed runs)
#: converges reliably from 0.4 m and may never converge below 0.26 m (facts §1.3).
DRIVE_IN_SPACING = 0.4


@dataclass(frozen=True, kw_only=True)
class Platform:
    """Kinematic limits and collision rule of the Robotarium's robots in one rps version.

    Parameters
    ----------
    name : str
        Label.
    version : {"v1", "v2"}
        The rps API these constants are taken from.
    wheel_radius : float
        r [m].
    base_length : float
        Distance between the wheels used by the wheel map, l [m].
    max_wheel_speed : float
        [rad/s].
    max_linear_speed : float
        [m/s].
    robot_diameter : float
        [m]; rps v1 clips |w| to ``max_angular_velocity``, which uses it.
    collision_offset : float
        The collision check uses points this far ahead of each robot's centre [m].
    collision_distance : float
        Two check points at most this far apart count as a collision [m].
    max_robots : int
        Largest N the simulator can construct: 50 (v1), 22 charger slots (v2; facts §1.2).
    time_step : float
        One iteration [s].
    arena : (x_min, x_max, y_min, y_max)
        [m].
    """

    name: str
    version: Literal["v1", "v2"]
    wheel_radius: float
    base_length: float
    max_wheel_speed: float
    max_linear_speed: float
    robot_diameter: float
    collision_offset: float
    collision_distance: float
    max_robots: int
    time_step: float = TIME_STEP
    arena: tuple[float, float, float, float] = ARENA

    @property
    def max_turn_rate(self) -> float:
        """Pure-rotation limit ``2 r w_max / l`` [rad/s]."""
        return 2.0 * self.wheel_radius * self.max_wheel_speed / self.base_length

    @property
    def max_angular_velocity(self) -> float:
        """``2 (r / d) (v_max / r)`` [rad/s] with the robot diameter d (3.636); v1 clips |w| to it."""
        return 2.0 * (self.wheel_radius / self.robot_diameter) * (
            self.max_linear_speed / self.wheel_radius)

    @property
    def worst_case_centre_distance(self) -> float:
        """Centre distance below which two robots facing each other are flagged [m].

        Facing each other, the check points are ``2 * collision_offset`` closer than the centres.
        """
        return self.collision_distance + 2.0 * self.collision_offset

    def max_turn_rate_at(self, v: float) -> float:
        """Largest |w| with both wheels within the limit while driving at ``v`` [m/s] -> [rad/s]."""
        return max(0.0, 2.0 * (self.wheel_radius * self.max_wheel_speed - abs(v)) / self.base_length)


#: The Robotarium's GTernal robot as modelled by rps v2 (GitHub 2.x) and applied by the
#: testbed's verifier: base length 0.11 m, collision when points 0.025 m ahead are <= 0.135 m
#: apart.
GTERNAL = Platform(name="GTernal (rps v2)", version="v2", wheel_radius=0.016, base_length=0.11,
                   max_wheel_speed=12.5, max_linear_speed=0.2, robot_diameter=0.11,
                   collision_offset=0.025, collision_distance=0.135, max_robots=22)

#: The GRITSbot-era constants of rps v1 (PyPI 0.0.0): base length 0.105 m, collision when
#: centres are <= 0.11 m apart.
GRITSBOT_V1 = Platform(name="GRITSbot (rps v1)", version="v1", wheel_radius=0.016,
                       base_length=0.105, max_wheel_speed=12.5, max_linear_speed=0.2,
                       robot_diameter=0.11, collision_offset=0.0, collision_distance=0.11,
                       max_robots=50)


# --------------------------------------------------------------------------------------------
# The arena and the collision rule
# --------------------------------------------------------------------------------------------

def outside_arena(poses: FloatArray, arena: tuple[float, float, float, float] = ARENA
                  ) -> NDArray[np.bool_]:
    """Which robot centres are strictly outside the arena (the verifier's boundary rule).

    Parameters
    ----------
    poses : ndarray, shape (..., 3, N) or (..., 2, N)
        Poses [m, m, rad] (or positions [m]); leading axes, e.g. time, are kept.
    arena : (x_min, x_max, y_min, y_max)
        [m].

    Returns
    -------
    ndarray of bool, shape (..., N)
    """
    p = np.asarray(poses)
    x, y = p[..., 0, :], p[..., 1, :]
    return (x < arena[0]) | (x > arena[1]) | (y < arena[2]) | (y > arena[3])  # type: ignore[no-any-return]


def check_points(poses: FloatArray, platform: Platform = GTERNAL) -> FloatArray:
    """The collision-check points, ``collision_offset`` ahead of each axle centre [m].

    Parameters
    ----------
    poses : ndarray, shape (..., 3, N)
        Poses [m, m, rad]; leading axes, e.g. time, are kept.
    platform : Platform
        Whose rule (default :data:`GTERNAL`, the verifier's).

    Returns
    -------
    ndarray, shape (..., 2, N)
    """
    p = np.asarray(poses, dtype=np.float64)
    th = p[..., 2, :]
    # p[:2] + offset * [cos; sin], computed in one buffer (no np.stack)
    pts = np.empty((*p.shape[:-2], 2, p.shape[-1]))
    np.cos(th, out=pts[..., 0, :])
    np.sin(th, out=pts[..., 1, :])
    np.multiply(platform.collision_offset, pts, out=pts)
    return np.add(p[..., :2, :], pts, out=pts)  # type: ignore[no-any-return]


def check_distances(poses: FloatArray, platform: Platform = GTERNAL) -> FloatArray:
    """Distances between the check points of every pair ``i < j`` [m].

    Parameters
    ----------
    poses : ndarray, shape (..., 3, N)
    platform : Platform

    Returns
    -------
    ndarray, shape (..., N (N - 1) / 2)
        In the order of ``numpy.triu_indices(N, k=1)``.
    """
    pts = check_points(poses, platform)
    i, j = _pair_indices(pts.shape[-1])
    d = pts[..., i] - pts[..., j]
    return np.hypot(d[..., 0, :], d[..., 1, :])  # type: ignore[no-any-return]


@functools.lru_cache(maxsize=8)
def _pair_indices(n: int) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """``numpy.triu_indices(n, k=1)``, computed once per ``n`` (read-only)."""
    i, j = np.triu_indices(n, k=1)
    i.setflags(write=False)
    j.setflags(write=False)
    return i, j


def min_check_distance(poses: FloatArray, platform: Platform = GTERNAL) -> float:
    """Smallest distance between two robots' check points [m]; ``inf`` for fewer than two."""
    d = check_distances(poses, platform)
    return float(d.min()) if d.size else math.inf


def collision_pair_count(poses: FloatArray, platform: Platform = GTERNAL) -> int:
    """Pairs (pair-steps, summed over leading axes) whose check points collide."""
    return int(np.count_nonzero(check_distances(poses, platform) <= platform.collision_distance))


# --------------------------------------------------------------------------------------------
# The testbed's limits
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class TestbedLimits:
    """Limits of the real testbed (``robotarium-facts.md`` §1.2, §6).

    Attributes
    ----------
    python : tuple of int
        Python version the testbed is inferred to run: (3, 10). Its pins include the
        ``exceptiongroup`` and ``tomli`` backports (needed only below 3.11) and numpy 2.2.6,
        scipy 1.15.3 and networkx 3.4.2, the last releases supporting 3.10.
    max_robots : int
        At most 20 robots ("as few as one robot or as many as 20", guide).
    time_step : float
        About 0.033 s per iteration (:data:`TIME_STEP`).
    max_duration : float
        At most 900 s (15 minutes) per experiment.
    command_timeout : float
        Robots pause when no command arrives within 0.5 s.
    """

    __test__ = False  # not a pytest test class despite the name

    python: tuple[int, int] = (3, 10)
    max_robots: int = 20
    time_step: float = TIME_STEP
    max_duration: float = 900.0
    command_timeout: float = 0.5


TESTBED = TestbedLimits()


# --------------------------------------------------------------------------------------------
# Gains against a platform
# --------------------------------------------------------------------------------------------

def check_platform(g: Gains, p: Platform) -> GainReport:
    """Check ``g`` against a platform's limits (not part of the paper's analysis).

    Conditions: ``v_max`` within the linear limit; the largest commanded turn rate
    ``max(kappa, beta + k)`` within the pure-rotation limit ("rotation", required) and within
    the wheel-feasible turn rate at full speed ("full-speed turn": when it holds, the wheel
    saturation of :mod:`robotarium_agg.robotarium.commands` never changes a command); ``d_phi``
    above the centre distance at which the platform's collision rule fires for two robots
    facing each other.
    """
    w_peak = max(g.kappa, g.beta + g.k)
    w_full = p.max_turn_rate_at(g.v_max)
    conds = (
        Condition("speed", "v_max", g.v_max, p.max_linear_speed, g.v_max <= p.max_linear_speed,
                  p.max_linear_speed - g.v_max, "v_max <= platform linear limit", "<="),
        Condition("rotation", "beta + k", w_peak, p.max_turn_rate, w_peak <= p.max_turn_rate,
                  p.max_turn_rate - w_peak, "max(kappa, beta + k) <= pure-rotation limit", "<="),
        Condition("full-speed turn", "beta + k", w_peak, w_full, w_peak <= w_full, w_full - w_peak,
                  "max(kappa, beta + k) <= wheel-feasible turn rate at v_max", "<="),
        Condition("collision", "d_phi", g.d_phi, p.worst_case_centre_distance,
                  g.d_phi > p.worst_case_centre_distance, g.d_phi - p.worst_case_centre_distance,
                  "d_phi > face-to-face collision centre distance"),
    )
    return GainReport(conds)
