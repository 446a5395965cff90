"""Fault runs and the ToF sensing mode in the Robotarium simulator.

One run: the ``ring`` scenario (20 robots around the arena edge, target at the centre, the
testbed gains ``ROBOTARIUM_GTERNAL`` with ``R_th = 0.7`` m, robots may enter the ring) in the
installed rps, driven by :class:`~robotarium_agg.robotarium.adapter.AggregationAdapter` with
one fault of :data:`robotarium_agg.core.faults.FAULTS` at one level bound to its seams,
and the cone bits either from the poses (``sensing="pose"``, the default everywhere else) or
from rps 2.1.0's ToF rays (``sensing="tof"``, :mod:`robotarium_agg.core.tof`; the arena walls
are then passed to rps as obstacle segments, since its rays see only what it is given).

Reported per run: rps's own verifier counters (``_errors``: ``robots_too_close`` pair-steps,
``robots_outside_boundaries`` steps, ``exceeded_actuator_limits`` steps), our own counters,
how many robots end inside ``R_th``, their mean distance to O, the smallest collision-check
distance, and (ToF runs) how often the ray bits agreed with the pose bits on the same poses.
``method`` picks the law: ``"paper"`` (eqs. 2, 6, 20), ``"ours"`` (the tight law,
:mod:`robotarium_agg.core.tight_law` with ``TIGHT_GTERNAL``, as in its Robotarium submission)
or ``"ours_filtered"`` (the same behind :mod:`robotarium_agg.core.sign_filter`'s
``FILTER_PAPER_SCALE``, the same step counts at rps's 0.033 s step) or ``"ours_confirmed"``
(``FILTER_CONFIRMED``: its near hold only after a detection seen twice, and the speed resume
into CAUTION; ``d_b - d_phi = 0.02 m > 2 v_bar dt = 0.0066 m`` on these gains).  The tight law's near
sensor gets the measurement fault bound a second time (its own draws), as in the open-plane
study; in the ToF mode its in-cone bit and sgn delta come from the same rays (range ``d_b``,
half-angle pi/2: the same five rays).

A run is **verifier-clean** when rps counts no collision and no boundary exit (actuator
warnings do not stop a submission: robotarium-facts / ``debug()``).

The drive-in is skipped by default (``skip_init``): it never adds verifier counts (they are
off while rps initializes) and costs 30-50 s of wall time per run.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..core.errors import OptionError, SensorUnavailableError
from ..core.faults import FAULTS, NONE, FaultHooks, SpeedSpread, bind_all
from ..core.gains import Gains
from ..core.sensing import SignMeasurements
from ..core.tof import ToFSensor, with_tof_cone
from ..core.validate import positive
from .adapter import ARENA, AggregationAdapter
from .experiment import _SessionBackend
from .scenarios import ring

__all__ = ["RpsFaultRun", "arena_segments", "run_rps"]

SENSING = ("pose", "tof")
METHODS = ("paper", "ours", "ours_filtered", "ours_confirmed")


@dataclass(frozen=True)
class RpsFaultRun:
    """One Robotarium-simulator run (picklable).  ``level`` in the unit of the fault kind."""

    fault: str
    level: float
    seed: int
    sensing: str = "pose"
    n: int = 20
    duration: float = 90.0
    skip_init: bool = True
    method: str = "paper"
    #: a :class:`~robotarium_agg.core.sign_filter.SignFilter` in place of the filtered
    #: methods' own (ablations, ``experiments/robustness/streak_ablation.py``); None: theirs
    sign_filter: Any = None


def _controller(method: str, gains: Gains | list[Gains], n: int, dt: float,
                sign_filter: Any = None) -> Any:
    """``None`` (the adapter's paper law) or the tight law, filtered or not (by
    ``sign_filter`` if given, for ``ours_filtered`` and ``ours_confirmed`` only)."""
    if method == "paper":
        return None
    from ..core.tight_law import TIGHT_GTERNAL, TightController
    if method == "ours":
        return TightController(gains, n, TIGHT_GTERNAL, dt=dt)
    from ..core.sign_filter import (
        FILTER_CONFIRMED,
        FILTER_PAPER_SCALE,
        FilteredTightController,
        SignFilter,
    )
    f = FILTER_CONFIRMED if method == "ours_confirmed" else FILTER_PAPER_SCALE
    if sign_filter is not None:
        if not isinstance(sign_filter, SignFilter):
            raise OptionError(f"sign_filter: expected a SignFilter, got "
                              f"{type(sign_filter).__name__}")
        f = sign_filter
    return FilteredTightController(gains, n, TIGHT_GTERNAL, f, dt=dt)


def arena_segments(arena: tuple[float, float, float, float] = ARENA) -> np.ndarray:
    """The four arena walls as rps obstacle segments, (4, 2, 2) [m]."""
    x0, x1, y0, y1 = arena
    c = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
    return np.array([[c[k], c[(k + 1) % 4]] for k in range(4)], dtype=float)


def run_rps(run: RpsFaultRun) -> dict[str, Any]:
    """Run one :class:`RpsFaultRun` in the installed rps; returns its metrics (module docstring)."""
    from .rps_compat import RobotariumSession, detect

    if run.sensing not in SENSING:
        raise OptionError(f"sensing: expected one of {list(SENSING)}, got {run.sensing!r}")
    if run.method not in METHODS:
        raise OptionError(f"method: expected one of {list(METHODS)}, got {run.method!r}")
    if run.fault != NONE and run.fault not in FAULTS:
        raise OptionError(f"fault: expected one of {[NONE, *FAULTS]}, got {run.fault!r}")
    if run.sign_filter is not None and run.method not in ("ours_filtered", "ours_confirmed"):
        raise OptionError(f"sign_filter: expected None for method {run.method!r} (only the "
                          f"filtered methods have a filter), got {run.sign_filter!r}")
    positive(run.duration, "duration")
    t0 = time.perf_counter()
    sc = ring(run.n, run.seed)
    g_rng, f_rng, near_rng = np.random.default_rng([run.seed, 13]).spawn(3)
    gains: Gains | list[Gains] = sc.gains
    kind = FAULTS.get(run.fault)
    faults = []
    if kind is not None and run.level != 0.0:
        if kind.spread:
            gains = SpeedSpread(spread=run.level).gains(sc.gains, sc.n, g_rng)
        faults = kind.faults(run.level, sc.gains)
    hooks: FaultHooks = bind_all(faults, sc.n, f_rng)
    tof = run.sensing == "tof"
    if tof and detect().version != "v2":
        raise SensorUnavailableError(
            f"sensing='tof': the installed rps is {detect().version}, which simulates no distance "
            "sensors; the ToF mode needs rps v2 (2.x)")
    session = RobotariumSession(sc.n, sc.initial_poses, skip_initialization=run.skip_init,
                                seed=run.seed, obstacles=arena_segments() if tof else None,
                                v2_options={"use_distance_sensors": True} if tof else None)
    agree = {"steps": 0, "in_fov": 0, "sgn_delta": 0, "both": 0, "pose_in_fov": 0,
             "tof_in_fov": 0}
    fault_measure = hooks.measurement_transform
    measure = fault_measure
    ctrl = _controller(run.method, gains, sc.n, session.constants.time_step, run.sign_filter)
    near_fault = None if ctrl is None else bind_all(faults, sc.n, near_rng).measurement_transform
    near_measure = near_fault
    if tof:
        geo = session.distance_sensor_geometry()
        sensor = ToFSensor(geometry=geo["geometry"], d_c=sc.gains.d_c, delta_c=sc.gains.delta_c,
                           robot_radius=geo["robot_radius"], center_offset=geo["center_offset"])

        def rays(meas: SignMeasurements, t: float) -> SignMeasurements:
            cone = sensor.cone(session.get_distances())
            both = meas.in_fov & cone.in_fov
            agree["steps"] += 1
            agree["in_fov"] += int(np.count_nonzero(meas.in_fov == cone.in_fov))
            agree["both"] += int(both.sum())
            agree["sgn_delta"] += int(np.count_nonzero(meas.sgn_delta[both] == cone.sgn_delta[both]))
            agree["pose_in_fov"] += int(meas.in_fov.sum())
            agree["tof_in_fov"] += int(cone.in_fov.sum())
            out = with_tof_cone(meas, cone)
            return out if fault_measure is None else fault_measure(out, t)

        measure = rays
        if ctrl is not None:
            near_sensor = ToFSensor(geometry=geo["geometry"], d_c=ctrl.near_range,
                                    delta_c=ctrl.near_half_angle,
                                    robot_radius=geo["robot_radius"],
                                    center_offset=geo["center_offset"])

            def near_rays(meas: SignMeasurements, t: float) -> SignMeasurements:
                out = with_tof_cone(meas, near_sensor.cone(session.get_distances()))
                return out if near_fault is None else near_fault(out, t)

            near_measure = near_rays
    steps = max(1, round(run.duration / session.constants.time_step))
    try:
        ad = AggregationAdapter(_SessionBackend(session), gains, sc.n, target=sc.target,
                                obstacles=sc.obstacles, enter_ring=sc.enter_ring,
                                pose_transform=hooks.pose_transform,
                                measurement_transform=measure,
                                near_measurement_transform=near_measure,
                                command_transform=hooks.command_transform, controller=ctrl)
        for _ in range(steps):
            ad.step()
        errors = session.simulator_errors()
        c = session.counters
        final = session.get_poses()
    finally:
        session.close()
    alive = hooks.alive
    r = np.hypot(final[0] - sc.target[0], final[1] - sc.target[1])
    clean = errors.get("robots_too_close", 0) == 0 and errors.get("robots_outside_boundaries", 0) == 0
    out: dict[str, Any] = {
        "fault": run.fault, "level": run.level, "seed": run.seed, "sensing": run.sensing,
        "method": run.method,
        "n": sc.n, "duration_s": steps * session.constants.time_step,
        "rps_too_close": errors.get("robots_too_close", 0),
        "rps_outside": errors.get("robots_outside_boundaries", 0),
        "rps_actuator": errors.get("exceeded_actuator_limits", 0),
        "verifier_clean": int(clean), "our_collisions": c.collisions,
        "our_boundary_steps": c.boundary_steps, "our_actuator_steps": c.actuator_steps,
        "inside_R_th": int(np.count_nonzero((r <= sc.gains.R_th) & alive)),
        "n_alive": int(alive.sum()), "R_th": sc.gains.R_th,
        "mean_distance": float(r[alive].mean()),
        "min_check_distance": float(ad.min_check_distance),
        "wall_time": time.perf_counter() - t0}
    if tof:
        k = max(1, agree["steps"] * sc.n)
        out.update(tof_in_fov_agreement=agree["in_fov"] / k,
                   tof_sgn_delta_agreement=agree["sgn_delta"] / max(1, agree["both"]),
                   pose_in_fov_rate=agree["pose_in_fov"] / k, tof_in_fov_rate=agree["tof_in_fov"] / k)
    return out
