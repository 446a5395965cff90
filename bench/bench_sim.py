"""Benchmark of the open-plane swarm simulator: neighbour list against a k-d tree per step.

A script, not a test (tests never assert on wall time).  In one run, for each swarm size N it

1. builds two states with the Table I simulation gains:

   * ``spawn``: N agents in an upper half-annulus at about 12.6 m^2 per agent, every pair at least
     d_c = 2.5 m apart (the density of the 800-agent Fig. 4 spawn: 60-100 m), random headings;
   * ``packed``: N agents in a disc around O at about 5.5 m^2 per agent, pairs at least 1.8 m apart
     (the density of the Fig. 4 aggregate at t = 225 s, where the median nearest-neighbour
     distance is about 2.2 m and agents see ~3 neighbours within d_c);

2. advances two ``SwarmSim`` from that state in lockstep, in alternating chunks of steps: the
   *reference* (``neighbour_skin=None, fast=False``: a k-d tree built and queried every step
   and ``SwarmController.step``, the method before the neighbour list) and the *current*
   default (a neighbour list with a skin, reused across steps, built by a cell list; the signs
   through cross products, the bearing, theta and R of the record computed on first read; the
   fused law).  Both see the same machine load; the ratio is of their median chunk times
   (the identity check below reads every field, outside the timed chunks);

3. checks that both give bit-identical poses, commands, modes, nearest neighbours, bearings and
   minimum pair distances at every step.

A second table times the current method alone up to 100,000 agents and fits the cost exponent
(seconds per step ~ N^p) between successive sizes.  ``--pairs`` adds the all-pairs numpy method
(O(N^2), N <= 2000).  The machine load (``os.getloadavg``) is printed before and after.  Run::

    python bench/bench_sim.py                    # N = 50 ... 10000, then the scaling table
    python bench/bench_sim.py --sizes 800 --no-scaling
    python bench/bench_sim.py --scaling-only     # only the scaling table
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import time

import numpy as np

from robotarium_agg.core.gains import TABLE_I_SIMULATION
from robotarium_agg.sim.world import StepRecord, SwarmSim, spawn_annulus

G = TABLE_I_SIMULATION


def spawn_state(n: int, seed: int) -> np.ndarray:
    """Half-annulus spawn at the Fig. 4 density (12.57 m^2 per agent, spacing >= d_c)."""
    r_in = 60.0 * math.sqrt(n / 800) if n >= 800 else 20.0
    r_out = math.sqrt(r_in**2 + 2 * n * 12.57 / math.pi)
    return spawn_annulus(n, r_in, r_out, np.random.default_rng(seed), min_spacing=G.d_c,
                         sector=(0.0, math.pi))


def packed_state(n: int, seed: int) -> np.ndarray:
    """Disc around O at the Fig. 4 aggregate density (5.5 m^2 per agent, spacing >= 1.8 m)."""
    r_out = math.sqrt(n * 5.5 / math.pi)
    # 100,000 agents at this density need more rejection-sampling rounds than the default
    return spawn_annulus(n, 0.0, r_out, np.random.default_rng(seed), min_spacing=1.8,
                         max_tries=2000)


def lockstep(poses: np.ndarray, chunks: int, chunk: int, warmup: int = 3
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool, int]:
    """Per-chunk seconds per step of the reference and the current method, the current
    method's seconds per step to read its records' lazy fields (bearing, theta, R), and
    identity."""
    ref = SwarmSim(G, poses, dt=0.05, sensing_method="kdtree", neighbour_skin=None, fast=False)
    cur = SwarmSim(G, poses, dt=0.05, sensing_method="kdtree")
    for _ in range(warmup):
        ref.step()
        cur.step()
    t_ref, t_cur, t_read, ok = [], [], [], True
    for _ in range(chunks):
        t0 = time.perf_counter()
        out_ref = [ref.step() for _ in range(chunk)]
        t1 = time.perf_counter()
        out_cur = [cur.step() for _ in range(chunk)]
        t2 = time.perf_counter()
        for r in out_cur:  # what a run that logs every step also pays for the lazy fields
            r.detail.bearing, r.detail.theta, r.detail.R  # noqa: B018
        t3 = time.perf_counter()
        t_ref.append((t1 - t0) / chunk)
        t_cur.append((t2 - t1) / chunk)
        t_read.append((t3 - t2) / chunk)
        ok &= all(same(a, b) for a, b in zip(out_ref, out_cur, strict=True))
    assert cur.policy.neighbours is not None
    return (np.array(t_ref), np.array(t_cur), np.array(t_read), ok,
            cur.policy.neighbours.builds)


def same(a: StepRecord, b: StepRecord) -> bool:
    """Bit-identical step records (poses, commands, modes, neighbours, bearings, min pair)."""
    return (np.array_equal(a.poses, b.poses) and np.array_equal(a.commands, b.commands)
            and np.array_equal(a.mode, b.mode) and a.min_pair == b.min_pair
            and np.array_equal(a.detail.nearest, b.detail.nearest)
            and np.array_equal(a.detail.bearing, b.detail.bearing, equal_nan=True)
            and np.array_equal(a.detail.distance, b.detail.distance, equal_nan=True))


def median_step_time(sim: SwarmSim, steps: int, chunks: int = 5) -> float:
    """Median over ``chunks`` chunks of ``steps`` steps of the wall time per step [s]."""
    ts = []
    for _ in range(chunks):
        t0 = time.perf_counter()
        for _ in range(steps):
            sim.step()
        ts.append((time.perf_counter() - t0) / steps)
    return float(np.median(ts))


def time_pairs(poses: np.ndarray, steps: int) -> float:
    sim = SwarmSim(G, poses, dt=0.05, sensing_method="pairs")
    sim.step()
    t0 = time.perf_counter()
    for _ in range(steps):
        sim.step()
    return (time.perf_counter() - t0) / steps


def load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.2f}, {five:.2f}, {fifteen:.2f} on {os.cpu_count()} cores"


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[50, 200, 800, 2000, 10000])
    ap.add_argument("--scaling", type=int, nargs="+",
                    default=[1000, 3000, 10000, 30000, 100000])
    ap.add_argument("--no-scaling", action="store_true")
    ap.add_argument("--scaling-only", action="store_true", help="skip the lockstep table")
    ap.add_argument("--pairs", action="store_true", help="also time the all-pairs method")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--chunks", type=int, default=9, help="alternating chunks per state")
    args = ap.parse_args(argv)

    print(f"machine: nproc={os.cpu_count()}, CPU: {cpu_model()}, python {platform.python_version()}"
          f", numpy {np.__version__}")
    import scipy
    print(f"scipy {scipy.__version__}; dt = 0.05 s; Table I simulation gains; seed {args.seed}")
    print(f"# start: {load()}\n")
    header = (f"{'N':>6} {'state':>7} {'ref steps/s':>12} {'now steps/s':>12} {'ratio':>7} "
              f"{'spread now':>14} {'now+read':>9} {'steps':>6} {'builds':>6} {'identical':>9}"
              + (f" {'pairs steps/s':>14}" if args.pairs else ""))
    print(header)
    print("-" * len(header))
    all_ok = True
    for n in [] if args.scaling_only else args.sizes:
        for name, make in (("spawn", spawn_state), ("packed", packed_state)):
            poses = make(n, args.seed)
            chunk = 20 if n <= 2000 else 6
            t_ref, t_cur, t_read, ok, builds = lockstep(poses, args.chunks, chunk)
            all_ok &= ok
            m_ref, m_cur = float(np.median(t_ref)), float(np.median(t_cur))
            m_read = float(np.median(t_cur + t_read))
            lo, hi = 1 / np.percentile(t_cur, 75), 1 / np.percentile(t_cur, 25)
            line = (f"{n:>6} {name:>7} {1 / m_ref:>12.1f} {1 / m_cur:>12.1f} "
                    f"{m_ref / m_cur:>6.2f}x {lo:>6.0f}-{hi:<7.0f} {m_ref / m_read:>8.2f}x "
                    f"{args.chunks * chunk:>6} {builds:>6} {'yes' if ok else 'NO':>9}")
            if args.pairs and n <= 2000:
                line += f" {1 / time_pairs(poses, 4 if n > 800 else 10):>14.2f}"
            print(line, flush=True)
    print("\nref = a k-d tree per step and SwarmController.step (neighbour_skin=None, fast=False); "
          "now = the defaults (neighbour list, lazy record fields, fused law); "
          "steps/s from the median chunk; ratio = ref/now seconds per step, same run; spread = "
          "now's interquartile range over chunks; now+read = the ratio when every record's "
          "bearing, theta and R are also read (a run logging every step); identical = "
          "bit-identical step records at every step")
    if not args.no_scaling:
        print(f"\n# scaling of the current method, packed and spawn ({load()})")
        print(f"{'N':>7} {'spawn steps/s':>14} {'exp':>5} {'packed steps/s':>15} {'exp':>5}")
        prev: dict[str, tuple[int, float]] = {}
        for n in args.scaling:
            cells = []
            for name, make in (("spawn", spawn_state), ("packed", packed_state)):
                sim = SwarmSim(G, make(n, args.seed), dt=0.05, sensing_method="kdtree")
                sim.step()
                # at least two list-rebuild periods (~7 steps each) per chunk, so that every
                # chunk pays its share of rebuilds
                t = median_step_time(sim, max(14, min(100, 400_000 // n)))
                exp = "-"
                if name in prev:
                    n0, t0_ = prev[name]
                    exp = f"{math.log(t / t0_) / math.log(n / n0):.2f}"
                prev[name] = (n, t)
                cells.append(f"{1 / t:>14.1f} {exp:>5}" if name == "spawn"
                             else f"{1 / t:>15.1f} {exp:>5}")
            print(f"{n:>7} " + " ".join(cells), flush=True)
        print("exp = log(t_N / t_prev) / log(N / N_prev), seconds per step (median of 5 chunks of >= 14 steps)")
    print(f"\n# end: {load()}")
    return 0 if all_ok else 1


if __name__ == "__main__":
    sys.exit(main())
