"""Append to a robustness-study CSV the rows of other CSVs (streams run onto its copies).

Runs split over folders (each stream a copy of one results.csv, resumed onto by its own
``robotarium-agg study robustness --out``) come back together by key (fault, level, method, n,
seed): rows the destination lacks are appended in source order, a key seen twice with the same
row is skipped, and a key with two different rows (any column but ``wall_time``) stops the merge
before anything is written.

    python experiments/robustness/merge_streams.py docs/data/robustness/results.csv \\
        A/results.csv B/results.csv

Exits 1 on such a conflict or a CSV of other columns, 2 on bad arguments.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from robotarium_agg.core.errors import ValueRangeError
from robotarium_agg.studies.robustness import COLUMNS, KEY
from robotarium_agg.studies.sweep import merge_results


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("dest", help="the CSV that grows (created if absent)")
    p.add_argument("sources", nargs="+", help="the streams' CSVs")
    a = p.parse_args(argv)
    missing = [s for s in a.sources if not Path(s).is_file()]
    if missing:
        p.error(f"sources: expected existing CSV files, got {missing}")
    try:
        added, dup = merge_results(a.dest, a.sources, columns=COLUMNS, key=KEY)
    except ValueRangeError as exc:
        print(f"merge_streams: {exc}", file=sys.stderr)
        return 1
    print(f"{added} rows appended to {a.dest}, {dup} already there (same row)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
