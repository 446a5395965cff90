"""The compactness study (studies/compactness.py) on a tiny configuration."""

from __future__ import annotations

import csv

import pytest

from robotarium_agg.studies.compactness import (
    COLUMNS,
    METHODS,
    StudyConfig,
    Task,
    run_study,
    run_task,
    table_markdown,
)


@pytest.mark.slow
@pytest.mark.ci_slow  # a long rollout: CI's slow subset (default suite budget)
def test_every_method_runs_and_is_deterministic(tmp_path):
    for m in METHODS:
        t = Task(m, 10, 3, 4.0, 0.02, 1.0, (2000, 60.0))
        a = run_task(t, tmp_path)
        assert a["status"] == "ok", a
        assert set(a) == set(COLUMNS)
        assert float(a["compactness_ratio"]) >= 1.0
        assert 0.0 < float(a["largest_cluster_fraction"]) <= 1.0
        assert (tmp_path / f"{t.name}.npz").exists()
        b = run_task(t)
        assert {k: v for k, v in a.items() if k != "wall_s"} == \
            {k: v for k, v in b.items() if k != "wall_s"}
    bad = run_task(Task("nope", 10, 1, 1.0, 0.02, 1.0, (2000, 60.0)))
    assert bad["status"].startswith("error: OptionError")


def test_resumable_and_outputs(tmp_path):
    cfg = StudyConfig(methods=("paper", "ours"), sizes=(10,), seeds=(1, 2), base_duration=3.0)
    rows = run_study(cfg, tmp_path, workers=1, progress=False)
    assert len(rows) == 4
    assert run_study(cfg, tmp_path, workers=1, progress=False) == []   # nothing left to do
    with (tmp_path / "results.csv").open() as fh:
        got = list(csv.DictReader(fh))
    assert len(got) == 4 and tuple(got[0]) == COLUMNS
    md = table_markdown(got)
    assert "| 10 | paper law (eq. 20) | 2 |" in md and "| 10 | ours (tight) | 2 |" in md
    # the command line: report only (table and figures from what is there)
    from robotarium_agg.cli import main as cli_main
    assert cli_main(["study", "compactness", "--quick", "--out", str(tmp_path),
                     "--report-only"]) == 0
    assert (tmp_path / "table.md").exists()
    assert (tmp_path / "compactness_over_time_n10.png").exists()
    assert (tmp_path / "snapshots_n10.png").exists()
    assert cli_main(["study", "compactness", "--quick", "--out", str(tmp_path), "--methods",
                     "paper,bogus"]) == 2


def test_process_pool_gives_the_serial_rows(tmp_path):
    """workers=2 (studies.sweep.process_results) yields the rows of workers=1, in any order."""
    cfg = StudyConfig(methods=("paper",), sizes=(10,), seeds=(1, 2), base_duration=2.0)
    serial = run_study(cfg, tmp_path / "serial", workers=1, progress=False)
    pooled = run_study(cfg, tmp_path / "pooled", workers=2, progress=False)

    def key(rows):
        return sorted(tuple(sorted((k, v) for k, v in r.items() if k != "wall_s")) for r in rows)

    assert len(serial) == 2 and key(serial) == key(pooled)
