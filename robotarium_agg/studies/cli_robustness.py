"""``robotarium-agg study robustness --quick|--full --out DIR`` (the heavy imports are in main)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from ..io.cliopts import add_options, nonneg_int, positive_int

#: the fault kinds (names of robotarium_agg.studies.robustness.FAULTS; kept here so that the
#: parser builds without importing the study)
FAULT_NAMES = ("flip_theta_dot", "flip_in_cone", "flip_sgn_delta", "flip_in_ring", "flip_all",
               "cone_false_negative", "cone_false_positive", "pose_position", "pose_heading",
               "actuation", "speed_spread", "latency", "dead")
EXECUTORS = ("serial", "process", "dask")
METHOD_NAMES = ("paper", "ours", "ours_filtered", "ours_confirmed", "ours_exit",
                "ours_filtered_exit", "ours_latency2", "ours_filtered_latency2")


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """The ``study robustness`` parser."""
    p = subparsers.add_parser(
        "robustness", help="fault and noise breaking points",
        description="Fault kind x level x method x N x seed on the open plane: results.csv, "
                    "breaking_points.md and curves in --out (resumed if it has results.csv).")
    size = p.add_mutually_exclusive_group(required=True)
    size.add_argument("--quick", action="store_true",
                      help="N = 20, 2 seeds, 3 levels per fault, 100 s (a few minutes)")
    size.add_argument("--full", action="store_true",
                      help="N = 20, 200, 800, 30 seeds, 6 levels per fault, 150 s")
    add_options(p, "out", required=("out",))
    p.add_argument("--executor", choices=EXECUTORS, default="process")
    p.add_argument("--workers", type=positive_int, default=None,
                   help="processes of the local pool (default: all cores)")
    p.add_argument("--scheduler", default=None, help="Dask scheduler address (--executor dask)")
    p.add_argument("--limit", type=nonneg_int, default=None,
                   help="run at most this many of the missing runs")
    p.add_argument("--sizes", type=positive_int, nargs="+", default=None, help="override N")
    p.add_argument("--seeds", type=positive_int, default=None, help="override: seeds 0..K-1")
    p.add_argument("--faults", nargs="+", default=None, choices=FAULT_NAMES,
                   help="only these fault kinds")
    p.add_argument("--levels", type=float, nargs="+", default=None,
                   help="only these of each fault's levels (a bounded subset, e.g. at N = 800)")
    p.add_argument("--methods", nargs="+", default=None, choices=METHOD_NAMES,
                   help="only these methods (default: the grid's four; the two with the exit "
                        "turn and the two designed for 2 steps of latency on request)")
    p.add_argument("--backend", choices=("numpy", "numba"), default="numpy",
                   help="simulator back end (numba: the [fast] extra; the same rows)")
    p.add_argument("--report-only", action="store_true",
                   help="only redraw the table and figures from results.csv")
    return p


def main(args: argparse.Namespace) -> int:
    """Run (or resume) the study, then write the breaking-point table and the figures."""
    from .robustness import RobustnessConfig, expand, report, run_study
    cfg = RobustnessConfig.preset("full" if args.full else "quick")
    over: dict[str, Any] = {}
    if args.sizes:
        over["sizes"] = tuple(args.sizes)
    if args.seeds is not None:
        over["seeds"] = tuple(range(args.seeds))
    if args.faults:
        over["faults"] = tuple(args.faults)
    if args.methods:
        over["methods"] = tuple(args.methods)
    if args.levels:
        over["only_levels"] = tuple(args.levels)
    if args.backend != "numpy":
        over["backend"] = args.backend
    if over:
        cfg = RobustnessConfig(**{**cfg.__dict__, **over})
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    quiet = getattr(args, "quiet", False)
    if not args.report_only:
        total = len(expand(cfg))
        count = [0]

        def tick(row: dict[str, str]) -> None:
            count[0] += 1
            if not quiet:
                print(f"[{count[0]}] {row['fault']} {row['level']} {row['method']} n={row['n']} "
                      f"seed={row['seed']}: success={row['success']} {row['status']}", flush=True)

        new = run_study(cfg, out, executor=args.executor, max_workers=args.workers,
                        scheduler=args.scheduler, limit=args.limit, on_row=tick)
        print(f"{len(new)} new runs ({total} in the study) -> {out / 'results.csv'}")
    print(report(out))
    return 0
