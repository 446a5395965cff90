"""Which of ``ours_confirmed``'s two rules costs it safety on the Robotarium (rps v2, N = 20).

``FILTER_CONFIRMED`` is ``FILTER_PAPER_SCALE`` plus two rules: the near hold only after a
detection seen in 2 consecutive readings (``near_hold_min_streak = 2``) and the speed resume
also into CAUTION (``resume_into_caution``).  This runs the four combinations on the same rps
scenes (the ``ring`` scenario of ``robotarium_faults.py``, 60 s, pose sensing) at the points
where ``ours_confirmed`` lost verifier-cleanliness and ``ours_filtered`` did not (position
noise sigma = 0.1 d_phi; 5 % in-cone false negatives), plus the no-fault run, and reports rps's
own ``robots_too_close`` pair-steps per seed.  Run with the testbed venv::

    PYTHONPATH=. MPLBACKEND=Agg .venv-testbed/bin/python \\
        experiments/robustness/streak_ablation.py --out OUT [--seeds 5]

Writes ``OUT/streak_ablation.csv`` (resumable) and prints the table.
"""

from __future__ import annotations

import argparse
import csv
import sys
from dataclasses import replace
from pathlib import Path

from robotarium_agg.core.sign_filter import FILTER_CONFIRMED, FILTER_PAPER_SCALE
from robotarium_agg.robotarium.robustness import RpsFaultRun, run_rps
from robotarium_agg.studies.sweep import _existing_keys, _fmt, execute

#: name -> (near_hold_min_streak, resume_into_caution)
VARIANTS = {"filtered (1, no)": (1, False), "streak only (2, no)": (2, False),
            "resume only (1, yes)": (1, True), "confirmed (2, yes)": (2, True)}
POINTS = (("none", 0.0), ("pose_position", 0.1), ("cone_false_negative", 0.05))
COLUMNS = ("variant", "fault", "level", "seed", "rps_too_close", "rps_outside",
           "verifier_clean", "min_check_distance", "inside_R_th", "wall_time", "status")
KEY = ("variant", "fault", "level", "seed")


def one(job: tuple[str, str, float, int, float]) -> dict[str, str]:
    name, fault, level, seed, duration = job
    q, rc = VARIANTS[name]
    f = replace(FILTER_PAPER_SCALE, near_hold_min_streak=q, resume_into_caution=rc)
    if (q, rc) == (2, True):
        assert f == FILTER_CONFIRMED  # the variant is the method's own filter
    row = dict.fromkeys(COLUMNS, "")
    row.update(variant=name, fault=fault, level=_fmt(level), seed=str(seed))
    try:
        out = run_rps(RpsFaultRun(fault, level, seed, duration=duration,
                                  method="ours_confirmed", sign_filter=f))
        for c in COLUMNS[4:-1]:
            row[c] = _fmt(out[c])
        row["status"] = "ok"
    except Exception as exc:  # a failed run is a row
        row["status"] = f"error: {type(exc).__name__}: {' '.join(str(exc).split())}"
    print(" ".join(row[c] for c in ("variant", "fault", "level", "seed", "rps_too_close",
                                    "status")), flush=True)
    return row


def table(rows: list[dict[str, str]]) -> str:
    lines = ["| variant (streak, resume into CAUTION) | " + " | ".join(
        f"{f} {lv:g}" for f, lv in POINTS) + " |", "|---" * (1 + len(POINTS)) + "|"]
    for name in VARIANTS:
        cells = []
        for f, lv in POINTS:
            rs = sorted((r for r in rows if r["variant"] == name and r["fault"] == f
                         and float(r["level"]) == lv and r["status"] == "ok"),
                        key=lambda r: int(r["seed"]))
            clean = sum(int(float(r["verifier_clean"])) for r in rs)
            cells.append(f"{clean}/{len(rs)} clean ({' '.join(r['rps_too_close'] for r in rs)})")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", required=True)
    p.add_argument("--seeds", type=int, default=5)
    p.add_argument("--duration", type=float, default=60.0)
    a = p.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "streak_ablation.csv"
    done = _existing_keys(path, COLUMNS, KEY)
    todo = [(v, f, lv, s, a.duration) for s in range(a.seeds) for v in VARIANTS
            for f, lv in POINTS if (v, f, _fmt(lv), str(s)) not in done]
    execute(todo, path, fn=one, columns=COLUMNS, executor="serial")
    with path.open(newline="") as fh:
        text = table(list(csv.DictReader(fh)))
    (out / "streak_ablation.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
