"""The simulator's optional numba back end: ``SwarmSim(..., backend="numba")``.

Five loops compiled with numba (``pip install 'robotarium-agg[fast]'``) replace the numpy
passes of the default step where they apply (the neighbour list, no obstacles, the paper's
:class:`~robotarium_agg.core.controller.SwarmController` fed by the sensing itself, the sign
filter of the filtered tight laws):

* :func:`cell_pairs` -- the neighbour list's build
  (:func:`robotarium_agg.core.neighbours.cell_pairs` with ``sorted_space=True``): a counting
  sort by cell (the stable order of ``argsort(kind="stable")``), then every agent against the
  same ranges of cell-sorted positions, in the same order, with the same distance test; so the
  same ``(order, p, q)`` arrays, element for element.
* :class:`ListedSensor` -- :func:`robotarium_agg.core.sensing._sense_listed_signs`: one loop over
  the listed pairs keeps each agent's closest in-cone neighbour (ties to the lowest agent
  index, the reference's rule) with no pair temporaries, the per-agent data in 32-byte rows
  in the list's cell order (near-contiguous memory; one random read per agent to gather
  them, one to read the results back); the cone test and the three signs go through the
  same cross and dot products with the same bands.  A candidate within the cone's band
  (where the reference's exact bearing decides) sends the whole step to the numpy path; an
  agent within a sign's band is decided by the reference's own numpy formula, as there.  So
  every decision is the reference's whatever ``cos`` and ``sin`` return, as long as they are
  accurate (the bands are 1e-9, the functions' errors ~1e-16).  The record's ``bearing``,
  ``theta`` and ``R`` stay lazy and are computed by numpy when read.
* :class:`Law` -- :class:`robotarium_agg.core.fastpath.FusedLaw` (eqs. 2, 6, 20) per agent:
  each agent's command by the operations of its own mode only (the ``exp`` of eq. 20 for
  FREE agents only), the same operations on the same operands as the numpy law.
* :func:`filter_apply` -- :meth:`robotarium_agg.core.sign_filter.SignFilterState.apply` per
  agent: its holds, streaks and debounces in the same order, the state updated in place;
  integer and bit logic only, so the same records and state exactly.
* :class:`_Headings` -- :func:`robotarium_agg.sim.world.integrate_unicycle` per agent, the same
  operations; ``sin(u dt / 2)`` is taken from a small table of the turn rates already seen in
  the step (the sign law's turn rates take a handful of values), the same value.  It also
  keeps the new headings' ``cos`` and ``sin`` by angle addition (a few ulp from ``cos`` and
  ``sin``), which the next step's sensing uses for every agent whose heading has not changed
  since, instead of computing them: only banded tests read them, so the records do not change.

**Identity.**  The sensing and the law give the numpy path's records bit for bit by
construction (the law calls ``exp`` of the same argument).  The poses go through ``sin``,
``cos`` (and the law through ``exp``): numba calls the C library's functions, numpy its own
loops, which on x86-64 without AVX-512 also call the C library (glibc): bit-identical, checked
by :func:`libm_agrees` and by ``tests/test_numba_path.py`` at every step of whole runs.  Where
numpy has its own vectorised ``sin``/``cos``/``exp`` (AVX-512 builds), the two may differ in
the last ulp; one step from the same state then gives poses within :data:`POSE_RTOL`
(relative, 4 ulp) of the numpy path's and the same signs and modes (tested on every
machine); over a long run such a difference can grow as any perturbation of the chaotic
sign law does, so whole runs are compared for identity only where :func:`libm_agrees`.

Compile time: every kernel is compiled on first use with ``cache=True`` (numba's on-disk
cache next to this module, or numba's user cache dir), so only the first process pays it;
:func:`warm_up` compiles (or loads) them all and returns the seconds it took.

numba is imported lazily, here only (:func:`require_numba`); without it, asking for this back
end raises :class:`~robotarium_agg.core.errors.BackendUnavailableError`.
"""

from __future__ import annotations

import math
import time
from types import SimpleNamespace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..core import sensing as _sensing
from ..core.controller import (
    AUTHORS_BLEND_STEP,
    SwarmController,
    authors_free_speed,
    check_step_inputs,
)
from ..core.errors import BackendUnavailableError, ShapeError
from ..core.neighbours import MAX_CELLS_PER_AGENT, NeighbourList
from ..core.sensing import (
    _CROSS_ALPHA_MAX,
    _CROSS_FLOOR,
    PreparedSensor,
    SensingDetail,
    SignMeasurements,
    _chosen_bearing,
    _LazyDetail,
    _listed_constants,
    _radius_bounds,
    _sense_listed_signs,
)

__all__ = [
    "POSE_RTOL",
    "Law",
    "ListedSensor",
    "cell_pairs",
    "filter_apply",
    "install",
    "integrate",
    "libm_agrees",
    "require_numba",
    "warm_up",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Relative tolerance of one step's poses against the numpy path where the C library's
#: ``sin``/``cos``/``exp`` and numpy's differ (4 ulp; 0 difference where they agree).
POSE_RTOL = 4 * np.finfo(np.float64).eps

_TWO_PI = 2 * np.pi
#: the listed radius is widened by this fraction (as :mod:`robotarium_agg.core.neighbours`)
_WIDEN = 1e-9


# ---------------------------------------------------------------------------------------------
# The kernels: plain Python here, compiled by :func:`_kernels` (numba resolves the globals
# they call when it compiles them, so helpers are compiled first and replace these names)
# ---------------------------------------------------------------------------------------------

def _k_cell_pairs(x: FloatArray, y: FloatArray, x0: float, y0: float, inv_r: float, r2: float,
                  w: int, h: int) -> tuple[IntArray, IntArray, IntArray]:  # pragma: no cover
    n = x.shape[0]
    cells = w * h
    key = np.empty(n, dtype=np.int64)
    count = np.zeros(cells + 1, dtype=np.int64)
    for i in range(n):
        cx = np.int64((x[i] - x0) * inv_r)
        cy = np.int64((y[i] - y0) * inv_r)
        k = cy * w + (cx + 1)
        key[i] = k
        count[k + 1] += 1
    start = np.empty(cells + 1, dtype=np.int64)    # start[k]: first position of cell k
    acc = 0
    for k in range(cells + 1):
        acc += count[k]
        start[k] = acc
    # counting sort: agents in cell order, each cell in index order (argsort's stable order)
    fill = start.copy()
    order = np.empty(n, dtype=np.int64)
    ks = np.empty(n, dtype=np.int64)
    for i in range(n):
        k = key[i]
        pos = fill[k]
        order[pos] = i
        ks[pos] = k
        fill[k] = pos + 1
    xs = np.empty(n)
    ys = np.empty(n)
    for a in range(n):
        xs[a] = x[order[a]]
        ys[a] = y[order[a]]
    # the comparisons, as the numpy build: per agent (in cell order) the agents after it in
    # its own cell, then the cells at key +1, +(w - 1), +w, +(w + 1)
    total = 0
    for a in range(n):
        k = ks[a]
        total += start[k + 1] - (a + 1)
        total += start[k + 2] - start[k + 1]
        total += start[k + w] - start[k + w - 1]
        total += start[k + w + 1] - start[k + w]
        total += start[k + w + 2] - start[k + w + 1]
    ps = np.empty(total, dtype=np.int64)
    qs = np.empty(total, dtype=np.int64)
    m = 0
    for a in range(n):
        k = ks[a]
        xa = xs[a]
        ya = ys[a]
        for r in range(5):
            if r == 0:
                b0 = a + 1
                b1 = start[k + 1]
            else:
                kk = k + (1, w - 1, w, w + 1)[r - 1]
                b0 = start[kk]
                b1 = start[kk + 1]
            for b in range(b0, b1):
                dx = xs[b] - xa
                dy = ys[b] - ya
                dx *= dx
                dy *= dy
                dx += dy
                if dx <= r2:
                    if order[a] > order[b]:      # the pair as (lower index, higher index)
                        ps[m] = b
                        qs[m] = a
                    else:
                        ps[m] = a
                        qs[m] = b
                    m += 1
    return order, ps[:m].copy(), qs[:m].copy()


def _k_sense(x: FloatArray, y: FloatArray, alpha: FloatArray, order: IntArray, inv: IntArray,
             p: IntArray, q: IntArray, d_c: FloatArray, uniform: bool, d_c_max: float,
             lo: FloatArray, hi: FloatArray, uniform_cone: bool, tx: float, ty: float,
             lo2: FloatArray, hi2: FloatArray, band: float, floor: float,
             alpha_pred: FloatArray, cs_pred: FloatArray, ag: FloatArray, rec: FloatArray,
             res: FloatArray, nearest: IntArray, dist: FloatArray, sgn_td: NDArray[np.int8],
             in_fov: NDArray[np.int8], sgn_d: NDArray[np.int8], inside: NDArray[np.int8],
             rel: FloatArray, buf_i: IntArray, buf_f: FloatArray
             ) -> tuple[int, int, float, int, int, int]:  # pragma: no cover
    """Returns ``(status, chosen, min listed pair, unsure_d, unsure_t, unsure_r)``; status 1:
    a cone candidate within the band (the caller senses this step with numpy).

    Memory layout (so that the cost stays close to linear in N once the arrays outgrow the
    caches): a first pass in agent order fills ``ag`` (N, 4) = ``[x, y, cos alpha, sin
    alpha]`` and the per-agent target signs; the agents are gathered into ``rec`` (N, 4), the
    same rows in the list's cell order (positions), one random read per agent; the pair loop
    reads ``rec`` and keeps each position's closest in-cone neighbour in ``res`` (N, 4) =
    ``[distance, agent index, offset x, offset y]`` (neighbouring positions: near-contiguous
    memory); the results are read back in agent order through ``inv`` (agent -> position),
    one random read per agent, all writes sequential.

    ``cos alpha`` and ``sin alpha`` come from ``cs_pred`` (2, N) for an agent whose heading
    is ``alpha_pred``'s bit for bit (the integrator's angle-addition values, see
    :class:`_Headings`), else from ``cos`` and ``sin``: either is accurate to a few ulp, far
    inside the bands every decision keeps (1e-9).

    The record's arrays are written in place: ``nearest`` (-1 if none), ``dist`` (NaN if
    none), ``sgn_td``, ``in_fov``, ``sgn_d``, ``inside`` (int8), ``rel`` (2, N).  buf_i
    (4, N): [chosen agents s (first ``chosen``, ascending); the entries of s within the band
    of sgn(delta), the agents within the bands of sgn(theta_dot) and of the ring (first
    unsure_d, unsure_t, unsure_r)]; buf_f (4, N): [ex; ey; ed; alpha_s] of the chosen.
    ``lo``, ``hi``: the cone's bounds per agent (``uniform_cone``: one value, ``lo[0]``,
    ``hi[0]``); ``d_c`` likewise with ``uniform``.
    """
    n = x.shape[0]
    nf = np.float64(n)
    nt = 0
    nr = 0
    pred = alpha_pred.shape[0] == n
    for i in range(n):
        al = alpha[i]
        if pred and al == alpha_pred[i]:
            c0 = cs_pred[0, i]
            s0 = cs_pred[1, i]
        else:
            c0 = math.cos(al)
            s0 = math.sin(al)
        xi = x[i]
        yi = y[i]
        ag[i, 0] = xi
        ag[i, 1] = yi
        ag[i, 2] = c0
        ag[i, 3] = s0
        rx = xi - tx
        ry = yi - ty
        rel[0, i] = rx
        rel[1, i] = ry
        ct = rx * s0 - ry * c0                          # |r| sin(alpha - theta)
        sgn_td[i] = 1 if ct >= 0 else -1
        if abs(ct) <= band * (abs(rx) + abs(ry)) + floor:
            buf_i[2, nt] = i
            nt += 1
        r2 = rx * rx + ry * ry
        inside[i] = 1 if r2 <= lo2[i] else 0
        if r2 > lo2[i] and r2 <= hi2[i]:
            buf_i[3, nr] = i
            nr += 1
    for a in range(n):
        i = order[a]
        rec[a, 0] = ag[i, 0]
        rec[a, 1] = ag[i, 1]
        rec[a, 2] = ag[i, 2]
        rec[a, 3] = ag[i, 3]
        res[a, 0] = np.inf
        res[a, 1] = nf
    if uniform_cone:
        los = lo[:1]
        his = hi[:1]
    else:
        los = np.empty(n)
        his = np.empty(n)
        for a in range(n):
            los[a] = lo[order[a]]
            his[a] = hi[order[a]]
    if uniform:
        dcs = d_c[:1]
    else:
        dcs = np.empty(n)
        for a in range(n):
            dcs[a] = d_c[order[a]]
    lo0 = los[0]
    hi0 = his[0]
    # a pair beyond this squared distance is beyond d_c_max whatever sqrt's rounding
    far2 = (d_c_max * (1.0 + 1e-9)) ** 2
    mp2 = np.inf
    for k in range(p.shape[0]):
        pp = p[k]
        qq = q[k]
        dx = rec[qq, 0] - rec[pp, 0]
        dy = rec[qq, 1] - rec[pp, 1]
        d2 = dx * dx + dy * dy
        if d2 < mp2:
            mp2 = d2
        if d2 > far2:
            continue
        d = math.sqrt(d2)
        if not d <= d_c_max:
            continue
        # seen from p: the offset (dx, dy); ties to the lowest agent index
        if uniform or d <= dcs[pp]:
            c = dx * rec[pp, 2]
            c += dy * rec[pp, 3]
            if c >= (lo0 if uniform_cone else los[pp]) * d:
                if d < res[pp, 0] or (d == res[pp, 0] and order[qq] < res[pp, 1]):
                    res[pp, 0] = d
                    res[pp, 1] = np.float64(order[qq])
                    res[pp, 2] = dx
                    res[pp, 3] = dy
            elif c > (hi0 if uniform_cone else his[pp]) * d:
                return 1, 0, math.sqrt(mp2), 0, 0, 0
        # seen from q: the offset x_p - x_q, 0.0 - (dx, dy) (its dot product is the negation)
        if uniform or d <= dcs[qq]:
            c = dx * rec[qq, 2]
            c += dy * rec[qq, 3]
            c = -c
            if c >= (lo0 if uniform_cone else los[qq]) * d:
                if d < res[qq, 0] or (d == res[qq, 0] and order[pp] < res[qq, 1]):
                    res[qq, 0] = d
                    res[qq, 1] = np.float64(order[pp])
                    res[qq, 2] = 0.0 - dx
                    res[qq, 3] = 0.0 - dy
            elif c > (hi0 if uniform_cone else his[qq]) * d:
                return 1, 0, math.sqrt(mp2), 0, 0, 0
    # sqrt is monotone and correctly rounded: sqrt(min d^2) = min sqrt(d^2), bit for bit
    mp = math.sqrt(mp2)
    m = 0
    nd = 0
    for i in range(n):
        a = inv[i]
        ed = res[a, 0]
        if ed < np.inf:
            ex = res[a, 2]
            ey = res[a, 3]
            nearest[i] = np.int64(res[a, 1])
            buf_i[0, m] = i
            buf_f[0, m] = ex
            buf_f[1, m] = ey
            buf_f[2, m] = ed
            buf_f[3, m] = alpha[i]
            dist[i] = ed
            in_fov[i] = 1
            cr = ag[i, 2] * ey - ag[i, 3] * ex          # d sin(delta)
            sgn_d[i] = 1 if cr > 0 else -1
            if abs(cr) <= band * ed + floor:
                buf_i[1, nd] = m
                nd += 1
            m += 1
        else:
            nearest[i] = -1
            dist[i] = np.nan
            in_fov[i] = 0
            sgn_d[i] = 0
    return 0, m, mp, nd, nt, nr


def _k_law(in_fov: NDArray[np.int8], inside: NDArray[np.int8], sgn_td: NDArray[np.int8],
           sgn_d: NDArray[np.int8], mode_old: NDArray[np.int8], ts: FloatArray, vs: FloatArray,
           v_old: FloatArray, t: float, enter_ring: bool, eq20: bool, v_free_in: FloatArray,
           v_max: FloatArray, rate: FloatArray, lam: FloatArray, kappa: FloatArray,
           beta: FloatArray, kk: FloatArray, mode: NDArray[np.int8], cmd: FloatArray
           ) -> None:  # pragma: no cover
    n = in_fov.shape[0]
    for i in range(n):
        md = np.int8(1) if in_fov[i] else np.int8(0)
        if not enter_ring and inside[i]:
            md = np.int8(2)
        if md != mode_old[i]:
            ts[i] = t
            vs[i] = v_old[i]
        mode[i] = md
        if md == 0:                                   # FREE: eqs. (2), (20)
            if eq20:
                dt = t - ts[i]
                v = v_max[i] - (v_max[i] - vs[i]) * math.exp((-rate[i]) * dt)
            else:
                v = v_free_in[i]
            cmd[0, i] = v
            cmd[1, i] = kappa[i] * np.float64(sgn_td[i])
        elif md == 1:                                 # ENGAGED: eq. (6)
            dt = t - ts[i]
            e = vs[i] - lam[i] * dt
            # np.maximum(e, 0.0): e if e > 0 (or NaN), else +0.0 (also for e = -0.0)
            cmd[0, i] = e if (e > 0.0 or e != e) else 0.0
            cmd[1, i] = beta[i] * np.float64(sgn_td[i]) - kk[i] * np.float64(sgn_d[i])
        else:                                         # HOME
            cmd[0, i] = 0.0
            cmd[1, i] = 0.0


def _k_integrate(poses: FloatArray, v: FloatArray, u: FloatArray, dt: float,
                 out: FloatArray, alpha_next: FloatArray, cs_next: FloatArray
                 ) -> None:  # pragma: no cover
    """The arcs into ``out``; also the new headings into ``alpha_next`` and their cos and
    sin by angle addition into ``cs_next`` (2, N) (accurate to a few ulp, not bit for bit:
    only the sensing's banded tests read them, see :class:`_Headings`)."""
    n = poses.shape[1]
    two_pi = 2 * np.pi
    # sin(half), cos(half) of the turn rates met so far in this step (the same values as
    # computing them: sin and cos are functions)
    tab_u = np.empty(8)
    tab_s = np.empty(8)
    tab_c = np.empty(8)
    nt = 0
    for i in range(n):
        a = poses[2, i]
        ui = u[i]
        vi = v[i]
        da = ui * dt
        half = 0.5 * da
        if abs(da) < 1e-9:
            chord = vi * dt
            sh = half                      # |half| < 5e-10: sin(half), cos(half) to 1e-28
            ch = 1.0
        else:
            sh = 0.0
            ch = 1.0
            found = False
            for j in range(nt):
                if tab_u[j] == ui:
                    sh = tab_s[j]
                    ch = tab_c[j]
                    found = True
                    break
            if not found:
                sh = math.sin(half)
                ch = math.cos(half)
                if nt < 8:
                    tab_u[nt] = ui
                    tab_s[nt] = sh
                    tab_c[nt] = ch
                    nt += 1
            chord = vi * sh
            chord = chord / ui
            chord = chord * 2.0
        mid = a + half
        cm = math.cos(mid)
        sm = math.sin(mid)
        out[0, i] = poses[0, i] + chord * cm
        out[1, i] = poses[1, i] + chord * sm
        oa = a + da
        oa = oa + np.pi
        if oa <= 0.0 or oa >= two_pi:
            # np.mod(oa, 2 pi): numba's float % is Python's, numpy's rule (fmod, shifted
            # into [0, 2 pi), +0.0 for a zero remainder); tests/test_numba_path.py checks it
            oa = oa % two_pi
        oa = oa - np.pi
        if oa == -np.pi:
            oa = np.pi
        out[2, i] = oa
        alpha_next[i] = oa
        # the new heading is mid + half up to rounding (and a multiple of 2 pi)
        cs_next[0, i] = cm * ch - sm * sh
        cs_next[1, i] = sm * ch + cm * sh


def _k_filter(far_fov: NDArray[np.bool_], far_sd: NDArray[np.int8], td: NDArray[np.int8],
              inside: NDArray[np.bool_], near_fov_in: NDArray[np.bool_],
              near_sd_in: NDArray[np.int8], fresh: NDArray[np.bool_], far_age: IntArray,
              far_side: NDArray[np.int8], near_age: IntArray, near_hold_side: NDArray[np.int8],
              near_streak: IntArray, near_last_streak: IntArray, near_side: NDArray[np.int8],
              near: NDArray[np.bool_], theta: NDArray[np.int8], ring: NDArray[np.bool_],
              c_theta: IntArray, c_ring: IntArray, c_near: IntArray, far_hold: int,
              near_hold: int, min_streak: int, debounce: int, confirm: int,
              out_fov: NDArray[np.bool_], out_sd: NDArray[np.int8],
              out_near_sd: NDArray[np.int8]) -> None:  # pragma: no cover
    # SignFilterState.apply per agent, the same rules in the same order (state in place)
    for i in range(td.shape[0]):
        # the near hold (hold_update), then the confirmed-streak rule
        det = near_fov_in[i]
        if det:
            near_age[i] = 0
            near_hold_side[i] = near_sd_in[i]
        else:
            near_age[i] = min(near_age[i] + 1, near_hold + 1)
        n_fov = near_age[i] <= near_hold
        n_sd = near_hold_side[i] if n_fov else np.int8(0)
        if min_streak > 1:
            if det:
                near_streak[i] = near_streak[i] + 1
                near_last_streak[i] = near_streak[i]
            else:
                near_streak[i] = 0
            n_fov = det or (n_fov and near_last_streak[i] >= min_streak)
            if not n_fov:
                n_sd = np.int8(0)
        if fresh[i]:
            theta[i] = td[i]
            ring[i] = inside[i]
            near[i] = n_fov
            fresh[i] = False
        # the three debounces (debounce_update)
        if td[i] != theta[i]:
            c_theta[i] += 1
            if c_theta[i] >= debounce:
                theta[i] = td[i]
                c_theta[i] = 0
        else:
            c_theta[i] = 0
        if inside[i] != ring[i]:
            c_ring[i] += 1
            if c_ring[i] >= debounce:
                ring[i] = inside[i]
                c_ring[i] = 0
        else:
            c_ring[i] = 0
        if n_fov != near[i]:
            c_near[i] += 1
            if c_near[i] >= confirm:
                near[i] = n_fov
                c_near[i] = 0
        else:
            c_near[i] = 0
        if n_fov:
            near_side[i] = n_sd
        out_near_sd[i] = near_side[i] if near[i] else np.int8(0)
        # the far hold
        if far_fov[i]:
            far_age[i] = 0
            far_side[i] = far_sd[i]
        else:
            far_age[i] = min(far_age[i] + 1, far_hold + 1)
        held = far_age[i] <= far_hold
        out_fov[i] = held
        out_sd[i] = far_side[i] if held else np.int8(0)


def _k_probe(x: FloatArray, out: FloatArray) -> None:  # pragma: no cover
    for i in range(x.shape[0]):
        out[0, i] = math.sin(x[i])
        out[1, i] = math.cos(x[i])
        out[2, i] = math.exp(-abs(x[i]))


_KERNEL_NAMES = ("_k_cell_pairs", "_k_sense", "_k_law", "_k_integrate", "_k_filter",
                 "_k_probe")
_compiled: SimpleNamespace | None = None


def require_numba() -> Any:
    """The numba module, or :class:`~robotarium_agg.core.errors.BackendUnavailableError`."""
    try:
        import numba
    except ImportError as exc:
        raise BackendUnavailableError(
            "backend: 'numba' needs numba, which is not installed: pip install "
            "'robotarium-agg[fast]' (or use backend='numpy', the default)") from exc
    return numba


def _kernels() -> SimpleNamespace:
    """The compiled kernels (numba's dispatchers; each compiles, or loads from its cache, on
    first call)."""
    global _compiled
    if _compiled is None:
        numba = require_numba()
        g = globals()
        ns = {}
        for name in _KERNEL_NAMES:
            f = g[name]
            f = getattr(f, "py_func", f)
            ns[name[3:]] = numba.njit(cache=True, nogil=True)(f)
        _compiled = SimpleNamespace(**ns)
    return _compiled


def warm_up() -> float:
    """Compile (or load from numba's cache) every kernel for the argument types the simulator
    passes, by a few steps of a small swarm; returns the seconds taken (what the first steps
    of a process would otherwise pay)."""
    from ..core.gains import TABLE_I_SIMULATION
    from .world import SwarmSim, spawn_annulus

    t0 = time.perf_counter()
    k = _kernels()
    poses = spawn_annulus(200, 0.0, 25.0, np.random.default_rng(0), min_spacing=1.5)
    for recovery in ("eq20", "authors"):
        sim = SwarmSim(TABLE_I_SIMULATION, poses, dt=0.05, sensing_method="kdtree",
                       speed_recovery=recovery, backend="numba")
        for _ in range(3):
            sim.step()
    k.probe(np.zeros(4), np.empty((3, 4)))
    from ..core.sign_filter import FILTER_CONFIRMED, SignFilterState
    st = SignFilterState(FILTER_CONFIRMED, 3)
    rec = SignMeasurements(np.array([1, -1, 1], dtype=np.int8), np.array([True, False, True]),
                           np.array([1, 0, -1], dtype=np.int8), np.array([False, True, False]))
    filter_apply(st, rec, rec)
    return time.perf_counter() - t0


def libm_agrees(samples: int = 20000, seed: int = 0) -> bool:
    """Whether numba's ``sin``, ``cos`` and ``exp`` give numpy's values bit for bit on
    ``samples`` random arguments (headings, half turns, eq. 20's exponents)."""
    rng = np.random.default_rng(seed)
    x = np.concatenate([rng.uniform(-4, 4, samples), rng.uniform(-0.2, 0.2, samples),
                        rng.uniform(-60, 0, samples)])
    out = np.empty((3, x.size))
    _kernels().probe(x, out)
    return bool(np.array_equal(out[0], np.sin(x)) and np.array_equal(out[1], np.cos(x))
                and np.array_equal(out[2], np.exp(-np.abs(x))))


# ---------------------------------------------------------------------------------------------
# The pieces the simulator plugs in
# ---------------------------------------------------------------------------------------------

def cell_pairs(xy: FloatArray, r: float, *, sorted_space: bool = True
               ) -> tuple[IntArray, ...] | None:
    """:func:`robotarium_agg.core.neighbours.cell_pairs` compiled: the same arrays (the same
    ``None`` for a grid of more than :data:`MAX_CELLS_PER_AGENT` cells per agent)."""
    n = xy.shape[1]
    x = np.ascontiguousarray(xy[0])
    y = np.ascontiguousarray(xy[1])
    x0, y0 = float(x.min()), float(y.min())
    inv_r = 1.0 / r
    w = int((x.max() - x0) * inv_r) + 3
    h = int((y.max() - y0) * inv_r) + 2
    if w * h > max(MAX_CELLS_PER_AGENT * n, 4096):
        return None
    r2 = (r * (1 + _WIDEN)) ** 2
    order, p, q = _kernels().cell_pairs(x, y, x0, y0, inv_r, r2, w, h)
    if sorted_space:
        return order, p, q
    a, b = order[p], order[q]
    return a, b


class ListedSensor:
    """:func:`~robotarium_agg.core.sensing._sense_listed_signs` compiled (module docstring).

    ``sense(poses, min_pair)`` returns the numpy path's ``(SensingDetail, min_pair)`` bit for
    bit; it calls the numpy path itself for a step with a cone candidate within the band, or
    headings beyond its bound.
    """

    def __init__(self, prep: PreparedSensor, neighbours: NeighbourList,
                 headings: _Headings | None = None) -> None:
        self.prep = prep
        self.neighbours = neighbours
        n = prep.n
        self.n = n
        d_c_max, uniform, lo, hi = _listed_constants(prep.d_c, prep.delta_c, neighbours)
        # writable copies: numba compiles read-only arrays as another type
        self._d_c = np.array(prep.d_c, dtype=np.float64)
        self._d_c_max = float(d_c_max)
        self._uniform = bool(uniform)
        self._uniform_cone = isinstance(lo, float)
        self._lo = np.array(np.broadcast_to(lo, (n,)), dtype=np.float64)
        self._hi = np.array(np.broadcast_to(hi, (n,)), dtype=np.float64)
        lo2, hi2 = _radius_bounds(prep, neighbours)
        self._lo2 = np.array(lo2, dtype=np.float64)
        self._hi2 = np.array(hi2, dtype=np.float64)
        self._tx, self._ty = float(prep.target[0]), float(prep.target[1])
        self._k = _kernels()
        #: steps sensed by the numpy path (a cone candidate in the band, or large headings)
        self.fallbacks = 0
        #: the list's cell order at its last build and its inverse (agent -> position)
        self._order: IntArray | None = None
        self._inv = np.zeros(n, dtype=np.int64)
        # one block for the three row arrays the kernel reads at random: above 4 MiB (N >
        # 43,690) numpy asks the kernel for transparent huge pages (madvise), so that the
        # random reads cost fewer TLB misses
        self._work = np.empty((3, n, 4))
        self._ag, self._rec, self._res = self._work[0], self._work[1], self._work[2]
        self._buf_i = np.empty((4, n), dtype=np.int64)
        self._buf_f = np.empty((4, n))
        self._none = np.zeros(0)
        self._none2 = np.zeros((2, 0))
        #: the integrator's headings and their cos and sin (:class:`_Headings`), if shared
        self.headings: _Headings | None = headings

    def sense(self, poses: FloatArray, min_pair: bool) -> tuple[SensingDetail, float]:
        n = self.n
        xy, alpha = poses[:2], poses[2]
        prep, nb = self.prep, self.neighbours
        if n < 2 or max(float(alpha.max()), -float(alpha.min())) > _CROSS_ALPHA_MAX:
            self.fallbacks += 1
            return _sense_listed_signs(xy, alpha, prep, nb, min_pair)
        order, p, q, bound = nb.sorted_pairs(xy)
        x = np.ascontiguousarray(xy[0])
        y = np.ascontiguousarray(xy[1])
        a = np.ascontiguousarray(alpha)
        if order is not self._order:
            self._order = order
            self._inv[order] = np.arange(n, dtype=np.int64)
        # the record's arrays are written by the kernel (new each step); the work buffers
        # are kept across steps (fresh ones of this size can cost page faults every step)
        nearest = np.empty(n, dtype=np.int64)
        dist = np.empty(n)
        sgn_td = np.empty(n, dtype=np.int8)
        in_fov = np.empty(n, dtype=bool)
        sgn_d = np.empty(n, dtype=np.int8)
        inside = np.empty(n, dtype=bool)
        rel = np.empty((2, n))
        h = self.headings
        a_pred, cs_pred = (h.alpha, h.cs) if h is not None else (self._none, self._none2)
        buf_i, buf_f = self._buf_i, self._buf_f
        status, m, mp, nd, nt, nr = self._k.sense(
            x, y, a, order, self._inv, p, q, self._d_c, self._uniform, self._d_c_max,
            self._lo, self._hi, self._uniform_cone, self._tx, self._ty, self._lo2, self._hi2,
            _sensing._CROSS_BAND, _CROSS_FLOOR, a_pred, cs_pred, self._ag, self._rec,
            self._res, nearest, dist, sgn_td, in_fov.view(np.int8), sgn_d, inside.view(np.int8),
            rel, buf_i, buf_f)
        if status:
            self.fallbacks += 1
            return _sense_listed_signs(xy, alpha, prep, nb, min_pair)
        if min_pair:
            if not (len(p) and mp <= bound):
                # the closest pair may be unlisted: as the numpy path, ask a tree
                from scipy.spatial import cKDTree

                pts = np.ascontiguousarray(xy.T)
                mp = float(cKDTree(pts, balanced_tree=False,
                                   compact_nodes=False).query(pts, k=2)[0][:, 1].min())
        else:
            mp = math.nan
        s = buf_i[0, :m].copy()
        ex, ey, ed, alpha_s = (buf_f[0, :m].copy(), buf_f[1, :m].copy(), buf_f[2, :m].copy(),
                               buf_f[3, :m].copy())
        if nd:
            # chosen agents within the band of sin(delta) = 0: the reference's bearing
            ud = buf_i[1, :nd]                      # entries of s
            pos = _chosen_bearing(ex[ud], ey[ud], ed[ud], alpha_s[ud]) >= 0
            sgn_d[s[ud]] = np.where(pos, 1, -1)
        if nt:
            ut = buf_i[2, :nt]
            rx, ry = rel[0], rel[1]
            pos_t = np.sin(alpha[ut] - np.arctan2(ry[ut], rx[ut])) >= 0
            sgn_td[ut] = np.where(pos_t, 1, -1)
        if nr:
            ur = buf_i[3, :nr]
            inside[ur] = np.hypot(rel[0, ur], rel[1, ur]) <= prep.R_th[ur]
        meas = SignMeasurements._trusted(sgn_td, in_fov, sgn_d, inside)
        detail = object.__new__(_LazyDetail)
        detail.__dict__.update(measurements=meas, nearest=nearest,
                               nearest_obstacle=np.full(n, -1, dtype=np.int64),
                               distance=dist,
                               obstacle_distance=np.full(n, np.inf),
                               _operands=(n, s, ex, ey, ed, alpha_s, rel))
        return detail, mp


class Law:
    """:class:`~robotarium_agg.core.fastpath.FusedLaw` compiled: ``step(meas, t)`` updates the
    controller's state as it does and returns the same (2, N) command."""

    def __init__(self, controller: SwarmController) -> None:
        self.c = controller
        g = controller.gains
        self._g = tuple(np.array(a, dtype=np.float64)
                        for a in (g.v_max, g.recovery_rate, g.lam, g.kappa, g.beta, g.k))
        self._eq20 = controller.speed_recovery == "eq20"
        self._enter_ring = bool(controller.enter_ring)
        self._k = _kernels()
        self._none = np.zeros(controller.n)

    def step(self, meas: SignMeasurements, t: float) -> FloatArray:
        c = self.c
        t = float(t)
        t_last = c._t_last
        if not math.isfinite(t) or t < t_last:
            check_step_inputs(0, t, t_last)   # raises the controller's error
        elapsed = t - t_last if math.isfinite(t_last) else AUTHORS_BLEND_STEP
        c._t_last = t
        s = c.state
        v_max = self._g[0]
        v_free = (self._none if self._eq20
                  else np.ascontiguousarray(authors_free_speed(s.v, v_max, elapsed)))
        n = c.n
        mode = np.empty(n, dtype=np.int8)
        cmd = np.empty((2, n))
        self._k.law(meas.in_fov.view(np.int8), meas.inside_target.view(np.int8),
                    meas.sgn_theta_dot, meas.sgn_delta, s.mode, s.t_switch, s.v_switch, s.v, t,
                    self._enter_ring, self._eq20, v_free, *self._g, mode, cmd)
        s.mode = mode
        s.v = cmd[0].copy()
        return cmd


class _Headings:
    """The arc step compiled (:func:`integrate`), keeping the headings it produced and their
    cos and sin (by angle addition from the arc's ``cos(mid)``, ``sin(mid)`` and the turn's
    ``cos(u dt / 2)``, ``sin(u dt / 2)``: a few ulp from ``cos``/``sin`` of the new heading).

    The next step's :class:`ListedSensor` takes them for every agent whose heading is still
    that value bit for bit (anything that moved an agent in between, a respawn or a pose
    transform, makes it compute ``cos`` and ``sin`` again).  Only the sensing's banded
    tests read them (the cone through ``cos(delta) d``, the two cross products), whose bands
    of 1e-9 are some 10^6 times the difference, so the decisions, and the records, are the
    same as with numpy's ``cos`` and ``sin``: two transcendental functions per agent and step
    saved.
    """

    def __init__(self, n: int) -> None:
        self.alpha = np.zeros(0)
        self.cs = np.zeros((2, 0))
        self._alpha = np.empty(n)
        self._cs = np.empty((2, n))
        self._k = _kernels()

    def integrate(self, poses: FloatArray, v: FloatArray, u: FloatArray,
                  dt: float) -> FloatArray:
        p = np.ascontiguousarray(poses, dtype=np.float64)
        out = np.empty_like(p)
        n = p.shape[1]
        if self._alpha.shape[0] != n:
            self._alpha, self._cs = np.empty(n), np.empty((2, n))
        self._k.integrate(p, np.ascontiguousarray(v, dtype=np.float64),
                          np.ascontiguousarray(u, dtype=np.float64), float(dt), out,
                          self._alpha, self._cs)
        self.alpha, self.cs = self._alpha, self._cs
        return out


def integrate(poses: FloatArray, v: FloatArray, u: FloatArray, dt: float) -> FloatArray:
    """:func:`robotarium_agg.sim.world.integrate_unicycle` compiled (the same arcs, the same
    operations; module docstring)."""
    return _Headings(np.shape(poses)[1]).integrate(poses, v, u, dt)


def filter_apply(state: Any, meas: SignMeasurements, near: SignMeasurements
                 ) -> tuple[SignMeasurements, SignMeasurements]:
    """:meth:`robotarium_agg.core.sign_filter.SignFilterState.apply` compiled: one pass per
    agent of the same rules in the same order, the state updated in place (integer and bit
    logic only, so the same records and state, exactly; ``tests/test_numba_path.py``)."""
    p, n = state.params, state.n
    if meas.n != n or near.n != n:   # the kernel loops over the record: no bounds checks
        raise ShapeError(f"meas, near: expected records of {n} agents (the filter's n), got "
                         f"{meas.n} and {near.n}")
    out_fov = np.empty(n, dtype=bool)
    out_sd = np.empty(n, dtype=np.int8)
    out_near_sd = np.empty(n, dtype=np.int8)
    c = state.count
    _kernels().filter(meas.in_fov, meas.sgn_delta, meas.sgn_theta_dot, meas.inside_target,
                      near.in_fov, near.sgn_delta, state.fresh, state.far_age, state.far_side,
                      state.near_age, state.near_hold_side, state.near_streak,
                      state.near_last_streak, state.near_side, state.near, state.theta,
                      state.ring, c["theta"], c["ring"], c["near"], p.far_hold_steps,
                      p.near_hold_steps, p.near_hold_min_streak, p.homing_debounce_steps,
                      p.near_confirm_steps, out_fov, out_sd, out_near_sd)
    # fresh arrays, handed over (the record's invariants hold as in the numpy path)
    return (SignMeasurements._trusted(state.theta.copy(), out_fov, out_sd, state.ring.copy()),
            SignMeasurements._trusted(near.sgn_theta_dot, state.near.copy(), out_near_sd,
                                      near.inside_target))


def install(policy: Any, world: Any) -> dict[str, bool]:
    """Plug the compiled pieces into a simulator's policy and world where they apply; returns
    which were installed (``neighbours``, ``sensing``, ``near_sensing``, ``law``, ``filter``,
    ``world``; ``near_sensing``: the near sensor of a controller that has one, on its own
    list; ``filter``: the sign filter of a controller that has one, :func:`filter_apply`)."""
    require_numba()
    from ..core.sign_filter import SignFilterState

    done = {"neighbours": False, "sensing": False, "near_sensing": False, "law": False,
            "filter": False, "world": False}
    nb = policy.neighbours
    near_nb = getattr(policy, "near_neighbours", None)
    for lst in (nb, near_nb):
        if lst is not None:
            lst.cell_pairs = cell_pairs
            done["neighbours"] = True
    listed = (policy.sensing_method == "kdtree"
              or (policy.sensing_method == "auto" and policy.n > 150))
    headings = _Headings(policy.n)
    if nb is not None and listed and policy.obstacles is None and policy.fast:
        policy.listed_sensor = ListedSensor(policy.prepared, nb, headings)
        done["sensing"] = True
        if near_nb is not None and policy.near_prepared is not None:
            policy.near_listed_sensor = ListedSensor(policy.near_prepared, near_nb, headings)
            done["near_sensing"] = True
    if policy._fused_law is not None:
        policy._fused_law = Law(policy.controller)
        done["law"] = True
    sf = getattr(policy.controller, "sign_filter", None)
    if isinstance(sf, SignFilterState):
        sf.kernel = filter_apply
        done["filter"] = True
    world.integrate = headings.integrate
    done["world"] = True
    return done
