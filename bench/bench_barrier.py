"""Benchmark: the sparse barrier certificate against the Robotarium simulator's barrier (rps v1).

Two QPs, labelled in every row:

- *same QP*: rps v1's own problem (``create_single_integrator_barrier_certificate``: every pair,
  no speed rows, ``u_nom`` pre-scaled to ``v_max``), which is ``SparseBarrier(speed_limit="none")``
  fed the same pre-scaled ``u_nom``;
- *default QP*: ``SparseBarrier()``'s own problem (octagon speed rows, only the pairs that can
  be active). A different problem from rps's: its ratio is not a like-for-like speed-up.

States: N agents on a jittered 0.3 m grid driving straight at the origin (0.2 m/s) under the
default barrier, Euler steps of 0.033 s (the Robotarium time step); ``--calls`` successive
states (default 40, the first call of each warm series left out). For every solver of ours:

- *warm*: one object re-solving along the states (pair set kept with its skin, warm start);
- *cold*: a fresh object per call (pair search, pattern, setup, solve).

rps is timed with the cvxopt options it sets on import (reltol = feastol = 1e-2, 50
iterations), as a user runs it, on the same states. ``max |u - u_rps|`` compares each of our
solvers on the same QP with rps re-run with cvxopt's tolerances tightened to 1e-10.

Each cell gives the median per call and, after ``/``, the interquartile range (ms) over the
calls (39 warm, 40 cold by default); ratios are of medians, measured in the same run.
``dense_active_set`` is the exact solver for swarms of this size (certified by its KKT residual);
``dense_active_set+numba`` is the same with ``backend="numba"`` (its iteration compiled,
:mod:`robotarium_agg.baselines.barrier.dense_kernel`; numba's compilation, or loading from its
cache, happens before any timing), shown when numba is installed.

A last table runs the dense mutual-approach scene
(:func:`~robotarium_agg.baselines.barrier.dense_partner_scene`, robots on a 0.2 m grid each
heading for a random partner) along a short trajectory of the exact ``interior_point`` solver,
with the screened qdldl interior point (``ldl_interior_point``, same QP, same states, its own
warm start) and the decentralized form beside it and, up to ``--reference-max`` agents, the methods of
before as references in the same run: ``active_set`` (OSQP fallback), ``components``
(projected Newton) and the previous decentralized solver (projected Newton on the split rows).

Run: ``python bench/bench_barrier.py`` (a few minutes here), ``--quick``, or
``--dense 1000 2000 5000 10000`` for the large dense scenes (the centralized solves take seconds
each there). The load average is printed before and after.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
import warnings
from collections.abc import Callable

import numpy as np

from robotarium_agg.baselines.barrier import SparseBarrier, dense_partner_scene, partner_velocity
from robotarium_agg.baselines.barrier.components import ComponentNewtonBackend
from robotarium_agg.core.errors import BarrierWarning
from robotarium_agg.core.nominal import straight_line_velocity

R, GAMMA, VMAX, DT = 0.17, 100.0, 0.2, 0.033
SOLVERS = ("osqp", "active_set", "components", "dense_active_set")

Fn = Callable[[np.ndarray, np.ndarray], np.ndarray]


def grid_scene(n: int, seed: int = 0, spacing: float = 0.3, jitter: float = 0.03) -> np.ndarray:
    """``n`` agents on a square grid of pitch ``spacing`` (m), jittered, centred on the origin."""
    rng = np.random.default_rng(seed)
    cols = int(np.ceil(np.sqrt(n)))
    idx = np.arange(n)
    x = np.vstack([(idx % cols) * spacing, (idx // cols) * spacing]).astype(float)
    x -= x.mean(axis=1, keepdims=True)
    return x + rng.uniform(-jitter, jitter, x.shape)


def prescale(u: np.ndarray) -> np.ndarray:
    """rps v1's threshold before its QP: columns longer than v_max scaled down to v_max."""
    norms = np.linalg.norm(u, axis=0)
    return u * np.minimum(1.0, VMAX / np.maximum(norms, 1e-300))


def trajectory(n: int, calls: int) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """States and (pre-scaled) nominal velocities along the default barrier's trajectory."""
    x = grid_scene(n)
    bar = SparseBarrier(safety_radius=R, barrier_gain=GAMMA, v_max=VMAX)
    xs, us = [], []
    for _ in range(calls):
        u_nom = prescale(straight_line_velocity(x, np.zeros(2), v_max=VMAX))
        xs.append(x.copy())
        us.append(u_nom)
        x = x + DT * bar(x, u_nom)
    return xs, us


def time_calls(make: Callable[[], Fn], xs: list[np.ndarray], us: list[np.ndarray], fresh: bool
               ) -> tuple[np.ndarray, list[np.ndarray]]:
    """Per-call ms of ``make()``'s function on the states (warm: the first call left out)."""
    f = make()
    ts, outs = [], []
    for x, u in zip(xs, us, strict=True):
        if fresh:
            f = make()
        u_in = u.copy()  # rps scales its input in place
        t0 = time.perf_counter()
        out = f(x, u_in)
        ts.append(time.perf_counter() - t0)
        outs.append(np.array(out))
    ms = 1e3 * np.array(ts)
    return (ms if fresh else ms[1:]), outs


def ours(solver: str, same_qp: bool) -> Callable[[], Fn]:
    speed = "none" if same_qp else "octagon"
    name, _, backend = solver.partition("+")

    def make() -> Fn:
        return SparseBarrier(safety_radius=R, barrier_gain=GAMMA, v_max=VMAX, solver=name,
                             speed_limit=speed, backend=backend or "numpy")

    return make


def rps_make(tight: bool) -> Callable[[], Fn] | None:
    try:
        import cvxopt.solvers
        from rps.utilities import barrier_certificates as bc
    except ImportError:
        return None
    f = bc.create_single_integrator_barrier_certificate(barrier_gain=GAMMA, safety_radius=R,
                                                        magnitude_limit=VMAX)
    tight_opts = {"abstol": 1e-10, "reltol": 1e-10, "feastol": 1e-10, "maxiters": 200}

    def call(x: np.ndarray, u: np.ndarray) -> np.ndarray:
        if not tight:
            return f(u, x)
        saved = dict(cvxopt.solvers.options)
        cvxopt.solvers.options.update(tight_opts)
        try:
            return f(u, x)
        finally:
            cvxopt.solvers.options.clear()
            cvxopt.solvers.options.update(saved)

    return lambda: call


def cell(ms: np.ndarray) -> str:
    q1, med, q3 = np.percentile(ms, [25, 50, 75])
    return f"{med:7.3f}/{q3 - q1:<6.3f}"


def load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.2f}, {five:.2f}, {fifteen:.2f} on {os.cpu_count()} cores"


def machine() -> str:
    model = "unknown CPU"
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    model = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    import osqp
    return (f"{model}, nproc={os.cpu_count()}, Python {platform.python_version()}, "
            f"numpy {np.__version__}, osqp {osqp.__version__}")


def rps_table(sizes: list[int], calls: int) -> None:
    make_rps, make_tight = rps_make(tight=False), rps_make(tight=True)
    if make_rps is None or make_tight is None:
        print("# rps (robotarium-python-simulator, v1 API) is not installed: no rps table")
        return
    print("\n# vs rps v1 (cvxopt, all pairs, its import-time tolerances 1e-2); ms per call as "
          "median/IQR over the calls")
    head = (f"{'N':>4} {'QP':>7} {'solver':>16} {'warm':>14} {'cold':>14} {'rps':>14} "
            f"{'rps/warm':>8} {'rps/cold':>8} {'max|u-u_rps|':>12}")
    print(head + "\n" + "-" * len(head))
    solvers = list(SOLVERS)
    try:
        from robotarium_agg.baselines.barrier.dense_kernel import kernels
        kernels()
        SparseBarrier(solver="dense_active_set", backend="numba")(grid_scene(4),
                                                                  np.zeros((2, 4)))
        solvers.append("dense_active_set+numba")
    except ImportError:
        print("# numba is not installed: no dense_active_set+numba rows")
    for n in sizes:
        xs, us = trajectory(n, calls)
        rps_ms, _ = time_calls(make_rps, xs, us, fresh=False)
        _, tight_out = time_calls(make_tight, xs, us, fresh=False)
        rps_med = float(np.median(rps_ms))
        for same_qp in (True, False):
            for solver in solvers:
                warm, outs = time_calls(ours(solver, same_qp), xs, us, fresh=False)
                cold, _ = time_calls(ours(solver, same_qp), xs, us, fresh=True)
                diff = "-"
                if same_qp:
                    diff = f"{max(float(np.max(np.abs(a - b))) for a, b in zip(outs, tight_out, strict=True)):.1e}"
                print(f"{n:>4} {'same' if same_qp else 'default':>7} {solver:>16} {cell(warm)} "
                      f"{cell(cold)} {cell(rps_ms)} {rps_med / np.median(warm):7.1f}x "
                      f"{rps_med / np.median(cold):7.1f}x {diff:>12}", flush=True)
    print("same = rps's QP (speed_limit='none', every pair); default = SparseBarrier() "
          "(octagon speed rows, sparse pairs: another problem); max|u-u_rps| against rps with "
          "cvxopt tolerances 1e-10, over all calls (m/s)")


def old_decentralized() -> SparseBarrier:
    """The previous decentralized solver (projected Newton on the split rows), kept as reference."""
    bar = SparseBarrier(solver="components")
    bar._backend = ComponentNewtonBackend(tol=bar.active_set_tol, max_iter=bar.newton_max_iter,
                                          split_pairs=True)
    return bar


def dense_table(sizes: list[int], steps: int, reference_max: int) -> None:
    print(f"\n# dense mutual-approach scene: 0.2 m grid, random partners, {steps} calls along "
          f"the interior_point solver's trajectory (first call cold); ms per call")
    head = (f"{'N':>6} {'solver':>19} {'first':>10} {'warm med':>10} {'warm IQR':>9} "
            f"{'iters':>6} {'KKT max':>8} {'viol max':>8} {'fallb':>5} {'max|u-u_ipm|':>12}")
    print(head + "\n" + "-" * len(head))
    for n in sizes:
        x, partner = dense_partner_scene(n, seed=0)
        noms = []
        makers: dict[str, Callable[[], SparseBarrier]] = {
            "interior_point": lambda: SparseBarrier(solver="interior_point"),
            "ldl_interior_point": lambda: SparseBarrier(solver="ldl_interior_point"),
            "decentralized": lambda: SparseBarrier(solver="decentralized")}
        if n <= reference_max:  # the methods of before, as references
            makers["active_set"] = lambda: SparseBarrier(solver="active_set")
            makers["components"] = lambda: SparseBarrier(solver="components")
            makers["decentralized (old)"] = old_decentralized
        bars = {s: mk() for s, mk in makers.items()}
        rec: dict[str, list[tuple[float, int, float, float, np.ndarray]]] = {s: [] for s in bars}
        for _ in range(steps):
            u_nom = partner_velocity(x, partner, VMAX)
            noms.append(u_nom)
            for s, bar in bars.items():
                t0 = time.perf_counter()
                u = bar(x, u_nom)
                t = time.perf_counter() - t0
                r = bar.last_result
                assert r is not None
                rec[s].append((1e3 * t, r.iterations, r.kkt_residual, r.max_violation, u))
            x = x + DT * rec["interior_point"][-1][4]
        ref = rec["interior_point"]
        for s, rows in rec.items():
            ms = np.array([r[0] for r in rows])
            kkt = max(r[2] for r in rows)
            diff = "-"
            if s != "interior_point":
                diff = f"{max(float(np.max(np.abs(a[4] - b[4]))) for a, b in zip(rows, ref, strict=True)):.1e}"
            if len(ms) > 1:
                q1, q3 = np.percentile(ms[1:], [25, 75])
                warm = f"{np.median(ms[1:]):10.1f} {q3 - q1:9.1f}"
            else:
                warm = f"{'-':>10} {'-':>9}"
            fb = bars[s].counters.solver_fallbacks + bars[s].counters.fallbacks
            print(f"{n:>6} {s:>19} {ms[0]:10.1f} {warm} {np.mean([r[1] for r in rows]):6.1f} "
                  f"{kkt:8.1e} {max(r[3] for r in rows):8.1e} {fb:5d} {diff:>12}", flush=True)
        gap = [float(np.sum((d[4] - u) ** 2) - np.sum((c[4] - u) ** 2))
               for d, c, u in zip(rec["decentralized"], ref, noms, strict=True)]
        print(f"{'':>6} decentralized: |u - u_nom|^2 above the centralized optimum by "
              f"{np.mean(gap):.3g} m^2/s^2 on average ({n} agents, "
              f"{np.mean(gap) / n:.2e} per agent)")
        i_med = np.median([r[0] for r in ref[1:]])
        l_med = np.median([r[0] for r in rec["ldl_interior_point"][1:]])
        line = f"interior_point / ldl_interior_point = {i_med / l_med:.2f}x"
        if "active_set" in rec:
            a_med = np.median([r[0] for r in rec["active_set"][1:]])
            line = (f"active_set / ldl_interior_point = {a_med / l_med:.2f}x, "
                    f"active_set / interior_point = {a_med / i_med:.2f}x, {line}, "
                    f"decentralized (old) / decentralized = "
                    f"{np.median([r[0] for r in rec['decentralized (old)'][1:]]) / np.median([r[0] for r in rec['decentralized'][1:]]):.2f}x")
        print(f"{'':>6} warm medians: {line}")
    print("KKT = natural residual max|min(lam, slack)| (m/s, NaN for active_set); viol = worst "
          "centralized row violation of the returned u (m/s; the decentralized rows are halves "
          "of them); fallb = OSQP fallbacks of active_set plus calls answered by the policy; "
          "max|u-u_ipm| against interior_point on the same states (the decentralized ones solve "
          "another QP)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="N = 10, 50; 31 calls; dense 1000")
    ap.add_argument("--calls", type=int, default=40)
    ap.add_argument("--dense", type=int, nargs="*", default=[1000, 2000])
    ap.add_argument("--dense-steps", type=int, default=4)
    ap.add_argument("--reference-max", type=int, default=2000,
                    help="largest dense N for the reference solvers (active_set, components, "
                    "the old decentralized)")
    args = ap.parse_args()
    warnings.simplefilter("ignore", BarrierWarning)
    sizes = [10, 50] if args.quick else [10, 20, 50]
    calls = 31 if args.quick else max(31, args.calls)
    dense = [1000] if args.quick else args.dense
    print(f"# {machine()}")
    print(f"# r={R} m, gamma={GAMMA}, v_max={VMAX} m/s, dt={DT} s; start: {load()}")
    t0 = time.perf_counter()
    rps_table(sizes, calls)
    if dense:
        dense_table(dense, args.dense_steps, args.reference_max)
    print(f"# total {time.perf_counter() - t0:.0f} s; end: {load()}")


if __name__ == "__main__":
    main()
