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

   With numba installed, the numba back end (``backend="numba"``, ``robotarium_agg.sim.numba_path``)
   runs as a third method in the same alternation; its kernels are compiled (or loaded from
   numba's cache) before any timing, and that time is printed;

3. checks that every method gives bit-identical poses, commands, modes, signs, nearest
   neighbours, bearings, distances, theta, R and minimum pair distances at every step.

A second table times each back end alone up to 100,000 agents and fits the cost exponent
(seconds per step ~ N^p) between successive sizes, from wall time and from process CPU time
(the latter less sensitive to other jobs on a shared machine).  ``--pairs`` adds the all-pairs numpy method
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


def lockstep(poses: np.ndarray, chunks: int, chunk: int, warmup: int = 3,
             numba: bool = False) -> dict[str, object]:
    """Per-chunk wall and CPU seconds per step of the reference, the current numpy method
    and (``numba``) the numba back end, the current method's seconds per step to read its
    records' lazy fields (bearing, theta, R), and identity with the reference."""
    sims = {"ref": SwarmSim(G, poses, dt=0.05, sensing_method="kdtree", neighbour_skin=None,
                            fast=False),
            "now": SwarmSim(G, poses, dt=0.05, sensing_method="kdtree")}
    if numba:
        sims["numba"] = SwarmSim(G, poses, dt=0.05, sensing_method="kdtree", backend="numba")
    for _ in range(warmup):
        for sim in sims.values():
            sim.step()
    wall: dict[str, list[float]] = {k: [] for k in sims}
    cpu: dict[str, list[float]] = {k: [] for k in sims}
    t_read, ok = [], {k: True for k in sims if k != "ref"}
    for _ in range(chunks):
        out = {}
        for name, sim in sims.items():
            t0, c0 = time.perf_counter(), time.process_time()
            out[name] = [sim.step() for _ in range(chunk)]
            wall[name].append((time.perf_counter() - t0) / chunk)
            cpu[name].append((time.process_time() - c0) / chunk)
        t2 = time.perf_counter()
        for r in out["now"]:  # what a run that logs every step also pays for the lazy fields
            r.detail.bearing, r.detail.theta, r.detail.R  # noqa: B018
        t_read.append((time.perf_counter() - t2) / chunk)
        for name in ok:
            ok[name] &= all(same(a, b, lazy=True)
                            for a, b in zip(out["ref"], out[name], strict=True))
    nb = sims["now"].policy.neighbours
    assert nb is not None
    return {"wall": {k: np.array(v) for k, v in wall.items()},
            "cpu": {k: np.array(v) for k, v in cpu.items()},
            "read": np.array(t_read), "ok": ok, "builds": nb.builds}


def same(a: StepRecord, b: StepRecord, lazy: bool = False) -> bool:
    """Bit-identical step records (poses, commands, modes, the four signs, neighbours,
    bearings, distances, min pair; ``lazy``: theta and R too)."""
    ma, mb = a.detail.measurements, b.detail.measurements
    return (np.array_equal(a.poses, b.poses) and np.array_equal(a.commands, b.commands)
            and np.array_equal(a.mode, b.mode) and a.min_pair == b.min_pair
            and all(np.array_equal(getattr(ma, f), getattr(mb, f))
                    for f in ("sgn_theta_dot", "in_fov", "sgn_delta", "inside_target"))
            and np.array_equal(a.detail.nearest, b.detail.nearest)
            and np.array_equal(a.detail.bearing, b.detail.bearing, equal_nan=True)
            and np.array_equal(a.detail.distance, b.detail.distance, equal_nan=True)
            and (not lazy or (np.array_equal(a.detail.theta, b.detail.theta)
                              and np.array_equal(a.detail.R, b.detail.R))))


def median_step_time(sim: SwarmSim, steps: int, chunks: int = 5) -> tuple[float, float]:
    """Median over ``chunks`` chunks of ``steps`` steps of the wall and the CPU time per
    step [s]."""
    ts, cs = [], []
    for _ in range(chunks):
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(steps):
            sim.step()
        ts.append((time.perf_counter() - t0) / steps)
        cs.append((time.process_time() - c0) / steps)
    return float(np.median(ts)), float(np.median(cs))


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


def numba_warm_up() -> tuple[bool, str]:
    """Whether the numba back end is available, and its compile (or cache load) time."""
    try:
        from robotarium_agg.sim import numba_path
        numba_path.require_numba()
    except ImportError as exc:
        return False, f"numba back end: not available ({exc})"
    import numba
    t = numba_path.warm_up()
    agree = numba_path.libm_agrees()
    return True, (f"numba {numba.__version__}: kernels compiled or loaded from numba's cache in "
                  f"{t:.2f} s before any timing (excluded from steps/s; the first run after a "
                  f"change compiles, later runs load); numba's sin/cos/exp bit-identical to "
                  f"numpy's here: {'yes' if agree else 'NO'}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[50, 200, 800, 2000, 10000])
    ap.add_argument("--scaling", type=int, nargs="+",
                    default=[1000, 3000, 10000, 30000, 100000])
    ap.add_argument("--no-scaling", action="store_true")
    ap.add_argument("--scaling-only", action="store_true", help="skip the lockstep table")
    ap.add_argument("--pairs", action="store_true", help="also time the all-pairs method")
    ap.add_argument("--no-numba", action="store_true", help="skip the numba back end")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--chunks", type=int, default=9, help="alternating chunks per state")
    args = ap.parse_args(argv)

    print(f"machine: nproc={os.cpu_count()}, CPU: {cpu_model()}, python {platform.python_version()}"
          f", numpy {np.__version__}")
    import scipy
    print(f"scipy {scipy.__version__}; dt = 0.05 s; Table I simulation gains; seed {args.seed}")
    use_numba, msg = (False, "numba back end: skipped (--no-numba)") if args.no_numba \
        else numba_warm_up()
    print(msg)
    print(f"# start: {load()}\n")
    nb_cols = (f" {'numba st/s':>11} {'ratio':>7} {'cpu ratio':>9} {'spread numba':>14}"
               if use_numba else "")
    header = (f"{'N':>6} {'state':>7} {'ref steps/s':>12} {'now steps/s':>12} {'ratio':>7} "
              f"{'cpu ratio':>9} {'spread now':>14} {'now+read':>9}" + nb_cols +
              f" {'steps':>6} {'builds':>6} {'identical':>9}"
              + (f" {'pairs steps/s':>14}" if args.pairs else ""))
    if not args.scaling_only:
        print(header)
        print("-" * len(header))
    all_ok = True
    for n in [] if args.scaling_only else args.sizes:
        for name, make in (("spawn", spawn_state), ("packed", packed_state)):
            poses = make(n, args.seed)
            chunk = 20 if n <= 2000 else 6
            res = lockstep(poses, args.chunks, chunk, numba=use_numba)
            wall, cpu, ok = res["wall"], res["cpu"], res["ok"]
            assert isinstance(wall, dict) and isinstance(cpu, dict) and isinstance(ok, dict)
            all_ok &= all(ok.values())
            m = {k: float(np.median(v)) for k, v in wall.items()}
            c = {k: float(np.median(v)) for k, v in cpu.items()}
            m_read = float(np.median(wall["now"] + res["read"]))

            def spread(t: np.ndarray) -> str:
                return f"{1 / np.percentile(t, 75):>6.0f}-{1 / np.percentile(t, 25):<7.0f}"

            line = (f"{n:>6} {name:>7} {1 / m['ref']:>12.1f} {1 / m['now']:>12.1f} "
                    f"{m['ref'] / m['now']:>6.2f}x {c['ref'] / c['now']:>8.2f}x "
                    f"{spread(wall['now'])} {m['ref'] / m_read:>8.2f}x")
            if use_numba:
                line += (f" {1 / m['numba']:>11.1f} {m['ref'] / m['numba']:>6.2f}x "
                         f"{c['ref'] / c['numba']:>8.2f}x {spread(wall['numba'])}")
            ident = "/".join("yes" if v else "NO" for k, v in ok.items())
            line += f" {args.chunks * chunk:>6} {res['builds']:>6} {ident:>9}"
            if args.pairs and n <= 2000:
                line += f" {1 / time_pairs(poses, 4 if n > 800 else 10):>14.2f}"
            print(line, flush=True)
    if not args.scaling_only:
        print("\nref = a k-d tree per step and SwarmController.step (neighbour_skin=None, fast=False); "
              "now = the defaults (backend='numpy': neighbour list, lazy record fields, fused law); "
              "numba = backend='numba'; steps/s from the median chunk (wall); ratio = ref/method "
              "seconds per step, same run, wall; cpu ratio = the same from process CPU time; spread "
              "= the method's interquartile range over chunks; now+read = the ratio when every "
              "record's bearing, theta and R are also read (a run logging every step); identical = "
              "bit-identical step records at every step (now/numba), theta and R included")
    if not args.no_scaling:
        backends = ["numpy", "numba"] if use_numba else ["numpy"]
        for backend in backends:
            print(f"\n# scaling, backend={backend}, packed and spawn ({load()})")
            print(f"{'N':>7} {'spawn steps/s':>14} {'exp':>5} {'cpu exp':>7} "
                  f"{'packed steps/s':>15} {'exp':>5} {'cpu exp':>7}")
            prev: dict[str, tuple[int, float, float]] = {}
            series: dict[str, list[tuple[int, float]]] = {"spawn": [], "packed": []}
            for n in args.scaling:
                cells = []
                for name, make in (("spawn", spawn_state), ("packed", packed_state)):
                    sim = SwarmSim(G, make(n, args.seed), dt=0.05, sensing_method="kdtree",
                                   backend=backend)
                    sim.step()
                    # at least two list-rebuild periods (~7 steps each) per chunk, so that
                    # every chunk pays its share of rebuilds
                    t, tc = median_step_time(sim, max(14, min(100, 400_000 // n)))
                    exp = cexp = "-"
                    if name in prev:
                        n0, t0_, c0_ = prev[name]
                        exp = f"{math.log(t / t0_) / math.log(n / n0):.2f}"
                        cexp = f"{math.log(tc / c0_) / math.log(n / n0):.2f}"
                    prev[name] = (n, t, tc)
                    series[name].append((n, t))
                    width = 14 if name == "spawn" else 15
                    cells.append(f"{1 / t:>{width}.1f} {exp:>5} {cexp:>7}")
                print(f"{n:>7} " + " ".join(cells), flush=True)
            if len(args.scaling) > 2:
                fits = []
                for name, pts in series.items():
                    lx = np.log([q[0] for q in pts])
                    ly = np.log([q[1] for q in pts])
                    fits.append(f"{name} {np.polyfit(lx, ly, 1)[0]:.2f}")
                print(f"least-squares exponent over N = {args.scaling[0]}..{args.scaling[-1]} "
                      f"(wall): " + ", ".join(fits))
        print("exp = log(t_N / t_prev) / log(N / N_prev), seconds per step (median of 5 chunks "
              "of >= 14 steps), wall; cpu exp = the same from process CPU time")
    print(f"\n# end: {load()}")
    return 0 if all_ok else 1


if __name__ == "__main__":
    sys.exit(main())
