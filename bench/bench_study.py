"""Cost of one robustness-study run: neighbour lists (numpy, numba) against a tree per step.

    python bench/bench_study.py [--sizes 20 200 800] [--repeats 3] [--duration 150]

For each N and method it runs the same :class:`~robotarium_agg.studies.robustness.RobustnessRun`
(seed 0, 5 % in-cone false negatives, the study's ``--full`` duration) alternately with
``neighbour_skin=None`` (a k-d tree per step for the far and the near sensor, the method the
study ran with up to 22 Dec 2026), the default (neighbour lists kept across steps) and, with
numba installed, ``backend="numba"`` (the lists' build, both listed sensors and the integrator
compiled), so all see the same machine load.  It prints the median wall time per run of each,
the ratios to the tree, and whether the runs' metrics are identical to the tree's (they must
be: every metric, bit for bit; for numba where its libm agrees with numpy's).  At N = 20 all
use the fused all-pairs sensing, so the ratios there are ~1.  The load average is
printed at the start and the end.  Numbers are printed, never asserted.
"""

from __future__ import annotations

import argparse
import math
import os
import time
from dataclasses import replace

import numpy as np

from robotarium_agg.studies.robustness import GRID_METHODS, METHODS, RobustnessRun, simulate


def load() -> str:
    a = os.getloadavg()
    return f"load average {a[0]:.2f}, {a[1]:.2f}, {a[2]:.2f} on {os.cpu_count()} cores"


def same(a: dict[str, float], b: dict[str, float]) -> bool:
    return a.keys() == b.keys() and all(
        x == b[k] or (isinstance(x, float) and math.isnan(x) and math.isnan(b[k]))
        for k, x in a.items())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[20, 200, 800])
    ap.add_argument("--methods", nargs="+", default=list(GRID_METHODS), choices=list(METHODS))
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--duration", type=float, default=150.0)
    ap.add_argument("--fault", default="cone_false_negative")
    ap.add_argument("--level", type=float, default=0.05)
    a = ap.parse_args(argv)
    print(f"# start: {load()}; fault {a.fault} {a.level}, seed 0, {a.duration:g} s, "
          f"{a.repeats} alternating repeats")
    try:
        from robotarium_agg.sim import numba_path
        numba_path.warm_up()
        kinds = ["tree", "lists", "numba"]
    except ImportError:
        kinds = ["tree", "lists"]
    print(f"{'N':>5} {'method':>15} " + " ".join(f"{k + ' s/run':>12}" for k in kinds)
          + " " + " ".join(f"{'tree/' + k:>11}" for k in kinds[1:]) + f" {'identical':>9}")
    for n in a.sizes:
        for m in a.methods:
            run = RobustnessRun(a.fault, a.level, m, n, 0, a.duration)
            times: dict[str, list[float]] = {k: [] for k in kinds}
            out: dict[str, dict[str, float]] = {}
            for _ in range(a.repeats):
                for k in kinds:
                    t0 = time.perf_counter()
                    if k == "tree":
                        out[k] = simulate(run, neighbour_skin=None)
                    else:
                        out[k] = simulate(replace(run, backend="numba" if k == "numba"
                                                  else "numpy"))
                    times[k].append(time.perf_counter() - t0)
            med = {k: float(np.median(v)) for k, v in times.items()}
            ident = all(same(out["tree"], out[k]) for k in kinds[1:])
            print(f"{n:>5} {m:>15} " + " ".join(f"{med[k]:>12.2f}" for k in kinds) + " "
                  + " ".join(f"{med['tree'] / med[k]:>10.2f}x" for k in kinds[1:])
                  + f" {'yes' if ident else 'NO':>9}", flush=True)
    print(f"# end: {load()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
