"""The small trial that chose ``FILTER_PAPER_SCALE`` of core/sign_filter.py.

Seeds 101-103 only (never reported as results), open plane as in the robustness study, 150 s:
no fault, in-cone false negatives at 5 and 10 %, in-cone bits flipped at 10 %, all four bits
flipped at 10 %, at N = 20 and 200.
Prints one line per (filter, fault, N): collisions, success, median t90 and compactness ratio.

    nice -n 19 python experiments/robustness/filter_trial.py [--workers 2]
"""

from __future__ import annotations

import argparse
import sys
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np

from robotarium_agg.core.sign_filter import FilteredTightController, SignFilter
from robotarium_agg.core.tight_law import TIGHT_PAPER_SCALE
from robotarium_agg.studies import robustness as rb

#: SignFilter(*cfg): (far hold h, near hold b, near confirm c, homing debounce m, resume r,
#: near hold min streak q, resume into CAUTION).  Earlier rounds (docs/robustness.md section 1):
#: h = b in (1, 2, 3) with m in (2, 3, 5) and c = 1; c in (2, 3) with h = b = 0; then
#: (0, 1, 1, 3, 3), (0, 2, 1, 3, 3), (1, 1, 1, 3, 3), (1, 2, 1, 3, 3) with q = 1 and no resume
#: into CAUTION.  This round: the rules against invented near detections.
CONFIGS = ((0, 1, 1, 3, 3, 1, False), (0, 1, 1, 3, 3, 1, True), (0, 0, 1, 3, 3, 1, False),
           (0, 0, 1, 3, 3, 1, True), (0, 1, 1, 3, 6, 1, True), (0, 1, 1, 3, 3, 2, False),
           (0, 1, 1, 3, 3, 2, True))
RUNS = (("none", 0.0), ("cone_false_negative", 0.05), ("cone_false_negative", 0.1),
        ("flip_in_cone", 0.1), ("flip_all", 0.1))
SEEDS = (101, 102, 103)
SIZES = (20, 200)


def _factory(*cfg: Any) -> Any:
    f = SignFilter(*cfg)
    return lambda g, n, dt: FilteredTightController(g, n, TIGHT_PAPER_SCALE, f, dt=dt)


def _name(*cfg: Any) -> str:
    return "trial_" + "_".join(f"{k}{int(v)}" for k, v in zip(("h", "b", "c", "m", "r", "q", "rc"),
                                                             cfg))


for _cfg in CONFIGS:  # module level, so that the pool's workers have them too
    rb.METHODS[_name(*_cfg)] = _factory(*_cfg)


def one(run: rb.RobustnessRun) -> tuple[rb.RobustnessRun, dict[str, Any]]:
    return run, rb.simulate(run)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--workers", type=int, default=2)
    a = p.parse_args(argv)
    runs = [rb.RobustnessRun(f, lv, _name(*cfg), n, s, 150.0)
            for n in SIZES for cfg in CONFIGS for f, lv in RUNS for s in SEEDS]
    res: dict[tuple[str, str, int], list[dict[str, Any]]] = {}
    with ProcessPoolExecutor(max_workers=a.workers) as ex:
        for run, r in ex.map(one, runs):
            res.setdefault((run.method, f"{run.fault} {run.level:g}", run.n), []).append(r)
    for (m, f, n), rs in res.items():
        col = sum(r["collisions"] > 0 for r in rs)
        print(f"{m} {f} N={n}: collided {col}/{len(rs)} success "
              f"{np.mean([r['success'] for r in rs]):.2f} t90 median "
              f"{np.median([r['t90_s'] for r in rs]):.1f} s compactness median "
              f"{np.median([r['compactness_ratio'] for r in rs]):.2f} min pair "
              f"{min(r['min_pair_m'] for r in rs):.3f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
