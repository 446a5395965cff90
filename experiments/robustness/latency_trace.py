"""Trace one open-plane robustness run: which agents leave, and how they steer while they do.

    python experiments/robustness/latency_trace.py --method ours --latency 1 --seed 0
    python experiments/robustness/latency_trace.py --method ours --latency 1 2 3 4 --seeds 6

The study's run (``robotarium_agg.studies.robustness.simulate``, N = 20, 150 s, dt = 0.05 s)
with its ``on_step`` hook. For every run it prints the study's verdict (success, collisions,
largest-cluster fraction) and, for each agent that ends more than ``--far`` metres from the
target, its distance at 50 s (or at the end of a shorter run) and at the end and, over the last
20 s, how often its turn rate changes sign from one step to the next (1.0: every step, a period-2
zigzag; a step with u = 0 does not count), its mean |u| and its mean speed. docs/robustness.md section 3 ("Latency of one step...") reads these lines.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from robotarium_agg.core.runner import RunnerRecord
from robotarium_agg.studies.robustness import METHODS, RobustnessRun, simulate


def trace(method: str, latency: int, seed: int, far: float, n: int = 20,
          duration: float = 150.0) -> str:
    poses: list[np.ndarray] = []
    sent: list[np.ndarray] = []

    def keep(rec: RunnerRecord) -> None:
        poses.append(np.array(rec.poses[:2]))
        sent.append(np.array(rec.sent))

    fault = "latency" if latency else "none"
    run = RobustnessRun(fault, float(latency), method, n, seed, duration)
    m = simulate(run, on_step=keep)
    p, u = np.array(poses), np.array(sent)            # (steps, 2, N), (steps, 2, N)
    d = np.hypot(p[:, 0], p[:, 1])                     # distance to the target (0, 0) [m]
    mid = min(round(50.0 / run.dt), len(d) - 1)        # the step at 50 s (or the last one)
    last = slice(max(0, len(d) - round(20.0 / run.dt)), len(d))
    lines = [f"{method} latency {latency} seed {seed}: success {m['success']}, "
             f"collisions {m['collisions']}, largest cluster {m['largest_cluster_fraction']:.2f}"]
    for i in np.flatnonzero(d[-1] > far):
        w = u[last, 1, i]
        s = np.sign(w)
        # a change between the two signs (a step with u = 0 is not counted as one)
        flips = float(np.mean((s[1:] * s[:-1]) < 0))
        lines.append(f"  agent {i}: {d[mid, i]:.1f} m at {mid * run.dt:.0f} s, "
                     f"{d[-1, i]:.1f} m at the end; last 20 s: sign changes of u per step "
                     f"{flips:.2f}, mean |u| {np.abs(w).mean():.2f} rad/s, mean v "
                     f"{u[last, 0, i].mean():.2f} m/s")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--method", choices=list(METHODS), default="ours")
    ap.add_argument("--latency", type=int, nargs="+", default=[1],
                    help="delays in control steps (0: no fault)")
    ap.add_argument("--seed", type=int, default=None, help="one seed (default: --seeds)")
    ap.add_argument("--seeds", type=int, default=1, help="seeds 0..K-1")
    ap.add_argument("--far", type=float, default=10.0,
                    help="report agents ending farther than this from the target [m]")
    a = ap.parse_args(argv)
    seeds = [a.seed] if a.seed is not None else list(range(a.seeds))
    for k in a.latency:
        for s in seeds:
            print(trace(a.method, k, s, a.far), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
