"""The study's per-step pair measurement: PairMonitor against a k-d tree per step.

    python bench/bench_pair_monitor.py [--sizes 20 200 800] [--fault pose_position --level 0.5]

For each N it records the true positions of one robustness-study run (seed 0, the study's
``--full`` duration, method ``ours``; a pose-noise fault by default, the case where the study
measures the closest pair itself at every step), then times, over those same positions, what
the study did before (``comparison._pair_check``: a tree per step, and a second one for the
count at steps in contact) against :class:`~robotarium_agg.core.pair_monitor.PairMonitor`.
It prints the time per step of each, the ratio, and whether every step's closest pair and
contact count are identical (they must be, bit for bit).  The load average is printed at the
start and the end.  Numbers are printed, never asserted.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from robotarium_agg.core.gains import TABLE_I_SIMULATION
from robotarium_agg.core.pair_monitor import PairMonitor
from robotarium_agg.studies.comparison import _pair_check
from robotarium_agg.studies.robustness import RobustnessRun, simulate


def load() -> str:
    a = os.getloadavg()
    return f"load average {a[0]:.2f}, {a[1]:.2f}, {a[2]:.2f} on {os.cpu_count()} cores"


def tree(frames: list[np.ndarray], d_phi: float) -> list[tuple[float, int]]:
    """What the study did before: a tree per step, a second one at steps in contact."""
    out = []
    for xy in frames:
        mn, _ = _pair_check(xy, d_phi)
        out.append((mn, len(_pair_check(xy, d_phi)[1]) if mn < d_phi else 0))
    return out


def monitor(frames: list[np.ndarray], d_phi: float) -> list[tuple[float, int]]:
    m = PairMonitor(frames[0].shape[1], d_phi)
    return [m.check(xy) for xy in frames]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[20, 200, 800])
    ap.add_argument("--fault", default="pose_position")
    ap.add_argument("--level", type=float, default=0.5)
    ap.add_argument("--duration", type=float, default=150.0)
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args(argv)
    d_phi = TABLE_I_SIMULATION.d_phi
    print(f"# start: {load()}; fault {a.fault} {a.level}, seed 0, {a.duration:g} s, "
          f"{a.repeats} alternating repeats")
    print(f"{'N':>5} {'steps':>6} {'contact':>8} {'tree us/step':>13} {'monitor us/step':>16} "
          f"{'ratio':>6} {'identical':>9}")
    for n in a.sizes:
        frames: list[np.ndarray] = []
        simulate(RobustnessRun(a.fault, a.level, "ours", n, 0, a.duration),
                 on_step=lambda rec, out=frames: out.append(rec.poses[:2].copy()))

        best = {"tree": np.inf, "monitor": np.inf}
        results = {}
        for _ in range(a.repeats):
            for name, fn in (("tree", tree), ("monitor", monitor)):
                t0 = time.perf_counter()
                results[name] = fn(frames, d_phi)
                best[name] = min(best[name], time.perf_counter() - t0)
        same = results["tree"] == results["monitor"]
        contact = sum(c > 0 for _, c in results["tree"])
        us = {k: 1e6 * v / len(frames) for k, v in best.items()}
        print(f"{n:>5} {len(frames):>6} {contact:>8} {us['tree']:>13.1f} {us['monitor']:>16.1f} "
              f"{us['tree'] / us['monitor']:>5.1f}x {same!s:>9}", flush=True)
    print(f"# end: {load()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
