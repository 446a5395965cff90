"""One-file submissions: generated from the package's source, the package's law, refused folders.

* every committed ``hardware/*/experiment.py`` is what the generator writes now, and its
  committed preflight report (rps v2, Python 3.10, drive-in) is clean and for that very file;
* the generated loop gives bit for bit the run of the package's own adapter on the same world;
* the copies are the package's definitions (a change in core/ changes the file);
* ``submit`` never writes into a folder that is not its own previous output.
"""

from __future__ import annotations

import ast
import hashlib
import json
import math
import os
import subprocess
import sys
import types
from pathlib import Path

import numpy as np
import pytest

from robotarium_agg.baselines.barrier.dual_newton import DenseBarrier
from robotarium_agg.baselines.barrier.unicycle import (
    projected_points,
    si_to_uni_velocities,
    uni_to_si_velocities,
)
from robotarium_agg.core.errors import OptionError, ValueRangeError
from robotarium_agg.robotarium.adapter import AggregationAdapter
from robotarium_agg.robotarium.barrier_method import BarrierPolicy, BarrierRunner
from robotarium_agg.robotarium.platform import ARENA, GTERNAL
from robotarium_agg.robotarium.scenarios import make_scenario
from robotarium_agg.testbed import extract as X
from robotarium_agg.testbed.preflight import testbed_python as find_testbed_python
from robotarium_agg.testbed.submission import METHODS, SubmitOptions, build_scenario, render
from robotarium_agg.testbed.submit import check_out_dir, submit

ROOT = Path(__file__).resolve().parents[1]
HARDWARE = ROOT / "hardware"
COMMITTED = sorted(p.parent for p in HARDWARE.glob("*/submission.json"))
#: DenseBarrier vs rps v2's cvxopt barrier with tolerances 1e-10, m/s (measured up to 4.2e-6 on
#: ring-trajectory states, where cvxopt's interior point is least accurate; 5e-8 on random ones).
RPS_V2_TOL = 2e-5


def _sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def test_there_is_a_submission_per_scenario_and_the_barrier_baseline():
    names = {p.name for p in COMMITTED}
    assert {"ring", "path_markers", "obstacles", "ring_barrier"} <= names
    assert not (HARDWARE / "bundles").exists()
    for d in COMMITTED:
        man = json.loads((d / "submission.json").read_text())
        assert sorted(p.name for p in d.iterdir() if p.name != "__pycache__") == sorted(
            [*man["files"], "submission.json"])


@pytest.mark.parametrize("d", COMMITTED, ids=lambda p: p.name)
def test_committed_file_is_what_the_generator_writes_now(d: Path):
    man = json.loads((d / "submission.json").read_text())
    o = SubmitOptions(**man["options"])
    text, sc = render(o)
    assert (d / "experiment.py").read_text() == text, (
        f"regenerate: {o.command()} --out hardware/{d.name}")
    assert man["files"]["experiment.py"] == _sha(d / "experiment.py")
    assert man["form"]["number_of_robots"] == sc.n


@pytest.mark.parametrize("d", COMMITTED, ids=lambda p: p.name)
def test_committed_report_is_clean_for_this_file(d: Path):
    man = json.loads((d / "submission.json").read_text())
    if "preflight_report.json" not in man["files"]:
        pytest.skip(f"hardware/{d.name} was committed without a preflight report")
    rep = json.loads((d / "preflight_report.json").read_text())
    assert man["files"]["preflight_report.json"] == _sha(d / "preflight_report.json")
    # the report is for this very file (a regenerated file makes it stale) and its full run
    assert rep["files"] == {"experiment.py": _sha(d / "experiment.py")}, (
        f"stale report: {man['command']} --out hardware/{d.name}")
    assert rep["controller_seconds"] == man["form"]["controller_seconds"]
    assert rep["accepted"] is True and rep["reasons"] == []
    assert rep["ran"] is True and rep["skip_init"] is False        # with the drive-in
    assert rep["testbed_software"] == {"python": "3.10.13", "numpy": "2.2.6", "rps": "v2"}
    assert rep["rps"]["errors"] == {} and rep["rps"]["debug_called"] is True
    assert rep["counters_agree"] is True
    assert rep["rps"]["drive_in_iterations"] > 0
    assert rep["ours"]["steps"] == rep["rps"]["iterations"] - rep["rps"]["drive_in_iterations"]
    assert "No errors or warnings" in rep["rps"]["debug_text"]
    # the duration declared on the form covers the drive-in and the run, under 900 s
    assert rep["rps"]["seconds"] <= rep["declared_duration_seconds"] <= 900


def test_file_is_small_self_contained_and_shows_the_loop():
    text, _ = render(SubmitOptions("ring"))
    tree = ast.parse(text)
    tops = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            tops |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            assert node.level == 0
            tops.add(node.module.split(".")[0])
    assert tops <= {"json", "math", "os", "time", "pathlib", "numpy", "rps", "matplotlib"}
    assert "robotarium_agg" not in tops
    body = text[text.index("def main():"):]
    order = [body.index(s) for s in ("r.get_poses()", "edge_signs(", "switched_law(",
                                     "r.set_velocities(", "r.step()", "r.debug()")]
    assert order == sorted(order)
    assert len(text.splitlines()) < 500


def test_copies_are_the_package_definitions():
    ex = X.extract([("core.controller", "switched_law")])
    assert ex.origins["core.controller"][-1] == "switched_law"
    src = (ROOT / "robotarium_agg" / "core" / "controller.py").read_text()
    node = next(n for n in ast.parse(src).body
                if isinstance(n, ast.FunctionDef) and n.name == "switched_law")
    copied = next(n for n in ast.parse(ex.source).body
                  if isinstance(n, ast.FunctionDef) and n.name == "switched_law")
    # same statements after the docstring (annotations and docstring body dropped only)
    assert [ast.dump(s) for s in node.body[1:]] == [ast.dump(s) for s in copied.body[1:]]
    assert [a.arg for a in node.args.args] == [a.arg for a in copied.args.args]


def test_extract_refuses_what_it_cannot_copy():
    with pytest.raises(ValueRangeError, match="expected a name"):
        X.extract([("core.controller", "no_such_thing")])
    with pytest.raises(ValueRangeError, match="inside a function"):
        X.extract([("core.sensing", "SensorModel")], template_code="_.from_gains")


class _FakeRobotarium:
    """The unicycle Euler step of rps v2 without its drive-in: the same world for both loops."""

    TIME_STEP = 0.033

    def __init__(self, **kw):
        self.poses = np.array(kw["initial_conditions"], dtype=float)
        self.v = np.zeros((2, self.poses.shape[1]))
        self.sent = []

    @property
    def time_step(self):
        return self.TIME_STEP

    def get_poses(self):
        return self.poses.copy()

    def set_velocities(self, ids, v=None):
        self.v = np.array(v if v is not None else ids, dtype=float)
        self.sent.append(self.v.copy())

    def step(self):
        p, (v, w) = self.poses, self.v
        p[0] += self.TIME_STEP * v * np.cos(p[2])
        p[1] += self.TIME_STEP * v * np.sin(p[2])
        p[2] = np.arctan2(np.sin(p[2] + self.TIME_STEP * w), np.cos(p[2] + self.TIME_STEP * w))

    def debug(self):
        print("fake debug")


def _run_with_fake_rps(text: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    """Run a generated file's ``main()`` headless on :class:`_FakeRobotarium`: (ns, log, made)."""
    made = []

    class R(_FakeRobotarium):
        def __init__(self, **kw):
            super().__init__(**kw)
            made.append(self)

    rps = types.ModuleType("rps")
    rr = types.ModuleType("rps.robotarium")
    rr.Robotarium = R
    monkeypatch.setitem(sys.modules, "rps", rps)
    monkeypatch.setitem(sys.modules, "rps.robotarium", rr)
    monkeypatch.setenv("ROBOTARIUM_AGG_HEADLESS", "1")
    monkeypatch.chdir(tmp_path)
    ns: dict = {"__name__": "submission"}
    exec(compile(text, "experiment.py", "exec"), ns)
    ns["main"]()
    from robotarium_agg.io.runlog import load_log
    lg = load_log(tmp_path, prefix="agg_")
    assert lg.problems == [] and lg.meta["completed"] is True
    return ns, lg, made


@pytest.mark.parametrize("scenario, n, enter", [("obstacles", 7, False), ("ring", 9, True),
                                                ("path_markers", 20, False)])
def test_generated_loop_is_the_adapter_bit_for_bit(scenario, n, enter, tmp_path, monkeypatch):
    o = SubmitOptions(scenario, n=n, seed=3, duration=4.0, enter_ring=enter)
    text, sc = render(o)
    ns, lg, made = _run_with_fake_rps(text, tmp_path, monkeypatch)

    world = _FakeRobotarium(initial_conditions=ns["INITIAL_POSES"])  # the file's (6 digits)
    ad = AggregationAdapter(world, sc.gains, sc.n, target=sc.target, obstacles=sc.obstacles,
                            enter_ring=sc.enter_ring)
    recs = [ad.step() for _ in range(len(lg["t"]))]
    np.testing.assert_array_equal(lg["poses"], np.stack([r.poses for r in recs]))
    np.testing.assert_array_equal(lg["mode"], np.stack([r.mode for r in recs]))
    np.testing.assert_array_equal(lg["sent"], np.stack([r.sent for r in recs]))
    np.testing.assert_array_equal(lg["in_fov"], np.stack([r.detail.measurements.in_fov
                                                          for r in recs]))
    assert len(made) == 1 and made[0].poses.tolist() == world.poses.tolist()


@pytest.mark.parametrize("scenario, n, duration", [("ring", 20, 12.0), ("obstacles", 9, 6.0)])
def test_generated_tight_loop_is_the_adapter_with_the_tight_law(scenario, n, duration, tmp_path,
                                                                 monkeypatch):
    """``--method tight``: the file's loop is the adapter driving TightController bit for bit."""
    from robotarium_agg.core.controller import FREE
    from robotarium_agg.core.gains import ROBOTARIUM_GTERNAL
    from robotarium_agg.core.tight_law import CAUTION, TIGHT_GTERNAL, TightController
    from robotarium_agg.robotarium.platform import TESTBED
    o = SubmitOptions(scenario, n=n, seed=2, duration=duration, method="tight",
                      gains="ROBOTARIUM_GTERNAL")
    text, sc = render(o)
    assert "tight_law(" in text
    assert f"near_range, near_half_angle = np.full(N, {TIGHT_GTERNAL.near_range!r})" in text
    ns, lg, _ = _run_with_fake_rps(text, tmp_path, monkeypatch)

    assert sc.gains == ROBOTARIUM_GTERNAL
    world = _FakeRobotarium(initial_conditions=ns["INITIAL_POSES"])
    ctrl = TightController(sc.gains, sc.n, TIGHT_GTERNAL, dt=TESTBED.time_step)
    ad = AggregationAdapter(world, sc.gains, sc.n, target=sc.target, obstacles=sc.obstacles,
                            enter_ring=sc.enter_ring, controller=ctrl)
    recs = [ad.step() for _ in range(len(lg["t"]))]
    np.testing.assert_array_equal(lg["poses"], np.stack([r.poses for r in recs]))
    np.testing.assert_array_equal(lg["sent"], np.stack([r.sent for r in recs]))
    modes = np.stack([r.mode for r in recs])
    np.testing.assert_array_equal(lg["tight_mode"], modes)
    assert (modes == CAUTION).any()           # the run exercises all three of the law's modes
    assert (modes == FREE).any() and (modes == 1).any()
    # the paper's categories in "mode": CAUTION shown as FREE
    np.testing.assert_array_equal(lg["mode"], np.where(modes == CAUTION, FREE, modes))


def test_tight_needs_gains_that_meet_its_conditions():
    from robotarium_agg.core.errors import GainError
    with pytest.raises(GainError, match="near_range"):
        render(SubmitOptions("ring", method="tight", gains="TABLE_I_SIMULATION"))


class _Mapping:
    """rps_compat's uni->si mapping interface over the package's projection functions."""

    def __init__(self, d: float):
        self.d = d

    def states(self, poses):
        return projected_points(poses, self.d)

    def dynamics(self, dxu, poses):
        return uni_to_si_velocities(dxu, poses, self.d)


def test_barrier_file_is_the_barrier_runner_with_the_exact_qp_bit_for_bit(tmp_path, monkeypatch):
    """The barrier file's loop = BarrierPolicy (the package's barrier method) with the numpy
    DenseBarrier in place of rps's cvxopt barrier: same poses and commands, bit for bit; every
    step's QP solved (KKT residual <= 1e-10 m/s), none failed, robots kept apart."""
    o = SubmitOptions("ring", n=20, duration=6.0, method="barrier")
    text, sc = render(o)
    ns, lg, made = _run_with_fake_rps(text, tmp_path, monkeypatch)
    assert np.all(lg["barrier_kkt"] <= 1e-10) and not np.any(lg["barrier_failed"])
    world = _FakeRobotarium(initial_conditions=ns["INITIAL_POSES"])
    d = 0.03
    policy = BarrierPolicy(
        n=sc.n, target=sc.target, v_max=sc.gains.v_max,
        barrier_fn=DenseBarrier(safety_radius=0.18, barrier_gain=150.0,
                                magnitude_limit=sc.gains.v_max / math.cos(math.pi / 8),
                                boundary=ARENA),
        mappings=(_Mapping(d), lambda dxi, poses: si_to_uni_velocities(dxi, poses, d)))
    runner = BarrierRunner(world, policy)
    recs = [runner.step() for _ in range(len(lg["t"]))]
    np.testing.assert_array_equal(lg["poses"], np.stack([r.poses for r in recs]))
    np.testing.assert_array_equal(lg["sent"], np.stack([r.sent for r in recs]))
    assert runner.min_check_distance > GTERNAL.collision_distance
    assert policy.interventions > 0  # the barrier did act
    assert len(made) == 1 and made[0].poses.tolist() == world.poses.tolist()


def test_every_method_file_imports_only_the_testbed_software():
    allowed = {"json", "math", "os", "time", "pathlib", "numpy", "rps", "matplotlib"}
    for method in METHODS:
        text, _ = render(SubmitOptions("ring", method=method))
        tops = set()
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.Import):
                tops |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom):
                tops.add(node.module.split(".")[0])
        assert tops <= allowed, (method, tops - allowed)


@pytest.mark.testbed
@pytest.mark.skipif(find_testbed_python() is None, reason="no testbed venv "
                    "(hardware/testbed-env.sh .venv-testbed)")
def test_barrier_file_matches_rps_v2_cvxopt_in_the_testbed_venv(tmp_path):
    """In the testbed's software (Python 3.10, numpy 2.2, rps 2.1.0): the file's DenseBarrier
    against rps v2's create_si_barrier_certificate_with_boundary with cvxopt's tolerances
    tightened to 1e-10, on ring-trajectory states and random states: within RPS_V2_TOL, and our
    KKT residual <= 1e-10 m/s (bench/bench_submission_barrier.py, --json)."""
    text, _ = render(SubmitOptions("ring", method="barrier"))
    (tmp_path / "experiment.py").write_text(text)
    proc = subprocess.run([find_testbed_python(), "-s", str(ROOT / "bench" / "bench_submission_barrier.py"),
                           str(tmp_path), "--steps", "300", "--check-every", "6", "--random",
                           "40", "--json"], capture_output=True, text=True, timeout=900,
                          check=True, env={**os.environ, "MPLBACKEND": "Agg"})
    res = json.loads(proc.stdout.strip().splitlines()[-1])
    assert res["ours_failures"] == 0 and res["trajectory_max_kkt"] <= 1e-10
    for acc in (res["trajectory_accuracy"], res["random_accuracy"]):
        assert acc["ours_failed"] == 0 and acc["max_kkt"] <= 1e-10
        # cvxopt itself fails on some degenerate states at 1e-10 (then it is no reference)
        assert acc["rps_tight_failed"] <= acc["states"] // 2
        assert acc["max_diff_tight"] <= RPS_V2_TOL, acc


def test_options_are_checked():
    with pytest.raises(ValueRangeError, match=r"1\.\.20"):
        build_scenario(SubmitOptions("ring", n=21))
    with pytest.raises(ValueRangeError, match="drive-in"):
        build_scenario(SubmitOptions("ring", duration=800.0))
    with pytest.raises(OptionError, match="method"):
        build_scenario(SubmitOptions("ring", method="cbf"))
    for name in ("ring", "path_markers", "obstacles"):
        for n in (1, 13, 19, 20):
            for h in ("aim", "random"):
                assert build_scenario(SubmitOptions(name, n=n, headings=h)).n == n
    assert set(METHODS) >= {"signs", "barrier", "tight"}


def test_stop_at_ring_is_the_default_and_headings_are_disclosed():
    stop, _ = render(SubmitOptions("ring"))
    enter, _ = render(SubmitOptions("ring", enter_ring=True))
    assert "ENTER_RING = False" in stop and "ENTER_RING = True" in enter
    aim = make_scenario("ring", seed=1).initial_poses[2]
    rnd = make_scenario("ring", seed=1, headings="random").initial_poses[2]
    assert not np.allclose(aim, rnd)
    assert "--random-headings" in render(SubmitOptions("ring", headings="random"))[0]


def test_submit_refuses_a_folder_it_did_not_write(tmp_path):
    foreign = tmp_path / "pkg"
    foreign.mkdir()
    (foreign / "setup.py").write_text("precious")
    with pytest.raises(OptionError, match="refusing"):
        submit(SubmitOptions("ring"), foreign, run=False)
    assert sorted(p.name for p in foreign.iterdir()) == ["setup.py"]
    assert (foreign / "setup.py").read_text() == "precious"
    f = tmp_path / "a_file"
    f.write_text("x")
    with pytest.raises(OptionError, match="folder"):
        check_out_dir(f)


def test_submit_rewrites_only_its_own_unchanged_output(tmp_path):
    out = tmp_path / "sub"
    res = submit(SubmitOptions("ring", n=4), out, run=False)
    assert res["form"]["number_of_robots"] == 4
    assert res["form"]["files_to_upload"] == ["experiment.py"]
    (out / "notes.txt").write_text("mine")
    submit(SubmitOptions("ring", n=5), out, run=False)           # its own output: fine
    assert "N = 5" in (out / "experiment.py").read_text()
    assert (out / "notes.txt").read_text() == "mine"             # never touched
    (out / "experiment.py").write_text("# edited by hand\n")
    with pytest.raises(OptionError, match="changed"):
        submit(SubmitOptions("ring", n=6), out, run=False)
    assert (out / "experiment.py").read_text() == "# edited by hand\n"
