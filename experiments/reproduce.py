"""Rebuild the measured tables of README.md and docs/ from the configs and seeds.

    python experiments/reproduce.py --quick     # a few CPU-minutes: the cheap tables
    python experiments/reproduce.py --full      # ~30 CPU-minutes: every table, paper scale
    python experiments/reproduce.py --quick --only gains,information

Each table is written to ``docs/generated/<name>.md`` with the command, configs and seeds that
produced it (``--out`` for another folder); the docs link those files. At the end the script
prints one line per table: rebuilt, or not rebuilt and why (``--full`` needed, or it failed),
and lists the numbers that used to be in the docs and that no command produces (they were
removed from the docs). Exit code 1 when a table failed to build, else 0 (tables that need
``--full`` are listed as skipped under ``--quick``).
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
PAPER = HERE / "paper"
sys.path.insert(0, str(PAPER))

#: Numbers the docs used to state that no command in this repository produces; removed.
REMOVED = (
    "the first Fig. 6a funnel design (6 m neck, 1 agent home after 200 s): the design is gone, "
    "no config reproduces it (docs/paper-results.md)",
)


@dataclass(frozen=True)
class Table:
    name: str
    where: str  # the doc it belongs to
    full_only: bool
    build: Callable[[bool], tuple[str, str]]  # full -> (markdown, how it was made)
    cost: str  # rough CPU time


def _md(header: list[str], rows: list[list[Any]]) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


def _f(x: Any, nd: int = 3) -> str:
    if x is None:
        return "—"
    if isinstance(x, float):
        return "inf" if math.isinf(x) else f"{x:.{nd}f}"
    return str(x)


# ---------------------------------------------------------------------------------------------


def gains(full: bool) -> tuple[str, str]:
    from robotarium_agg.core import gains as G
    rows = []
    for name in ("TABLE_I_SIMULATION", "TABLE_I_TESTBED", "ROBOTARIUM_GTERNAL"):
        rep = G.check(getattr(G, name))
        for c in rep.conditions:
            rows.append([name, c.equation, f"{c.gain} {c.relation} {c.bound:.4g}", f"{c.value:.4g}",
                         f"{c.margin:+.4g}", "holds" if c.holds else "VIOLATED"])
    return (_md(["preset", "eq.", "needs", "value", "margin", ""], rows),
            "robotarium_agg.core.gains.check on each preset (no randomness)")


def information(full: bool) -> tuple[str, str]:
    from robotarium_agg.studies.comparison import information_table_markdown
    return information_table_markdown(), "robotarium_agg.studies.comparison.INFORMATION"


def spawn_jam(full: bool) -> tuple[str, str]:
    import numpy as np

    from robotarium_agg.core.errors import ValueRangeError
    from robotarium_agg.sim.world import spawn_annulus
    rows = []
    seeds = range(1, 6) if full else range(1, 3)
    for r0, r1 in ((70.0, 90.0), (60.0, 100.0)):
        for s in seeds:
            try:
                spawn_annulus(5000, r0, r1, np.random.default_rng(s), min_spacing=2.5,
                              sector=(0.0, math.pi))
                placed = "all 5000"
            except ValueRangeError as exc:
                m = re.search(r"placed (\d+)", str(exc))
                placed = m.group(1) if m else "?"
            rows.append([f"{r0:g}-{r1:g} m", s, placed])
    return (_md(["upper half-annulus", "seed", "agents placed >= d_c = 2.5 m apart (5000 asked)"],
                rows),
            "spawn_annulus(5000, r_min, r_max, default_rng(seed), min_spacing=2.5, "
            "sector=(0, pi)), random sequential placement, 200 rounds")


def scenarios(full: bool) -> tuple[str, str]:
    from robotarium_agg.robotarium.experiment import run_experiment
    from robotarium_agg.robotarium.scenarios import SCENARIOS, make_scenario
    seeds = range(5) if full else range(1)
    rows = []
    for name in sorted(SCENARIOS):
        for s in seeds:
            sc = make_scenario(name, seed=s)
            with tempfile.TemporaryDirectory() as d:
                m = run_experiment(sc, d, skip_init=True)
            rows.append([name, s, f"{m['inside_count']} / {m['n']}", _f(m["min_check_distance"]),
                         m["collision_pair_steps_v2"], m["boundary_steps"], m["rps_version"]])
    return (_md(["scenario", "seed", "inside R_th at the end (of N)", "closest check points [m]",
                 "collision pair-steps (v2 rule)", "boundary steps", "rps"], rows),
            f"run_experiment(make_scenario(name, seed=s), skip_init=True), seeds "
            f"{list(seeds)}, full scenario durations, installed rps")


def fig4(full: bool) -> tuple[str, str]:
    import fig4_stability
    rows = []
    for s in range(1, 6):
        with tempfile.TemporaryDirectory() as d:
            m = fig4_stability.run(seed=s, out=d, progress=False, make_figures=False)
        fa = m["fractions_at"]
        rows.append([s, *(f"{100 * fa[t][k]:.1f}" for t in ("140", "225")
                          for k in ("converged", "engaged_or_home")), _f(m["min_pair_ever"])])
    return (_md(["seed", "converged 140 s [%]", "engaged+home 140 s [%]", "converged 225 s [%]",
                 "engaged+home 225 s [%]", "closest pair ever [m]"], rows),
            "experiments/paper/fig4_stability.py --config fig4_stability.json, seeds 1-5")


def fig7(full: bool, dt: float | None = None, duration: float | None = None,
         seeds: tuple[int, ...] = (1, 2)) -> tuple[str, str]:
    import fig7_comparison
    cfg = fig7_comparison.load(PAPER / "fig7_comparison.json")
    rows = []
    for s in seeds:
        with tempfile.TemporaryDirectory() as d:
            path = Path(d) / "cfg.json"
            if dt is not None:
                cfg = dict(cfg, spec=dict(cfg["spec"], dt=dt))
            path.write_text(json.dumps(cfg))
            res = fig7_comparison.run(path, s, Path(d), duration=duration, figures=False,
                                      verbose=False)
        for n, block in res["sizes"].items():
            for meth, mm in block["metrics"].items():
                rows.append([n, s, meth, _f(mm["final_mean_distance"], 2),
                             _f(mm["min_pair_distance"]), mm["collision_pair_steps"]])
    how = (f"experiments/paper/fig7_comparison.py --config fig7_comparison.json, seeds "
           f"{list(seeds)}" + (f", dt = {dt} s" if dt else "") +
           (f", {duration:g} s" if duration else ""))
    return (_md(["N", "seed", "method", "final mean distance [m]", "closest pair [m]",
                 "pair-steps < d_phi"], rows), how)


def fig7_dt005(full: bool) -> tuple[str, str]:
    return fig7(full, dt=0.05, duration=80.0, seeds=(1, 2, 3))


def fig7_dt002_trial(full: bool) -> tuple[str, str]:
    return fig7(full, dt=0.02, duration=80.0, seeds=(1, 2, 3))


def enter_ring(full: bool) -> tuple[str, str]:
    import enter_ring_500
    rows = []
    for cfg in ("enter_ring_500.json", "enter_ring_500_removed.json"):
        for s in (1, 2):
            with tempfile.TemporaryDirectory() as d:
                m = enter_ring_500.run(config=PAPER / cfg, seed=s, out=d, progress=False,
                                       make_figures=False)
            rows.append([cfg, s, f"{m['reached_count']} / 500", _f(m["min_pair_ever"])])
    return (_md(["config", "seed", "agents that reached O", "closest pair ever [m]"], rows),
            "experiments/paper/enter_ring_500.py, both configs, seeds 1, 2, 900 s")


TABLES = (
    Table("gains", "docs/controller.md", False, gains, "< 1 s"),
    Table("information", "docs/comparison.md", False, information, "< 1 s"),
    Table("spawn_jam", "experiments/paper/fig4_stability.json", False, spawn_jam, "~10 s"),
    Table("scenarios", "robotarium_agg/robotarium/scenarios.py", False, scenarios,
          "~30 s (seed 0), ~2.5 min (--full, seeds 0-4)"),
    Table("fig4", "docs/paper-results.md", True, fig4, "~25 s CPU (17 Dec 2026)"),
    Table("fig7", "docs/comparison.md", True, fig7, "~12 min CPU (713 s, 17 Dec 2026)"),
    Table("fig7_dt005", "docs/comparison.md", True, fig7_dt005, "~4 min CPU (229 s)"),
    Table("fig7_dt002_trial", "docs/comparison.md", True, fig7_dt002_trial, "~10 min CPU (566 s)"),
    Table("enter_ring", "docs/paper-results.md", True, enter_ring, "~1.5 min CPU (90 s)"),
)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="reproduce", description=__doc__.splitlines()[0])
    mode = ap.add_mutually_exclusive_group(required=True)
    mode.add_argument("--quick", action="store_true", help="only the cheap tables")
    mode.add_argument("--full", action="store_true", help="every table (~30 CPU-minutes)")
    ap.add_argument("--only", default="", help="comma-separated table names")
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "generated")
    args = ap.parse_args(argv)
    names = [t.name for t in TABLES]
    only = [s for s in args.only.split(",") if s]
    bad = sorted(set(only) - set(names))
    if bad:
        ap.error(f"--only: expected some of {names}, got {bad}")
    args.out.mkdir(parents=True, exist_ok=True)
    status: list[tuple[str, str]] = []
    for t in TABLES:
        if only and t.name not in only:
            continue
        if t.full_only and not args.full:
            status.append((t.name, f"skipped: needs --full ({t.cost}); {t.where} keeps "
                                   f"the numbers of the last --full run"))
            continue
        t0 = time.process_time()
        try:
            md, how = t.build(bool(args.full))
        except Exception as exc:  # report and go on with the other tables
            status.append((t.name, f"NOT rebuilt: {type(exc).__name__}: {exc}"))
            continue
        cpu = time.process_time() - t0
        (args.out / f"{t.name}.md").write_text(
            f"# {t.name} (for {t.where})\n\nGenerated by `python experiments/reproduce.py "
            f"{'--full' if args.full else '--quick'}`: {how}. CPU time {cpu:.1f} s.\n\n"
            f"{md}\n", encoding="utf-8")
        status.append((t.name, f"rebuilt -> {args.out / (t.name + '.md')} ({cpu:.1f} s CPU)"))
    print("reproduce: tables")
    for name, s in status:
        print(f"  {name:16s} {s}")
    print("reproduce: numbers no command produces (removed from the docs):")
    for r in REMOVED:
        print(f"  - {r}")
    return 1 if any(s.startswith("NOT rebuilt") for _, s in status) else 0


if __name__ == "__main__":
    raise SystemExit(main())
