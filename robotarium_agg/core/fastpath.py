"""The fused small-swarm step: all-pairs sensing + the switched law, bit-identical, in buffers.

At the Robotarium's scale (N <= 20 robots, a few walls and obstacles) one control iteration
of the reference path (:func:`~robotarium_agg.core.sensing.sense_prepared` with
``method="pairs"``, :meth:`~robotarium_agg.core.controller.SwarmController.step`) is about
300 small numpy calls and a dozen temporaries per call, and costs far more in call overhead
than in arithmetic.  :class:`FusedSensor` and :class:`FusedLaw` do the same arithmetic with
what does not change precomputed once:

* the sensor model (``d_c``, ``delta_c + tol`` and the cone's cosine bounds per agent,
  ``R_th``, the target);
* the obstacles' geometry (edge starts, edge vectors and their squared lengths, the grouping
  of edges by obstacle; circles' centres and radii);
* the gains the law multiplies by (``-recovery_rate`` of eq. 20, ``beta``, ``k``, ``kappa``);

and the agents and the virtual agents (section II-D) in **one** candidate-major
(N + M, N) matrix, so that one cone test and one ``argmin`` serve both (agents in the first N
rows: the first minimum of a column is the reference's closest agent unless a virtual agent is
strictly closer, the reference's tie rule).  The cone test goes through the cosine of the
bearing (no ``atan2`` per candidate), with the exact bearing deciding only within 1e-9 of the
edge; ``atan2`` and the wrap run on the chosen candidate of each agent only.  At N = 20 a
numpy call costs more than its arithmetic, so the step is written to make few of them: the
poses are copied into a buffer so that every view of the buffers is made once, at
construction; both cone bounds are tested in one product and one comparison; the range test
runs on each agent's closest in-cone candidate only (if that one is beyond ``d_c`` so is every
other, and the first minimum is the reference's); gathers go through flat indices and
``take`` (several times cheaper than fancy indexing on these sizes).  Intermediates live in
buffers allocated once; only the arrays a record keeps are new per call.

**Bit-identical** to the reference path: every value is produced by the same floating-point
operation on the same operands as there (``sqrt(dx*dx + dy*dy)`` for agents, ``hypot`` for
virtual agents, the segment projection's sum and clip with einsum's and clip's signed zeros,
the same wrap, the same tie rules; only the order of independent operations and the memory
they write to differ).  ``tests/test_fastpath.py`` checks it on random states (every obstacle
kind, coincident agents, cone edges, agents on walls, signed zeros, per-agent models and gains,
both speed recoveries) and ``tests/test_reference_runs.py`` replays the recorded adapter and
simulator runs through it (the simulator takes this path up to 150 agents).

No validation happens here: the callers (:class:`~robotarium_agg.core.runner.SignOnlyPolicy`,
behind :class:`~robotarium_agg.core.runner.Runner`) have validated the poses at the boundary,
and the model, gains and obstacles were validated when they were built.

Units: m, rad, s (speeds m/s, turn rates rad/s).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from .controller import (
    AUTHORS_BLEND_STEP,
    HOME,
    SwarmController,
    authors_free_speed,
    check_step_inputs,
)
from .obstacles import Circle, ObstacleSet, Polyline, _closest_on_circle
from .sensing import (
    _COS_BAND,
    _EDGE_TOL,
    PAIRS_BLOCK_ENTRIES,
    PreparedSensor,
    SensingDetail,
    SignMeasurements,
)

__all__ = ["FusedLaw", "FusedSensor", "fused_supported"]

FloatArray = NDArray[np.float64]
_TWO_PI = 2 * np.pi
#: sgn of a bearing by table: index 0 nothing in the cone, 1 negative, 2 non-negative
_SGN_DELTA = np.array([0, -1, 1], dtype=np.int8)
#: sgn (the paper's, sgn(0) = +1) by table: index 0 negative, 1 non-negative
_SGN = np.array([-1, 1], dtype=np.int8)


def fused_supported(n: int, obstacles: ObstacleSet | None) -> bool:
    """Whether :class:`FusedSensor` handles ``n`` agents and these obstacles: at least one
    agent and the reference's all-pairs path in a single block (``n**2 <=``
    :data:`~robotarium_agg.core.sensing.PAIRS_BLOCK_ENTRIES`); any polylines and circles."""
    del obstacles  # every obstacle kind is supported
    return 1 <= n and n * n <= PAIRS_BLOCK_ENTRIES


class FusedSensor:
    """:func:`~robotarium_agg.core.sensing.sense_prepared` with ``method="pairs"``, fused.

    Parameters
    ----------
    prep : PreparedSensor
        For ``n`` agents.
    obstacles : ObstacleSet, optional
        Polylines and circles (virtual agents, section II-D).

    :meth:`sense` returns the reference's ``(SensingDetail, min_pair)`` bit for bit (see the
    module docstring); its arrays are new on every call, the buffers behind them are reused.

    The cone test ``|delta| <= delta_c + tol`` is decided through ``cos(delta) = e . h / d``
    (``e`` the offset, ``h`` the heading), as ``e . h >= (cos(delta_c + tol) + band) d``
    (surely inside) and ``e . h <= (cos(delta_c + tol) - band) d`` (surely outside), with
    ``band`` = :data:`~robotarium_agg.core.sensing._COS_BAND` (1e-9), far above the ~1e-15
    rounding of either side; only a candidate within the band is decided by the reference's
    exact bearing, so every decision is the reference's.  The bearing (``atan2``, the wrap) is
    then computed for the chosen candidate of each agent only, as the reference computes it.
    """

    def __init__(self, prep: PreparedSensor, obstacles: ObstacleSet | None = None) -> None:
        n = prep.n
        if not fused_supported(n, obstacles):
            raise ValueError(f"n: expected 1 <= n <= {math.isqrt(PAIRS_BLOCK_ENTRIES)}, got {n}")
        obs = tuple(obstacles) if obstacles is not None else ()
        m = len(obs)
        self.n, self.m = n, m
        self.prep = prep
        # candidate-major (N + M, N) matrices: [j, i] is candidate j seen by agent i, so
        # the agent block and the virtual-agent block are contiguous
        self._dc_row = prep.d_c[None, :]
        # the reference adds the tolerance per call: delta_c[:, None] + _EDGE_TOL, same values
        self._edge = prep.delta_c + _EDGE_TOL
        cos_edge = np.cos(self._edge)
        self._lo_row = (cos_edge + _COS_BAND)[None, :]
        self._hi_row = (cos_edge - _COS_BAND)[None, :]
        self._r_th = prep.R_th
        self._dc = prep.d_c
        #: candidate row -> agent index (-1 for a virtual agent) and obstacle index (-1)
        self._agent_of = np.concatenate([np.arange(n), np.full(m, -1)]).astype(np.int64)
        self._obstacle_of = np.concatenate([np.full(n, -1), np.arange(m)]).astype(np.int64)
        self._none = np.full(n, -1, dtype=np.int64)
        self._infs = np.full(n, np.inf)
        self._target_col = prep.target[:, None]
        self._rows = np.arange(n)
        w = n + m
        self.w = w
        #: the poses are copied into _P, so that every view below is made once, here
        self._P = np.empty((3, n))
        self._xy, self._alpha = self._P[:2], self._P[2]
        self._xyr = self._xy[:, None, :]                     # (2, 1, N): the agents
        self._xyc = self._xy[:, :, None]                     # (2, N, 1): as candidates
        self._DXY = np.empty((2, w, n))       # candidate - agent: [dx; dy]
        self._PR = np.empty((2, w, n))
        self._D = np.empty((w, n))
        self._T = np.empty((w, n))   # e . h
        #: [surely inside; not surely outside] and the unsure candidates
        self._LOHI = np.stack([self._lo_row, self._hi_row])          # (2, 1, N)
        self._B2 = np.empty((2, w, n))
        self._C2 = np.empty((2, w, n), dtype=bool)
        self._MAY = np.empty((w, n), dtype=bool)
        self._CS = np.empty((2, 1, n))        # [cos(alpha); sin(alpha)]
        self._REL = np.empty((2, n))          # agent - target
        self._TMP = np.empty(n)
        self._GE = np.empty(n, dtype=bool)
        self._U8 = np.empty(n, dtype=np.uint8)
        self._FL = np.empty(n, dtype=np.intp)
        # views of the buffers, made once
        self._DXYa, self._DXYv = self._DXY[:, :n], self._DXY[:, n:]
        self._PRa = self._PR[:, :n]
        self._PR0a, self._PR1a = self._PR[0, :n], self._PR[1, :n]
        self._PR0, self._PR1 = self._PR[0], self._PR[1]
        self._DXY0flat, self._DXY1flat = self._DXY[0].reshape(-1), self._DXY[1].reshape(-1)
        self._Da, self._Dv, self._Dflat, self._D1 = (self._D[:n], self._D[n:],
                                                     self._D.reshape(-1), self._D[None])
        self._INS, self._NOTOUT = self._C2[0], self._C2[1]
        self._CS0, self._CS1 = self._CS[0, 0], self._CS[1, 0]
        self._REL0, self._REL1 = self._REL[0], self._REL[1]
        #: chosen candidate -> agent / obstacle index, with row w for "nothing in the cone"
        self._agent_ext = np.append(self._agent_of, -1)
        self._obstacle_ext = np.append(self._obstacle_of, -1)
        #: the agent block's diagonal (i sees i) in the flattened matrices
        self._diag = np.arange(n) * (n + 1)
        # --- obstacles: the segments of every polyline, then one row per obstacle ----------
        seg_a, seg_b, owner = [], [], []
        self._circles: list[tuple[int, FloatArray, float]] = []
        for j, o in enumerate(obs):
            if isinstance(o, Polyline):
                a, b = o.edges()
                seg_a.append(a)
                seg_b.append(b)
                owner.extend([j] * len(a))
            elif isinstance(o, Circle):
                self._circles.append((n + j, o.center, o.radius))
        s = len(owner)
        self.s = s
        self._direct = False
        if s:
            a = np.concatenate(seg_a)
            b = np.concatenate(seg_b)
            ab = (b - a).T                                      # (2, S), as the reference
            self._a3 = np.ascontiguousarray(a.T)[:, :, None]    # (2, S, 1)
            self._ab3 = np.ascontiguousarray(ab)[:, :, None]
            # the reference's einsum("ks,ks->s", ab, ab), computed once
            len2 = np.einsum("ks,ks->s", ab, ab)
            self._len2_col = len2[:, None]
            self._len2_pos = (len2 > 0)[:, None]
            self._all_pos = bool(self._len2_pos.all())
            self._cheap_clip = self._all_pos and not bool(np.any((a == 0) & np.signbit(a)))
            self._AP = np.empty((2, s, n))
            self._PRS = np.empty((2, s, n))
            self._PRS0, self._PRS1 = self._PRS[0], self._PRS[1]
            self._DXYv0, self._DXYv1 = self._DXYv[0], self._DXYv[1]
            self._TT = np.empty((s, n))
            self._Q = np.empty((2, s, n))
            own = np.asarray(owner, dtype=np.int64)
            # every polyline a single edge and no circle: the segment rows are the obstacle
            # rows (the arena's four walls)
            self._direct = (not self._circles and s == m
                            and bool(np.array_equal(own, np.arange(m))))
            if not self._direct:
                polys = sorted(set(owner))
                self._poly_rows = np.array(polys, dtype=np.int64) + n
                e = int(np.bincount(own).max())
                # (P, E) edge indices of each polyline, padded with the sentinel row s
                # (distance inf): the first minimum is the reference's argmin over
                # flatnonzero(owner == j), in the same (ascending) order
                pad = np.full((len(polys), e), s, dtype=np.int64)
                for r, j in enumerate(polys):
                    cols = np.flatnonzero(own == j)
                    pad[r, :len(cols)] = cols
                self._pad = pad
                self._pad_rows = np.arange(len(polys))[:, None]
                self._QS = np.empty((2, s, n))
                self._DSE = np.full((s + 1, n), np.inf)

    # ------------------------------------------------------------------------------------
    def _virtual(self) -> None:
        """Virtual agents into rows N.. of DXY (point - agent) and D (distance): the
        reference's ``_closest_on_segments`` / ``_closest_edge`` / ``_closest_on_circle``."""
        xyr = self._xyr
        if self.s:
            AP, PRS, TT, Q = self._AP, self._PRS, self._TT, self._Q
            np.subtract(xyr, self._a3, out=AP)
            # einsum("kns,ks->ns", ap, ab) sums 0 + ap0 ab0 + ap1 ab1 (no FMA): the same
            # sum; "+ 0.0" turns -0 into +0 as einsum's zero start does
            np.multiply(AP, self._ab3, out=PRS)
            np.add(self._PRS0, self._PRS1, out=TT)
            if self._cheap_clip:
                # no edge starts at a -0.0 coordinate: the sign of a zero t cannot reach
                # q = a + t ab, so einsum's +0 start and clip's keeping of -0 (where
                # maximum gives +0) do not matter; t is finite (len2 > 0)
                np.divide(TT, self._len2_col, out=TT)
                np.maximum(TT, 0.0, out=TT)
                np.minimum(TT, 1.0, out=TT)
            elif self._all_pos:
                np.add(TT, 0.0, out=TT)
                np.divide(TT, self._len2_col, out=TT)
                np.clip(TT, 0.0, 1.0, out=TT)
            else:
                np.add(TT, 0.0, out=TT)
                with np.errstate(invalid="ignore", divide="ignore"):
                    np.divide(TT, self._len2_col, out=TT)
                np.copyto(TT, np.where(self._len2_pos, np.clip(TT, 0.0, 1.0), 0.0))
            np.multiply(TT, self._ab3, out=Q)
            np.add(Q, self._a3, out=Q)
            if self._direct:
                # point - agent; the reference's distance hypot(agent - point) is the same
                # (|a - b| = |b - a| exactly, and hypot takes magnitudes)
                DXYv = self._DXYv
                np.subtract(Q, xyr, out=DXYv)
                np.hypot(self._DXYv0, self._DXYv1, out=self._Dv)
            else:
                QS, DSE = self._QS, self._DSE
                np.subtract(Q, xyr, out=QS)
                np.hypot(QS[0], QS[1], out=DSE[:self.s])
                pad, rows = self._pad, self._rows
                first = DSE[pad].argmin(axis=1)                    # (P, N)
                seg = pad[self._pad_rows, first]                   # (P, N) edge of each
                pr = self._poly_rows
                self._DXY[:, pr] = QS[:, seg, rows]
                self._D[pr] = DSE[seg, rows]
        for j, c, r in self._circles:
            xy = self._xy
            q, dist = _closest_on_circle(xy, c, r, self._alpha)
            self._DXY[:, j] = q - xy
            self._D[j] = dist

    def sense(self, p: FloatArray, *, min_pair: bool = False) -> tuple[SensingDetail, float]:
        """The reference's ``sense_prepared(p, prep, obstacles, method="pairs",
        min_pair=min_pair)``; ``p`` (3, N) float64, already validated."""
        n, m = self.n, self.m
        cnz = np.count_nonzero
        np.copyto(self._P, p)
        xy, alpha = self._xy, self._alpha
        DXY, D = self._DXY, self._D
        # agents: [j, i] = x_j - x_i, d = sqrt(dx*dx + dy*dy) (the reference's pairs kernel)
        np.subtract(self._xyc, self._xyr, out=self._DXYa)
        if m:
            self._virtual()
        PRa, Da = self._PRa, self._Da
        np.multiply(self._DXYa, self._DXYa, out=PRa)
        np.add(self._PR0a, self._PR1a, out=Da)
        np.sqrt(Da, out=Da)
        # the cone, decided through e . h against (cos(delta_c + tol) +/- band) d, both
        # bounds in one product and one comparison: [surely inside (or d = 0); not surely
        # outside]
        np.cos(alpha, out=self._CS0)
        np.sin(alpha, out=self._CS1)
        np.multiply(DXY, self._CS, out=self._PR)
        dot = np.add(self._PR0, self._PR1, out=self._T)
        np.multiply(self._D1, self._LOHI, out=self._B2)
        np.greater_equal(dot, self._B2, out=self._C2)
        INS = self._INS
        may = np.greater(self._NOTOUT, INS, out=self._MAY)       # unsure: near the edge
        if cnz(may):
            self._exact_cone(may, alpha, INS)
        # (the diagonal, d = 0, is surely inside: it is taken out by its infinite distance)
        self._Dflat[self._diag] = np.inf                   # never oneself
        mp = math.nan
        if min_pair:
            mp = float(Da.min())                           # inf for a single agent
        # the closest candidate in the cone, whatever its range: if it is beyond d_c, so is
        # every other (the reference's in-range minimum is the same candidate, same ties)
        T = np.where(INS, D, np.inf)
        k = T.argmin(axis=0)          # first minimum: agents (lowest index) before obstacles
        fl = np.multiply(k, n, out=self._FL)               # flat index of [k_i, i]
        np.add(fl, self._rows, out=fl)
        dist = T.take(fl)
        in_fov = np.less_equal(dist, self._dc)
        # the chosen candidate's bearing, as the reference: wrap(atan2(dy, dx) - alpha)
        bear = np.arctan2(self._DXY1flat.take(fl), self._DXY0flat.take(fl))
        _wrap_into(bear, alpha)
        z = np.abs(bear)
        zmin = np.minimum(z, dist, out=self._TMP)
        ge = self._GE
        if cnz(np.less_equal(zmin, _EDGE_TOL, out=ge)):
            # coincident, or a virtual agent dead ahead: bearing 0
            zero = dist == 0.0
            if m:
                zero |= (z <= _EDGE_TOL) & (k >= n)
            bear[zero] = 0.0
        off = np.logical_not(in_fov)
        np.copyto(bear, np.nan, where=off)
        np.copyto(k, self.w, where=off)                    # row w: nothing in the cone
        nearest = self._agent_ext.take(k)
        if m:
            nearest_obstacle = self._obstacle_ext.take(k)
            obstacle_distance = self._Dv.min(axis=0)
        else:
            nearest_obstacle = self._none.copy()
            obstacle_distance = self._infs.copy()
        # target: R = hypot, theta = atan2 (0 at O), sgn(theta_dot) = sgn(sin(alpha - theta))
        rel, tmp, u8 = self._REL, self._TMP, self._U8
        np.subtract(xy, self._target_col, out=rel)
        R = np.hypot(self._REL0, self._REL1)
        theta = np.arctan2(self._REL1, self._REL0)
        np.subtract(alpha, theta, out=tmp)
        np.sin(tmp, out=tmp)
        sgn_td = _SGN.take(np.greater_equal(tmp, 0.0, out=ge).view(np.uint8))
        inside = np.less_equal(R, self._r_th)
        np.greater_equal(bear, 0.0, out=ge)                # NaN (nothing in the cone): False
        sgn_d = _SGN_DELTA.take(np.add(in_fov.view(np.uint8), ge.view(np.uint8), out=u8))
        meas = SignMeasurements._trusted(sgn_td, in_fov, sgn_d, inside)
        np.copyto(dist, np.nan, where=off)
        detail = SensingDetail._trusted(meas, nearest, nearest_obstacle, dist, bear, theta, R,
                                        obstacle_distance)
        return detail, mp

    def _exact_cone(self, unsure: NDArray[np.bool_], alpha: FloatArray,
                    inside: NDArray[np.bool_]) -> None:
        """Decide the ``unsure`` candidates by the reference's exact bearing (in place)."""
        j, i = np.nonzero(unsure)
        b = np.arctan2(self._DXY[1, j, i], self._DXY[0, j, i])
        _wrap_into(b, alpha[i])
        zero = (self._D[j, i] == 0) | ((j >= self.n) & (np.abs(b) <= _EDGE_TOL))
        b[zero] = 0.0
        inside[j, i] = np.abs(b) <= self._edge[i]


def _wrap_into(b: FloatArray, alpha: FloatArray) -> None:
    """``b <- wrap(b - alpha)`` in place, the reference's :func:`~robotarium_agg.core.sensing._wrap`
    (``mod(a + pi, 2 pi) - pi``, -pi mapped to pi) [rad]."""
    np.subtract(b, alpha, out=b)
    np.add(b, np.pi, out=b)
    np.mod(b, _TWO_PI, out=b)
    np.subtract(b, np.pi, out=b)
    minus_pi = b == -np.pi
    if np.count_nonzero(minus_pi):
        b[minus_pi] = np.pi


class FusedLaw:
    """:meth:`SwarmController.step` (eqs. 2, 6, 20) fused, on the controller's own state.

    ``step(meas, t)`` checks ``t`` (finite, not before the previous step) as the controller
    does, updates ``controller.state`` and its clock exactly as
    :func:`~robotarium_agg.core.controller.switched_law` would, and returns the (2, N)
    command ``[v; u]``.  Only for a :class:`SwarmController` with no agent removed (the
    caller checks ``controller.n_removed``).  Both laws are evaluated for every agent into
    one (2, N, 3) buffer, ``[v; u]`` of agent ``i`` in mode FREE at ``[:, i, 0]``, ENGAGED at
    ``[:, i, 1]`` and HOME (zeros) at ``[:, i, 2]``, and one ``take`` at the flat index
    ``3 (c N + i) + mode_i`` picks per mode, the reference's nested ``numpy.where``.
    """

    def __init__(self, controller: SwarmController) -> None:
        self.c = controller
        g = controller.gains
        n = controller.n
        self._v_max = g.v_max
        # rows multiplied by t - t_switch: the reference's -np.asarray(rate) (eq. 20), lam (6)
        self._rate_lam = np.stack([-g.recovery_rate, g.lam])
        self._kappa_beta = np.stack([g.kappa, g.beta])     # times sgn(theta_dot): eqs. (2), (6)
        self._k = g.k
        self._eq20 = controller.speed_recovery == "eq20"
        self._enter_ring = controller.enter_ring
        self._dt = np.empty(n)
        self._e = np.empty((2, n))
        self._e0, self._e1 = self._e[0], self._e[1]
        #: [v; u] of each agent in each mode (FREE = 0, ENGAGED = 1, HOME = 2: zeros)
        self._laws = np.zeros((2, n, 3))
        self._laws_flat = self._laws.reshape(-1)
        self._v_free, self._v_engaged = self._laws[0, :, 0], self._laws[0, :, 1]
        self._u_engaged = self._laws[1, :, 1]
        self._u_both = self._laws[1, :, :2].T           # [u FREE; u ENGAGED], (2, N)
        self._base = (3 * np.arange(2 * n, dtype=np.intp)).reshape(2, n)
        self._idx = np.empty((2, n), dtype=np.intp)
        self._sw = np.empty(n, dtype=bool)

    def step(self, meas: SignMeasurements, t: float) -> FloatArray:
        """One update at ``t`` [s]; ``meas`` from the fused sensor (trusted)."""
        c = self.c
        t = float(t)
        t_last = c._t_last
        if not math.isfinite(t) or t < t_last:
            check_step_inputs(0, t, t_last)   # raises the controller's error
        elapsed = t - t_last if math.isfinite(t_last) else AUTHORS_BLEND_STEP
        c._t_last = t
        s = c.state
        # mode: HOME inside the ring (unless enter_ring), else ENGAGED if in_fov, else FREE
        mode = meas.in_fov.astype(np.int8)                  # FREE = 0, ENGAGED = 1
        if not self._enter_ring:
            np.copyto(mode, np.int8(HOME), where=meas.inside_target)
        sw = np.not_equal(mode, s.mode, out=self._sw)
        ts, vs = s.t_switch, s.v_switch
        np.copyto(ts, t, where=sw)
        np.copyto(vs, s.v, where=sw)
        dt, e, e0, e1 = self._dt, self._e, self._e0, self._e1
        np.subtract(t, ts, out=dt)                          # t - t_e (t - t_f)
        np.multiply(self._rate_lam, dt, out=e)              # [-rate (t - t_f); (t - t_e) lam]
        v_free = self._v_free
        if self._eq20:                                     # eq. (20)
            np.exp(e0, out=e0)
            np.subtract(self._v_max, vs, out=v_free)
            np.multiply(v_free, e0, out=v_free)
            np.subtract(self._v_max, v_free, out=v_free)
        else:
            v_free[...] = authors_free_speed(s.v, self._v_max, elapsed)
        np.subtract(vs, e1, out=e1)                         # eq. (6)
        np.maximum(e1, 0.0, out=self._v_engaged)
        # [kappa sgn(theta_dot) (eq. 2); beta sgn(theta_dot)], then minus k sgn(delta) (eq. 6)
        np.multiply(self._kappa_beta, meas.sgn_theta_dot, out=self._u_both)
        np.multiply(self._k, meas.sgn_delta, out=dt)
        np.subtract(self._u_engaged, dt, out=self._u_engaged)
        cmd = self._laws_flat.take(np.add(self._base, mode, out=self._idx))
        s.mode = mode
        s.v = cmd[0].copy()
        return cmd
