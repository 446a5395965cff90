"""Log-log scaling plot: simulator steps/s and barrier calls/s against N, in one run.

Measures (and prints) everything it plots, in this run:

- the open-plane simulator (``SwarmSim``, Table I simulation gains, packed state of
  ``bench_sim.py``): the current defaults and the reference of ``bench_sim.py`` (a k-d tree
  per step and ``SwarmController.step``);
- the barrier certificate along the ``bench_barrier.py`` trajectory, warm: ``SparseBarrier()``
  (OSQP) and ``solver="components"``; rps v1's barrier (cvxopt, all pairs) if installed;

and draws the authors' MATLAB code as an external figure: 8.5 ms per agent-step measured under
Octave (not measured here), i.e. ``1 / (8.5e-3 N)`` steps/s.

Run: ``python bench/plot_scaling.py --out docs/img/scaling.png`` (a few minutes).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_barrier import GAMMA, VMAX, R, rps_make, time_calls, trajectory
from bench_sim import G, median_step_time, packed_state

from robotarium_agg.baselines.barrier import SparseBarrier
from robotarium_agg.sim.world import SwarmSim

MATLAB_S_PER_AGENT_STEP = 8.5e-3  # external figure (Octave), quoted, not measured here


def sim_rate(n: int, skin: float | None, budget: float) -> float:
    """Median steps/s over 5 chunks of the packed state: the defaults (neighbour list, fused
    law) with a skin, or ``skin=None`` the reference of ``bench_sim.py`` (a k-d tree per step
    and ``SwarmController.step``)."""
    sim = SwarmSim(G, packed_state(n, 0), dt=0.05, sensing_method="kdtree", neighbour_skin=skin,
                   fast=skin is not None)
    sim.step()
    t0 = time.perf_counter()
    sim.step()
    # at least two list-rebuild periods (~7 steps) per chunk
    steps = max(14, min(100, int(budget / max(time.perf_counter() - t0, 1e-6) / 5)))
    return 1.0 / median_step_time(sim, steps)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("docs/img/scaling.png"))
    ap.add_argument("--sim-sizes", type=int, nargs="+",
                    default=[100, 300, 1000, 3000, 10000, 30000, 100000])
    ap.add_argument("--ref-max", type=int, default=10000, help="largest N for the reference")
    ap.add_argument("--barrier-sizes", type=int, nargs="+", default=[10, 20, 50, 200, 800])
    ap.add_argument("--rps-max", type=int, default=50)
    args = ap.parse_args()
    print(f"# start: load average {os.getloadavg()} on {os.cpu_count()} cores")
    series: dict[str, tuple[list[int], list[float]]] = {}

    def add(name: str, n: int, rate: float) -> None:
        ns, rates = series.setdefault(name, ([], []))
        exp = ""
        if ns:  # cost exponent p of seconds per step ~ N^p since the previous size
            exp = f"  exponent {np.log(rates[-1] / rate) / np.log(n / ns[-1]):.2f}"
        ns.append(n)
        rates.append(rate)
        print(f"{name:40s} N={n:>6}  {rate:10.2f} /s{exp}", flush=True)

    for n in args.sim_sizes:
        add("simulator, neighbour list (steps/s)", n, sim_rate(n, 0.6, 1.0))
        if n <= args.ref_max:
            add("simulator, k-d tree per step (steps/s)", n, sim_rate(n, None, 1.0))
    make_rps = rps_make(tight=False)
    for n in args.barrier_sizes:
        xs, us = trajectory(n, 21)
        for label, solver in (("barrier, OSQP warm (calls/s)", "osqp"),
                              ("barrier, components warm (calls/s)", "components")):
            def make(solver: str = solver) -> SparseBarrier:
                return SparseBarrier(safety_radius=R, barrier_gain=GAMMA, v_max=VMAX,
                                     solver=solver)
            ms, _ = time_calls(make, xs, us, fresh=False)
            add(label, n, 1e3 / float(np.median(ms)))
        if make_rps is not None and n <= args.rps_max:
            ms, _ = time_calls(make_rps, xs, us, fresh=False)
            add("rps v1 barrier, cvxopt (calls/s)", n, 1e3 / float(np.median(ms)))
    print(f"# end: load average {os.getloadavg()}")

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 5.4))
    styles = {"simulator, neighbour list (steps/s)": ("C0", "o", "-"),
              "simulator, k-d tree per step (steps/s)": ("C0", "s", "--"),
              "barrier, OSQP warm (calls/s)": ("C1", "^", "-"),
              "barrier, components warm (calls/s)": ("C2", "v", "-"),
              "rps v1 barrier, cvxopt (calls/s)": ("C3", "D", "-")}
    for name, (ns, rates) in series.items():
        color, marker, ls = styles[name]
        ax.loglog(ns, rates, color=color, marker=marker, ls=ls, label=name)
    span = np.array([min(args.sim_sizes + args.barrier_sizes), max(args.sim_sizes)], dtype=float)
    ax.loglog(span, 1.0 / (MATLAB_S_PER_AGENT_STEP * span), color="0.4", ls=":",
              label="authors' MATLAB simulator, 8.5 ms per agent-step\n(external figure, Octave)")
    ax.set_xlabel("number of agents N")
    ax.set_ylabel("steps per second (simulator) / calls per second (barrier)")
    ax.set_title("Scaling on a shared 2-core machine (one run)")
    ax.grid(True, which="both", alpha=0.3)
    # outside the axes, below them: never over a curve
    ax.legend(fontsize=7.5, loc="upper center", bbox_to_anchor=(0.5, -0.13), ncols=2,
              borderaxespad=0.0)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(args.out, dpi=120, bbox_inches="tight")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
