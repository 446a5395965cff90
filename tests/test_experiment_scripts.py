"""The experiment scripts (experiments/) follow the package's CLI conventions: a user error is
one line and exit 2, a used --out folder is refused without --overwrite (two runs never mix),
and a run ends with a short summary while every metric goes to metrics.json."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

PAPER = Path(__file__).resolve().parents[1] / "experiments" / "paper"
sys.path.insert(0, str(PAPER))
import fig5_lyapunov  # noqa: E402
import fig7_comparison  # noqa: E402
import sweep as sweep_script  # noqa: E402
from _common import cli  # noqa: E402

FAST = {"duration": 2.0}


def _fig5(argv):
    def runner(**kw):
        return fig5_lyapunov.run(overrides=FAST, **kw)
    return cli("fig5_lyapunov", PAPER / "fig5_lyapunov.json", runner, argv)


def _one_error_line(capsys):
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1, err
    assert "Traceback" not in err[0]
    return err[0]


@pytest.mark.parametrize("content, needle", [
    ('{"n_agents": 10.7}', "key 'n_agents': expected an integer, got 10.7"),
    ('{"n_agents": 10,', "expected valid JSON"),
    ('{"bogus": 1}', "unknown key(s) ['bogus']"),
])
def test_bad_config_is_one_line_exit_2(tmp_path, capsys, content, needle):
    cfg = tmp_path / "cfg.json"
    cfg.write_text(content)
    assert _fig5(["--config", str(cfg), "--out", str(tmp_path / "o")]) == 2
    line = _one_error_line(capsys)
    assert line.startswith("fig5_lyapunov: ConfigError: ") and needle in line
    assert not (tmp_path / "o").exists()


def test_missing_config_and_negative_seed(tmp_path, capsys):
    assert _fig5(["--config", str(tmp_path / "nope.json"), "--out", str(tmp_path / "o")]) == 2
    assert "expected an existing JSON config file" in _one_error_line(capsys)
    assert _fig5(["--seed", "-1", "--out", str(tmp_path / "o")]) == 2
    assert "argument --seed: expected an integer >= 0, got '-1'" in _one_error_line(capsys)


def test_debug_shows_the_traceback(tmp_path, capsys):
    cfg = tmp_path / "cfg.json"
    cfg.write_text('{"n_agents": 1.5}')
    assert _fig5(["--config", str(cfg), "--out", str(tmp_path / "o"), "--debug"]) == 2
    assert "Traceback" in capsys.readouterr().err


def test_summary_is_short_and_metrics_go_to_the_file(tmp_path, capsys):
    out = tmp_path / "o"
    assert _fig5(["--out", str(out), "--quiet"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert 2 <= len(lines) <= 15
    assert lines[0].startswith("fig5_lyapunov: complete, seed 1, 2 s simulated")
    assert lines[-1].startswith(f"files: {out}/metrics.json")
    m = json.loads((out / "metrics.json").read_text())
    assert m["complete"] is True and "run" in m
    assert f"  n_agents: {m['n_agents']}" in lines


def test_used_out_is_refused_then_overwritten_as_a_whole(tmp_path, capsys):
    out = tmp_path / "o"
    assert _fig5(["--out", str(out), "--quiet"]) == 0
    (out / "stale.png").write_bytes(b"old")
    before = (out / "metrics.json").read_text()
    capsys.readouterr()
    assert _fig5(["--out", str(out), "--quiet", "--seed", "2"]) == 2
    assert "pass --overwrite" in _one_error_line(capsys)
    assert (out / "metrics.json").read_text() == before  # untouched
    assert _fig5(["--out", str(out), "--quiet", "--seed", "2", "--overwrite"]) == 0
    assert not (out / "stale.png").exists()  # replaced as a whole, never mixed
    assert json.loads((out / "metrics.json").read_text())["run"]["seed"] == 2
    assert not list(tmp_path.glob(".o.*"))  # no staging folder left behind


def test_fig7_and_sweep_options_are_checked(tmp_path, capsys):
    assert fig7_comparison.main(["--sizes", "0", "--out", str(tmp_path / "f")]) == 2
    assert "argument --sizes: expected an integer >= 1, got '0'" in _one_error_line(capsys)
    assert fig7_comparison.main(["--replot", "--out", str(tmp_path / "none")]) == 2
    assert "--replot: expected" in _one_error_line(capsys)
    assert sweep_script.main(["--max-workers", "0"]) == 2
    assert "argument --max-workers: expected an integer >= 1, got '0'" in _one_error_line(capsys)
    bad = tmp_path / "s.json"
    bad.write_text('{"seeds": [1], "sizes": [10.5]}')
    assert sweep_script.main(["--config", str(bad), "--out", str(tmp_path / "s.csv")]) == 2
    assert _one_error_line(capsys).startswith("sweep: ConfigError: ")
