"""Benchmark: the barrier submission's own exact QP solver against rps v2's cvxopt barrier.

Runs in the testbed venv (Python 3.10, the testbed's pins, rps 2.1.0), with the submission file
alone (it is self-contained; the package need not be installed there)::

    .venv-testbed/bin/python bench/bench_submission_barrier.py [hardware/ring_barrier]
        [--steps 2727] [--check-every 10] [--random 0] [--json]

The states are the ring scenario's: rps v2's ``Robotarium`` (headless, no real-time wait, the
drive-in skipped) from the file's ``INITIAL_POSES``, driven by the file's own loop (straight-line
nominal, wheel saturation, ``DenseBarrier``, saturation) for ``--steps`` steps (default 2727,
the file's 90 s). At every step both solvers get the same ``(dxi, points)``: the file's
``DenseBarrier`` (warm-started along the trajectory, as in the file) and rps v2's
``create_si_barrier_certificate_with_boundary`` with the same radius, gain, magnitude limit and
arena, with the cvxopt options rps sets on import (reltol = feastol = 1e-2, 50 iterations), as a
user runs it; the order of the two calls alternates from step to step. Printed: per-step time
(median, p99, max, ms) of each and the ratio of medians, measured in the same run, and the load
average before and after. Both use OpenBLAS (numpy's, cvxopt's): on a loaded machine
``OPENBLAS_NUM_THREADS=1`` makes both faster (printed with the results).

Accuracy, on every ``--check-every``-th state after the timing (and on ``--random`` random
states: N in 2..20 robots at least 0.185 m apart in the arena, Gaussian nominal of 0.1 m/s):
``max |u_ours - u_rps|`` with rps re-run with cvxopt's tolerances tightened to 1e-10 (200
iterations), the same against rps at its own loose settings, and our largest KKT residual.
``--json`` prints one JSON object instead of the table (tests/test_submissions.py uses it).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import os
import platform
import sys
import time
import warnings
from pathlib import Path
from types import ModuleType

import numpy as np

TIGHT = {"abstol": 1e-10, "reltol": 1e-10, "feastol": 1e-10, "maxiters": 200}


def load_submission(path: Path) -> ModuleType:
    """The submission file as a module (``main()`` is not run)."""
    main = path / "experiment.py" if path.is_dir() else path
    spec = importlib.util.spec_from_file_location("submission", main)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def solvers(m: ModuleType):  # type: ignore[no-untyped-def]
    """The file's barrier and rps v2's, with the file's parameters (its setup lines)."""
    from rps.utilities.barrier_certificates import create_si_barrier_certificate_with_boundary

    v_max = m.GAINS["v_max"]
    limit = v_max / math.cos(math.pi / 8)
    ours = m.DenseBarrier(safety_radius=0.18, barrier_gain=150.0, magnitude_limit=limit,
                          boundary=(-1.6, 1.6, -1.0, 1.0))
    rps = create_si_barrier_certificate_with_boundary(
        safety_radius=0.18, barrier_gain=150.0, magnitude_limit=limit,
        boundary_points=np.array([-1.6, 1.6, -1.0, 1.0]))
    return ours, rps, limit


def trajectory(m: ModuleType, steps: int) -> dict:  # type: ignore[type-arg]
    """Drive the ring with the file's loop; time both solvers on every state."""
    import rps.robotarium as robotarium

    ours, rps, _ = solvers(m)
    r = robotarium.Robotarium(number_of_robots=m.N, show_figure=False, sim_in_real_time=False,
                              initial_conditions=m.INITIAL_POSES.copy(),
                              skip_initialization=True)
    d, v_max = 0.03, m.GAINS["v_max"]
    limits = (*m.WHEELS[:3], min(v_max, m.WHEELS[3]))
    t_ours, t_rps, states, kkt, fails = [], [], [], [], 0
    for k in range(steps):
        x = r.get_poses()
        points = m.projected_points(x, d)
        nominal = m.si_to_uni_velocities(
            m.straight_line_velocity(points, m.TARGET, v_max=v_max), x, d)
        wanted = np.stack(m.scale_to_wheels(nominal[0], nominal[1], *limits))
        dxi = m.uni_to_si_velocities(wanted, x, d)
        calls = [("ours", ours), ("rps", rps)]
        for name, fn in (calls if k % 2 == 0 else calls[::-1]):
            t0 = time.perf_counter()
            out = fn(dxi, points)
            (t_ours if name == "ours" else t_rps).append(time.perf_counter() - t0)
            if name == "ours":
                safe = out
        kkt.append(ours.kkt)
        fails += ours.failed
        states.append((dxi.copy(), points.copy()))
        uni = m.si_to_uni_velocities(safe, x, d)
        r.set_velocities(np.arange(m.N), np.stack(m.scale_to_wheels(uni[0], uni[1], *limits)))
        r.step()
    return {"t_ours": np.array(t_ours), "t_rps": np.array(t_rps), "states": states,
            "kkt": np.array(kkt), "failures": fails, "iterations_last": ours.iterations}


def random_states(count: int, seed: int = 0) -> list:  # type: ignore[type-arg]
    """``count`` random (dxi, points): 2..20 robots >= 0.185 m apart, nominal ~ N(0, 0.1)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        n = int(rng.integers(2, 21))
        x = np.zeros((2, 0))
        while x.shape[1] < n:
            p = rng.uniform([-1.5, -0.9], [1.5, 0.9])[:, None]
            if x.shape[1] == 0 or np.min(np.hypot(*(x - p))) > 0.185:
                x = np.hstack([x, p])
        out.append((0.1 * rng.normal(size=(2, n)), x))
    return out


def accuracy(m: ModuleType, states: list) -> dict:  # type: ignore[type-arg]
    """Largest difference to rps (tight and loose cvxopt) and our largest KKT residual [m/s]."""
    import cvxopt.solvers

    _, loose, limit = solvers(m)
    diff_tight = diff_loose = kkt = 0.0
    rps_failed = ours_failed = 0
    saved = dict(cvxopt.solvers.options)
    for dxi, points in states:
        ours = m.DenseBarrier(safety_radius=0.18, barrier_gain=150.0, magnitude_limit=limit,
                              boundary=(-1.6, 1.6, -1.0, 1.0))  # cold: a state on its own
        u = ours(dxi, points)
        ours_failed += ours.failed
        kkt = max(kkt, ours.kkt)
        diff_loose = max(diff_loose, float(np.max(np.abs(u - loose(dxi, points)))))
        cvxopt.solvers.options.update(TIGHT)
        try:
            with warnings.catch_warnings(record=True) as w:
                warnings.simplefilter("always")
                ref = loose(dxi, points)  # the same function, now with tight options
        finally:
            cvxopt.solvers.options.clear()
            cvxopt.solvers.options.update(saved)
        if w:  # rps reported a QP failure (zeros): not a reference
            rps_failed += 1
            continue
        diff_tight = max(diff_tight, float(np.max(np.abs(u - ref))))
    return {"states": len(states), "max_diff_tight": diff_tight, "max_diff_loose": diff_loose,
            "max_kkt": kkt, "rps_tight_failed": rps_failed, "ours_failed": ours_failed}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("submission", nargs="?", default="hardware/ring_barrier", type=Path)
    ap.add_argument("--steps", type=int, default=2727)
    ap.add_argument("--check-every", type=int, default=10)
    ap.add_argument("--random", type=int, default=0)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    load0 = os.getloadavg()
    m = load_submission(a.submission)
    tr = trajectory(m, a.steps)
    traj_acc = accuracy(m, tr["states"][::max(1, a.check_every)])
    rnd_acc = accuracy(m, random_states(a.random)) if a.random else None
    load1 = os.getloadavg()
    ms_o, ms_r = 1e3 * tr["t_ours"], 1e3 * tr["t_rps"]

    def stats(ms: np.ndarray) -> dict:  # type: ignore[type-arg]
        return {"median": float(np.median(ms)), "p99": float(np.percentile(ms, 99)),
                "max": float(ms.max())}

    res = {"n": int(m.N), "steps": a.steps, "ours_ms": stats(ms_o), "rps_ms": stats(ms_r),
           "median_ratio_rps_over_ours": float(np.median(ms_r) / np.median(ms_o)),
           "ours_failures": tr["failures"], "trajectory_max_kkt": float(np.max(tr["kkt"])),
           "trajectory_accuracy": traj_acc, "random_accuracy": rnd_acc,
           "load_before": [round(v, 2) for v in load0], "load_after": [round(v, 2) for v in load1],
           "python": platform.python_version(), "numpy": np.__version__,
           "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS", "unset")}
    if a.json:
        print(json.dumps(res))
        return 0
    print(f"python {res['python']}, numpy {res['numpy']}, {platform.machine()}, "
          f"{os.cpu_count()} cpus, OPENBLAS_NUM_THREADS {res['OPENBLAS_NUM_THREADS']}; load "
          f"average before {res['load_before']}")
    print(f"ring scenario, N = {res['n']}, {a.steps} steps (drive-in skipped), per step [ms]:")
    print(f"{'solver':42s} {'median':>8s} {'p99':>8s} {'max':>8s}")
    for label, s in (("ours: DenseBarrier (numpy, exact, warm)", res["ours_ms"]),
                     ("rps v2 si_with_boundary (cvxopt, 1e-2)", res["rps_ms"])):
        print(f"{label:42s} {s['median']:8.3f} {s['p99']:8.3f} {s['max']:8.3f}")
    print(f"ratio of medians rps / ours: {res['median_ratio_rps_over_ours']:.1f}; our QP "
          f"failures {res['ours_failures']}, largest KKT residual {res['trajectory_max_kkt']:.1e} m/s")
    for label, acc in (("trajectory states", traj_acc), ("random states", rnd_acc)):
        if acc:
            print(f"{label} ({acc['states']}): max |ours - rps tight 1e-10| "
                  f"{acc['max_diff_tight']:.2e} m/s, max |ours - rps as run| "
                  f"{acc['max_diff_loose']:.2e} m/s, our max KKT {acc['max_kkt']:.1e} m/s, "
                  f"rps tight failures {acc['rps_tight_failed']}")
    print(f"load average after {res['load_after']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
