"""Robotarium experiments: a :class:`~robotarium_agg.robotarium.scenarios.Scenario` run in rps (v1 or v2).

:func:`run_experiment` builds the session (:class:`~robotarium_agg.robotarium.rps_compat.RobotariumSession`,
with v2's drive-in unless ``skip_init``), the adapter, the per-step :class:`RunLog`, and writes

* ``log/`` -- RunLog chunks: poses, modes, commands (nominal / saturated / sent), sign
  measurements, safety-net interventions, check-point distances;
* ``metrics.json`` -- see :func:`compute_metrics`;
* ``verifier_report.json`` -- collisions, boundary exits, actuator warnings, duration with the
  drive-in, accepted yes/no with reasons, like the testbed's verifier (:func:`verifier_report`).

The figures (``trajectories.png``, ``aggregation.png``) are drawn from the log afterwards by
:func:`robotarium_agg.viz.scenario.plot_run`; the live rps figure gets the target ring and the
obstacles from :func:`robotarium_agg.robotarium.figure.draw_scenario`.

A submission for the real testbed is one generated file instead
(:mod:`robotarium_agg.testbed.submission`); :mod:`robotarium_agg.testbed.returned` turns its
returned data files into the same metrics and plots.

"Reached the target" means inside the target ring, ``R_i <= R_th``, at the end of the run.
Theorem 1's "converged" (mode HOME, or ENGAGED with ``v = 0``) is reported beside it.

Units: m, rad, s.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..core.controller import ENGAGED, HOME
from ..core.errors import OptionError, ValueRangeError
from ..core.obstacles import Circle, ObstacleSet
from ..io.runlog import RunLog, write_json
from .adapter import AggregationAdapter
from .figure import draw_scenario
from .platform import GTERNAL, TESTBED, check_distances, outside_arena
from .scenarios import Scenario, check_reachable

__all__ = [
    "DRIVE_IN_BUDGETS",
    "DRIVE_IN_ESTIMATE",
    "LOG_FIELDS",
    "METHODS",
    "compute_metrics",
    "drive_in_budget",
    "estimated_duration",
    "obstacle_records",
    "obstacle_segments",
    "run_experiment",
    "verifier_report",
]

FloatArray = NDArray[np.float64]

#: Budget for v2's drive-in [s]: measured 32 s (N=5), 70 s (N=10), 91 s (N=20) on a 0.6 x 0.4 m
#: grid (facts §1.3), 47-60 s for the ring's 20 robots and 159 s for path_markers' 12 (clustered
#: in one corner, far from most charger slots; rps v2 2.1.0 headless, `robotarium-agg submit`);
#: we budget 240 s for any N <= 20, more for the scenarios of :data:`DRIVE_IN_BUDGETS`.
DRIVE_IN_ESTIMATE = 240.0
#: Scenarios whose drive-in needs a larger budget [s]. ``obstacles``: rps v2 draws the robots'
#: start (charger) slots at random, and the 16 robots' drive-in to their places around the
#: obstacle took 97-526 s from run to run (rps v2 2.1.0 headless, ``robotarium-agg preflight``
#: and ``submit``); 600 s covers the slowest seen with about 14 % to spare (declared 720 s).
DRIVE_IN_BUDGETS: dict[str, float] = {"obstacles": 600.0}
#: Fields saved per step (RunLog and the bundle's .npy files).
LOG_FIELDS = ("t", "poses", "mode", "nominal", "saturated", "sent", "intervened",
              "min_check_distance")
_SERIES_EVERY = 30  # steps between samples of the time series in metrics.json (~1 s)
#: Controllers a Robotarium run can use: the paper's sign-only controller, or the baseline of
#: ref. [37], a straight-line nominal controller under the testbed's barrier certificate
#: (:mod:`robotarium_agg.robotarium.barrier_method`).
#: ``"ours"``: the tight sign-only law (:mod:`robotarium_agg.core.tight_law`, ``TIGHT_GTERNAL``).
METHODS = ("paper", "barrier", "ours")


def _check_method(method: str, *, safety_net: bool = False) -> str:
    if method not in METHODS:
        raise OptionError(f"method: expected one of {list(METHODS)}, got {method!r}")
    if safety_net and method == "barrier":
        raise OptionError("safety_net: not with method='barrier' (it already runs the testbed's "
                          "barrier certificate)")
    return method


def drive_in_budget(scenario: str) -> float:
    """The drive-in budget of the scenario named ``scenario`` [s] (:data:`DRIVE_IN_BUDGETS`,
    else :data:`DRIVE_IN_ESTIMATE`)."""
    return DRIVE_IN_BUDGETS.get(scenario, DRIVE_IN_ESTIMATE)


def estimated_duration(scenario: Scenario, duration: float | None = None) -> float:
    """Controller time plus the drive-in budget [s]: what to declare on the testbed form."""
    d = scenario.duration if duration is None else float(duration)
    return d + drive_in_budget(scenario.name)


def obstacle_records(obstacles: ObstacleSet) -> list[dict[str, Any]]:
    """The obstacles as JSON-friendly dicts (for logs, plots and returned data) [m]."""
    out: list[dict[str, Any]] = []
    for o in obstacles:
        if isinstance(o, Circle):
            out.append({"kind": "circle", "center": [float(c) for c in o.center],
                        "radius": float(o.radius), "label": o.label})
        else:
            out.append({"kind": "polyline", "points": np.asarray(o.points).tolist(),
                        "closed": bool(o.closed), "label": o.label})
    return out


def obstacle_segments(obstacles: ObstacleSet, *, circle_sides: int = 24) -> FloatArray | None:
    """Obstacles as rps v2 line segments (M, 2, 2) [m] (circles as polygons), or None."""
    segs: list[FloatArray] = []
    for o in obstacles:
        if isinstance(o, Circle):
            a = np.linspace(0.0, 2 * np.pi, circle_sides + 1)
            pts = np.stack([o.center[0] + o.radius * np.cos(a),
                            o.center[1] + o.radius * np.sin(a)], axis=1)
            segs.extend(np.stack([pts[:-1], pts[1:]], axis=1))
        else:
            a_, b_ = o.edges()
            segs.extend(np.stack([a_, b_], axis=1))
    return np.array(segs, dtype=float) if segs else None


def _scenario_meta(scenario: Scenario) -> dict[str, Any]:
    return {"scenario": scenario.name, "seed": scenario.seed, "n": scenario.n,
            "target": list(scenario.target), "R_th": scenario.gains.R_th,
            "gains": scenario.gains.as_dict(), "enter_ring": scenario.enter_ring,
            "duration": scenario.duration, "obstacles": obstacle_records(scenario.obstacles),
            "initial_poses": scenario.initial_poses.tolist(),
            "description": scenario.description}


def compute_metrics(arrays: Mapping[str, NDArray[Any]], *, target: tuple[float, float],
                    R_th: float) -> dict[str, Any]:
    """Aggregation metrics of one run from its logged arrays.

    Parameters
    ----------
    arrays : mapping
        At least ``t`` (T,) [s], ``poses`` (T, 3, N), ``mode`` (T, N), ``nominal``,
        ``saturated`` (T, 2, N) and optionally ``intervened`` (T,).
    target : (float, float)
        O [m].
    R_th : float
        Target ring radius [m].

    Returns
    -------
    dict
        ``series`` (t, mean distance, fraction inside R_th, engaged fraction, about every
        second), final ``inside_fraction`` / ``inside_count`` (reached the target),
        ``engaged_fraction``, ``converged_fraction`` (HOME, or ENGAGED with v = 0),
        ``min_check_distance`` (smallest distance between the v2 check points, 0.025 m ahead,
        over the run [m]), ``collision_pair_steps_v2`` and ``boundary_steps`` recomputed from
        the poses, ``saturation_steps`` (steps where the wheel saturation changed a command),
        ``safety_net_interventions``.
    """
    t = np.asarray(arrays["t"], dtype=float)
    p = np.asarray(arrays["poses"], dtype=float)
    mode = np.asarray(arrays["mode"])
    if p.ndim != 3 or p.shape[1] != 3 or len(t) != p.shape[0]:
        raise ValueRangeError(f"arrays['poses']: expected (T, 3, N) with T = len(t) = {len(t)}, "
                              f"got {p.shape}")
    T, _, n = p.shape
    d = np.hypot(p[:, 0] - target[0], p[:, 1] - target[1])
    inside = d <= R_th
    engaged = mode == ENGAGED
    v_nom = np.asarray(arrays["nominal"])[:, 0]
    converged = (mode == HOME) | (engaged & (np.abs(v_nom) <= 1e-9))
    if n > 1:
        dd = check_distances(p, GTERNAL)
        min_check = float(dd.min())
        pair_steps = int(np.count_nonzero(dd <= GTERNAL.collision_distance))
        i, j = np.triu_indices(n, k=1)
        cc = np.hypot(p[:, 0, i] - p[:, 0, j], p[:, 1, i] - p[:, 1, j])
        min_centre = float(cc.min())
    else:
        min_check = min_centre = math.inf
        pair_steps = 0
    outside = outside_arena(p)
    sat = np.asarray(arrays["saturated"])
    nom = np.asarray(arrays["nominal"])
    sat_steps = int(np.count_nonzero(np.any(np.abs(sat - nom) > 1e-12, axis=(1, 2))))
    inter = arrays.get("intervened")
    idx = np.unique(np.r_[np.arange(0, T, _SERIES_EVERY), T - 1]) if T else np.zeros(0, int)
    return {
        "n": int(n),
        "steps": int(T),
        "controller_seconds": float(T * TESTBED.time_step),
        "R_th": float(R_th),
        "target": [float(target[0]), float(target[1])],
        "series": {
            "t": t[idx].round(3).tolist(),
            "mean_distance": d[idx].mean(axis=1).round(4).tolist(),
            "inside_fraction": inside[idx].mean(axis=1).round(4).tolist(),
            "engaged_fraction": engaged[idx].mean(axis=1).round(4).tolist(),
        },
        "mean_distance_initial": float(d[0].mean()) if T else math.nan,
        "mean_distance_final": float(d[-1].mean()) if T else math.nan,
        "inside_count": int(inside[-1].sum()) if T else 0,
        "inside_fraction": float(inside[-1].mean()) if T else 0.0,
        "engaged_fraction": float(engaged[-1].mean()) if T else 0.0,
        "home_fraction": float((mode[-1] == HOME).mean()) if T else 0.0,
        "converged_fraction": float(converged[-1].mean()) if T else 0.0,
        "min_check_distance": min_check,
        "min_centre_distance": min_centre,
        "collision_pair_steps_v2": pair_steps,
        "boundary_steps": int(np.count_nonzero(outside.any(axis=1))),
        "saturation_steps": sat_steps,
        "safety_net_interventions": (None if inter is None
                                     else int(np.count_nonzero(np.asarray(inter)))),
    }


def verifier_report(*, n: int, collisions: int, boundary: int, actuator: int,
                    duration: float, declared_duration: float | None = None,
                    simulator_verdict: str | None = None,
                    extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """A report shaped like the testbed verifier's (robotarium-facts.md §4.3).

    Hard errors are collisions (pair-steps by the v2 rule) and boundary exits (steps with a
    robot centre outside the arena); actuator warnings are reported but do not reject. Also
    rejected: more than 20 robots, a run longer than 900 s, or longer than 1.5 x the declared
    duration (the MATLAB verifier's ``ExceededDuration``).
    """
    reasons = []
    if n > TESTBED.max_robots:
        reasons.append(f"TooManyRobots: {n} robots, the testbed takes at most {TESTBED.max_robots}")
    if collisions > 0:
        reasons.append(f"RobotsTooClose: {collisions} pair-steps with check points "
                       f"<= {GTERNAL.collision_distance} m apart")
    if boundary > 0:
        reasons.append(f"RobotsOutsideBoundaries: {boundary} steps with a robot outside the arena")
    if duration > TESTBED.max_duration:
        reasons.append(f"ExceededDuration: {duration:.1f} s > {TESTBED.max_duration:.0f} s")
    if declared_duration is not None and duration > 1.5 * declared_duration:
        reasons.append(f"ExceededDuration: {duration:.1f} s > 1.5 x declared "
                       f"{declared_duration:.1f} s")
    if simulator_verdict == "errors":
        reasons.append("the simulator's own end-of-run report lists errors")
    rep: dict[str, Any] = {
        "number_of_robots": int(n), "collisions": int(collisions),
        "boundary_exits": int(boundary), "actuator_warnings": int(actuator),
        "duration_seconds": round(float(duration), 3),
        "declared_duration_seconds": declared_duration,
        "accepted": not reasons, "reasons": reasons,
    }
    if extra:
        rep.update(extra)
    return rep


def _make_session(scenario: Scenario, *, show: bool, skip_init: bool,
                  max_drive_in_steps: int) -> Any:
    from .rps_compat import RobotariumSession
    return RobotariumSession(scenario.n, scenario.initial_poses, show_figure=show,
                             sim_in_real_time=show, skip_initialization=skip_init,
                             obstacles=obstacle_segments(scenario.obstacles),
                             max_drive_in_steps=max_drive_in_steps, seed=scenario.seed)


def _draw_on_session(session: Any, scenario: Scenario) -> None:
    ax = session.axes
    if ax is None:
        return
    draw_scenario(ax, target=scenario.target, R_th=scenario.gains.R_th,
                  obstacles=obstacle_records(scenario.obstacles))


class _SessionBackend:
    """The adapter's Backend over a RobotariumSession (adds ``time_step`` [s])."""

    def __init__(self, session: Any) -> None:
        self.session = session
        self.time_step = float(session.constants.time_step)

    def get_poses(self) -> FloatArray:
        return self.session.get_poses()  # type: ignore[no-any-return]

    def set_velocities(self, velocities: FloatArray) -> None:
        self.session.set_velocities(velocities)

    def step(self) -> None:
        self.session.step()


def _barrier_loop(scenario: Scenario, session: Any, log: RunLog | None, *, steps: int,
                  progress: Any = None) -> Any:
    from .barrier_method import BarrierPolicy, BarrierRunner
    runner = BarrierRunner(_SessionBackend(session),
                           BarrierPolicy(scenario.n, target=scenario.target,
                                         v_max=scenario.gains.v_max))
    for k in range(steps):
        rec = runner.step()
        if log is not None:
            log.append(**rec.log_fields())
        if progress is not None and (k % 300 == 0 or k == steps - 1):
            progress(runner.summary_now())
    return runner


def _loop(scenario: Scenario, session: Any, log: RunLog | None, *, safety_net: bool,
          steps: int, progress: Any = None, method: str = "paper") -> tuple[Any, Any]:
    if method == "barrier":
        return _barrier_loop(scenario, session, log, steps=steps, progress=progress), None
    net = None
    if safety_net:
        from .commands import BarrierSafetyNet
        net = BarrierSafetyNet()
    ctrl = None
    if method == "ours":
        from ..core.tight_law import TIGHT_GTERNAL, TightController
        ctrl = TightController(scenario.gains, scenario.n, TIGHT_GTERNAL, dt=TESTBED.time_step)
    ad = AggregationAdapter(_SessionBackend(session), scenario.gains, scenario.n, target=scenario.target,
                            obstacles=scenario.obstacles, safety_net=net, log=None,
                            enter_ring=scenario.enter_ring, controller=ctrl)
    for k in range(steps):
        rec = ad.step()
        if log is not None:
            log.append(t=np.float64(rec.t), poses=rec.poses, mode=rec.mode, nominal=rec.nominal,
                       saturated=rec.saturated, sent=rec.sent,
                       intervened=np.bool_(rec.intervened),
                       min_check_distance=np.float64(rec.min_check_distance),
                       in_fov=rec.detail.measurements.in_fov,
                       sgn_theta_dot=rec.detail.measurements.sgn_theta_dot,
                       sgn_delta=rec.detail.measurements.sgn_delta,
                       inside_target=rec.detail.measurements.inside_target)
        if progress is not None and (k % 300 == 0 or k == steps - 1):
            progress(ad.summary_now())
    return ad, net


def _steps_for(scenario: Scenario, duration: float | None) -> int:
    d = scenario.duration if duration is None else float(duration)
    if not (math.isfinite(d) and d > 0):
        raise ValueRangeError(f"duration: expected a positive number of seconds, got {duration!r}")
    return max(1, round(d / TESTBED.time_step))


def run_experiment(scenario: Scenario, out_dir: str | os.PathLike[str], *, show: bool = False,
                   skip_init: bool = False, safety_net: bool = False,
                   duration: float | None = None, max_drive_in_steps: int = 10_000,
                   verbose: bool = False,
                   method: str = "paper",
                   on_progress: Callable[[Mapping[str, Any]], None] | None = None,
                   ) -> dict[str, Any]:
    """Run one scenario in the installed rps and write log, metrics and report.

    The plots are drawn from the log afterwards, by the caller:
    :func:`robotarium_agg.viz.scenario.plot_run` (as ``robotarium-agg run`` does).

    Parameters
    ----------
    scenario : Scenario
    out_dir : path
        Created if needed; ``log/``, ``metrics.json`` and ``verifier_report.json`` go there.
    show : bool
        Show the live rps figure in real time (default headless: Agg, no throttling).
    skip_init : bool
        Skip rps v2's drive-in (v1 has none). The testbed always runs it.
    safety_net : bool
        Put the testbed's barrier certificate behind the controller and count its
        interventions (off by default: the paper claims collision avoidance without it).
    duration : float, optional
        Controller time after the drive-in [s]; default ``scenario.duration``.
    max_drive_in_steps : int
        Guard on v2's drive-in.
    verbose : bool
        Print progress lines and the simulator's end-of-run report.
    on_progress : callable, optional
        Called about every 10 s of simulated time with the adapter's ``summary_now()`` (``t``
        [s], ``home``, ``engaged``, ``n``, ...), e.g. to draw a progress bar (not with
        ``verbose``).
    method : {"paper", "barrier"}
        ``"paper"``: the sign-only controller (:class:`AggregationAdapter`). ``"barrier"``: the
        baseline of ref. [37], straight-line nominal at the gains' ``v_max`` under the testbed's
        barrier certificate (:class:`~robotarium_agg.robotarium.barrier_method.BarrierRunner`); its
        ``mode`` is constant, so its engaged / converged fractions are 0.

    Returns
    -------
    dict
        The metrics (as written to ``metrics.json``).

    Raises
    ------
    OptionError
        Unknown ``method``, or ``safety_net`` with ``method="barrier"``.
    """
    for name, val in (("show", show), ("skip_init", skip_init), ("safety_net", safety_net),
                      ("verbose", verbose)):
        if not isinstance(val, bool):
            raise ValueRangeError(f"{name}: expected a bool, got {val!r}")
    _check_method(method, safety_net=safety_net)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    steps = _steps_for(scenario, duration)
    reach = check_reachable(scenario.initial_poses)
    session = _make_session(scenario, show=show, skip_init=skip_init,
                            max_drive_in_steps=max_drive_in_steps)
    meta = dict(_scenario_meta(scenario), rps_version=session.version, skip_init=skip_init,
                safety_net=safety_net, steps=steps, method=method)
    progress = on_progress
    if verbose:
        def progress(s: Mapping[str, Any]) -> None:
            print(f"t={s['t']:6.1f}s home={s['home']} engaged={s['engaged']}/{s['n']} "
                  f"min_check={s['min_check_distance']:.3f} m", flush=True)
    try:
        _draw_on_session(session, scenario)
        with RunLog(out / "log", meta=meta) as log:
            ad, net = _loop(scenario, session, log, safety_net=safety_net, steps=steps,
                            progress=progress, method=method)
            report = session.finish(echo=verbose)
            arrays = log.arrays()
            metrics = compute_metrics(arrays, target=scenario.target, R_th=scenario.gains.R_th)
            c = report.counters
            metrics.update({
                "scenario": scenario.name, "seed": scenario.seed, "rps_version": report.version,
                "method": method,
                "barrier_stats": ad.stats() if method == "barrier" else None,
                "enter_ring": scenario.enter_ring, "skip_init": skip_init,
                "safety_net": safety_net,
                "safety_net_interventions": ad.interventions if safety_net else None,
                "safety_net_stats": (None if net is None else dict(vars(net.stats))),
                "saturation_steps_adapter": ad.saturated_steps,
                "verifier_counts": {"collisions": c.collisions,
                                    "collision_steps": c.collision_steps,
                                    "boundary_exits": c.boundary_steps,
                                    "actuator_warnings": c.actuator_steps},
                "simulator_report": {"verdict": report.simulator.verdict,
                                     "collisions": report.simulator.collisions,
                                     "boundary": report.simulator.boundary,
                                     "actuator": report.simulator.actuator,
                                     "estimated_seconds": report.simulator.estimated_seconds,
                                     "carried_over": dict(vars(report.carried_over))},
                "drive_in_iterations": report.drive_in_iterations,
                "duration_seconds": report.estimated_seconds,
                "declared_duration_seconds": estimated_duration(scenario, duration),
                "initial_conditions_reachable": not reach, "reachability": reach,
            })
            log.close(completed=True, summary={k: v for k, v in metrics.items()
                                               if k != "series"})
    finally:
        session.close()
    # v1's own report uses v1's rules (centre distance 0.11 m) and may carry counts over from
    # earlier sessions in the process; the verdict that matters is the v2 rule, so only a v2
    # simulator's verdict is taken into the report.
    rep = verifier_report(
        n=scenario.n, collisions=c.collisions, boundary=c.boundary_steps,
        actuator=c.actuator_steps, duration=report.estimated_seconds,
        declared_duration=estimated_duration(scenario, duration),
        simulator_verdict=report.simulator.verdict if report.version == "v2" else None,
        extra={"rps_version": report.version, "drive_in_iterations": report.drive_in_iterations,
               "simulator_report": metrics["simulator_report"],
               "initial_conditions": "reachable" if not reach else reach})
    if reach:
        rep["accepted"] = False
        rep["reasons"] = [*rep["reasons"], *[f"UnreachableInitialConditions: {r}" for r in reach]]
    _write_json(out / "metrics.json", metrics)
    _write_json(out / "verifier_report.json", rep)
    return metrics


_write_json = write_json
