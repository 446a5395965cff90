"""Only the runs the issue's three robustness goals need, seed-major, onto a study CSV.

The goals (docs/robustness.md section 6) read: the no-fault run, in-cone false negatives at
1, 2 and 5 %, all four bits flipped at 10 %, and 10 % dead robots.  When the machine is short of
CPU this covers those points with more seeds than the full level grid would.  The rows are those
of ``robotarium-agg study robustness`` (same runs, same keys), so the study resumes over them
and ``--report-only`` reads them.

    nice -n 19 python experiments/robustness/goal_points.py --out DIR --method ours_filtered \\
        --n 20 --seeds 0 29 [--workers 1] [--backend numba]

``--method`` takes several laws (``--method paper ours``): the runs go seed by seed, each seed
for every law, so a run stopped early leaves the laws at equal seed counts.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from robotarium_agg.studies.robustness import (
    BACKENDS,
    COLUMNS,
    KEY,
    METHODS,
    RobustnessRun,
    run_one,
)
from robotarium_agg.studies.sweep import _existing_keys, execute

#: (fault, level) of the goals; "none" is the shared level 0
GOAL_POINTS = (("none", 0.0), ("cone_false_negative", 0.01), ("cone_false_negative", 0.02),
               ("cone_false_negative", 0.05), ("flip_all", 0.1), ("dead", 0.1))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", required=True)
    p.add_argument("--method", required=True, nargs="+", choices=tuple(METHODS),
                   help="one or more laws; runs go seed-major, then method, then point")
    p.add_argument("--n", type=int, required=True)
    p.add_argument("--seeds", type=int, nargs=2, required=True, metavar=("FIRST", "LAST"))
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--duration", type=float, default=150.0)
    p.add_argument("--backend", choices=BACKENDS, default="numpy",
                   help="simulator back end (numba: the [fast] extra; the same rows)")
    a = p.parse_args(argv)
    path = Path(a.out) / "results.csv"
    done = _existing_keys(path, COLUMNS, KEY)
    runs = (RobustnessRun(f, lv, m, a.n, s, a.duration, backend=a.backend)
            for s in range(a.seeds[0], a.seeds[1] + 1) for m in a.method for f, lv in GOAL_POINTS)
    todo = [r for r in runs if r.key not in done]
    print(f"{len(todo)} runs to do -> {path}", flush=True)
    execute(todo, path, fn=run_one, columns=COLUMNS, max_workers=a.workers,
            on_row=lambda row: print(row["fault"], row["level"], row["method"], row["n"],
                                     row["seed"], row["success"], row["collisions"],
                                     row["status"], flush=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
