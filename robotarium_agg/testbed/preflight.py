"""Check a one-file submission the way the testbed would, in the testbed's own software.

    robotarium-agg preflight hardware/ring [--duration S] [--skip-init] [--report PATH]

Static checks first (seconds, nothing simulated):

* ``experiment.py`` imports only the standard library, ``rps`` and the testbed's libraries
  (:func:`~robotarium_agg.testbed.libraries.testbed_libraries`), function-level imports
  included, and no 3.11+ standard-library name (:data:`PY311_NAMES`);
* it compiles under **Python 3.10 itself** (the testbed venv's interpreter, not a heuristic);
* ``N`` is 1..20 and matches ``INITIAL_POSES`` (3 x N), which the v2 drive-in can reach
  (:func:`~robotarium_agg.robotarium.scenarios.check_reachable`);
* ``ESTIMATED_DURATION`` (the form's) is at least ``DURATION`` plus the drive-in budget of the
  file's ``SCENARIO`` (:func:`~robotarium_agg.robotarium.experiment.drive_in_budget`) and at
  most 900 s.

Then the run: the file alone, copied to a temporary folder, run headless
(``ROBOTARIUM_AGG_HEADLESS=1``) with the drive-in by the testbed venv's Python 3.10 with the
real rps 2.1.0, through :mod:`robotarium_agg.testbed.runner`, which reads rps's own counters
(``_errors``, ``_iteration``, the drive-in's iterations, ``debug()``'s text). The verdict comes
from those counters: any "too close" or "outside boundaries" count, a missing ``debug()``
call, a mismatching number of robots, a run longer than 900 s or 1.5 x the declared duration,
or a drive-in longer than its budget refuses the file. Our own counters, recomputed from the
returned log with the v2 rules (:func:`~robotarium_agg.robotarium.experiment.compute_metrics`),
are reported beside rps's and must agree with them. Under rps v1 the preflight refuses to
certify: v1 has no drive-in and another collision rule.

The testbed venv: ``$ROBOTARIUM_AGG_TESTBED_PYTHON``, else ``<repo>/.venv-testbed/bin/python``
(``hardware/testbed-env.sh .venv-testbed`` builds it from ``../shared/wheels``).

A report is written only where asked (``report_path``); :func:`main` never replaces an
existing report unless ``--update-report`` is given.
"""

from __future__ import annotations

import argparse
import ast
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from ..core.errors import LogError, PreflightError
from ..io.runlog import load_log, write_json
from ..robotarium.commands import wheel_speeds
from ..robotarium.experiment import compute_metrics, drive_in_budget
from ..robotarium.platform import GTERNAL, TESTBED
from ..robotarium.scenarios import check_reachable
from .libraries import testbed_libraries
from .submission import sha256

__all__ = ["PY311_MODULES", "PY311_NAMES", "preflight", "run_in_testbed", "static_checks",
           "testbed_python"]

#: Standard-library modules new in Python 3.11+.
PY311_MODULES = frozenset({"tomllib", "wsgiref.types"})
#: (module, attribute) pairs new in Python 3.11+ (``None`` module: a builtin name).
PY311_NAMES = frozenset({
    (None, "ExceptionGroup"), (None, "BaseExceptionGroup"),
    ("typing", "Self"), ("typing", "LiteralString"), ("typing", "Never"),
    ("typing", "assert_never"), ("typing", "assert_type"), ("typing", "reveal_type"),
    ("typing", "TypeVarTuple"), ("typing", "Unpack"), ("typing", "Required"),
    ("typing", "NotRequired"), ("typing", "dataclass_transform"), ("typing", "override"),
    ("typing", "get_overloads"), ("typing", "clear_overloads"), ("typing", "TypeAliasType"),
    ("datetime", "UTC"), ("enum", "StrEnum"), ("enum", "ReprEnum"), ("enum", "verify"),
    ("enum", "EnumCheck"), ("enum", "FlagBoundary"), ("enum", "global_enum"),
    ("enum", "member"), ("enum", "nonmember"), ("enum", "property"),
    ("asyncio", "TaskGroup"), ("asyncio", "timeout"), ("asyncio", "Runner"),
    ("asyncio", "Barrier"), ("contextlib", "chdir"), ("hashlib", "file_digest"),
    ("operator", "call"), ("itertools", "batched"), ("math", "cbrt"), ("math", "exp2"),
    ("math", "sumprod"), ("inspect", "markcoroutinefunction"), ("logging", "getLevelNamesMapping"),
    ("re", "NOFLAG"),
})
MAX_ROBOTS, MAX_DURATION, TIME_STEP = TESTBED.max_robots, TESTBED.max_duration, TESTBED.time_step
MAIN_FILE = "experiment.py"
RUNNER = Path(__file__).with_name("runner.py")
REPO_ROOT = Path(__file__).resolve().parents[2]
#: Environment of a headless local run (the switch the submission reads; the testbed sets none).
HEADLESS_ENV = {"ROBOTARIUM_AGG_HEADLESS": "1", "MPLBACKEND": "Agg"}


def testbed_python() -> str | None:
    """The testbed venv's interpreter, or None if there is none."""
    env = os.environ.get("ROBOTARIUM_AGG_TESTBED_PYTHON")
    if env:
        return env
    cand = REPO_ROOT / ".venv-testbed" / "bin" / "python"
    return str(cand) if cand.exists() else None


def _main_file(path: str | os.PathLike[str]) -> Path:
    p = Path(path)
    return p / MAIN_FILE if p.is_dir() else p


def _constants(tree: ast.Module) -> dict[str, Any]:
    """Module-level literal constants; ``np.array(<literal>)`` counts as its literal."""
    out: dict[str, Any] = {}
    for node in tree.body:
        if not isinstance(node, ast.Assign):
            continue
        value = node.value
        if isinstance(value, ast.Call) and isinstance(value.func, ast.Attribute) and \
                value.func.attr == "array" and len(value.args) == 1:
            value = value.args[0]
        for t in node.targets:
            names = [t] if isinstance(t, ast.Name) else (
                list(t.elts) if isinstance(t, ast.Tuple) else [])
            try:
                v = ast.literal_eval(value)
            except (ValueError, SyntaxError, TypeError):
                continue
            if len(names) == 1 and isinstance(names[0], ast.Name):
                out[names[0].id] = v
            elif isinstance(v, tuple) and len(v) == len(names):
                for nm, vv in zip(names, v):
                    if isinstance(nm, ast.Name):
                        out[nm.id] = vv
    return out


def _import_reasons(tree: ast.Module, rel: str) -> list[str]:
    allowed = testbed_libraries(include_rps=True)
    reasons: list[str] = []
    std = sys.stdlib_module_names
    aliases: dict[str, str] = {}
    for node in ast.walk(tree):
        mods: list[tuple[str, list[str]]] = []
        if isinstance(node, ast.Import):
            for a in node.names:
                mods.append((a.name, []))
                aliases[a.asname or a.name.split(".")[0]] = a.name
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                reasons.append(f"NotSelfContained: {rel}:{node.lineno}: relative import "
                               f"(a one-file submission has no package beside it)")
                continue
            if node.module:
                mods.append((node.module, [a.name for a in node.names]))
        for mod, names in mods:
            top = mod.split(".")[0]
            line = getattr(node, "lineno", 0)
            if mod in PY311_MODULES or top in PY311_MODULES:
                reasons.append(f"Python311Feature: {rel}:{line}: imports {mod} (Python 3.11+)")
            elif top not in std and top not in allowed:
                reasons.append(f"ForeignImport: {rel}:{line}: imports {mod!r}, which is not in "
                               f"the testbed's library list")
            for nm in names:
                if (mod, nm) in PY311_NAMES:
                    reasons.append(f"Python311Feature: {rel}:{line}: from {mod} import {nm} "
                                   f"(Python 3.11+)")
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name):
            amod = aliases.get(node.value.id)
            if amod is not None and (amod, node.attr) in PY311_NAMES:
                reasons.append(f"Python311Feature: {rel}:{node.lineno}: {amod}.{node.attr} "
                               f"(Python 3.11+)")
        if isinstance(node, ast.Name) and (None, node.id) in PY311_NAMES:
            reasons.append(f"Python311Feature: {rel}:{node.lineno}: {node.id} (Python 3.11+)")
    return reasons


def _compile_310(main: Path, python: str | None) -> list[str]:
    if python is None:
        return ["NoPython310: no testbed venv (set ROBOTARIUM_AGG_TESTBED_PYTHON or build "
                ".venv-testbed with hardware/testbed-env.sh); cannot compile with Python 3.10"]
    code = ("import sys\n"
            "if sys.version_info[:2] != (3, 10):\n"
            "    print('NotPython310: the testbed venv runs Python %d.%d' % sys.version_info[:2])"
            "; sys.exit(2)\n"
            "src = open(sys.argv[1], encoding='utf-8').read()\n"
            "try:\n    compile(src, sys.argv[1], 'exec')\n"
            "except SyntaxError as e:\n"
            "    print('Python311Syntax: %s:%s: not valid Python 3.10 (%s)' % "
            "(sys.argv[2], e.lineno, e.msg)); sys.exit(1)\n")
    proc = subprocess.run([python, "-I", "-c", code, str(main), main.name],
                          capture_output=True, text=True, check=False)
    if proc.returncode == 0:
        return []
    return [proc.stdout.strip() or f"NoPython310: {python} failed: {proc.stderr.strip()[-300:]}"]


def static_checks(path: str | os.PathLike[str], *, python: str | None = None
                  ) -> tuple[list[str], dict[str, Any]]:
    """Every reason found without simulating, and the file's constants."""
    main = _main_file(path)
    if not main.is_file():
        return [f"MissingMainFile: {main} not found"], {}
    src = main.read_text(encoding="utf-8")
    reasons = _compile_310(main, python)
    try:
        tree = ast.parse(src, filename=main.name)
    except SyntaxError as exc:
        return [*reasons, f"SyntaxError: {main.name}:{exc.lineno}: {exc.msg}"], {}
    reasons += _import_reasons(tree, main.name)
    consts = _constants(tree)
    n = consts.get("N")
    if not isinstance(n, int) or isinstance(n, bool):
        reasons.append("MissingConstant: experiment.py must set N = <number of robots>")
    elif not 1 <= n <= MAX_ROBOTS:
        reasons.append(f"TooManyRobots: N = {n}, the testbed takes 1..{MAX_ROBOTS}")
    poses = consts.get("INITIAL_POSES")
    if poses is None:
        reasons.append("MissingConstant: experiment.py must set INITIAL_POSES (3 x N)")
    else:
        try:
            arr = np.asarray(poses, dtype=float)
            if isinstance(n, int) and arr.shape != (3, n):
                reasons.append(f"MismatchingNumbers: INITIAL_POSES has shape {arr.shape}, "
                               f"expected (3, {n})")
            elif arr.ndim == 2 and arr.shape[0] == 3:
                reasons.extend(f"UnreachableInitialConditions: {r}"
                               for r in check_reachable(arr))
        except (TypeError, ValueError) as exc:
            reasons.append(f"BadInitialConditions: {exc}")
    dur, est = consts.get("DURATION"), consts.get("ESTIMATED_DURATION")
    if not isinstance(dur, (int, float)) or not dur > 0:
        reasons.append("MissingConstant: experiment.py must set DURATION = <controller seconds>")
    if not isinstance(est, (int, float)):
        reasons.append("MissingConstant: experiment.py must set ESTIMATED_DURATION "
                       "= <seconds declared on the form>")
    else:
        budget = drive_in_budget(str(consts.get("SCENARIO", "")))
        if isinstance(dur, (int, float)) and est < dur + budget - 1e-9:
            reasons.append(f"UnderestimatedDuration: ESTIMATED_DURATION {est} s < DURATION "
                           f"{dur} s + drive-in budget {budget:g} s")
        if est > MAX_DURATION:
            reasons.append(f"ExceededDuration: ESTIMATED_DURATION {est} s > "
                           f"{MAX_DURATION:.0f} s")
    return reasons, consts


def _our_counters(arrays: dict[str, Any]) -> dict[str, int]:
    """Collision pair-steps, boundary steps and actuator steps by the v2 rules, from a log."""
    m = compute_metrics(arrays, target=(0.0, 0.0), R_th=1.0)
    sent = np.asarray(arrays["sent"], dtype=float)
    wl, wr = wheel_speeds(sent[:, 0].ravel(), sent[:, 1].ravel(),
                          wheel_radius=GTERNAL.wheel_radius, base_length=GTERNAL.base_length)
    over = (np.maximum(np.abs(wl), np.abs(wr)) > GTERNAL.max_wheel_speed).reshape(
        sent.shape[0], -1)
    return {"robots_too_close": int(m["collision_pair_steps_v2"]),
            "robots_outside_boundaries": int(m["boundary_steps"]),
            "exceeded_actuator_limits": int(np.count_nonzero(over.any(axis=1))),
            "steps": int(m["steps"])}


def _run_metrics(arrays: dict[str, Any], meta: dict[str, Any]) -> dict[str, Any]:
    """What the run achieved (from the returned log): inside R_th at the end, mean distance to
    the target [m], closest check-point distance [m], per-step controller time [ms]."""
    m = compute_metrics(arrays, target=(float(meta["target"][0]), float(meta["target"][1])),
                        R_th=float(meta["R_th"]))
    out = {k: m[k] for k in ("n", "inside_count", "mean_distance_initial",
                             "mean_distance_final", "min_check_distance")}
    if "control_seconds" in arrays:
        ms = 1e3 * np.asarray(arrays["control_seconds"], dtype=float)
        out["control_ms"] = {"median": round(float(np.median(ms)), 3),
                             "p99": round(float(np.percentile(ms, 99)), 3),
                             "max": round(float(ms.max()), 3)}
    return {k: (round(v, 4) if isinstance(v, float) else v) for k, v in out.items()}


def run_in_testbed(main: Path, *, python: str, duration: float | None = None,
                   skip_init: bool = False, timeout: float = 1800.0,
                   drive_in_guard: int = 20_000) -> dict[str, Any]:
    """Run ``main`` alone in a temporary folder with the testbed venv; rps's and our counters.

    Returns a dict: ``rps`` (the runner's record), ``ours`` (counters from the returned log),
    ``log_problems``, ``agree`` (every counter equal), ``summary_line``.
    """
    allowed = sorted(testbed_libraries(include_rps=True))
    out: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="agg-preflight-") as tmp:
        work = Path(tmp)
        shutil.copyfile(main, work / MAIN_FILE)
        env = {k: v for k, v in os.environ.items()
               if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
        env.update(HEADLESS_ENV)
        if duration is not None:
            env["ROBOTARIUM_AGG_DURATION"] = repr(float(duration))
        cmd = [python, "-s", str(RUNNER), MAIN_FILE, "runner.json", json.dumps(allowed),
               "--drive-in-guard", str(int(drive_in_guard))]
        if skip_init:
            cmd.append("--skip-init")
        try:
            proc = subprocess.run(cmd, cwd=work, env=env, capture_output=True, text=True,
                                  timeout=timeout, check=False)
        except subprocess.TimeoutExpired:
            return {"timeout": True, "rps": None, "ours": None, "agree": False,
                    "log_problems": [], "stdout_tail": ""}
        res_path = work / "runner.json"
        rec = json.loads(res_path.read_text()) if res_path.is_file() else None
        out["returncode"] = proc.returncode
        out["stdout_tail"] = proc.stdout[-1500:]
        out["stderr_tail"] = proc.stderr[-1500:]
        out["rps"] = rec
        out["summary_line"] = next((ln for ln in proc.stdout.splitlines()
                                    if ln.startswith("AGG-SUMMARY ")), None)
        out["data_files"] = sorted(p.name for p in work.glob("agg_*"))
        try:
            log = load_log(work, prefix="agg_")
            out["log_problems"] = log.problems
            out["ours"] = _our_counters(log.arrays) if "poses" in log.arrays else None
            if out["ours"] is not None and "target" in log.meta:
                out["metrics"] = _run_metrics(log.arrays, log.meta)
        except LogError as exc:
            out["log_problems"] = [str(exc)]
            out["ours"] = None
    inst = (rec or {}).get("instances") or []
    if out["ours"] is not None and len(inst) == 1:
        r = inst[0]
        theirs = {k: int(r["errors"].get(k, 0)) for k in
                  ("robots_too_close", "robots_outside_boundaries", "exceeded_actuator_limits")}
        theirs["steps"] = int(r["iterations"]) - int(r["drive_in_iterations"] or 0)
        out["rps_counters"] = theirs
        out["agree"] = theirs == out["ours"]
    else:
        out["agree"] = False
    return out


def _verdict(consts: dict[str, Any], run: dict[str, Any]) -> list[str]:
    reasons: list[str] = []
    if run.get("timeout"):
        return ["SimulationTimeout: the headless run did not finish in time"]
    rec = run.get("rps")
    if rec is None:
        return [f"SimulationFailed: the runner wrote no result: {run.get('stderr_tail', '')[-300:]}"]
    if rec.get("rps_version") != "v2":
        return [f"NotCertified: the testbed venv has rps {rec.get('rps_version') or 'none'} "
                f"({rec.get('exception') or 'PyPI 0.0.0'}); the testbed runs rps v2 (2.1.0): "
                f"v1 has no drive-in and checks collisions by another rule, so its counters "
                f"say nothing about the testbed. Build the venv with hardware/testbed-env.sh"]
    if rec.get("blocked"):
        reasons.append(f"ForeignImport: the run tried to import {rec['blocked']}")
    if rec.get("exception"):
        reasons.append(f"SimulationFailed: {rec['exception']}")
    inst = rec.get("instances") or []
    if len(inst) != 1:
        reasons.append(f"RobotariumInstances: expected one Robotarium, the file built {len(inst)}")
        return reasons
    r = inst[0]
    n = consts.get("N")
    if r.get("number_of_robots") != n:
        reasons.append(f"MismatchingNumbers: the Robotarium has {r.get('number_of_robots')} "
                       f"robots, N = {n}")
    if not r.get("debug_called"):
        reasons.append("DebugNotCalled: the file never called r.debug(), whose report the "
                       "testbed reads")
    e = r.get("errors", {})
    if e.get("robots_too_close", 0) > 0:
        reasons.append(f"RobotsTooClose: rps counted {e['robots_too_close']} pair-steps with "
                       f"robots too close")
    if e.get("robots_outside_boundaries", 0) > 0:
        reasons.append(f"RobotsOutsideBoundaries: rps counted "
                       f"{e['robots_outside_boundaries']} steps with a robot outside")
    seconds = r.get("iterations", 0) * TIME_STEP
    est = consts.get("ESTIMATED_DURATION")
    if seconds > MAX_DURATION:
        reasons.append(f"ExceededDuration: rps took {seconds:.1f} s > {MAX_DURATION:.0f} s")
    if isinstance(est, (int, float)) and seconds > 1.5 * est:
        reasons.append(f"ExceededDuration: rps took {seconds:.1f} s > 1.5 x declared {est} s")
    # rps v2's drive-in starts from randomly drawn charger slots, so its length varies from
    # run to run (97-341 s for the obstacles layout). A drive-in longer than the budget in
    # ESTIMATED_DURATION is refused only where the verifier's rule would reject the full run:
    # drive-in + the file's whole DURATION > 1.5 x the declared duration.
    di = r.get("drive_in_iterations")
    full = consts.get("DURATION")
    if (di is not None and not r.get("skip_init") and isinstance(est, (int, float))
            and isinstance(full, (int, float)) and di * TIME_STEP + full > 1.5 * est):
        reasons.append(f"DriveInOverBudget: the drive-in took {di * TIME_STEP:.1f} s; with "
                       f"DURATION {full:g} s the run would take {di * TIME_STEP + full:.1f} s "
                       f"> 1.5 x declared {est} s (budget "
                       f"{drive_in_budget(str(consts.get('SCENARIO', ''))):g} s)")
    for p in run.get("log_problems") or []:
        reasons.append(f"ReturnedData: {p}")
    if run.get("ours") is None:
        reasons.append("ReturnedData: the run left no readable log (agg_meta.json, "
                       "agg_chunk_*.npz)")
    elif not run.get("agree"):
        reasons.append(f"CountersDisagree: rps {run.get('rps_counters')} vs ours "
                       f"{run.get('ours')}")
    return reasons


def preflight(path: str | os.PathLike[str], *, run: bool = True,
              duration: float | None = None, skip_init: bool = False,
              python: str | None = None, timeout: float = 1800.0,
              report_path: str | os.PathLike[str] | None = None) -> dict[str, Any]:
    """Check a submission (its folder or its ``experiment.py``); raise if anything is wrong.

    Parameters
    ----------
    path : path
    run : bool
        Also run it in the testbed venv (default True).
    duration : float, optional
        Shorten the controller time of the run [s]; default the file's ``DURATION``.
    skip_init : bool
        Skip the drive-in (quick checks only: the testbed always drives in).
    python : str, optional
        The testbed venv's interpreter; default :func:`testbed_python`.
    timeout : float
        Wall-clock limit of the run [s].
    report_path : path, optional
        Write the report there (never by default).

    Returns
    -------
    dict
        The report (``accepted`` True).

    Raises
    ------
    PreflightError
        Listing every reason (the report is written first, if asked).
    """
    py = python or testbed_python()
    main = _main_file(path)
    reasons, consts = static_checks(main, python=py)
    run_info: dict[str, Any] = {}
    if run and py is not None and not any(
            r.startswith(("MissingMainFile", "Python311Syntax", "SyntaxError", "NoPython310",
                          "NotPython310")) for r in reasons):
        run_info = run_in_testbed(main, python=py, duration=duration, skip_init=skip_init,
                                  timeout=timeout)
        reasons += _verdict(consts, run_info)
    inst = ((run_info.get("rps") or {}).get("instances") or [{}])[0] if run_info else {}
    rep: dict[str, Any] = {
        "file": main.name, "accepted": not reasons, "reasons": reasons,
        # SHA-256 of what was checked: a report for another version of the file shows it
        "files": {main.name: sha256(main)} if main.is_file() else {},
        "number_of_robots": consts.get("N"),
        "declared_duration_seconds": consts.get("ESTIMATED_DURATION"),
        "controller_seconds": consts.get("DURATION") if duration is None else duration,
        "ran": bool(run_info), "skip_init": skip_init,
    }
    if run_info:
        rec = run_info.get("rps") or {}
        rep["testbed_software"] = {"python": rec.get("python"), "numpy": rec.get("numpy"),
                                   "rps": rec.get("rps_version")}
        rep["rps"] = {k: inst.get(k) for k in ("errors", "iterations", "drive_in_iterations",
                                                "debug_called", "debug_text")}
        if inst.get("iterations") is not None:
            rep["rps"]["seconds"] = round(inst["iterations"] * TIME_STEP, 2)
            if inst.get("drive_in_iterations") is not None:
                rep["rps"]["drive_in_seconds"] = round(inst["drive_in_iterations"] * TIME_STEP, 2)
        rep["ours"] = run_info.get("ours")
        rep["metrics"] = run_info.get("metrics")
        rep["counters_agree"] = run_info.get("agree")
        rep["summary_line"] = run_info.get("summary_line")
        rep["data_files"] = run_info.get("data_files")
    if report_path is not None:
        write_json(report_path, rep)
    if reasons:
        raise PreflightError(f"preflight refused {path}:\n  - " + "\n  - ".join(reasons))
    return rep


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """``robotarium-agg preflight PATH`` (see :mod:`robotarium_agg.cli`)."""
    from ..io.cliopts import add_options
    ap = subparsers.add_parser("preflight", help="check a submission in the testbed's software",
                               description="check a one-file Robotarium submission: static "
                                           "checks, then a headless run with the drive-in in "
                                           "the Python 3.10 venv with rps 2.1.0")
    ap.add_argument("path", help="a submission folder or its experiment.py")
    add_options(ap, "duration", help="shorten the run's controller time [s]")
    ap.add_argument("--skip-init", action="store_true",
                    help="skip v2's drive-in (quick check; the testbed always drives in)")
    ap.add_argument("--no-run", action="store_true", help="static checks only")
    ap.add_argument("--python", default=None, help="the testbed venv's python (default: "
                    "$ROBOTARIUM_AGG_TESTBED_PYTHON or .venv-testbed/bin/python)")
    ap.add_argument("--report", default=None, help="write the JSON report here")
    ap.add_argument("--update-report", action="store_true",
                    help="write <folder>/preflight_report.json, replacing one that exists")
    return ap


def main(args: argparse.Namespace) -> int:
    """Exit 0 when the file passes; a refusal raises PreflightError (exit 1 in the CLI)."""
    p = Path(args.path)
    report = args.report
    if report is None and args.update_report and p.is_dir():
        report = p / "preflight_report.json"
    elif report is not None and Path(report).exists() and not args.update_report:
        raise PreflightError(f"report: {report} exists and is not replaced without "
                             f"--update-report")
    rep = preflight(p, run=not args.no_run, duration=args.duration, skip_init=args.skip_init,
                    python=args.python, report_path=report)
    print(f"preflight passed: {args.path}")
    if rep.get("ran"):
        r = rep["rps"]
        print(f"  rps v2: {r['errors'] or 'no errors'} in {r['iterations']} iterations "
              f"({r.get('seconds')} s, drive-in {r.get('drive_in_seconds')} s); "
              f"ours {rep['ours']}, agree: {rep['counters_agree']}")
    return 0


if __name__ == "__main__":
    from ..cli import standalone
    sys.exit(standalone(add_parser, main))
