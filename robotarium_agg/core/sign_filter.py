"""A sign-only measurement filter for the tight law: hold, confirm and debounce its bits
(method ``ours_filtered`` of the robustness study).

The tight law (:mod:`robotarium_agg.core.tight_law`) acts on every reading as it comes.  One
missed near-cone detection turns a BLOCKED agent (``v = 0``) into a CAUTION one, which moves at
the creep speed ``v_c`` for a step (0.6 m/s x 0.05 s = 3 cm at paper scale) towards whatever
blocked it; one invented near detection stops a homing agent (``v = 0``, and eq. (20) restarts
from 0); one flipped in-ring bit lifts a home agent's speed cap for a step.  The filter keeps a
few steps of each agent's own readings (the tight law may keep memory of its own) and changes what
the law believes only as follows.  It reads nothing but the four sign measurements of the far
cone and the in-cone bit and sgn delta of the near cone: no positions, distances or
communication.

Rules, per agent, per control step:

**Far cone: hold** (``far_hold_steps`` = ``h``).  The believed far in-cone bit is true when
the sensor reported a detection in any of the last ``h + 1`` readings.  A far false negative
reaches the law only after ``h + 1`` consecutive misses.  While a detection is held but not
seen, the believed sgn delta is the side of the last detection.  A hold only ever brakes *more*
(an agent stays in CAUTION ``h dt`` longer), so condition (9)'s analogue of
:class:`~robotarium_agg.core.tight_law.TightParams` is untouched; a far false positive lasts
``h + 1`` steps instead of one.  ``h = 0``: no hold.

**Near cone: hold** (``near_hold_steps`` = ``b``).  The same rule for the near in-cone bit and
its sgn delta.  It only keeps an agent BLOCKED (``v = 0``) ``b dt`` longer, so both braking
conditions still hold; a near false negative of a BLOCKED agent needs ``b + 1`` consecutive
misses before it creeps.  Cost: a near false positive stops an agent for ``b + 1`` steps.

**Near cone: confirm** (``near_confirm_steps`` = ``c``).  The believed near in-cone bit changes
only after ``c`` consecutive readings that differ from it, in either direction.  A near false
negative *and* a near false positive each reach the law only after ``c`` consecutive errors
(``p^c`` for independent errors at rate ``p``).  The believed sgn delta is the current one while
the neighbour is seen, the side of the last detection while a detection is believed but not
seen, and 0 while the bit is believed false.  Cost: a real neighbour is braked for ``c - 1``
steps late.  Two creeping agents closing head-on then cover ``2 v_c c dt`` before both are
stopped, so the tight law's second condition becomes ``d_b - d_phi > 2 v_c c dt``
(:func:`check_filter`; at paper scale ``0.25 > 0.06 c`` m, ``c <= 4``; on the testbed gains
``0.02 > 0.0066 c`` m, ``c <= 3``).  ``c = 1``: no filter.  The head-on bound is not the whole
story: in the trial of ``docs/robustness.md`` ``c = 2`` and ``c = 3`` brought pairs below
``d_phi`` (agents entering the near cone from its side, and packed agents creeping into a
neighbour during the confirmation), so the chosen filter does not use it.

**Homing bits: debounce** (``homing_debounce_steps`` = ``m``, sgn theta_dot and the in-ring
bit, separately).  As the near confirmation: the believed value changes only after ``m``
consecutive differing readings.  Cost: a true change reaches the law ``m - 1`` steps late.  For
sgn theta_dot the free steering (eq. 2, bang-bang) overshoots the bearing of O by up to
``(m - 1) kappa dt`` rad before turning back (Lemma 1's chattering band widens by that much);
for the in-ring bit an agent crossing ``R_th`` keeps its free speed ``m - 1`` steps longer (at
most ``(m - 1) dt v_bar`` past the ring) before the ring cap applies.  ``m = 1``: no filter.

**Speed resume** (``resume_steps`` = ``r``; memory of the law, not of a bit).  A BLOCKED spell
of at most ``r`` steps that ends in FREE (nothing believed in either cone) restarts eq. (20)
from the speed the agent had when the spell began, instead of from ``v = 0``.  It does not
apply into CAUTION (something in the far cone: the creep speed ``v_c`` as before), so the
braking conditions are untouched; a FREE agent's speed is at most ``v_bar`` either way.

**Near cone: hold only confirmed detections** (``near_hold_min_streak`` = ``q``).  With
``q >= 2`` the near hold applies only after a detection that was reported in at least ``q``
consecutive readings; an isolated reading (a streak shorter than ``q``) blocks for that one
step and is not held.  A real neighbour within ``d_b`` is seen step after step, so its missed
readings are still held as before; an invented detection is independent from step to step, so
it costs one stopped step instead of ``b + 1``.  Cost: a neighbour first seen and then missed
at once is not held (the unfiltered law's behaviour for that reading).  ``q <= 1``: every
detection is held.

**Speed resume into CAUTION** (``resume_into_caution``).  The speed resume above also applies
when the short BLOCKED spell ends in CAUTION (something still in the far cone, nothing in the
near one): the CAUTION ramp brakes from the speed before the spell, as if the agent had gone
from FREE to CAUTION directly, instead of starting at the creep speed ``v_c``.  The agent may
then reach ``d_b`` faster than ``v_c``; it stops there within one step (BLOCKED is ``v = 0``),
so the second condition becomes ``d_b - d_phi > 2 v_bar dt`` (two agents closing at up to
``v_bar`` each), checked by :func:`check_filter` (at paper scale ``0.25 > 0.2`` m).

The first reading after a reset initializes every belief (no far detection held; the near bit
and the homing bits as read).  Assumption: the errors are not persistent; a neighbour missed
more than ``h + 1`` (far) or ``c`` (near) steps in a row is missed by the law too.

Units: the five parameters count control steps (``dt`` s each: 0.05 s on the open plane,
0.033 s on the Robotarium); :meth:`SignFilter.seconds` converts them.  numpy only, Python 3.10
(it may go into a Robotarium submission).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .controller import check_step_inputs
from .errors import GainError, ShapeError
from .gains import Gains
from .sensing import SignMeasurements
from .tight_law import BLOCKED, TightController, TightParams
from .validate import positive, positive_int

__all__ = [
    "FILTER_CONFIRMED",
    "FILTER_PAPER_SCALE",
    "FilteredTightController",
    "SignFilter",
    "SignFilterState",
    "check_filter",
    "debounce_update",
    "hold_update",
]

IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class SignFilter:
    """Parameters of the measurement filter (module docstring), in control steps.

    far_hold_steps : int
        ``h`` >= 0: a far-cone detection is believed for ``h`` steps after the last reading
        that reported it (0 = no hold).
    near_hold_steps : int
        ``b`` >= 0: the same for the near cone.
    near_confirm_steps : int
        ``c`` >= 1: the near in-cone bit changes only after ``c`` consecutive differing
        readings (1 = no filter); applied after the near hold.
    homing_debounce_steps : int
        ``m`` >= 1: sgn theta_dot and the in-ring bit change only after ``m`` consecutive
        differing readings (1 = no filter).
    resume_steps : int
        ``r`` >= 0: a BLOCKED spell of at most ``r`` steps that ends in FREE resumes eq. (20)
        from the speed before the spell instead of from 0 (0 = never).
    near_hold_min_streak : int
        ``q`` >= 1: the near hold applies only after a detection reported in ``q`` consecutive
        readings (1 = after every detection, the plain hold).
    resume_into_caution : bool
        The speed resume also applies to spells that end in CAUTION (the CAUTION ramp brakes
        from the speed before the spell).
    """

    far_hold_steps: int = 0
    near_hold_steps: int = 0
    near_confirm_steps: int = 1
    homing_debounce_steps: int = 1
    resume_steps: int = 0
    near_hold_min_streak: int = 1
    resume_into_caution: bool = False

    def __post_init__(self) -> None:
        for name in ("far_hold_steps", "near_hold_steps", "resume_steps"):
            object.__setattr__(self, name, positive_int(getattr(self, name), name, minimum=0))
        for name in ("near_confirm_steps", "homing_debounce_steps", "near_hold_min_streak"):
            object.__setattr__(self, name, positive_int(getattr(self, name), name, minimum=1))
        if not isinstance(self.resume_into_caution, (bool, np.bool_)):
            raise ShapeError("resume_into_caution: expected a bool, got "
                             f"{type(self.resume_into_caution).__name__}")
        object.__setattr__(self, "resume_into_caution", bool(self.resume_into_caution))

    def seconds(self, dt: float) -> dict[str, float]:
        """The parameters in s at control step ``dt`` [s]: the far hold ``h dt`` and the
        delays ``(c - 1) dt`` and ``(m - 1) dt`` a true change of those bits sees."""
        d = positive(dt, "dt")
        return {"far_hold": self.far_hold_steps * d, "near_hold": self.near_hold_steps * d,
                "near_delay": (self.near_confirm_steps - 1) * d,
                "resume_within": self.resume_steps * d,
                "homing_delay": (self.homing_debounce_steps - 1) * d}


#: Chosen on trial seeds 101-103 (``experiments/robustness/filter_trial.py``; never reported as
#: results, docs/robustness.md section 1): near hold 1 step, homing debounce 3 steps, resume
#: after BLOCKED spells of at most 3 steps; no far hold, no near confirmation (a near
#: confirmation of 2 or 3 steps let pairs close below d_phi in the trial).
FILTER_PAPER_SCALE = SignFilter(far_hold_steps=0, near_hold_steps=1, near_confirm_steps=1,
                                homing_debounce_steps=3, resume_steps=3)

#: ``FILTER_PAPER_SCALE`` plus the two rules against invented near detections (method
#: ``ours_confirmed``): the near hold only after a detection seen in 2 consecutive readings,
#: and the speed resume into CAUTION.  Chosen on the same trial seeds 101-103 (never reported
#: as results): at 10 % flips of all bits it kept every trial run at N = 20 and 200 aggregated
#: and apart, where ``FILTER_PAPER_SCALE`` left them spread (docs/robustness.md section 1).
FILTER_CONFIRMED = SignFilter(far_hold_steps=0, near_hold_steps=1, near_confirm_steps=1,
                              homing_debounce_steps=3, resume_steps=3, near_hold_min_streak=2,
                              resume_into_caution=True)


def check_filter(params: TightParams, sign_filter: SignFilter, gains: Gains, dt: float) -> None:
    """Raise :class:`GainError` unless ``d_b - d_phi > 2 v_c c dt``, and with
    ``resume_into_caution`` also ``d_b - d_phi > 2 v_bar dt`` (module docstring)."""
    need = 2.0 * params.creep_speed * sign_filter.near_confirm_steps * positive(dt, "dt")
    have = params.near_range - gains.d_phi
    if sign_filter.resume_into_caution:
        v_bar = gains.v_max if gains.v_bar is None else gains.v_bar  # fastest in the swarm
        need_rc = 2.0 * v_bar * dt
        if not have > need_rc:
            raise GainError(f"resume_into_caution: expected d_b - d_phi > 2 v_bar dt = "
                            f"{need_rc:.3g} m, got {have:.3g} m", equation="tight",
                            required=need_rc, given=have)
    if not have > need:
        raise GainError(f"near_confirm_steps: expected d_b - d_phi > 2 v_c c dt = {need:.3g} m, "
                        f"got {have:.3g} m (c = {sign_filter.near_confirm_steps})",
                        equation="tight", required=need, given=have)


def hold_update(detected: NDArray[np.bool_], sgn_delta: NDArray[np.int8], age: IntArray,
                side: NDArray[np.int8], hold_steps: int
                ) -> tuple[NDArray[np.bool_], NDArray[np.int8], IntArray, NDArray[np.int8]]:
    """One hold step of an in-cone bit (module docstring), pure arrays of shape (N,).

    ``age``: readings since the last detection (0 = this one), saturating at ``hold_steps + 1``;
    ``side``: sgn delta of the last detection.  Returns ``(in_fov, sgn_delta, age, side)``
    believed now; ``sgn_delta`` is 0 where the believed bit is false (the record's invariant).
    """
    age = np.where(detected, 0, np.minimum(age + 1, hold_steps + 1)).astype(np.int64)
    side = np.where(detected, sgn_delta, side).astype(np.int8)
    held = age <= hold_steps
    return held, np.where(held, side, 0).astype(np.int8), age, side


def debounce_update(reading: NDArray[np.generic], belief: NDArray[np.generic], count: IntArray,
                    steps: int) -> tuple[NDArray[np.generic], IntArray]:
    """One debounce step (module docstring): returns ``(belief, count)``.

    ``count``: consecutive readings that differed from the belief so far; the belief takes the
    reading's value on the ``steps``-th one.
    """
    count = np.where(reading != belief, count + 1, 0).astype(np.int64)
    change = count >= steps
    return np.where(change, reading, belief).astype(belief.dtype), np.where(change, 0, count)


class SignFilterState:
    """The filter's memory for ``n`` agents; :meth:`apply` maps the raw records to the believed.

    Beliefs start from the first reading of each agent after construction or :meth:`reset`.
    """

    def __init__(self, params: SignFilter, n: int) -> None:
        if not isinstance(params, SignFilter):
            raise ShapeError(f"params: expected SignFilter, got {type(params).__name__}")
        self.params = params
        self.n = positive_int(n, "n", minimum=0)
        self.fresh = np.ones(self.n, dtype=bool)
        self.far_age = np.full(self.n, params.far_hold_steps + 1, dtype=np.int64)
        self.far_side = np.zeros(self.n, dtype=np.int8)
        self.near_side = np.zeros(self.n, dtype=np.int8)
        self.near_age = np.full(self.n, params.near_hold_steps + 1, dtype=np.int64)
        self.near_hold_side = np.zeros(self.n, dtype=np.int8)
        self.near_streak = np.zeros(self.n, dtype=np.int64)   # consecutive near detections now
        self.near_last_streak = np.zeros(self.n, dtype=np.int64)  # length of the latest streak
        self.near = np.zeros(self.n, dtype=bool)
        self.theta = np.ones(self.n, dtype=np.int8)
        self.ring = np.zeros(self.n, dtype=bool)
        self.count = {c: np.zeros(self.n, dtype=np.int64) for c in ("near", "theta", "ring")}
        #: a compiled :meth:`apply`, ``f(state, meas, near)`` with the same records and state
        #: (``robotarium_agg.sim.numba_path.filter_apply``, plugged in by its ``install``)
        self.kernel: Callable[[SignFilterState, SignMeasurements, SignMeasurements],
                              tuple[SignMeasurements, SignMeasurements]] | None = None

    def reset(self, agents: NDArray[np.int64] | None = None) -> None:
        """Forget everything for some agents (all by default)."""
        idx = np.arange(self.n) if agents is None else np.asarray(agents, dtype=np.int64)
        self.fresh[idx] = True
        self.far_age[idx] = self.params.far_hold_steps + 1
        self.far_side[idx] = 0
        self.near_age[idx] = self.params.near_hold_steps + 1
        self.near_hold_side[idx] = 0
        self.near_streak[idx] = 0
        self.near_last_streak[idx] = 0
        self.near_side[idx] = 0
        for c in self.count.values():
            c[idx] = 0

    def apply(self, meas: SignMeasurements, near: SignMeasurements
              ) -> tuple[SignMeasurements, SignMeasurements]:
        """Filter one step's far record and near record (the near sensor's homing bits are
        passed through: the tight law reads only its in-cone bit and sgn delta)."""
        for name, rec in (("meas", meas), ("near", near)):
            if not isinstance(rec, SignMeasurements):
                raise ShapeError(f"{name}: expected SignMeasurements, got {type(rec).__name__}")
            if rec.n != self.n:
                raise ShapeError(f"{name}: expected a record of {self.n} agents (the filter's "
                                 f"n), got {rec.n}")
        if self.kernel is not None:
            return self.kernel(self, meas, near)
        p = self.params
        f = self.fresh
        n_fov, n_sd, self.near_age, self.near_hold_side = hold_update(
            near.in_fov, near.sgn_delta, self.near_age, self.near_hold_side, p.near_hold_steps)
        if p.near_hold_min_streak > 1:
            # hold only after a confirmed detection: a streak of >= q readings
            seen = np.asarray(near.in_fov, dtype=bool)
            self.near_streak = np.where(seen, self.near_streak + 1, 0)
            self.near_last_streak = np.where(seen, self.near_streak, self.near_last_streak)
            n_fov = seen | (n_fov & (self.near_last_streak >= p.near_hold_min_streak))
            n_sd = np.where(n_fov, n_sd, 0).astype(np.int8)
        self.theta = np.where(f, meas.sgn_theta_dot, self.theta).astype(np.int8)
        self.ring = np.where(f, meas.inside_target, self.ring)
        self.near = np.where(f, n_fov, self.near)
        self.fresh = np.zeros(self.n, dtype=bool)
        theta, self.count["theta"] = debounce_update(meas.sgn_theta_dot, self.theta,
                                                     self.count["theta"], p.homing_debounce_steps)
        ring, self.count["ring"] = debounce_update(meas.inside_target, self.ring,
                                                   self.count["ring"], p.homing_debounce_steps)
        nb, self.count["near"] = debounce_update(n_fov, self.near, self.count["near"],
                                                 p.near_confirm_steps)
        self.theta, self.ring, self.near = theta.astype(np.int8), ring.astype(bool), nb.astype(bool)
        self.near_side = np.where(n_fov, n_sd, self.near_side).astype(np.int8)
        near_sd = np.where(self.near, self.near_side, 0).astype(np.int8)
        fov, sd, self.far_age, self.far_side = hold_update(
            meas.in_fov, meas.sgn_delta, self.far_age, self.far_side, p.far_hold_steps)
        # valid by construction, so built without the public constructor's checks and copies
        # (some 60 us a record at N = 800): the signs are +/-1 (beliefs start from +1 or a
        # reading), a held or believed detection always has the side of a detection, and
        # sgn delta is 0 exactly where the bit is false (the np.where above); the new arrays
        # are handed over, the input record's are already frozen.  Every record is checked
        # with the public constructor in tests/test_sign_filter.py.
        return (SignMeasurements._trusted(self.theta.copy(), fov, sd, self.ring.copy()),
                SignMeasurements._trusted(near.sgn_theta_dot, self.near.copy(), near_sd,
                                          near.inside_target))


class FilteredTightController(TightController):
    """The tight law acting on :class:`SignFilter`-ed measurements (method ``ours_filtered``).

    Same interface and state as :class:`~robotarium_agg.core.tight_law.TightController`; the
    filter's memory (:class:`SignFilterState`) is reset with it.  With ``dt`` [s] given, the
    tight law's conditions and :func:`check_filter` are checked.
    """

    def __init__(self, gains: Gains | Sequence[Gains], n: int, params: TightParams,
                 sign_filter: SignFilter, *, dt: float | None = None, t0: float = 0.0) -> None:
        super().__init__(gains, n, params, dt=dt, t0=t0)
        self.sign_filter = SignFilterState(sign_filter, self.n)
        self.v_before_block = self.state.v.copy()   # [m/s] speed when the BLOCKED spell began
        self.blocked_steps = np.zeros(self.n, dtype=np.int64)
        if dt is not None:
            for g in ([gains] if isinstance(gains, Gains) else list(gains)):
                check_filter(params, sign_filter, g, dt)

    def reset(self, agents: NDArray[np.int64] | None = None, *, t: float | None = None,
              v0: float | None = None) -> None:
        super().reset(agents, t=t, v0=v0)
        if hasattr(self, "sign_filter"):  # TightController.__init__ does not reset
            self.sign_filter.reset(agents)
            idx = np.arange(self.n) if agents is None else np.asarray(agents, dtype=np.int64)
            self.blocked_steps[idx] = 0
            self.v_before_block[idx] = self.state.v[idx]

    def step(self, meas: SignMeasurements, t: float, near: SignMeasurements) -> NDArray[np.float64]:
        """Filter, then one update of the tight law at ``t`` [s]; returns ``[v; u]``."""
        check_step_inputs(self.n, t, self._t_last, meas=meas, near=near)
        fm, fn = self.sign_filter.apply(meas, near)
        s = self.state
        r = self.sign_filter.params.resume_steps
        if r:
            # a short BLOCKED spell about to end in FREE: eq. (20) restarts from v_before_block
            # (the tight law takes v_switch = the last speed, s.v, at the switch)
            # (or in CAUTION, with resume_into_caution: the ramp brakes from that speed)
            ends = ~fn.in_fov if self.sign_filter.params.resume_into_caution else (
                ~fm.in_fov & ~fn.in_fov)
            resume = (s.mode == BLOCKED) & (self.blocked_steps <= r) & ends
            s.v = np.where(resume, self.v_before_block, s.v)
        before, v_last = s.mode.copy(), s.v.copy()
        out = super().step(fm, t, fn)
        entered = (s.mode == BLOCKED) & (before != BLOCKED)
        self.v_before_block = np.where(entered, v_last, self.v_before_block)
        self.blocked_steps = np.where(s.mode == BLOCKED, self.blocked_steps + 1, 0)
        return out
