"""Fault and noise models for the sign-only swarm, one place, seeded.

Every model is a small frozen dataclass with validated parameters (a bad one raises
:class:`~robotarium_agg.core.errors.ValueRangeError` naming it).  A model is *applied* to a run
with :meth:`bind` ``(n, rng)``, which returns the stateful :class:`FaultHooks` of that run: up to
three callables that plug into the runner's seams (:mod:`robotarium_agg.core.runner`)::

    poses  --pose_transform(poses, t)-->  sensing (sections II-D, II-E)
           --measurement_transform(meas, t)-->  SwarmController (eqs. 2, 6, 20)
           --command_transform(commands, t)-->  world

The controller still sees only :class:`~robotarium_agg.core.sensing.SignMeasurements`; the
models corrupt what it is given (or what it commands), never widen it.  All randomness comes from
the injected ``numpy.random.Generator``: the same seed gives the same corruption.  Probabilities
are **per agent per control step** (so they depend on the step: 0.05 s on the open plane,
0.033 s in rps); draws are independent across agents, steps and bits.

Models
------
:class:`SignFlips`
    Each of the four bits flipped with its own probability: ``sgn theta_dot``, the in-cone bit,
    ``sgn delta``, the in-ring bit.  A flipped in-cone bit that turns "nothing" into "something"
    gets a fair random ``sgn delta`` (nothing is there to give it a side); a flipped one that
    hides a neighbour sets ``sgn delta`` to 0 (the record's convention).  A ``sgn delta`` flip
    acts only where something is in the cone (elsewhere the bit does not exist).
:class:`ConeDetection`
    In-cone false negatives (a neighbour in the cone is missed) and false positives (an empty
    cone reports a detection, random side), the error model of a detector rather than of a bit.
:class:`PoseNoise`
    Gaussian noise on the poses the sensing is computed from: position [m] per axis, heading
    [rad].  The world, the metrics and the collision counts keep the true poses.
:class:`ActuationNoise`
    Each commanded ``v`` and ``omega`` multiplied by ``1 + N(0, relative^2)``, plus optional
    additive ``N(0, sigma_v^2)`` [m/s] and ``N(0, sigma_w^2)`` [rad/s]; ``v`` is kept >= 0
    (the law never reverses, a noisy motor does not make it).
:class:`SpeedSpread`
    Heterogeneous peak speeds ``v_bar_i`` across agents, ``+/- spread`` around a centre chosen so
    that the fastest possible agent has the base gains' ``v_max``: ``v_bar_i = v_c (1 + spread
    u_i)``, ``u_i ~ U(-1, 1)``, ``v_c = v_max / (1 + spread)``.  Every agent's gains carry the
    swarm's ``v_bar = max_i v_bar_i`` (Remark 2), so (8) and (9) keep holding with the base ``k``
    and ``lam``.  It changes the gains, not a seam (:meth:`SpeedSpread.gains`).
:class:`Latency`
    The controller acts on the measurements of ``steps`` control steps ago (a delay line between
    sensing and acting; the controller's clock is not delayed).  Before ``steps`` measurements
    exist it repeats the first one.
:class:`DeadRobots`
    A fraction of the robots, chosen at random, is dead from ``t = 0``: their commands are zero
    for the whole run.  **They stay in the world and are seen** by the others' sensors (pose cone
    and ToF rays alike): a dead robot is still a body on the floor, so the others must avoid it.
    They count in the collision check; the aggregation metrics of a run are taken over the live
    robots (:attr:`FaultHooks.alive`), since a dead robot cannot join an aggregate.

:func:`bind_all` composes several models in the given order (each gets its own child generator).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol, TypeVar

import numpy as np
from numpy.typing import NDArray

from .errors import OptionError, ValueRangeError
from .gains import Gains
from .runner import ArrayTransform, MeasurementTransform
from .sensing import SignMeasurements
from .validate import positive_int

__all__ = [
    "FAULTS",
    "NONE",
    "ActuationNoise",
    "ConeDetection",
    "DeadRobots",
    "Fault",
    "FaultHooks",
    "FaultKind",
    "Latency",
    "PoseNoise",
    "SignFlips",
    "SpeedSpread",
    "bind_all",
]

FloatArray = NDArray[np.float64]


def _probability(value: object, name: str) -> float:
    try:
        p = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        raise ValueRangeError(f"{name}: expected a probability in [0, 1], got {value!r}") from exc
    if not (math.isfinite(p) and 0.0 <= p <= 1.0):
        raise ValueRangeError(f"{name}: expected a probability in [0, 1], got {value!r}")
    return p


def _nonneg(value: object, name: str, unit: str) -> float:
    try:
        x = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        raise ValueRangeError(f"{name}: expected a finite number >= 0 {unit}, got {value!r}") from exc
    if not (math.isfinite(x) and x >= 0.0):
        raise ValueRangeError(f"{name}: expected a finite number >= 0 {unit}, got {value!r}")
    return x


def _check_rng(rng: object) -> np.random.Generator:
    if not isinstance(rng, np.random.Generator):
        raise OptionError(f"rng: expected a numpy.random.Generator, got {type(rng).__name__}")
    return rng


@dataclass
class FaultHooks:
    """A fault bound to one run: the seams it fills (``None`` = untouched) and who is alive.

    Attributes
    ----------
    pose_transform : callable or None
        ``f(poses (3, N), t) -> poses`` before sensing.
    measurement_transform : callable or None
        ``f(meas, t) -> SignMeasurements`` between sensing and the controller.
    command_transform : callable or None
        ``f(commands (2, N), t) -> commands`` between the controller and the world.
    alive : (N,) bool array
        False for robots that are dead (:class:`DeadRobots`); all True otherwise.
    """

    pose_transform: ArrayTransform | None = None
    measurement_transform: MeasurementTransform | None = None
    command_transform: ArrayTransform | None = None
    alive: NDArray[np.bool_] = field(default_factory=lambda: np.ones(0, dtype=bool))


class Fault(Protocol):
    """A fault model: frozen parameters, :meth:`bind` to a run."""

    def bind(self, n: int, rng: np.random.Generator) -> FaultHooks: ...


def _meas(sgn_theta_dot: NDArray[np.int8], in_fov: NDArray[np.bool_], sgn_delta: NDArray[np.int8],
          inside: NDArray[np.bool_]) -> SignMeasurements:
    # valid by construction (the models keep sgn theta_dot and a detection's side in {-1, +1},
    # and sgn delta is 0 exactly where nothing is in the cone), so the record is built without
    # the public constructor's checks and copies (tests/test_faults.py validates every model's
    # output through that constructor)
    return SignMeasurements._trusted(sgn_theta_dot, in_fov,
                                     np.where(in_fov, sgn_delta, 0).astype(np.int8), inside)


def _random_side(rng: np.random.Generator, n: int) -> NDArray[np.int8]:
    return np.where(rng.random(n) < 0.5, -1, 1).astype(np.int8)


@dataclass(frozen=True, kw_only=True)
class SignFlips:
    """Per-bit flips of the sign measurements, each with its own probability per step.

    Parameters
    ----------
    theta_dot, in_cone, sgn_delta, in_ring : float
        Probability in [0, 1] that the bit ``sgn theta_dot``, the in-cone bit, ``sgn delta``
        (only where something is in the cone) or the in-ring bit is inverted, per agent per step.
    """

    theta_dot: float = 0.0
    in_cone: float = 0.0
    sgn_delta: float = 0.0
    in_ring: float = 0.0

    def __post_init__(self) -> None:
        for name in ("theta_dot", "in_cone", "sgn_delta", "in_ring"):
            object.__setattr__(self, name, _probability(getattr(self, name), name))

    def apply(self, meas: SignMeasurements, rng: np.random.Generator) -> SignMeasurements:
        """The measurements with bits flipped (draws ``4 N`` uniforms from ``rng``)."""
        n = meas.n
        u = rng.random((4, n))
        std = np.where(u[0] < self.theta_dot, -meas.sgn_theta_dot, meas.sgn_theta_dot)
        flip_cone = u[1] < self.in_cone
        fov = meas.in_fov ^ flip_cone
        side = _random_side(rng, n)
        sd = np.where(flip_cone & fov, side, meas.sgn_delta)     # appeared: a random side
        sd = np.where(fov & (u[2] < self.sgn_delta), -sd, sd)
        inside = meas.inside_target ^ (u[3] < self.in_ring)
        return _meas(std.astype(np.int8), fov, sd.astype(np.int8), inside)

    def bind(self, n: int, rng: np.random.Generator) -> FaultHooks:
        rng = _check_rng(rng)
        return FaultHooks(measurement_transform=lambda m, t: self.apply(m, rng),
                          alive=np.ones(positive_int(n, "n", minimum=0), dtype=bool))


@dataclass(frozen=True, kw_only=True)
class ConeDetection:
    """Errors of the in-cone detector.

    Parameters
    ----------
    false_negative : float
        Probability that a neighbour inside the cone is missed (reported as an empty cone).
    false_positive : float
        Probability that an empty cone reports a detection (with a fair random ``sgn delta``).
    """

    false_negative: float = 0.0
    false_positive: float = 0.0

    def __post_init__(self) -> None:
        for name in ("false_negative", "false_positive"):
            object.__setattr__(self, name, _probability(getattr(self, name), name))

    def apply(self, meas: SignMeasurements, rng: np.random.Generator) -> SignMeasurements:
        """The measurements with missed and phantom detections (``2 N`` uniforms + ``N`` sides)."""
        n = meas.n
        u = rng.random((2, n))
        missed = meas.in_fov & (u[0] < self.false_negative)
        phantom = ~meas.in_fov & (u[1] < self.false_positive)
        fov = (meas.in_fov & ~missed) | phantom
        sd = np.where(phantom, _random_side(rng, n), meas.sgn_delta)
        return _meas(meas.sgn_theta_dot, fov, sd.astype(np.int8), meas.inside_target)

    def bind(self, n: int, rng: np.random.Generator) -> FaultHooks:
        rng = _check_rng(rng)
        return FaultHooks(measurement_transform=lambda m, t: self.apply(m, rng),
                          alive=np.ones(positive_int(n, "n", minimum=0), dtype=bool))


@dataclass(frozen=True, kw_only=True)
class PoseNoise:
    """Gaussian noise on the poses before sensing.

    Parameters
    ----------
    sigma_position : float
        Standard deviation of the noise on x and on y [m] (independent).
    sigma_heading : float
        Standard deviation of the noise on the heading [rad] (wrapped to (-pi, pi]).
    """

    sigma_position: float = 0.0
    sigma_heading: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "sigma_position",
                           _nonneg(self.sigma_position, "sigma_position", "m"))
        object.__setattr__(self, "sigma_heading", _nonneg(self.sigma_heading, "sigma_heading", "rad"))

    def apply(self, poses: FloatArray, rng: np.random.Generator) -> FloatArray:
        """Noisy copy of ``poses`` (3, N) [m, m, rad] (``3 N`` normals from ``rng``)."""
        p = np.array(poses, dtype=np.float64, copy=True)
        z = rng.standard_normal(p.shape)
        p[:2] += self.sigma_position * z[:2]
        a = p[2] + self.sigma_heading * z[2]
        w = np.mod(a + np.pi, 2 * np.pi) - np.pi
        p[2] = np.where(w == -np.pi, np.pi, w)
        return p

    def bind(self, n: int, rng: np.random.Generator) -> FaultHooks:
        rng = _check_rng(rng)
        return FaultHooks(pose_transform=lambda p, t: self.apply(p, rng),
                          alive=np.ones(positive_int(n, "n", minimum=0), dtype=bool))


@dataclass(frozen=True, kw_only=True)
class ActuationNoise:
    """Noise on the executed commands.

    Parameters
    ----------
    relative : float
        Standard deviation of the multiplicative factor ``1 + N(0, relative^2)`` applied to ``v``
        and to ``omega`` independently (dimensionless).
    sigma_v : float
        Additive noise on ``v`` [m/s].
    sigma_w : float
        Additive noise on ``omega`` [rad/s].
    """

    relative: float = 0.0
    sigma_v: float = 0.0
    sigma_w: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "relative", _nonneg(self.relative, "relative", "(fraction)"))
        object.__setattr__(self, "sigma_v", _nonneg(self.sigma_v, "sigma_v", "m/s"))
        object.__setattr__(self, "sigma_w", _nonneg(self.sigma_w, "sigma_w", "rad/s"))

    def apply(self, commands: FloatArray, rng: np.random.Generator) -> FloatArray:
        """Noisy copy of ``commands`` (2, N) ``[v; omega]`` [m/s, rad/s] (``4 N`` normals)."""
        c = np.array(commands, dtype=np.float64, copy=True)
        z = rng.standard_normal((4, c.shape[1]))
        c = c * (1.0 + self.relative * z[:2])
        c[0] += self.sigma_v * z[2]
        c[1] += self.sigma_w * z[3]
        c[0] = np.maximum(c[0], 0.0)
        return c

    def bind(self, n: int, rng: np.random.Generator) -> FaultHooks:
        rng = _check_rng(rng)
        return FaultHooks(command_transform=lambda c, t: self.apply(c, rng),
                          alive=np.ones(positive_int(n, "n", minimum=0), dtype=bool))


@dataclass(frozen=True, kw_only=True)
class SpeedSpread:
    """Heterogeneous peak speeds within Remark 2 (module docstring).

    Parameters
    ----------
    spread : float
        Half-width of the spread as a fraction, in [0, 1): ``v_bar_i = v_c (1 + spread u_i)``.
    """

    spread: float = 0.0

    def __post_init__(self) -> None:
        s = _nonneg(self.spread, "spread", "(fraction)")
        if s >= 1.0:
            raise ValueRangeError(f"spread: expected a fraction in [0, 1), got {self.spread!r}")
        object.__setattr__(self, "spread", s)

    def speeds(self, base: Gains, n: int, rng: np.random.Generator) -> FloatArray:
        """The peak speeds ``v_bar_i`` (N,) [m/s], all in ``(0, base.v_max]`` (``N`` uniforms)."""
        n = positive_int(n, "n", minimum=0)
        u = _check_rng(rng).uniform(-1.0, 1.0, n)
        return base.v_max / (1.0 + self.spread) * (1.0 + self.spread * u)

    def gains(self, base: Gains, n: int, rng: np.random.Generator) -> list[Gains]:
        """Per-agent gains: ``base`` with ``v_max = v_bar_i`` and the swarm's ``v_bar`` (Remark 2).

        With ``spread = 0`` every agent gets ``base`` itself.
        """
        if self.spread == 0.0:
            positive_int(n, "n", minimum=0)
            _check_rng(rng)
            return [base] * n
        v = self.speeds(base, n, rng)
        v_bar = float(v.max()) if n else base.v_max
        return [base.replace(v_max=float(vi), v_bar=v_bar) for vi in v]

    def bind(self, n: int, rng: np.random.Generator) -> FaultHooks:
        """No seam: the spread lives in the gains (:meth:`gains`)."""
        _check_rng(rng)
        return FaultHooks(alive=np.ones(positive_int(n, "n", minimum=0), dtype=bool))


@dataclass(frozen=True, kw_only=True)
class Latency:
    """The controller acts on the measurements of ``steps`` control steps ago.

    Parameters
    ----------
    steps : int
        Delay k >= 0 in control steps (k * dt seconds).
    """

    steps: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "steps", positive_int(self.steps, "steps", minimum=0))

    def bind(self, n: int, rng: np.random.Generator) -> FaultHooks:
        _check_rng(rng)
        k = self.steps
        buf: deque[SignMeasurements] = deque(maxlen=k + 1)

        def delayed(meas: SignMeasurements, t: float) -> SignMeasurements:
            if not buf:  # before k measurements exist: the first one, repeated
                buf.extend([meas] * k)
            buf.append(meas)
            return buf[0]

        return FaultHooks(measurement_transform=delayed if k else None,
                          alive=np.ones(positive_int(n, "n", minimum=0), dtype=bool))


@dataclass(frozen=True, kw_only=True)
class DeadRobots:
    """A fraction of the robots dead from the start: stopped, still in the world, still seen.

    Parameters
    ----------
    fraction : float
        In [0, 1]; ``round(fraction * N)`` robots, chosen uniformly without replacement.
    """

    fraction: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "fraction", _probability(self.fraction, "fraction"))

    def choose(self, n: int, rng: np.random.Generator) -> NDArray[np.bool_]:
        """The (N,) mask of dead robots (one permutation drawn from ``rng``)."""
        n = positive_int(n, "n", minimum=0)
        dead = np.zeros(n, dtype=bool)
        dead[_check_rng(rng).permutation(n)[:round(self.fraction * n)]] = True
        return dead

    def bind(self, n: int, rng: np.random.Generator) -> FaultHooks:
        dead = self.choose(n, rng)

        def stop(commands: FloatArray, t: float) -> FloatArray:
            commands[:, dead] = 0.0
            return commands

        return FaultHooks(command_transform=stop if dead.any() else None, alive=~dead)


_X = TypeVar("_X")


def _chain(fs: Sequence[Callable[[_X, float], _X] | None]) -> Callable[[_X, float], _X] | None:
    live = [f for f in fs if f is not None]
    if not live:
        return None
    if len(live) == 1:
        return live[0]

    def chained(x: _X, t: float) -> _X:
        for f in live:
            x = f(x, t)
        return x

    return chained


def bind_all(faults: Sequence[Fault], n: int, rng: np.random.Generator) -> FaultHooks:
    """Bind several faults to one run, applied in order; each draws from its own child generator.

    The children come from ``rng.spawn(len(faults))``, so adding a fault does not change the
    draws of the others.  ``alive`` is the intersection.
    """
    rng = _check_rng(rng)
    n = positive_int(n, "n", minimum=0)
    hooks = [f.bind(n, child) for f, child in zip(faults, rng.spawn(len(faults)))]
    alive = np.ones(n, dtype=bool)
    for h in hooks:
        alive &= h.alive
    return FaultHooks(
        pose_transform=_chain([h.pose_transform for h in hooks]),
        measurement_transform=_chain([h.measurement_transform for h in hooks]),
        command_transform=_chain([h.command_transform for h in hooks]),
        alive=alive)


# --------------------------------------------------------------------------------------------
# The fault kinds of the robustness studies (open plane and Robotarium): level -> models
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class FaultKind:
    """One axis of the study: a fault model as a function of its level.

    ``faults(level, gains)`` builds the models; ``spread`` is set for the speed spread (a change
    of gains rather than a seam).  ``levels`` are the full study's non-zero levels, ``quick`` the
    quick study's; ``unit`` names the level's unit.
    """

    name: str
    description: str
    unit: str
    levels: tuple[float, ...]
    quick: tuple[float, ...]
    faults: Callable[[float, Gains], list[Fault]]
    spread: bool = False


_P = (0.01, 0.02, 0.05, 0.1, 0.2, 0.3)


def _flips(**which: bool) -> Callable[[float, Gains], list[Fault]]:
    return lambda lv, g: [SignFlips(**{k: lv for k in which})]


#: The fault kinds, by name.
FAULTS: dict[str, FaultKind] = {k.name: k for k in (
    FaultKind("flip_theta_dot", "sgn(theta_dot) flipped with probability p per step", "p",
              _P, (0.02, 0.1, 0.3), _flips(theta_dot=True)),
    FaultKind("flip_in_cone", "in-cone bit flipped with probability p per step", "p",
              _P, (0.02, 0.1, 0.3), _flips(in_cone=True)),
    FaultKind("flip_sgn_delta", "sgn(delta) flipped with probability p per step", "p",
              _P, (0.02, 0.1, 0.3), _flips(sgn_delta=True)),
    FaultKind("flip_in_ring", "in-ring bit flipped with probability p per step", "p",
              _P, (0.02, 0.1, 0.3), _flips(in_ring=True)),
    FaultKind("flip_all", "all four bits flipped, each with probability p per step", "p",
              _P, (0.02, 0.1, 0.3),
              _flips(theta_dot=True, in_cone=True, sgn_delta=True, in_ring=True)),
    FaultKind("cone_false_negative", "neighbour in the cone missed with probability p", "p",
              (0.01, 0.02, 0.05, 0.1, 0.2, 0.5), (0.02, 0.05, 0.2),
              lambda lv, g: [ConeDetection(false_negative=lv)]),
    FaultKind("cone_false_positive", "empty cone reports a detection with probability p", "p",
              _P, (0.02, 0.1, 0.3), lambda lv, g: [ConeDetection(false_positive=lv)]),
    FaultKind("pose_position", "Gaussian position noise before sensing, sigma = level * d_phi",
              "sigma / d_phi", (0.02, 0.05, 0.1, 0.2, 0.5, 1.0), (0.05, 0.2, 1.0),
              lambda lv, g: [PoseNoise(sigma_position=lv * g.d_phi)]),
    FaultKind("pose_heading", "Gaussian heading noise before sensing", "sigma [rad]",
              (0.02, 0.05, 0.1, 0.2, 0.5, 1.0), (0.05, 0.2, 1.0),
              lambda lv, g: [PoseNoise(sigma_heading=lv)]),
    FaultKind("actuation", "v and omega each times 1 + N(0, level^2)", "relative sigma",
              (0.05, 0.1, 0.2, 0.3, 0.5, 1.0), (0.1, 0.3, 1.0),
              lambda lv, g: [ActuationNoise(relative=lv)]),
    FaultKind("speed_spread", "peak speeds spread +/- level around v_max / (1 + level)",
              "fraction", (0.05, 0.1, 0.2, 0.3, 0.5, 0.8), (0.1, 0.3, 0.8),
              lambda lv, g: [], spread=True),
    FaultKind("latency", "controller acts on the measurements of k steps ago", "k [steps]",
              (1.0, 2.0, 5.0, 10.0, 20.0, 40.0), (2.0, 10.0, 40.0),
              lambda lv, g: [Latency(steps=int(lv))]),
    FaultKind("dead", "fraction of robots dead from t = 0 (stopped, still seen)", "fraction",
              (0.02, 0.05, 0.1, 0.2, 0.3, 0.5), (0.05, 0.1, 0.3),
              lambda lv, g: [DeadRobots(fraction=lv)]),
)}
NONE = "none"
