"""Shared runner of the paper experiments: config, seed, crash-safe log, progress, metrics.

Every experiment script in this directory is ``python <script>.py --config <file>.json
--seed <int> --out <dir>``.  It writes into ``<dir>``:

* ``log/``: the :class:`~robotarium_agg.io.runlog.RunLog` (``meta.json`` + ``chunk_*.npz``);
* ``metrics.json``: the numbers, with ``"complete": true`` or, after Ctrl-C or a crash,
  ``"complete": false`` and the reason (the metrics are then those of the partial log);
* PNG figures (matplotlib Agg, no display needed), also from a partial log after Ctrl-C.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from robotarium_agg.core.controller import ENGAGED, HOME
from robotarium_agg.core.errors import OptionError
from robotarium_agg.core.gains import Gains, preset
from robotarium_agg.core.obstacles import Circle, ObstacleSet, Polyline
from robotarium_agg.io.config import check_against, read_json_object
from robotarium_agg.io.progress import Progress
from robotarium_agg.io.runlog import LoadedLog, RunLog, load_log, write_json
from robotarium_agg.sim.world import SwarmSim, spawn_annulus


def load_config(path: str | Path | None, defaults: Mapping[str, Any],
                overrides: Mapping[str, Any] | None = None, *, where: str) -> dict[str, Any]:
    """Defaults, updated by the JSON file and then by ``overrides``.

    Unknown keys, wrong types and non-integer counts raise
    :class:`~robotarium_agg.core.errors.ConfigError` naming the file and the key.
    """
    cfg = dict(defaults)
    for src_name, src in ((str(path), read_json_object(path) if path else {}),
                          (f"{where} overrides", dict(overrides or {}))):
        checked = check_against(src, defaults, file=src_name)
        cfg.update({k: v for k, v in checked.items() if k != "comment"})
    return cfg


def make_gains(cfg: Mapping[str, Any]) -> Gains:
    """The gain preset ``cfg["gains"]`` with ``cfg["gain_overrides"]`` applied."""
    return preset(cfg["gains"]).replace(**dict(cfg.get("gain_overrides") or {}))


def spawn_sector(cfg: Mapping[str, Any]) -> tuple[float, float]:
    """``cfg["spawn_sector_deg"]`` (degrees) as an angle range [rad]."""
    return (math.radians(cfg["spawn_sector_deg"][0]), math.radians(cfg["spawn_sector_deg"][1]))


def spawn_from_config(cfg: Mapping[str, Any], rng: np.random.Generator,
                      n: int | None = None) -> np.ndarray:
    """``n`` (default ``cfg["n_agents"]``) poses in the config's spawn annulus and sector, at
    least ``cfg["min_spacing"]`` apart (:func:`robotarium_agg.sim.world.spawn_annulus`) [m, rad]."""
    return spawn_annulus(int(cfg["n_agents"]) if n is None else n, cfg["spawn_r_min"],
                         cfg["spawn_r_max"], rng, min_spacing=cfg["min_spacing"],
                         sector=spawn_sector(cfg))


def obstacles_from_config(items: Sequence[Mapping[str, Any]]) -> ObstacleSet:
    """``[{"type": "circle", "center": [x, y], "radius": r}, {"type": "polyline", "points":
    [[x, y], ...], "closed": bool}, ...]`` [m] -> ObstacleSet."""
    obs: list[Polyline | Circle] = []
    for i, o in enumerate(items):
        kind = o.get("type")
        if kind == "circle":
            obs.append(Circle(np.asarray(o["center"], float), float(o["radius"]),
                              label=str(o.get("label", ""))))
        elif kind == "polyline":
            obs.append(Polyline(np.asarray(o["points"], float), closed=bool(o.get("closed", False)),
                                label=str(o.get("label", ""))))
        else:
            raise OptionError(f"obstacles[{i}].type: expected 'circle' or 'polyline', got {kind!r}")
    return ObstacleSet(obs)


def obstacles_meta(obs: ObstacleSet | None) -> list[dict[str, Any]]:
    """Obstacles as JSON for the log's meta (what the plotting code reads back)."""
    out: list[dict[str, Any]] = []
    for o in (obs or ObstacleSet()):
        if isinstance(o, Circle):
            out.append({"type": "circle", "center": o.center.tolist(), "radius": o.radius})
        else:
            out.append({"type": "polyline", "points": o.points.tolist(), "closed": o.closed})
    return out


@dataclass
class Event:
    """Something done to the world just before the step at simulated time ``t`` [s]."""

    t: float
    action: Callable[[SwarmSim], dict[str, Any]]
    name: str = ""
    record: dict[str, Any] = field(default_factory=dict)


@dataclass
class Setup:
    """What an experiment builds before running."""

    poses: np.ndarray
    gains: Gains
    duration: float
    dt: float
    record_every: int
    obstacles: ObstacleSet | None = None
    enter_ring: bool = False
    #: agents within this distance of O leave the world (SwarmSim.remove_at_target) [m]
    remove_at_target: float | None = None
    #: free-mode speed recovery of the controller: "eq20" or "authors" (SwarmController)
    speed_recovery: str = "eq20"
    #: the control law: "paper" (SwarmController) or "ours" (core.tight_law, TIGHT_PAPER_SCALE)
    law: str = "paper"
    events: list[Event] = field(default_factory=list)
    meta: dict[str, Any] = field(default_factory=dict)
    #: called after every step (e.g. to record first-entry times); returns nothing
    per_step: Callable[[SwarmSim], None] | None = None
    #: extra run information for the metrics (called at the end, also of a partial run)
    extra_info: Callable[[], dict[str, Any]] | None = None


def _controller(st: Setup) -> Any:
    """The law's controller (None: SwarmSim builds the paper's)."""
    if st.law == "paper":
        return None
    if st.law == "ours":
        from robotarium_agg.core.tight_law import TIGHT_PAPER_SCALE, TightController
        return TightController(st.gains, int(st.poses.shape[1]), TIGHT_PAPER_SCALE, dt=st.dt)
    raise OptionError(f"law: expected 'paper' or 'ours', got {st.law!r}")


def run_experiment(*, name: str, cfg: Mapping[str, Any], seed: int, out: str | Path,
                   setup: Callable[[Mapping[str, Any], np.random.Generator], Setup],
                   summarize: Callable[[LoadedLog, dict[str, Any]], dict[str, Any]],
                   figures: Callable[[LoadedLog, Path, dict[str, Any]], list[Path]],
                   progress: bool | None = None, make_figures: bool = True,
                   backend: str = "numpy") -> dict[str, Any]:
    """Run one experiment into ``out`` and return its metrics.

    ``backend``: the simulator's compute back end (``SwarmSim(backend=...)``: ``"numpy"`` or
    ``"numba"``, the same records); it changes the speed, not the run.

    ``setup(cfg, rng)`` builds the world; ``summarize(log, run_info)`` turns the (possibly
    partial) log into metrics; ``figures(log, out, metrics)`` writes PNGs and returns their paths.
    On KeyboardInterrupt or any exception the log is closed as incomplete, a partial
    ``metrics.json`` with ``"complete": false`` is written (and, after Ctrl-C, the figures of what
    was logged), and the exception propagates.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    st = setup(cfg, rng)
    meta = {"experiment": name, "seed": seed, "config": dict(cfg), "gains": st.gains.as_dict(),
            "target": [0.0, 0.0], "dt": st.dt, "record_every": st.record_every,
            "duration": st.duration, "n_agents": int(st.poses.shape[1]),
            "enter_ring": st.enter_ring, "speed_recovery": st.speed_recovery, "law": st.law,
            "obstacles": obstacles_meta(st.obstacles), **st.meta}
    n_steps = round(st.duration / st.dt)
    pending = sorted(st.events, key=lambda e: e.t)
    event_steps = [round(e.t / st.dt) for e in pending]
    info: dict[str, Any] = {"seed": seed, "n_steps_planned": n_steps, "events": []}
    wall0 = time.perf_counter()
    log = RunLog(out / "log", meta=meta, chunk_steps=max(20, 4000 // max(1, st.record_every)))
    sim = SwarmSim(st.gains, st.poses, dt=st.dt, obstacles=st.obstacles,
                   enter_ring=st.enter_ring, remove_at_target=st.remove_at_target, log=log,
                   record_every=st.record_every, speed_recovery=st.speed_recovery,
                   controller=_controller(st), backend=backend)
    bar = Progress(st.duration, label=name, enabled=progress)
    with log:
        try:
            ev = 0
            while sim.steps < n_steps:
                while ev < len(pending) and event_steps[ev] <= sim.steps:
                    rec = pending[ev].action(sim)
                    info["events"].append({"name": pending[ev].name, "t": sim.t, **rec})
                    ev += 1
                sim.step()
                if st.per_step is not None:
                    st.per_step(sim)
                if bar.enabled and sim.steps % 10 == 0:
                    mode = sim.controller.state.mode
                    if st.enter_ring:  # nobody stops: count the agents inside the ring
                        home = int((np.hypot(sim.poses[0], sim.poses[1])
                                    <= st.gains.R_th).sum())
                    else:
                        home = int((mode == HOME).sum())
                    bar.update(sim.t, home=home, engaged=float((mode == ENGAGED).mean()),
                               n=sim.n)
        except BaseException as exc:
            bar.close()
            log.close(completed=False)
            reason = ("interrupted (KeyboardInterrupt)" if isinstance(exc, KeyboardInterrupt)
                      else f"crashed: {type(exc).__name__}: {exc}")
            if st.extra_info is not None:
                info.update(st.extra_info())
            _finish(out, log, sim, info, wall0, summarize, figures,
                    complete=False, reason=reason,
                    make_figures=make_figures and isinstance(exc, KeyboardInterrupt))
            raise
        bar.close()
    if st.extra_info is not None:
        info.update(st.extra_info())
    return _finish(out, log, sim, info, wall0, summarize, figures, complete=True, reason="",
                   make_figures=make_figures)


def _finish(out: Path, log: RunLog, sim: SwarmSim, info: dict[str, Any], wall0: float,
            summarize: Callable[[LoadedLog, dict[str, Any]], dict[str, Any]],
            figures: Callable[[LoadedLog, Path, dict[str, Any]], list[Path]], *,
            complete: bool, reason: str, make_figures: bool) -> dict[str, Any]:
    info = dict(info, steps_run=sim.steps, t_end=sim.t, wall_seconds=time.perf_counter() - wall0,
                min_pair_ever=sim.min_pair_ever, min_obstacle_ever=sim.min_obstacle_ever)
    metrics: dict[str, Any] = {"complete": complete}
    if reason:
        metrics["reason"] = reason
    try:
        loaded = load_log(out / "log")
        if loaded.arrays:
            metrics.update(summarize(loaded, info))
        metrics["run"] = info
        _write_json(out / "metrics.json", metrics)
        if make_figures and loaded.arrays:
            metrics["figures"] = [str(p.name) for p in figures(loaded, out, metrics)]
            _write_json(out / "metrics.json", metrics)
    except Exception as exc:  # never hide the original failure behind a summary failure
        metrics["run"] = info
        metrics["summary_error"] = f"{type(exc).__name__}: {exc}"
        _write_json(out / "metrics.json", metrics)
        if complete:
            raise
    return metrics


_write_json = write_json


def fraction_at(log: LoadedLog, series: np.ndarray, t: float) -> float | None:
    """Value of a per-step series at the logged step closest to ``t`` [s] (None if not logged)."""
    ts = log["t"]
    interval = float(log.meta.get("dt", 0.0)) * int(log.meta.get("record_every", 1))
    if len(ts) == 0 or t > ts[-1] + interval + 1e-9:
        return None
    return float(series[int(np.argmin(np.abs(ts - t)))])


def min_pair_logged(log: LoadedLog) -> float:
    return float(np.min(log["min_pair"])) if len(log["min_pair"]) else math.inf


def save(fig: Any, path: Path) -> Path:
    """Save a Figure as PNG (Agg) and return the path."""
    fig.savefig(path, format="png", dpi=fig.dpi)
    return path


def experiment_runner(name: str, default_config: Path, defaults: Mapping[str, Any],
                      setup: Callable[[Mapping[str, Any], np.random.Generator], Setup],
                      summarize: Callable[[LoadedLog, dict[str, Any]], dict[str, Any]],
                      figures: Callable[[LoadedLog, Path, dict[str, Any]], list[Path]],
                      ) -> Callable[..., dict[str, Any]]:
    """The ``run(config=..., seed=..., out=..., overrides=..., progress=..., make_figures=...)``
    function of a paper experiment; ``overrides`` replace config entries (tests use a reduced
    form)."""

    def run(*, config: str | Path | None = default_config, seed: int = 1,
            out: str | Path = Path("out") / name, overrides: Mapping[str, Any] | None = None,
            progress: bool | None = None, make_figures: bool = True,
            backend: str = "numpy") -> dict[str, Any]:
        cfg = load_config(config, defaults, overrides, where=name)
        return run_experiment(name=name, cfg=cfg, seed=seed, out=out, setup=setup,
                              summarize=summarize, figures=figures, progress=progress,
                              make_figures=make_figures, backend=backend)

    run.__doc__ = f"Run {name}; ``overrides`` replace config entries (tests use a reduced form)."
    return run


def summary_lines(name: str, m: Mapping[str, Any], out: Path, limit: int = 10) -> list[str]:
    """At most ``limit`` + 2 lines: the verdict, the top-level scalar metrics, where the files are.

    The full metrics (nested tables, definitions, the run record) go to ``metrics.json`` only.
    """
    run = m.get("run", {})
    head = (f"{name}: {'complete' if m.get('complete') else 'INCOMPLETE: ' + str(m.get('reason'))}"
            f", seed {run.get('seed')}, {run.get('t_end', 0.0):g} s simulated in "
            f"{run.get('wall_seconds', 0.0):.1f} s wall")
    lines = [head]
    for k, v in m.items():
        if k in ("complete", "reason") or isinstance(v, (Mapping, list, tuple)) or v is None:
            continue
        lines.append(f"  {k}: {v:.4g}" if isinstance(v, float) else f"  {k}: {v}")
        if len(lines) > limit:
            break
    figs = m.get("figures") or []
    lines.append(f"files: {out}/metrics.json (every metric), {out}/log"
                 + (f", {len(figs)} figure(s) {', '.join(figs)}" if figs else ""))
    return lines


def cli(name: str, default_config: Path, runner: Callable[..., dict[str, Any]],
        argv: Sequence[str] | None = None) -> int:
    """``--config``, ``--seed``, ``--out``, ``--overwrite``; the package's CLI conventions.

    A user error (a bad config, a used ``--out``) prints one line and exits 2 (``--debug`` for
    the traceback), Ctrl-C exits 130 keeping the partial log, and a used ``--out`` folder is
    refused unless ``--overwrite`` (the run writes into a staging folder renamed at the end, so
    two runs never mix). The end prints a short summary; every metric is in ``metrics.json``.
    """
    from robotarium_agg.cli import script
    from robotarium_agg.io.cliopts import add_options
    from robotarium_agg.io.outdir import fresh_output

    def add(p: argparse.ArgumentParser) -> None:
        p.add_argument("--config", type=Path, default=default_config,
                       help=f"JSON config (default {default_config.name})")
        add_options(p, "seed", default=1, help="random seed, integer >= 0 (default 1)")
        add_options(p, "out", default=Path("out") / name,
                    help=f"output folder (default out/{name})")
        add_options(p, "overwrite")
        p.add_argument("--no-progress", action="store_true", help="same as --quiet")
        p.add_argument("--backend", choices=("numpy", "numba"), default="numpy",
                       help="simulator back end (numba: pip install 'robotarium-agg[fast]'; "
                            "the same run, faster)")

    def handle(args: argparse.Namespace) -> int:
        quiet = args.no_progress or getattr(args, "quiet", False)
        with fresh_output(args.out, overwrite=args.overwrite) as stage:
            try:
                m = runner(config=args.config, seed=args.seed, out=stage,
                           progress=False if quiet else None, backend=args.backend)
            except KeyboardInterrupt:
                print(f"\n{name}: interrupted; partial log and metrics.json (complete: false) "
                      f"in {args.out}", file=sys.stderr)
                return 130
        print("\n".join(summary_lines(name, m, args.out)))
        return 0

    return script(name, add, handle, argv, description=f"Paper experiment {name}")
