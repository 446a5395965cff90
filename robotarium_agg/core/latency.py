"""How many steps of latency the braking conditions survive: (9) and the tight law's two.

The collision-avoidance conditions assume an agent acts on what it senses.  With ``k`` control
steps of latency (it acts on the measurements of ``k`` steps ago, the robustness study's
``latency`` fault), two agents closing head-on, each at speed ``v``, come ``2 v k dt`` closer
before either reacts.  Two readings of each condition, for a worst case of two agents closing
head-on at full speed:

**Continuous time with a pure delay** (``sampled=False``): the paper's own setting (eq. 14)
plus the delay; at ``k = 0`` these are (9) and the tight law's conditions exactly:

* (9), the paper's law: ``v_bar^2 / lam + 2 v_bar k dt < d_c - d_phi``;
* the tight law's braking (:mod:`robotarium_agg.core.tight_law`: two agents meeting at
  ``d_c`` are both down to ``v_c`` before ``d_b``):
  ``(v_bar^2 - v_c^2) / lam + 2 v_bar k dt < d_c - d_b``;
* its creep condition, which is already a sampled one at ``k = 0`` (two creeping agents are
  stopped within one step of crossing ``d_b``): ``2 v_c (k + 1) dt < d_b - d_phi``.

**Sampled** (``sampled=True``, the default: what a simulator or a robot running at step ``dt``
does): a crossing of ``d_c`` is sensed at the next step, up to ``2 v_bar dt`` late, so the
delay is ``k + 1`` steps; and the braking ramp is held constant over each step (eq. 6's
``v = v_e - lam (t - t_e)`` evaluated at the step), so braking from ``v_bar`` to ``v_c`` covers
``(v_bar - v_c) dt / 2`` more per agent than the continuous ramp (the sum over its steps, for
a whole number of them):

* (9): ``v_bar^2 / lam + 2 v_bar (k + 1) dt + v_bar dt < d_c - d_phi``;
* braking: ``(v_bar^2 - v_c^2) / lam + 2 v_bar (k + 1) dt + (v_bar - v_c) dt < d_c - d_b``;
* creep: ``2 v_c (k + 1) dt < d_b - d_phi`` (as above: the BLOCKED stop is immediate).

Either way these are worst-case bounds, not predictions: a swarm can run collision-free where
they fail (a head-on meeting at full speed at the worst phase of the sampling and the delay is
rare), and they cover only agents that see each other (the paper's blind spot, a neighbour
outside the cone, is not covered at any latency).  At the paper's simulation scale (Table I,
``dt`` = 0.05 s) the sampled conditions fail for both laws even without latency, and the
continuous ones at one step (docs/robustness.md).

**Designing for a latency** (:func:`brake_rate_for_latency`, :func:`latency_tolerant`): of the
braking condition's terms only the brake rate is free once ``d_c``, ``d_b``, ``v_bar`` and
``v_c`` are fixed, so a tight law meant to survive ``k`` steps brakes at
``lam > (v_bar^2 - v_c^2) / (d_c - d_b - 2 v_bar k' dt - hold)``; the creep condition does not
involve ``lam`` and must hold as it is.  A robot knows its own pipeline's delay, so choosing
``k`` needs no communication.  The paper's law likewise (:func:`lam_for_latency`):
``lam > v_bar^2 / (d_c - d_phi - 2 v_bar k' dt - v_bar dt)`` meets (9) at ``k``
(``robotarium-agg gains --latency K`` prints both readings).  ``TIGHT_LATENCY2``
(:mod:`robotarium_agg.core.tight_law`) is the paper-scale law designed this way for 2 steps at
``dt`` = 0.05 s, with the exit turn (docs/robustness.md, "braking designed for a latency").

Units: m, s, steps.  Pure functions.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .errors import GainError, OptionError, ValueRangeError
from .gains import Gains
from .tight_law import TightParams
from .validate import positive, positive_int

__all__ = ["MARGIN_TOL", "MAX_STEPS", "brake_rate_for_latency", "lam_for_latency",
           "latency_steps_paper", "latency_steps_tight", "latency_tolerant", "paper_margin",
           "tight_margins"]

#: A margin must exceed this [m] to count as positive: a condition met with equality in exact
#: arithmetic (e.g. 0.23 - 0.21 = 2 * 0.1 * 3 * (1/30) m) can round either way.
MARGIN_TOL = 1e-12


def _gains(gains: object) -> Gains:
    if not isinstance(gains, Gains):
        raise OptionError(f"gains: expected a Gains, got {type(gains).__name__}")
    return gains


def _params(params: object, g: Gains) -> TightParams:
    if not isinstance(params, TightParams):
        raise OptionError(f"params: expected a TightParams, got {type(params).__name__}")
    # the structural preconditions of TightParams.check (its two inequalities are what the
    # margins measure)
    if not g.d_phi < params.near_range < g.d_c:
        raise GainError(f"near_range: expected d_phi = {g.d_phi} < d_b < d_c = {g.d_c} m, got "
                        f"{params.near_range}", equation="tight", required=g.d_phi,
                        given=params.near_range)
    if params.creep_speed > g.v_max:
        raise GainError(f"creep_speed: expected <= v_max = {g.v_max} m/s, got "
                        f"{params.creep_speed}", equation="tight", required=g.v_max,
                        given=params.creep_speed)
    return params


#: The largest latency the functions take [steps] (beyond it the float arithmetic overflows
#: long before; any real pipeline is many orders below it).
MAX_STEPS = 10**12


def _steps(k: object) -> int:
    return positive_int(k, "k", minimum=0, maximum=MAX_STEPS)


def _delay(k: object, sampled: object) -> int:
    if not isinstance(sampled, (bool, np.bool_)):
        raise ValueRangeError(f"sampled: expected a bool, got {type(sampled).__name__} "
                              f"{sampled!r}")
    return _steps(k) + (1 if sampled else 0)


def _paper_closing(g: Gains, dt: float, k: object, sampled: object) -> float:
    """What (9) loses to ``k`` steps of latency [m]: ``2 v_bar k' dt [+ v_bar dt]``."""
    d = _delay(k, sampled)
    v = g.v_bar_eff
    return 2.0 * v * d * dt + (v * dt if sampled else 0.0)


def _braking_closing(g: Gains, p: TightParams, dt: float, k: object, sampled: object) -> float:
    """What the tight law's braking condition loses to ``k`` steps of latency [m]:
    ``2 v_bar k' dt [+ (v_bar - v_c) dt]``."""
    d = _delay(k, sampled)
    v = g.v_bar_eff
    return 2.0 * v * d * dt + ((v - p.creep_speed) * dt if sampled else 0.0)


def paper_margin(gains: Gains, dt: float, k: int, *, sampled: bool = True) -> float:
    """The slack of (9) under ``k`` steps of latency at step ``dt`` [s], in m (module
    docstring): ``d_c - d_phi - v_bar^2 / lam - 2 v_bar k' dt [- v_bar dt]`` with
    ``k' = k + 1`` and the hold term when ``sampled``, ``k' = k`` without.  (9) holds under
    that latency iff the slack is > :data:`MARGIN_TOL`."""
    g = _gains(gains)
    dt = positive(dt, "dt")
    v = g.v_bar_eff
    return g.d_c - g.d_phi - v * v / g.lam - _paper_closing(g, dt, k, sampled)


def tight_margins(params: TightParams, gains: Gains, dt: float, k: int, *,
                  sampled: bool = True) -> tuple[float, float]:
    """The tight law's two slacks [m] under ``k`` steps of latency, ``(braking, creep)``
    (module docstring); both must be > :data:`MARGIN_TOL`."""
    g = _gains(gains)
    p = _params(params, g)
    dt = positive(dt, "dt")
    closing = _braking_closing(g, p, dt, k, sampled)
    kk = _steps(k)
    v, vc, db = g.v_bar_eff, p.creep_speed, p.near_range
    lam = g.lam if p.brake_rate is None else p.brake_rate
    braking = g.d_c - db - (v * v - vc * vc) / lam - closing
    creep = db - g.d_phi - 2.0 * vc * (kk + 1) * dt
    return braking, creep


def _largest(slack_at_0: float, per_step: float) -> int:
    # slack(k) = slack_at_0 - per_step * k: the largest k >= 0 with slack(k) > MARGIN_TOL
    if not slack_at_0 > MARGIN_TOL:
        return -1
    k = math.floor((slack_at_0 - MARGIN_TOL) / per_step)
    # the closed form up to rounding: settle it on the slack itself
    while k > 0 and not slack_at_0 - per_step * k > MARGIN_TOL:
        k -= 1
    while slack_at_0 - per_step * (k + 1) > MARGIN_TOL:
        k += 1
    return k


def latency_steps_paper(gains: Gains, dt: float, *, sampled: bool = True) -> int:
    """The largest ``k`` for which (9) holds under ``k`` steps of latency at step ``dt`` [s];
    ``-1`` if it fails without latency (module docstring for ``sampled``)."""
    g = _gains(gains)
    s0 = paper_margin(g, dt, 0, sampled=sampled)
    return _largest(s0, 2.0 * g.v_bar_eff * dt)


def latency_steps_tight(params: TightParams, gains: Gains, dt: float, *,
                        sampled: bool = True) -> int:
    """The largest ``k`` for which both tight-law conditions hold under ``k`` steps of latency
    at step ``dt`` [s]; ``-1`` if either fails without latency (module docstring)."""
    g = _gains(gains)
    b0, c0 = tight_margins(params, g, dt, 0, sampled=sampled)
    return min(_largest(b0, 2.0 * g.v_bar_eff * dt),
               _largest(c0, 2.0 * params.creep_speed * dt))


def _room_error(name: str, k: int, dt: float, closed: float, room: float) -> GainError:
    return GainError(f"k, dt: with k = {k} steps of latency at dt = {dt} s the agents close "
                     f"{closed:.3g} m before the braking acts (the delay and the sampling), "
                     f"expected less than {name} = {room:.3g} m; no brake rate meets the "
                     f"condition", equation="9" if name == "d_c - d_phi" else "tight",
                     required=room, given=closed)


def lam_for_latency(gains: Gains, dt: float, k: int, *, sampled: bool = True) -> float:
    """The ``lam`` [m/s^2] at which (9)'s slack under ``k`` steps of latency is exactly zero
    (module docstring): ``v_bar^2 / (d_c - d_phi - 2 v_bar k' dt [- v_bar dt])``; any larger
    ``lam`` meets (9) at ``k``.  Raises :class:`GainError` if the delay alone closes
    ``d_c - d_phi``."""
    g = _gains(gains)
    dt = positive(dt, "dt")
    v = g.v_bar_eff
    closed = _paper_closing(g, dt, k, sampled)
    room = g.d_c - g.d_phi - closed
    if not room > MARGIN_TOL:
        raise _room_error("d_c - d_phi", k, dt, closed, g.d_c - g.d_phi)
    return v * v / room


def brake_rate_for_latency(params: TightParams, gains: Gains, dt: float, k: int, *,
                           sampled: bool = True) -> float:
    """The brake rate [m/s^2] at which the tight law's braking slack under ``k`` steps of
    latency is exactly zero (module docstring, "designing for a latency"):
    ``(v_bar^2 - v_c^2) / (d_c - d_b - 2 v_bar k' dt - hold)``.  Any rate above it meets the
    braking condition at ``k``; 0 where ``v_bar <= v_c`` (the law never brakes, so every rate
    does).  The creep condition is not involved (see :func:`latency_tolerant`).  Raises
    :class:`GainError` if no finite rate does, i.e. the agents close ``d_c - d_b`` during the
    delay alone."""
    g = _gains(gains)
    p = _params(params, g)
    dt = positive(dt, "dt")
    v, vc, db = g.v_bar_eff, p.creep_speed, p.near_range
    closed = _braking_closing(g, p, dt, k, sampled)
    room = g.d_c - db - closed
    if not room > MARGIN_TOL:
        raise _room_error("d_c - d_b", k, dt, closed, g.d_c - db)
    return max(v * v - vc * vc, 0.0) / room


def latency_tolerant(params: TightParams, gains: Gains, dt: float, k: int, *,
                     sampled: bool = True, headroom: float = 1.05) -> TightParams:
    """``params`` with a brake rate that meets both tight-law conditions under ``k`` steps of
    latency at step ``dt`` [s]: ``headroom`` (> 1) times :func:`brake_rate_for_latency`, or
    the rate ``params`` already has (``brake_rate``, else the gains' ``lam``) if that is larger.
    Raises :class:`GainError` if the creep condition fails at ``k`` (it does not depend on the
    brake rate: lower ``creep_speed`` or raise ``near_range``) or no rate exists."""
    g = _gains(gains)
    p = _params(params, g)
    h = positive(headroom, "headroom")
    if not h > 1.0:
        raise ValueRangeError(f"headroom: expected a factor > 1, got {h}")
    need = brake_rate_for_latency(p, g, dt, k, sampled=sampled)
    _, creep = tight_margins(p, g, dt, k, sampled=sampled)
    if not creep > MARGIN_TOL:
        raise GainError(f"creep_speed: the creep condition fails at k = {k} steps "
                        f"(d_b - d_phi - 2 v_c (k + 1) dt = {creep:.3g} m); lower creep_speed "
                        f"or raise near_range", equation="tight",
                        required=2.0 * p.creep_speed * (k + 1) * dt,
                        given=p.near_range - g.d_phi)
    have = g.lam if p.brake_rate is None else p.brake_rate
    rate = max(have, h * need)
    if not math.isfinite(rate):
        raise ValueRangeError(f"headroom: expected a factor that keeps the brake rate finite, "
                              f"got {h} (x {need:.3g} m/s^2)")
    out = dataclasses.replace(p, brake_rate=rate)
    braking, _ = tight_margins(out, g, dt, k, sampled=sampled)
    if not braking > MARGIN_TOL:
        # headroom barely above 1, or a room so small that no rate leaves a usable slack
        raise GainError(f"headroom: the brake rate {rate:.6g} m/s^2 leaves a braking slack of "
                        f"{braking:.3g} m at k = {k}, expected > {MARGIN_TOL} m; raise "
                        f"headroom or lower near_range", equation="tight",
                        required=MARGIN_TOL, given=braking)
    return out
