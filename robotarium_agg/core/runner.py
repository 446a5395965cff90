"""One sense -> decide -> act loop for every world: rps, the testbed, the open plane, test worlds.

A *world* is anything with the backend interface of the Robotarium (robotarium-facts.md §2)::

    time_step: float                      control period [s]
    get_poses() -> (R, N) array           the truth: (3, N) [x; y; theta] in m, m, rad for
                                          unicycles, (2, N) [x; y] in m for single integrators
    set_velocities(commands)              (2, N): [v; w] in m/s, rad/s, or [xdot; ydot] in m/s
    step()                                advance by time_step

(:class:`robotarium_agg.robotarium.rps_compat.RobotariumSession` through the experiment's
backend wrapper, :class:`robotarium_agg.sim.world.OpenPlaneWorld` with exact arcs,
:class:`robotarium_agg.baselines.single_integrator.SingleIntegratorWorld`, the tests' plane
worlds).  A *policy* turns the poses into commands: ``policy.decide(poses, t)`` returns a record
whose ``commands`` attribute is the (2, N) command; the record is the policy's own (what it
sensed and decided, for the log).  :class:`SignOnlyPolicy` is the paper's: sign-only sensing
(sections II-D, II-E) -> :class:`~robotarium_agg.core.controller.SwarmController` (eqs. 2, 6,
20) -> an optional command pipeline (the Robotarium's wheel saturation and safety net, passed in
as a callable so that core never imports :mod:`robotarium_agg.robotarium`).  The baselines'
velocity fields are policies too (:class:`robotarium_agg.baselines.single_integrator.VelocityFieldPolicy`).

:meth:`Runner.step`, one control iteration::

    poses   = world.get_poses()                     copied, checked: shape (R, N), finite
    seen    = pose_transform(poses, t)              optional: sensing noise, pose dropouts
    dec     = policy.decide(seen, t)                policy record, dec.commands (2, N)
    sent    = command_transform(dec.commands, t)    optional: actuation noise, latency, dead robots
    world.set_velocities(sent); world.step()
    monitors[name](poses)                           optional: metrics on the true poses
    log.append(**log_fields(record))                every record_every steps

Seams for fault and noise models (none is implemented here; each is an optional callable,
``None`` costs nothing per step):

* ``pose_transform(poses, t) -> poses``: what the policy is given instead of the truth (sensing
  noise between poses and sensing).  Monitors and the log keep seeing the truth.
* ``SignOnlyPolicy(measurement_transform=f)``, ``f(meas, t) -> SignMeasurements``: between
  sensing and the controller (flipped bits, a latency buffer of past records).  The record it
  returns is validated by :class:`~robotarium_agg.core.sensing.SignMeasurements` itself.
* ``command_transform(commands, t) -> commands``: after the policy and its command pipeline,
  before the world (actuation noise, command latency, dead robots that stop; a dead robot
  stays in the world and is still seen by the others).
* ``SignOnlyPolicy(near_measurement_transform=f)``: the same seam for the tight law's near
  sensor (its own fault state), ``sensing_pose_transform`` (the sensing's input only) and
  ``nominal_transform`` (the controller's command, before the command pipeline).
* Agents that leave the world (no longer seen, stopped):
  :meth:`~robotarium_agg.core.controller.SwarmController.remove`; :class:`SignOnlyPolicy` then
  senses without them (:func:`~robotarium_agg.core.sensing.sense_active`).

Hooks may keep state (a delay line); they are called exactly once per step, in the order above.

Cost: the runner validates the world's poses (shape and finiteness) once per step, at the
boundary, and nothing else; the policy precomputes what does not change (the prepared sensor,
the obstacle set).  Import budget: numpy and the standard library (a submission carries it).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from .controller import SwarmController
from .errors import OptionError, ShapeError, ValueRangeError
from .fastpath import FusedLaw, FusedSensor, fused_supported
from .gains import Gains
from .neighbours import NeighbourList
from .obstacles import ObstacleSet, as_obstacle_set
from .sensing import (
    PreparedSensor,
    SensingDetail,
    SensorModel,
    SignMeasurements,
    prepare,
    sense_active,
    sense_prepared,
    with_measurements,
)
from .validate import as_poses, positive, positive_int

__all__ = [
    "CommandPipeline",
    "Decision",
    "Policy",
    "Runner",
    "RunnerDriven",
    "RunnerRecord",
    "SignOnlyDecision",
    "SignOnlyPolicy",
    "World",
]

FloatArray = NDArray[np.float64]

#: ``f(poses, t) -> poses`` [m, m, rad], ``f(commands, t) -> commands`` [m/s, rad/s]
ArrayTransform = Callable[[FloatArray, float], FloatArray]
#: ``f(meas, t) -> meas``
MeasurementTransform = Callable[[SignMeasurements, float], SignMeasurements]
#: ``f(nominal (2, N), poses (3, N)) -> (commands (2, N), info)``: e.g. the Robotarium's wheel
#: saturation and safety net (:class:`robotarium_agg.robotarium.commands.CommandPipeline`).
CommandPipeline = Callable[[FloatArray, FloatArray], tuple[FloatArray, Any]]


class World(Protocol):
    """The backend interface: rps session, testbed, open plane, or a fake."""

    time_step: float

    def get_poses(self) -> FloatArray: ...

    def set_velocities(self, velocities: FloatArray) -> None: ...

    def step(self) -> None: ...


class Decision(Protocol):
    """What a policy decided in one step: at least the (2, N) command."""

    @property
    def commands(self) -> FloatArray: ...


class Policy(Protocol):
    """Poses (what the runner gives it) and time [s] -> a :class:`Decision`."""

    def decide(self, poses: FloatArray, t: float) -> Any: ...


@dataclass(frozen=True, eq=False)
class RunnerRecord:
    """One iteration of :class:`Runner`.

    Attributes
    ----------
    step : int
        Iteration index (0 first).
    t : float
        Controller time at the start of the iteration, ``step * time_step`` [s].
    poses : (R, N) array
        The world's poses (the truth) before the step, a copy [m, m, rad].
    decision : object
        The policy's record (``decision.commands`` is its (2, N) command).
    sent : (2, N) array
        What was sent to the world (after ``command_transform``; the policy's command when
        there is none, the same array).
    monitored : dict
        ``name -> value`` of the runner's monitors on ``poses`` (empty without monitors).
    """

    step: int
    t: float
    poses: FloatArray
    decision: Any
    sent: FloatArray
    monitored: dict[str, Any]


class Runner:
    """Drive a world with a policy: the one sense -> decide -> act loop (module docstring).

    Parameters
    ----------
    world : World
    policy : Policy
    n : int
        Number of agents; the world's poses must be ``(rows, n)``.
    rows : int
        3 for unicycle poses ``[x; y; theta]``, 2 for single-integrator positions.
    pose_transform, command_transform : callable, optional
        Fault/noise seams, see the module docstring.
    monitors : mapping of name -> callable, optional
        ``f(poses) -> value`` on the true poses after each decision (e.g. the testbed's
        collision-check distance); values land in :attr:`RunnerRecord.monitored`.
    log : RunLog-like, optional
        Anything with ``append(**fields)`` (:class:`robotarium_agg.io.runlog.RunLog`).
    log_fields : callable, optional
        ``f(record) -> dict`` of the fields to log; required with ``log``.
    record_every : int
        Log every this many iterations (iteration 0 first).
    """

    def __init__(self, world: World, policy: Policy, *, n: int, rows: int = 3,
                 pose_transform: ArrayTransform | None = None,
                 command_transform: ArrayTransform | None = None,
                 monitors: Mapping[str, Callable[[FloatArray], Any]] | None = None,
                 log: Any = None, log_fields: Callable[[RunnerRecord], dict[str, Any]] | None = None,
                 record_every: int = 1) -> None:
        self.world = world
        self.policy = policy
        self.n = positive_int(n, "n", minimum=0)
        if rows not in (2, 3):
            raise OptionError(f"rows: expected 3 (unicycle poses) or 2 (positions), got {rows!r}")
        self._shape = (rows, self.n)
        self.dt = positive(getattr(world, "time_step", None), "world.time_step")
        for name, f in (("pose_transform", pose_transform),
                        ("command_transform", command_transform)):
            if f is not None and not callable(f):
                raise OptionError(f"{name}: expected a callable f(array, t) or None, got "
                                  f"{type(f).__name__}")
        self.pose_transform = pose_transform
        self.command_transform = command_transform
        self.monitors = dict(monitors or {})
        if log is not None and log_fields is None:
            raise OptionError("log_fields: expected a callable record -> dict with a log, got None")
        self.log = log
        self.log_fields = log_fields
        self.record_every = positive_int(record_every, "record_every")
        self.iteration = 0

    @property
    def t(self) -> float:
        """Controller time [s]: iterations so far times the time step."""
        return self.iteration * self.dt

    def _poses(self) -> FloatArray:
        poses = np.array(self.world.get_poses(), dtype=np.float64, copy=True)
        if poses.shape != self._shape:
            raise ShapeError(f"world.get_poses(): expected shape {self._shape}, got {poses.shape}")
        if np.count_nonzero(np.isfinite(poses)) != poses.size:
            raise ValueRangeError(f"world.get_poses(): expected finite poses, got "
                                  f"{int(np.count_nonzero(~np.isfinite(poses)))} NaN/inf "
                                  f"at t = {self.t} s")
        return poses

    def step(self) -> RunnerRecord:
        """One iteration (module docstring); returns its record."""
        k = self.iteration
        t = k * self.dt
        poses = self._poses()
        seen = poses if self.pose_transform is None else self.pose_transform(poses.copy(), t)
        decision = self.policy.decide(seen, t)
        sent = decision.commands
        if self.command_transform is not None:
            sent = np.asarray(self.command_transform(sent.copy(), t), dtype=np.float64)
            if sent.shape != (2, self.n):
                raise ShapeError(f"command_transform: expected shape (2, {self.n}), got "
                                 f"{sent.shape}")
        self.world.set_velocities(sent)
        self.world.step()
        monitored = {name: f(poses) for name, f in self.monitors.items()} if self.monitors else {}
        rec = RunnerRecord(k, t, poses, decision, sent, monitored)
        if self.log is not None and k % self.record_every == 0:
            self.log.append(**self.log_fields(rec))  # type: ignore[misc]
        self.iteration = k + 1
        return rec

    def run(self, steps: int, *, callback: Callable[[RunnerRecord], None] | None = None) -> None:
        """``steps`` iterations, calling ``callback(record)`` after each."""
        for _ in range(positive_int(steps, "steps", minimum=0)):
            rec = self.step()
            if callback is not None:
                callback(rec)


class RunnerDriven:
    """Mixin for a simulator that steps one :class:`Runner`, ``self.runner``: its clock."""

    runner: Runner

    @property
    def steps(self) -> int:
        """Steps taken."""
        return self.runner.iteration

    @property
    def t(self) -> float:
        """Simulated time [s], ``steps * dt``."""
        return self.runner.t


# --------------------------------------------------------------------------------------------
# The paper's policy: sign-only sensing -> switched law -> (command pipeline)
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class SignOnlyDecision:
    """One decision of :class:`SignOnlyPolicy`.

    Attributes
    ----------
    detail : SensingDetail
        The measurements (``detail.measurements``, after any ``measurement_transform``: what
        the controller saw) and the ground truth behind them (for logs only).
    min_pair : float
        Smallest distance between two agents in the world [m], from the sensing's own
        neighbour search (NaN unless the policy tracks it; of the poses the policy was given).
    nominal : (2, N) array
        The controller's command ``[v; u]`` [m/s, rad/s] (eqs. 2, 6, 20).
    commands : (2, N) array
        After the command pipeline (``nominal`` itself without one).
    mode : (N,) int8 array
        The controller's modes after the step (a copy).
    pipeline : object
        What the command pipeline returned beside the commands (None without one).
    """

    detail: SensingDetail
    min_pair: float
    nominal: FloatArray
    commands: FloatArray
    mode: NDArray[np.int8]
    pipeline: Any = None


class SignOnlyPolicy:
    """The paper's controller as a policy: it sees only :class:`SignMeasurements`.

    Parameters
    ----------
    gains : Gains or sequence of N Gains
    n : int
    target : (float, float)
        O [m].
    obstacles : ObstacleSet, optional
        Static obstacles and walls (virtual agents, section III-C).
    enter_ring : bool
        See :class:`~robotarium_agg.core.controller.SwarmController`.
    sensing_method : {"auto", "pairs", "kdtree"}
    track_min_pair : bool
        Also compute the minimum pair distance from the sensing's neighbour search (one search
        per step serves both, :func:`~robotarium_agg.core.sensing.sense_prepared`).
    remove_within : float, optional
        Agents that come within this distance of O [m] leave the world
        (:meth:`~robotarium_agg.core.controller.SwarmController.remove`): they stop, and nobody
        sees them any more.  Decided from this step's sensing, before the controller acts.
    pipeline : CommandPipeline, optional
        ``f(nominal, poses) -> (commands, info)`` after the controller.
    measurement_transform : callable, optional
        ``f(meas, t) -> SignMeasurements`` between sensing and the controller.
    neighbour_skin : float or None
        With the k-d tree method: keep the pairs within ``(1 + neighbour_skin) max(d_c)`` in a
        neighbour list across steps (:class:`~robotarium_agg.core.neighbours.NeighbourList`,
        bit-identical results); None builds a tree every step (the reference method).  A
        controller's near sensor gets a list of its own (its range, the same relative skin).
        Not used while some agents have left the world.
    sensing_pose_transform : callable, optional
        ``f(poses, t) -> poses`` applied to the sensing's input only (the command pipeline, e.g.
        a safety net, keeps the poses the runner gave).  The runner's ``pose_transform``, by
        contrast, changes what the whole policy sees.
    nominal_transform : callable, optional
        ``f(commands, t) -> commands`` on the controller's command, before the command pipeline
        (so that, e.g., the wheel saturation still bounds what is sent; the decision's
        ``nominal`` is the transformed command).  The runner's ``command_transform`` acts after
        the pipeline.
    speed_recovery : {"eq20", "authors"}
        Free-mode speed recovery of the :class:`SwarmController` built here.
    controller : object, optional
        A pre-built controller with the :class:`SwarmController` interface (``step(meas, t)``,
        ``state``, ``reset``; ``remove`` and ``removed`` needed for ``remove_within``) instead
        of the paper's law, e.g. :class:`~robotarium_agg.core.tight_law.TightController`.  If
        it has a ``near_range`` [m] (and ``near_half_angle`` [rad]) it also receives the
        measurements of that near sensor (:func:`~robotarium_agg.core.tight_law.near_sensor`,
        a second sensing pass; not passed through ``measurement_transform``),
        ``step(meas, t, near)``.
    near_measurement_transform : callable, optional
        ``f(near, t) -> SignMeasurements`` between the near sensor and the controller (its own
        fault state, e.g. a second delay line); only used with such a controller.
    fast : bool
        Use the fused small-swarm step of :mod:`~robotarium_agg.core.fastpath` where it
        applies (default True): the all-pairs sensing (``sensing_method="pairs"``, or
        ``"auto"`` up to 150 agents; a near sensor's too) and, at any N, for a :class:`SwarmController` fed by the
        sensing itself (no ``measurement_transform``, nobody removed), the law.  Bit-identical
        results; False keeps the reference path (sensing functions and
        :meth:`SwarmController.step`) everywhere.
    """

    def __init__(self, gains: Gains | Sequence[Gains], n: int, *,
                 target: tuple[float, float] = (0.0, 0.0), obstacles: ObstacleSet | None = None,
                 enter_ring: bool = False, sensing_method: str = "auto",
                 track_min_pair: bool = False, remove_within: float | None = None,
                 pipeline: CommandPipeline | None = None,
                 measurement_transform: MeasurementTransform | None = None,
                 speed_recovery: str = "eq20", controller: Any = None,
                 neighbour_skin: float | None = None,
                 sensing_pose_transform: ArrayTransform | None = None,
                 nominal_transform: ArrayTransform | None = None,
                 near_measurement_transform: MeasurementTransform | None = None,
                 fast: bool = True) -> None:
        if sensing_method not in ("auto", "pairs", "kdtree"):
            raise OptionError(f"sensing_method: expected one of 'auto', 'pairs', 'kdtree', got "
                              f"{sensing_method!r}")
        if controller is None:
            controller = SwarmController(gains, n, enter_ring=enter_ring,
                                         speed_recovery=speed_recovery)
        self.controller: Any = controller
        self.n = positive_int(n, "n", minimum=0)
        self._removable = hasattr(self.controller, "remove")
        if remove_within is not None and not self._removable:
            raise OptionError(f"remove_within: the controller ({type(self.controller).__name__}) "
                              f"has no remove(); expected a SwarmController")
        self.model = SensorModel.from_gains(gains, target=target)
        # validated and broadcast once: the per-step path does no re-validation
        self.prepared = prepare(self.model, self.n)
        self.near_prepared: PreparedSensor | None = None
        near_range = getattr(self.controller, "near_range", None)
        if near_range is not None:
            from .tight_law import near_sensor  # lazy: only the tight law's bundles carry it
            self.near_prepared = prepare(near_sensor(self.model, near_range,
                                                     controller.near_half_angle), self.n)
        # pairs within d_c + skin, reused across steps (bit-identical to a tree per step)
        self.neighbours: NeighbourList | None = None
        #: the near sensor's own list (its radius, the same relative skin)
        self.near_neighbours: NeighbourList | None = None
        if neighbour_skin is not None:
            skin = positive(neighbour_skin, "neighbour_skin")
            self.neighbours = NeighbourList(self.prepared.d_c_max,
                                            skin * max(self.prepared.d_c_max, 1e-9))
            if self.near_prepared is not None:
                r_near = self.near_prepared.d_c_max
                self.near_neighbours = NeighbourList(r_near, skin * max(r_near, 1e-9))
        obstacles = as_obstacle_set(obstacles)
        self.obstacles = obstacles if obstacles is not None and len(obstacles) else None
        self.sensing_method = sensing_method
        self.track_min_pair = bool(track_min_pair)
        self.remove_within = (None if remove_within is None
                              else positive(remove_within, "remove_within"))
        self.pipeline = pipeline
        self.measurement_transform = measurement_transform
        self.sensing_pose_transform = sensing_pose_transform
        self.nominal_transform = nominal_transform
        self.near_measurement_transform = near_measurement_transform
        # the fused step: everything it needs precomputed here, buffers allocated once
        self.fast = bool(fast)
        self._fused_sensor: FusedSensor | None = None
        self._fused_law: FusedLaw | None = None
        pairs = sensing_method == "pairs" or (sensing_method == "auto" and self.n <= 150)
        #: the near sensor's fused step (a controller with a near sensor, all pairs)
        self._near_fused_sensor: FusedSensor | None = None
        if self.fast and pairs and fused_supported(self.n, self.obstacles):
            self._fused_sensor = FusedSensor(self.prepared, self.obstacles)
            if self.near_prepared is not None:
                self._near_fused_sensor = FusedSensor(self.near_prepared, self.obstacles)
        if self.fast and type(self.controller) is SwarmController and self.n:
            self._fused_law = FusedLaw(self.controller)
        #: a replacement of the neighbour-list sensing without obstacles (``sense(poses,
        #: min_pair) -> (detail, min_pair)``, the same records), e.g. the simulator's
        #: compiled one (``robotarium_agg.sim.numba_path.ListedSensor``)
        self.listed_sensor: Any = None
        #: the same for the near sensor (its own list, :attr:`near_neighbours`)
        self.near_listed_sensor: Any = None

    def decide(self, poses: FloatArray, t: float) -> SignOnlyDecision:
        """Sense, (remove), decide, (pipeline) at time ``t`` [s]; ``poses`` (3, N) float64."""
        c = self.controller
        seen = (poses if self.sensing_pose_transform is None
                else as_poses(self.sensing_pose_transform(poses.copy(), t),
                              "sensing_pose_transform", self.n))
        if self._removable and c.n_removed:
            detail, min_pair = sense_active(seen, self.prepared, ~c.removed, self.obstacles,
                                            method=self.sensing_method,
                                            min_pair=self.track_min_pair)
        elif self._fused_sensor is not None:
            detail, min_pair = self._fused_sensor.sense(seen, min_pair=self.track_min_pair)
        elif self.listed_sensor is not None:
            detail, min_pair = self.listed_sensor.sense(seen, self.track_min_pair)
        else:
            detail, min_pair = sense_prepared(seen, self.prepared, self.obstacles,
                                              method=self.sensing_method,
                                              min_pair=self.track_min_pair,
                                              neighbours=self.neighbours)
        if self.remove_within is not None:
            leaving = ~c.removed & (detail.R <= self.remove_within)
            if leaving.any():
                c.remove(leaving, t)
        meas = detail.measurements
        if self.measurement_transform is not None:
            meas = _checked(self.measurement_transform(meas, t), "measurement_transform")
            detail = with_measurements(detail, meas)
        if (self._fused_law is not None and self.measurement_transform is None
                and not c.n_removed):
            nominal = self._fused_law.step(meas, t)   # meas straight from the sensing
        elif self.near_prepared is None:
            nominal = c.step(meas, t)
        else:
            if self._removable and c.n_removed:
                near, _ = sense_active(seen, self.near_prepared, ~c.removed, self.obstacles,
                                       method=self.sensing_method)
            elif self._near_fused_sensor is not None:
                near, _ = self._near_fused_sensor.sense(seen, min_pair=False)
            elif self.near_listed_sensor is not None:
                near, _ = self.near_listed_sensor.sense(seen, False)
            else:
                near, _ = sense_prepared(seen, self.near_prepared, self.obstacles,
                                         method=self.sensing_method,
                                         neighbours=self.near_neighbours)
            near_meas = near.measurements
            if self.near_measurement_transform is not None:
                near_meas = _checked(self.near_measurement_transform(near_meas, t),
                                     "near_measurement_transform")
            nominal = c.step(meas, t, near_meas)
        if self.nominal_transform is not None:
            nominal = np.asarray(self.nominal_transform(nominal.copy(), t), dtype=np.float64)
        commands, info = (nominal, None) if self.pipeline is None else self.pipeline(nominal, poses)
        return SignOnlyDecision(detail, min_pair, nominal, commands, c.state.mode.copy(), info)


def _checked(meas: Any, name: str) -> SignMeasurements:
    if not isinstance(meas, SignMeasurements):
        raise ShapeError(f"{name}: expected SignMeasurements, got {type(meas).__name__}")
    return meas


