"""Two laws against each other, seed for seed, from the study's CSV.

    python experiments/robustness/paired_table.py [--csv docs/data/robustness/results.csv]
        [--n 20] [--faults none latency flip_in_ring flip_theta_dot flip_all]
        [--pairs ours:ours_exit ours_filtered:ours_filtered_exit]

For each fault level, the methods of every pair (default: the exit turn, ``ours`` /
``ours_exit`` and ``ours_filtered`` / ``ours_filtered_exit``; ``--pairs
ours_exit:ours_latency2 ours_filtered_exit:ours_filtered_latency2`` for the brake rate designed
for 2 steps of latency, the only difference within those pairs) over the seeds that all of them
ran at that point (a paired comparison: the same initial poses and the same fault draws), one
markdown row each (exit 1 if there is none): successes, runs with a pair closer than d_phi, the
mean largest-cluster fraction, the mean final distance to the target [m] (an escaped agent
pulls it up) and the median t90 [s].  docs/robustness.md ("The exit turn", "Braking designed
for a latency") shows these tables.  Reads the CSV only; runs nothing.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

from robotarium_agg.studies.robustness import FAULTS, METHODS, load_results

PAIRS = (("ours", "ours_exit"), ("ours_filtered", "ours_filtered_exit"))


def _pair(text: str) -> tuple[str, str]:
    parts = text.split(":")
    if len(parts) != 2 or not all(parts):
        raise argparse.ArgumentTypeError(f"expected METHOD:METHOD, got {text!r}")
    for m in parts:
        if m not in METHODS:
            raise argparse.ArgumentTypeError(f"expected methods among {list(METHODS)}, got "
                                             f"{m!r}")
    return parts[0], parts[1]


def _cell(rs: list[dict[str, str]]) -> str:
    k = sum(int(r["success"]) for r in rs)
    col = sum(int(r["collisions"]) > 0 for r in rs)
    lcf = float(np.mean([float(r["largest_cluster_fraction"]) for r in rs]))
    far = float(np.mean([float(r["final_mean_distance"]) for r in rs]))
    t90 = [float(r["t90_s"]) for r in rs if not math.isnan(float(r["t90_s"]))]
    med = f"{np.median(t90):.1f}" if t90 else "-"
    return f"{k}/{len(rs)}, {col}, {lcf:.2f}, {far:.1f}, {med}"


def table(rows: list[dict[str, str]], n: int, faults: list[str],
          pairs: tuple[tuple[str, str], ...] = PAIRS) -> str:
    by: dict[tuple[str, float, str], dict[int, dict[str, str]]] = defaultdict(dict)
    for r in rows:
        if r["status"] == "ok" and int(r["n"]) == n:
            by[(r["fault"], float(r["level"]), r["method"])][int(r["seed"])] = r
    methods = [m for p in pairs for m in p]
    out = ["| fault | level | seeds | " + " | ".join(f"`{m}`" for m in methods) + " |",
           "|---|---|---|" + "---|" * len(methods)]
    for f in faults:
        for lv in sorted({lv for (ff, lv, m) in by if ff == f}):
            seeds = set.intersection(*(set(by.get((f, lv, m), {})) for m in methods))
            if not seeds:
                continue
            cells = [_cell([by[(f, lv, m)][s] for s in sorted(seeds)]) for m in methods]
            out.append(f"| {f} | {lv:g} | {len(seeds)} | " + " | ".join(cells) + " |")
    return "\n".join(out) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--csv", type=Path, default=Path("docs/data/robustness/results.csv"))
    ap.add_argument("--n", type=int, default=20)
    ap.add_argument("--faults", nargs="+", choices=["none", *FAULTS],
                    default=["none", "latency", "flip_in_ring", "flip_theta_dot", "flip_all"])
    ap.add_argument("--pairs", type=_pair, nargs="+", default=list(PAIRS),
                    help="METHOD:METHOD pairs (default: the exit turn's two)")
    a = ap.parse_args(argv)
    if not a.csv.is_file():
        print(f"--csv: no such file {a.csv}", file=sys.stderr)
        return 2
    out = table(load_results(a.csv), a.n, a.faults, tuple(a.pairs))
    if out.count("\n") <= 2:
        print(f"no fault level at N = {a.n} where every method of {a.pairs} has a row",
              file=sys.stderr)
        return 1
    print("cells: successes / seeds, runs with a collision, mean largest-cluster fraction, "
          "mean final distance to O [m], median t90 [s]\n")
    print(out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
