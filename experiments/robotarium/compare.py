"""The paper's controller and the barrier baseline side by side in the installed rps simulator.

    python experiments/robotarium/compare.py ring [--out runs/compare_ring] [--seed 0]
        [--duration S] [--skip-init]

Runs :func:`robotarium_agg.robotarium.experiment.run_experiment` twice from the SAME scenario object (the
same initial poses, target, ring and v2 drive-in seed): ``method="paper"`` (the sign-only
controller) and ``method="barrier"`` (straight-line nominal at the same ``v_max`` under the
testbed's barrier certificate, :mod:`robotarium_agg.robotarium.barrier_method`). Writes into ``--out``:

* ``paper/`` and ``barrier/`` -- each run's log, ``metrics.json``, ``verifier_report.json``, plots;
* ``comparison.json`` -- per method: mean distance to the target over time, the time until 50 %
  and 90 % of the robots are inside ``R_th``, the verifier counts (collisions and boundary exits
  by the v2 rule, actuator warnings), the steps in which any command hit the wheel limits, the
  smallest distance between the v2 check points (0.025 m ahead); and whether both runs started
  from identical poses;
* ``comparison.png`` -- mean distance to the target and fraction inside ``R_th`` over time.

Units: m, s.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

METHODS = ("paper", "barrier")
THRESHOLDS = (0.5, 0.9)  # fractions of robots inside R_th


def _time_to(t: np.ndarray, frac: np.ndarray, level: float) -> float | None:
    """First time [s] at which ``frac >= level``, or None if never."""
    hit = np.flatnonzero(frac >= level - 1e-12)
    return float(t[hit[0]]) if hit.size else None


def method_summary(out: Path, metrics: dict[str, Any], *, target: tuple[float, float],
                   R_th: float) -> dict[str, Any]:
    """The side-by-side numbers of one run, from its log and metrics."""
    from robotarium_agg.io.runlog import load_log

    log = load_log(out / "log")
    t = np.asarray(log["t"], dtype=float)
    p = np.asarray(log["poses"], dtype=float)
    d = np.hypot(p[:, 0] - target[0], p[:, 1] - target[1])
    inside = (d <= R_th).mean(axis=1)
    if "wheel_limited" in log:  # barrier: either saturation (before / after the barrier)
        wheel_steps = int(np.count_nonzero(np.asarray(log["wheel_limited"])))
    else:  # paper: the one saturation of the controller's command
        wheel_steps = int(metrics["saturation_steps"])
    vc = metrics["verifier_counts"]
    return {
        "time_to_inside": {f"{round(100 * q)}%": _time_to(t, inside, q) for q in THRESHOLDS},
        "inside_fraction_final": float(inside[-1]),
        "inside_count_final": round(float(inside[-1]) * p.shape[2]),
        "mean_distance_initial": float(d[0].mean()),
        "mean_distance_final": float(d[-1].mean()),
        "collisions_v2": int(vc["collisions"]),
        "boundary_exits_v2": int(vc["boundary_exits"]),
        "actuator_warnings": int(vc["actuator_warnings"]),
        "wheel_limit_steps": wheel_steps,
        "steps": len(t),
        "min_check_distance_v2": float(metrics["min_check_distance"]),
        "min_centre_distance": float(metrics["min_centre_distance"]),
        "simulator_verdict": metrics["simulator_report"]["verdict"],
        "drive_in_iterations": int(metrics["drive_in_iterations"]),
        "duration_seconds": float(metrics["duration_seconds"]),
        "barrier_stats": metrics.get("barrier_stats"),
        "series": {"t": t.round(3).tolist(), "mean_distance": d.mean(axis=1).round(4).tolist(),
                   "inside_fraction": inside.round(4).tolist()},
        "_initial_poses": p[0],
    }


def compare(scenario: Any, out_dir: str | os.PathLike[str], *, duration: float | None = None,
            skip_init: bool = False, plots: bool = True, verbose: bool = False
            ) -> dict[str, Any]:
    """Run both methods from the same scenario and write ``comparison.json`` (+ the figure).

    Parameters
    ----------
    scenario : robotarium_agg.robotarium.scenarios.Scenario
        Used unchanged by both runs.
    out_dir : path
    duration : float, optional
        Controller seconds; default the scenario's.
    skip_init : bool
        Skip rps v2's drive-in (v1 has none).
    plots : bool
        Write each run's plots and ``comparison.png``.
    verbose : bool

    Returns
    -------
    dict
        The contents of ``comparison.json``.
    """
    from robotarium_agg.robotarium.experiment import run_experiment
    from robotarium_agg.viz.scenario import plot_run

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    runs: dict[str, dict[str, Any]] = {}
    version = None
    for method in METHODS:
        m = run_experiment(scenario, out / method, method=method, duration=duration,
                           skip_init=skip_init, verbose=verbose)
        if plots:
            plot_run(out / method)
        version = m["rps_version"]
        runs[method] = method_summary(out / method, m, target=scenario.target,
                                      R_th=scenario.gains.R_th)
    first = {k: runs[k].pop("_initial_poses") for k in METHODS}
    ic = np.asarray(scenario.initial_poses, dtype=float)
    res: dict[str, Any] = {
        "scenario": scenario.name, "seed": scenario.seed, "n": scenario.n,
        "rps_version": version, "skip_init": skip_init,
        "target": list(scenario.target), "R_th": scenario.gains.R_th,
        "v_max": scenario.gains.v_max,
        "initial_conditions": ic.tolist(),
        "first_logged_poses_identical": bool(np.array_equal(first["paper"], first["barrier"])),
        "first_logged_poses_max_diff": float(np.abs(first["paper"] - first["barrier"]).max()),
        "first_logged_poses_max_diff_from_ic": {
            k: float(np.abs(first[k][:2] - ic[:2]).max()) for k in METHODS},
        "methods": runs,
    }
    (out / "comparison.json").write_text(json.dumps(res, indent=1) + "\n", encoding="utf-8")
    if plots:
        plot_comparison(res, out / "comparison.png")
    return res


def plot_comparison(res: dict[str, Any], path: str | os.PathLike[str]) -> None:
    """Mean distance to the target and fraction inside ``R_th`` over time, both methods."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8.5, 6.2))
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    colors = {"paper": "tab:blue", "barrier": "tab:red"}
    labels = {"paper": "paper (sign-only)", "barrier": "straight line + testbed barrier"}
    for k, s in res["methods"].items():
        t = np.asarray(s["series"]["t"])
        ax1.plot(t, s["series"]["mean_distance"], color=colors[k], label=labels[k])
        ax2.plot(t, s["series"]["inside_fraction"], color=colors[k], label=labels[k])
        for key, ls in zip(("50%", "90%"), (":", "--")):
            tq = s["time_to_inside"][key]
            if tq is not None:
                ax2.axvline(tq, color=colors[k], linestyle=ls, linewidth=0.8)
    ax1.axhline(res["R_th"], color="0.4", linestyle="--", linewidth=1, label="R_th")
    ax1.set_ylabel("mean distance to target [m]")
    ax1.legend(fontsize=8)
    for level in THRESHOLDS:
        ax2.axhline(level, color="0.6", linewidth=0.6)
    ax2.set_ylim(0, 1.02)
    ax2.set_ylabel(f"fraction inside R_th = {res['R_th']} m")
    ax2.set_xlabel("t [s] (after the drive-in)")
    rows = []
    for k, s in res["methods"].items():
        t50, t90 = s["time_to_inside"]["50%"], s["time_to_inside"]["90%"]
        rows.append(f"{k}: t50 {_fmt(t50)}, t90 {_fmt(t90)}, collisions {s['collisions_v2']}, "
                    f"exits {s['boundary_exits_v2']}, min check {s['min_check_distance_v2']:.3f} m, "
                    f"wheel-limit steps {s['wheel_limit_steps']}/{s['steps']}")
    ax2.text(0.99, 0.03, "\n".join(rows), transform=ax2.transAxes, ha="right", va="bottom",
             fontsize=7, bbox={"facecolor": "white", "alpha": 0.8, "edgecolor": "0.8"})
    ax1.set_title(f"{res['scenario']}: {res['n']} robots, same initial conditions "
                  f"(rps {res['rps_version']}, seed {res['seed']})")
    fig.savefig(path, dpi=110, bbox_inches="tight")


def _fmt(x: float | None) -> str:
    return "never" if x is None or not math.isfinite(x) else f"{x:.1f} s"


def main(argv: Sequence[str] | None = None) -> int:
    from robotarium_agg.cli import script
    from robotarium_agg.io.cliopts import add_options
    from robotarium_agg.robotarium.scenarios import SCENARIOS

    def add(ap: argparse.ArgumentParser) -> None:
        ap.add_argument("scenario", choices=sorted(SCENARIOS))
        add_options(ap, "out", default=None,
                    help="output directory (default runs/compare_<scenario>)")
        add_options(ap, "seed", "duration")
        ap.add_argument("--skip-init", action="store_true", help="skip rps v2's drive-in")

    def handle(args: argparse.Namespace) -> int:
        os.environ.setdefault("MPLBACKEND", "Agg")
        from robotarium_agg.robotarium.scenarios import make_scenario

        sc = make_scenario(args.scenario, seed=args.seed)
        out = str(args.out or os.path.join("runs", f"compare_{args.scenario}"))
        res = compare(sc, out, duration=args.duration, skip_init=args.skip_init)
        print(f"compare {args.scenario} (seed {args.seed}, rps {res['rps_version']}): first "
              f"logged poses identical: {res['first_logged_poses_identical']}")
        for k, s in res["methods"].items():
            print(f"  {k:8s} " + ", ".join(f"{kk} {v:.4g}" if isinstance(v, float) else f"{kk} {v}"
                                          for kk, v in s.items()
                                          if kk != "series" and not isinstance(v, (dict, list))))
        print(f"files: {out}/comparison.json (every metric) and {out}/comparison.png")
        return 0

    return script("compare", add, handle, argv, description=__doc__.splitlines()[0])


if __name__ == "__main__":
    sys.exit(main())
