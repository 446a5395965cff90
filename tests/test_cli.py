"""The command line's conventions (robotarium_agg/cli.py, docs/cli.md).

One line per user error naming the argument, the expectation and the given value; exit codes
0 clean / 1 refused or unclean / 2 usage / 130 interrupt; the same option names everywhere;
the run summary at most 15 lines.
"""

from __future__ import annotations

import argparse
import json

import pytest

from robotarium_agg import cli
from robotarium_agg.io.cliopts import OPTIONS


def _run(capsys, *argv):
    rc = cli.main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.mark.parametrize("argv, needle", [
    (["run", "ring", "--out", "x", "--seed", "-1"], "--seed: expected an integer >= 0, got '-1'"),
    (["run", "ring", "--out", "x", "--duration", "-5"], "--duration: expected a finite number > 0"),
    (["run", "ring", "--out", "x", "--duration", "nan"], "got 'nan'"),
    (["run", "ring", "--out", ""], "--out: expected a folder path, got ''"),
    (["run", "ring", "--out", "x", "--n", "10.7"], "--n: expected an integer >= 1, got '10.7'"),
    (["run", "ring", "--out", "x", "--n", "0"], "--n: expected an integer >= 1, got '0'"),
    (["run", "ring", "--out", "x", "--method", "foo"], "--method: invalid choice: 'foo'"),
    (["run", "ring", "--out", "x", "--gains", "FAST"], "--gains: invalid choice: 'FAST'"),
    (["run", "ring"], "required: --out"),
    (["run", "nowhere", "--out", "x"], "invalid choice: 'nowhere'"),
    (["nope"], "invalid choice: 'nope'"),
    (["study", "robustness", "--out", "x"], "one of the arguments --quick --full is required"),
    (["study", "robustness", "--quick", "--out", "x", "--seeds", "0"],
     "--seeds: expected an integer >= 1, got '0'"),
    ([], "required: COMMAND"),
    (["run", "ring", "--out", "x", "--bogus"], "unrecognized arguments: --bogus"),
    (["submit", "ring", "--out", "x", "--seed", "1.5"], "--seed: expected an integer >= 0"),
    (["submit", "ring", "--out", "x", "--n", "21"], "n: expected 1..20 robots, got 21"),
    (["gains", "--gains", "nope"], "--gains: invalid choice"),
])
def test_usage_errors_are_one_line_exit_2(capsys, argv, needle):
    rc, _out, err = _run(capsys, *argv)
    assert rc == 2
    assert err.count("\n") == 1, err
    assert needle in err
    assert "Traceback" not in err


def test_out_an_existing_file_is_refused(capsys, tmp_path):
    f = tmp_path / "a_file"
    f.write_text("x")
    rc, _, err = _run(capsys, "run", "ring", "--out", str(f))
    assert rc == 2 and "an existing file" in err and err.count("\n") == 1


def test_agg_error_one_line_and_debug_shows_traceback(capsys, tmp_path):
    (tmp_path / "old.txt").write_text("an earlier run")
    rc, _, err = _run(capsys, "run", "ring", "--out", str(tmp_path))
    assert rc == 2 and err.count("\n") == 1
    assert "--out: expected a new or empty folder" in err and "--overwrite" in err
    rc, _, err = _run(capsys, "run", "ring", "--out", str(tmp_path), "--debug")
    assert rc == 2 and "Traceback" in err


def test_preflight_refusal_exits_1_in_one_line(capsys, tmp_path):
    rc, _, err = _run(capsys, "preflight", str(tmp_path / "none"), "--no-run")
    assert rc == 1 and err.count("\n") == 1 and "MissingMainFile" in err


def test_interrupt_exits_130(capsys, monkeypatch):
    from robotarium_agg.robotarium import cli_gains

    def boom(args):
        raise KeyboardInterrupt
    monkeypatch.setattr(cli_gains, "main", boom)
    rc, _, err = _run(capsys, "gains")
    assert rc == 130 and err.strip().endswith("interrupted")


def test_help_and_version_exit_0(capsys):
    assert _run(capsys, "--help")[0] == 0
    rc, out, _ = _run(capsys, "--version")
    assert rc == 0 and out.startswith("robotarium-agg ")


def test_every_command_registers_and_shares_option_names():
    """Each table line builds; an option a command shares has the shared flag and type."""
    p = cli.build_parser()
    sub = next(a for a in p._actions if isinstance(a, argparse._SubParsersAction))
    assert set(sub.choices) >= {c.split()[0] for c, _, _ in cli.COMMANDS}
    for name, cp in sub.choices.items():
        flags = {s for a in cp._actions for s in a.option_strings}
        assert {"--quiet", "--debug"} <= flags, name
        for opt, (oflags, kw) in OPTIONS.items():
            acts = [a for a in cp._actions if a.dest == opt]
            for a in acts:
                assert tuple(a.option_strings[:len(oflags)]) == oflags, (name, opt)
                if "type" in kw:
                    assert a.type is kw["type"], (name, opt)


def test_gains_preset_alias(capsys):
    rc, out, _ = _run(capsys, "gains", "--preset", "TABLE_I_TESTBED")
    rc2, out2, _ = _run(capsys, "gains", "--gains", "TABLE_I_TESTBED")
    assert rc == rc2 == 0 and out == out2 and out.startswith("TABLE_I_TESTBED:")
    # core/latency.py, (9) under k steps of latency, v 0.1 m/s, lam 0.14, d_c - d_phi = 0.1 m:
    # continuous 0.1 - 0.01/0.14 - 0.2 k dt > 0 up to k = 4 at 0.033 s, 2 at 0.05 s; sampled
    # 0.1 - 0.01/0.14 - 0.2 (k + 1) dt - 0.1 dt > 0 up to k = 2 at 0.033 s, 1 at 0.05 s
    assert ("dt = 0.033 s (the Robotarium's step): (9) holds up to k = 2 sampled, up to k = 4 "
            "in continuous time") in out
    assert "dt = 0.05 s (the open-plane study's): (9) holds up to k = 1 sampled, up to k = 2" in out
    assert "under k =" not in out


def test_gains_latency_prints_the_lam_that_9_needs(capsys):
    # TABLE_I_SIMULATION (v 2, d_c - d_phi 2 m), k = 9 at dt = 0.05 s: sampled, the delay alone
    # closes 2 * 2 * 10 * 0.05 + 0.1 = 2.1 m; continuous 4 / (2 - 1.8) = 20 m/s^2
    rc, out, _ = _run(capsys, "gains", "--gains", "TABLE_I_SIMULATION", "--latency", "9")
    assert rc == 0
    assert ("(9) under k = 9 steps at dt = 0.05 s (the open-plane study's): no lam (the delay "
            "alone closes d_c - d_phi) sampled, lam > 20 m/s^2 in continuous time; "
            "TABLE_I_SIMULATION has lam = 2.1 m/s^2") in out


@pytest.mark.rps
@pytest.mark.parametrize("method", [
    "paper",
    # the barrier's QP every step: CI runs it in the slow subset
    pytest.param("barrier", marks=[pytest.mark.slow, pytest.mark.ci_slow])])
def test_run_short_summary_and_exit_code(capsys, tmp_path, method):
    pytest.importorskip("rps")
    out_dir = tmp_path / "r"
    rc, out, err = _run(capsys, "run", "ring", "--out", str(out_dir), "--n", "6",
                        "--duration", "3", "--method", method, "--skip-init")
    lines = out.strip().splitlines()
    assert 3 <= len(lines) <= 15, out
    rep = json.loads((out_dir / "verifier_report.json").read_text())
    m = json.loads((out_dir / "metrics.json").read_text())
    assert m["n"] == 6 and m["method"] == method
    assert rc == (0 if rep["accepted"] else 1)
    assert lines[0].startswith("CLEAN" if rep["accepted"] else "UNCLEAN")
    assert f"{m['inside_count']}/6" in out
    assert "series" not in out and err == ""  # piped (captured): no progress bar
    # --quiet: the verdict line only
    rc, out, _ = _run(capsys, "run", "ring", "--out", str(out_dir), "--overwrite", "--n", "6",
                      "--duration", "3", "--method", method, "--skip-init", "--quiet")
    assert len(out.strip().splitlines()) == 1


@pytest.mark.rps
def test_interrupted_run_never_mixes_with_the_old_one(capsys, tmp_path, monkeypatch):
    """A second run, interrupted in a used folder (--overwrite), leaves only its own files:
    the partial log and metrics rebuilt from it (complete: false); no old verifier report."""
    pytest.importorskip("rps")
    from robotarium_agg.robotarium import adapter
    out_dir = tmp_path / "r"
    base = ["run", "ring", "--out", str(out_dir), "--n", "4", "--skip-init"]
    assert _run(capsys, *base, "--duration", "2")[0] in (0, 1)
    assert (out_dir / "verifier_report.json").exists()
    real_step, calls = adapter.AggregationAdapter.step, []

    def step(self):
        calls.append(1)
        if len(calls) == 250:
            raise KeyboardInterrupt
        return real_step(self)
    monkeypatch.setattr(adapter.AggregationAdapter, "step", step)
    rc, _, err = _run(capsys, *base, "--duration", "20", "--overwrite")
    assert rc == 130 and "INCOMPLETE" in err
    assert sorted(p.name for p in out_dir.iterdir()) == ["log", "metrics.json"]
    m = json.loads((out_dir / "metrics.json").read_text())
    assert m["complete"] is False and "interrupted" in m["reason"]
    assert m["steps"] == 249  # the log is flushed on the interrupt: every finished step
    assert [p.name for p in tmp_path.iterdir()] == ["r"]  # no staging folder left behind


@pytest.mark.parametrize("extra", [[], ["--overwrite"]])
def test_overwrite_refuses_a_folder_of_other_files(capsys, tmp_path, extra):
    (tmp_path / "thesis.tex").write_text("do not delete")
    rc, _, err = _run(capsys, "run", "ring", "--out", str(tmp_path), *extra)
    assert rc == 2 and err.count("\n") == 1 and (tmp_path / "thesis.tex").exists()


def test_show_without_a_display_is_refused_in_one_line(capsys, tmp_path, monkeypatch):
    import matplotlib
    monkeypatch.setattr(matplotlib, "get_backend", lambda: "agg")
    rc, _, err = _run(capsys, "run", "ring", "--out", str(tmp_path / "s"), "--show")
    assert rc == 2 and err.count("\n") == 1
    assert "--show: expected an interactive matplotlib backend" in err and "MPLBACKEND" in err
    assert not (tmp_path / "s").exists()


def test_duration_beyond_the_testbed_limit_is_refused(capsys, tmp_path):
    rc, _, err = _run(capsys, "run", "ring", "--out", str(tmp_path / "d"), "--duration", "1e9")
    assert rc == 2 and "--duration: expected at most 900 s" in err and err.count("\n") == 1


@pytest.mark.rps
@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_signal_mid_run_keeps_partial_results(tmp_path, sig):
    """A real signal to a running `robotarium-agg run`: exit 130, partial log and metrics."""
    pytest.importorskip("rps")
    import signal
    import subprocess
    import sys
    import time
    out = tmp_path / "r"
    code = ("import signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
            "from robotarium_agg.cli import main; sys.exit(main(sys.argv[1:]))")
    proc = subprocess.Popen([sys.executable, "-c", code, "run", "ring", "--out", str(out),
                             "--n", "4", "--duration", "600", "--skip-init"],
                            stderr=subprocess.PIPE, text=True)
    try:
        hang_guard = time.monotonic() + 120   # a watchdog against a hung child, not a speed check
        while not any(tmp_path.glob(".r.partial-*/log/chunk_00000.npz")):
            assert proc.poll() is None, "the run ended before writing its first log chunk"
            if time.monotonic() > hang_guard:
                pytest.fail("no log chunk written: the child hangs")
            time.sleep(0.2)
        proc.send_signal(getattr(signal, sig))
        assert proc.wait(timeout=60) == 130
    finally:
        if proc.poll() is None:
            proc.kill()
    assert "INCOMPLETE" in proc.stderr.read()
    m = json.loads((out / "metrics.json").read_text())
    assert m["complete"] is False and m["steps"] >= 200
