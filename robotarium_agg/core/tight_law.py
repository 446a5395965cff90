"""A tighter sign-only aggregation law (ours): brake in two stages, creep, stop close.

The paper's engaged agents (eq. 6) brake to ``v = 0`` as soon as anything enters the cone at
``d_c`` and then spin in place, so they rest about ``d_c - v^2 / (2 lam)`` (1.5-2 m at paper
scale) from their neighbours.  Our law keeps the paper's measurements and adds one threshold on
the same sensor:

* ``meas``: the paper's sign measurements at range ``d_c`` (sgn theta_dot, in-cone bit, sgn
  delta of the closest, in-ring bit);
* ``near``: the same kind of in-cone bit (and sgn delta of the closest) at a shorter range
  ``d_b`` (``d_phi < d_b < d_c``) over a cone of half-angle ``pi / 2`` (the paper's own upper
  bound on ``delta_c``, section II-A), i.e. the paper's sensor with ``(d_c, delta_c)`` replaced
  by ``(d_b, pi / 2)``.  The wider near cone is what catches two agents homing side by side:
  both head for O, so they converge like ``d ~ R``, and each sees the other at a bearing of
  ``pi/2 - d / (2 R)``, inside ``pi/2`` but outside the paper's 85 deg (with 85 deg we measured a
  pair at 0.487 m < d_phi at N = 200).

No positions, distances or communication.  Modes, per agent:

``FREE``     nothing in the cone within ``d_c``: the paper's free law, ``u = kappa sgn(theta_dot)``
             (eq. 2), speed recovering by eq. (20);
``CAUTION``  something within ``d_c`` but nothing within ``d_b``: keep homing,
             ``u = kappa sgn(theta_dot)``, and brake at ``lam`` (eq. 6's ramp) down to the creep
             speed ``v_c`` instead of 0: ``v = max(v(t_e) - lam (t - t_e), v_c)``;
``BLOCKED``  something within ``d_b``: the paper's engaged steering ``u = beta sgn(theta_dot)
             - k sgn(delta_ij)`` (eq. 6) at ``v = 0``, with ``delta_ij`` the bearing of the
             closest agent in the **near** cone (turn away in place from what blocks).

Why the near cone's sgn delta (the deadlock of N = 200, seed 1, in the compactness study): an
earlier version steered BLOCKED agents with the far cone's sgn delta.  Two agents homing side by
side 0.749 m apart, 95 m from O, saw each other at bearings of about +-89.8 deg: inside the near
cone (pi/2), outside the far one (85 deg).  The far cone held nothing, so sgn delta = 0 and
``u = beta sgn(theta_dot)``: each kept its heading on O with ``v = 0`` (one of them flickered
between BLOCKED and FREE at the 90 deg edge, and eq. (20) restarts from ``v(t_f) = 0`` on
every entry).  Neither moved for the rest of the run (ratio 17.95 instead of about 3.2).  With
the near cone's sgn delta the blocked agent turns away at ``k - beta`` and the pair unlocks.
The rule uses only the sign measurements of the near sensor above.

Inside the target ring (in-ring bit) the speed is capped at ``v_c`` (the packing-aware ring):
the agents do not stop at ``R_th`` but creep on towards O until blocked, so the ring fills from
the centre, and a lone agent's homing orbit has radius ``v_c / kappa`` instead of
``v_bar / kappa`` (Lemma 1).

**Ring hold** (option ``TightParams.ring_hold``, on in ``TIGHT_GTERNAL``): inside the ring a
BLOCKED agent keeps its heading, ``u = 0`` at ``v = 0``, instead of turning away, and creeps on
as soon as its near cone clears.  Without it a blocked agent in the ring spins away and homes
again on an orbit of radius ``v_c / kappa`` (0.25 m on the testbed gains): the 20 robots of
the ring scenario never come to rest, stay about ``d_c`` apart and drift off-centre (mean
14.6 of 20 inside R_th = 0.6 m on the tuning seeds, against 18.4 with the hold; the numbers
are at ``TIGHT_GTERNAL``).  With it the ring fills like a queue: an agent that reaches the
packed part waits behind it, facing inwards.

**Exit turn** (option ``TightParams.exit_turn_steps``, on in ``TIGHT_EXIT``): an agent whose
in-ring bit falls from 1 to 0 while it steers freely keeps the sign of its turn for a few steps.
Why: acting on measurements a step old, an agent that crosses the ring and leaves it heading
straight out can lock into a zigzag, ``u = +-kappa`` alternating every step with no net turn,
and drive away at full speed (docs/robustness.md, "latency"): with the heading error ``e``
from the outward direction and ``c = kappa dt``, the delayed free law gives
``e(t+1) = e(t) + c sgn(e(t-1))``, whose pair ``{a, a - c}`` repeats for ever, and the geometry
(``-v sin(e) / R`` per second) draws ``e`` onto it.  A committed turn of ``m c`` rad takes the
heading off that orbit; from there the free law turns the agent round as it does without delay.
The rule uses the agent's own in-ring bit and its own last command, nothing else.  In the
study's no-fault runs checked it changed nothing (seeds 0-11 at N = 20: the same metrics as
without it); in the two seeds traced it never fired: without a fault the agents do not leave
the ring (inside it they creep at ``v_c`` on orbits of radius ``v_c / kappa`` = 1 m, well
inside ``R_th`` = 5 m).
Faults that toggle the in-ring bit (in-ring flips) set it off spuriously; what that costs is
measured in docs/robustness.md ("The exit turn").

Conditions (the analogues of (7)-(9); :class:`TightParams` checks the first two):

* ``lam > (v_bar^2 - v_c^2) / (d_c - d_b)``: two agents that meet at ``d_c`` are both down to
  ``v_c`` before they are ``d_b`` apart (each travels at most ``(v_bar^2 - v_c^2) / (2 lam)``
  while braking: the argument of eq. 14 with its two moving agents, and (9) with ``d_phi``
  replaced by ``d_b`` and the final speed ``v_c``);
* ``d_b - d_phi > 2 v_c dt``: two creeping agents closing head-on at ``2 v_c`` are stopped within
  one control step ``dt`` of crossing ``d_b``;
* (7) and (8) for ``beta`` and ``k`` as in the paper (the BLOCKED steering is eq. 6's).

Stability (in the style of Theorem 1, what holds and what breaks):

1. FREE and CAUTION use the free steering (2) with ``v <= v_bar``, so ``V_f`` (4) decreases
   along them exactly as in Lemma 1 (the speed profile does not enter the sign of
   ``dV_f/dt``).  BLOCKED is the paper's engaged subsystem at ``v = 0`` with the cone range
   ``d_b``: ``V_e`` (10) decreases by Lemma 2's cases 1 and 2 (with ``v_i = 0`` the conditions
   (7), (8) suffice).  The switch to BLOCKED happens at ``|delta| = delta_c`` or at
   ``d = d_b``; in the second case ``V_rep`` jumps up from 0, so condition 1 of Section II-B
   (non-increasing ``V`` at successive entries) holds only for entries through the cone edge.
   **This is where the paper's proof does not carry over**: an agent can enter BLOCKED head-on.
2. What we can state: an agent is at rest (``v = 0``) only while something is in its cone within
   ``d_b``.  Outside the ring (and everywhere without the ring hold) an agent that stays
   blocked forever spins (|u| >= k - beta > 0), so at every heading
   its 2 delta_c cone holds a neighbour within ``d_b``: it has at least ``ceil(pi / delta_c)``
   = 3 neighbours within ``d_b`` (for delta_c = 85 deg), i.e. it sits inside the packed
   aggregate.  Every other agent homes at ``v >= v_c > 0``.  So the resting states are packings
   with nearest-neighbour spacing below ``d_b`` (C2 at spacing ``d_b`` instead of ``~d_c``), and
   no agent rests on the aggregate's rim outside the ring.  With the ring hold, an agent may also
   rest inside the ring facing one neighbour within ``d_b`` (it does not spin); that neighbour
   is at rest too or moves on, and then the holding agent creeps after it.  So at rest every
   agent in the ring faces a neighbour within ``d_b`` (or, outside the ring, has one on every
   heading): spacing below ``d_b`` again, now with agents on the rim of the packed part allowed
   to rest where they face inwards.  We do not prove that the ring fills; the tuning runs
   above are the evidence.  We do not prove that the swarm reaches such a state
   (it can circulate: creeping agents on the rim can orbit), only that it cannot rest elsewhere.
3. Collision avoidance holds under the two conditions above for agents that see each other.  A
   FREE agent closing side-on from outside its neighbour's cone (the paper's blind spot) is
   not covered, exactly as in the paper; its approach rate towards a point outside its own cone
   is at most ``v_bar cos(delta_c)``.

Units: m, s, rad.  numpy only (it goes into Robotarium submissions; Python 3.10).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .controller import (
    ENGAGED,
    FREE,
    ControllerState,
    GainArrays,
    check_step_inputs,
    engaged_turn_rate,
    free_speed,
    free_turn_rate,
)
from .errors import GainError, ShapeError, ValueRangeError
from .gains import Gains
from .sensing import SensorModel, SignMeasurements
from .validate import positive, positive_int

__all__ = [
    "BLOCKED",
    "CAUTION",
    "TIGHT_EXIT",
    "TIGHT_GTERNAL",
    "TIGHT_LATENCY2",
    "TIGHT_PAPER_SCALE",
    "TightController",
    "TightParams",
    "caution_speed",
    "exit_turn",
    "near_sensor",
    "tight_law",
    "tight_modes",
]

FloatArray = NDArray[np.float64]

BLOCKED: int = ENGAGED   # the paper's engaged steering at v = 0 (logs and plots count it engaged)
CAUTION: int = 3


@dataclass(frozen=True)
class TightParams:
    """Parameters of the tight law beyond the paper's gains.

    near_range : float
        ``d_b`` [m], the braking look-ahead; ``d_phi < d_b < d_c``.
    creep_speed : float
        ``v_c`` [m/s], the speed in CAUTION and inside the ring; ``0 < v_c <= v_max``.
    ring_cap : bool
        Cap the speed at ``v_c`` inside the target ring (and never stop there).
    brake_rate : float or None
        Deceleration in CAUTION [m/s^2]; ``None`` = the gains' ``lam`` (eq. 6).
    near_half_angle : float
        Half-angle of the near cone [rad], in (0, pi/2]; default pi/2.
    ring_hold : bool
        Inside the target ring a BLOCKED agent holds its heading (``u = 0`` at ``v = 0``) and
        waits for its near cone to clear, instead of turning away (module docstring, "ring
        hold"); outside the ring nothing changes.  Default ``False`` (the law as first built).
    exit_turn_steps : int
        When the in-ring bit falls from 1 to 0 while the agent steers freely (FREE or
        CAUTION), it keeps the sign of that step's turn for this many control steps
        (:func:`exit_turn`; module docstring, "exit turn").  Default 0: off (the law as first
        built).
    """

    near_range: float
    creep_speed: float
    ring_cap: bool = True
    brake_rate: float | None = None
    near_half_angle: float = math.pi / 2
    ring_hold: bool = False
    exit_turn_steps: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "near_range", positive(self.near_range, "near_range"))
        a = positive(self.near_half_angle, "near_half_angle")
        if a > math.pi / 2 + 1e-12:
            raise ValueRangeError(f"near_half_angle: expected a half-angle in (0, pi/2] rad, got {a}")
        object.__setattr__(self, "near_half_angle", a)
        object.__setattr__(self, "creep_speed", positive(self.creep_speed, "creep_speed"))
        for name in ("ring_cap", "ring_hold"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise ValueRangeError(f"{name}: expected a bool, got "
                                      f"{type(getattr(self, name)).__name__} {getattr(self, name)!r}")
            object.__setattr__(self, name, bool(getattr(self, name)))
        if self.brake_rate is not None:
            object.__setattr__(self, "brake_rate", positive(self.brake_rate, "brake_rate"))
        e = self.exit_turn_steps
        if isinstance(e, (bool, np.bool_)) or not isinstance(e, (int, np.integer)) or e < 0:
            raise ValueRangeError(f"exit_turn_steps: expected an integer >= 0 [steps], got "
                                  f"{type(e).__name__} {e!r}")
        object.__setattr__(self, "exit_turn_steps", int(e))

    def lam(self, gains_lam: FloatArray) -> FloatArray:
        """The CAUTION deceleration per agent [m/s^2]."""
        if self.brake_rate is None:
            return gains_lam
        return np.full_like(gains_lam, self.brake_rate)

    def check(self, gains: Gains, dt: float) -> None:
        """Raise :class:`GainError` unless the two braking conditions (module docstring) hold."""
        db, vc = self.near_range, self.creep_speed
        if not gains.d_phi < db < gains.d_c:
            raise GainError(f"near_range: expected d_phi = {gains.d_phi} < d_b < d_c = {gains.d_c} m,"
                            f" got {db}", equation="tight", required=gains.d_phi, given=db)
        if vc > gains.v_max:
            raise GainError(f"creep_speed: expected <= v_max = {gains.v_max} m/s, got {vc}",
                            equation="tight", required=gains.v_max, given=vc)
        lam_min = (gains.v_bar_eff ** 2 - vc ** 2) / (gains.d_c - db)
        lam = gains.lam if self.brake_rate is None else self.brake_rate
        if not lam > lam_min:
            raise GainError(f"brake_rate: expected lam > (v_bar^2 - v_c^2) / (d_c - d_b) = "
                            f"{lam_min:.3g} m/s^2, got {lam}", equation="tight",
                            required=lam_min, given=lam)
        if not db - gains.d_phi > 2.0 * vc * dt:
            raise GainError(f"near_range: expected d_b - d_phi > 2 v_c dt = {2 * vc * dt:.3g} m, got "
                            f"{db - gains.d_phi:.3g}", equation="tight",
                            required=2 * vc * dt, given=db - gains.d_phi)


#: At the paper's simulation scale (Table I: d_phi 0.5, d_c 2.5 m, v_max 2 m/s, lam 2.1 m/s^2):
#: lam = 2.1 > (4 - 0.36) / 1.75 = 2.08; d_b - d_phi = 0.25 m > 2 v_c dt for dt <= 0.2 s.
TIGHT_PAPER_SCALE = TightParams(near_range=0.75, creep_speed=0.6)
#: On the testbed gains (ROBOTARIUM_GTERNAL: d_phi 0.21, d_c 0.3 m, v_max 0.1 m/s, lam 0.14):
#: v_c = v_max, so CAUTION never brakes and lam > 0 suffices; d_b - d_phi = 0.02 m > 2 v_c dt
#: = 0.0066 m.  d_b = 0.23 m was chosen on tuning seeds 101-104 of the ring scenario (20 robots,
#: 180 s, an Euler unicycle world without the drive-in, ``experiments/robotarium/tune_tight.py
#: --near-range D``): inside R_th = 0.6 m at the end, mean 15.5 of 20 with d_b = 0.23 m (closest
#: centres 0.224 m), 13.75 with 0.25 m (0.244 m).  The ring hold was chosen on tuning seeds
#: 101-112 the same way (``--near-range 0.23 [--ring-hold]``): mean 18.42 of 20 inside R_th
#: with it (16-20, closest centres 0.224 m), 14.58 without (12-17).
TIGHT_GTERNAL = TightParams(near_range=0.23, creep_speed=0.1, ring_hold=True)
#: ``TIGHT_PAPER_SCALE`` with the exit turn (10 steps, 0.5 s at dt = 0.05 s: a 0.3 rad turn at
#: kappa = 0.6 rad/s), the remedy for the latency escape (docs/robustness.md; method
#: ``ours_exit`` of the robustness study).  At 1 and 3 steps of latency (N = 20, seeds 0-11)
#: 10 and 20 steps gave identical runs, at 5 steps 11 of 12 (the same successes, 0 of 12).
TIGHT_EXIT = TightParams(near_range=0.75, creep_speed=0.6, exit_turn_steps=10)
#: The paper-scale law designed for 2 steps of latency at dt = 0.05 s (methods
#: ``ours_latency2``, ``ours_filtered_latency2`` of the robustness study): ``TIGHT_EXIT`` (the
#: exit turn, against the latency escape) braking harder.  The sampled braking condition of
#: :mod:`robotarium_agg.core.latency` at k = 2 needs lam > 3.64 / 1.08 = 3.37 m/s^2
#: (``brake_rate_for_latency``); 3.6 m/s^2 is that times 1.07 (slack 0.069 m), against the
#: gains' 2.1.  The creep condition holds up to k = 3 (d_b - d_phi = 0.25 m > 2 v_c (k + 1) dt
#: = 0.24 m).  Nothing else changes.
TIGHT_LATENCY2 = TightParams(near_range=0.75, creep_speed=0.6, brake_rate=3.6,
                             exit_turn_steps=10)


def caution_speed(t: float, t_e: FloatArray, v_e: FloatArray, lam: float | FloatArray,
                  v_c: float) -> FloatArray:
    """CAUTION speed: eq. (6)'s ramp floored at the creep speed, ``max(v_e - lam (t - t_e), v_c)``."""
    return np.maximum(v_e - (t - t_e) * np.asarray(lam, dtype=float), v_c)


def tight_law(mode: NDArray[np.int8], t_switch: FloatArray, v_switch: FloatArray,
              v_last: FloatArray, sgn_theta_dot: NDArray[np.int8], in_fov: NDArray[np.bool_],
              inside_target: NDArray[np.bool_], near_in_fov: NDArray[np.bool_], near_sgn_delta: NDArray[np.int8], t: float,
              v_max: FloatArray, kappa: FloatArray, beta: FloatArray, k: FloatArray,
              lam: FloatArray, recovery_rate: FloatArray, creep_speed: float,
              ring_cap: bool = True, ring_hold: bool = False
              ) -> tuple[NDArray[np.int8], FloatArray, FloatArray, FloatArray, FloatArray]:
    """One update of the tight law (module docstring) from the sign measurements, pure arrays.

    ``sgn_theta_dot, in_fov, inside_target``: the paper's measurements at ``d_c`` over
    ``delta_c`` (its sgn delta is not needed); ``near_in_fov, near_sgn_delta``: the near
    sensor's in-cone bit and sgn delta of its closest (range ``d_b``, half-angle ``pi / 2``).
    A BLOCKED agent turns away from the closest in its *near* cone, the one that blocked it:
    the far cone may hold a different agent on the other side, or nothing at all when the
    blocking one is between ``delta_c`` and ``pi / 2`` (the deadlock of the module docstring).  Arrays are (N,); ``t`` [s], speeds
    [m/s], turn rates [rad/s], ``lam`` [m/s^2] (the CAUTION deceleration), ``creep_speed``
    ``v_c`` [m/s].  ``t_switch`` and ``v_switch`` (entry time and speed of the current mode)
    are updated in place, as in :func:`~robotarium_agg.core.controller.switched_law`.
    ``ring_hold``: inside the ring a BLOCKED agent keeps its heading (``u = 0``) instead of
    turning away (:class:`TightParams`).

    Returns ``(mode, t_switch, v_switch, v, u)``.
    """
    target_mode = tight_modes(in_fov, near_in_fov)
    switched = target_mode != mode
    t_switch[switched] = t
    v_switch[switched] = v_last[switched]
    free = target_mode == FREE
    caution = target_mode == CAUTION
    v = np.where(free, free_speed(t, t_switch, v_switch, v_max, recovery_rate),
                 np.where(caution, caution_speed(t, t_switch, v_switch, lam, creep_speed), 0.0))
    if ring_cap:
        v = np.where(inside_target, np.minimum(v, creep_speed), v)
    u = np.where(free | caution, free_turn_rate(sgn_theta_dot, kappa),
                 engaged_turn_rate(sgn_theta_dot, near_sgn_delta, beta, k))
    if ring_hold:
        u = np.where(inside_target & (target_mode == BLOCKED), 0.0, u)
    return target_mode, t_switch, v_switch, v, u


def near_sensor(model: SensorModel, near_range: float, near_half_angle: float) -> SensorModel:
    """The near sensor: ``model`` with range ``near_range`` [m] and half-angle [rad] replaced."""
    return SensorModel(d_c=near_range, delta_c=near_half_angle, R_th=model.R_th,
                       target=model.target)


def tight_modes(in_fov: NDArray[np.bool_], near_in_fov: NDArray[np.bool_]) -> NDArray[np.int8]:
    """FREE / CAUTION / BLOCKED from the in-cone bits at ``d_c`` and at ``d_b``."""
    return np.where(near_in_fov, BLOCKED, np.where(in_fov, CAUTION, FREE)).astype(np.int8)


def exit_turn(u: FloatArray, steering: NDArray[np.bool_], inside: NDArray[np.bool_],
              was_inside: NDArray[np.bool_], left: NDArray[np.int64], sign: FloatArray,
              steps: int) -> tuple[FloatArray, NDArray[np.int64], FloatArray]:
    """The exit turn (module docstring): a committed turn after leaving the target ring.

    ``u``: this step's turn rates [rad/s] (N,); ``steering``: agents in FREE or CAUTION (their
    ``|u| = kappa``); ``inside`` and ``was_inside``: the in-ring bit now and at the last step;
    ``left``: steps of a committed turn still to go; ``sign``: its sign.  An agent whose bit
    falls from 1 to 0 while steering, with no turn committed, commits to the sign of ``u`` for
    ``steps`` steps (this one included); while it is committed and steering, ``u`` keeps that
    sign (the same ``|u|``).  A committed step is used up whatever the mode.  Pure: returns
    ``(u, left, sign)``.
    """
    fell = steering & was_inside & ~inside & (left == 0)
    sign = np.where(fell, np.sign(u), sign)
    left = np.where(fell, steps, left)
    u = np.where(steering & (left > 0), np.abs(u) * sign, u)
    return u, np.maximum(left - 1, 0), sign


class TightController:
    """N copies of the tight law, vectorized; the interface of :class:`SwarmController`.

    ``step(meas, t, near)`` takes the paper's measurements at ``d_c`` and the in-cone bit at
    ``near_range`` over ``near_half_angle`` (``near``, from :func:`near_sensor`), and returns
    ``[v; u]`` (2, N).  The agent remembers only its mode,
    when it entered it and its speed then.
    """

    def __init__(self, gains: Gains | Sequence[Gains], n: int, params: TightParams, *,
                 dt: float | None = None, t0: float = 0.0) -> None:
        self.n = positive_int(n, "n", minimum=0)
        self.gains = GainArrays.from_gains(gains, self.n)
        if not isinstance(params, TightParams):
            raise ShapeError(f"params: expected TightParams, got {type(params).__name__}")
        self.params = params
        if dt is not None:
            for g in ([gains] if isinstance(gains, Gains) else list(gains)):
                params.check(g, positive(dt, "dt"))
        self.near_range = params.near_range
        self.near_half_angle = params.near_half_angle
        self.enter_ring = True
        self._t0 = float(t0)
        v = self.gains.v_max.copy()
        self.state = ControllerState(mode=np.full(self.n, FREE, dtype=np.int8),
                                     t_switch=np.full(self.n, float(t0)), v_switch=v.copy(), v=v)
        self._t_last = -math.inf
        #: the exit turn's memory (``params.exit_turn_steps``): the last in-ring bit, the
        #: committed steps left and their sign
        self.was_inside = np.zeros(self.n, dtype=bool)
        self.exit_left = np.zeros(self.n, dtype=np.int64)
        self.exit_sign = np.zeros(self.n)

    def reset(self, agents: NDArray[np.int64] | None = None, *, t: float | None = None,
              v0: float | None = None) -> None:
        """Fresh FREE state at time ``t`` [s] for some agents (all by default)."""
        idx = np.arange(self.n) if agents is None else np.asarray(agents, dtype=np.int64)
        tt = self._t0 if t is None else float(t)
        v = self.gains.v_max[idx] if v0 is None else np.full(len(idx), positive(v0, "v0", allow_zero=True))
        s = self.state
        s.mode[idx] = FREE
        s.t_switch[idx] = tt
        s.v_switch[idx] = v
        s.v[idx] = v
        self.was_inside[idx] = False
        self.exit_left[idx] = 0
        self.exit_sign[idx] = 0.0
        if agents is None:
            self._t_last = -math.inf

    def step(self, meas: SignMeasurements, t: float, near: SignMeasurements) -> FloatArray:
        """One control update at time ``t`` [s]; returns ``[v; u]`` [m/s; rad/s]."""
        t = check_step_inputs(self.n, t, self._t_last, meas=meas, near=near)
        self._t_last = t
        s = self.state
        g = self.gains
        s.mode, s.t_switch, s.v_switch, v, u = tight_law(
            s.mode, s.t_switch, s.v_switch, s.v, meas.sgn_theta_dot, meas.in_fov,
            meas.inside_target, near.in_fov, near.sgn_delta, t, g.v_max, g.kappa, g.beta, g.k,
            self.params.lam(g.lam), g.recovery_rate, self.params.creep_speed,
            self.params.ring_cap, self.params.ring_hold)
        if self.params.exit_turn_steps:
            inside = np.asarray(meas.inside_target, dtype=bool)
            u, self.exit_left, self.exit_sign = exit_turn(
                u, s.mode != BLOCKED, inside, self.was_inside, self.exit_left, self.exit_sign,
                self.params.exit_turn_steps)
            self.was_inside = inside.copy()
        s.v = v
        return np.stack([v, u])
