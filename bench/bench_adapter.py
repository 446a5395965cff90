"""Per-iteration compute of the adapter at N robots: the fused step against the reference path.

    python bench/bench_adapter.py [--n 20] [--iters 3000] [--chunk 250] [--scenario ring]

Two :class:`AggregationAdapter` s on identical backends (an Euler update outside the timed
region): ``fast=True`` (the fused small-swarm step of ``robotarium_agg/core/fastpath.py`` and
the command pipeline's feasible-command shortcut) and ``fast=False`` (the reference path, the
method before it), advanced in lockstep in alternating chunks.  For each it reports, per
iteration, the median and the 99th percentile of

* ``decide``: sensing (walls and obstacles as virtual agents) + controller + command pipeline
  (wheel saturation), i.e. ``SignOnlyPolicy.decide``;
* ``step``: the whole ``AggregationAdapter.step()`` (also the pose copy and check, the
  check-distance monitor and the records);

as wall time and as the process's CPU time (``time.process_time_ns``: what preemption by other
jobs on a shared machine does not inflate), and checks that the two adapters send bit-identical
commands at every iteration.  In the same run it times the installed rps's barrier certificate
(cvxopt) at the same N on the fast run's states, the safety net a Robotarium script would pay,
and prints the ratios.  The load average is printed at the start and the end.  Measured numbers
are printed, never asserted.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from robotarium_agg.robotarium.adapter import AggregationAdapter
from robotarium_agg.robotarium.scenarios import make_scenario

BUDGET_MS = 33.0


class _Backend:
    time_step = 0.033

    def __init__(self, p: np.ndarray) -> None:
        self.p = p.copy()
        self.v = np.zeros((2, p.shape[1]))

    def get_poses(self) -> np.ndarray:
        return self.p.copy()

    def set_velocities(self, v: np.ndarray) -> None:
        self.v = v

    def step(self) -> None:
        """Nothing: the world moves in :meth:`advance`, outside the timed region."""

    def advance(self) -> None:
        dt = self.time_step
        self.p[0] += dt * self.v[0] * np.cos(self.p[2])
        self.p[1] += dt * self.v[0] * np.sin(self.p[2])
        self.p[2] += dt * self.v[1]


def _load() -> str:
    a, b, c = os.getloadavg()
    return f"load average {a:.2f}, {b:.2f}, {c:.2f} on {os.cpu_count()} cores"


def _cpu_name() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


class _Timed:
    """One adapter, its backend, and per-iteration wall and CPU times [s] of decide/step."""

    def __init__(self, sc: Any, p: np.ndarray, *, fast: bool) -> None:
        self.be = _Backend(p)
        self.ad = AggregationAdapter(self.be, sc.gains, p.shape[1], target=sc.target,
                                     obstacles=sc.obstacles, enter_ring=sc.enter_ring,
                                     fast=fast)
        self.decide_wall: list[float] = []
        self.decide_cpu: list[float] = []
        self.step_wall: list[float] = []
        self.step_cpu: list[float] = []
        self.sent: list[np.ndarray] = []
        self.poses: list[np.ndarray] = []
        inner = self.ad.policy.decide
        wall, cpu = time.perf_counter_ns, time.process_time_ns

        def decide(poses: np.ndarray, t: float) -> Any:
            w0, c0 = wall(), cpu()
            out = inner(poses, t)
            c1, w1 = cpu(), wall()
            self.decide_wall.append((w1 - w0) * 1e-9)
            self.decide_cpu.append((c1 - c0) * 1e-9)
            return out

        self.ad.policy.decide = decide  # type: ignore[method-assign]

    def run(self, iters: int, keep: bool) -> None:
        wall, cpu = time.perf_counter_ns, time.process_time_ns
        ad, be = self.ad, self.be
        for _ in range(iters):
            w0, c0 = wall(), cpu()
            rec = ad.step()
            c1, w1 = cpu(), wall()
            self.step_wall.append((w1 - w0) * 1e-9)
            self.step_cpu.append((c1 - c0) * 1e-9)
            if keep:
                self.sent.append(rec.sent)
                self.poses.append(rec.poses)
            be.advance()


def _stats(x: list[float], skip: int) -> tuple[float, float]:
    a = np.asarray(x[skip:]) * 1e3
    return float(np.median(a)), float(np.percentile(a, 99))


def _time_calls(calls: list[Callable[[], Any]]) -> tuple[list[float], list[float]]:
    wall, cpu = time.perf_counter_ns, time.process_time_ns
    w_out, c_out = [], []
    for call in calls:
        w0, c0 = wall(), cpu()
        call()
        c1, w1 = cpu(), wall()
        w_out.append((w1 - w0) * 1e-9)
        c_out.append((c1 - c0) * 1e-9)
    return w_out, c_out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=20)
    ap.add_argument("--iters", type=int, default=3000, help="timed iterations per method")
    ap.add_argument("--chunk", type=int, default=250, help="iterations per alternating chunk")
    ap.add_argument("--warmup", type=int, default=50)
    ap.add_argument("--scenario", default="ring")
    ap.add_argument("--rps-calls", type=int, default=300)
    a = ap.parse_args()
    print(f"# {_cpu_name()}, nproc={os.cpu_count()}, Python {platform.python_version()}, "
          f"numpy {np.__version__}")
    print(f"# start: {_load()}")
    sc = make_scenario(a.scenario)
    p = sc.initial_poses
    if a.n != sc.n:
        rng = np.random.default_rng(0)
        p = np.vstack([rng.uniform(-1.4, 1.4, a.n), rng.uniform(-0.8, 0.8, a.n),
                       rng.uniform(-np.pi, np.pi, a.n)])
    n = p.shape[1]
    ref, fast = _Timed(sc, p, fast=False), _Timed(sc, p, fast=True)
    for t in (ref, fast):
        t.run(a.warmup, keep=True)
    done = 0
    while done < a.iters:
        k = min(a.chunk, a.iters - done)
        for t in (ref, fast):
            t.run(k, keep=True)
        done += k
    identical = (len(ref.sent) == len(fast.sent)
                 and all(np.array_equal(x, y) for x, y in zip(ref.sent, fast.sent, strict=True))
                 and all(np.array_equal(x, y)
                         for x, y in zip(ref.poses, fast.poses, strict=True)))
    w = a.warmup
    print(f"\n# scenario={a.scenario} N={n}, {a.iters} timed iterations per method in chunks of "
          f"{a.chunk} (after {w} warm-up), ms per iteration")
    print(f"{'part':>8} {'method':>10} {'wall med':>9} {'wall p99':>9} {'cpu med':>9} "
          f"{'cpu p99':>9}")
    rows = {}
    for part in ("decide", "step"):
        for name, t in (("reference", ref), ("fast", fast)):
            wm, wp = _stats(getattr(t, f"{part}_wall"), w)
            cm, cp = _stats(getattr(t, f"{part}_cpu"), w)
            rows[part, name] = (wm, wp, cm, cp)
            print(f"{part:>8} {name:>10} {wm:9.4f} {wp:9.4f} {cm:9.4f} {cp:9.4f}")
    for part in ("decide", "step"):
        r, f = rows[part, "reference"], rows[part, "fast"]
        print(f"{part}: reference/fast = {r[0] / f[0]:.2f}x (wall median), "
              f"{r[2] / f[2]:.2f}x (cpu median)")
    print(f"bit-identical commands and poses at every iteration: {'yes' if identical else 'NO'}")
    print(f"fast step = {rows['step', 'fast'][0] / BUDGET_MS:.4f} x the {BUDGET_MS:.0f} ms budget "
          f"(wall median)")
    # --- rps's barrier certificate at the same N, on the fast run's states -------------------
    try:
        from robotarium_agg.robotarium.commands import BarrierSafetyNet
        net = BarrierSafetyNet()
    except ImportError as exc:  # no rps installed
        print(f"rps barrier: skipped ({exc})")
        print(f"# end: {_load()}")
        return
    from robotarium_agg.robotarium import rps_compat
    idx = np.linspace(w, len(fast.sent) - 1, a.rps_calls).astype(int)
    states = [(fast.sent[i], fast.poses[i]) for i in idx]
    u2s = net._uni_to_si
    calls = [(lambda u=u, x=x: net._barrier(u2s.dynamics(u, x), u2s.states(x)))
             for u, x in states]
    for c in calls[:5]:
        c()
    bw, bc = _time_calls(calls)
    bwm, bwp = _stats(bw, 0)
    bcm, bcp = _stats(bc, 0)
    info = rps_compat.detect()
    print(f"\n# rps {info.version} barrier certificate ({net.kind}, cvxopt), N={n}, "
          f"{len(calls)} calls on the fast run's states, ms per call")
    print(f"{'rps':>8} {'barrier':>10} {bwm:9.4f} {bwp:9.4f} {bcm:9.4f} {bcp:9.4f}")
    fw, fc = rows["decide", "fast"][0], rows["decide", "fast"][2]
    print(f"rps barrier / fast decide = {bwm / fw:.1f}x (wall median), {bcm / fc:.1f}x (cpu "
          f"median); rps barrier / reference decide = {bwm / rows['decide', 'reference'][0]:.1f}x")
    print(f"# end: {_load()}")


if __name__ == "__main__":
    main()
