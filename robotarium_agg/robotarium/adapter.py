"""The adapter: the sign-only controller on a Robotarium world (rps session, testbed, or a fake).

This is the "shape" of the design card, one control iteration of the one loop,
:class:`~robotarium_agg.core.runner.Runner`, with the paper's policy
(:class:`~robotarium_agg.core.runner.SignOnlyPolicy`) and the Robotarium's command pipeline
(:class:`~robotarium_agg.robotarium.commands.CommandPipeline`)::

    backend.get_poses()            (3, N) global poses; only the runner and the sensing see them
      -> sensing                   SignMeasurements (the arena walls and obstacles are virtual agents)
      -> SwarmController.step()    (2, N) unicycle commands from the signs alone (eqs. 2, 6, 20)
      -> saturate_wheels(...)      same arc, never faster, same sign of w, wheels within limits
      -> safety_net (optional)     the testbed's barrier certificate, counting its interventions
      -> backend.set_velocities()  then backend.step()
      -> check distance            the verifier's collision rule on the true poses (a monitor)

The backend is anything with ``get_poses()``, ``set_velocities(v)``, ``step()`` and a
``time_step`` [s] (:class:`robotarium_agg.core.runner.World`):
:class:`robotarium_agg.robotarium.rps_compat.RobotariumSession` in the simulator or on the
testbed, or a fake in the tests.  The adapter never imports rps.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..core.controller import ENGAGED, HOME, SwarmController
from ..core.gains import Gains
from ..core.obstacles import ObstacleSet, arena_walls, as_obstacle_set
from ..core.runner import Runner, RunnerRecord, SignOnlyDecision, SignOnlyPolicy, World
from ..core.sensing import SensingDetail, SensorModel
from ..io.runlog import RunLog
from .commands import CommandPipeline, PipelineRecord
from .platform import ARENA, GTERNAL, Platform, min_check_distance

__all__ = ["AggregationAdapter", "Backend", "IterationRecord", "record_fields"]

FloatArray = NDArray[np.float64]

#: What the adapter needs from a world (rps session, testbed, or a fake).
Backend = World

SafetyNet = Callable[[FloatArray, FloatArray], FloatArray]


@dataclass
class IterationRecord:
    """One control iteration: what was sensed, decided and sent."""

    t: float
    poses: FloatArray
    detail: SensingDetail
    mode: NDArray[np.int8]
    nominal: FloatArray
    saturated: FloatArray
    sent: FloatArray
    intervened: bool
    min_check_distance: float


class AggregationAdapter:
    """Run the sign-only controller on a backend: :class:`~robotarium_agg.core.runner.Runner`
    composed with the Robotarium's command pipeline and check-distance monitor.

    Parameters
    ----------
    backend : Backend
        The world.
    gains : Gains or sequence of N Gains
    n : int
        Number of robots.
    target : (float, float)
        Position of O [m].
    obstacles : ObstacleSet, optional
        Obstacles and path markers (virtual agents).
    walls : bool
        Add the arena's four walls as obstacles (virtual agents), default True.
    arena : (x_min, x_max, y_min, y_max)
        [m].
    platform : Platform
        Wheel radius, base length, wheel limit and collision rule used by the saturation and the
        check distance (default the GTernal of rps v2, the testbed's robot).
    safety_net : callable, optional
        ``f(commands (2,N), poses (3,N)) -> commands``; off by default (the paper claims
        collision avoidance without it).
    intervention_tol : float
        A step counts as an intervention when the safety net changes any command by more
        than this [m/s or rad/s].
    log : RunLog, optional
        Receives :func:`record_fields` every iteration.
    enter_ring : bool
        Passed to :class:`~robotarium_agg.core.controller.SwarmController`: if True robots keep
        following the switched law inside the target ring instead of stopping there
        (section IV-A's run where agents may enter the ring). Default False (the paper's
        category 1: stop inside ``R_th``).
    controller : object, optional
        A pre-built controller with the :class:`SwarmController` interface used instead of the
        paper's law (e.g. :class:`~robotarium_agg.core.tight_law.TightController`); one with a
        ``near_range`` [m] also gets the measurements of its near sensor, ``step(meas, t, near)``.
    pose_transform, measurement_transform, command_transform : callable, optional
        Fault and sensing seams of :class:`~robotarium_agg.core.runner.SignOnlyPolicy`
        (:mod:`robotarium_agg.core.faults`, the ToF mode): ``f(poses, t)`` before sensing (the
        safety net and the check distance keep the true poses), ``f(meas, t)`` between sensing
        and the controller, ``f(commands, t)`` on the controller's command **before** the wheel
        saturation (what is sent stays wheel-feasible, as a real robot's wheels would make it).
    near_measurement_transform : callable, optional
        ``f(near, t)`` between the near sensor of a ``controller`` with a ``near_range`` and
        that controller (the same seam of :class:`~robotarium_agg.core.runner.SignOnlyPolicy`).
    fast : bool
        The fused small-swarm step (:mod:`robotarium_agg.core.fastpath`) and the command
        pipeline's feasible-command shortcut (default True; bit-identical results). False
        keeps the reference path (``bench/bench_adapter.py`` times both).
    """

    def __init__(self, backend: Backend, gains: Gains | Sequence[Gains], n: int, *,
                 target: tuple[float, float] = (0.0, 0.0), obstacles: ObstacleSet | None = None,
                 walls: bool = True, arena: tuple[float, float, float, float] = ARENA,
                 platform: Platform = GTERNAL, safety_net: SafetyNet | None = None,
                 intervention_tol: float = 1e-3, log: RunLog | None = None,
                 enter_ring: bool = False, controller: Any = None,
                 pose_transform: Callable[[FloatArray, float], FloatArray] | None = None,
                 command_transform: Callable[[FloatArray, float], FloatArray] | None = None,
                 measurement_transform: Callable[[Any, float], Any] | None = None,
                 near_measurement_transform: Callable[[Any, float], Any] | None = None,
                 fast: bool = True) -> None:
        self.backend = backend
        self.gains = gains
        self.n = n
        self.target = target
        self.arena = arena
        self.platform = platform
        self.safety_net = safety_net
        self.log = log
        self.enter_ring = enter_ring
        self.obstacles = as_obstacle_set(obstacles)
        obs = self.obstacles if self.obstacles is not None else ObstacleSet()
        self.world_obstacles = obs + (arena_walls(*arena) if walls else ())
        self.commands = CommandPipeline(platform, safety_net, intervention_tol=intervention_tol,
                                        fast=fast)
        self.policy = SignOnlyPolicy(gains, n, target=target, obstacles=self.world_obstacles,
                                     enter_ring=enter_ring, pipeline=self.commands,
                                     controller=controller, sensing_pose_transform=pose_transform,
                                     measurement_transform=measurement_transform,
                                     near_measurement_transform=near_measurement_transform,
                                     nominal_transform=command_transform, fast=fast)
        self.controller: SwarmController = self.policy.controller
        self.model: SensorModel = self.policy.model
        self.runner = Runner(backend, self.policy, n=n,
                             monitors={"min_check_distance": self._check},
                             log=log, log_fields=None if log is None else self._log_fields)
        self.dt = self.runner.dt
        self.min_check_distance = np.inf

    def _check(self, poses: FloatArray) -> float:
        return min_check_distance(poses, self.platform)

    @property
    def iteration(self) -> int:
        """Iterations so far."""
        return self.runner.iteration

    @property
    def interventions(self) -> int:
        """Iterations in which the safety net intervened."""
        return self.commands.interventions

    @property
    def saturated_steps(self) -> int:
        """Iterations in which the wheel saturation changed a command."""
        return self.commands.saturated_steps

    @property
    def t(self) -> float:
        """Controller time [s]: iterations since the controller started times the time step."""
        return self.runner.t

    @staticmethod
    def _record(r: RunnerRecord) -> IterationRecord:
        d: SignOnlyDecision = r.decision
        pr: PipelineRecord = d.pipeline
        return IterationRecord(r.t, r.poses, d.detail, d.mode, d.nominal, pr.saturated,
                               r.sent, pr.intervened,
                               r.monitored["min_check_distance"])

    def _log_fields(self, r: RunnerRecord) -> dict[str, Any]:
        return record_fields(self._record(r))

    def step(self) -> IterationRecord:
        """One iteration: get poses, sense, decide, saturate, (safety net), send, step."""
        rec = self._record(self.runner.step())
        self.min_check_distance = min(self.min_check_distance, rec.min_check_distance)
        return rec

    def summary_now(self) -> dict[str, Any]:
        """Counts of the current state (for progress lines and the end-of-run summary)."""
        s = self.controller.state
        return {"t": self.t, "home": int((s.mode == HOME).sum()),
                "engaged": int((s.mode == ENGAGED).sum()), "n": self.n,
                "interventions": self.interventions, "saturated_steps": self.saturated_steps,
                "min_check_distance": self.min_check_distance}


def record_fields(rec: IterationRecord) -> dict[str, Any]:
    """Per-iteration log fields."""
    m = rec.detail.measurements
    return dict(t=np.float64(rec.t), poses=rec.poses, mode=rec.mode, nominal=rec.nominal,
                saturated=rec.saturated, sent=rec.sent, intervened=np.bool_(rec.intervened),
                in_fov=m.in_fov, sgn_theta_dot=m.sgn_theta_dot, sgn_delta=m.sgn_delta,
                inside_target=m.inside_target, nearest_distance=rec.detail.distance,
                obstacle_distance=rec.detail.obstacle_distance,
                min_check_distance=np.float64(rec.min_check_distance))
