"""Figures in the style of the paper's Figs. 4-6, drawn from run logs only.

Every function here reads a :class:`~robotarium_agg.io.runlog.LoadedLog` (or a log directory) and
never a live simulator, so a figure can be redrawn from a finished or an interrupted run.
matplotlib is imported lazily through :func:`require_matplotlib`; without it the functions raise
an ImportError naming the extra ``robotarium-agg[plot]``.  Figures are built with
``matplotlib.figure.Figure`` (no pyplot, no GUI backend): headless by construction.

Colours follow Fig. 4: free agents green, engaged agents red; agents stopped inside the target
ring (category 1 of Theorem 1, mode HOME) blue.

Definitions used by the fractions (all over the N agents at one logged step):

* ``engaged``: controller mode ENGAGED (the paper's "engaged subsystem", raw);
* ``engaged_or_home``: mode ENGAGED or HOME;
* ``converged``: Theorem 1's two categories, HOME (stopped inside R_th, C1) or ENGAGED with
  ``v = 0`` (exploratory agents at rest in the engaged subsystem, C2).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..core.errors import LogError, ValueRangeError
from ..core.optional import optional_import
from ..io.runlog import LoadedLog, load_log
from ..robotarium.figure import MODE_COLORS as _MODE_COLORS

__all__ = [
    "MODE_COLORS",
    "at_target_figure",
    "draw_obstacles",
    "lyapunov_figure",
    "lyapunov_series",
    "mode_fractions",
    "mode_switches",
    "obstacle_figure",
    "require_matplotlib",
    "snapshot",
    "stability_figure",
    "step_at",
]

FloatArray = NDArray[np.float64]

#: Mode -> colour (FREE, ENGAGED, HOME).
MODE_COLORS = _MODE_COLORS  # robotarium.figure's: one colour per mode everywhere
MODE_LABELS = {0: "free", 1: "engaged", 2: "home (stopped in R_th)"}


def require_matplotlib() -> Any:
    """Import matplotlib or raise an ImportError that names the ``plot`` extra."""
    optional_import("matplotlib.figure", extra="plot", needed_by="robotarium_agg.viz.plots")
    return optional_import("matplotlib", extra="plot", needed_by="robotarium_agg.viz.plots")


def _as_log(log: LoadedLog | str | os.PathLike[str]) -> LoadedLog:
    return log if isinstance(log, LoadedLog) else load_log(log)


def _need(log: LoadedLog, *fields: str) -> None:
    missing = [f for f in fields if f not in log]
    if missing:
        raise LogError(f"log: expected fields {list(fields)}, missing {missing} "
                       f"(an empty or foreign log?)")


def _meta_float(log: LoadedLog, *path: str, default: float | None = None) -> float:
    d: Any = log.meta
    for p in path:
        if not isinstance(d, Mapping) or p not in d:
            if default is None:
                raise LogError(f"log meta: expected {'/'.join(path)}")
            return default
        d = d[p]
    return float(d)


def _target(log: LoadedLog) -> tuple[float, float]:
    t = log.meta.get("target", (0.0, 0.0))
    return float(t[0]), float(t[1])


def step_at(log: LoadedLog, t: float) -> int:
    """Index of the logged step closest to time ``t`` [s]."""
    _need(log, "t")
    return int(np.argmin(np.abs(log["t"] - t)))


# --------------------------------------------------------------------------------------------
# Derived series (numpy only)
# --------------------------------------------------------------------------------------------


def mode_fractions(log: LoadedLog | str | os.PathLike[str]) -> dict[str, FloatArray]:
    """Fractions of agents per logged step: ``t`` [s], ``free``, ``engaged``, ``home``,
    ``engaged_or_home`` and ``converged`` (HOME, or ENGAGED with v = 0); see the module docstring.
    """
    lg = _as_log(log)
    _need(lg, "t", "mode", "v")
    mode, v = lg["mode"], lg["v"]
    n = mode.shape[1]
    eng = mode == 1
    home = mode == 2
    return {
        "t": lg["t"].astype(float),
        "free": (mode == 0).sum(axis=1) / n,
        "engaged": eng.sum(axis=1) / n,
        "home": home.sum(axis=1) / n,
        "engaged_or_home": (eng | home).sum(axis=1) / n,
        "converged": (home | (eng & (v <= 0))).sum(axis=1) / n,
    }


def mode_switches(mode: NDArray[np.int8]) -> NDArray[np.int64]:
    """Number of FREE <-> ENGAGED switches of each agent in a (T, N) mode history."""
    m = np.asarray(mode)
    a, b = m[:-1], m[1:]
    fe = ((a == 0) & (b == 1)) | ((a == 1) & (b == 0))
    return fe.sum(axis=0).astype(np.int64)


def lyapunov_series(log: LoadedLog | str | os.PathLike[str], agent: int, *, gamma: float = 2.0
                    ) -> tuple[FloatArray, FloatArray, NDArray[np.int8]]:
    """The active Lyapunov function of one agent over the logged steps.

    ``V_f = 1 + cos(alpha - theta)`` (eq. 4) while FREE or HOME and
    ``V_e = V_f + gamma (cos(delta_ij) - cos(delta_c))`` (eqs. 10-11) while ENGAGED, with
    ``theta`` the agent's polar angle about O (from the logged pose) and ``delta_ij`` the logged
    bearing of its closest agent or virtual agent in the cone.

    Returns
    -------
    t : (T,) array [s]
    V : (T,) array (dimensionless)
    mode : (T,) int8 array
    """
    from ..core.metrics import lyapunov

    lg = _as_log(log)
    _need(lg, "t", "poses", "mode", "bearing")
    n = lg["mode"].shape[1]
    if not 0 <= agent < n:
        raise ValueRangeError(f"agent: expected an index in [0, {n}), got {agent}")
    ox, oy = _target(lg)
    p = lg["poses"][:, :, agent].astype(float)
    theta = np.arctan2(p[:, 1] - oy, p[:, 0] - ox)
    mode = lg["mode"][:, agent]
    delta_c = _meta_float(lg, "gains", "delta_c")
    v = lyapunov(mode, p[:, 2], theta, lg["bearing"][:, agent].astype(float), delta_c, gamma)
    return lg["t"].astype(float), v, mode


# --------------------------------------------------------------------------------------------
# Drawing helpers
# --------------------------------------------------------------------------------------------


def draw_obstacles(ax: Any, obstacles: Sequence[Mapping[str, Any]], *, color: str = "k") -> None:
    """Draw obstacles described as in a log's meta: ``{"type": "circle", "center", "radius"}`` or
    ``{"type": "polyline", "points", "closed"}`` [m]."""
    require_matplotlib()
    from matplotlib.patches import Circle, Polygon

    for o in obstacles:
        if o["type"] == "circle":
            ax.add_patch(Circle(tuple(o["center"]), float(o["radius"]), facecolor="0.75",
                                edgecolor=color, lw=1.2))
        else:
            pts = np.asarray(o["points"], dtype=float)
            if o.get("closed", False):
                ax.add_patch(Polygon(pts, closed=True, facecolor="0.75", edgecolor=color, lw=1.2))
            else:
                ax.plot(pts[:, 0], pts[:, 1], color=color, lw=2.5, solid_capstyle="round")


def snapshot(ax: Any, log: LoadedLog | str | os.PathLike[str], k: int, *,
             marker_size: float = 4.0, title: bool = True,
             extent: tuple[float, float, float, float] | None = None) -> None:
    """Agents of logged step ``k`` coloured by mode, with the target ring and any obstacles."""
    require_matplotlib()
    from matplotlib.patches import Circle

    lg = _as_log(log)
    _need(lg, "t", "poses", "mode")
    p, mode = lg["poses"][k], lg["mode"][k]
    ox, oy = _target(lg)
    r_th = _meta_float(lg, "gains", "R_th")
    draw_obstacles(ax, lg.meta.get("obstacles", []))
    ax.add_patch(Circle((ox, oy), r_th, fill=False, ec="k", lw=0.8, ls="--"))
    ax.plot([ox], [oy], "k+", ms=6)
    for m, c in MODE_COLORS.items():
        sel = mode == m
        if sel.any():
            ax.scatter(p[0, sel], p[1, sel], s=marker_size, c=c, lw=0, label=MODE_LABELS[m])
    ax.set_aspect("equal")
    if extent is not None:
        ax.set_xlim(extent[0], extent[1])
        ax.set_ylim(extent[2], extent[3])
    if title:
        ax.set_title(f"t = {float(lg['t'][k]):.0f} s", fontsize=9)
    ax.set_xlabel("x [m]", fontsize=7, labelpad=1)
    ax.set_ylabel("y [m]", fontsize=7, labelpad=1)
    ax.tick_params(labelsize=7)


def _extent(poses: NDArray[Any], target: tuple[float, float], pad: float = 3.0
            ) -> tuple[float, float, float, float]:
    x, y = poses[:, 0].ravel(), poses[:, 1].ravel()
    return (min(float(x.min()), target[0]) - pad, max(float(x.max()), target[0]) + pad,
            min(float(y.min()), target[1]) - pad, max(float(y.max()), target[1]) + pad)


def _mode_line(ax: Any, t: FloatArray, y: FloatArray, mode: NDArray[np.int8]) -> None:
    from matplotlib.collections import LineCollection

    pts = np.stack([t, y], axis=1)
    segs = np.stack([pts[:-1], pts[1:]], axis=1)
    colors = [MODE_COLORS[int(m)] for m in mode[:-1]]
    ax.add_collection(LineCollection(list(segs), colors=colors, linewidths=1.0))
    ax.set_xlim(float(t[0]), float(t[-1]))
    finite = y[np.isfinite(y)]
    top = float(finite.max()) if finite.size else 1.0
    ax.set_ylim(-0.05 * max(top, 1.0), 1.08 * max(top, 1.0))


def _mode_legend(ax: Any, modes: Sequence[int] = (0, 1, 2), **kw: Any) -> None:
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color=MODE_COLORS[m], marker="o", ls="", label=MODE_LABELS[m])
               for m in modes]
    ax.legend(handles=handles, **kw)


# --------------------------------------------------------------------------------------------
# The paper's figures
# --------------------------------------------------------------------------------------------


def stability_figure(log: LoadedLog | str | os.PathLike[str], *, snapshot_times: Sequence[float],
                     perturb_time: float | None = None, marker_size: float = 2.0) -> Any:
    """Fig. 4: fractions of agents over time (a) and mode-coloured snapshots (b)-(f).

    The top panel shows ``converged`` (HOME, or ENGAGED with v = 0), ``engaged_or_home`` and the
    raw ``engaged`` fraction, the perturbation instant as a solid line and the snapshot times as
    thin black lines.  Returns a ``matplotlib.figure.Figure``.
    """
    require_matplotlib()
    from matplotlib.figure import Figure

    lg = _as_log(log)
    fr = mode_fractions(lg)
    ns = len(snapshot_times)
    ext = _extent(lg["poses"][[step_at(lg, ts) for ts in snapshot_times]], _target(lg))
    # A fixed layout in inches (no constrained layout: it costs a second full text-measuring
    # pass, about half a second of this figure's time at N = 800).  Top: the fractions, their
    # legend in a right-hand margin; bottom: ns equal-aspect snapshots, the mode legend after
    # the last one.
    w = 2.3 * max(ns, 3)
    left, right, legend_w, gap = 0.75, 0.12, 3.3, 0.45
    snap_w = (w - left - right - 1.45 - (ns - 1) * gap) / ns
    snap_h = snap_w * (ext[3] - ext[2]) / (ext[1] - ext[0])
    top_h, bottom, mid, title = 2.4, 0.42, 0.85, 0.3
    h = title + top_h + mid + snap_h + bottom
    fig = Figure(figsize=(w, h), dpi=100)

    def rect(x0: float, y0: float, dx: float, dy: float) -> tuple[float, float, float, float]:
        return (x0 / w, y0 / h, dx / w, dy / h)

    ax = fig.add_axes(rect(left, bottom + snap_h + mid, w - left - right - legend_w, top_h))
    ax.plot(fr["t"], 100 * fr["converged"], color="k", lw=1.8,
            label="converged: home (stopped in R_th) + engaged with v = 0")
    ax.plot(fr["t"], 100 * fr["engaged_or_home"], color="#d62728", lw=1.2, ls="--",
            label="mode engaged + home")
    ax.plot(fr["t"], 100 * fr["engaged"], color="#d62728", lw=1.0, ls=":",
            label="mode engaged (raw)")
    ax.plot(fr["t"], 100 * fr["free"], color=MODE_COLORS[0], lw=1.0, label="mode free")
    if perturb_time is not None:
        ax.axvline(perturb_time, color="k", lw=2.0)
        ax.text(perturb_time, 3, "  perturbation", fontsize=8, va="bottom")
    for ts in snapshot_times:
        ax.axvline(ts, color="k", lw=0.6)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("agents [%]")
    ax.set_ylim(0, 102)
    ax.set_xlim(float(fr["t"][0]), float(fr["t"][-1]))
    # right of the axes, never over the curves (the margin is legend_w wide)
    ax.legend(fontsize=7.5, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    ax.set_title(f"(a) subsystem composition, N = {lg['mode'].shape[1]}", fontsize=10)
    letters = "bcdefghij"
    for i, ts in enumerate(snapshot_times):
        a = fig.add_axes(rect(left + i * (snap_w + gap), bottom, snap_w, snap_h))
        k = step_at(lg, ts)
        snapshot(a, lg, k, marker_size=marker_size, extent=ext, title=False)
        a.set_title(f"({letters[i]}) t = {float(lg['t'][k]):.0f} s", fontsize=9)
    _mode_legend(fig.axes[-1], fontsize=6.5, loc="upper left", bbox_to_anchor=(1.04, 1.0),
                 markerscale=0.8, borderaxespad=0.0)
    return fig


def lyapunov_figure(log: LoadedLog | str | os.PathLike[str], agents: Mapping[str, int], *,
                    gamma: float = 2.0) -> Any:
    """Fig. 5: the active Lyapunov function (4) or (10)-(11) of chosen agents, coloured by mode.

    ``agents`` maps a panel title to an agent index.
    """
    require_matplotlib()
    from matplotlib.figure import Figure

    lg = _as_log(log)
    fig = Figure(figsize=(3.4 * len(agents), 3.1), dpi=100, layout="constrained")
    axes = fig.subplots(1, len(agents), squeeze=False)[0]
    for ax, (title, i) in zip(axes, agents.items()):
        t, v, mode = lyapunov_series(lg, i, gamma=gamma)
        _mode_line(ax, t, v, mode)
        ax.set_title(title, fontsize=8.5)
        ax.set_xlabel("t [s]")
        ax.tick_params(labelsize=8)
    axes[0].set_ylabel(f"V_f (4) or V_e (10)-(11), gamma = {gamma:g}", fontsize=8.5)
    _mode_legend(axes[-1], fontsize=7, loc="upper right")
    return fig


def obstacle_figure(log: LoadedLog | str | os.PathLike[str], *, snapshot_times: Sequence[float],
                    d_phi: float, title: str = "", marker_size: float = 4.0) -> Any:
    """Fig. 6: snapshots among the obstacles and the minimum agent-obstacle distance over time.

    The bottom panel plots ``min_i`` of the distance from agent ``i`` to the closest obstacle
    boundary [m] at every logged step, with ``d_phi`` as a dashed line.
    """
    require_matplotlib()
    from matplotlib.figure import Figure

    lg = _as_log(log)
    _need(lg, "t", "obstacle_distance")
    ns = len(snapshot_times)
    ext = _extent(lg["poses"], _target(lg), pad=2.0)
    for ob in lg.meta.get("obstacles", []):
        pts = (np.asarray([ob["center"]]) if ob["type"] == "circle" else np.asarray(ob["points"]))
        r = float(ob.get("radius", 0.0))
        ext = (min(ext[0], float(pts[:, 0].min()) - r - 1), max(ext[1], float(pts[:, 0].max()) + r + 1),
               min(ext[2], float(pts[:, 1].min()) - r - 1), max(ext[3], float(pts[:, 1].max()) + r + 1))
    w = 3.3 * ns
    snap_h = (w / ns) * (ext[3] - ext[2]) / (ext[1] - ext[0]) + 0.5
    fig = Figure(figsize=(w, snap_h + 2.6), dpi=100, layout="constrained")
    gs = fig.add_gridspec(2, ns, height_ratios=[snap_h, 2.2])
    for i, ts in enumerate(snapshot_times):
        a = fig.add_subplot(gs[0, i])
        snapshot(a, lg, step_at(lg, ts), marker_size=marker_size, extent=ext)
    _mode_legend(fig.axes[0], fontsize=7, loc="lower left")
    ax = fig.add_subplot(gs[1, :])
    od = lg["obstacle_distance"].astype(float).min(axis=1)
    ax.plot(lg["t"], od, color="k", lw=1.2, label="min over agents of distance to obstacles")
    ax.axhline(d_phi, color="#d62728", ls="--", lw=1.0, label=f"d_phi = {d_phi:g} m")
    top = float(np.max(od[np.isfinite(od)], initial=d_phi))
    ax.set_ylim(0, 1.1 * max(top, 2 * d_phi))
    ax.set_xlabel("t [s]")
    ax.set_ylabel("distance [m]")
    ax.legend(fontsize=7.5, loc="upper right")
    if title:
        fig.suptitle(title, fontsize=10)
    return fig


def at_target_figure(series: Mapping[str, FloatArray], t: FloatArray, *, title: str = "") -> Any:
    """Fractions of agents "at O" over time, one line per definition (``series`` label -> (T,))."""
    require_matplotlib()
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.0, 3.6), dpi=100, layout="constrained")
    ax = fig.add_subplot()
    styles = ["-", "--", ":", "-."]
    for i, (label, y) in enumerate(series.items()):
        ax.plot(t, 100 * np.asarray(y), ls=styles[i % 4], lw=1.5, label=label)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("agents [%]")
    ax.set_ylim(0, 102)
    ax.set_xlim(float(t[0]), float(t[-1]))
    ax.legend(fontsize=7.5, loc="lower right")
    if title:
        ax.set_title(title, fontsize=10)
    return fig
