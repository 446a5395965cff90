"""A swarm of unicycles on the open plane (no arena, no rps): the paper's section IV setting.

Kinematics, eq. (1) in Cartesian form: ``x' = v cos(alpha)``, ``y' = v sin(alpha)``,
``alpha' = u``.  Each step holds ``(v, u)`` constant for ``dt`` and integrates **exactly**: the
agent moves along a circular arc of radius ``v/u`` (a straight line when ``u = 0``), so no
integration error accumulates however large the turn rates of the sign law are.

:class:`OpenPlaneWorld` is that world (the backend interface ``get_poses / set_velocities /
step``); :class:`SwarmSim` composes it with the one loop,
:class:`~robotarium_agg.core.runner.Runner`, and the paper's policy,
:class:`~robotarium_agg.core.runner.SignOnlyPolicy` (sign measurements, plus ground truth kept for
the log -> :class:`~robotarium_agg.core.controller.SwarmController`, which sees only the
measurements), then the arc integration.  Everything is seeded through one
``numpy.random.Generator``; the same seed gives the same run.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..core.controller import ENGAGED, FREE, HOME
from ..core.errors import OptionError, ValueRangeError
from ..core.gains import Gains
from ..core.obstacles import ObstacleSet, as_obstacle_set
from ..core.runner import Runner, RunnerDriven, RunnerRecord, SignOnlyDecision, SignOnlyPolicy
from ..core.sensing import SensingDetail, SensorModel
from ..core.validate import as_poses, positive, positive_int
from ..io.runlog import RunLog

__all__ = ["BACKENDS", "OpenPlaneWorld", "StepRecord", "SwarmSim", "integrate_unicycle", "spawn_annulus"]

FloatArray = NDArray[np.float64]

#: Default skin of the simulator's neighbour list, as a fraction of ``max(d_c)``: the list holds
#: the pairs within ``(1 + skin) d_c`` and is rebuilt once an agent moved half the skin (every
#: ~7 steps at v_max = 2 m/s, dt = 0.05 s, d_c = 2.5 m).
NEIGHBOUR_SKIN = 0.6

#: The simulator's compute back ends (``SwarmSim(backend=...)``).
BACKENDS = ("numpy", "numba")


def integrate_unicycle(poses: FloatArray, v: FloatArray, u: FloatArray, dt: float) -> FloatArray:
    """Exact unicycle step for constant ``(v, u)`` over ``dt`` (arcs, not Euler).

    Parameters
    ----------
    poses : (3, N) array
        ``[x; y; alpha]`` [m, m, rad].
    v, u : (N,) arrays
        Linear speed [m/s] and turn rate [rad/s].
    dt : float
        Step [s].

    Returns
    -------
    (3, N) array
        The new poses, heading wrapped to (-pi, pi].
    """
    x, y, a = poses
    out = np.empty_like(poses)
    ox, oy, oa = out
    da = np.multiply(u, dt)
    small = np.abs(da) < 1e-9
    any_small = bool(np.count_nonzero(small))
    # sin(a + da) - sin(a) = 2 cos(a + da/2) sin(da/2): well conditioned for small da
    half = np.multiply(0.5, da)
    # chord = v sin(half) / u * 2 (v dt where |da| < 1e-9), in ox; the same operations, in
    # place, as np.where(small, v dt, v sin(half) / np.where(small, 1, u) * 2)
    np.sin(half, out=ox)
    np.multiply(v, ox, out=ox)
    with np.errstate(invalid="ignore", divide="ignore"):
        np.divide(ox, np.where(small, 1.0, u) if any_small else u, out=ox)
    np.multiply(ox, 2.0, out=ox)
    if any_small:
        np.copyto(ox, v * dt, where=small)
    mid = np.add(a, half, out=half)
    np.cos(mid, out=oy)
    np.multiply(ox, oy, out=oy)                 # chord cos(mid)
    np.sin(mid, out=mid)
    np.multiply(ox, mid, out=mid)               # chord sin(mid)
    np.add(x, oy, out=ox)
    np.add(y, mid, out=oy)
    np.add(a, da, out=oa)
    np.add(oa, np.pi, out=oa)
    # mod(x, 2 pi) is x itself, exactly, for 0 < x < 2 pi (fmod is exact and needs no sign
    # fix there): only the other headings (and x = -0.0, which mod turns into +0.0) go
    # through np.mod
    wrap = oa <= 0.0
    wrap |= oa >= 2 * np.pi
    if np.count_nonzero(wrap):
        oa[wrap] = np.mod(oa[wrap], 2 * np.pi)
    np.subtract(oa, np.pi, out=oa)              # in [-pi, pi)
    minus_pi = oa == -np.pi
    if np.count_nonzero(minus_pi):
        oa[minus_pi] = np.pi                    # the documented (-pi, pi]
    return out


def spawn_annulus(n: int, r_min: float, r_max: float, rng: np.random.Generator, *,
                  min_spacing: float = 0.0, sector: tuple[float, float] = (0.0, 2 * math.pi),
                  heading: str = "random", center: tuple[float, float] = (0.0, 0.0),
                  max_tries: int = 200) -> FloatArray:
    """Poses of ``n`` agents uniform (by area) in an annulus sector around ``center``.

    Parameters
    ----------
    n : int
        Number of agents.
    r_min, r_max : float
        Radii of the annulus [m].
    rng : numpy.random.Generator
        Randomness (the only source).
    min_spacing : float
        Every pair at least this far apart [m] (rejection sampling).
    sector : (float, float)
        Polar-angle range [rad]; ``(0, pi)`` is the upper half-plane of section IV-A.
    heading : {"random", "inward"}
        Uniform random headings, or pointing at ``center``.
    """
    n = positive_int(n, "n", minimum=0)
    if not 0 <= r_min < r_max:
        raise ValueRangeError(f"r_min, r_max: expected 0 <= r_min < r_max, got {r_min}, {r_max}")
    if heading not in ("random", "inward"):
        raise OptionError(f"heading: expected 'random' or 'inward', got {heading!r}")
    pts = np.zeros((0, 2))
    grid = _SpacingGrid(min_spacing) if min_spacing > 0 else None
    for _ in range(max_tries):
        need = n - len(pts)
        if need <= 0:
            break
        m = max(4 * need, 64)
        r = np.sqrt(rng.uniform(r_min**2, r_max**2, m))
        phi = rng.uniform(sector[0], sector[1], m)
        cand = np.stack([center[0] + r * np.cos(phi), center[1] + r * np.sin(phi)], axis=1)
        if grid is None:
            pts = np.concatenate([pts, cand[:need]])
            continue
        # sequential acceptance (random sequential adsorption): a candidate is kept iff it is at
        # least min_spacing from every point kept before it
        for c in cand:
            if grid.count >= n:
                break
            grid.try_add(float(c[0]), float(c[1]))
        pts = grid.points()
    if len(pts) < n:
        raise ValueRangeError(f"n: could not place {n} agents {min_spacing} m apart in the annulus "
                              f"[{r_min}, {r_max}] m (placed {len(pts)}); widen it or lower n")
    pts = pts[:n]
    if heading == "random":
        alpha = rng.uniform(-math.pi, math.pi, n)
    else:
        alpha = np.arctan2(center[1] - pts[:, 1], center[0] - pts[:, 0])
    return np.vstack([pts.T, alpha])


class _SpacingGrid:
    """Points kept at least ``spacing`` apart, hashed in square cells of side ``spacing``.

    Only the 3 x 3 cells around a candidate can hold a point closer than ``spacing``, so each
    test is O(1); distances are ``sqrt(dx**2 + dy**2)`` like a cKDTree query's.
    """

    def __init__(self, spacing: float) -> None:
        self.spacing = float(spacing)
        self.cells: dict[tuple[int, int], list[tuple[float, float]]] = {}
        self.kept: list[tuple[float, float]] = []

    @property
    def count(self) -> int:
        return len(self.kept)

    def try_add(self, x: float, y: float) -> bool:
        s = self.spacing
        cx, cy = math.floor(x / s), math.floor(y / s)
        for gx in (cx - 1, cx, cx + 1):
            for gy in (cy - 1, cy, cy + 1):
                for px, py in self.cells.get((gx, gy), ()):
                    dx, dy = px - x, py - y
                    if math.sqrt(dx * dx + dy * dy) < s:
                        return False
        self.cells.setdefault((cx, cy), []).append((x, y))
        self.kept.append((x, y))
        return True

    def points(self) -> FloatArray:
        return np.array(self.kept, dtype=float).reshape(-1, 2)


class OpenPlaneWorld:
    """Unicycles on the open plane, eq. (1), integrated exactly (:func:`integrate_unicycle`).

    The backend interface of :class:`~robotarium_agg.core.runner.Runner`: ``get_poses()``
    returns the live (3, N) array (the runner copies it), ``set_velocities(c)`` holds the
    (2, N) command ``[v; u]`` [m/s, rad/s] for one ``time_step`` [s], ``step()`` moves along
    the arcs.  No arena, no collisions: agents pass through each other.
    """

    def __init__(self, poses: FloatArray, time_step: float) -> None:
        self.poses = as_poses(poses).copy()
        self.time_step = positive(time_step, "time_step")
        self._cmd: FloatArray | None = None
        #: the arc step ``f(poses, v, u, dt) -> poses``: :func:`integrate_unicycle`, or the
        #: compiled one of the numba back end (:func:`robotarium_agg.sim.numba_path.integrate`)
        self.integrate: Callable[[FloatArray, FloatArray, FloatArray, float], FloatArray] = \
            integrate_unicycle

    def get_poses(self) -> FloatArray:
        return self.poses

    def set_velocities(self, velocities: FloatArray) -> None:
        self._cmd = velocities

    def step(self) -> None:
        cmd = self._cmd
        if cmd is None:
            raise ValueRangeError("OpenPlaneWorld.step: expected set_velocities() first, got no "
                                  "command")
        self.poses = self.integrate(self.poses, cmd[0], cmd[1], self.time_step)


@dataclass
class StepRecord:
    """What one step of :class:`SwarmSim` produced (ground truth included, for logging)."""

    t: float
    poses: FloatArray
    commands: FloatArray
    mode: NDArray[np.int8]
    detail: SensingDetail
    min_pair: float


class SwarmSim(RunnerDriven):
    """The open-plane swarm: :class:`OpenPlaneWorld` + :class:`~robotarium_agg.core.runner.SignOnlyPolicy`,
    driven by :class:`~robotarium_agg.core.runner.Runner`.

    Parameters
    ----------
    gains : Gains or sequence of N Gains
    poses : (3, N) array
        Initial poses [m, m, rad].
    dt : float
        Control/integration step [s].
    target : (float, float)
        Position of O [m].
    obstacles : ObstacleSet, optional
    enter_ring : bool
        Let agents enter the target ring and go on towards O (section IV-A, 500 agents).
    remove_at_target : float, optional
        If set, an agent that comes within this distance of O [m] leaves the world: it stops and
        nobody sees it any more (:meth:`~robotarium_agg.core.controller.SwarmController.remove`).
        Not in the paper; one reading of its 500-agent run, where "this allows a path to O for
        all agents" (see docs/paper-results.md).
    sensing_method : {"auto", "pairs", "kdtree"}
    neighbour_skin : float or None
        With the k-d tree method: keep the pairs within ``(1 + neighbour_skin) max(d_c)`` in a
        neighbour list across steps (:class:`~robotarium_agg.core.neighbours.NeighbourList`)
        instead of building a tree every step; the results are bit-identical. None builds a
        tree every step (the reference method). Default :data:`NEIGHBOUR_SKIN`.
    log : RunLog, optional
        Receives one record every ``record_every`` steps.
    record_every : int
    speed_recovery : {"eq20", "authors"}
        Free-mode speed recovery of the controller (:class:`SwarmController`).
    controller : object, optional
        A pre-built controller with the :class:`SwarmController` interface (``step(meas, t)``,
        ``state``, ``reset``) used instead of the paper's law, e.g.
        :class:`~robotarium_agg.core.tight_law.TightController`.  If it has a ``near_range``
        attribute [m] (and ``near_half_angle`` [rad]) it also receives the measurements of that
        near sensor (a second sensing pass), ``step(meas, t, near)``.
    pose_transform, command_transform : callable, optional
        Fault/noise seams of :class:`~robotarium_agg.core.runner.Runner`.
    measurement_transform : callable, optional
        Seam of :class:`~robotarium_agg.core.runner.SignOnlyPolicy`.
    fast : bool
        The fused step of :mod:`~robotarium_agg.core.fastpath` where it applies (default
        True, bit-identical); False keeps the reference sensing functions and
        :meth:`~robotarium_agg.core.controller.SwarmController.step` (``bench/bench_sim.py``'s
        reference, with ``neighbour_skin=None``).
    backend : {"numpy", "numba"}
        ``"numpy"`` (the default): numpy and scipy only.  ``"numba"``: the neighbour list's
        build, the listed sensing without obstacles, the fused law and the arc integration
        run as compiled loops (:mod:`robotarium_agg.sim.numba_path`; needs ``pip install
        'robotarium-agg[fast]'``, else :class:`~robotarium_agg.core.errors.BackendUnavailableError`).
        The same records as ``"numpy"`` (bit for bit where the C library's ``sin``, ``cos``
        and ``exp`` are numpy's, as on this project's machines; else one step's poses within
        4 ulp, see that module).  Where a piece does not apply (obstacles, removed agents,
        another controller, ``fast=False``) that piece runs the numpy path.
    """

    def __init__(self, gains: Gains | Sequence[Gains], poses: FloatArray, dt: float = 0.05,
                 target: tuple[float, float] = (0.0, 0.0), obstacles: ObstacleSet | None = None,
                 enter_ring: bool = False, remove_at_target: float | None = None,
                 sensing_method: str = "auto", neighbour_skin: float | None = NEIGHBOUR_SKIN,
                 log: RunLog | None = None, record_every: int = 1,
                 speed_recovery: str = "eq20", controller: Any = None,
                 *, pose_transform: Callable[[FloatArray, float], FloatArray] | None = None,
                 command_transform: Callable[[FloatArray, float], FloatArray] | None = None,
                 measurement_transform: Callable[[Any, float], Any] | None = None,
                 fast: bool = True, backend: str = "numpy") -> None:
        if backend not in BACKENDS:
            raise OptionError(f"backend: expected one of {BACKENDS}, got {backend!r}")
        self.world = OpenPlaneWorld(poses, positive(dt, "dt"))
        self.n = self.world.poses.shape[1]
        self.dt = self.world.time_step
        self.gains = gains
        self.target = target
        self.obstacles = as_obstacle_set(obstacles)
        self.enter_ring = enter_ring
        self.sensing_method = sensing_method
        self.neighbour_skin = neighbour_skin
        self.log = log
        self.policy = SignOnlyPolicy(gains, self.n, target=target, obstacles=self.obstacles,
                                     enter_ring=enter_ring, sensing_method=sensing_method,
                                     track_min_pair=True, remove_within=remove_at_target,
                                     speed_recovery=speed_recovery, controller=controller,
                                     neighbour_skin=neighbour_skin,
                                     measurement_transform=measurement_transform, fast=fast)
        self.remove_at_target = self.policy.remove_within
        self.speed_recovery = speed_recovery
        self.controller: Any = self.policy.controller
        self.model: SensorModel = self.policy.model
        self.backend = backend
        #: which pieces the numba back end replaced (empty for numpy)
        self.compiled: dict[str, bool] = {}
        if backend == "numba":
            from . import numba_path  # lazily: numba is an optional extra

            self.compiled = numba_path.install(self.policy, self.world)
        fields_of = (self.record_fields_with_removal if self.remove_at_target is not None
                     else self._runner_fields)
        self.runner = Runner(self.world, self.policy, n=self.n, pose_transform=pose_transform,
                             command_transform=command_transform, log=log,
                             log_fields=None if log is None else fields_of,
                             record_every=record_every)
        self.record_every = self.runner.record_every
        #: smallest pair distance [m] and agent-obstacle distance [m] seen so far
        self.min_pair_ever = math.inf
        self.min_obstacle_ever = math.inf
        # a pre-built controller without SwarmController.remove: nobody ever leaves
        self._none_removed = np.zeros(self.n, dtype=bool)
        self._never = np.full(self.n, np.nan)

    @property
    def poses(self) -> FloatArray:
        """The world's (3, N) poses [m, m, rad] (live: ``sim.poses[:, i] = p`` moves agent i)."""
        return self.world.poses

    @poses.setter
    def poses(self, value: FloatArray) -> None:
        self.world.poses = as_poses(value, "poses", self.n).copy()

    @property
    def removed(self) -> NDArray[np.bool_]:
        """Agents that have left the world (``remove_at_target``)."""
        out: NDArray[np.bool_] = getattr(self.controller, "removed", self._none_removed)
        return out

    @property
    def removed_at(self) -> FloatArray:
        """When they left [s] (NaN for the others)."""
        out: FloatArray = getattr(self.controller, "removed_at", self._never)
        return out

    def step(self) -> StepRecord:
        """Sense, decide and move once; returns the record of this step (before moving).

        One neighbour search per step serves both the sensing and the minimum pair distance
        (the KD-tree's pairs within ``d_c``, or the all-pairs blocks), see
        :func:`~robotarium_agg.core.sensing.sense_prepared`.
        """
        rec = self._record(self.runner.step())
        self.min_pair_ever = min(self.min_pair_ever, rec.min_pair)
        if self.obstacles is not None and len(self.obstacles):
            self.min_obstacle_ever = min(self.min_obstacle_ever,
                                         float(rec.detail.obstacle_distance.min(initial=math.inf)))
        return rec

    @staticmethod
    def _record(r: RunnerRecord) -> StepRecord:
        d: SignOnlyDecision = r.decision
        return StepRecord(r.t, r.poses, d.commands, d.mode, d.detail, d.min_pair)

    def _runner_fields(self, r: RunnerRecord) -> dict[str, Any]:
        return self.record_fields(self._record(r))

    @staticmethod
    def record_fields(rec: StepRecord) -> dict[str, Any]:
        """The per-step log fields (compact dtypes)."""
        d, m = rec.detail, rec.detail.measurements
        return dict(
            t=np.float64(rec.t), poses=rec.poses.astype(np.float32), v=rec.commands[0].astype(np.float32),
            u=rec.commands[1].astype(np.float32), mode=rec.mode, in_fov=m.in_fov,
            sgn_theta_dot=m.sgn_theta_dot, sgn_delta=m.sgn_delta, inside_target=m.inside_target,
            bearing=d.bearing.astype(np.float32), nearest_distance=d.distance.astype(np.float32),
            obstacle_distance=np.minimum(d.obstacle_distance, 1e30).astype(np.float32),
            min_pair=np.float64(rec.min_pair))

    def record_fields_with_removal(self, r: RunnerRecord) -> dict[str, Any]:
        """:meth:`record_fields` plus which agents have left the world."""
        return dict(self.record_fields(self._record(r)), removed=self.removed.copy())

    def run(self, duration: float, *, callback: Callable[[StepRecord], None] | None = None) -> None:
        """Advance by ``duration`` seconds of simulated time."""
        positive(duration, "duration", allow_zero=True)
        n_steps = round(duration / self.dt)
        for _ in range(n_steps):
            rec = self.step()
            if callback is not None:
                callback(rec)

    def respawn(self, agents: NDArray[np.int64], poses: FloatArray) -> None:
        """Remove ``agents`` and put them back at ``poses`` (3, K), fresh (Fig. 4 perturbation).

        They are back in the world (even if they had left it) in the FREE mode.
        """
        idx = np.asarray(agents, dtype=np.int64)
        new = as_poses(poses, "poses", len(idx))
        self.poses[:, idx] = new
        self.controller.reset(idx, t=self.t)

    def categories(self) -> dict[str, int]:
        """Theorem 1's categories now: home (stopped in R_th), engaged with v = 0, the rest.

        Agents that left the world (``remove_at_target``) are counted apart as ``removed``.
        """
        s = self.controller.state
        here = ~self.removed
        home = (s.mode == HOME) & here
        stuck = (s.mode == ENGAGED) & (s.v <= 0.0) & here
        return {"home": int(home.sum()), "engaged_v0": int(stuck.sum()),
                "removed": int(self.removed.sum()),
                "switching": int(here.sum() - home.sum() - stuck.sum()),
                "free": int(((s.mode == FREE) & here).sum())}
