"""Sweep of the Fig. 7 comparison (seeds x sizes x presets x methods) into one CSV.

Run::

    python experiments/paper/sweep.py --config experiments/paper/sweep.json --out out/sweep.csv
    python experiments/paper/sweep.py ... --executor serial
    python experiments/paper/sweep.py ... --max-workers 8
    python experiments/paper/sweep.py ... --scheduler tcp://10.0.0.5:8786   # Dask cluster

Rows are appended as runs finish; Ctrl-C keeps them, and running the same command again skips
every ``(method, n, preset, seed)`` already in the CSV.  See ``docs/sweeps.md``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from robotarium_agg.studies.sweep import EXECUTORS, SweepConfig, expand, load_results, run_sweep

HERE = Path(__file__).resolve().parent


def main(argv: list[str] | None = None) -> int:
    from robotarium_agg.cli import script
    from robotarium_agg.io.cliopts import positive_int

    def add(ap: argparse.ArgumentParser) -> None:
        ap.add_argument("--config", type=Path, default=HERE / "sweep.json")
        ap.add_argument("--out", type=Path, default=Path("out") / "sweep.csv",
                        help="the CSV (appended to, and resumed from)")
        ap.add_argument("--executor", choices=EXECUTORS, default=None,
                        help="default: 'dask' with --scheduler, else 'process'")
        ap.add_argument("--max-workers", type=positive_int, default=None)
        ap.add_argument("--scheduler", default=None, help="Dask scheduler address, tcp://host:port")

    def handle(args: argparse.Namespace) -> int:
        executor = args.executor or ("dask" if args.scheduler else "process")
        cfg = SweepConfig.from_json(args.config)
        total = len(expand(cfg))
        before = len(load_results(args.out))

        def show(row: dict[str, str]) -> None:
            if getattr(args, "quiet", False):
                return
            print(f"{row['method']:13s} n={row['n']:>4s} {row['preset']:14s} "
                  f"seed={row['seed']:>3s} final={row['final_mean_distance'][:7]:>7s} m  "
                  f"{row['status']}  ({float(row['wall_time']):.1f} s)", flush=True)

        try:
            new = run_sweep(cfg, args.out, executor=executor, max_workers=args.max_workers,
                            scheduler=args.scheduler, on_row=show)
        except KeyboardInterrupt:
            print(f"\nsweep: interrupted; {len(load_results(args.out))} rows kept in {args.out}; "
                  "re-run the same command to finish", file=sys.stderr)
            return 130
        print(f"sweep: {len(new)} new rows, {before} already present, {total} runs in the "
              f"sweep; table {args.out}", file=sys.stderr)
        return 0

    return script("sweep", add, handle, argv, description=__doc__.splitlines()[0])


if __name__ == "__main__":
    raise SystemExit(main())
