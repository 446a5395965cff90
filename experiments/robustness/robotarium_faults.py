"""Fault runs and ToF-vs-pose sensing in the rps v2 simulator, N = 20.

Run with the testbed venv (Python 3.10, rps 2.1.0), the package on the path::

    PYTHONPATH=. MPLBACKEND=Agg nice -n 15 .venv-testbed/bin/python \\
        experiments/robustness/robotarium_faults.py --out OUT [--seeds 3] [--duration 60] \
        [--methods paper ours ours_filtered] [--faults cone_false_negative flip_all dead]

Writes ``OUT/rps_results.csv`` (one row per method x fault x level x sensing x seed; resumable:
rows already there are skipped) and ``OUT/rps_summary.md`` (per fault and level: seeds clean under
rps's own ``_errors``, robots inside R_th, mean distance).
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path
from typing import Any

import numpy as np

from robotarium_agg.core.errors import OptionError
from robotarium_agg.robotarium.robustness import METHODS, RpsFaultRun, run_rps
from robotarium_agg.studies.sweep import _existing_keys, _fmt, execute

#: fault -> levels (the units of robotarium_agg.core.faults.FAULTS; pose_position is
#: sigma / d_phi with d_phi = 0.21 m, latency in 0.033 s steps)
LEVELS: dict[str, tuple[float, ...]] = {
    "cone_false_negative": (0.05, 0.2, 0.5),
    "cone_false_positive": (0.02, 0.1, 0.3),
    "flip_all": (0.01, 0.05, 0.1),
    "flip_theta_dot": (0.02, 0.1),
    "pose_position": (0.02, 0.1, 0.5),
    "pose_heading": (0.05, 0.2, 0.5),
    "actuation": (0.1, 0.3, 1.0),
    "latency": (1.0, 2.0, 3.0, 10.0, 30.0),
    "dead": (0.05, 0.1, 0.2),
    "speed_spread": (0.2, 0.5),
}
COLUMNS = ("method", "fault", "level", "sensing", "seed", "n", "duration_s", "rps_too_close", "rps_outside",
           "rps_actuator", "verifier_clean", "our_collisions", "our_boundary_steps",
           "our_actuator_steps", "inside_R_th", "n_alive", "R_th", "mean_distance",
           "min_check_distance", "tof_in_fov_agreement", "tof_sgn_delta_agreement",
           "pose_in_fov_rate", "tof_in_fov_rate", "wall_time", "status")
KEY = ("method", "fault", "level", "sensing", "seed")


def one(run: RpsFaultRun) -> dict[str, str]:
    row = dict.fromkeys(COLUMNS, "")
    row.update(method=run.method, fault=run.fault, level=_fmt(float(run.level)),
               sensing=run.sensing, seed=str(run.seed))
    try:
        for k, v in run_rps(run).items():
            row[k] = _fmt(v)
        row["status"] = "ok"
    except Exception as exc:  # a failed run is a row, not a lost study
        row["status"] = f"error: {type(exc).__name__}: {' '.join(str(exc).split())}"
    print(" ".join(f"{k}={row[k]}" for k in ("method", "fault", "level", "sensing", "seed", "rps_too_close",
                                             "rps_outside", "inside_R_th", "status")), flush=True)
    return row


def runs(seeds: int, duration: float, tof_seeds: int, methods: tuple[str, ...] = ("paper",),
         faults: tuple[str, ...] = tuple(LEVELS), only: tuple[float, ...] | None = None
         ) -> list[RpsFaultRun]:
    """Per method: the no-fault runs (pose, then ToF), then seed-major the faults' levels
    (only those in ``only``, if given)."""
    def keep(lv: float) -> bool:
        return only is None or any(np.isclose(lv, x) for x in only)

    out = []
    for m in methods:
        out += [RpsFaultRun("none", 0.0, s, duration=duration, method=m) for s in range(seeds)]
        out += [RpsFaultRun("none", 0.0, s, sensing="tof", duration=duration, method=m)
                for s in range(tof_seeds)]
        for s in range(seeds):
            out += [RpsFaultRun(f, lv, s, duration=duration, method=m)
                    for f in faults for lv in LEVELS[f] if keep(lv)]
    return out


def summary(rows: list[dict[str, str]]) -> str:
    ok = [r for r in rows if r["status"] == "ok"]
    groups: dict[tuple[str, str, float, str], list[dict[str, str]]] = {}
    for r in ok:
        groups.setdefault((r["method"], r["fault"], float(r["level"]), r["sensing"]),
                          []).append(r)
    lines = ["| method | fault | level | sensing | seeds | verifier-clean | rps too_close (pair-steps) | "
             "outside | actuator | inside R_th (mean of N alive) | mean distance [m] | "
             "min check distance [m] |", "|---" * 12 + "|"]
    for (m, f, lv, sn), rs in sorted(groups.items()):
        def col(c: str, rs: list[dict[str, str]] = rs) -> np.ndarray:
            return np.array([float(r[c]) for r in rs])
        lines.append(
            f"| {m} | {f} | {lv:g} | {sn} | {len(rs)} | {int(col('verifier_clean').sum())}/{len(rs)} | "
            f"{' '.join(str(int(x)) for x in col('rps_too_close'))} | "
            f"{int(col('rps_outside').sum())} | {int(col('rps_actuator').sum())} | "
            f"{col('inside_R_th').mean():.1f} of {col('n_alive').mean():.0f} | "
            f"{col('mean_distance').mean():.3f} | {col('min_check_distance').min():.3f} |")
    tof = [r for r in ok if r["sensing"] == "tof"]
    if tof:
        lines += ["", "ToF vs pose bits on the same poses (ToF runs, "
                  + ", ".join(f"{r['method']} seed {r['seed']}" for r in tof)
                  + "): in-cone agreement "
                  + ", ".join(f"{float(r['tof_in_fov_agreement']):.3f}" for r in tof)
                  + "; sgn(delta) agreement where both detect "
                  + ", ".join(f"{float(r['tof_sgn_delta_agreement']):.3f}" for r in tof)
                  + "; in-cone rate pose/ToF "
                  + ", ".join(f"{float(r['pose_in_fov_rate']):.3f}/{float(r['tof_in_fov_rate']):.3f}"
                              for r in tof)]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    from robotarium_agg.cli import script
    from robotarium_agg.io.cliopts import add_options, nonneg_int, positive_float

    def add(p: argparse.ArgumentParser) -> None:
        add_options(p, "out", required=("out",))
        p.add_argument("--seeds", type=nonneg_int, default=3, help="seeds 0..K-1 per point")
        p.add_argument("--tof-seeds", type=nonneg_int, default=3)
        p.add_argument("--duration", type=positive_float, default=60.0,
                       help="controller time [s]")
        p.add_argument("--methods", nargs="+", choices=METHODS, default=["paper"])
        p.add_argument("--faults", nargs="+", choices=tuple(LEVELS), default=list(LEVELS))
        p.add_argument("--levels", type=float, nargs="+", default=None,
                       help="only these of each fault's levels")
        p.add_argument("--summary-only", action="store_true")

    def handle(a: argparse.Namespace) -> int:
        out = Path(a.out)
        out.mkdir(parents=True, exist_ok=True)
        path = out / "rps_results.csv"
        if not a.summary_only:
            done = _existing_keys(path, COLUMNS, KEY)
            todo = [r for r in runs(a.seeds, a.duration, a.tof_seeds, tuple(a.methods),
                                    tuple(a.faults), None if a.levels is None else tuple(a.levels))
                    if (r.method, r.fault, _fmt(float(r.level)), r.sensing, str(r.seed))
                    not in done]
            execute(todo, path, fn=one, columns=COLUMNS, executor="serial")
        if not path.is_file():
            raise OptionError(f"--summary-only: expected {path} from an earlier run, got no "
                              "such file")
        with path.open(newline="") as fh:
            rows: list[dict[str, Any]] = list(csv.DictReader(fh))
        text = summary(rows)
        (out / "rps_summary.md").write_text(text)
        print(text)
        return 0

    return script("robotarium_faults", add, handle, argv,
                  description=__doc__.splitlines()[0])


if __name__ == "__main__":
    sys.exit(main())
