"""The compactness study: seven aggregation methods, N from 10 to 10 000, many seeds.

One command::

    robotarium-agg study compactness --quick --out DIR      # a few minutes on 2 cores
    robotarium-agg study compactness --full  --out DIR      # N = 200 and 800, 30 seeds
    robotarium-agg study compactness --full --methods paper,ours --sizes 2000,10000 \
        --seeds 1,2,3 --out DIR                             # any subset

writes

* ``DIR/results.csv``: one row per method x N x seed (:data:`COLUMNS`), appended as each run
  finishes; re-running skips the rows already there (resumable, like :mod:`.sweep`);
* ``DIR/runs/<method>_n<N>_s<seed>.npz``: the compactness series and the final positions;
* ``DIR/table.md``: mean +- standard deviation (and min-max) per method and N;
* ``DIR/compactness_over_time_n<N>.png``, ``DIR/snapshots_n<N>.png``, ``DIR/scaling.png``.

Methods (:data:`METHODS`), all from the same initial positions per ``(N, seed)``:

``paper``         the switched sign law, eqs. (2), (6), speed recovery eq. (20); stops in R_th
``authors``       the same with the authors' code's recovery ``v <- 0.2 v + 0.8 v_bar`` per 0.05 s
``ours``          :mod:`robotarium_agg.core.tight_law` with ``TIGHT_PAPER_SCALE`` (d_b 0.75 m, v_c 0.6 m/s)
``gauci``         :mod:`robotarium_agg.baselines.gauci` (one line-of-sight bit, no memory, no target)
``barrier``       centralized barrier certificates over a straight-line nominal (Fig. 7's [37])
``gazi_passino``  Gazi & Passino [11] with a target term (Fig. 7)
``leccese``       Leccese et al. [14] with a target term (Fig. 7)

Setting (every method): the Fig. 7 comparison's (:class:`~.comparison.ComparisonSpec`) with
Table I simulation gains, R_th = 5 m, dt = 0.02 s, v_max = 2 m/s, d_phi = 0.5 m, robot radius
r = d_phi / 2 = 0.25 m; spawn in the upper half-annulus ``[60 s, 100 s]`` m with
``s = max(1, sqrt(N / 800))`` (the Fig. 4 annulus, widened so that N agents fit at d_c spacing),
duration ``base_duration * s``.  Metrics (:mod:`robotarium_agg.core.aggregation_metrics`):
compactness ratio at the end, largest-cluster fraction at ``d_link = d_c`` = 2.5 m, t90 of the
compactness-ratio series (sampled every ``sample_every`` s), the smallest pair distance over
every step, collisions = pair-steps below ``d_phi - 1 mm`` (the tolerance only matters for
Gauci's touching robots, see :mod:`robotarium_agg.baselines.gauci`), success (with the same
threshold).
"""

from __future__ import annotations

import argparse
import csv
import functools
import itertools
import math
import os
import sys
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..core.aggregation_metrics import compactness_ratio, summarize
from ..core.errors import OptionError
from .comparison import ComparisonSpec, _make_method, _pair_check, initial_poses
from .sweep import process_results

__all__ = [
    "COLUMNS",
    "FULL",
    "METHODS",
    "QUICK",
    "StudyConfig",
    "Task",
    "add_parser",
    "main",
    "run_study",
    "run_task",
    "write_outputs",
]

METHODS: tuple[str, ...] = ("paper", "authors", "ours", "gauci", "barrier", "gazi_passino",
                            "leccese")
LABELS = {"paper": "paper law (eq. 20)", "authors": "authors' recovery", "ours": "ours (tight)",
          "gauci": "Gauci et al.", "barrier": "barrier [37]", "gazi_passino": "Gazi-Passino [11]",
          "leccese": "Leccese [14]"}
COLUMNS: tuple[str, ...] = ("method", "n", "seed", "compactness_ratio", "largest_cluster_fraction",
                            "t90_s", "min_pair_m", "collisions", "success", "duration_s",
                            "wall_s", "status")
KEY = ("method", "n", "seed")
COLLISION_TOL = 1e-3  # m: the Gauci robots touch; contact resolution leaves <= ~1 mm overlap


@dataclass(frozen=True)
class StudyConfig:
    """Which runs: methods x sizes x seeds; per-method size caps (the QP baseline's)."""

    methods: tuple[str, ...]
    sizes: tuple[int, ...]
    seeds: tuple[int, ...]
    base_duration: float = 200.0
    dt: float = 0.02
    sample_every: float = 1.0
    max_n: tuple[tuple[str, int], ...] = (("barrier", 800), ("gauci", 2000))
    #: Gauci's sensor range [m] above this N (None = unbounded at every N)
    gauci_range_above: tuple[int, float] = (2000, 60.0)

    def tasks(self) -> list[Task]:
        cap = dict(self.max_n)
        return [Task(m, n, s, self.base_duration * _scale(n), self.dt, self.sample_every,
                     self.gauci_range_above)
                for n, s, m in itertools.product(self.sizes, self.seeds, self.methods)
                if n <= cap.get(m, 10**9)]


QUICK = StudyConfig(methods=METHODS, sizes=(10, 30, 100), seeds=(1, 2), base_duration=100.0)
FULL = StudyConfig(methods=METHODS, sizes=(200, 800), seeds=tuple(range(1, 31)))


@dataclass(frozen=True)
class Task:
    method: str
    n: int
    seed: int
    duration: float
    dt: float
    sample_every: float
    gauci_range_above: tuple[int, float]

    @property
    def key(self) -> tuple[str, str, str]:
        return (self.method, str(self.n), str(self.seed))

    @property
    def name(self) -> str:
        return f"{self.method}_n{self.n}_s{self.seed}"


def _scale(n: int) -> float:
    return max(1.0, math.sqrt(n / 800.0))


def _spec(task: Task) -> ComparisonSpec:
    s = _scale(task.n)
    return ComparisonSpec.from_dict({"spawn": {"r_min": 60.0 * s, "r_max": 100.0 * s},
                                     "dt": task.dt, "duration": task.duration}, n=task.n)


class _SwarmPlant:
    """A sign-law method in :class:`~robotarium_agg.sim.world.SwarmSim` (unicycles, exact arcs)."""

    def __init__(self, method: str, spec: ComparisonSpec, poses0: np.ndarray) -> None:
        from ..sim.world import SwarmSim
        ctrl = None
        if method == "ours":
            from ..core.tight_law import TIGHT_PAPER_SCALE, TightController
            ctrl = TightController(spec.gains, spec.n, TIGHT_PAPER_SCALE, dt=spec.dt)
        self.sim = SwarmSim(spec.gains, poses0, dt=spec.dt, target=spec.target, controller=ctrl,
                            speed_recovery="authors" if method == "authors" else "eq20")

    def positions(self) -> np.ndarray:
        return self.sim.poses[:2]

    def step(self) -> None:
        self.sim.step()


class _GauciPlant:
    def __init__(self, task: Task, spec: ComparisonSpec, poses0: np.ndarray) -> None:
        from ..baselines.gauci import GauciParams, GauciSim
        n_above, rng = task.gauci_range_above
        p = GauciParams.paper_scale(spec.d_phi, spec.v_max,
                                    sensor_range=rng if task.n > n_above else None)
        self.sim = GauciSim(poses0, p, spec.dt)

    def positions(self) -> np.ndarray:
        return self.sim.poses[:2]

    def step(self) -> None:
        self.sim.step()


def _plant(task: Task, spec: ComparisonSpec, poses0: np.ndarray) -> Any:
    if task.method in ("paper", "authors", "ours"):
        return _SwarmPlant(task.method, spec, poses0)
    if task.method == "gauci":
        return _GauciPlant(task, spec, poses0)
    return _make_method(task.method, spec, poses0)


def run_task(task: Task, runs_dir: str | os.PathLike[str] | None = None) -> dict[str, str]:
    """Run one method x N x seed; returns its CSV row (strings) and saves its series.

    Never raises for a failed run: ``status`` is ``"ok"`` or ``"error: ..."``.
    """
    t0 = time.perf_counter()
    row = {c: "" for c in COLUMNS}
    row.update(method=task.method, n=str(task.n), seed=str(task.seed),
               duration_s=repr(task.duration))
    try:
        if task.method not in METHODS:
            raise OptionError(f"method: expected one of {list(METHODS)}, got {task.method!r}")
        spec = _spec(task)
        poses0 = initial_poses(spec, np.random.default_rng(task.seed))
        plant = _plant(task, spec, poses0)
        r = spec.d_phi / 2.0
        steps = round(task.duration / task.dt)
        every = max(1, round(task.sample_every / task.dt))
        ts, ratios = [], []
        min_pair, collisions = math.inf, 0
        for k in range(steps + 1):
            if k > 0:
                plant.step()
            x = plant.positions()
            mn, pairs = _pair_check(x, spec.d_phi - COLLISION_TOL)
            min_pair = min(min_pair, mn)
            collisions += len(pairs)
            if k % every == 0 or k == steps:
                ts.append(k * task.dt)
                ratios.append(compactness_ratio(x, r))
        final = np.array(plant.positions(), dtype=np.float64)
        s = summarize(np.array(ts), np.array(ratios), final, d_link=spec.gains.d_c,
                      d_phi=spec.d_phi - COLLISION_TOL, min_pair=min_pair)
        row.update(compactness_ratio=repr(s.compactness_ratio),
                   largest_cluster_fraction=repr(s.largest_cluster_fraction),
                   t90_s=repr(s.t90_s), min_pair_m=repr(s.min_pair_m),
                   collisions=str(collisions), success=str(int(s.success)), status="ok")
        if runs_dir is not None:
            d = Path(runs_dir)
            d.mkdir(parents=True, exist_ok=True)
            tmp = d / f".{task.name}.tmp.npz"
            np.savez_compressed(tmp, t=np.array(ts), ratio=np.array(ratios), final=final,
                                initial=poses0[:2])
            os.replace(tmp, d / f"{task.name}.npz")
    except Exception as exc:
        row["status"] = f"error: {type(exc).__name__}: {' '.join(str(exc).split())}"
    row["wall_s"] = repr(time.perf_counter() - t0)
    return row


def _existing(path: Path) -> set[tuple[str, ...]]:
    if not path.exists():
        return set()
    with path.open(newline="") as fh:
        return {tuple(r[k] for k in KEY) for r in csv.DictReader(fh)}


def _run_all(tasks: Sequence[Task], runs_dir: Path, workers: int) -> Iterator[dict[str, str]]:
    if workers <= 1:
        for t in tasks:
            yield run_task(t, runs_dir)
        return
    yield from process_results(functools.partial(run_task, runs_dir=runs_dir), tasks, workers)


def run_study(config: StudyConfig, out: str | os.PathLike[str], *, workers: int = 2,
              progress: bool = True) -> list[dict[str, str]]:
    """Run every task of ``config`` not yet in ``out/results.csv`` and append its row."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    csv_path = out / "results.csv"
    done = _existing(csv_path)
    todo = [t for t in config.tasks() if t.key not in done]
    # the longest first, so the pool is not left waiting on one big run at the end
    todo.sort(key=lambda t: -t.n)
    new = not csv_path.exists() or csv_path.stat().st_size == 0
    rows = []
    with csv_path.open("a", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(COLUMNS))
        if new:
            w.writeheader()
        for i, row in enumerate(_run_all(todo, out / "runs", workers), 1):
            w.writerow(row)
            fh.flush()
            os.fsync(fh.fileno())
            rows.append(row)
            if progress:
                print(f"[{i}/{len(todo)}] {row['method']} n={row['n']} seed={row['seed']}: "
                      f"ratio {row['compactness_ratio'][:6]} min pair {row['min_pair_m'][:6]} "
                      f"({float(row['wall_s']):.0f} s) {row['status'][:60]}",
                      file=sys.stderr, flush=True)
    return rows


# --------------------------------------------------------------------------------------------
# Table and figures
# --------------------------------------------------------------------------------------------

def load_rows(path: str | os.PathLike[str]) -> list[dict[str, str]]:
    """The rows of a results.csv with status ok."""
    with Path(path).open(newline="") as fh:
        return [r for r in csv.DictReader(fh) if r["status"] == "ok"]


def aggregate(rows: Sequence[dict[str, str]]) -> list[dict[str, Any]]:
    """Mean, standard deviation, min and max per (method, N) of every metric."""
    out = []
    groups: dict[tuple[str, int], list[dict[str, str]]] = {}
    for r in rows:
        groups.setdefault((r["method"], int(r["n"])), []).append(r)
    order = {m: i for i, m in enumerate(METHODS)}
    for (m, n), rs in sorted(groups.items(), key=lambda kv: (kv[0][1], order.get(kv[0][0], 99))):
        g: dict[str, Any] = {"method": m, "n": n, "seeds": len(rs)}
        for c in ("compactness_ratio", "largest_cluster_fraction", "t90_s", "min_pair_m",
                  "collisions", "success"):
            v = np.array([float(r[c]) for r in rs])
            g[c] = (float(v.mean()), float(v.std(ddof=1)) if len(v) > 1 else 0.0,
                    float(v.min()), float(v.max()))
        out.append(g)
    return out


def table_markdown(rows: Sequence[dict[str, str]]) -> str:
    """Markdown table: mean +- std (min-max) per method and N."""
    lines = ["| N | method | seeds | compactness ratio | largest cluster | t90 [s] | min pair [m] "
             "| collisions (pair-steps) | success |", "|---|---|---|---|---|---|---|---|---|"]
    def ms(g: dict[str, Any], c: str, f: str = ".2f") -> str:
        m, s, lo, hi = g[c]
        return f"{m:{f}} ± {s:{f}} ({lo:{f}}–{hi:{f}})"

    for g in aggregate(rows):
        lines.append(f"| {g['n']} | {LABELS.get(g['method'], g['method'])} | {g['seeds']} | "
                     f"{ms(g, 'compactness_ratio')} | {ms(g, 'largest_cluster_fraction')} | "
                     f"{ms(g, 't90_s', '.0f')} | {ms(g, 'min_pair_m', '.3f')} | "
                     f"{g['collisions'][0]:.0f} (max {g['collisions'][3]:.0f}) | "
                     f"{g['success'][0] * g['seeds']:.0f}/{g['seeds']} |")
    return "\n".join(lines) + "\n"


def write_outputs(out: str | os.PathLike[str]) -> list[Path]:
    """table.md and the figures from ``out/results.csv`` and ``out/runs``."""
    out = Path(out)
    rows = load_rows(out / "results.csv")
    paths = [out / "table.md"]
    paths[0].write_text(table_markdown(rows))
    if rows:
        from ..viz.compactness import compactness_figures
        paths += compactness_figures(rows, out / "runs", out)
    return paths


# --------------------------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------------------------

def _ints(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(x) for x in text.split(",") if x)
    except ValueError:
        raise OptionError(f"expected a comma list of integers, got {text!r}") from None


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """``robotarium-agg study compactness``: the options (see the module docstring).

    A used ``--out`` folder is resumed, not refused: the runs already in its results.csv are
    skipped.
    """
    from ..io.cliopts import add_options
    p = subparsers.add_parser("compactness", help="compactness of seven methods over N and seeds",
                              description=__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    mode = p.add_mutually_exclusive_group(required=True)
    mode.add_argument("--quick", action="store_true", help="N = 10, 30, 100; 2 seeds; 100 s")
    mode.add_argument("--full", action="store_true", help="N = 200, 800; 30 seeds; 200 s")
    add_options(p, "out", required=("out",))
    p.add_argument("--methods", default=None, help=f"comma list of {','.join(METHODS)}")
    p.add_argument("--sizes", default=None, help="comma list of N (overrides the mode's)")
    p.add_argument("--seeds", default=None, help="comma list of seeds (overrides the mode's)")
    p.add_argument("--workers", type=int, default=2, help="processes (1 = serial)")
    p.add_argument("--report-only", action="store_true", help="only redo table and figures")
    return p


def config_from_args(args: argparse.Namespace) -> StudyConfig:
    base = QUICK if args.quick else FULL
    methods = tuple(args.methods.split(",")) if args.methods else base.methods
    bad = [m for m in methods if m not in METHODS]
    if bad:
        raise OptionError(f"--methods: expected some of {list(METHODS)}, got {bad}")
    return StudyConfig(methods=methods, sizes=_ints(args.sizes) if args.sizes else base.sizes,
                       seeds=_ints(args.seeds) if args.seeds else base.seeds,
                       base_duration=base.base_duration, dt=base.dt,
                       sample_every=base.sample_every, max_n=base.max_n,
                       gauci_range_above=base.gauci_range_above)


def main(args: argparse.Namespace) -> int:
    """Run the missing runs, then write table.md and the figures; prints their paths."""
    cfg = config_from_args(args)
    if not args.report_only:
        run_study(cfg, args.out, workers=max(1, int(args.workers)),
                  progress=not getattr(args, "quiet", False))
    for p in write_outputs(args.out):
        print(p)
    return 0


if __name__ == "__main__":
    from ..cli import standalone
    sys.exit(standalone(add_parser, main))
