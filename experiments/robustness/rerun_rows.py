"""Re-run sampled rows of a robustness-study CSV with the current code and compare every metric.

A reproducibility check: the study's rows are pure functions of their key (fault, level,
method, n, seed; the duration is in the row), so the same code must give the same strings in
every metric column.  Rows of earlier code (``method@commit``) and failed rows are skipped.

    python experiments/robustness/rerun_rows.py docs/data/robustness/results.csv \\
        --sizes 200 800 --per-size 5 --seed 0 [--backend numba] [--tree] \\
        [--faults pose_position pose_heading] [--methods ours_filtered] [--collided]

``--tree`` re-runs with a k-d tree per step and sensor (``neighbour_skin=None``) instead of the
neighbour lists.  ``--faults``, ``--methods`` and ``--collided`` (rows with a collision only)
narrow the rows sampled from, e.g. to the runs whose pair metrics come from
:class:`~robotarium_agg.core.pair_monitor.PairMonitor` (pose faults, collisions).  Exits 1 if any row differs, 2 on bad arguments (no such file, no rows of
those sizes).
"""

from __future__ import annotations

import argparse
import random
import sys
from pathlib import Path

from robotarium_agg.studies.robustness import (
    BACKENDS,
    COLUMNS,
    KEY,
    RobustnessRun,
    load_results,
    simulate,
)
from robotarium_agg.studies.sweep import _fmt


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("csv")
    p.add_argument("--sizes", type=int, nargs="+", required=True)
    p.add_argument("--per-size", type=int, default=5)
    p.add_argument("--seed", type=int, default=0, help="of the sampling")
    p.add_argument("--backend", choices=BACKENDS, default="numpy")
    p.add_argument("--tree", action="store_true", help="a k-d tree per step, no lists")
    p.add_argument("--faults", nargs="+", default=None, help="sample only rows of these faults")
    p.add_argument("--methods", nargs="+", default=None, help="sample only rows of these laws")
    p.add_argument("--collided", action="store_true", help="sample only rows with a collision")
    a = p.parse_args(argv)
    if not Path(a.csv).is_file():
        p.error(f"csv: expected a study's results.csv, got {a.csv!r} (no such file)")
    if a.per_size < 1:
        p.error(f"--per-size: expected >= 1, got {a.per_size}")
    rows = [r for r in load_results(a.csv) if "@" not in r["method"] and r["status"] == "ok"
            and (a.faults is None or r["fault"] in a.faults)
            and (a.methods is None or r["method"] in a.methods)
            and (not a.collided or int(r["collisions"]) > 0)]
    rng = random.Random(a.seed)
    pick = []
    for n in a.sizes:
        pool = [r for r in rows if r["n"] == str(n)]
        pick += rng.sample(pool, min(a.per_size, len(pool)))
    if not pick:
        p.error(f"--sizes: expected sizes with rows in {a.csv}, got {a.sizes} (none of its "
                f"{len(rows)} rows)")
    metrics = [c for c in COLUMNS if c not in KEY and c not in ("wall_time", "status")]
    bad = 0
    for r in pick:
        run = RobustnessRun(r["fault"], float(r["level"]), r["method"], int(r["n"]),
                            int(r["seed"]), float(r["duration_s"]), backend=a.backend)
        out = simulate(run, neighbour_skin=None) if a.tree else simulate(run)
        diff = [(c, r[c], _fmt(out[c])) for c in metrics if _fmt(out[c]) != r[c]]
        bad += bool(diff)
        print(" ".join(r[k] for k in KEY), "identical" if not diff else f"DIFFERS {diff}",
              flush=True)
    print(f"{len(pick) - bad} of {len(pick)} rows identical in every metric")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
