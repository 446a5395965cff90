"""Gauci et al.'s aggregation without computation (IJRR 2014), the fifth baseline.

Gauci, Chen, Li, Dodd, Groß, "Self-organized aggregation without computation", IJRR 33(8),
2014: each e-puck has one binary line-of-sight sensor ``I`` ("is there a robot in my line of
sight") and no memory; the controller maps ``I`` straight to the two wheel speeds.  The best
controller of their grid search over ``[-1, 1]^4`` is (normalised wheel speeds)

    I = 0:  (v_l, v_r) = (-0.7, -1.0)    backwards along a clockwise circle
    I = 1:  (v_l, v_r) = ( 1.0, -1.0)    clockwise rotation on the spot

(the tuple as corroborated in docs/gauci-notes.md §1.1: it reproduces exactly the constants
R = 14.45 cm, omega_0 = -0.75 rad/s, omega_1 = -5.02 rad/s of Daymude et al.'s simulator; we
did not read it in the IJRR text itself, so we did not re-run their search).

The e-puck (radius 3.7 cm, wheel separation 5.1 cm, wheel speed 12.8 cm/s) is scaled to the
paper's simulation scale: radius ``r = d_phi / 2`` (0.25 m), the same ratio of wheel separation
to radius, and the peak wheel speed equal to the paper's ``v_max`` (2 m/s), so every method has
the same peak speed and safety distance.  Unicycle form: ``v = v_w (v_l + v_r) / 2``,
``omega = v_w (v_r - v_l) / b`` (b the wheel separation).

The sensor is a ray from the robot's centre along its heading; ``I = 1`` iff it meets another
robot's disc (radius r) in front of the robot, within ``sensor_range`` (``None`` = unbounded, as
in their simulations).  Gauci's robots rely on physical contact; our kinematic plane has none, so
after every step overlapping discs are pushed apart along their centre line (half the overlap
each, to 1e-5 r beyond contact, iterated until every overlap is below 1e-7 m or 50 sweeps).  Contacts are therefore
touching pairs at ``d = 2 r = d_phi``.  In a jammed, rotating cluster 50 sweeps leave overlaps of
up to about 1 mm (0.4 % of r at paper scale; measured 0.9 mm with 40 robots), so the compactness
study counts a collision only below ``d_phi - 1 mm``, for every method.

No target: the swarm aggregates wherever it meets (compactness is about the centroid).

Units: m, s, rad.  numpy and scipy only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..core.runner import Runner, RunnerDriven
from ..core.validate import as_poses, positive

__all__ = [
    "EPUCK",
    "GAUCI_OPTIMAL",
    "ContactPlaneWorld",
    "GauciDecision",
    "GauciParams",
    "GauciPolicy",
    "GauciSim",
    "gauci_commands",
    "line_of_sight",
    "resolve_contacts",
]

FloatArray = NDArray[np.float64]

#: normalised wheel speeds (v_l0, v_r0, v_l1, v_r1) of Gauci et al.'s grid-search optimum
GAUCI_OPTIMAL = (-0.7, -1.0, 1.0, -1.0)
#: e-puck: body radius [m], wheel separation [m], peak wheel speed [m/s] (notes/gauci.md §1.2)
EPUCK = {"radius": 0.037, "wheel_separation": 0.051, "wheel_speed": 0.128}


@dataclass(frozen=True)
class GauciParams:
    """Robot and controller of the Gauci baseline.

    radius : float
        Body radius r [m]; pairs closer than 2 r overlap.
    wheel_separation : float
        b [m].
    wheel_speed : float
        Peak wheel speed v_w [m/s].
    wheels : 4-tuple
        (v_l0, v_r0, v_l1, v_r1) in [-1, 1].
    sensor_range : float or None
        [m]; None = unbounded.
    """

    radius: float
    wheel_separation: float
    wheel_speed: float
    wheels: tuple[float, float, float, float] = GAUCI_OPTIMAL
    sensor_range: float | None = None

    def __post_init__(self) -> None:
        for name in ("radius", "wheel_separation", "wheel_speed"):
            object.__setattr__(self, name, positive(getattr(self, name), name))
        if len(self.wheels) != 4 or any(not -1.0 <= w <= 1.0 for w in self.wheels):
            from ..core.errors import ValueRangeError
            raise ValueRangeError(f"wheels: expected 4 normalised speeds in [-1, 1], got "
                                  f"{self.wheels!r}")
        if self.sensor_range is not None:
            object.__setattr__(self, "sensor_range", positive(self.sensor_range, "sensor_range"))

    @classmethod
    def paper_scale(cls, d_phi: float, v_max: float, sensor_range: float | None = None
                    ) -> GauciParams:
        """The e-puck scaled to radius ``d_phi / 2`` [m] and peak wheel speed ``v_max`` [m/s]."""
        r = positive(d_phi, "d_phi") / 2.0
        return cls(radius=r, wheel_separation=r * EPUCK["wheel_separation"] / EPUCK["radius"],
                   wheel_speed=positive(v_max, "v_max"), sensor_range=sensor_range)


def gauci_commands(seen: NDArray[np.bool_], p: GauciParams) -> tuple[FloatArray, FloatArray]:
    """Forward speed [m/s] and turn rate [rad/s] from the sensor bit (the memoryless map)."""
    vl0, vr0, vl1, vr1 = p.wheels
    vl = np.where(seen, vl1, vl0) * p.wheel_speed
    vr = np.where(seen, vr1, vr0) * p.wheel_speed
    return 0.5 * (vl + vr), (vr - vl) / p.wheel_separation


def line_of_sight(poses: FloatArray, radius: float, sensor_range: float | None = None,
                  block: int = 1024) -> NDArray[np.bool_]:
    """``I_i``: does the ray from agent i along its heading meet another disc of ``radius``?

    A disc centred at ``w`` (relative to the agent) is hit iff it lies ahead (``w . h > 0``) and
    its distance to the ray's line is at most ``radius``; with a range, also ``w . h - sqrt(r^2 -
    perp^2) <= range``.  Unbounded range: all pairs in blocks of ``block`` rows; bounded: the
    pairs within ``range + radius`` (cKDTree).
    """
    p = as_poses(poses)
    n = p.shape[1]
    hx, hy = np.cos(p[2]), np.sin(p[2])
    seen = np.zeros(n, dtype=bool)
    if n < 2:
        return seen
    if sensor_range is None:
        for a in range(0, n, block):
            b = min(n, a + block)
            wx = p[0][None, :] - p[0, a:b, None]
            wy = p[1][None, :] - p[1, a:b, None]
            along = wx * hx[a:b, None] + wy * hy[a:b, None]
            perp = np.abs(wx * hy[a:b, None] - wy * hx[a:b, None])
            hit = (along > 0) & (perp <= radius)
            hit[np.arange(b - a), np.arange(a, b)] = False
            seen[a:b] = hit.any(axis=1)
        return seen
    from scipy.spatial import cKDTree
    pairs = cKDTree(p[:2].T).query_pairs(sensor_range + radius, output_type="ndarray")
    if len(pairs) == 0:
        return seen
    i = np.concatenate([pairs[:, 0], pairs[:, 1]])
    j = np.concatenate([pairs[:, 1], pairs[:, 0]])
    wx, wy = p[0, j] - p[0, i], p[1, j] - p[1, i]
    along = wx * hx[i] + wy * hy[i]
    perp = np.abs(wx * hy[i] - wy * hx[i])
    near_edge = along - np.sqrt(np.maximum(radius * radius - perp * perp, 0.0))
    hit = (along > 0) & (perp <= radius) & (near_edge <= sensor_range)
    seen[i[hit]] = True
    return seen


def resolve_contacts(xy: FloatArray, radius: float, tol: float = 1e-7,
                     max_sweeps: int = 50) -> tuple[FloatArray, int]:
    """Push overlapping discs apart (half the overlap each, along the centre line).

    Returns the new (2, N) positions [m] and the number of sweeps used.  Coincident centres are
    separated along +x / -x.
    """
    from scipy.spatial import cKDTree
    x = np.array(xy, dtype=np.float64)
    s = 2.0 * radius
    for sweep in range(max_sweeps):
        pairs = cKDTree(x.T).query_pairs(s - tol, output_type="ndarray")
        if len(pairs) == 0:
            return x, sweep
        i, j = pairs[:, 0], pairs[:, 1]
        d = x[:, j] - x[:, i]
        dist = np.hypot(d[0], d[1])
        zero = dist < 1e-12
        d[:, zero] = np.array([[1.0], [0.0]])
        dist[zero] = 1.0
        # push to a hair beyond contact (s + 1e-5 s): a jammed cluster then settles in a few
        # sweeps instead of creeping towards s from below
        push = 0.5 * (s * (1.0 + 1e-5) - np.where(zero, 0.0, dist)) / dist * d
        np.add.at(x[0], i, -push[0])
        np.add.at(x[1], i, -push[1])
        np.add.at(x[0], j, push[0])
        np.add.at(x[1], j, push[1])
    return x, max_sweeps


class ContactPlaneWorld:
    """Unicycles on the open plane (exact arcs) whose discs are pushed apart after every step.

    The backend interface of :class:`~robotarium_agg.core.runner.Runner` (``get_poses``,
    ``set_velocities`` with the (2, N) command ``[v; u]`` [m/s, rad/s], ``step``):
    :class:`~robotarium_agg.sim.world.OpenPlaneWorld` followed by :func:`resolve_contacts`
    with discs of ``radius`` [m].
    """

    def __init__(self, poses: FloatArray, radius: float, time_step: float) -> None:
        from ..sim.world import OpenPlaneWorld
        self._plane = OpenPlaneWorld(poses, time_step)
        self.time_step = self._plane.time_step
        self.radius = positive(radius, "radius")

    @property
    def poses(self) -> FloatArray:
        return self._plane.poses

    def get_poses(self) -> FloatArray:
        return self._plane.poses

    def set_velocities(self, velocities: FloatArray) -> None:
        self._plane.set_velocities(velocities)

    def step(self) -> None:
        self._plane.step()
        new = self._plane.poses
        new[:2], _ = resolve_contacts(new[:2], self.radius)


@dataclass(frozen=True, eq=False)
class GauciDecision:
    """One decision: the line-of-sight bits and the (2, N) command [m/s, rad/s]."""

    seen: NDArray[np.bool_]
    commands: FloatArray


class GauciPolicy:
    """The memoryless controller as a :class:`~robotarium_agg.core.runner.Runner` policy."""

    def __init__(self, params: GauciParams) -> None:
        self.params = params

    def decide(self, poses: FloatArray, t: float) -> GauciDecision:
        p = self.params
        seen = line_of_sight(poses, p.radius, p.sensor_range)
        v, u = gauci_commands(seen, p)
        return GauciDecision(seen, np.vstack((v, u)))


class GauciSim(RunnerDriven):
    """Gauci robots on the open plane: :class:`ContactPlaneWorld` + :class:`GauciPolicy`,
    driven by :class:`~robotarium_agg.core.runner.Runner` (sense, map to wheels, exact arcs,
    push apart).

    ``poses`` (3, N) [m, m, rad]; ``dt`` [s].
    """

    def __init__(self, poses: FloatArray, params: GauciParams, dt: float) -> None:
        self.params = params
        self.world = ContactPlaneWorld(poses, params.radius, dt)
        self.dt = self.world.time_step
        self.runner = Runner(self.world, GauciPolicy(params), n=self.world.poses.shape[1])

    @property
    def poses(self) -> FloatArray:
        return self.world.poses

    def step(self) -> None:
        self.runner.step()
