"""Sweeps: the same table from the serial path, a process pool and a Dask cluster; resume.

Each run is a pure function of (method, n, preset, seed, spec), so every executor must give the
same rows, cell for cell, except ``wall_time``.
"""

from __future__ import annotations

import csv
import sys

import pytest

from robotarium_agg.core.errors import OptionError
from robotarium_agg.studies.sweep import (
    COLUMNS,
    DETERMINISTIC_COLUMNS,
    SweepConfig,
    expand,
    load_results,
    run_sweep,
)

pytest.importorskip("osqp")

BASE = {
    "gains": "TABLE_I_SIMULATION", "gain_overrides": {"R_th": 5.0}, "dt": 0.05, "duration": 6.0,
    "spawn": {"r_min": 8.0, "r_max": 16.0, "sector_deg": [0.0, 360.0], "min_spacing": 2.5},
    "record_every": 4,
}


def tiny(**kw) -> SweepConfig:
    d = {"seeds": [1, 2], "sizes": [10], "presets": {"p": {}, "gp_soft": {"gazi_passino":
                                                                         {"b": 1.0}}},
         "methods": ["sign_only", "barrier", "gazi_passino", "leccese"], "base": BASE}
    d.update(kw)
    return SweepConfig.from_dict(d)


def table(path) -> list[tuple[str, ...]]:
    return [tuple(r[c] for c in DETERMINISTIC_COLUMNS) for r in load_results(path)]


@pytest.fixture(scope="module")
def serial_table(tmp_path_factory):
    path = tmp_path_factory.mktemp("serial") / "s.csv"
    rows = run_sweep(tiny(), path, executor="serial")
    assert len(rows) == 16
    assert all(r["status"] == "ok" for r in rows), [r["status"] for r in rows]
    return table(path)


def test_rows_and_columns(serial_table, tmp_path):
    assert len(serial_table) == 16
    assert len(expand(tiny())) == 16
    keys = {r[:4] for r in serial_table}
    assert len(keys) == 16
    # the same (n, preset, seed) shares its initial positions across methods; another preset
    # that only changes [11] leaves the other methods' rows identical
    by = {r[:4]: r for r in serial_table}
    for m in ("sign_only", "barrier", "leccese"):
        for s in ("1", "2"):
            assert by[(m, "10", "p", s)][4:-1] == by[(m, "10", "gp_soft", s)][4:-1]
    assert (by[("gazi_passino", "10", "p", "1")][4:-1]
            != by[("gazi_passino", "10", "gp_soft", "1")][4:-1])
    assert DETERMINISTIC_COLUMNS[-1] == "config_hash"  # the last column, excluded above


def test_process_pool_gives_the_same_table(serial_table, tmp_path):
    path = tmp_path / "p.csv"
    run_sweep(tiny(), path, executor="process", max_workers=2)
    assert table(path) == serial_table


@pytest.mark.slow
@pytest.mark.ci_slow  # starts a Dask local cluster: CI runs it in the slow subset
def test_dask_local_cluster_gives_the_same_table(serial_table, tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    path = tmp_path / "d.csv"
    with distributed.LocalCluster(processes=False, n_workers=1, threads_per_worker=2,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        run_sweep(tiny(), path, executor="dask", client=client)
    assert table(path) == serial_table


def test_interrupted_sweep_keeps_rows_and_resumes(serial_table, tmp_path):
    path = tmp_path / "r.csv"
    seen = []

    def stop_after_three(row):
        seen.append(row)
        if len(seen) == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(tiny(), path, executor="serial", on_row=stop_after_three)
    kept = load_results(path)
    assert len(kept) == 3
    new = run_sweep(tiny(), path, executor="serial")
    assert len(new) == 13                    # only the missing runs
    assert table(path) == serial_table       # no duplicates, same numbers
    assert run_sweep(tiny(), path, executor="serial") == []  # nothing left
    with path.open(newline="") as fh:
        assert tuple(next(csv.reader(fh))) == COLUMNS  # one header


def test_limit_then_resume_with_another_executor(serial_table, tmp_path):
    path = tmp_path / "l.csv"
    assert len(run_sweep(tiny(), path, executor="serial", limit=5)) == 5
    run_sweep(tiny(), path, executor="process", max_workers=2)
    assert table(path) == serial_table


def test_failed_run_is_a_row_not_a_crash(tmp_path):
    cfg = tiny(sizes=[400], methods=["leccese"], seeds=[1],
               presets={"cramped": {"spawn": {"r_min": 1.0, "r_max": 3.0}}})
    rows = run_sweep(cfg, tmp_path / "f.csv", executor="serial")
    assert len(rows) == 1 and rows[0]["status"].startswith("error: ValueRangeError")
    assert rows[0]["final_mean_distance"] == ""


def test_options_are_checked(tmp_path):
    with pytest.raises(OptionError, match="executor"):
        run_sweep(tiny(), tmp_path / "x.csv", executor="threads")
    with pytest.raises(OptionError, match="scheduler"):
        run_sweep(tiny(), tmp_path / "x.csv", executor="dask")
    with pytest.raises(OptionError, match="unknown option"):
        SweepConfig.from_dict({"seeds": [1], "sizes": [5], "base": BASE, "sead": 3})
    with pytest.raises(OptionError, match="unknown option"):
        tiny(presets={"bad": {"gazi_passino": {"q": 1}}})
    with pytest.raises(OptionError, match="methods"):
        tiny(methods=["sign_only", "vicsek"])


def test_missing_dask_names_the_extra(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "dask.distributed", None)
    with pytest.raises(ImportError, match=r"robotarium-agg\[dask\]"):
        run_sweep(tiny(), tmp_path / "x.csv", executor="dask", scheduler="tcp://127.0.0.1:1")


def test_changed_duration_or_dt_is_not_resumed_from_old_rows(serial_table, tmp_path):
    """Resume keys rows by a hash of the full config: other dt / duration -> new rows."""
    path = tmp_path / "h.csv"
    run_sweep(tiny(seeds=[1], methods=["sign_only"]), path, executor="serial")
    assert len(load_results(path)) == 2
    assert run_sweep(tiny(seeds=[1], methods=["sign_only"]), path, executor="serial") == []
    longer = dict(BASE, duration=7.0)
    new = run_sweep(tiny(seeds=[1], methods=["sign_only"], base=longer), path,
                    executor="serial")
    assert len(new) == 2
    finer = dict(BASE, dt=0.04)
    assert len(run_sweep(tiny(seeds=[1], methods=["sign_only"], base=finer), path,
                         executor="serial")) == 2
    hashes = [r["config_hash"] for r in load_results(path)]
    assert len(set(hashes)) == 6 and all(len(h) == 16 for h in hashes)


_SIGINT_SCRIPT = r"""
import signal, sys, time
# a process started in the background by a non-interactive shell inherits SIGINT ignored, and
# Python then keeps it ignored: restore Ctrl-C's default so the test does not depend on that
signal.signal(signal.SIGINT, signal.default_int_handler)
from robotarium_agg import cli
from robotarium_agg.studies import sweep
if "--cli-sigterm" in sys.argv:
    signal.signal(signal.SIGTERM, cli._terminated)   # as robotarium-agg installs it
real = sweep.run_one
def run_one(r):          # the first run is real and quick; every other one would take 10 min
    if r.seed != 1 or r.method != "sign_only":
        time.sleep(600)
    return real(r)
sweep.run_one = run_one
cfg = sweep.SweepConfig.from_dict({"seeds": [1, 2, 3], "sizes": [10], "methods": ["sign_only"],
    "base": %r})
try:
    sweep.run_sweep(cfg, sys.argv[1], executor="process", max_workers=2)
except KeyboardInterrupt:
    sys.exit(130)
"""


def _session_members(sid: int) -> list[int]:
    """Live (non-zombie) processes of session ``sid`` (Linux /proc; empty elsewhere)."""
    from pathlib import Path
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[3]) == sid and fields[0] != "Z":
            out.append(int(stat.parent.name))
    return out


def _sweep_until_first_row(path, *extra, **popen):
    """Start the interrupt script's sweep in its own session; return once it wrote a row."""
    import subprocess
    import time
    proc = subprocess.Popen([sys.executable, "-c", _SIGINT_SCRIPT % (BASE,), str(path), *extra],
                            start_new_session=True, **popen)
    hang_guard = time.monotonic() + 120   # a watchdog against a hung child, not a speed check
    while len(load_results(path)) < 1:
        if proc.poll() is not None or time.monotonic() > hang_guard:
            proc.kill()
            raise AssertionError("the sweep wrote no row")
        time.sleep(0.2)
    return proc


@pytest.mark.skipif(sys.platform == "win32", reason="SIGINT to a child process")
def test_sigint_stops_the_process_pool_and_keeps_finished_rows(tmp_path):
    """Ctrl-C during a process-pool sweep terminates the running workers instead of waiting for
    them (they would sleep 600 s): when the sweep has exited with 130, no worker of its session
    is left, and the finished row stays. The 60 s timeout only guards against a hang."""
    import os
    import signal
    path = tmp_path / "int.csv"
    proc = _sweep_until_first_row(path)
    try:
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=60) == 130
        if sys.platform.startswith("linux"):
            assert _session_members(proc.pid) == []  # the sleeping workers were terminated
    finally:
        if _session_members(proc.pid) or proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)  # the parent and any worker it left behind
    rows = load_results(path)
    assert len(rows) == 1 and rows[0]["status"] == "ok" and rows[0]["seed"] == "1"


@pytest.mark.skipif(sys.platform == "win32", reason="process groups")
def test_sigterm_to_the_whole_group_stops_quietly_and_keeps_finished_rows(tmp_path):
    """``pkill -f`` / a job scheduler signals the parent and the forked workers alike: the
    workers end without a traceback (they do not inherit the CLI's KeyboardInterrupt handler),
    the parent exits 130 and the finished row stays."""
    import os
    import signal
    import subprocess
    import time
    path = tmp_path / "term.csv"
    proc = _sweep_until_first_row(path, "--cli-sigterm", stderr=subprocess.PIPE, text=True)
    try:
        time.sleep(0.5)  # the two sleeping runs are in the workers now
        os.killpg(proc.pid, signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
        assert proc.returncode == 130
    finally:
        if proc.poll() is None:
            proc.kill()
    assert "Traceback" not in err, err
    rows = load_results(path)
    assert len(rows) == 1 and rows[0]["status"] == "ok"


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")
def test_interrupts_are_taken_only_at_the_pool_loop_safe_points():
    """Inside the pool loop, Ctrl-C sets a flag (no KeyboardInterrupt inside concurrent.futures'
    locks, which could leave a lock held and hang the exit); check() raises it; the previous
    handler is restored; an ignored SIGTERM stays ignored."""
    import os
    import signal

    from robotarium_agg.studies.sweep import _DeferredInterrupts
    old_term = signal.signal(signal.SIGTERM, signal.SIG_IGN)
    old_int = signal.signal(signal.SIGINT, signal.default_int_handler)  # whatever was inherited
    try:
        with _DeferredInterrupts() as d:
            os.kill(os.getpid(), signal.SIGINT)   # would raise here without the deferral
            assert d.signum == signal.SIGINT
            with pytest.raises(KeyboardInterrupt):
                d.check()
            assert signal.getsignal(signal.SIGTERM) == signal.SIG_IGN
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    finally:
        signal.signal(signal.SIGTERM, old_term)
        signal.signal(signal.SIGINT, old_int)


def _die_on_two(x: int) -> int:
    """A pool task that kills its own worker process on item 2 (the OOM killer, a stray kill)."""
    import os
    import signal
    if x == 2:
        os.kill(os.getpid(), signal.SIGKILL)
    return x


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")
def test_a_worker_killed_alone_is_a_typed_error_after_the_finished_results():
    """A worker that dies without a result is WorkerLostError (exit 1 from the CLI, one line),
    not concurrent.futures' BrokenProcessPool traceback; what finished first was yielded."""
    from robotarium_agg.cli import EXIT_UNCLEAN, REFUSED
    from robotarium_agg.core.errors import WorkerLostError
    from robotarium_agg.studies.sweep import process_results
    got = []
    with pytest.raises(WorkerLostError, match="run the same command again to resume"):
        for r in process_results(_die_on_two, [0, 1, 2, 3], max_workers=1):
            got.append(r)
    assert got == [0, 1]
    assert issubclass(WorkerLostError, REFUSED) and EXIT_UNCLEAN == 1
