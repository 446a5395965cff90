"""The preflight: static checks (with Python 3.10 itself), then rps v2's own counters decide.

Static tests need a Python 3.10 (the testbed venv's, or pyenv's 3.10.13) and skip without one.
Tests marked ``testbed`` run files in the testbed venv (``$ROBOTARIUM_AGG_TESTBED_PYTHON`` or
``.venv-testbed``; ``.ci/run`` builds it) and skip without it. The v1 refusal runs the runner
under this interpreter, whose rps is the PyPI v1 simulator in CI.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

from robotarium_agg.core.errors import PreflightError
from robotarium_agg.io.runlog import RunLog
from robotarium_agg.testbed.preflight import (
    _verdict,
    preflight,
    run_in_testbed,
    static_checks,
)
from robotarium_agg.testbed.preflight import testbed_python as find_testbed_python
from robotarium_agg.testbed.returned import process_returned
from robotarium_agg.testbed.submission import SubmitOptions, render


def _py310() -> str | None:
    tb = find_testbed_python()
    if tb and Path(tb).exists():
        return tb
    root = os.environ.get("PYENV_ROOT", os.path.expanduser("~/.pyenv"))
    cand = Path(root) / "versions" / "3.10.13" / "bin" / "python3.10"
    return str(cand) if cand.exists() else shutil.which("python3.10")


PY310 = _py310()
TESTBED = find_testbed_python()
needs310 = pytest.mark.skipif(PY310 is None, reason="no Python 3.10 here")
needs_testbed = pytest.mark.skipif(TESTBED is None or not Path(TESTBED).exists(),
                             reason="no testbed venv (hardware/testbed-env.sh .venv-testbed)")


@pytest.fixture(scope="module")
def good_text() -> str:
    return render(SubmitOptions("ring", n=6, duration=30.0))[0]


@pytest.fixture
def sub(tmp_path, good_text) -> Path:
    d = tmp_path / "sub"
    d.mkdir()
    (d / "experiment.py").write_text(good_text)
    return d


def _edit(d: Path, old: str, new: str, count: int = 1) -> None:
    p = d / "experiment.py"
    s = p.read_text()
    assert old in s, old
    p.write_text(s.replace(old, new, count))


def _set(d: Path, name: str, value: str) -> None:
    p = d / "experiment.py"
    s, k = re.subn(rf"^{name} = .*$", f"{name} = {value}", p.read_text(), count=1, flags=re.M)
    assert k == 1
    p.write_text(s)


@needs310
def test_generated_file_is_statically_clean(sub):
    reasons, consts = static_checks(sub, python=PY310)
    assert reasons == []
    assert consts["N"] == 6 and np.asarray(consts["INITIAL_POSES"]).shape == (3, 6)


@needs310
@pytest.mark.parametrize("code, needle", [
    ("import cvxpy\n", "ForeignImport"),
    ("from osqp import OSQP\n", "ForeignImport"),
    ("from robotarium_agg.core import gains\n", "ForeignImport"),
    ("import tomllib\n", "Python311Feature"),
    ("from typing import Self\n", "Python311Feature"),
    ("try:\n    pass\nexcept* ValueError:\n    pass\n", "Python311Syntax"),
    ("type Point = tuple[float, float]\n", "Python311Syntax"),
])
def test_static_refusals(sub, code, needle):
    _edit(sub, "\ndef main():", "\n" + code + "\n\ndef main():")
    reasons, _ = static_checks(sub, python=PY310)
    assert any(r.startswith(needle) for r in reasons), reasons


@needs310
def test_static_refusals_of_the_form_numbers(sub):
    _set(sub, "N", "21")
    assert any(r.startswith("TooManyRobots") for r in static_checks(sub, python=PY310)[0])
    _set(sub, "N", "6")
    _set(sub, "ESTIMATED_DURATION", "100.0")
    assert any(r.startswith("UnderestimatedDuration") for r in static_checks(sub,
                                                                             python=PY310)[0])
    _set(sub, "DURATION", "700.0")
    _set(sub, "ESTIMATED_DURATION", "940.0")
    assert any(r.startswith("ExceededDuration") for r in static_checks(sub, python=PY310)[0])


@needs310
def test_the_obstacles_drive_in_budget_is_checked(sub):
    """obstacles' drive-in took 97-526 s (rps v2's random charger slots): its file declares
    DURATION + 600 s, and the preflight refuses one that declares only DURATION + 240 s."""
    from robotarium_agg.robotarium.experiment import DRIVE_IN_ESTIMATE, drive_in_budget

    text, sc = render(SubmitOptions("obstacles"))
    assert drive_in_budget("obstacles") == 600.0 and drive_in_budget("ring") == DRIVE_IN_ESTIMATE
    assert f"ESTIMATED_DURATION = {sc.duration + 600.0}" in text
    (sub / "experiment.py").write_text(text)
    assert static_checks(sub, python=PY310)[0] == []
    _set(sub, "ESTIMATED_DURATION", repr(sc.duration + DRIVE_IN_ESTIMATE))
    reasons = static_checks(sub, python=PY310)[0]
    assert any(r.startswith("UnderestimatedDuration") and "600" in r for r in reasons), reasons


@needs310
def test_static_refusal_of_unreachable_ics(sub):
    p = sub / "experiment.py"
    s = p.read_text()
    a = s.index("INITIAL_POSES = np.array(")
    b = s.index("])", a) + 2
    p.write_text(s[:a] + "INITIAL_POSES = np.array([[0.0, 0.1, 0.5, 0.9, -0.5, -0.9], "
                 "[0.0, 0.0, 0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]])" + s[b:])
    reasons = static_checks(sub, python=PY310)[0]
    assert any("UnreachableInitialConditions" in r and "apart" in r for r in reasons), reasons


def test_without_python310_nothing_is_certified(sub):
    reasons, _ = static_checks(sub, python=None)
    assert reasons and reasons[0].startswith("NoPython310")


def test_report_names_the_checked_file_by_its_hash(sub, tmp_path):
    main = sub / "experiment.py"
    try:  # static checks only; refused (NoPython310) where no testbed venv exists
        preflight(sub, run=False, report_path=tmp_path / "r.json")
    except PreflightError:
        pass
    rep = json.loads((tmp_path / "r.json").read_text())
    assert rep["files"] == {"experiment.py": hashlib.sha256(main.read_bytes()).hexdigest()}


@pytest.mark.rps
def test_refuses_to_certify_under_v1(sub):
    pytest.importorskip("rps.robotarium")
    res = run_in_testbed(sub / "experiment.py", python=sys.executable, duration=1.0,
                         skip_init=True, timeout=300)
    if res["rps"]["rps_version"] != "v1":
        pytest.skip("this interpreter has rps v2")
    reasons = _verdict({"N": 6}, res)
    assert len(reasons) == 1 and reasons[0].startswith("NotCertified") and "v1" in reasons[0]


@needs_testbed
@pytest.mark.testbed
@pytest.mark.slow
def test_clean_file_passes_and_counters_agree(sub, tmp_path):
    rep = preflight(sub, duration=3.0, skip_init=True, report_path=tmp_path / "r.json")
    assert rep["accepted"] and rep["counters_agree"] is True
    assert rep["rps"]["errors"] == {} and rep["rps"]["debug_called"]
    assert rep["ours"]["steps"] == rep["rps"]["iterations"] == 91
    assert rep["testbed_software"]["python"].startswith("3.10.")


@needs_testbed
@pytest.mark.testbed
@pytest.mark.slow
def test_a_fake_clean_summary_does_not_pass_a_colliding_file(sub):
    # two robots driven straight at each other; the file prints a clean summary of its own
    p = sub / "experiment.py"
    s = p.read_text()
    a = s.index("INITIAL_POSES = np.array(")
    b = s.index("])", a) + 2
    s = s[:a] + "INITIAL_POSES = np.array([[-0.4, 0.4], [0.0, 0.0], [0.0, 3.141593]])" + s[b:]
    s = re.sub(r"^N = .*$", "N = 2", s, count=1, flags=re.M)
    s = s.replace("        r.set_velocities(np.arange(N), dxu)",
                  "        dxu = np.array([[0.1, 0.1], [0.0, 0.0]])\n"
                  "        r.set_velocities(np.arange(N), dxu)")
    s = s.replace("    r.debug()", "    print('AGG-SUMMARY {\"collisions\": 0}')\n"
                  "    print('No errors or warnings in your simulation!')\n    r.debug()")
    p.write_text(s)
    with pytest.raises(PreflightError, match="RobotsTooClose: rps counted") as ei:
        preflight(sub, duration=6.0, skip_init=True)
    assert "CountersDisagree" not in str(ei.value)


@needs_testbed
@pytest.mark.testbed
@pytest.mark.slow
def test_a_file_that_never_calls_debug_is_refused(sub):
    _edit(sub, "    r.debug()", "    pass")
    with pytest.raises(PreflightError, match="DebugNotCalled"):
        preflight(sub, duration=1.0, skip_init=True)


@needs_testbed
@pytest.mark.testbed
@pytest.mark.slow
def test_a_dynamic_foreign_import_is_refused_at_run_time(sub):
    _edit(sub, "    headless = ", "    __import__('cvx' + 'py')\n    headless = ")
    with pytest.raises(PreflightError, match="ForeignImport: the run tried to import"):
        preflight(sub, duration=1.0, skip_init=True)


@needs_testbed
@pytest.mark.testbed
@pytest.mark.slow
def test_drive_in_runs_and_is_counted(tmp_path):
    d = tmp_path / "s"
    d.mkdir()
    (d / "experiment.py").write_text(render(SubmitOptions("ring", n=3, duration=2.0))[0])
    rep = preflight(d)
    assert rep["rps"]["drive_in_iterations"] > 100
    assert rep["ours"]["steps"] == rep["rps"]["iterations"] - rep["rps"]["drive_in_iterations"]


# ------------------------------------------------------------------------------------------
# returned data
# ------------------------------------------------------------------------------------------

def _returned(tmp_path: Path, steps: int = 50, chunk: int = 10) -> Path:
    d = tmp_path / "returned"
    d.mkdir()
    n = 3
    meta = dict(scenario="ring", method="signs", target=[0.0, 0.0], R_th=0.5,
                gains={"R_th": 0.5}, obstacles=[])
    log = RunLog(d, meta=meta, chunk_steps=chunk, prefix="agg_")
    rng = np.random.default_rng(0)
    for k in range(steps):
        poses = np.vstack([rng.uniform(-1, 1, (2, n)) * [[1.4], [0.8]], np.zeros((1, n))])
        dxu = np.zeros((2, n))
        log.append(t=k * 0.033, poses=poses, mode=np.zeros(n, np.int8), nominal=dxu,
                   saturated=dxu, sent=dxu)
    log.close(completed=True)
    return d


def test_returned_reads_what_a_cut_short_run_left(tmp_path):
    d = _returned(tmp_path)
    # the run was cut: the last chunk half written, meta still says "not completed"
    last = d / "agg_chunk_00004.npz"
    last.write_bytes(last.read_bytes()[:200])
    # NaN poses in another chunk
    z = dict(np.load(d / "agg_chunk_00002.npz"))
    z["poses"][3, 0, 1] = np.nan
    np.savez(d / "agg_chunk_00002.npz", **z)
    (d / "log.txt").write_text('AGG-SUMMARY {"scenario": "ring", "ste')
    # the reader warns once about what it skipped (and keeps reading)
    with pytest.warns(RuntimeWarning, match=r"skipped 2 unreadable chunk\(s\)"):
        m = process_returned(d, tmp_path / "out", plots=True, animation="run.gif")
    probs = " | ".join(m["problems"])
    assert "agg_chunk_00004.npz: unreadable" in probs
    assert "agg_chunk_00002.npz: 1 step(s) with NaN/inf poses" in probs
    assert "log.txt: truncated AGG-SUMMARY line" in probs
    assert m["steps"] == 30                   # chunks 0, 1, 3 of 10 steps each
    for f in ("metrics.json", "trajectories.png", "aggregation.png", "run.gif"):
        assert (tmp_path / "out" / f).is_file(), f


def test_returned_without_any_chunk_names_the_folder(tmp_path):
    d = _returned(tmp_path)
    for p in d.glob("agg_chunk_*.npz"):
        p.unlink()
    from robotarium_agg.core.errors import LogError
    with pytest.raises(LogError, match="no readable agg_chunk"):
        process_returned(d, tmp_path / "out", plots=False)


def _clean_run(drive_in_s: float) -> dict:
    from robotarium_agg.robotarium.platform import TIME_STEP
    inst = {"number_of_robots": 16, "debug_called": True, "errors": {},
            "iterations": round((drive_in_s + 20.0) / TIME_STEP),
            "drive_in_iterations": round(drive_in_s / TIME_STEP), "skip_init": False}
    return {"rps": {"rps_version": "v2", "instances": [inst]}, "ours": {}, "agree": True}


@pytest.mark.parametrize(("drive_in_s", "refused"), [(150.0, False), (341.0, False),
                                                     (430.0, True)])
def test_a_long_drive_in_is_refused_only_where_the_verifier_would_reject(drive_in_s, refused):
    """rps v2's drive-in varies with its random charger slots (97-341 s seen for obstacles):
    over the budget is fine while drive-in + DURATION <= 1.5 x the declared duration."""
    from robotarium_agg.testbed.preflight import _verdict
    consts = {"N": 16, "DURATION": 120.0, "ESTIMATED_DURATION": 360.0}
    reasons = _verdict(consts, _clean_run(drive_in_s))
    assert any(r.startswith("DriveInOverBudget") for r in reasons) is refused, reasons
