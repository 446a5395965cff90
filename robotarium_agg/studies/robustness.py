"""Robustness study: fault kind x level x method x N x seed -> one CSV, curves, breaking points.

Every run is the paper's open-plane setting of Fig. 4/7: Table I simulation gains, the
:class:`~robotarium_agg.studies.comparison.SpawnSpec` half-annulus 60-100 m from O (the initial
poses of seed ``s`` are exactly those of the Fig. 7 sweep's seed ``s``), exact unicycle arcs at
``dt`` = 0.05 s (the authors' step) for ``duration`` s, with one fault model of
:mod:`robotarium_agg.core.faults` at one level.  The controller sees only sign measurements.

Metrics are those of the compactness study (:mod:`robotarium_agg.core.aggregation_metrics`,
``docs/compactness.md``), on the **true** poses:

``compactness_ratio``          final second moment / packing bound, robot radius ``d_phi / 2``
``largest_cluster_fraction``   final, links ``<= d_c``
``t90_s``                      time to 90 % of the change of the compactness-ratio series
                               (sampled every ``record_every`` steps)
``min_pair_m``                 smallest pair distance over every step [m]
``collisions``                 pairs closer than ``d_phi``, counted per pair per step (as in the
                               Fig. 7 sweep's ``collision_pair_steps``)
``success``                    largest cluster >= 90 % and ``min_pair_m >= d_phi``

Both pair metrics come from the sensing's own pair search where it sees the true poses, and
otherwise (pose noise; every contact count) from a
:class:`~robotarium_agg.core.pair_monitor.PairMonitor` on the true positions: a tree per step's
numbers, bit for bit (until 22 Dec 2026 the study built that tree every step).

With :class:`~robotarium_agg.core.faults.DeadRobots` the aggregation metrics are taken over the
live robots (a dead robot cannot join an aggregate); ``min_pair_m`` and ``collisions`` over
all robots (a dead robot is still a body that must not be hit).

The level-0 run of every fault is the same run (no fault); it is computed once, as
``fault = "none"``, and drawn as level 0 of every curve.

Breaking point of a fault (per method and N): the first level whose success rate over the seeds
is below 90 %, and the first level at which any seed has a collision.

Runs are pure functions of their :class:`RobustnessRun`; rows are appended as they finish, and
re-running onto the same CSV skips the runs already there (key ``fault, level, method, n,
seed``), on the process pool or Dask like :mod:`robotarium_agg.studies.sweep`.  Runs are ordered
seed-major, so an interrupted ``--full`` covers every point with the same number of seeds.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..core.aggregation_metrics import compactness_ratio, summarize
from ..core.controller import SwarmController
from ..core.errors import OptionError
from ..core.faults import FAULTS, NONE, Fault, FaultKind, SpeedSpread, bind_all
from ..core.gains import TABLE_I_SIMULATION, Gains
from ..core.pair_monitor import PairMonitor
from ..core.runner import Runner, RunnerRecord, SignOnlyPolicy
from ..core.validate import positive, positive_int
from ..sim.world import NEIGHBOUR_SKIN, OpenPlaneWorld
from .comparison import ComparisonSpec, initial_poses
from .sweep import EXECUTORS, _existing_keys, _fmt, _rows, execute

__all__ = [
    "BACKENDS",
    "COLUMNS",
    "FAULTS",
    "GRID_METHODS",
    "METHODS",
    "METHOD_COLOURS",
    "FaultKind",
    "RobustnessConfig",
    "RobustnessRun",
    "breaking_points",
    "breaking_table",
    "expand",
    "goals",
    "load_results",
    "missing_runs",
    "plot_curves",
    "points",
    "report",
    "run_one",
    "run_study",
    "seed_coverage",
    "seed_coverage_table",
    "simulate",
]

FloatArray = np.ndarray

COLUMNS: tuple[str, ...] = (
    "fault", "level", "method", "n", "seed", "compactness_ratio", "largest_cluster_fraction",
    "t90_s", "min_pair_m", "collisions", "success", "first_collision_s", "final_mean_distance",
    "n_alive", "duration_s", "wall_time", "status")
KEY: tuple[str, ...] = ("fault", "level", "method", "n", "seed")
#: Second stream of a seed: the fault draws (the first, ``default_rng(seed)``, places the agents).
FAULT_STREAM = 13
#: simulator back ends of :func:`simulate`
BACKENDS: tuple[str, ...] = ("numpy", "numba")



def _tight(params: str, sign_filter: str | None = None
           ) -> Callable[[Gains | Sequence[Gains], int, float], Any]:
    """The factory of a tight-law method: the preset ``params`` of
    :mod:`robotarium_agg.core.tight_law`, behind the filter preset ``sign_filter`` of
    :mod:`robotarium_agg.core.sign_filter` if given (imported when a run builds it)."""
    def make(g: Gains | Sequence[Gains], n: int, dt: float) -> Any:
        from ..core import tight_law
        p = getattr(tight_law, params)
        if sign_filter is None:
            return tight_law.TightController(g, n, p, dt=dt)
        from ..core import sign_filter as sf
        return sf.FilteredTightController(g, n, p, getattr(sf, sign_filter), dt=dt)
    return make


#: Methods: name -> controller factory ``(gains, n, dt) -> controller``.  ``paper``: the paper's
#: law (eqs. 2, 6, 20).  ``ours``: the tight sign-only law of the compactness study
#: (:mod:`robotarium_agg.core.tight_law`, ``TIGHT_PAPER_SCALE``); it also reads a near sensor
#: (range ``d_b``, its own cone), which gets the same measurement fault bound a second time
#: (its own draws, its own delay line under latency).  ``ours_filtered``: the same law behind
#: the sign-only measurement filter of :mod:`robotarium_agg.core.sign_filter`
#: (``FILTER_PAPER_SCALE``: near cone bit held 1 step, homing bits debounced over 3 steps, a
#: speed resume after short BLOCKED spells); the faults act on the raw bits, before the filter.
#: ``ours_confirmed``: the same filter with its two rules against invented near detections
#: (``FILTER_CONFIRMED``: the near hold only after a detection seen twice in a row, the speed
#: resume also into CAUTION).  ``ours_exit``, ``ours_filtered_exit``: ``ours`` and
#: ``ours_filtered`` with the exit turn (``TIGHT_EXIT``), outside the presets' grid.
#: ``ours_latency2``, ``ours_filtered_latency2``: ``ours_exit`` and ``ours_filtered_exit``
#: with the brake rate designed for 2 steps of latency (``TIGHT_LATENCY2``,
#: :mod:`robotarium_agg.core.latency`), also outside the grid.
METHODS: dict[str, Callable[[Gains | Sequence[Gains], int, float], Any]] = {
    "paper": lambda g, n, dt: SwarmController(g, n),
    "ours": _tight("TIGHT_PAPER_SCALE"),
    "ours_filtered": _tight("TIGHT_PAPER_SCALE", "FILTER_PAPER_SCALE"),
    "ours_confirmed": _tight("TIGHT_PAPER_SCALE", "FILTER_CONFIRMED"),
    "ours_exit": _tight("TIGHT_EXIT"),
    "ours_filtered_exit": _tight("TIGHT_EXIT", "FILTER_PAPER_SCALE"),
    "ours_latency2": _tight("TIGHT_LATENCY2"),
    "ours_filtered_latency2": _tight("TIGHT_LATENCY2", "FILTER_PAPER_SCALE"),
}
#: The methods of the ``quick`` and ``full`` presets (the grid).  ``ours_exit`` and
#: ``ours_filtered_exit`` (``ours`` and ``ours_filtered`` with the exit turn of
#: :mod:`robotarium_agg.core.tight_law`, ``TIGHT_EXIT``: the remedy for the latency escape)
#: run on request (``--methods ours_exit ours_filtered_exit``) on the faults the exit turn is
#: meant for or could be set off by (docs/robustness.md); so do the two latency-designed laws.
GRID_METHODS: tuple[str, ...] = ("paper", "ours", "ours_filtered", "ours_confirmed")

#: Curve colours per method, fixed so that a method keeps its colour whichever others are in
#: the CSV (matplotlib's C0-C9; brown, C5, is left out: overlapping red and orange bands look
#: brown).
METHOD_COLOURS: dict[str, str] = {
    "ours": "C0", "ours_confirmed": "C1", "ours_exit": "C2", "ours_filtered": "C3",
    "ours_filtered_exit": "C4", "ours_latency2": "C6", "paper": "C7",
    "ours_filtered_latency2": "C8"}


def _colour(method: str, methods: Sequence[str]) -> str:
    """:data:`METHOD_COLOURS`, else C9 and on for a method without one (by its place)."""
    if method in METHOD_COLOURS:
        return METHOD_COLOURS[method]
    extra = [m for m in methods if m not in METHOD_COLOURS]
    return f"C{(9 + extra.index(method)) % 10}"


@dataclass(frozen=True)
class RobustnessRun:
    """One run (picklable)."""

    fault: str
    level: float
    method: str
    n: int
    seed: int
    duration: float
    dt: float = 0.05
    record_every: int = 10
    #: simulator back end, ``"numpy"`` or ``"numba"`` (not part of the key: the same run)
    backend: str = "numpy"

    @property
    def key(self) -> tuple[str, str, str, str, str]:
        return (self.fault, _fmt(float(self.level)), self.method, str(self.n), str(self.seed))


def simulate(run: RobustnessRun, gains: Gains = TABLE_I_SIMULATION, *,
             neighbour_skin: float | None = NEIGHBOUR_SKIN,
             on_step: Callable[[RunnerRecord], None] | None = None) -> dict[str, Any]:
    """Run one :class:`RobustnessRun`; returns its metrics (module docstring).

    ``on_step``: called with every step's :class:`~robotarium_agg.core.runner.RunnerRecord`
    (the true poses before the step and the commands sent), to trace a run; it does not change
    the run (``experiments/robustness/latency_trace.py``).

    ``neighbour_skin``: above 150 agents the sensing (and a near sensor) take their pairs from
    neighbour lists with this relative skin, kept across steps
    (:class:`~robotarium_agg.core.neighbours.NeighbourList`); ``None`` builds a k-d tree per
    step and per sensor, the method the study's results up to 22 Dec 2026 were computed with.
    Both give the same metrics bit for bit (``tests/test_robustness_study.py``).

    ``run.backend = "numba"`` compiles the neighbour lists' build, both listed sensors, the
    sign filter of the filtered laws and the integrator (:func:`robotarium_agg.sim.numba_path.install`, the ``[fast]`` extra); the
    metrics are those of ``"numpy"`` bit for bit where numba's ``sin``/``cos`` agree with
    numpy's (:func:`~robotarium_agg.sim.numba_path.libm_agrees`; tested), as for
    :class:`~robotarium_agg.sim.world.SwarmSim`.
    """
    if run.fault != NONE and run.fault not in FAULTS:
        raise OptionError(f"fault: expected one of {[NONE, *FAULTS]}, got {run.fault!r}")
    if run.method not in METHODS:
        raise OptionError(f"method: expected one of {list(METHODS)}, got {run.method!r}")
    if run.backend not in BACKENDS:
        raise OptionError(f"backend: expected one of {list(BACKENDS)}, got {run.backend!r}")
    n = positive_int(run.n, "n", minimum=2)
    dt = positive(run.dt, "dt")
    steps = round(positive(run.duration, "duration") / dt)
    every = positive_int(run.record_every, "record_every")
    g_rng, f_rng, near_rng = np.random.default_rng([run.seed, FAULT_STREAM]).spawn(3)
    kind = FAULTS.get(run.fault)
    level = float(run.level)
    agent_gains: Gains | list[Gains] = gains
    faults: list[Fault] = []
    if kind is not None and level != 0.0:
        if kind.spread:
            agent_gains = SpeedSpread(spread=level).gains(gains, n, g_rng)
        faults = kind.faults(level, gains)
    hooks = bind_all(faults, n, f_rng)
    alive = hooks.alive
    controller = METHODS[run.method](agent_gains, n, dt)
    near_fault = None
    if getattr(controller, "near_range", None) is not None:
        near_fault = bind_all(faults, n, near_rng).measurement_transform
    truth = hooks.pose_transform is None  # then the sensing's own search gives the min pair
    # the one loop (core/runner.py): pose seam -> sensing -> measurement seams -> controller
    # -> command seam -> world; metrics on the true poses before each step
    world = OpenPlaneWorld(initial_poses(ComparisonSpec(n=n), np.random.default_rng(run.seed)),
                           dt)
    policy = SignOnlyPolicy(agent_gains, n, controller=controller, track_min_pair=truth,
                            measurement_transform=hooks.measurement_transform,
                            near_measurement_transform=near_fault,
                            neighbour_skin=neighbour_skin)
    monitor = PairMonitor(n, gains.d_phi)
    if run.backend == "numba":
        from ..sim import numba_path
        numba_path.install(policy, world)
        monitor = PairMonitor(n, gains.d_phi, cell_pairs=numba_path.cell_pairs)
    runner = Runner(world, policy, n=n, pose_transform=hooks.pose_transform,
                    command_transform=hooks.command_transform)
    radius, d_phi, d_c = gains.d_phi / 2.0, gains.d_phi, gains.d_c

    t_samples: list[float] = []
    ratios: list[float] = []
    min_pair, collisions, first_col = math.inf, 0, math.nan

    def observe(k: int, poses: FloatArray, mn: float, contacts: int | None = None) -> None:
        nonlocal min_pair, collisions, first_col
        t = k * dt
        min_pair = min(min_pair, mn)
        if mn < d_phi:
            collisions += monitor.contacts(poses[:2]) if contacts is None else contacts
            if math.isnan(first_col):
                first_col = t
        if k % every == 0 or k == steps:
            t_samples.append(t)
            ratios.append(compactness_ratio(poses[:2, alive], radius))

    def after(rec: RunnerRecord) -> None:
        if truth:
            observe(rec.step, rec.poses, rec.decision.min_pair)
        else:
            observe(rec.step, rec.poses, *monitor.check(rec.poses[:2]))
        if on_step is not None:
            on_step(rec)

    runner.run(steps, callback=after)
    poses = world.get_poses()
    observe(steps, poses, *monitor.check(poses[:2]))
    final = poses[:2, alive]
    s = summarize(np.array(t_samples), np.array(ratios), final, d_link=d_c, d_phi=d_phi,
                  min_pair=min_pair)
    return {"compactness_ratio": s.compactness_ratio,
            "largest_cluster_fraction": s.largest_cluster_fraction, "t90_s": s.t90_s,
            "min_pair_m": s.min_pair_m, "collisions": collisions, "success": int(s.success),
            "first_collision_s": first_col,
            "final_mean_distance": float(np.hypot(final[0], final[1]).mean()),
            "n_alive": int(alive.sum()), "duration_s": steps * dt}


def run_one(run: RobustnessRun) -> dict[str, str]:
    """One CSV row (strings); never raises for a failed run (``status`` says why)."""
    t0 = time.perf_counter()
    row = dict.fromkeys(COLUMNS, "")
    row.update(zip(KEY, run.key))
    try:
        for c, v in simulate(run).items():
            row[c] = _fmt(v)
        row["status"] = "ok"
    except Exception as exc:
        row["status"] = f"error: {type(exc).__name__}: {' '.join(str(exc).split())}"
    row["wall_time"] = _fmt(time.perf_counter() - t0)
    return row


@dataclass(frozen=True)
class RobustnessConfig:
    """What a study runs: fault kinds (their levels), methods, sizes, seeds, duration [s]."""

    faults: tuple[str, ...]
    methods: tuple[str, ...]
    sizes: tuple[int, ...]
    seeds: tuple[int, ...]
    duration: float
    quick: bool = False
    #: run only these levels of each fault kind (those of its ``levels`` or ``quick`` it has)
    only_levels: tuple[float, ...] | None = None
    #: simulator back end of every run (:class:`RobustnessRun`)
    backend: str = "numpy"

    def __post_init__(self) -> None:
        for f in self.faults:
            if f not in FAULTS:
                raise OptionError(f"faults: expected names among {list(FAULTS)}, got {f!r}")
        for m in self.methods:
            if m not in METHODS:
                raise OptionError(f"methods: expected names among {list(METHODS)}, got {m!r}")
        for n in self.sizes:
            positive_int(n, "sizes", minimum=2)
        positive(self.duration, "duration")
        if self.backend not in BACKENDS:
            raise OptionError(f"backend: expected one of {list(BACKENDS)}, got {self.backend!r}")

    def levels(self, fault: str) -> tuple[float, ...]:
        k = FAULTS[fault]
        lv = k.quick if self.quick else k.levels
        if self.only_levels is None:
            return lv
        return tuple(x for x in lv if any(math.isclose(x, y) for y in self.only_levels))

    @classmethod
    def preset(cls, name: str) -> RobustnessConfig:
        """``"quick"`` (N = 20, 2 seeds, 3 levels per fault, 100 s: a few minutes on 2 cores)
        or ``"full"`` (N = 20, 200, 800, 30 seeds, 6 levels per fault, 150 s)."""
        if name == "quick":
            return cls(tuple(FAULTS), GRID_METHODS, (20,), (0, 1), 100.0, quick=True)
        if name == "full":
            return cls(tuple(FAULTS), GRID_METHODS, (20, 200, 800), tuple(range(30)), 150.0)
        raise OptionError(f"preset: expected 'quick' or 'full', got {name!r}")


def expand(config: RobustnessConfig) -> list[RobustnessRun]:
    """Every run, seed-major (then N, method, fault, level); the no-fault run once per seed."""
    out = []
    for seed in config.seeds:
        for n in config.sizes:
            for m in config.methods:
                out.append(RobustnessRun(NONE, 0.0, m, n, seed, config.duration,
                                         backend=config.backend))
                for f in config.faults:
                    out.extend(RobustnessRun(f, lv, m, n, seed, config.duration,
                                             backend=config.backend)
                               for lv in config.levels(f))
    return out


def load_results(path: str | os.PathLike[str]) -> list[dict[str, str]]:
    """The CSV's rows in file order (none if the file is absent)."""
    return _rows(Path(path))


def run_study(config: RobustnessConfig, out_dir: str | os.PathLike[str], *,
              executor: str = "process", max_workers: int | None = None,
              scheduler: str | None = None, limit: int | None = None,
              on_row: Callable[[dict[str, str]], None] | None = None) -> list[dict[str, str]]:
    """Run every run of ``config`` not yet in ``out_dir/results.csv``; returns the new rows."""
    if executor not in EXECUTORS:
        raise OptionError(f"executor: expected one of {list(EXECUTORS)}, got {executor!r}")
    path = Path(out_dir) / "results.csv"
    done = _existing_keys(path, COLUMNS, KEY)
    todo = [r for r in expand(config) if r.key not in done]
    if limit is not None:
        todo = todo[:max(0, int(limit))]
    return execute(todo, path, fn=run_one, columns=COLUMNS, executor=executor,
                   max_workers=max_workers, scheduler=scheduler, on_row=on_row)


# --------------------------------------------------------------------------------------------
# Aggregation over seeds, breaking points, figures
# --------------------------------------------------------------------------------------------

def _ok(rows: Sequence[Mapping[str, str]]) -> list[Mapping[str, str]]:
    return [r for r in rows if r["status"] == "ok"]


class _Curves:
    """The ok rows indexed once by (fault, method, N): :func:`points` for every curve of a
    report without re-reading all rows per curve."""

    def __init__(self, rows: Sequence[Mapping[str, str]]) -> None:
        self._by: dict[tuple[str, str, int], list[Mapping[str, str]]] = {}
        for r in _ok(rows):
            self._by.setdefault((r["fault"], r["method"], int(r["n"])), []).append(r)

    def points(self, fault: str, method: str, n: int) -> dict[float, list[Mapping[str, str]]]:
        out: dict[float, list[Mapping[str, str]]] = {}
        for f in (NONE, fault) if fault != NONE else (NONE,):
            for r in self._by.get((f, method, n), ()):
                out.setdefault(float(r["level"]), []).append(r)
        return dict(sorted(out.items()))


def points(rows: Sequence[Mapping[str, str]], fault: str, method: str, n: int
           ) -> dict[float, list[Mapping[str, str]]]:
    """``level -> rows`` of one curve; the no-fault rows are its level 0."""
    return _Curves(rows).points(fault, method, n)


def _col(rs: Sequence[Mapping[str, str]], c: str) -> np.ndarray:
    return np.array([float(r[c]) for r in rs])


def breaking_points(rows: Sequence[Mapping[str, str]]) -> list[dict[str, Any]]:
    """Per fault, method and N: success at level 0, the breaking level and the first collision.

    ``breaks_at``: the first level whose success rate is below 0.9 (``None`` if none is;
    0.0 if the no-fault runs already are).  ``first_collision_at``: the first level at which any
    seed collides (``None`` if none does).  ``degrades_at``: the first level whose median
    compactness ratio is more than twice the no-fault median (a criterion that still means
    something where the no-fault success rate is already below 90 %).  ``seeds``: the smallest seed count over the levels.
    """
    ok = _ok(rows)
    curves = _Curves(ok)
    combos = sorted({(r["method"], int(r["n"])) for r in ok})
    faults = [f for f in FAULTS if any(r["fault"] == f for r in ok)]
    out = []
    for m, n in combos:
        for f in faults:
            pts = curves.points(f, m, n)
            if not any(lv != 0.0 for lv in pts):  # this fault did not run at this N
                continue
            rate = {lv: float(_col(rs, "success").mean()) for lv, rs in pts.items()}
            col = {lv: int((_col(rs, "collisions") > 0).sum()) for lv, rs in pts.items()}
            t90 = {lv: float(np.median(_col(rs, "t90_s"))) for lv, rs in pts.items()}
            cr = {lv: float(np.median(_col(rs, "compactness_ratio"))) for lv, rs in pts.items()}
            brk = next((lv for lv, s in rate.items() if s < 0.9), None)
            fc = next((lv for lv, c in col.items() if c > 0), None)
            base = cr.get(0.0)
            deg = (None if base is None else
                   next((lv for lv, c in cr.items() if lv > 0 and c > 2.0 * base), None))
            out.append({"fault": f, "method": m, "n": n, "levels": list(pts),
                        "seeds": min(len(rs) for rs in pts.values()),
                        "success_rate": rate, "runs_with_collision": col, "t90_median": t90,
                        "compactness_median": cr, "success_at_0": rate.get(0.0),
                        "breaks_at": brk, "first_collision_at": fc, "degrades_at": deg})
    return out


def _wilson(k: float, n: int, z: float = 1.96) -> tuple[float, float]:
    if n == 0:
        return (math.nan, math.nan)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (c - h, c + h)


def plot_curves(rows: Sequence[Mapping[str, str]], out_dir: str | os.PathLike[str]) -> list[Path]:
    """One PNG per N and metric: success rate and rate of runs with a collision (Wilson 95 %
    band), largest-cluster fraction, compactness ratio and t90 (median, inter-quartile band);
    one panel per fault, one line per method."""
    from ..core.optional import optional_import
    plt = optional_import("matplotlib.pyplot", extra="viz", needed_by="study figures")
    ok = _ok(rows)
    curves = _Curves(ok)
    out: list[Path] = []
    # a method tagged "name@commit" is an earlier version kept in the CSV for the record; the
    # figures draw the current methods only
    methods = sorted({r["method"] for r in ok if "@" not in r["method"]})
    metrics = (("success", "success rate"), ("collided", "runs with a pair below d_phi"),
               ("largest_cluster_fraction", "largest-cluster fraction"),
               ("compactness_ratio", "compactness ratio"), ("t90_s", "t90 [s]"))
    for n in sorted({int(r["n"]) for r in ok}):
        faults = [f for f in FAULTS
                  if any(r["fault"] == f and int(r["n"]) == n and float(r["level"]) != 0.0
                         for r in ok)]
        if not faults:
            continue
        for col, label in metrics:
            cols = min(4, len(faults))
            nrow = math.ceil(len(faults) / cols)
            fig, axes = plt.subplots(nrow, cols, figsize=(4 * cols, 3 * nrow), squeeze=False)
            for ax, f in zip(axes.flat, faults):
                # one x position per level run by any method in this panel (methods may have
                # run different subsets of the levels)
                grid = sorted({lv for m in methods for lv in curves.points(f, m, n)})
                for m in methods:
                    pts = curves.points(f, m, n)
                    if not any(lv != 0.0 for lv in pts):  # this method did not run this fault
                        continue
                    lv = np.array(list(pts))
                    if col in ("success", "collided"):
                        k = [float((_col(rs, "collisions") > 0).sum() if col == "collided"
                                   else _col(rs, col).sum()) for rs in pts.values()]
                        cnt = [len(rs) for rs in pts.values()]
                        mid = np.array(k) / np.array(cnt)
                        band = np.array([_wilson(a, b) for a, b in zip(k, cnt)])
                        lo, hi = band[:, 0], band[:, 1]
                    else:
                        q = np.array([np.percentile(_col(rs, col), (25, 50, 75))
                                      for rs in pts.values()])
                        lo, mid, hi = q[:, 0], q[:, 1], q[:, 2]
                    # on the panel's whole level grid, NaN where this method did not run, so
                    # a line never bridges levels it has no runs at
                    x = np.arange(len(grid))
                    at = [grid.index(v) for v in lv]
                    full = [np.full(len(grid), np.nan) for _ in range(3)]
                    for f_arr, vals in zip(full, (lo, mid, hi)):
                        f_arr[at] = vals
                    colour = _colour(m, methods)  # one colour per method, every panel
                    ax.plot(x, full[1], marker="o", label=m, color=colour)
                    ax.fill_between(x, full[0], full[2], alpha=0.25, color=colour)
                ax.set_xticks(np.arange(len(grid)), [f"{v:g}" for v in grid], fontsize=7)
                if col in ("success", "collided", "largest_cluster_fraction"):
                    if col != "collided":
                        ax.axhline(0.9, color="k", lw=0.8, ls="--")
                    ax.set_ylim(-0.05, 1.05)
                elif col == "compactness_ratio":
                    _log_axis(ax)
                ax.set_title(f, fontsize=9)
                ax.set_xlabel(FAULTS[f].unit, fontsize=8)
                ax.set_ylabel(label, fontsize=8)
            for ax in list(axes.flat)[len(faults):]:
                ax.set_visible(False)
            legend: dict[str, Any] = {}  # every method drawn in any panel, once
            for ax in axes.flat:
                for h, lab in zip(*ax.get_legend_handles_labels()):
                    legend.setdefault(lab, h)
            band_note = ("rate, Wilson 95 % band" if col in ("success", "collided")
                         else "median, quartile band")
            fig.suptitle(f"{label} vs fault level, N = {n} ({band_note}; level axis not to scale)",
                         fontsize=11)
            # below the panels, one row: no empty right-hand margin
            fig.legend(list(legend.values()), list(legend), loc="lower center", fontsize=9,
                       ncol=max(1, len(legend)), frameon=False)
            fig.tight_layout(rect=(0, 0.07 if nrow == 1 else 0.04, 1, 0.94))
            p = Path(out_dir) / f"robustness_{col}_n{n}.png"
            fig.savefig(p, dpi=90)
            plt.close(fig)
            out.append(p)
    return out


def _log_axis(ax: Any) -> None:
    """A log y axis labelled with plain numbers (3, 10, 20, not 3 x 10^0): the minor ticks stay
    unlabelled, and an axis spanning less than two decades gets majors at 1, 2 and 5 per decade
    so that it still carries at least two labels."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    ax.set_yscale("log")
    lo, hi = ax.get_ylim()
    if hi / lo < 100.0:
        ax.yaxis.set_major_locator(LogLocator(base=10.0, subs=(1.0, 2.0, 5.0)))
    ax.yaxis.set_major_formatter(FuncFormatter(lambda y, _: f"{y:g}"))
    ax.yaxis.set_minor_formatter(NullFormatter())


def _lv(x: float | None) -> str:
    return "none" if x is None else f"{x:g}"


def breaking_table(bp: Sequence[Mapping[str, Any]]) -> str:
    """Markdown table of :func:`breaking_points`."""
    lines = ["| fault | method | N | seeds | success at 0 | breaks at (success < 90 %) | "
             "first collision at | compactness x2 at |", "|---|---|---|---|---|---|---|---|"]
    for b in bp:
        s0 = b["success_at_0"]
        lines.append(f"| {b['fault']} | {b['method']} | {b['n']} | {b['seeds']} | "
                     f"{'-' if s0 is None else f'{s0:.2f}'} | {_lv(b['breaks_at'])} | "
                     f"{_lv(b['first_collision_at'])} | {_lv(b['degrades_at'])} |")
    return "\n".join(lines) + "\n"


def goals(rows: Sequence[Mapping[str, str]]) -> list[dict[str, Any]]:
    """The issue's three goals per method and N (only where the needed levels ran)."""
    out = []
    ok = _ok(rows)
    curves = _Curves(ok)
    for m, n in sorted({(r["method"], int(r["n"])) for r in ok}):
        fn = curves.points("cone_false_negative", m, n)
        runs = [r for lv, rs in fn.items() if lv <= 0.05 for r in rs]
        if any(lv >= 0.05 for lv in fn):
            c = int(sum(int(r["collisions"]) > 0 for r in runs))
            out.append({"method": m, "n": n, "goal": "zero collisions up to 5 % in-cone FN",
                        "value": f"{c} of {len(runs)} runs collide", "met": c == 0})
        fl = curves.points("flip_all", m, n)
        if 0.0 in fl and 0.1 in fl:
            r = float(np.median(_col(fl[0.1], "t90_s")) / np.median(_col(fl[0.0], "t90_s")))
            out.append({"method": m, "n": n, "goal": "t90 at most doubled at 10 % flips (all bits)",
                        "value": f"median t90 x {r:.2f}", "met": r <= 2.0})
        dd = curves.points("dead", m, n)
        if 0.1 in dd:
            s = float(_col(dd[0.1], "success").mean())
            out.append({"method": m, "n": n, "goal": "success >= 90 % with 10 % dead",
                        "value": f"success {s:.2f} over {len(dd[0.1])} seeds", "met": s >= 0.9})
    return out


def seed_coverage(rows: Sequence[Mapping[str, str]]) -> list[dict[str, Any]]:
    """Which levels ran with how many seeds, per method and N, faults of equal coverage merged.

    Each entry: ``method``, ``n``, ``faults`` (in the study's order), ``levels`` (the non-zero
    levels run), ``seeds_min`` and ``seeds_max`` (the seed counts over those levels, failed
    runs not counted), and ``seeds_at_0`` (the shared no-fault runs).  It is what a reader
    needs to weigh a breaking point: a level run with 9 seeds cannot show a 90 % rate.
    """
    ok = _ok(rows)
    curves = _Curves(ok)
    out: list[dict[str, Any]] = []
    for m, n in sorted({(r["method"], int(r["n"])) for r in ok}):
        groups: dict[tuple[Any, ...], list[str]] = {}
        base = sum(r["fault"] == NONE and r["method"] == m and int(r["n"]) == n for r in ok)
        for f in FAULTS:
            pts = curves.points(f, m, n)
            lv = tuple(v for v in pts if v != 0.0)
            if not lv:
                continue
            counts = [len(pts[v]) for v in lv]
            groups.setdefault((lv, min(counts), max(counts)), []).append(f)
        for (lv, lo, hi), faults in groups.items():
            out.append({"method": m, "n": n, "faults": faults, "levels": list(lv),
                        "seeds_min": lo, "seeds_max": hi, "seeds_at_0": base})
    return out


def seed_coverage_table(cov: Sequence[Mapping[str, Any]]) -> str:
    """Markdown table of :func:`seed_coverage`."""
    lines = ["| method | N | faults | levels run | seeds per level | no-fault seeds |",
             "|---|---|---|---|---|---|"]
    for c in cov:
        s = (f"{c['seeds_min']}" if c["seeds_min"] == c["seeds_max"]
             else f"{c['seeds_min']}-{c['seeds_max']}")
        lines.append(f"| {c['method']} | {c['n']} | {', '.join(c['faults'])} | "
                     f"{', '.join(f'{v:g}' for v in c['levels'])} | {s} | {c['seeds_at_0']} |")
    return "\n".join(lines) + "\n"


def missing_runs(rows: Sequence[Mapping[str, str]],
                 config: RobustnessConfig | None = None) -> dict[int, int]:
    """Runs of ``config`` (default: the ``full`` preset) without a row in ``rows``, per N.

    A row of any status counts (a failed run has been tried: re-running gives the same
    error), so what is left is what a resumed study would still run."""
    cfg = RobustnessConfig.preset("full") if config is None else config
    have = {tuple(r[k] for k in KEY) for r in rows}
    out = dict.fromkeys(cfg.sizes, 0)
    for r in expand(cfg):
        if r.key not in have:
            out[r.n] += 1
    return out


def _missing_line(rows: Sequence[Mapping[str, str]]) -> str:
    full = RobustnessConfig.preset("full")
    miss = missing_runs(rows, full)
    total = len(expand(full))
    by_n = ", ".join(f"{v:,} at N = {n}" for n, v in miss.items())
    return (f"\nThe `--full` grid ({len(full.seeds)} seeds, {total:,} runs): "
            f"{total - sum(miss.values()):,} have a row, {sum(miss.values()):,} do not "
            f"({by_n}).\n")


def report(out_dir: str | os.PathLike[str]) -> str:
    """Write ``breaking_points.md`` and the figures from ``results.csv``; returns the markdown."""
    d = Path(out_dir)
    rows = load_results(d / "results.csv")
    bp = breaking_points(rows)
    g = goals(rows)
    errors = [r for r in rows if r["status"] != "ok"]
    text = ("# Robustness study: breaking points\n\n"
            f"{len(rows)} runs ({len(errors)} failed). Success = largest cluster >= 90 % "
            "(links <= d_c) and no pair below d_phi.\n\n" + breaking_table(bp) +
            "\n## Goals\n\n| method | N | goal | value | met |\n|---|---|---|---|---|\n" +
            "".join(f"| {x['method']} | {x['n']} | {x['goal']} | {x['value']} | "
                    f"{'yes' if x['met'] else 'no'} |\n" for x in g) +
            "\n## Seeds run\n\n" + seed_coverage_table(seed_coverage(rows)) +
            _missing_line(rows))
    (d / "breaking_points.md").write_text(text)
    if rows:
        plot_curves(rows, d)
    return text
