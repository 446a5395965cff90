"""The robustness study (studies/robustness.py): determinism, resumability, breaking points."""

from __future__ import annotations

import importlib.util
import math
from dataclasses import replace
from pathlib import Path
from types import ModuleType

import pytest

from robotarium_agg.core.errors import OptionError
from robotarium_agg.studies.cli_robustness import FAULT_NAMES, METHOD_NAMES
from robotarium_agg.studies.robustness import (
    FAULTS,
    METHODS,
    RobustnessConfig,
    RobustnessRun,
    breaking_points,
    expand,
    goals,
    load_results,
    run_study,
    seed_coverage,
    seed_coverage_table,
    simulate,
)


def _experiment(name: str) -> ModuleType:
    """``experiments/robustness/<name>.py`` loaded as a module (experiments/ is no package)."""
    spec = importlib.util.spec_from_file_location(
        name, Path(__file__).parents[1] / "experiments" / "robustness" / f"{name}.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_cli_names_are_the_study_faults_and_every_kind_has_six_levels() -> None:
    assert tuple(FAULTS) == FAULT_NAMES and tuple(METHODS) == METHOD_NAMES
    for k in FAULTS.values():
        assert len(k.levels) >= 6 and 0.0 not in k.levels   # + the shared no-fault level
        assert set(k.quick) <= set(k.levels)


def test_missing_runs_counts_what_a_resumed_study_would_run(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from robotarium_agg.studies.robustness import missing_runs
    cfg = RobustnessConfig(("flip_all",), ("paper",), (6, 8), (0, 1), 3.0, quick=True)
    per_seed = 1 + len(cfg.levels("flip_all"))          # the no-fault run + the levels
    assert missing_runs([], cfg) == {6: 2 * per_seed, 8: 2 * per_seed}
    run_study(replace(cfg, sizes=(6,), seeds=(0,)), tmp_path, executor="serial")
    rows = load_results(tmp_path / "results.csv")
    assert missing_runs(rows, cfg) == {6: per_seed, 8: 2 * per_seed}
    rows[0]["status"] = "error: GainError: ..."          # a failed row has been tried
    assert missing_runs(rows, cfg) == {6: per_seed, 8: 2 * per_seed}
    full = missing_runs([])                                # the full grid, nothing run
    assert set(full) == {20, 200, 800}
    assert sum(full.values()) == len(expand(RobustnessConfig.preset("full"))) == 28440


def test_presets_run_the_grid_methods_and_the_exit_turn_only_on_request() -> None:
    from robotarium_agg.studies.robustness import GRID_METHODS
    assert GRID_METHODS == ("paper", "ours", "ours_filtered", "ours_confirmed")
    for name in ("quick", "full"):
        assert RobustnessConfig.preset(name).methods == GRID_METHODS
    cfg = replace(RobustnessConfig.preset("quick"), faults=("latency",),
                  methods=("ours_exit", "ours_filtered_exit"))
    assert {r.method for r in expand(cfg)} == {"ours_exit", "ours_filtered_exit"}


@pytest.mark.parametrize("fault, level", [("flip_all", 0.2), ("dead", 0.3), ("speed_spread", 0.5),
                                          ("latency", 5.0), ("pose_position", 0.5),
                                          ("actuation", 0.3)])
def test_same_seed_same_row_and_faults_change_the_run(fault: str, level: float) -> None:
    run = RobustnessRun(fault, level, "paper", 8, 3, duration=30.0)
    a, b = simulate(run), simulate(run)
    assert a == b or all((x == y) or (math.isnan(x) and math.isnan(y)) for x, y in
                         zip(a.values(), b.values()))
    base = simulate(RobustnessRun("none", 0.0, "paper", 8, 3, duration=30.0))
    assert a != base
    assert a["n_alive"] == (8 - round(level * 8) if fault == "dead" else 8)


@pytest.mark.parametrize("fault, level, method", [("flip_all", 0.1, "ours_confirmed"),
                                                  ("pose_position", 0.1, "ours_filtered"),
                                                  ("latency", 5.0, "ours"),
                                                  ("dead", 0.1, "paper")])
def test_neighbour_lists_give_the_per_step_tree_runs_bit_for_bit(fault: str, level: float,
                                                                 method: str) -> None:
    """Above 150 agents the study senses from neighbour lists kept across steps (the far and
    the near sensor each its own); the metrics must be those of a k-d tree per step."""
    run = RobustnessRun(fault, level, method, 200, 5, duration=8.0)
    listed, tree = simulate(run), simulate(run, neighbour_skin=None)
    assert listed.keys() == tree.keys()
    for k, v in listed.items():
        assert v == tree[k] or (math.isnan(v) and math.isnan(tree[k])), k


@pytest.mark.parametrize("fault, level, method", [("flip_all", 0.1, "ours_confirmed"),
                                                  ("pose_position", 0.1, "ours_filtered"),
                                                  ("none", 0.0, "paper")])
def test_numba_back_end_gives_the_numpy_rows(fault: str, level: float, method: str) -> None:
    """Compiled list builds, far and near listed sensors and integrator: the same metrics."""
    pytest.importorskip("numba")
    from robotarium_agg.sim import numba_path

    if not numba_path.libm_agrees():
        pytest.skip("numba's sin/cos differ from numpy's on this machine (see "
                    "tests/test_numba_path.py): rows are not compared bit for bit")
    run = RobustnessRun(fault, level, method, 200, 6, duration=8.0)
    compiled, plain = simulate(replace(run, backend="numba")), simulate(run)
    assert compiled.keys() == plain.keys()
    for k, v in compiled.items():
        assert v == plain[k] or (math.isnan(v) and math.isnan(plain[k])), k


def test_unknown_backend_refused_by_name() -> None:
    with pytest.raises(OptionError, match="backend"):
        simulate(RobustnessRun("none", 0.0, "paper", 8, 0, 1.0, backend="gpu"))
    with pytest.raises(OptionError, match="backend"):
        RobustnessConfig(("flip_all",), ("paper",), (8,), (0,), 1.0, backend="gpu")


def test_level_zero_is_the_no_fault_run() -> None:
    base = simulate(RobustnessRun("none", 0.0, "paper", 6, 1, duration=10.0))
    for f in ("flip_all", "dead", "latency", "speed_spread"):
        assert simulate(RobustnessRun(f, 0.0, "paper", 6, 1, duration=10.0)) == base


def test_on_step_sees_every_step_and_leaves_the_run_unchanged() -> None:
    """The trace hook: one record per control step, in order, with the true poses and the
    commands sent; the metrics are those of the run without it."""
    run = RobustnessRun("latency", 1.0, "ours", 6, 2, duration=4.0)
    seen: list[tuple[int, tuple[int, ...], tuple[int, ...]]] = []
    traced = simulate(run, on_step=lambda rec: seen.append(
        (rec.step, rec.poses.shape, rec.sent.shape)))
    assert traced == simulate(run)
    assert [k for k, _, _ in seen] == list(range(round(4.0 / run.dt)))
    assert {(p, c) for _, p, c in seen} == {((3, 6), (2, 6))}


def test_latency_trace_reports_far_agents_and_their_turn_sign_changes() -> None:
    lt = _experiment("latency_trace")
    text = lt.trace("ours", 1, 0, far=0.0, n=4, duration=30.0)  # every agent is "far" from 0 m
    head, *agents = text.splitlines()
    assert head.startswith("ours latency 1 seed 0: success ")
    assert len(agents) == 4 and all(" m at 30 s, " in a for a in agents)  # a 30 s run: its end
    import re
    flips = [float(re.search(r"sign changes of u per step ([0-9.]+)", a).group(1))  # type: ignore[union-attr]
             for a in agents]
    assert all(0.0 <= f <= 1.0 for f in flips)


def test_unknown_fault_or_method_refused() -> None:
    with pytest.raises(OptionError, match="fault"):
        simulate(RobustnessRun("gremlins", 0.1, "paper", 6, 0, duration=1.0))
    with pytest.raises(OptionError, match="method"):
        simulate(RobustnessRun("dead", 0.1, "magic", 6, 0, duration=1.0))
    with pytest.raises(OptionError, match="faults"):
        RobustnessConfig(("gremlins",), ("paper",), (6,), (0,), 1.0)


def test_study_is_resumable_and_writes_the_table(tmp_path) -> None:  # type: ignore[no-untyped-def]
    cfg = RobustnessConfig(("dead",), ("paper",), (6,), (0, 1), 4.0, quick=True)
    assert len(expand(cfg)) == 2 * (1 + len(FAULTS["dead"].quick))
    first = run_study(cfg, tmp_path, executor="serial", limit=3)
    assert len(first) == 3
    rest = run_study(cfg, tmp_path, executor="serial")
    assert len(rest) == len(expand(cfg)) - 3
    assert run_study(cfg, tmp_path, executor="serial") == []
    rows = load_results(tmp_path / "results.csv")
    assert {r["status"] for r in rows} == {"ok"}
    for c in ("fault", "level", "method", "n", "seed", "compactness_ratio",
              "largest_cluster_fraction", "t90_s", "min_pair_m", "collisions", "success"):
        assert all(r[c] != "" for r in rows), c


def _row(fault: str, level: float, seed: int, success: int, collisions: int = 0,
         ratio: float = 10.0) -> dict[str, str]:
    return {"fault": fault, "level": str(level), "method": "paper", "n": "20", "seed": str(seed),
            "success": str(success), "collisions": str(collisions), "t90_s": "30.0",
            "compactness_ratio": str(ratio), "status": "ok"}


def test_breaking_points_against_hand_values() -> None:
    rows = [_row("none", 0.0, s, 1) for s in range(10)]
    rows += [_row("dead", 0.1, s, int(s < 9)) for s in range(10)]          # 0.9: not broken
    rows += [_row("dead", 0.2, s, int(s < 8), collisions=int(s == 0), ratio=25.0)
             for s in range(10)]                                           # 0.8: broken
    (bp,) = breaking_points(rows)
    assert bp["success_at_0"] == 1.0 and bp["breaks_at"] == 0.2
    assert bp["first_collision_at"] == 0.2 and bp["degrades_at"] == 0.2 and bp["seeds"] == 10
    (g,) = goals(rows)
    assert g["goal"].startswith("success") and g["met"]


def test_seed_coverage_groups_faults_of_equal_coverage_and_counts_ok_runs() -> None:
    rows = [_row("none", 0.0, s, 1) for s in range(5)]
    rows += [_row("dead", lv, s, 1) for lv in (0.1, 0.2) for s in range(5)]
    rows += [_row("flip_all", lv, s, 1) for lv in (0.1, 0.2) for s in range(5)]
    rows += [_row("latency", 1.0, s, 1) for s in range(3)] + [_row("latency", 2.0, 0, 1)]
    rows.append({**_row("latency", 2.0, 1, 0), "status": "error"})  # not counted
    cov = seed_coverage(rows)
    by = {tuple(c["faults"]): c for c in cov}
    assert set(by) == {("flip_all", "dead"), ("latency",)}
    assert by[("flip_all", "dead")]["levels"] == [0.1, 0.2]
    assert (by[("flip_all", "dead")]["seeds_min"], by[("flip_all", "dead")]["seeds_max"]) == (5, 5)
    assert (by[("latency",)]["seeds_min"], by[("latency",)]["seeds_max"]) == (1, 3)
    assert all(c["seeds_at_0"] == 5 for c in cov)
    table = seed_coverage_table(cov)
    assert "| paper | 20 | flip_all, dead | 0.1, 0.2 | 5 | 5 |" in table
    assert "| paper | 20 | latency | 1, 2 | 1-3 | 5 |" in table


def test_curves_keep_one_colour_per_method_and_a_legend_of_all(tmp_path, monkeypatch) -> None:
    """A panel where only the second method ran must not recolour it with the first's colour,
    and the legend lists every method (it used to come from the first panel only)."""
    import matplotlib
    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    from robotarium_agg.studies.robustness import plot_curves

    def row(fault, level, method, seed):
        return {"fault": fault, "level": str(level), "method": method, "n": "20",
                "seed": str(seed), "status": "ok", "success": "1", "collisions": "0",
                "compactness_ratio": str(2.0 + level + (method == "paper")), "t90_s": "30.0",
                "largest_cluster_fraction": "1.0"}

    rows = [row("none", 0.0, m, s) for m in ("ours", "paper") for s in (0, 1)]
    rows += [row("flip_theta_dot", lv, "paper", s) for lv in (0.1, 0.2) for s in (0, 1)]
    rows += [row("dead", lv, m, s) for lv in (0.1, 0.2) for m in ("ours", "paper")
             for s in (0, 1)]
    figs = []
    real = Figure.savefig
    monkeypatch.setattr(Figure, "savefig", lambda self, *a, **k: (figs.append(self),
                                                                  real(self, *a, **k)))
    paths = plot_curves(rows, tmp_path)
    assert paths and all(p.exists() for p in paths)
    for fig in figs:
        colours: dict[str, set] = {}
        for ax in fig.axes:
            for line in ax.get_lines():
                if not line.get_label().startswith("_"):
                    colours.setdefault(line.get_label(), set()).add(line.get_color())
        assert set(colours) == {"ours", "paper"}
        assert all(len(c) == 1 for c in colours.values()), colours
        assert colours["ours"] != colours["paper"]
        assert sorted(t.get_text() for t in fig.legends[0].get_texts()) == ["ours", "paper"]


@pytest.mark.parametrize(("lo", "hi", "labels"), [(2.7, 35.0, {"5", "10", "20"}),
                                                   (3.0, 900.0, {"10", "100"})])
def test_log_axes_are_labelled_with_plain_numbers(lo: float, hi: float, labels: set[str]) -> None:
    """No crowded 'a x 10^b' minor labels on a narrow log axis (compactness-ratio panels)."""
    pytest.importorskip("matplotlib")
    from matplotlib.figure import Figure

    from robotarium_agg.studies.robustness import _log_axis
    ax = Figure().add_subplot()
    ax.plot([0, 1], [lo, hi])
    _log_axis(ax)
    ax.figure.canvas.draw()
    lo_v, hi_v = ax.get_ylim()
    shown = {t.get_text() for t in ax.get_yticklabels() if lo_v <= t.get_position()[1] <= hi_v}
    minor = {t.get_text() for t in ax.yaxis.get_minorticklabels()} - {""}
    assert labels <= shown and not minor
    assert all("times" not in x and "^" not in x for x in shown)


def test_only_levels_runs_a_subset_of_each_faults_levels() -> None:
    cfg = RobustnessConfig(("cone_false_negative", "dead"), ("ours_filtered",), (8,), (0,), 1.0,
                           only_levels=(0.05, 0.1))
    assert cfg.levels("cone_false_negative") == (0.05, 0.1)
    assert cfg.levels("dead") == (0.05, 0.1)
    assert [(r.fault, r.level) for r in expand(cfg)] == [
        ("none", 0.0), ("cone_false_negative", 0.05), ("cone_false_negative", 0.1),
        ("dead", 0.05), ("dead", 0.1)]


def test_rerun_rows_confirms_the_csv_and_catches_a_changed_metric(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    import csv
    rerun = _experiment("rerun_rows")
    cfg = RobustnessConfig(("flip_all",), ("paper",), (6,), (0,), 3.0, quick=True)
    run_study(cfg, tmp_path, executor="serial")
    path = tmp_path / "results.csv"
    args = [str(path), "--sizes", "6", "--per-size", "10"]
    assert rerun.main(args) == 0
    assert "identical in every metric" in capsys.readouterr().out
    rows = load_results(path)
    rows[-1]["min_pair_m"] = "0.123"   # a metric the code would not give
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    assert rerun.main(args) == 1
    assert "DIFFERS" in capsys.readouterr().out
    # the filters narrow the sample: the changed row is a flip_all row of the paper's law
    assert rerun.main([*args, "--faults", "flip_all", "--methods", "paper"]) == 1
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:   # no rows left: the sizes message
        rerun.main([*args, "--methods", "ours"])
    assert exc.value.code == 2 and "none of its" in capsys.readouterr().err
    for bad, what in (([str(tmp_path / "none.csv"), "--sizes", "6"], "no such file"),
                      ([str(path), "--sizes", "7"], "none of its"),
                      ([str(path), "--sizes", "6", "--per-size", "0"], "per-size")):
        with pytest.raises(SystemExit) as exc:
            rerun.main(bad)
        assert exc.value.code == 2 and what in capsys.readouterr().err


@pytest.mark.parametrize("extra, backend", [([], "numpy"), (["--backend", "numba"], "numba")])
def test_cli_passes_the_backend_to_every_run(monkeypatch, tmp_path, extra, backend) -> None:  # type: ignore[no-untyped-def]
    import robotarium_agg.studies.robustness as rob
    from robotarium_agg.cli import main

    seen: list[RobustnessConfig] = []

    def fake_run_study(cfg, out, **kw):  # type: ignore[no-untyped-def]
        seen.append(cfg)
        return []

    monkeypatch.setattr(rob, "run_study", fake_run_study)
    monkeypatch.setattr(rob, "report", lambda out: "report")
    rc = main(["study", "robustness", "--full", "--out", str(tmp_path), "--sizes", "200",
               "--seeds", "1", "--faults", "dead", "--methods", "paper", "--quiet", *extra])
    assert rc == 0 and len(seen) == 1 and seen[0].backend == backend
    assert {r.backend for r in expand(seen[0])} == {backend}


@pytest.mark.slow
@pytest.mark.ci_slow  # two runs at N = 200 (a few seconds each with numba)
def test_braking_designed_for_two_steps_removes_the_latency_collisions() -> None:
    """N = 200, seed 4, 2 steps of latency: ``ours`` (lam = 2.1, no latency margin) has pairs
    closer than d_phi; ``ours_latency2`` (TIGHT_LATENCY2, the sampled braking condition met at
    k = 2) has none, and still aggregates (docs/robustness.md, "braking designed for a
    latency")."""
    backend = "numba" if importlib.util.find_spec("numba") else "numpy"
    runs = {m: simulate(RobustnessRun("latency", 2.0, m, 200, 4, 150.0, backend=backend))
            for m in ("ours", "ours_latency2")}
    assert runs["ours"]["collisions"] > 0 and runs["ours"]["min_pair_m"] < 0.5
    assert runs["ours_latency2"]["collisions"] == 0
    assert runs["ours_latency2"]["min_pair_m"] >= 0.5
    assert runs["ours_latency2"]["success"] == 1


def test_paired_table_pairs_seed_for_seed_and_refuses_bad_pairs(tmp_path, capsys) -> None:
    """experiments/robustness/paired_table.py: only seeds both methods ran count; a level with
    no common seed gives no row; malformed or unknown pairs are usage errors (exit 2); no
    common row at all is exit 1."""
    pt = _experiment("paired_table")

    def row(level, method, seed, success, collisions, t90):
        return {"fault": "latency", "level": str(level), "method": method, "n": "20",
                "seed": str(seed), "status": "ok", "success": str(success),
                "collisions": str(collisions), "largest_cluster_fraction": "1.0",
                "final_mean_distance": "2.0", "t90_s": str(t90)}

    rows = [row(1.0, "ours_exit", s, 1, 0, 30.0) for s in (0, 1, 2)]
    rows += [row(1.0, "ours_latency2", s, s % 2, 3 * (s == 1), 40.0) for s in (1, 2, 3)]
    rows += [row(2.0, "ours_exit", 0, 1, 0, 30.0), row(2.0, "ours_latency2", 5, 1, 0, 30.0)]
    out = pt.table(rows, 20, ["latency"], (("ours_exit", "ours_latency2"),))
    lines = out.strip().splitlines()
    # seeds 1 and 2 only; level 2 has no common seed
    assert lines[2:] == ["| latency | 1 | 2 | 2/2, 0, 1.00, 2.0, 30.0 | 1/2, 1, 1.00, 2.0, 40.0 |"]
    for bad in ("ours:nosuch", "ours:ours_exit:paper", "ours:"):
        with pytest.raises(SystemExit) as e:
            pt.main(["--pairs", bad])
        assert e.value.code == 2
    capsys.readouterr()
    csv_path = tmp_path / "results.csv"
    with csv_path.open("w", newline="") as fh:
        import csv as _csv
        w = _csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    assert pt.main(["--csv", str(csv_path), "--faults", "latency", "--pairs",
                    "ours_exit:ours_latency2"]) == 0
    assert "| latency | 1 | 2 |" in capsys.readouterr().out
    assert pt.main(["--csv", str(csv_path), "--n", "200", "--faults", "latency"]) == 1
    assert "no fault level at N = 200" in capsys.readouterr().err


def test_every_method_builds_its_law_and_filter() -> None:
    """Each study method is the preset pair the docs name (a misspelt preset name in a factory
    would otherwise surface only when a run builds it)."""
    from robotarium_agg.core import sign_filter as sf
    from robotarium_agg.core import tight_law as tl
    from robotarium_agg.core.controller import SwarmController
    from robotarium_agg.core.gains import TABLE_I_SIMULATION

    expected = {"ours": ("TIGHT_PAPER_SCALE", None),
                "ours_filtered": ("TIGHT_PAPER_SCALE", "FILTER_PAPER_SCALE"),
                "ours_confirmed": ("TIGHT_PAPER_SCALE", "FILTER_CONFIRMED"),
                "ours_exit": ("TIGHT_EXIT", None),
                "ours_filtered_exit": ("TIGHT_EXIT", "FILTER_PAPER_SCALE"),
                "ours_latency2": ("TIGHT_LATENCY2", None),
                "ours_filtered_latency2": ("TIGHT_LATENCY2", "FILTER_PAPER_SCALE")}
    assert set(METHODS) == {"paper", *expected}
    c = METHODS["paper"](TABLE_I_SIMULATION, 5, 0.05)
    assert type(c) is SwarmController
    for m, (params, filt) in expected.items():
        c = METHODS[m](TABLE_I_SIMULATION, 5, 0.05)
        assert c.params == getattr(tl, params), m
        if filt is None:
            assert type(c) is tl.TightController, m
        else:
            assert type(c) is sf.FilteredTightController, m
            assert c.sign_filter.params == getattr(sf, filt), m


def test_merge_streams_appends_missing_keys_and_refuses_a_conflict(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    import csv
    merge = _experiment("merge_streams")
    cfg = RobustnessConfig(("flip_all",), ("paper",), (6,), (0, 1), 3.0, quick=True)
    whole = tmp_path / "whole"
    run_study(cfg, whole, executor="serial")
    rows = load_results(whole / "results.csv")
    def write(path: Path, rs: list[dict[str, str]]) -> None:
        with path.open("w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rs[0]))
            w.writeheader()
            w.writerows(rs)
    base, a, b = tmp_path / "base.csv", tmp_path / "a.csv", tmp_path / "b.csv"
    write(base, rows[:2])
    write(a, rows[:5])                    # a copy of base that ran three more
    timed = [dict(r, wall_time="9.9") for r in rows[3:]]   # overlaps a; only wall_time differs
    write(b, timed)
    before = base.read_bytes()
    assert merge.main([str(base), str(a), str(b)]) == 0
    assert "rows appended" in capsys.readouterr().out
    merged = load_results(base)
    assert base.read_bytes().startswith(before)          # existing rows keep their bytes
    assert [r["seed"] + r["level"] for r in merged] == [r["seed"] + r["level"] for r in rows]
    assert merge.main([str(base), str(a)]) == 0          # nothing new: nothing appended
    assert load_results(base) == merged
    capsys.readouterr()
    bad = [dict(rows[0], min_pair_m="0.123")]            # the same key, another result
    write(b, bad)
    size = base.stat().st_size
    assert merge.main([str(base), str(b)]) == 1
    assert "two different rows" in capsys.readouterr().err and base.stat().st_size == size
    with pytest.raises(SystemExit) as exc:
        merge.main([str(base), str(tmp_path / "none.csv")])
    assert exc.value.code == 2
